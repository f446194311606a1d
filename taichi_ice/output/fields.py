"""Output variables, described once, and the writers of a run directory.

:data:`FIELD_VARS` and :data:`PARTICLE_VARS` (and :data:`taichi_ice.output.points.SERIES_VARS`)
give each variable's unit, long name and CF standard name; the NetCDF writers, the
in-memory dataset of :func:`taichi_ice.run` and the pictures all read them from here.

Every file follows CF-1.8 (global attributes from :func:`global_attrs`; the README's
"Output format" lists the files): ``fields.nc`` on the grid (:class:`FieldSeries`),
``particles.nc`` the final particles (:func:`particles_dataset`), ``tracks.nc`` the
particles' trajectories, a CF discrete-sampling-geometry file (:class:`TrackSeries`).
Each is written through a temporary name and renamed, so a run killed at any moment --
SIGKILL included -- leaves every file whole: the previous version or the new one.  While a
run goes, each record of ``fields.nc`` and ``tracks.nc`` is a file of its own, combined at
the end (:mod:`taichi_ice.output.records`).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import xarray as xr

from ..config import EARTH_RADIUS
from .records import Layout, RecordStream, Writer

REFERENCES = ("Wang R., Ji S., Yue Q.: Modified PIC method for numerical simulation of sea "
              "ice dynamics; Hibler W. D. (1979) J. Phys. Oceanogr. 9, 815-846; Shen H. T., "
              "Su J., Liu L. (2000) J. Comput. Phys. 165, 752-770")

# name: (units, long_name, CF standard_name or "", optional dict of further attributes)
FIELD_VARS = {
    "thickness": ("m", "mean sea-ice thickness N h_i (ice volume per unit area)",
                  "sea_ice_thickness", {"cell_methods": "area: mean"}),
    "ice_thickness": ("m", "thickness of the ice-covered part h_i (thickness / "
                           "concentration)", ""),
    "concentration": ("1", "sea-ice concentration N", "sea_ice_area_fraction",
                      {"cell_methods": "area: mean"}),
    "u": ("m s-1", "sea-ice velocity, x-component, at cell centres", "sea_ice_x_velocity"),
    "v": ("m s-1", "sea-ice velocity, y-component, at cell centres", "sea_ice_y_velocity"),
    "mass": ("kg m-2", "sea-ice mass per unit area M", "sea_ice_amount",
             {"cell_methods": "area: mean"}),
    "strength": ("N m-1", "ice strength P of Eq. (2) as a stress resultant",
                 "compressive_strength_of_sea_ice"),
    "divergence": ("s-1", "divergence of the ice velocity e11 + e22",
                   "divergence_of_sea_ice_velocity"),
    "shear": ("s-1", "maximum shear strain rate sqrt((e11 - e22)^2 + 4 e12^2), the second "
                     "invariant of the strain rate",
              "maximum_over_coordinate_rotation_of_sea_ice_horizontal_shear_strain_rate"),
    "total_deformation": ("s-1", "total deformation rate sqrt(divergence^2 + shear^2)", ""),
}
ICE_FIELDS = tuple(FIELD_VARS)
# diagnostics stored in single precision (7 digits; halves their share of fields.nc)
SINGLE = ("strength", "divergence", "shear", "total_deformation")
OCEAN_VARS = {
    "ssh": ("m", "sea-surface elevation of the tide model",
            "sea_surface_height_above_mean_sea_level"),
    "u_ocean": ("m s-1", "depth-averaged current, x-component (eastward on a lonlat grid), "
                         "at cell centres", "sea_water_x_velocity"),
    "v_ocean": ("m s-1", "depth-averaged current, y-component (northward on a lonlat grid), "
                         "at cell centres", "sea_water_y_velocity"),
}
FIELD_VARS.update(OCEAN_VARS)

# per output record, over the momentum solves since the record before (taichi_ice/core/solvers.py)
SOLVER_VARS = {
    "solver_iterations": ("1", "most iterations of a momentum solve since the previous "
                               "record", ""),
    "solver_residual": ("1", "largest final residual norm of a momentum solve since the "
                             "previous record, relative to its initial residual", ""),
    "solver_unconverged": ("1", "momentum solves since the previous record that did not "
                                "reach solver.tolerance or solver.residual_floor", ""),
}
SOLVER_DTYPES = {"solver_iterations": "i4", "solver_residual": "f8",
                 "solver_unconverged": "i4"}

PARTICLE_VARS = {
    "x": ("m", "particle x position", "projection_x_coordinate"),
    "y": ("m", "particle y position", "projection_y_coordinate"),
    "u": ("m s-1", "particle velocity, x-component", "sea_ice_x_velocity"),
    "v": ("m s-1", "particle velocity, y-component", "sea_ice_y_velocity"),
    "mass": ("kg", "particle mass (constant)", ""),
    "ice_thickness": ("m", "particle ice thickness h_i", ""),
    "concentration": ("1", "particle concentration N", "sea_ice_area_fraction"),
    "smoothing_length": ("m", "SPH smoothing length l (Eq. 18)", ""),
    "density": ("kg m-2", "SPH areal mass density M (Eq. 17)", "sea_ice_amount"),
}
IDENT_ATTRS = {"units": "1", "long_name": "particle number at seeding (ident), the same in "
                                         "every file of the run"}
# the variables of tracks.nc sampled at every record (mass is one value per trajectory)
TRACK_VARS = ("x", "y", "u", "v", "ice_thickness", "concentration")

# on a lonlat grid the x/y components are eastward/northward
EASTWARD = {"sea_ice_x_velocity": "eastward_sea_ice_velocity",
            "sea_ice_y_velocity": "northward_sea_ice_velocity",
            "sea_water_x_velocity": "eastward_sea_water_velocity",
            "sea_water_y_velocity": "northward_sea_water_velocity"}


def _attrs(entry: tuple) -> dict:
    units, long_name, std = entry[:3]
    out = {"units": units, "long_name": long_name}
    if std:
        out["standard_name"] = std
    if len(entry) > 3:
        out.update(entry[3])
    return out


def global_attrs(cfg: dict, extra: dict | None = None) -> dict:
    """The global attributes of every output file of a run of ``cfg`` (CF-1.8 section
    2.6.2): ``Conventions``, ``title``, ``source`` (versions and backend), ``history``
    (UTC creation time, command line, versions), ``references``, ``comment`` (the case
    description, when there is one), ``arch``, ``fp`` and ``configuration`` (the resolved
    case as TOML, read back by ``taichi-ice render``); ``extra`` is added last.  Call after
    the backend is chosen."""
    import datetime as _dt
    import platform
    import shlex
    import sys

    import taichi as ti

    from .. import __version__, backend
    from ..config import to_toml
    state = backend.current()
    arch, fp = state.get("arch", ""), state.get("fp", "")
    taichi = ".".join(map(str, ti.__version__))
    argv = list(sys.argv) if sys.argv and sys.argv[0] else ["python"]
    argv[0] = ("python -m taichi_ice" if argv[0].endswith("__main__.py")
               else Path(argv[0]).name)
    command = " ".join([argv[0], shlex.join(argv[1:])]).strip()
    now = _dt.datetime.now(_dt.timezone.utc)
    out = {
        "Conventions": "CF-1.8",
        "title": f"taichi_ice run of case '{cfg['case']['name']}'",
        "source": f"taichi_ice {__version__} (modified PIC sea-ice dynamics, Wang, Ji & Yue), "
                  f"taichi {taichi}, {arch} {fp}",
        "history": f"{now:%Y-%m-%dT%H:%M:%SZ} {command} (taichi_ice {__version__}, taichi "
                   f"{taichi}, numpy {np.__version__}, xarray {xr.__version__}, python "
                   f"{platform.python_version()}; {arch} {fp})",
        "references": REFERENCES,
        "arch": arch, "fp": fp,
        "configuration": to_toml(cfg),
    }
    if cfg["case"]["description"]:
        out["comment"] = cfg["case"]["description"]
    out.update(extra or {})
    return out


def continued_attrs(attrs: dict, old_history: str) -> dict:
    """``attrs`` for a file that continues one whose history was ``old_history``: the old
    lines, then the new one (CF: one line per program that touched the file)."""
    new = attrs.get("history", "")
    if not old_history:
        return dict(attrs)
    if not new or old_history == new or old_history.endswith("\n" + new):
        return {**attrs, "history": old_history}
    return {**attrs, "history": old_history.rstrip("\n") + "\n" + new}


def solver_names(model) -> tuple:
    """The per-record solver diagnostics of a model (none without a momentum solve)."""
    return tuple(SOLVER_VARS) if getattr(model, "solver", None) is not None else ()


def solver_record(model) -> dict:
    """The solver diagnostics of the window since the previous record (which starts
    again), for :meth:`FieldSeries.append`."""
    if not solver_names(model):
        return {}
    from ..core.solvers import take_window
    w = take_window(model.solver_stats)
    return {"solver_iterations": w["iterations_max"], "solver_residual": w["relative_max"],
            "solver_unconverged": w["unconverged"]}


def dims_of(model) -> tuple:
    """(y-dim, x-dim) names: (lat, lon) on a longitude-latitude grid, else (y, x)."""
    return ("lat", "lon") if model.cfg["domain"]["kind"] == "lonlat" else ("y", "x")


def time_attrs(model) -> dict:
    """CF time units: seconds since the calendar start (UTC) when the case has one
    (``time.start``; xarray decodes it to dates).  Without a calendar, time is a duration
    in ``s`` since the start of the run: CF has no time coordinate without a reference
    date, so it carries neither ``standard_name: time`` nor ``axis: T`` (xarray leaves it
    as plain seconds)."""
    if model.start is None:
        return {"units": "s", "long_name": "time since the start of the run",
                "comment": "the case has no calendar (time.start): seconds of simulated "
                           "time, no dates"}
    import datetime as _dt
    utc = model.start.astimezone(_dt.timezone.utc)
    return {"units": f"seconds since {utc:%Y-%m-%d %H:%M:%S}", "calendar": "standard",
            "long_name": "time", "standard_name": "time", "axis": "T",
            "comment": f"the run starts at {model.start.isoformat()} (time.start)"}


def var_attrs(model, entry: tuple) -> dict:
    """A variable's attributes on this model's grid: eastward/northward standard names on a
    lonlat grid, the EPSG:3413 grid mapping on the Arctic one."""
    a = _attrs(entry)
    kind = model.cfg["domain"]["kind"]
    if kind == "lonlat" and a.get("standard_name") in EASTWARD:
        a["standard_name"] = EASTWARD[a["standard_name"]]
    if kind == "arctic":
        a["grid_mapping"] = "crs"
    return a


def deformation(model) -> tuple[np.ndarray, np.ndarray]:
    """Divergence and maximum shear strain rate at the cell centres (1/s), (nx, ny) each,
    from the model's current velocities (a kernel: :func:`rheology.deformation_rates`)."""
    from ..core.kernels import rheology
    g = model.grid
    rheology.deformation_rates(g, g.out_divergence, g.out_shear)
    return g.out_divergence.to_numpy(), g.out_shear.to_numpy()


