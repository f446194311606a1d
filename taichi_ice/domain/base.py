"""One Domain interface for the three kinds of grid (issue 19): a basin (an idealised
plane in metres), a longitude-latitude grid (:mod:`.lonlat`) and the Arctic on EPSG:3413
(:mod:`.arctic`).  :func:`make_domain` reads ``domain.kind`` once; everything outside
``domain/`` asks the object -- its land, initial ice and metric (the model), its
coordinates, axes and static fields (the output), its maps (the pictures) -- and never
tests the kind.  ``kind`` itself is for messages and attribute tables only.

The geography modules (global-land-mask, pyproj, the bathymetry) are imported only when a
domain that needs them is built.
"""

import numpy as np

from ..errors import ConfigError
from .keys import no_water_depth


class Domain:
    """What every domain answers; a subclass overrides what differs from a basin.

    Class attributes (readable from :func:`domain_class` without building the geography):
    ``kind``; ``geographic`` (cells have longitudes and latitudes, land fractions and
    areas); ``idealised`` (a flat basin: analytic ice shapes, the tide channel);
    ``dims`` (the output's (y-dim, x-dim)); ``coords`` (coordinates of input files and
    points: ``"xy"`` metres or ``"lonlat"`` degrees); ``grid_mapping`` (the CF grid-mapping
    variable's name, or None); ``lonlat_2d`` (2-D ``lon``, ``lat`` static fields are
    the fields' coordinates); ``eastward`` (vector components are eastward/northward);
    ``plane_crs`` (the CRS of an ``"xy"`` plane on the Earth, for input files on other
    grids; None: a basin, a plane of its own); ``plane_maps`` (thickness
    frames on the x-y plane) and ``lonlat_maps`` (ice maps in degrees).
    """

    kind = "basin"
    geographic = False
    idealised = True
    dims = ("y", "x")
    coords = "xy"
    grid_mapping = None
    lonlat_2d = False
    eastward = False
    plane_crs = None
    plane_maps = True
    lonlat_maps = False

    def __init__(self, cfg: dict, geography=None):
        self.cfg = cfg
        self.geography = geography
        self._depth = None

    # --- the model ------------------------------------------------------------------
    def initial_ice(self, mask, shape: tuple):
        """(mask or None: 1 water, 0 land; thickness, concentration per cell, (nx, ny)):
        a basin keeps the caller's ``mask`` and the case's uniform ice."""
        ice = self.cfg["ice"]
        return mask, np.full(shape, ice["thickness"]), np.full(shape, ice["concentration"])

    def set_metric(self, grid, radius: float) -> None:
        """Give the grid its spherical metric (nothing on a plane)."""

    def water_depth(self, shape: tuple) -> np.ndarray:
        """Still-water depth of the cells (m, positive down), (nx, ny): a basin's uniform
        ``ocean.depth``, or ``ocean.bathymetry`` (:func:`basin_depth`), read once."""
        if self._depth is None:
            oc = self.cfg["ocean"]
            self._depth = (basin_depth(oc["bathymetry"], self.cfg, shape) if oc["bathymetry"]
                           else np.full(shape, oc["depth"]))
        return self._depth

    @property
    def tide_geography(self):
        """The geography the tide model takes its depth and metric from (None: the case's
        uniform depth on a plane)."""
        return None

    # --- coordinates ----------------------------------------------------------------
    def lonlat_of(self, x, y):
        """(lon, lat) in degrees of projected positions (the fields' x, y), or None."""
        return None

    def to_plane(self, a, b, grid):
        """The kernels' plane (m from the SW corner) of a point given in :attr:`coords`."""
        return a - grid.x_origin, b - grid.y_origin

    def place(self, a, b) -> dict:
        """A point's location as the output's scalar coordinates."""
        out = {"x": a, "y": b}
        ll = self.lonlat_of(a, b)
        if ll is not None:
            out.update(lon=float(ll[0]), lat=float(ll[1]))
        return out

    def axes(self, grid) -> dict:
        """The output's cell-centre axes, named by :attr:`dims`."""
        return {"x": grid.x_centres() + grid.x_origin, "y": grid.y_centres() + grid.y_origin}

    def position_note(self, out: dict) -> None:
        """Complete the long names (and standard names) of positions' ``x``, ``y``."""
        for k in "xy":
            out[k]["long_name"] += " from the basin's south-west corner"

    def axis_attrs(self, name: str, a: dict) -> None:
        """Complete a grid axis' attributes: a basin's are metres on an idealised plane."""
        del a["standard_name"]
        a["long_name"] += " from the basin's south-west corner"

    def bounds_fields(self) -> dict:
        """CF cell bounds (and 2-D coordinates), as (dims, values, attrs): none."""
        return {}

    @property
    def field_coordinates(self):
        """The ``coordinates`` attribute of the fields (None: the axes suffice)."""
        return "lat lon" if self.lonlat_2d else None


class BasinDomain(Domain):
    """A rectangular basin in metres, no geography; land only from a caller's mask."""


