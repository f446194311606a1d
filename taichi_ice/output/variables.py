"""The output variables, described once, and the description of a run's files.

:data:`FIELD_VARS` and :data:`PARTICLE_VARS` (and :data:`taichi_ice.output.points.SERIES_VARS`)
give each variable's unit, long name and CF standard name; the NetCDF writers
(:mod:`taichi_ice.output.fields`, :mod:`taichi_ice.output.points`), the in-memory dataset of
:func:`taichi_ice.run` and the pictures all read them from here.  So do the files'
attributes and coordinates, built here and written elsewhere: the CF-1.8 global attributes
(:func:`global_attrs`, :func:`continued_attrs`), time (:func:`time_attrs`), the grid's axes
(:func:`axes`, :func:`axis_attrs`), positions off the grid (:func:`position_attrs`,
:func:`lonlat_of`), the EPSG:3413 grid mapping (:func:`crs_attrs`), the static fields of
``fields.nc`` (:func:`static_fields`) and the variables a case writes (:func:`field_names`).

The variables themselves, as data, are in :mod:`taichi_ice.output.registry`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import EARTH_RADIUS
from ..domain.base import domain_of
from .registry import (EASTWARD, FIELD_VARS, FILL_VALUE, ICE_FIELDS, ICE_ONLY,
                       ICE_ONLY_COMMENT, ICE_PRESENT, OCEAN_VARS, REFERENCES, SIMIP_VARS,
                       SOLVER_VARS)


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
    import xarray as xr

    from .. import backend
    from .._version import __version__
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


def dims_of(model) -> tuple:
    """(y-dim, x-dim) names: (lat, lon) on a longitude-latitude grid, else (y, x)."""
    return domain_of(model).dims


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
    dom = domain_of(model)
    if dom.eastward and a.get("standard_name") in EASTWARD:
        a["standard_name"] = EASTWARD[a["standard_name"]]
    if dom.grid_mapping:
        a["grid_mapping"] = dom.grid_mapping
    return a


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
    return domain_of(model).lonlat_of(x, y)


def position_attrs(model, what: str) -> dict:
    """Attributes of the ``x``, ``y`` (and, on a geographic grid, ``lon``, ``lat``) of
    positions that are not the grid's axes -- particles, points -- named ``what``: EPSG:3413
    projection coordinates for the Arctic; on a lonlat grid the kernels' plane (longitude
    scaled to metres along the middle latitude); metres from the south-west corner of a
    basin (an idealised plane: no projection)."""
    dom = domain_of(model)
    out = {"x": {"units": "m", "long_name": f"{what} x"},
           "y": {"units": "m", "long_name": f"{what} y"}}
    dom.position_note(out)
    if dom.geographic:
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
    dom = domain_of(model)
    dims, kind = dom.dims, dom.kind
    out = {"land_mask": (dims, model.land_mask.T.astype(np.int8),
                         {"units": "1", "long_name": "land mask: 1 on land, 0 water",
                          "standard_name": "land_binary_mask",
                          "flag_values": np.array([0, 1], np.int8),
                          "flag_meanings": "water land"})}
    geo = dom.geography
    if dom.geographic:
        out["land_fraction"] = (dims, geo.land_fraction.T, {
            "units": "1", "long_name": "fraction of the cell that is land in the 1 km GLOBE "
                                       "land/ocean mask (global-land-mask)",
            "standard_name": "land_area_fraction", "comment": LAND_FRACTION_COMMENT[kind]})
    if model.tide is not None:
        out["depth"] = (dims, model.tide.depth_np.T,
                        {"units": "m", "long_name": "still-water depth of the tide model "
                                                    "(0 on land)",
                         "standard_name": "sea_floor_depth_below_mean_sea_level"})
    if dom.geographic:
        for a in out.values():
            a[2]["cell_measures"] = "area: cell_area"
        out["cell_area"] = (dims, geo.cell_area.T, {
            "units": "m2", "standard_name": "cell_area",
            "long_name": CELL_AREA_LONG_NAME[kind]})
    out.update(dom.bounds_fields())
    if dom.grid_mapping:
        out[dom.grid_mapping] = ((), np.int32(0), crs_attrs())
        for name in ("land_mask", "land_fraction", "depth", "cell_area"):
            if name in out:
                out[name][2]["grid_mapping"] = dom.grid_mapping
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
    coordinates = domain_of(model).field_coordinates
    if coordinates:
        a["coordinates"] = coordinates
    if "cell_area" in static:
        a["cell_measures"] = "area: cell_area"
    return a


class FileVar:
    """How a field of the model is written in ``fields.nc``: the file's ``name``, its
    ``attrs``, the ``factor`` from the model's units (100 for a percentage) and whether it
    is written only where there is ice (``ice_only``: :data:`FILL_VALUE` elsewhere, the
    variable's ``_FillValue``)."""

    def __init__(self, name: str, attrs: dict, factor: float = 1.0, ice_only: bool = False):
        self.name, self.attrs, self.factor, self.ice_only = name, attrs, factor, ice_only

    def encode(self, values, ice) -> np.ndarray:
        """The model's (ny, nx) values as the file holds them; ``ice`` (bool, same shape,
        or None when the record has no concentration) where there is ice."""
        out = np.asarray(values, dtype=float) * self.factor if self.factor != 1.0 \
            else np.asarray(values)
        if self.ice_only and ice is not None:
            out = np.where(ice, out, FILL_VALUE)
        return out


def names_of(model) -> str:
    """``output.names`` of the model's case: ``native`` or ``simip``."""
    return model.cfg["output"].get("names", "native")


def file_vars(model, names: tuple, static: dict) -> dict:
    """{model's name: :class:`FileVar`} of the time-dependent fields ``names``: with
    ``output.names = "simip"`` the SIMIP names, units and cell_methods
    (:data:`taichi_ice.output.registry.SIMIP_VARS`) of those that have one."""
    simip = names_of(model) == "simip"
    out = {}
    for name in names:
        attrs = field_attrs(model, name, static)
        if simip and name in SIMIP_VARS:
            new, units, long_name, std, area, factor, ice_only = SIMIP_VARS[name]
            std = EASTWARD.get(std, std) if domain_of(model).eastward else std
            attrs.update(units=units, long_name=long_name, standard_name=std,
                         cell_methods=f"area: {area} time: point")
            if ice_only:
                attrs["comment"] = ICE_ONLY_COMMENT
            out[name] = FileVar(new, attrs, factor, ice_only)
        else:
            ice_only = name in ICE_ONLY
            if ice_only:
                attrs["comment"] = ICE_ONLY_COMMENT
            out[name] = FileVar(name, attrs, 1.0, ice_only)
    return out


def ice_present(snap: dict):
    """Where there is ice in a snapshot of (ny, nx) fields (its ``concentration`` above
    :data:`ICE_PRESENT`), or None when it has no concentration."""
    conc = snap.get("concentration")
    return None if conc is None else np.asarray(conc) > ICE_PRESENT


def native_fields(ds):
    """A fields dataset with this package's names and units, whichever
    ``output.names`` wrote it (the pictures read these): SIMIP names renamed back,
    ``siconc`` from % to a fraction."""
    back = {v[0]: k for k, v in SIMIP_VARS.items() if v[0] in ds.variables}
    if not back:
        return ds
    ds = ds.rename(back)
    for name in back.values():
        factor = SIMIP_VARS[name][5]
        if factor != 1.0:
            ds[name] = (ds[name] / factor).assign_attrs(
                {**ds[name].attrs, "units": FIELD_VARS[name][0]})
    return ds


def axes(model) -> dict:
    """Cell-centre coordinates: projected metres (EPSG:3413 for the Arctic), from the
    domain's south-west corner for a basin; degrees for a lonlat grid."""
    return domain_of(model).axes(model.grid)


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
    domain_of(model).axis_attrs(name, a)
    return a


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