def grid_snapshot(model) -> dict[str, np.ndarray]:
    """The model's cell-centre fields, each (ny, nx) -- y first, as plotted and as
    NetCDF readers expect."""
    g = model.grid
    raw = {}
    if model.ice_enabled:
        u, v = g.cell_velocity()
        raw.update({
            "thickness": g.thickness.to_numpy(),
            "ice_thickness": g.ice_thickness.to_numpy(),
            "concentration": g.concentration.to_numpy(),
            "u": u, "v": v,
            "mass": g.mass.to_numpy(),
            "strength": g.pressure.to_numpy(),
        })
        div, shear = deformation(model)
        raw.update({"divergence": div, "shear": shear,
                    "total_deformation": np.hypot(div, shear)})
    if model.tide is not None:
        uo, vo = model.tide.cell_velocity()
        raw.update({"ssh": model.tide.eta.to_numpy(), "u_ocean": uo, "v_ocean": vo})
    return {k: np.ascontiguousarray(a.T) for k, a in raw.items()}


# EPSG:3413 as a CF grid mapping (NSIDC Sea Ice Polar Stereographic North); crs_wkt added
# from pyproj by crs_attrs()
EPSG3413 = {"grid_mapping_name": "polar_stereographic",
            "straight_vertical_longitude_from_pole": -45.0,
            "latitude_of_projection_origin": 90.0, "standard_parallel": 70.0,
            "false_easting": 0.0, "false_northing": 0.0,
            "semi_major_axis": 6378137.0, "inverse_flattening": 298.257223563,
            "projected_crs_name": "WGS 84 / NSIDC Sea Ice Polar Stereographic North",
            "geographic_crs_name": "WGS 84",
            "horizontal_datum_name": "World Geodetic System 1984",
            "reference_ellipsoid_name": "WGS 84", "prime_meridian_name": "Greenwich",
            "longitude_of_prime_meridian": 0.0,
            "long_name": "EPSG:3413 polar stereographic projection of x and y"}


