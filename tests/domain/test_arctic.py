"""The Arctic case (cases/arctic.toml): a simulated day at 25 km on the CPU, the land mask
at known places, the land fraction, cell areas and bounds of fields.nc, no particle on
land, and the particle count of the 2.5 km grid."""
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from conftest import FIXED_SOLVE
from taichi_ice.domain import arctic
from taichi_ice.config import load_case
from taichi_ice.driver.simulation import Simulation

CASE = Path(__file__).resolve().parents[2] / "cases" / "arctic.toml"

# (name, lon, lat, land?) -- points well inside land or sea at 25 km, and cells the
# centre-point mask before issue 18 got wrong: central Spitsbergen (88 % land, its centre
# in a fjord) and Zhokhov Island (77 km2, 12 % of the cell its centre falls on)
PLACES = [("Greenland interior", -40.0, 72.0, 1), ("North Pole", 0.0, 90.0, 0),
          ("Svalbard (Spitsbergen)", 16.0, 78.7, 1), ("Fram Strait", 0.0, 79.0, 0),
          ("Beaufort Sea", -145.0, 75.0, 0), ("Siberia", 100.0, 65.0, 1),
          ("central Spitsbergen", 17.0, 78.5, 1), ("Zhokhov Island", 152.8, 76.15, 0)]


@pytest.fixture(scope="module")
def day_run(tmp_path_factory, cpu_module):
    out = tmp_path_factory.mktemp("arctic")
    cfg = load_case(CASE, FIXED_SOLVE + [
        "grid.dx=25000", "particles.per_cell=2", "time.duration=86400",
        "output.interval=43200", "output.particle_interval=43200", "output.series=NP@0,0",
        "output.series_interval=3600"])
    sim = Simulation(cfg, out)
    sim.run()
    return cfg, sim, out


def _cell(ds, lon, lat):
    X, Y = arctic.project(lon, lat)
    i = int(np.argmin(np.abs(ds["x"].values - X)))
    j = int(np.argmin(np.abs(ds["y"].values - Y)))
    return j, i


def test_land_mask_at_known_places(day_run):
    _, _, out = day_run
    with xr.open_dataset(out / "fields.nc") as ds:
        assert ds["crs"].attrs["grid_mapping_name"] == "polar_stereographic"
        assert ds["thickness"].attrs["grid_mapping"] == "crs"
        for name, lon, lat, land in PLACES:
            j, i = _cell(ds, lon, lat)
            assert int(ds["land_mask"][j, i]) == land, name
            # the cell found really is where it should be (lat/lon written by the run)
            assert abs(float(ds["lat"][j, i]) - lat) < 0.5, name
        # an ocean-covered pole and a Greenland ice sheet are not enough: the mask is
        # about half land over this square, as the geography says (GLOBE at 1 km)
        frac = float(ds["land_mask"].mean())
        assert 0.4 < frac < 0.6, frac


def test_land_fraction_cell_area_and_bounds_in_fields(day_run):
    """fields.nc has the land fraction (the mask is it above one half), the cells' true
    area (summing to the WGS 84 area of the square, by pyproj.Geod) and CF bounds: x/y
    edges and the corners' lon/lat, counter-clockwise; every field names cell_area."""
    from test_arctic_geo import _geodesic_area
    _, sim, out = day_run
    with xr.open_dataset(out / "fields.nc") as ds:
        frac, mask = ds["land_fraction"].values, ds["land_mask"].values
        assert ds["land_fraction"].attrs["standard_name"] == "land_area_fraction"
        assert ds["land_fraction"].attrs["units"] == "1" and 0 <= frac.min() < frac.max() <= 1
        np.testing.assert_array_equal(mask, (frac > 0.5).astype(mask.dtype))
        np.testing.assert_array_equal(frac, sim.model.geography.land_fraction.T)
        area = ds["cell_area"]
        assert area.attrs["standard_name"] == "cell_area" and area.attrs["units"] == "m2"
        assert area.dims == ("y", "x") and area.attrs["grid_mapping"] == "crs"
        lx = ds.sizes["x"] * 25e3
        assert float(area.sum()) == pytest.approx(_geodesic_area(-3.2e6, -3.2e6, lx, lx),
                                                  rel=1e-9)
        for name in ("thickness", "concentration", "u", "land_mask", "land_fraction"):
            assert ds[name].attrs["cell_measures"] == "area: cell_area", name
        for axis in ("x", "y"):
            assert ds[axis].attrs["bounds"] == f"{axis}_bnds"
            b = ds[f"{axis}_bnds"].values
            np.testing.assert_allclose(b.mean(axis=1), ds[axis].values, rtol=0, atol=1e-6)
            np.testing.assert_array_equal(b[1:, 0], b[:-1, 1])          # contiguous
        assert ds["lon"].attrs["bounds"] == "lon_bnds"
        assert ds["lon_bnds"].dims == ("y", "x", "vertices")
        j, i = _cell(ds, 17.0, 78.5)
        x0, x1 = ds["x_bnds"].values[i]
        y0, y1 = ds["y_bnds"].values[j]
        lon, lat = arctic.lonlat([x0, x1, x1, x0], [y0, y0, y1, y1])     # counter-clockwise
        np.testing.assert_allclose(ds["lon_bnds"].values[j, i], lon, atol=1e-9)
        np.testing.assert_allclose(ds["lat_bnds"].values[j, i], lat, atol=1e-9)
        # the ice sums a user would take: ice area = sum(concentration * cell_area)
        ice = float((ds["concentration"].isel(time=0) * area).sum()) / 1e12
        assert 14.0 < ice < 15.0, ice     # million km2 (14.49; March's observed ~15)


