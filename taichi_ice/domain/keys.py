"""What a case's domain keys mean before any geography is built: the checks that tie other
keys to ``domain.kind``, a lonlat domain's extent in metres, and the plane's origin.

The case loader (:func:`taichi_ice.config.load_case`) calls :func:`derive` and
:func:`check`; this module imports nothing of the package but its error, so that the loader
stays a leaf of the import graph.  Together with :func:`taichi_ice.domain.base.make_domain`
it is the only reader of ``domain.kind``.
"""
import math

from ..errors import ConfigError


def no_water_depth(src: str) -> ConfigError:
    """The seabed stress on the Arctic domain, which has no bathymetry (the case's check
    and :meth:`taichi_ice.domain.base.ArcticDomain.water_depth` both say it)."""
    return ConfigError(f"{src}: key 'physics.seabed_stress' = true needs the water depth, "
                       "which domain.kind = 'arctic' does not have; allowed: a basin or "
                       "lonlat domain")


EARTH_RADIUS = 6371000.0   # m, the sphere of the lonlat metric
OMEGA = 7.2921e-5          # Earth's rotation rate (1/s)


def _lonlat_extent(src: str, cfg: dict, given: set) -> None:
    """Derive the plane lengths of a lonlat domain: x in metres along the domain's middle
    latitude, y in metres along the meridian (the kernels' computational plane)."""
    d, g = cfg["domain"], cfg["grid"]
    preset = {(s, k): cfg[s][k] for s, k in (("domain", "length_x"), ("domain", "length_y"),
                                             ("grid", "dx"), ("grid", "dy"))}
    for lo, hi, step in (("lon_min", "lon_max", "dlon"), ("lat_min", "lat_max", "dlat")):
        if d[hi] <= d[lo]:
            raise ConfigError(f"{src}: key 'domain.{hi}' = {d[hi]:g} is not above "
                              f"domain.{lo} = {d[lo]:g}; allowed: {hi} > {lo}")
        if not divides(d[hi] - d[lo], g[step]):
            raise ConfigError(f"{src}: key 'grid.{step}' = {g[step]:g} does not divide "
                              f"domain.{hi} - domain.{lo} = {d[hi] - d[lo]:g}; allowed: a whole "
                              "fraction of it")
    if d["lon_max"] - d["lon_min"] > 360.0:
        raise ConfigError(f"{src}: the domain spans more than 360 degrees of longitude")
    nx = round((d["lon_max"] - d["lon_min"]) / g["dlon"])
    ny = round((d["lat_max"] - d["lat_min"]) / g["dlat"])
    lat0 = math.radians(0.5 * (d["lat_min"] + d["lat_max"]))
    g["dx"] = EARTH_RADIUS * math.cos(lat0) * math.radians(g["dlon"])
    g["dy"] = EARTH_RADIUS * math.radians(g["dlat"])
    d["length_x"], d["length_y"] = nx * g["dx"], ny * g["dy"]
    for (section, name), value in preset.items():   # a stored configuration repeats them
        if (section, name) in given and not (
                value is not None and math.isclose(value, cfg[section][name], rel_tol=1e-9)):
            raise ConfigError(f"{src}: key '{section}.{name}' is set, but domain.kind = "
                              "'lonlat' takes its extent from domain.lon_min ... lat_max and "
                              "grid.dlon, grid.dlat; allowed: leave it out")


def divides(length: float, step: float) -> bool:
    """Whether ``step`` divides ``length`` a whole number (at least once) of times."""
    n = length / step
    return abs(n - round(n)) < 1e-9 * max(1.0, n) and round(n) >= 1


def derive(src: str, cfg: dict, given: set) -> None:
    """Fill the keys a domain kind derives (a lonlat domain's lengths and cell sizes in
    metres) and refuse those it derives itself; ``given``: the (section, key) pairs the
    case or the overrides set."""
    kind = cfg["domain"]["kind"]
    if kind == "lonlat":
        _lonlat_extent(src, cfg, given)
        if cfg["physics"]["latitude"] is not None:
            raise ConfigError(f"{src}: key 'physics.latitude' is set, but a lonlat domain "
                              "takes its Coriolis parameter from each row's latitude; "
                              "allowed: leave it out")