def crs_attrs() -> dict:
    """The ``crs`` grid-mapping variable's attributes for the Arctic grid."""
    from pyproj import CRS

    from ..domain.arctic import CRS_MODEL
    return {**EPSG3413, "crs_wkt": CRS(CRS_MODEL).to_wkt()}


def lonlat_of(model, x, y):
    """(lon, lat) in degrees of projected positions (the fields' x, y), or None for a
    basin, which has no geography."""
    kind = model.cfg["domain"]["kind"]
    if kind == "lonlat":
        return model.geography.to_lonlat(x, y)
    if kind == "arctic":
        from ..domain.arctic import lonlat
        return lonlat(x, y)
    return None


def position_attrs(model, what: str) -> dict:
    """Attributes of the ``x``, ``y`` (and, on a geographic grid, ``lon``, ``lat``) of
    positions that are not the grid's axes -- particles, points -- named ``what``: EPSG:3413
    projection coordinates for the Arctic; on a lonlat grid the kernels' plane (longitude
    scaled to metres along the middle latitude); metres from the south-west corner of a
    basin (an idealised plane: no projection)."""
    kind = model.cfg["domain"]["kind"]
    out = {"x": {"units": "m", "long_name": f"{what} x"},
           "y": {"units": "m", "long_name": f"{what} y"}}
    if kind == "arctic":
        for k in "xy":
            out[k]["standard_name"] = f"projection_{k}_coordinate"
            out[k]["long_name"] += " (EPSG:3413)"
    elif kind == "lonlat":
        out["x"]["long_name"] += (": longitude scaled to metres along the domain's middle "
                                  "latitude")
        out["y"]["long_name"] += ": metres north of the domain's south edge"
    else:
        for k in "xy":
            out[k]["long_name"] += " from the basin's south-west corner"
    if kind in ("arctic", "lonlat"):
        out["lon"] = {"units": "degrees_east", "standard_name": "longitude",
                      "long_name": f"{what} longitude"}
        out["lat"] = {"units": "degrees_north", "standard_name": "latitude",
                      "long_name": f"{what} latitude"}
    return out