def basin_depth(path: str, cfg: dict, shape: tuple) -> np.ndarray:
    """A basin's ``ocean.bathymetry``: a NetCDF ``depth`` (or a CF sea_floor_depth_below_*)
    on (y, x), x and y the metres from the basin's south-west corner, any UDUNITS length;
    bilinear at the cell centres (:func:`.lonlat.interpolate_depth`, which lets the file's
    outermost values hold half a spacing beyond its outermost points).  A basin has no land
    from its bathymetry: every value must be finite and positive.  Returns (nx, ny) m."""
    from .lonlat import interpolate_depth, read_bathymetry
    x, y, depth = read_bathymetry(path, axes=(("x",), ("y",)))
    where = f"{path} (ocean.bathymetry)"
    bad = ~(np.isfinite(depth) & (depth > 0.0))
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ConfigError(f"{where}: depth {depth[i, j]:g} m at x = {x[i]:g}, y = {y[j]:g} "
                          f"({int(bad.sum())} such values); allowed on a basin: finite "
                          "depths > 0 m everywhere (a basin has no land)")
    g = cfg["grid"]
    xc = (np.arange(shape[0]) + 0.5) * g["dx"]
    yc = (np.arange(shape[1]) + 0.5) * g["dy"]
    return interpolate_depth(x, y, depth, xc, yc, where, names=("x", "y"))


class _Geographic(Domain):
    """A domain with a geography, built from the case unless one is given."""

    geographic = True
    idealised = False

    def __init__(self, cfg: dict, geography=None):
        super().__init__(cfg, geography if geography is not None
                         else self.build_geography(cfg))

    @staticmethod
    def build_geography(cfg: dict):
        raise NotImplementedError

    def axis_attrs(self, name: str, a: dict) -> None:
        a["bounds"] = f"{name}_bnds"


class LonLatDomain(_Geographic):
    """A longitude-latitude grid (:class:`.lonlat.LonLatGeography`): the kernels work on a
    plane of longitude scaled along the middle latitude, with the true metric."""

    kind = "lonlat"
    dims = ("lat", "lon")
    coords = "lonlat"
    eastward = True
    plane_maps = False
    lonlat_maps = True

    @staticmethod
    def build_geography(cfg: dict):
        from .lonlat import LonLatGeography
        return LonLatGeography(cfg)

    def initial_ice(self, mask, shape: tuple):
        _, h, n = super().initial_ice(None, shape)
        return 1 - self.geography.land, h, n

    def set_metric(self, grid, radius: float) -> None:
        grid.set_metric(self.geography, radius)

    def water_depth(self, shape: tuple) -> np.ndarray:
        """The bathymetry's depth at the water cells, not deepened to ``ocean.min_depth``
        (that floor is the tide model's); 0 on land."""
        return self.geography.seabed_depth

    @property
    def tide_geography(self):
        return self.geography

    def lonlat_of(self, x, y):
        return self.geography.to_lonlat(x, y)

    def to_plane(self, a, b, grid):
        return self.geography.to_plane(a, b)

    def place(self, a, b) -> dict:
        return {"lon": a, "lat": b}

    def axes(self, grid) -> dict:
        return {"lon": self.geography.lon, "lat": self.geography.lat}

    def position_note(self, out: dict) -> None:
        out["x"]["long_name"] += (": longitude scaled to metres along the domain's middle "
                                  "latitude")
        out["y"]["long_name"] += ": metres north of the domain's south edge"

    def bounds_fields(self) -> dict:
        geo = self.geography
        return {"lon_bnds": (("lon", "bnds"), geo.lon_bnds, {}),
                "lat_bnds": (("lat", "bnds"), geo.lat_bnds, {})}


class ArcticDomain(_Geographic):
    """The Arctic on EPSG:3413 (:class:`.arctic.Geography`): land by area, March ice."""

    kind = "arctic"
    grid_mapping = "crs"
    lonlat_2d = True
    plane_crs = "EPSG:3413"

    @staticmethod
    def build_geography(cfg: dict):
        from .arctic import Geography
        return Geography(cfg)

    def initial_ice(self, mask, shape: tuple):
        geo = self.geography
        return 1 - geo.land, geo.thickness, geo.concentration

    def water_depth(self, shape: tuple) -> np.ndarray:
        raise no_water_depth("case")

    def lonlat_of(self, x, y):
        from .arctic import lonlat
        return lonlat(x, y)

    def position_note(self, out: dict) -> None:
        for k in "xy":
            out[k]["standard_name"] = f"projection_{k}_coordinate"
            out[k]["long_name"] += " (EPSG:3413)"

    def bounds_fields(self) -> dict:
        geo = self.geography
        bounds = geo.bounds()
        out = {"x_bnds": (("x", "bnds"), bounds["x_bnds"], {}),
               "y_bnds": (("y", "bnds"), bounds["y_bnds"], {}),
               "lon": (("y", "x"), geo.lon.T, {"units": "degrees_east",
                                               "long_name": "longitude",
                                               "standard_name": "longitude",
                                               "bounds": "lon_bnds"}),
               "lat": (("y", "x"), geo.lat.T, {"units": "degrees_north",
                                               "long_name": "latitude",
                                               "standard_name": "latitude",
                                               "bounds": "lat_bnds"})}
        for name in ("lon_bnds", "lat_bnds"):          # corners counter-clockwise
            out[name] = (("y", "x", "vertices"), bounds[name].transpose(1, 0, 2), {})
        return out


DOMAINS = {c.kind: c for c in (BasinDomain, LonLatDomain, ArcticDomain)}


def domain_class(cfg: dict) -> type:
    """The Domain class of a checked case (its class attributes need no geography)."""
    return DOMAINS[cfg["domain"]["kind"]]


def make_domain(cfg: dict, geography=None) -> Domain:
    """The case's domain, building its geography unless ``geography`` is given."""
    return domain_class(cfg)(cfg, geography)


def domain_of(model) -> Domain:
    """A model's domain; for a stand-in model without one (``cfg`` and ``geography``
    only, as the output tests build), the domain of those."""
    dom = getattr(model, "domain", None)
    if dom is None:
        dom = make_domain(model.cfg, getattr(model, "geography", None))
    return dom