def check(src: str, cfg: dict) -> None:
    """Refuse what the domain kind cannot do: the Arctic's wind elsewhere, the Arctic past
    EPSG:3413's extent or with a tide, tidal constants off a lonlat grid, the analytic
    shapes, wind and gyre of the benchmarks off a basin."""
    kind, d = cfg["domain"]["kind"], cfg["domain"]
    if cfg["wind"]["kind"] == "arctic" and kind != "arctic":
        raise ConfigError(f"{src}: key 'wind.kind' = 'arctic' needs domain.kind = 'arctic'; "
                          "allowed: 'uniform' for a basin")
    if kind == "arctic":
        a = cfg["arctic"]
        for axis, lo, length in (("x", a["x_min"], d["length_x"]),
                                 ("y", a["y_min"], d["length_y"])):
            if lo + length > 6e6:
                raise ConfigError(f"{src}: the domain reaches {axis} = {lo + length:g} m; "
                                  f"allowed: arctic.{axis}_min + domain.length_{axis} <= 6e6 "
                                  "(EPSG:3413)")
    if cfg["physics"]["seabed_stress"] and kind == "arctic":
        raise no_water_depth(src)
    tide = cfg["tide"]
    if tide["enabled"] and kind == "arctic":
        raise ConfigError(f"{src}: key 'tide.enabled' = true is not available for "
                          "domain.kind = 'arctic'; allowed: a basin or lonlat domain")
    if tide["enabled"] and tide["file"] and kind != "lonlat":
        raise ConfigError(f"{src}: key 'tide.file' needs domain.kind = 'lonlat' (its "
                          "constants are located by longitude and latitude)")
    if kind != "basin":
        pattern = cfg["ice"]["pattern"]
        if pattern != "uniform":
            raise ConfigError(f"{src}: key 'ice.pattern' = {pattern!r} needs "
                              "domain.kind = 'basin'; allowed: 'uniform' elsewhere")
        if cfg["wind"]["kind"] == "hunke2001":
            raise ConfigError(f"{src}: key 'wind.kind' = 'hunke2001' needs domain.kind = "
                              "'basin' (the wind is defined on the box)")
        if cfg["current"]["kind"] == "gyre":
            raise ConfigError(f"{src}: key 'current.kind' = 'gyre' needs domain.kind = "
                              "'basin' (the gyre is defined on the box)")


def origin(cfg: dict) -> tuple[float, float]:
    """Projected coordinates of the domain's south-west corner: (0, 0) for a basin."""
    if cfg["domain"]["kind"] == "arctic":
        return cfg["arctic"]["x_min"], cfg["arctic"]["y_min"]
    return 0.0, 0.0


def point_keys(cfg: dict) -> tuple[str, str]:
    """The names of a point's coordinates in a case on this domain (a [[structure]]'s
    position): ("lon", "lat") in degrees on a lonlat grid, ("x", "y") in metres otherwise
    (projected EPSG:3413 metres on the Arctic, from the south-west corner on a basin)."""
    return ("lon", "lat") if cfg["domain"]["kind"] == "lonlat" else ("x", "y")


def point_extent(cfg: dict) -> tuple[tuple[float, float], tuple[float, float]]:
    """The ranges ((a_lo, a_hi), (b_lo, b_hi)) of a point's coordinates
    (:func:`point_keys`) inside the domain."""
    d = cfg["domain"]
    if d["kind"] == "lonlat":
        return (d["lon_min"], d["lon_max"]), (d["lat_min"], d["lat_max"])
    x0, y0 = origin(cfg)
    return (x0, x0 + d["length_x"]), (y0, y0 + d["length_y"])