def static_fields(model) -> dict:
    """Time-independent variables of ``fields.nc``: ``land_mask`` for every case, ``depth``
    with the tide model.  On the lonlat and Arctic grids, whose cells differ in area, also
    ``land_fraction`` (the 1 km coastline's share of each cell, of which ``land_mask`` is
    the cells above one half), ``cell_area`` (m2, named by every field's
    ``cell_measures``) and CF cell bounds: on a lonlat grid ``lon_bnds``, ``lat_bnds`` of
    the axes; on the Arctic grid ``x_bnds``, ``y_bnds`` and the 2-D ``lon``, ``lat`` with
    their corners ``lon_bnds``, ``lat_bnds`` (y, x, vertices), and the ``crs`` grid
    mapping.  A basin has none of these: its cells are equal dx dy rectangles, wholly land
    or water as the case sets them (``land_mask``).  Each entry is (dims, values, attrs)."""
    dims = dims_of(model)
    kind = model.cfg["domain"]["kind"]
    out = {"land_mask": (dims, model.land_mask.T.astype(np.int8),
                         {"units": "1", "long_name": "land mask: 1 on land, 0 water",
                          "standard_name": "land_binary_mask",
                          "flag_values": np.array([0, 1], np.int8),
                          "flag_meanings": "water land"})}
    geo = model.geography
    if kind in ("arctic", "lonlat"):
        out["land_fraction"] = (dims, geo.land_fraction.T, {
            "units": "1", "long_name": "fraction of the cell that is land in the 1 km GLOBE "
                                       "land/ocean mask (global-land-mask)",
            "standard_name": "land_area_fraction", "comment": LAND_FRACTION_COMMENT[kind]})
    if model.tide is not None:
        out["depth"] = (dims, model.tide.depth_np.T,
                        {"units": "m", "long_name": "still-water depth of the tide model "
                                                    "(0 on land)",
                         "standard_name": "sea_floor_depth_below_mean_sea_level"})
    if kind in ("arctic", "lonlat"):
        for a in out.values():
            a[2]["cell_measures"] = "area: cell_area"
        out["cell_area"] = (dims, geo.cell_area.T, {
            "units": "m2", "standard_name": "cell_area",
            "long_name": CELL_AREA_LONG_NAME[kind]})
    if kind == "lonlat":
        out["lon_bnds"] = (("lon", "bnds"), geo.lon_bnds, {})
        out["lat_bnds"] = (("lat", "bnds"), geo.lat_bnds, {})
    if kind == "arctic":
        bounds = geo.bounds()
        out["x_bnds"] = (("x", "bnds"), bounds["x_bnds"], {})
        out["y_bnds"] = (("y", "bnds"), bounds["y_bnds"], {})
        out["lon"] = (("y", "x"), geo.lon.T, {"units": "degrees_east", "long_name": "longitude",
                                              "standard_name": "longitude",
                                              "bounds": "lon_bnds"})
        out["lat"] = (("y", "x"), geo.lat.T, {"units": "degrees_north", "long_name": "latitude",
                                              "standard_name": "latitude",
                                              "bounds": "lat_bnds"})
        for name in ("lon_bnds", "lat_bnds"):          # corners counter-clockwise
            out[name] = (("y", "x", "vertices"), bounds[name].transpose(1, 0, 2), {})
        out["crs"] = ((), np.int32(0), crs_attrs())
        for name in ("land_mask", "land_fraction", "depth", "cell_area"):
            if name in out:
                out[name][2]["grid_mapping"] = "crs"
    return out


LAND_FRACTION_COMMENT = {
    "arctic": "the share of points about 1 km apart (at least 5 x 5 a cell) that fall on "
              "land; land_mask is 1 where it is above 0.5 (taichi_ice.domain.arctic.land_fraction)",
    "lonlat": "the share of 5 x 5 points in each cell that fall on land; land_mask is 1 "
              "where it is above 0.5, and also on tidal flats shallower than "
              "ocean.dry_depth and on water not joined to the open boundary "
              "(taichi_ice.domain.lonlat.land_fraction)",
}
CELL_AREA_LONG_NAME = {
    "arctic": "area of the cell on the WGS 84 ellipsoid",
    "lonlat": f"area of the cell on the model's sphere (radius {EARTH_RADIUS:g} m)",
}


def field_attrs(model, name: str, static: dict) -> dict:
    """A time-dependent variable's attributes in ``fields.nc``: :func:`var_attrs`, the 2-D
    ``lat lon`` as its coordinates on the Arctic grid, and ``cell_measures`` where the
    static fields have a ``cell_area``."""
    a = var_attrs(model, FIELD_VARS[name])
    if model.cfg["domain"]["kind"] == "arctic":
        a["coordinates"] = "lat lon"
    if "cell_area" in static:
        a["cell_measures"] = "area: cell_area"
    return a


def axes(model) -> dict:
    """Cell-centre coordinates: projected metres (EPSG:3413 for the Arctic), from the
    domain's south-west corner for a basin; degrees for a lonlat grid."""
    g = model.grid
    if model.cfg["domain"]["kind"] == "lonlat":
        return {"lon": model.geography.lon, "lat": model.geography.lat}
    return {"x": g.x_centres() + g.x_origin, "y": g.y_centres() + g.y_origin}


