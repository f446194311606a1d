"""The case schema: every key a case file may use, declared once with its type, default,
unit and allowed range (:data:`SCHEMA`), and the keys that name files (:data:`FILE_KEYS`).

Pure data, a leaf of the import graph: it imports nothing of the package.  Loading,
the checks and ``--set`` are in :mod:`taichi_ice.config`, the public entry to cases, from
which ``SCHEMA`` and ``Key`` are importable too.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Key:
    kind: type                  # float, int, bool or str
    default: Any
    unit: str = ""
    lo: float | None = None     # bounds (inclusive unless open_lo / open_hi)
    hi: float | None = None
    open_lo: bool = False
    open_hi: bool = False
    choices: tuple = ()
    doc: str = ""

    def allowed(self) -> str:
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return "a string"
        parts = []
        if self.lo is not None:
            parts.append(("> " if self.open_lo else ">= ") + f"{self.lo:g}")
        if self.hi is not None:
            parts.append(("< " if self.open_hi else "<= ") + f"{self.hi:g}")
        kind = "an integer" if self.kind is int else "a number"
        rng = (" " + " and ".join(parts)) if parts else ""
        unit = f" ({self.unit})" if self.unit else ""
        return f"{kind}{rng}{unit}"


def _pos(unit, default, doc, hi=None):
    return Key(float, default, unit, lo=0.0, open_lo=True, hi=hi, doc=doc)


SCHEMA: dict[str, dict[str, Key]] = {
    "case": {
        "name": Key(str, "", doc="run name, and the default output directory "
                                   "runs/<name>: a plain name (no / or \\, not . or .., "
                                   "at most 246 bytes); default: the case file's stem"),
        "description": Key(str, "", doc="free text, copied into the output"),
        "inputs": Key(str, "", doc="the command that writes the case's generated input "
                                   "files, named when one of them is missing (e.g. python "
                                   "tools/make_hindcast_inputs.py); empty: none"),
    },
    "domain": {
        "kind": Key(str, "basin", choices=("basin", "arctic", "lonlat"),
                    doc="basin: a closed all-water rectangle; arctic: the EPSG:3413 plane "
                        "from arctic.x_min, arctic.y_min with real land and March-like ice "
                        "(the [arctic] keys); "
                        "lonlat: a longitude-latitude grid (domain.lon_min ... grid.dlon) "
                        "with land from global-land-mask and depth from ocean.bathymetry"),
        "lon_min": Key(float, 0.0, "degree_east", lo=-180.0, hi=360.0,
                       doc="lonlat: west edge of the domain"),
        "lon_max": Key(float, 1.0, "degree_east", lo=-180.0, hi=360.0,
                       doc="lonlat: east edge of the domain"),
        "lat_min": Key(float, 0.0, "degree_north", lo=-85.0, hi=85.0,
                       doc="lonlat: south edge of the domain"),
        "lat_max": Key(float, 1.0, "degree_north", lo=-85.0, hi=85.0,
                       doc="lonlat: north edge of the domain"),
        "length_x": _pos("m", 20000.0, "length of the closed rectangular domain in x "
                                          "(west-east); lonlat: derived from domain.lon_min "
                                          "... lat_max, leave it out"),
        "length_y": _pos("m", 20000.0, "length of the closed rectangular domain in y "
                                          "(south-north); lonlat: derived, leave it out"),
    },
    "grid": {
        "dx": _pos("m", 400.0, "cell size in x; must divide domain.length_x; at least 4 x 4 "
                                "cells; lonlat: derived from grid.dlon, leave it out"),
        "dy": Key(float, None, "m", lo=0.0, open_lo=True,
                  doc="cell size in y; must divide domain.length_y; default: grid.dx; "
                      "lonlat: derived from grid.dlat, leave it out"),
        "dlon": Key(float, 0.1, "degree", lo=0.0, hi=10.0, open_lo=True,
                    doc="lonlat: cell size in longitude; must divide lon_max - lon_min"),
        "dlat": Key(float, 0.1, "degree", lo=0.0, hi=10.0, open_lo=True,
                    doc="lonlat: cell size in latitude; must divide lat_max - lat_min"),
    },
    "particles": {
        "per_cell": Key(int, 2, "", lo=1, hi=16, doc="n for n x n particles per cell"),
        "smoothing_factor": Key(float, 1.0, "", lo=0.5, hi=3.0,
                                doc="initial SPH smoothing length l0 in particle spacings"),
        "smoothing_min": Key(float, 1.0, "", lo=0.05, hi=1.0,
                             doc="lower bound of l / l0 in Eq. 18 (kept from collapsing); "
                                 "see docs/validation.md"),
        "smoothing_max": Key(float, 2.0, "", lo=1.0, hi=10.0,
                             doc="upper bound of l / l0 in Eq. 18; see docs/validation.md"),
        "drift": Key(str, "euler", choices=("euler", "midpoint"),
                     doc="particle move of Eq. 16: forward Euler with the particle's "
                         "velocity (the paper), or the explicit midpoint rule (second "
                         "order; one more G2P sample per half-step); see the benchmarks of "
                         "docs/validation.md"),
    },
    "time": {
        "dt": _pos("s", 9.0, "time step (two half-steps of dt/2)"),
        "duration": _pos("s", 72000.0, "simulated time"),
        "start": Key(str, "", doc="calendar date-time of t = 0, ISO 8601 with its UTC offset "
                                  "(e.g. 2004-01-22T13:40:00+08:00); needed by dated forcing "
                                  "files and tidal constituents; output times become CF "
                                  "dates; empty: no calendar"),
    },
    "output": {
        "interval": _pos("s", 3600.0, "simulated time between field outputs (plus the first "
                                       "and the last state); a whole number of time.dt, as "
                                       "are the other intervals"),
        "pictures": Key(bool, True, doc="render PNGs at the end of the run"),
        "series": Key(str, "", doc="points with a time series file: NAME@X,Y separated by ';' "
                                   "(lon,lat in degrees on a lonlat grid, else metres), e.g. "
                                   "JZ20-2@121.35,40.5"),
        "series_interval": Key(float, 0.0, "s", lo=0.0, hi=1e8,
                               doc="simulated time between series samples (0: every step)"),
        "loads_interval": Key(float, 0.0, "s", lo=0.0, hi=1e8,
                              doc="simulated time between the samples of loads_<name>.nc, "
                                  "the ice load on each [[structure]] (0: every step)"),
        "checkpoint_interval": Key(float, 0.0, "s", lo=0.0, hi=1e10,
                                   doc="simulated time between restart files in "
                                       "checkpoints/ (0: only at the end of the run); the "
                                       "last two are kept; see docs/restart.md"),
        "particle_interval": Key(float, 0.0, "s", lo=0.0, hi=1e10,
                                 doc="simulated time between particle-track records in "
                                     "tracks.nc, a CF trajectory file (0: no tracks)"),
        "particle_stride": Key(int, 1, "1", lo=1, hi=1e9,
                               doc="tracks.nc follows every k-th particle by ident (0, k, "
                                   "2k, ...)"),
        "fields": Key(str, "", doc="the variables of fields.nc, comma-separated (e.g. "
                                   "thickness,concentration,u,v); empty: all"),
        "background": Key(bool, False, doc="write records and restart files on a "
                                           "background thread (at most one waits behind "
                                           "the one being written); off: Taichi 1.7 holds "
                                           "Python's lock while a kernel runs, so on the CPU "
                                           "the writes do not overlap the steps (see "
                                           "docs/output.md)"),
        "names": Key(str, "native", choices=("native", "simip"),
                     doc="the names of fields.nc's variables: this package's (thickness, "
                         "concentration, u, ...), or simip: the CMIP6/SIMIP names, units "
                         "and cell_methods (siconc in %, sithick, sivol, siu, siv, "
                         "sidivvel, sishevel, ...; docs/output.md)"),
        "combine": Key(bool, True, doc="at the end, combine the per-record files of "
                                       "records/ into fields.nc and tracks.nc; false: keep "
                                       "them (open with xr.open_mfdataset)"),
    },
    "ice": {
        "thickness": Key(float, 0.2, "m", lo=0.0, hi=100.0, doc="initial ice thickness h_i"),
        "concentration": Key(float, 1.0, "1", lo=0.0, hi=1.0, doc="initial concentration N"),
        "file": Key(str, "", doc="gridded NetCDF of initial thickness and concentration, "
                                 "interpolated to the cells (path relative to the case file); "
                                 "replaces ice.thickness and ice.concentration; see "
                                 "docs/forcing.md"),
        "thickness_meaning": Key(str, "auto", choices=("auto", "cell_mean", "ice_covered"),
                                 doc="what ice.file's thickness is: cell_mean, the ice "
                                     "volume per cell area (CICE hi, vice; SIMIP sivol; "
                                     "CMIP5 sit), or ice_covered, the thickness of the "
                                     "ice-covered part (SIMIP sithick); auto: from its CF "
                                     "cell_methods, else its name (docs/forcing.md)"),
        "enabled": Key(bool, True, doc="false: no ice, the tide model runs alone"),
        "pattern": Key(str, "uniform", choices=("uniform", "ramp_x", "square",
                                                  "slotted_cylinder"),
                       doc="basins: where the initial ice is: everywhere; everywhere with the "
                           "concentration rising linearly from 0 (west wall) to "
                           "ice.concentration (east wall); a square of side ice.size; or "
                           "Zalesak's slotted cylinder of diameter ice.size (slot 1/6 of it "
                           "wide, 5/6 long, open to the south); particles take the shape at "
                           "their own positions, the Eulerian grid its cell averages"),
        "centre_x": Key(float, None, "m", doc="square, slotted_cylinder: centre x (from the "
                                               "domain's west edge; default: its middle)"),
        "centre_y": Key(float, None, "m", doc="square, slotted_cylinder: centre y (from the "
                                               "domain's south edge; default: its middle)"),
        "size": _pos("m", 1.0e4, "square: side; slotted_cylinder: diameter"),
    },
    "wind": {
        "kind": Key(str, "uniform", choices=("uniform", "arctic", "hunke2001"),
                    doc="uniform (wind.speed, wind.direction), the idealised Arctic "
                        "Beaufort high + travelling cyclone ([arctic]), or the analytic "
                        "box wind of Hunke (2001) on a basin: with s = sin(2 pi t / 4 days) - 3, "
                        "u_a = 5 + s sin(2 pi x/Lx) sin(pi y/Ly), v_a = 5 + s sin(pi x/Lx) "
                        "sin(2 pi y/Ly) (m/s)"),
        "speed": Key(float, 0.0, "m/s", lo=0.0, hi=100.0, doc="uniform wind speed"),
        "direction": Key(float, 270.0, "degree", lo=0.0, hi=360.0,
                         doc="meteorological: where the wind blows from; 270 = from the west, "
                             "toward +x"),
        "file": Key(str, "", doc="wind from a file (path relative to the case file): a CSV "
                                 "series time, speed, direction (uniform in space) or a NetCDF "
                                 "u, v on any CF grid (1-D or 2-D lon/lat, x/y with a "
                                 "grid_mapping, the model's own x/y), turned to the model's "
                                 "x/y; see docs/forcing.md"),
        "scale": Key(float, 1.0, "1", lo=0.0, hi=10.0,
                     doc="factor on the wind of any kind or file (ensembles: an uncertain "
                         "wind strength)"),
        "perturbation": Key(str, "", doc="a CSV wind series in the wind.file format (time, "
                                         "speed, direction; uniform in space) added to the "
                                         "scaled wind at every step (path relative to the case "
                                         "file); the ensemble's ar1() writes one per member"),
    },
    "current": {
        "kind": Key(str, "uniform", choices=("uniform", "gyre"),
                    doc="uniform (current.speed, current.direction) or, on a basin, the "
                        "clockwise ocean gyre of Hunke (2001): u = s (2y/Ly - 1), "
                        "v = -s (2x/Lx - 1) with s = current.speed"),
        "speed": Key(float, 0.0, "m/s", lo=0.0, hi=10.0,
                     doc="uniform ocean current speed; gyre: its speed at the walls"),
        "direction": Key(float, 90.0, "degree", lo=0.0, hi=360.0,
                         doc="oceanographic: where the current flows to; 90 = toward +x"),
        "file": Key(str, "", doc="gridded NetCDF current u, v (path relative to the case file); "
                                 "with tide.enabled the tide model gives the current instead"),
    },
    "forcing": {
        "fill_distance": Key(float, 2.0, "cells", lo=0.0, hi=100.0,
                             doc="wind.file, current.file: a water face whose surrounding "
                                 "nodes of the file are all land (NaN or _FillValue in "
                                 "every record: a CMEMS current's coast) takes the file's "
                                 "nearest water node within this distance, in model cells "
                                 "(the larger of grid.dx, grid.dy); farther, the run is "
                                 "refused; 0: never"),
    },
    "ocean": {
        "depth": _pos("m", 20.0, "uniform still-water depth of a basin (tide model, "
                                 "seabed stress) without ocean.bathymetry"),
        "bathymetry": Key(str, "", doc="NetCDF depth (m, positive down; path relative to the "
                                       "case), bilinear to the cells: lonlat, on (lat, lon), "
                                       "after its land is filled from the nearest water; "
                                       "basin, on (y, x) with x, y in metres from the "
                                       "basin's south-west corner, every value positive (a "
                                       "basin has no land); see docs/landfast.md"),
        "min_depth": _pos("m", 5.0, "shallowest water depth kept: shallower water cells are "
                                    "deepened to it (no wetting and drying) in the tide "
                                    "model; the seabed stress takes the undeepened depth"),
        "dry_depth": Key(float, 0.0, "m", lo=0.0, hi=50.0,
                         doc="lonlat with ocean.bathymetry: water cells whose interpolated "
                             "depth is below this become land (tidal flats the model cannot "
                             "dry; 0 keeps them, deepened to ocean.min_depth)"),
    },
    "tide": {
        "enabled": Key(bool, False, doc="run the 2-D shallow-water tide model beside the ice, "
                                        "on the same grid"),
        "amplitude": Key(float, 0.5, "m", lo=0.0, hi=20.0,
                         doc="elevation amplitude at the open boundary (without tide.file)"),
        "period": _pos("s", 44714.16, "period of that tide (default M2)"),
        "phase": Key(float, 0.0, "degree", lo=-360.0, hi=360.0,
                     doc="phase lag of that tide: eta = A cos(2 pi t / T - phase)"),
        "file": Key(str, "", doc="CSV of tidal constants (lon, lat, <c>_amp_cm, <c>_gphase_deg "
                                 "for c in tide.constituents), interpolated to the open boundary; "
                                 "Greenwich phases, with nodal factors and equilibrium "
                                 "arguments for time.start"),
        "constituents": Key(str, "m2,s2,k1,o1",
                            doc="constituents taken from tide.file, comma-separated: any of "
                                "m2, s2, n2, k2, k1, o1, p1, q1"),
        "open_boundary": Key(str, "west", doc="domain edges whose water cells carry the "
                                              "prescribed elevation: any of west, east, south, "
                                              "north, comma-separated"),
        "friction": Key(float, 0.0025, "1", lo=0.0, hi=0.1,
                        doc="quadratic bottom-drag coefficient r (0 = frictionless)"),
        "advection": Key(bool, False, doc="keep the momentum advection terms"),
        "spinup": Key(float, 0.0, "s", lo=0.0, hi=1e8,
                      doc="the tide model starts this long before t = 0"),
        "ramp": Key(float, 86400.0, "s", lo=0.0, hi=1e8,
                    doc="the boundary elevation rises smoothly from 0 over this time"),
        "substeps": Key(int, 1, "", lo=1, hi=1000, doc="tide-model steps per time.dt"),
    },
    "physics": {
        "coriolis": Key(float, 0.0, "1/s", lo=-2e-4, hi=2e-4,
                        doc="Coriolis parameter f (lonlat domains: 2 Omega sin(latitude))"),
        "gravity": _pos("m/s2", 9.81, "gravitational acceleration"),
        "rho_ice": _pos("kg/m3", 910.0, "ice density (Table 1)"),
        "rho_water": _pos("kg/m3", 1010.0, "sea-water density (Table 1)"),
        "rho_air": _pos("kg/m3", 1.29, "air density (Table 1)"),
        "drag_air": Key(float, 0.0015, "1", lo=0.0, hi=0.1,
                         doc="wind drag coefficient C_a (Table 1)"),
        "drag_water": Key(float, 0.0045, "1", lo=0.0, hi=0.1,
                          doc="water drag coefficient C_w (Table 1)"),
        "strength": Key(str, "shen", choices=("shen", "hibler"),
                        doc="ice strength law: Shen Mohr-Coulomb (Eq. 5) or Hibler (1979), "
                            "P = P* h exp(-C (1 - N))"),
        "friction_angle": Key(float, 46.0, "degree", lo=0.0, hi=89.0, open_lo=True,
                              doc="internal friction angle phi (Eq. 5)"),
        "exponent": Key(float, 15.0, "1", lo=0.0, hi=100.0, doc="concentration exponent j (Eq. 5)"),
        "max_concentration": Key(float, 1.0, "1", lo=0.0, hi=1.0, open_lo=True,
                                 doc="N_max (Eq. 5, 20)"),
        "mohr_coulomb": Key(str, "passive", choices=("passive", "switch"),
                            doc="Eq. 5's sign: the passive coefficient tan^2(pi/4 + phi/2) "
                                "always, or the active one where the "
                                "ice diverges faster than physics.switch_divergence"),
        "switch_divergence": Key(float, 1e-6, "1/s", lo=0.0, hi=1.0, open_lo=True,
                                 doc="divergence above which 'switch' uses the active coefficient"),
        "hibler_pstar": _pos("N/m2", 27500.0, "Hibler's P*"),
        "hibler_c": Key(float, 20.0, "1", lo=0.0, hi=100.0, doc="Hibler's C"),
        "ellipse_ratio": Key(float, 2.0, "1", lo=0.1, hi=10.0, doc="yield-ellipse aspect ratio e"),
        "viscosity_cap": Key(str, "constant", choices=("constant", "proportional"),
                             doc="zeta_max constant (physics.zeta_max) or "
                                 "physics.zeta_max_factor times the strength"),
        "zeta_max": _pos("Pa s", 1.0e6, "constant bulk-viscosity cap (depth-averaged; Table 1)"),
        "zeta_max_factor": _pos("s", 2.5e8, "proportional cap: zeta_max = factor * P"),
        "delta_min": _pos("1/s", 2e-9, "floor of the deformation rate Delta"),
        "advection": Key(bool, True, doc="keep the momentum advection terms (Eq. 10, 11)"),
        "tensile_factor": Key(float, 0.0, "1", lo=0.0, hi=1.0, open_hi=True,
                              doc="isotropic tensile strength k_t P of the yield ellipse "
                                  "(Konig Beatty & Holland 2010; CICE's Ktens): zeta and "
                                  "eta times 1 + k_t, the pressure term of Eq. 2 times "
                                  "1 - k_t; 0: Hibler's ellipse; see docs/landfast.md"),
        "seabed_stress": Key(bool, False,
                             doc="landfast ice: the seabed stress of grounded ridges "
                                 "(Lemieux et al. 2015, CICE's LKD), "
                                 "-T_b U / (|U| + physics.seabed_u0) with T_b = k2 max(0, "
                                 "h - N h_w / k1) exp(-alpha (1 - N)); needs the water depth "
                                 "(ocean.depth or ocean.bathymetry; not the arctic domain); "
                                 "see docs/landfast.md"),
        "seabed_k1": _pos("1", 7.5, "seabed stress: k1, the critical thickness h_c = N h_w / "
                                    "k1 (CICE default)"),
        "seabed_k2": Key(float, 15.0, "N/m3", lo=0.0, doc="seabed stress: k2, the stress per "
                                                          "metre of h above h_c (CICE "
                                                          "default)"),
        "seabed_alpha": Key(float, 20.0, "1", lo=0.0, hi=100.0,
                            doc="seabed stress: alpha_b in exp(-alpha_b (1 - N)) (CICE "
                                "default)"),
        "seabed_u0": _pos("m/s", 5e-5, "seabed stress: the residual speed u0 of grounded "
                                       "ice (CICE default)"),
        "seabed_max_depth": _pos("m", 30.0, "seabed stress: faces at least this deep get "
                                            "none (CICE's threshold_hw)"),
        "latitude": Key(float, None, "degree_north", lo=-90.0, hi=90.0,
                        doc="basin and arctic domains: Coriolis f = 2 Omega sin(latitude) "
                            "(Omega = 7.2921e-5 1/s) instead of physics.coriolis (both set: an "
                            "error unless they agree, as in a stored configuration)"),
        "transport": Key(str, "particles", choices=("particles", "eulerian"),
                         doc="how thickness and concentration move: on the Lagrangian "
                             "particles (the modified PIC method) or advected on the grid "
                             "by physics.eulerian_scheme (the classic Hibler-type baseline: same "
                             "grid, momentum solver and rheology; no particles, so no "
                             "particles.nc and no tracks)"),
        "eulerian_scheme": Key(str, "upwind", choices=("upwind", "van_leer"),
                               doc="Eulerian transport: first-order upwind, or second-order "
                                   "flux-limited (van Leer limiter, TVD); both conservative, "
                                   "directionally split, the order of x and y alternating "
                                   "by half-step"),
        "dynamics": Key(str, "vp", choices=("vp", "prescribed"),
                        doc="vp: the momentum equation with the viscous-plastic rheology; "
                            "prescribed: no momentum solve, the ice moves with the [prescribed] "
                            "velocity "
                            "(advection tests)"),
    },
    "prescribed": {
        "kind": Key(str, "rotation", choices=("rotation", "uniform"),
                    doc="physics.dynamics = 'prescribed': solid-body rotation about the "
                        "domain centre, or a uniform drift"),
        "period": _pos("s", 1036800.0, "rotation: time of one revolution (default 12 days)"),
        "sense": Key(str, "clockwise", choices=("clockwise", "counterclockwise"),
                     doc="rotation: the sense of the rotation seen from above"),
        "speed": Key(float, 0.1, "m/s", lo=0.0, hi=10.0, doc="uniform: drift speed"),
        "direction": Key(float, 90.0, "degree", lo=0.0, hi=360.0,
                         doc="uniform: oceanographic, where the ice drifts to; 90 = toward "
                             "+x"),
    },
    "arctic": {
        "x_min": Key(float, -3.2e6, "m", lo=-6e6, hi=6e6,
                     doc="EPSG:3413 easting of the domain's west edge"),
        "y_min": Key(float, -3.2e6, "m", lo=-6e6, hi=6e6,
                     doc="EPSG:3413 northing of the domain's south edge"),
        "edge_lat": Key(float, 56.0, "degree_north", lo=40.0, hi=90.0,
                        doc="ice-edge latitude on the Pacific and Canadian side"),
        "atlantic_lat": Key(float, 77.0, "degree_north", lo=40.0, hi=90.0,
                            doc="ice-edge latitude at 15 E (the Atlantic inflow)"),
        "h_base": _pos("m", 1.2, "pack-ice thickness away from the thick-ice bump"),
        "h_bump": Key(float, 3.3, "m", lo=0.0, hi=20.0,
                      doc="extra thickness north of Greenland / Ellesmere (85 N, 70 W)"),
        "h_edge": _pos("m", 0.5, "ice thickness at the edge"),
        "beaufort_speed": Key(float, 8.0, "m/s", lo=0.0, hi=50.0,
                              doc="peak wind of the Beaufort high (76 N, 150 W)"),
        "beaufort_radius": _pos("m", 8.0e5, "radius of the Beaufort high's peak wind"),
        "cyclone_speed": Key(float, 15.0, "m/s", lo=0.0, hi=60.0,
                             doc="peak wind of the travelling cyclone"),
        "cyclone_radius": _pos("m", 4.0e5, "radius of the cyclone's peak wind"),
        "cyclone_track_speed": Key(float, 8.0, "m/s", lo=0.0, hi=50.0,
                                   doc="speed of the cyclone centre from 70 N 0 E to 85 N 120 E"),
        "inflow_angle": Key(float, 20.0, "degree", lo=0.0, hi=60.0,
                            doc="cross-isobar turning of the surface wind"),
    },
    "solver": {
        "method": Key(str, "jfnk", choices=("picard", "jfnk", "mevp", "aevp"),
                      doc="nonlinear solver of the momentum balance: picard = red-black "
                          "line sweeps; jfnk = Jacobian-free Newton-Krylov; mevp, aevp = "
                          "modified / adaptive EVP; see docs/solver.md "
                          "(taichi_ice/core/solvers.py)"),
        "jfnk_iterations": Key(int, 100, "", lo=1, hi=10000,
                               doc="most jfnk Newton steps per half-step"),
        "jfnk_krylov": Key(int, 30, "", lo=1, hi=500,
                           doc="jfnk: most FGMRES iterations per Newton step (its "
                               "restart length)"),
        "jfnk_sweeps": Key(int, 2, "", lo=1, hi=100,
                           doc="jfnk: zebra line-sweep iterations of the Picard matrix "
                               "per application of the preconditioner"),
        "jfnk_picard": Key(int, 1000, "", lo=0, hi=100000,
                           doc="jfnk: most Picard iterations before the first Newton step, "
                               "and after the last where the Newton steps stop short"),
        "jfnk_newton_start": Key(float, 0.1, "", lo=0.0, hi=1.0,
                                 doc="jfnk: Newton starts once Picard has brought the "
                                     "residual to this fraction of its initial value"),
        "evp_iterations": Key(int, 5000, "", lo=1, hi=100000,
                              doc="most mevp / aevp iterations per half-step"),
        "evp_alpha": Key(float, 300.0, "", lo=1.0, hi=1e6,
                         doc="mevp: alpha = beta (stability needs alpha beta >> the "
                             "viscous stiffness zeta dt / (A M))"),
        "evp_alpha_min": Key(float, 5.0, "", lo=1.0, hi=1e6,
                             doc="aevp: the smallest per-cell alpha"),
        "residual_interval": Key(int, 10, "", lo=1, hi=100000,
                                 doc="mevp / aevp: check the residual every so many "
                                     "iterations"),
        "iterations": Key(int, 2000, "", lo=1, hi=100000,
                          doc="solver.method = 'picard' only: most picard iterations per "
                              "half-step (exactly so many, unchecked, when solver.tolerance "
                              "= 0): the key's old meaning, kept; its default was 2 before "
                              "jfnk became the default method"),
        "tolerance": Key(float, 1e-3, "", lo=0.0, hi=1.0, open_hi=True,
                         doc="a solve has converged when its scaled residual norm (m/s) is "
                             "at most this fraction of the one it started from (0: picard "
                             "runs solver.iterations unchecked; the other methods then stop "
                             "at solver.residual_floor)"),
        "residual_floor": Key(float, 1e-8, "m/s", lo=0.0, hi=1.0,
                              doc="a scaled residual norm at most this has converged whatever it "
                                  "started from (ice at rest starts at 0)"),
        "rigid_start": Key(str, "free_drift", choices=("free_drift", "previous"),
                           doc="where a checked picard or jfnk solve begins when no ice "
                               "cell deforms faster than delta_min (ice at rest): from "
                               "the free drift, or from the previous velocity "
                               "(solvers.RigidStart; see docs/solver.md)"),
        "stop_unconverged": Key(bool, False, doc="stop the run (exit 3, one line) at the first "
                                                 "solve that does not converge, instead of "
                                                 "a warning in run.log"),
        "p2g": Key(str, "auto", choices=("auto", "atomic", "serial", "tiles", "block"),
                   doc="P2G scatter: tiles (coloured), atomic, serial, or block (GPU "
                       "backends only: one thread block per 8 x 8 cells sums its "
                       "particles in shared memory, then one atomic add per cell; equal "
                       "to atomic to round-off, not bitwise deterministic); auto = the "
                       "fastest measured for the backend: atomic on GPUs (tiles when "
                       "solver.deterministic), on the CPU tiles from 1e5 particles and "
                       "serial below (which compiles one copy of the scatter instead of "
                       "four); see docs/performance.md"),
        "check_interval": Key(int, 10, "steps", lo=0, hi=100000,
                              doc="check the particles for NaN and for moves of more than "
                                  "solver.cfl_max cells every so many steps, and at each of "
                                  "the first so many (0 = never)"),
        "cfl_max": Key(float, 0.5, "cells", lo=0.0, hi=10.0, open_lo=True,
                       doc="largest particle move per step, in cells, before the run stops"),
        "deterministic": Key(bool, False, doc="bit-identical results across runs and "
                                              "thread counts on GPU backends too (the CPU "
                                              "always is, unless solver.p2g = 'atomic'): "
                                              "bins sorted by particle, P2G in a fixed "
                                              "order (also --deterministic); see "
                                              "docs/determinism.md"),
        "reorder_interval": Key(int, 10, "steps", lo=0, hi=100000,
                                doc="put the particle arrays into bin order every so many "
                                    "steps (0 = never)"),
        "lines": Key(str, "auto", choices=("auto", "blocks", "coalesced"),
                     doc="memory layout of the line sweeps (picard, and JFNK's "
                         "preconditioner): blocks of 8 x-lines per thread, each y-line's "
                         "scratch contiguous (the CPU's), or coalesced: one thread per line, "
                         "the y-lines' scratch interleaved so that neighbouring lines touch "
                         "neighbouring memory (a GPU's); auto = blocks on the CPU, coalesced "
                         "on GPU backends. Same results either way; see "
                         "docs/performance.md"),
    },
}


# The keys of one [[structure]] table (an array of tables: any number of structures, each
# with its ice load series loads_<name>.nc; taichi_ice.loads, docs/loads.md).  Densities
# and gravity come from [physics].
STRUCTURE: dict[str, Key] = {
    "name": Key(str, None, doc="required: the structure's name, unique, letters, digits and "
                               "_ . - (it names loads_<name>.nc)"),
    "kind": Key(str, None, choices=("vertical", "cone"),
                doc="required: vertical (ice crushing, ISO 19906:2010 A.8.2.4.3.3) or cone "
                    "(upward-breaking cone, ice failing in bending: structure.method)"),
    "x": Key(float, None, "m", doc="basin and arctic domains: position x (as output.series "
                                   "points: from the basin's south-west corner; EPSG:3413 "
                                   "on the Arctic)"),
    "y": Key(float, None, "m", doc="basin and arctic domains: position y"),
    "lon": Key(float, None, "degree_east", lo=-180.0, hi=360.0,
               doc="lonlat domains: position longitude"),
    "lat": Key(float, None, "degree_north", lo=-90.0, hi=90.0,
               doc="lonlat domains: position latitude"),
    "diameter": Key(float, 10.0, "m", lo=0.0, hi=500.0, open_lo=True,
                    doc="width at the waterline w: a vertical structure's width, a cone's "
                        "waterline diameter"),
    "method": Key(str, "croasdale", choices=("croasdale", "ralston"),
                  doc="cone: Croasdale & Cammaert (1994) as in ISO 19906:2010 A.8.2.4.4.2, "
                      "or Ralston (1977) as in IEC 61400-3:2009 Annex E"),
    "angle": Key(float, 60.0, "degree", lo=10.0, hi=80.0,
                 doc="cone: angle of the cone's surface from the horizontal"),
    "top_diameter": Key(float, 0.0, "m", lo=0.0, hi=500.0,
                        doc="cone, ralston: diameter at the top of the cone (below "
                            "structure.diameter)"),
    "friction": Key(float, 0.15, "1", lo=0.0, hi=1.0,
                    doc="ice-structure friction coefficient mu (cones and the lock-in "
                        "indicator's limits: mu < tan(angle) < 1/mu)"),
    "flexural_strength": Key(float, 0.6e6, "Pa", lo=1e4, hi=5e6,
                             doc="cone: flexural strength of the ice sigma_f (0.5-0.7 MPa "
                                 "typical of Bohai ice)"),
    "crushing_strength": Key(float, 1.8e6, "Pa", lo=1e5, hi=2e7,
                             doc="vertical: ice strength coefficient C_R of ISO 19906 "
                                 "A.8.2.4.3.3 (2.8 MPa Beaufort Sea, 2.4 MPa sub-Arctic, "
                                 "1.8 MPa temperate seas such as the Baltic and Bohai)"),
    "aspect_ratio": Key(bool, False, doc="vertical: add ISO 19906:2019's aspect-ratio term "
                                         "f_AR = exp(-w/3h) sqrt(1 + 5h/w) to the pressure"),
    "rideup": Key(float, None, "m", lo=0.0, hi=50.0,
                  doc="cone: ride-up height h_r (croasdale: height of the rubble on the "
                      "slope; ralston: thickness of the ice riding up); default: "
                      "structure.rideup_factor times the ice thickness"),
    "rideup_factor": Key(float, 3.0, "1", lo=0.0, hi=100.0,
                         doc="cone without structure.rideup: h_r = factor * ice thickness"),
    "porosity": Key(float, 0.3, "1", lo=0.0, hi=0.9, doc="cone, croasdale: rubble porosity e"),
    "rubble_angle": Key(float, 40.0, "degree", lo=1.0, hi=89.0,
                        doc="cone, croasdale: angle theta of the rubble pile's face (below "
                            "structure.angle)"),
    "rubble_friction_angle": Key(float, 45.0, "degree", lo=1.0, hi=89.0,
                                 doc="cone, croasdale: internal friction angle phi of the "
                                     "rubble"),
    "ice_friction": Key(float, 0.1, "1", lo=0.0, hi=1.0,
                        doc="cone, croasdale: ice-ice friction coefficient mu_i"),
    "cohesion": Key(float, 0.0, "Pa", lo=0.0, hi=1e6, doc="cone, croasdale: rubble cohesion c"),
    "youngs_modulus": Key(float, 5e9, "Pa", lo=1e8, hi=2e10,
                          doc="cone, croasdale: Young's modulus of the ice E"),
    "poisson": Key(float, 0.3, "1", lo=0.0, hi=0.5, open_hi=True,
                   doc="cone, croasdale: Poisson's ratio of the ice"),
    "breaking_length": Key(float, 5.0, "1", lo=1.0, hi=20.0,
                           doc="cone: the broken pieces' length in ice thicknesses c_b; the "
                               "breaking period is c_b h / v"),
    "natural_frequency": Key(float, None, "Hz", lo=0.0, hi=100.0, open_lo=True,
                             doc="optional: the structure's first natural frequency f_n; "
                                 "vertical: frequency lock-in indicator (Maattanen 1998); "
                                 "cone: breaking to natural frequency ratio"),
    "min_concentration": Key(float, 0.15, "1", lo=0.0, hi=1.0,
                             doc="no load where the sampled concentration is below this "
                                 "(open water)"),
    "min_speed": Key(float, 0.005, "m/s", lo=0.0, hi=1.0,
                     doc="no load where the sampled ice speed is below this (ice at rest)"),
}


FILE_KEYS = (("wind", "file"), ("wind", "perturbation"), ("current", "file"), ("ice", "file"),
             ("ocean", "bathymetry"), ("tide", "file"))
EDGES = ("west", "east", "south", "north")     # the names allowed in tide.open_boundary
