"""The one figure style (taichi_ice.viz.style) and the map frames (taichi_ice.viz.maps):
coastline, graticule, degrees, extents, quiver key, colour scales, times, formats."""
import math
import re
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import xarray as xr  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "taichi_ice"


def case(name, **over):
    from taichi_ice.config import load_case
    return load_case(ROOT / "cases" / f"{name}.toml", over or None, check_files=False)


def test_nothing_outside_viz_imports_matplotlib():
    """The writers write, viz/ draws: no module outside taichi_ice/viz names matplotlib,
    and the writer modules import with matplotlib blocked."""
    named = [p.relative_to(ROOT).as_posix() for p in PACKAGE.rglob("*.py")
             if "viz" not in p.relative_to(PACKAGE).parts[:1]
             and re.search(r"^\s*(import|from)\s+matplotlib", p.read_text(), re.M)]
    assert named == []
    code = ("import sys\n"
            "class Block:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] == 'matplotlib':\n"
            "            raise ImportError('matplotlib blocked')\n"
            "sys.meta_path.insert(0, Block())\n"
            "import taichi_ice.output.points, taichi_ice.output.loads, taichi_ice.output.fields\n"
            "import taichi_ice.driver.loadstats, taichi_ice.driver.ensemble\n"
            "assert 'matplotlib' not in sys.modules\n"
            "print('ok')\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT)
    assert res.returncode == 0 and res.stdout.split()[-1] == "ok", res.stderr[-2000:]


def test_arctic_map_is_polar_stereographic_with_coastline_and_graticule():
    """The Arctic frame: the extent of the EPSG:3413 domain (km), a coastline (the land
    mask's contour: its vertices lie where the land mask changes), a graticule of
    latitude circles (concentric about the pole) and meridians (through the pole)."""
    from taichi_ice.domain.arctic import fast_lonlat, globe_land
    from taichi_ice.viz.maps import map_frame
    cfg = case("arctic")
    fig, ax = plt.subplots()
    drawn = map_frame(ax, cfg)
    x0, y0 = cfg["arctic"]["x_min"] / 1000, cfg["arctic"]["y_min"] / 1000
    ext = (x0, x0 + cfg["domain"]["length_x"] / 1000, y0, y0 + cfg["domain"]["length_y"] / 1000)
    assert ax.get_xlim() == pytest.approx(ext[:2]) and ax.get_ylim() == pytest.approx(ext[2:])
    coast = drawn["coastline"]
    assert coast is not None and coast.get_gid() == "coastline"
    verts = np.concatenate([p.vertices for p in coast.get_paths() if len(p.vertices)])
    assert len(verts) > 1000
    # a coastline vertex has land and water within a few km of it
    pick = verts[:: max(1, len(verts) // 300)]
    near = []
    for dx, dy in ((-8, 0), (8, 0), (0, -8), (0, 8), (6, 6), (-6, 6), (6, -6), (-6, -6)):
        lon, lat = fast_lonlat((pick[:, 0] + dx) * 1e3, (pick[:, 1] + dy) * 1e3)
        near.append(globe_land(lon, lat))
    near = np.array(near)
    assert np.mean(near.any(axis=0) & ~near.all(axis=0)) > 0.9
    grat = [ln for ln in ax.lines if ln.get_gid() == "graticule"]
    assert len(grat) >= 10 and len(grat) == len(drawn["graticule"])
    radii = [np.hypot(*ln.get_data()) for ln in grat]
    circles = [r for r in radii if np.ptp(r) < 1.0]                # latitude circles
    meridians = [r for r in radii if np.ptp(r) > 1000.0]            # through the pole
    assert len(circles) >= 4 and len(meridians) >= 8
    labels = [t.get_text() for t in ax.texts]
    assert "80°N" in labels and any(t.endswith("°W") for t in labels)
    assert ax.get_aspect() == 1.0
    plt.close(fig)


def test_lonlat_map_has_degrees_and_coastline():
    """Bohai: the frame's extent is the domain's lon/lat box, degree tick labels, the
    aspect of the middle latitude, a coastline; a basin has km and no coastline."""
    from taichi_ice.viz.maps import map_frame
    cfg = case("bohai")
    fig, ax = plt.subplots()
    drawn = map_frame(ax, cfg)
    d = cfg["domain"]
    assert ax.get_xlim() == pytest.approx((d["lon_min"], d["lon_max"]))
    assert ax.get_ylim() == pytest.approx((d["lat_min"], d["lat_max"]))
    assert ax.get_aspect() == pytest.approx(1 / math.cos(math.radians(39.0)))
    fig.canvas.draw()
    xt = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
    yt = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert xt and all(t.endswith("°E") for t in xt)
    assert yt and all(t.endswith("°N") for t in yt)
    assert drawn["coastline"] is not None and drawn["coastline"].get_gid() == "coastline"
    plt.close(fig)
    fig, ax = plt.subplots()
    drawn = map_frame(ax, case("ridging"))
    assert drawn["coastline"] is None and ax.get_xlabel() == "x (km)"
    assert ax.get_xlim() == pytest.approx((0.0, 20.0))
    plt.close(fig)


def test_quiver_only_on_ice_tolerates_nan_and_has_a_key():
    """Arrows where there is ice only (NaN velocities elsewhere, as fields.nc writes
    them, are no error), and a quiver key of a round speed at most the fastest ice."""
    from taichi_ice.viz.style import ice_quiver, round_speed
    x, y = np.arange(10.0), np.arange(8.0)
    u = np.full((8, 10), 0.303)                              # open water drifts fast
    v = np.zeros((8, 10))
    ice = np.zeros((8, 10), bool)
    ice[:, 5:] = True
    u[ice] = 0.056
    u[0, 0] = v[1, 1] = np.nan                               # no ice: no velocity
    fig, ax = plt.subplots()
    q = ice_quiver(ax, x, y, u, v, ice, stride=1)
    assert q is not None
    X, Y = np.meshgrid(x, y)
    np.testing.assert_array_equal(q.X, X[ice])               # an arrow at each ice cell
    np.testing.assert_array_equal(q.Y, Y[ice])
    assert float(np.max(np.abs(q.U))) == pytest.approx(0.056)
    keys = [a for a in ax.get_children() if type(a).__name__ == "QuiverKey"]
    assert len(keys) == 1 and keys[0].U == 0.05
    assert round_speed(0.056) == 0.05 and round_speed(0.303) == 0.2
    assert round_speed(3.0) == 2.0 and round_speed(0.0) == 0.0
    assert ice_quiver(ax, x, y, u, v, np.zeros_like(ice)) is None
    plt.close(fig)


def test_colour_scales_by_kind():
    from matplotlib.colors import LogNorm
    from taichi_ice.viz.style import field_norm
    _, n = field_norm("divergence", [-3e-6, 1e-6])
    assert (n.vmin, n.vmax) == (-3e-6, 3e-6)                  # symmetric about 0
    _, n = field_norm("shear", [0.0, 1e-9, 2e-5])
    assert isinstance(n, LogNorm) and n.vmax == 2e-5 and n.vmin == pytest.approx(2e-8)
    _, n = field_norm("concentration", [0.2, 0.5])
    assert (n.vmin, n.vmax) == (0.0, 1.0)
    cmap, n = field_norm("thickness", [0.0, 38.1])
    assert (n.vmin, n.vmax) == (0.0, 38.1) and cmap.name == "viridis"


def test_colorbar_ticks_are_round():
    """Ticks from the locator (round values), not fractions of the data's range (the
    old 3.81, 7.62, ...)."""
    from taichi_ice.viz.style import colorbar, field_norm
    fig, ax = plt.subplots()
    cmap, norm = field_norm("thickness", [0.0, 38.1])
    cb = colorbar(fig, matplotlib.cm.ScalarMappable(norm, cmap), ax, "h")
    fig.canvas.draw()
    ticks = [t for t in cb.get_ticks() if 0 <= t <= 38.1]
    assert len(ticks) >= 3
    step = np.diff(ticks)
    assert np.allclose(step, step[0]) and step[0] in (5.0, 10.0)
    assert all(float(t) % step[0] == 0 for t in ticks)
    plt.close(fig)


def test_run_times_and_units():
    """Dates when the case has time.start (Bohai starts 2004-01-22 13:40 +08:00 = 05:40
    UTC), hours otherwise; one thickness unit a run: cm for thin ice, m for thick."""
    from taichi_ice.viz.style import RunStyle
    thin = xr.Dataset({"thickness": (("time", "y"), np.full((2, 3), 0.12))})
    st = RunStyle(case("bohai"), thin)
    assert st.when(3600.0 * 24) == "2004-01-23 05:40 UTC"
    assert st.units("thickness") == (100.0, "cm") and st.units("ice_thickness")[1] == "cm"
    t, label = st.time_axis([0.0, 7200.0])
    assert t[1] == np.datetime64("2004-01-22T07:40") and label == "time (UTC)"
    thick = xr.Dataset({"thickness": (("time", "y"), np.full((2, 3), 0.99))})
    st = RunStyle(case("ridging"), thick)
    assert st.when(5400.0) == "t = 1.50 h" and st.units("thickness") == (1.0, "m")
    title = st.title("thickness", 5400.0)
    assert title.startswith("ridging, t = 1.50 h\n") and "mean sea-ice thickness" in title
    assert title.endswith("(m)")
    from taichi_ice.viz.style import long_name             # labels without the formulas
    assert st.label("shear") == "maximum shear strain rate (1/s)"
    assert long_name("u") == ("m s-1", "sea-ice velocity, x-component")


def test_period_only_when_the_series_covers_three_cycles():
    """An 8 h oscillation over 12 h of series reports no period; over 48 h it does."""
    from taichi_ice.output.points import resolved_period
    for hours, want in ((12.0, None), (48.0, 8.0)):
        t = np.arange(0.0, hours * 3600.0 + 1, 600.0)
        w = 2 * math.pi / (8 * 3600.0)
        per = resolved_period(t, 0.1 * np.cos(w * t), 0.1 * np.sin(w * t))
        if want is None:
            assert math.isnan(per)
        else:
            assert per / 3600.0 == pytest.approx(want, rel=0.01)


def arctic_fields(cfg, n=32):
    """A small fields dataset on the Arctic domain: ice north of 70 N, NaN velocities in
    open water (as fields.nc writes them), land from the GLOBE mask."""
    from taichi_ice.domain.arctic import fast_lonlat, globe_land
    x0, y0 = cfg["arctic"]["x_min"], cfg["arctic"]["y_min"]
    d = cfg["domain"]["length_x"] / n
    x = x0 + (np.arange(n) + 0.5) * d
    y = y0 + (np.arange(n) + 0.5) * d
    X, Y = np.meshgrid(x, y)
    lon, lat = fast_lonlat(X, Y)
    land = globe_land(lon, lat).astype(np.int8)
    ice = (lat > 70) & (land == 0)
    h = np.where(ice, 1.0 + (lat - 70) / 10, 0.0)
    u = np.where(ice, -Y / 3e7, np.nan)
    v = np.where(ice, X / 3e7, np.nan)
    stack = lambda a: np.stack([a, a])                       # noqa: E731
    return xr.Dataset({"thickness": (("time", "y", "x"), stack(h)),
                       "concentration": (("time", "y", "x"), stack(ice * 1.0)),
                       "u": (("time", "y", "x"), stack(u)), "v": (("time", "y", "x"), stack(v)),
                       "land_mask": (("y", "x"), land)},
                      coords={"time": ("time", [0.0, 3600.0]), "x": x, "y": y})


@pytest.mark.parametrize("fmt", ["png", "svg", "pdf"])
def test_field_map_formats_size_and_dpi(tmp_path, fmt):
    """An Arctic thickness frame in each format, at the asked size and DPI."""
    from taichi_ice.viz.render import field_map
    from taichi_ice.viz.style import FigureOptions, RunStyle
    cfg = case("arctic")
    ds = arctic_fields(cfg)
    opts = FigureOptions(size=(5.0, 4.0), dpi=80, fmt=fmt)
    p = field_map(ds, 1, tmp_path / "thickness_0001.png", RunStyle(cfg, ds, opts))
    assert p.suffix == "." + fmt and p.is_file()
    head = p.read_bytes()[:64]
    if fmt == "png":
        import matplotlib.image as mpimg
        assert mpimg.imread(p).shape[:2] == (320, 400)
    elif fmt == "pdf":
        assert head.startswith(b"%PDF")
    else:
        assert b"<?xml" in head or b"<svg" in p.read_bytes()[:400]