AXIS_ATTRS = {
    "x": {"units": "m", "long_name": "x of cell centres",
          "standard_name": "projection_x_coordinate", "axis": "X"},
    "y": {"units": "m", "long_name": "y of cell centres",
          "standard_name": "projection_y_coordinate", "axis": "Y"},
    "lon": {"units": "degrees_east", "long_name": "longitude of cell centres",
            "standard_name": "longitude", "axis": "X"},
    "lat": {"units": "degrees_north", "long_name": "latitude of cell centres",
            "standard_name": "latitude", "axis": "Y"},
}


def axis_attrs(model, name: str) -> dict:
    """A grid axis' attributes: :data:`AXIS_ATTRS`, but a basin's x and y are metres on an
    idealised plane, not projection coordinates; on the lonlat and Arctic grids an axis
    names its cell bounds (``<name>_bnds``, :func:`static_fields`)."""
    a = dict(AXIS_ATTRS[name])
    kind = model.cfg["domain"]["kind"]
    if kind == "basin":
        del a["standard_name"]
        a["long_name"] += " from the basin's south-west corner"
    else:
        a["bounds"] = f"{name}_bnds"
    return a


# compression of the time-dependent variables (zlib with byte shuffle, which every NetCDF4
# reader has): on the Hunke box's fields level 1 writes 1.9x faster than level 4 for files
# 6 % larger (tools/output_bench.py --levels; README "Output format"); tiles of at most
# TILE x TILE cells per record, in equal parts (tile())
COMPLEVEL = 1
TILE = 512