def test_no_particle_on_land_and_mass_conserved(day_run):
    cfg, sim, out = day_run
    m = sim.model
    with xr.open_dataset(out / "particles.nc") as pds, xr.open_dataset(out / "fields.nc") as ds:
        x0, y0 = cfg["arctic"]["x_min"], cfg["arctic"]["y_min"]
        dx = cfg["grid"]["dx"]
        i = ((pds["x"].values - x0) // dx).astype(int)
        j = ((pds["y"].values - y0) // dx).astype(int)
        land = ds["land_mask"].values
        assert land[j, i].sum() == 0
        n = pds.sizes["particle"]
        assert n == arctic.particle_count(cfg) == m.particles.n
        # the ice moved (the cyclone drives the Greenland Sea ice at several cm/s) ...
        speed = np.hypot(pds["u"].values, pds["v"].values)
        assert 0.05 < speed.max() < 1.5
        assert np.isfinite(ds["thickness"].values).all()
    s = sim.summary
    assert abs(s["mass_final"] - s["mass_initial"]) <= 1e-12 * s["mass_initial"]
    assert abs(s["grid_mass_final"] - s["mass_final"]) <= 1e-6 * s["mass_final"]


def test_pictures_of_the_run(day_run, capsys):
    """The run's pictures, and ``taichi-ice render`` redrawing them from the files: the
    particle image shows land, ice and open water where the geography puts them (the
    particles' projected positions are placed back into the domain)."""
    _, _, out = day_run
    import matplotlib.image as mpimg
    from taichi_ice.driver.cli import main
    from taichi_ice.viz.splat import LAND, WATER
    (out / "particles_thickness.png").unlink()
    assert main(["render", str(out)]) == 0
    assert "particles_thickness.png" in capsys.readouterr().out
    img = mpimg.imread(out / "particles_thickness.png")[..., :3]
    assert img.shape[:2] == (1000, 1000)
    assert (out / "thickness_0002.png").is_file()

    def pixel(lon, lat):                     # row 0 is the north edge
        X, Y = arctic.project(lon, lat)
        col = int((X + 3.2e6) / 6.4e6 * 1000)
        row = int((3.2e6 - Y) / 6.4e6 * 1000)
        return img[row, col]
    assert np.allclose(pixel(-40.0, 72.0), LAND, atol=0.02)           # Greenland
    assert np.allclose(pixel(5.0, 68.0), WATER, atol=0.02)            # Norwegian Sea
    ice = pixel(0.0, 88.0)                                             # the pole's pack
    assert not np.allclose(ice, LAND, atol=0.05) and not np.allclose(ice, WATER, atol=0.05)


def test_arctic_steps_on_every_backend(arch, fp_tol):
    """The land-aware kernels and the wind kernel on each backend: a coarse Arctic, a few
    steps; particles stay off land, masses stay put, the grid holds the ice."""
    from taichi_ice.core.model import Model
    cfg = load_case(CASE, FIXED_SOLVE + ["grid.dx=50000", "particles.per_cell=2",
                                         "time.dt=3600"])
    m = Model(cfg)
    mass0 = m.particle_mass()
    for _ in range(4):
        m.step()
    p = m.particles.to_numpy(("x", "y", "u", "v"))
    i = (p["x"] // cfg["grid"]["dx"]).astype(int)
    j = (p["y"] // cfg["grid"]["dy"]).astype(int)
    assert m.land_mask[i, j].sum() == 0
    assert np.isfinite(p["u"]).all() and np.abs(p["u"]).max() > 0.01
    assert abs(m.grid_mass() - mass0) <= max(1e-6, 50 * fp_tol) * mass0


def test_a_2500_m_grid_with_5x5_per_cell_gives_about_1e8_particles():
    """The resolution Arctic users run on a GPU: ~6e7 particles (the ~1.4e7 km2 of
    March ice in the square at 6.25 km2 per cell and 25 particles per cell)."""
    cfg = load_case(CASE, ["grid.dx=2500"])
    assert cfg["grid"]["dy"] == 2500.0
    n = arctic.particle_count(cfg)
    assert 4e7 < n < 2e8, n


def test_a_domain_without_ice_is_a_one_line_error(tmp_path, capsys, cpu_arch):
    """A 200 km square inside Greenland: every cell is land; exit 2, one line, nothing
    written."""
    from taichi_ice.driver.cli import main
    X, Y = arctic.project(-40.0, 72.0)
    out = tmp_path / "run"
    code = main(["run", str(CASE), "--out", str(out), "--set", "domain.length_x=200000",
                 "--set", "domain.length_y=200000", "--set", "grid.dx=20000",
                 "--set", f"arctic.x_min={X - 1e5:.0f}", "--set", f"arctic.y_min={Y - 1e5:.0f}"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "no ice" in err, err
    assert not out.exists()


def test_outputs_are_cf_clean(day_run, cf):
    """EPSG:3413 x/y with the crs grid mapping and 2-D lon/lat: CF-1.8 in every file."""
    from cfcheck import assert_run_is_cf_clean, assert_tracks_follow_particles
    cfg, sim, out = day_run
    assert_run_is_cf_clean(out, ["fields.nc", "particles.nc", "tracks.nc", "series_NP.nc"],
                           cf, calendar=bool(cfg["time"]["start"]))
    assert_tracks_follow_particles(out, cfg, sim.model.particles.n)