def tile(n: int) -> int:
    """The chunk length of an axis of ``n`` cells: at most :data:`TILE`, in equal parts
    (no chunk mostly past the edge: HDF5 stores every chunk whole)."""
    parts = -(-n // TILE)
    return -(-n // parts)


def field_names(model, chosen: str = "") -> tuple:
    """The time-dependent variables of a model's fields -- ice and/or ocean -- or those of
    them named in ``chosen`` (``output.fields``: comma-separated; empty: all)."""
    names = ICE_FIELDS if model.ice_enabled else ()
    names += tuple(OCEAN_VARS) if model.tide is not None else ()
    if not chosen.strip():
        return names
    from ..config import ConfigError
    want = [w.strip() for w in chosen.split(",") if w.strip()]
    bad = [w for w in want if w not in names]
    if bad or len(set(want)) != len(want):
        raise ConfigError(f"key 'output.fields' = {chosen!r}: "
                          + (f"{', '.join(bad)} is not written by this case" if bad
                             else "a name is repeated")
                          + "; allowed: distinct names, comma-separated, of " + ", ".join(names))
    return tuple(n for n in names if n in want)          # the file's order


class FieldLayout(Layout):
    """``fields.nc`` and its record files: (time, y, x) variables -- (time, lat, lon) on a
    lonlat grid -- chunked one record by tiles of :data:`TILE` cells, zlib-compressed, with
    the grid's axes and static fields (:func:`static_fields`)."""

    def __init__(self, model, names: tuple):
        self.model = model
        self.axes = axes(model)
        self.dims = dims_of(model)
        self.names = names
        self.scalars = solver_names(model)
        self.time_attrs = time_attrs(model)
        self.static = static_fields(model)
        self.geographic = model.cfg["domain"]["kind"] == "arctic"
        self.shape = tuple(len(self.axes[d]) for d in self.dims)

    def check(self, nc, path: Path) -> None:
        for k in self.names:
            if k not in nc.variables or nc[k].shape[1:] != self.shape:
                raise ValueError(f"{path}: no variable {k} of shape {self.shape}; it is not "
                                 "the output of this run")

    def static_in(self, first: bool) -> dict:
        """The static fields a file holds: all in the series' first file (record 0, or
        the combined ``fields.nc``); a later record file leaves out those that are a
        grid's worth of values and no field's coordinate -- ``land_fraction``,
        ``cell_area`` and the Arctic grid's corners, 10 values a cell, which tripled
        an Arctic record -- and names ``cell_area`` in ``external_variables`` (CF 2.6.3)."""
        if first:
            return self.static
        grid = set(self.dims)
        return {k: v for k, v in self.static.items()
                if not (grid <= set(v[0]) and k not in ("lon", "lat", "land_mask", "depth"))}

    def create(self, nc, attrs: dict, first: bool = True) -> None:
        static = self.static_in(first)
        gone = [k for k in self.static if k not in static]
        if "cell_area" in gone:
            attrs = {**attrs, "external_variables": "cell_area"}
        nc.setncatts(attrs)
        nc.createDimension("time", None)
        for name in self.dims:
            nc.createDimension(name, len(self.axes[name]))
        for dims, vals, _ in static.values():     # the bounds' bnds, vertices
            for name, n in zip(dims, np.shape(vals)):
                if name not in nc.dimensions:
                    nc.createDimension(name, n)
        for name in self.dims:
            var = nc.createVariable(name, "f8", (name,))
            var.setncatts(axis_attrs(self.model, name))
            var[:] = self.axes[name]
        t = nc.createVariable("time", "f8", ("time",))
        t.setncatts(self.time_attrs)
        for name, (dims, vals, vattrs) in static.items():
            if vattrs.get("bounds") in gone:
                vattrs = {k: v for k, v in vattrs.items() if k != "bounds"}
            var = nc.createVariable(name, np.asarray(vals).dtype, dims, zlib=bool(dims),
                                    complevel=COMPLEVEL, shuffle=True)
            var.setncatts({**vattrs, "coordinates": "lat lon"}
                          if self.geographic and dims == ("y", "x") and name not in
                          ("lon", "lat") else vattrs)
            var[...] = vals
        chunks = (1,) + tuple(tile(n) for n in self.shape)
        for name in self.names:
            var = nc.createVariable(name, "f4" if name in SINGLE else "f8",
                                    ("time",) + self.dims, zlib=COMPLEVEL > 0,
                                    complevel=COMPLEVEL, shuffle=True, chunksizes=chunks)
            var.setncatts(field_attrs(self.model, name, self.static))
        for name in self.scalars:
            var = nc.createVariable(name, SOLVER_DTYPES[name], ("time",))
            var.setncatts(_attrs(SOLVER_VARS[name]))

    def put(self, nc, k: int, rec: dict) -> None:
        nc["time"][k] = rec["time"]
        for name in self.names + self.scalars:
            nc[name][k] = rec[name]

    def get(self, nc, k: int) -> dict:
        rec = {"time": float(nc["time"][k])}
        for name in self.names:
            rec[name] = nc[name][k]
        for name in self.scalars:                  # (absent from a run's older files)
            rec[name] = nc[name][k] if name in nc.variables else 0
        return rec


class _Series:
    """What the fields and the tracks share: records to a :class:`RecordStream` of the run
    directory through a :class:`Writer`, or to memory without one."""

    stem = ""

    def _start(self, out, attrs: dict, keep_until, writer, expect) -> None:
        self.writer = writer or Writer()
        self.memory: list[dict] | None = None
        self.stream = None
        if out is None:
            self.memory = []
        else:
            self.stream = RecordStream(out, self.stem, self.layout, attrs, keep_until,
                                       expect)
        self.written = self.count        # records handed to the writer (restart files)

    @property
    def count(self) -> int:
        return self.stream.count if self.stream is not None else len(self.memory)

    def write(self, rec: dict) -> None:
        """Write a record (:meth:`record`'s) -- a file of its own, or into memory."""
        if self.stream is not None:
            stream = self.stream
            self.writer.submit(lambda: stream.append(rec))
        else:
            self.memory.append(rec)
        self.written += 1

    def finish(self) -> Path | None:
        """Combine the record files into ``<stem>.nc`` after the writes before it; its
        path (None in memory)."""
        if self.stream is None:
            return None
        self.writer.submit(self.stream.combine)
        self.writer.flush()
        return self.stream.base


class FieldSeries(_Series):
    """Field snapshots on (time, y, x) -- (time, lat, lon) on a lonlat grid: with a run
    directory ``out``, each :meth:`append` writes a record file and :meth:`finish` combines
    them into ``fields.nc`` (:mod:`taichi_ice.output.records`); without one, the records are kept
    in memory (:meth:`dataset`).

    Parameters
    ----------
    model : the model whose grid is recorded.
    out : the run directory, or None to keep the records in memory only.
    attrs : global attributes (:func:`global_attrs`).
    keep_until : when resuming a run (s): the records of the run directory at times up to
        ``keep_until`` are kept, so that appends continue the series without repeating or
        losing an output time; later records are removed.
    names : the variables written (default: :func:`field_names`).
    """

    stem = "fields"

    def __init__(self, model, out: Path | None, attrs: dict,
                 keep_until: float | None = None, names: tuple | None = None,
                 writer: Writer | None = None, expect: int | None = None):
        self.model = model
        self.layout = FieldLayout(model, names if names is not None else field_names(model))
        self.names, self.scalars = self.layout.names, self.layout.scalars
        self._start(out, attrs, keep_until, writer, expect)
        self.attrs = dict(self.stream.attrs if self.stream is not None else attrs)

    def record(self, time: float, snap: dict[str, np.ndarray]) -> dict:
        """The record of ``snap`` at ``time``: its variables of this file, the solver
        diagnostics (0 if not given)."""
        rec = {"time": float(time)}
        rec.update({k: snap[k] for k in self.names})
        rec.update({k: snap.get(k, 0) for k in self.scalars})
        return rec

    def append(self, time: float, snap: dict[str, np.ndarray]) -> None:
        self.write(self.record(time, snap))

    def dataset(self) -> xr.Dataset:
        """The records in memory as the file would hold them, before CF decoding."""
        dims = ("time",) + self.layout.dims
        lay, recs = self.layout, self.memory or []
        empty = {k: np.zeros((0,) + lay.shape, "f4" if k in SINGLE else "f8")
                 for k in lay.names}
        data = {k: (dims, np.stack([r[k] for r in recs]).astype(
                    "f4" if k in SINGLE else "f8") if recs else empty[k],
                    field_attrs(self.model, k, lay.static))
                for k in lay.names}
        data.update({k: (("time",), np.asarray([r[k] for r in recs], dtype=SOLVER_DTYPES[k]),
                         _attrs(SOLVER_VARS[k])) for k in lay.scalars})
        data.update({k: v for k, v in lay.static.items()
                     if not (lay.geographic and k in ("lon", "lat"))})
        coords = {"time": ("time", np.array([r["time"] for r in recs], float),
                           dict(lay.time_attrs))}
        coords.update({d: (d, lay.axes[d], axis_attrs(self.model, d)) for d in lay.dims})
        if lay.geographic:
            coords.update({k: v for k, v in lay.static.items() if k in ("lon", "lat")})
        return xr.Dataset(data, coords=coords, attrs=self.attrs)


class TrackLayout(Layout):
    """``tracks.nc`` and its record files: CF-1.8 trajectories (appendix H.4.1), dimension
    ``trajectory`` (the coordinate is the particle's ``ident``, ``cf_role =
    "trajectory_id"``) by ``obs``, ``mass`` per trajectory."""

    dim = "obs"

    def __init__(self, model, idents: np.ndarray, mass: np.ndarray):
        self.model = model
        self.kind = model.cfg["domain"]["kind"]
        self.idents, self.mass = idents, mass
        self.n = len(idents)
        self.time_attrs = time_attrs(model)
        self.pos_attrs = position_attrs(model, "particle")
        self.names = TRACK_VARS + (("lon", "lat") if "lon" in self.pos_attrs else ())

    def attrs_of(self, name: str) -> dict:
        if name in self.pos_attrs:
            return dict(self.pos_attrs[name])
        a = var_attrs(self.model, PARTICLE_VARS[name])
        if name == "mass":                 # one value per trajectory: no place, no mapping
            a.pop("grid_mapping", None)
        return a

    def coordinates(self) -> str:
        """The spatiotemporal coordinates of the data: lat, lon where there are degrees."""
        return "time lat lon" if "lon" in self.pos_attrs else "time y x"

    def check(self, nc, path: Path) -> None:
        have = nc.dimensions["trajectory"].size
        if have != self.n:
            raise ValueError(f"{path}: {have} trajectories, the run writes {self.n}; it is not "
                             "the output of this run")

    def times(self, nc) -> np.ndarray:
        t = np.asarray(nc["time"][:], float)               # (trajectory, obs)
        return t[0] if len(t) else np.zeros(t.shape[1])

    def create(self, nc, attrs: dict, first: bool = True) -> None:
        nc.setncatts({**attrs, "featureType": "trajectory"})
        nc.createDimension("trajectory", self.n)
        nc.createDimension("obs", None)
        ident = nc.createVariable("trajectory", "i4", ("trajectory",))
        ident.setncatts({**IDENT_ATTRS, "cf_role": "trajectory_id"})
        ident[:] = self.idents
        chunks = (max(1, min(self.n, 1 << 20)), 1)
        t = nc.createVariable("time", "f8", ("trajectory", "obs"), zlib=True, complevel=1,
                              shuffle=True, chunksizes=chunks)
        t.setncatts(self.time_attrs)
        mass = nc.createVariable("mass", "f8", ("trajectory",), zlib=True, complevel=1)
        mass.setncatts(self.attrs_of("mass"))
        mass[:] = self.mass
        for name in self.names:
            var = nc.createVariable(name, "f8" if name in ("x", "y", "lon", "lat") else "f4",
                                    ("trajectory", "obs"), zlib=COMPLEVEL > 0,
                                    complevel=COMPLEVEL, shuffle=True, chunksizes=chunks)
            a = self.attrs_of(name)
            if name not in self.coordinates().split():
                a["coordinates"] = self.coordinates()
            var.setncatts(a)
        if self.kind == "arctic":
            crs = nc.createVariable("crs", "i4", ())
            crs.setncatts(crs_attrs())

    def put(self, nc, k: int, rec: dict) -> None:
        nc["time"][:, k] = rec["time"]
        for name in self.names:
            nc[name][:, k] = rec[name]

    def get(self, nc, k: int) -> dict:
        rec = {"time": float(nc["time"][0, k])}
        for name in self.names:
            rec[name] = nc[name][:, k]
        return rec


class TrackSeries(_Series):
    """Particle trajectories, ``tracks.nc`` (:class:`TrackLayout`): every ``stride``-th
    particle by ident (``output.particle_stride``), a record per :meth:`append` -- a record
    file with a run directory (:mod:`taichi_ice.output.records`; :meth:`finish` combines them),
    else in memory.

    Parameters
    ----------
    model : the model whose particles are followed.
    out : the run directory, or None to keep the records in memory (:meth:`dataset`).
    attrs : global attributes (:func:`global_attrs`).
    keep_until : when resuming a run (s): the records at times up to ``keep_until`` are
        kept, later ones removed.
    stride : follow particles 0, stride, 2 stride, ... (by ident).
    """

    stem = "tracks"

    def __init__(self, model, out: Path | None, attrs: dict,
                 keep_until: float | None = None, stride: int = 1,
                 writer: Writer | None = None, expect: int | None = None):
        self.model = model
        self.stride = int(stride)
        n = model.particles.n
        idents = np.arange(0, n, self.stride, dtype=np.int32)
        mass = model.particles.to_numpy(("mass",))["mass"][::self.stride]
        self.layout = TrackLayout(model, idents, mass)
        self.n, self.names = self.layout.n, self.layout.names
        self._start(out, attrs, keep_until, writer, expect)
        self.attrs = {**(self.stream.attrs if self.stream is not None else attrs),
                      "featureType": "trajectory"}

    def record(self, time: float) -> dict:
        """The followed particles now."""
        state = particle_state(self.model, TRACK_VARS)
        rec = {k: np.ascontiguousarray(state[k][::self.stride]) for k in self.names}
        rec["time"] = float(time)
        return rec

    def append(self, time: float) -> None:
        self.write(self.record(time))

    def dataset(self) -> xr.Dataset:
        """The records in memory as the file would hold them, before CF decoding."""
        lay, recs = self.layout, self.memory or []
        dims = ("trajectory", "obs")
        pos = lay.coordinates().split()[1:]            # as in the file

        def stack(k):
            dtype = "f8" if k in ("x", "y", "lon", "lat") else "f4"
            if not recs:
                return np.zeros((lay.n, 0), dtype)
            return np.stack([r[k] for r in recs], axis=1).astype(dtype)
        times = np.broadcast_to(np.array([r["time"] for r in recs], float),
                                (lay.n, len(recs))).copy()
        coords = {"trajectory": ("trajectory", lay.idents,
                                 {**IDENT_ATTRS, "cf_role": "trajectory_id"}),
                  "time": (dims, times, dict(lay.time_attrs))}
        coords.update({k: (dims, stack(k), lay.attrs_of(k)) for k in pos})
        data = {k: (dims, stack(k), {**lay.attrs_of(k), "coordinates": lay.coordinates()})
                for k in lay.names if k not in pos}
        data["mass"] = (("trajectory",), lay.mass, lay.attrs_of("mass"))
        if lay.kind == "arctic":
            data["crs"] = ((), np.int32(0), crs_attrs())
        return xr.Dataset(data, coords=coords, attrs=self.attrs)


def particle_state(model, names=None) -> dict[str, np.ndarray]:
    """The particles now, in seeding order: ``names`` (default
    :data:`taichi_ice.core.particles.Particles.NAMES`), with ``x``, ``y`` in the fields'
    coordinates and, on a geographic grid, ``lon``, ``lat``."""
    p = model.particles
    d = p.to_numpy() if names is None else p.to_numpy(names)
    d["x"] = d["x"] + model.grid.x_origin
    d["y"] = d["y"] + model.grid.y_origin
    ll = lonlat_of(model, d["x"], d["y"])
    if ll is not None:
        d["lon"], d["lat"] = (np.asarray(a, float) for a in ll)
    return d


def particles_dataset(model, attrs: dict) -> xr.Dataset:
    """The particles at the model's time on dimension ``particle`` (in seeding order: the
    coordinate ``particle`` is the ``ident``), with a scalar ``time`` coordinate and the
    positions ``x``, ``y`` in the fields' coordinates (and ``lon``, ``lat`` on a
    geographic grid) as coordinates."""
    data = particle_state(model)
    pos = position_attrs(model, "particle")
    coords = {"particle": ("particle", np.arange(model.particles.n, dtype=np.int32),
                           dict(IDENT_ATTRS)),
              "time": ((), float(model.time), time_attrs(model))}
    coords.update({k: (("particle",), data[k], a) for k, a in pos.items()})
    out = {k: (("particle",), data[k], var_attrs(model, e))
           for k, e in PARTICLE_VARS.items() if k not in pos}
    if model.cfg["domain"]["kind"] == "arctic":
        out["crs"] = ((), np.int32(0), crs_attrs())
    return without_coordinates(xr.Dataset(out, coords=coords, attrs=dict(attrs)))


def without_coordinates(ds: xr.Dataset) -> xr.Dataset:
    """Keep xarray from giving dimensionless data variables (the ``crs`` grid mapping,
    a station's x and y) a ``coordinates`` attribute when written."""
    for name, var in ds.data_vars.items():
        if not var.dims:
            ds[name].encoding["coordinates"] = None
    return ds


def write_netcdf(path: Path, ds: xr.Dataset) -> None:
    """Write ``ds`` through a temporary name and a rename, so the file is whole or absent
    (the previous version); float variables without missing values get no
    ``_FillValue``."""
    path = Path(path)
    enc = {k: {"_FillValue": None} for k, v in ds.variables.items()
           if v.dtype.kind == "f" and not np.isnan(v.values).any()}
    tmp = path.with_name(path.name + ".tmp")
    try:
        ds.to_netcdf(tmp, format="NETCDF4", encoding=enc)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


write_particles = write_netcdf


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write a file through a temporary name and rename, so it is whole or absent."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_summary(path: Path, summary: dict) -> None:
    atomic_write_bytes(path, (json.dumps(summary, indent=2) + "\n").encode())
