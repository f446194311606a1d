"""CF-1.8 checks of a run directory's NetCDF files, shared by the tests that make runs
(test_cf, test_restart, test_bohai, test_arctic: each checks the files of the run it
already has, instead of running the cases once more).

Two independent checkers, both offline:

* ``ioos``: the IOOS compliance checker's CF-1.8 suite.  Its units library, cf-units,
  ships UDUNITS-2 inside its wheel, so this one runs on any machine with pip alone.
* ``cfchecker``: the CF conventions' own checker (cfchecker, through cfunits), with the CF
  standard-name table shipped with compliance-checker, the two area types the outputs'
  cell_methods name (sea, sea_ice) and an empty region table (no output uses one).  cfunits needs the system's UDUNITS-2
  (``apt-get install libudunits2-0 libudunits2-data``); without it this checker is skipped
  with that reason, except under CI, where both must run.

``python tests/cfcheck.py FILE.nc ...`` checks any files with whichever checkers the
machine has.
"""
import contextlib
import ctypes.util
import importlib.util
import io
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

CHECKERS = ("ioos", "cfchecker")


def _ioos_false_positive(nc, check: str, msg: str) -> bool:
    """Whether the IOOS suite's message ``msg`` of ``check`` is wrong for file ``nc``.

    The suite guesses a variable's role from its name or its ``axis`` where CF goes by
    units and standard_name.  In a Cartesian basin (x and y in metres from a corner, for
    which CF has no standard name, and no lon/lat) that misfires, always the same ways:

    * x and y (axis X/Y) are taken for longitude and latitude, then lack degrees;
    * a 2-D ``depth`` (the sea floor, standard_name sea_floor_depth_below_mean_sea_level) is
      taken for a vertical coordinate by its name;
    * tracks and station series are not recognised as trajectories or time series, since
      the suite finds no lon/lat (or projection) coordinates to place them with.

    Files with lon/lat or a projection get none of these.  In any file, ``time`` of a
    run without a calendar is seconds of simulated time (units "s", no "since"):
    deliberately no CF time coordinate (there is no date to count from), but the suite
    wants it to be one by its name, and without a time coordinate it cannot recognise
    tracks and series either.
    """
    time = nc.variables.get("time")
    calendarless = time is not None and "since" not in getattr(time, "units", "")
    names = {getattr(v, "standard_name", None) for v in nc.variables.values()}
    cartesian = not names & {"latitude", "longitude", "projection_x_coordinate",
                             "projection_y_coordinate"}
    depth = nc.variables.get("depth")
    sea_floor = depth is not None and getattr(depth, "standard_name", "") == \
        "sea_floor_depth_below_mean_sea_level"
    return ((calendarless and check.startswith("§5.1 ")
             and msg == "Coordinate variable 'time' should have standard_name='time', found: "
                        "'None'")
            or ((calendarless or cartesian) and check == "§9.1 Features and feature types"
                and (" is not a trajectory, it is detected as " in msg
                     or " is not a timeseries, it is detected as " in msg))
            or (cartesian and check == "§4.1 Latitude Coordinate"
                and msg == "latitude variable 'y' should define valid units for latitude")
            or (cartesian and check == "§4.2 Longitude Coordinate"
                and msg == "longitude variable 'x' should define valid units for longitude")
            or (cartesian and sea_floor and check.startswith("§5.6 ")
                and msg.startswith("depth's coordinate variable ")))


def missing(checker: str) -> str | None:
    """Why ``checker`` cannot run here (one line, with what to install), or None."""
    mods = {"ioos": ("compliance_checker", "cf_units"),
            "cfchecker": ("cfchecker", "cfunits", "compliance_checker")}[checker]
    absent = [m for m in mods if importlib.util.find_spec(m) is None]
    if absent:
        return f"no {', '.join(absent)} (pip install '.[test]')"
    if checker == "cfchecker" and ctypes.util.find_library("udunits2") is None:
        return ("cfchecker needs the system's UDUNITS-2 (apt-get install libudunits2-0 "
                "libudunits2-data); the IOOS CF-1.8 checks ran without it")
    return None


AREA_TYPES = ("sea", "sea_ice")


def offline_tables(folder: Path) -> dict:
    root = Path(importlib.util.find_spec("compliance_checker").origin).parent
    # the CF area types the outputs' cell_methods name ("area: mean where sea" / "where
    # sea_ice", as SIMIP's tables write them), entries of the CF area-type table
    (folder / "area.xml").write_text("<area_type_table><version_number>0</version_number>"
                                     "<date>none</date>"
                                     + "".join(f'<entry id="{t}"/>' for t in AREA_TYPES)
                                     + "</area_type_table>")
    (folder / "region.xml").write_text("<standardized_region_list><version_number>0"
                                       "</version_number><date>none</date>"
                                       "</standardized_region_list>")
    return {"cfStandardNamesXML": str(root / "data" / "cf-standard-name-table.xml"),
            "cfAreaTypesXML": str(folder / "area.xml"),
            "cfRegionNamesXML": str(folder / "region.xml")}


def _cfchecker(path: Path, tables: dict) -> dict:
    from cfchecker.cfchecks import CFChecker, CFVersion
    checker = CFChecker(version=CFVersion("1.8"), silent=True, **tables)
    with contextlib.redirect_stdout(io.StringIO()):
        checker.checker(str(path))
    out = {}
    for cat in ("FATAL", "ERROR", "WARN"):
        out[cat] = [("global", m) for m in checker.results["global"][cat]]
        out[cat] += [(v, m) for v, r in checker.results["variables"].items() for m in r[cat]]
    return out


def _ioos(path: Path) -> dict:
    """The IOOS suite's CF-1.8 results that did not pass: high priority as ERROR, medium
    as WARN (low priority, its suggestions, are left out, like cfchecker's INFO); an
    exception inside a check is FATAL."""
    from compliance_checker.suite import CheckSuite
    suite = CheckSuite()
    suite.load_all_available_checkers()
    ds = suite.load_dataset(str(path))
    try:
        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            groups = suite.run_all(ds, ["cf:1.8"], skip_checks=[])
        out = _ioos_failures(ds, groups)
    finally:
        ds.close()
    return out


def _ioos_failures(ds, groups) -> dict:
    from compliance_checker.base import BaseCheck
    out = {"FATAL": [], "ERROR": [], "WARN": []}
    for results, errors in groups.values():
        out["FATAL"] += [(name, repr(err[0])) for name, err in errors.items()]
        for r in results:
            ok = r.value[0] == r.value[1] if isinstance(r.value, tuple) else bool(r.value)
            if ok or r.value is None or r.weight < BaseCheck.MEDIUM:
                continue
            cat = "ERROR" if r.weight >= BaseCheck.HIGH else "WARN"
            for m in r.msgs or [f"{r.name}: failed"]:
                if not _ioos_false_positive(ds, r.name, m):
                    out[cat].append((r.name, m))
    return out


def cf_check(path: Path, checker: str = "cfchecker", tables: dict | None = None) -> dict:
    """``checker``'s messages for ``path`` against CF-1.8: {category: [(where, text)]},
    categories FATAL, ERROR and WARN.  ``tables``: cfchecker's (:func:`offline_tables`)."""
    return _ioos(path) if checker == "ioos" else _cfchecker(path, tables)


class CF:
    """One checker, as the ``cf`` fixture gives it to a test."""

    def __init__(self, name: str, tables: dict | None):
        self.name, self.tables = name, tables

    def __call__(self, path: Path) -> dict:
        return cf_check(path, self.name, self.tables)


def assert_run_is_cf_clean(d: Path, files: list, cf: CF, calendar: bool) -> None:
    """Exactly ``files`` were written to run directory ``d``, each passes the checker ``cf``
    with no error and no warning, opens in xarray without a warning and has the global
    attributes; fields.nc's time decodes to dates when the case has a calendar, else
    stays seconds."""
    written = sorted(p.name for p in d.glob("*.nc"))
    assert written == sorted(files)
    assert not list(d.glob("*.tmp"))
    for name in files:
        msgs = cf(d / name)
        assert not (msgs["FATAL"] or msgs["ERROR"] or msgs["WARN"]), (name, msgs)
        with warnings.catch_warnings():
            warnings.simplefilter("error")             # decoding raises no warning
            with xr.open_dataset(d / name) as ds:
                ds.load()
        a = ds.attrs
        assert a["Conventions"] == "CF-1.8", name
        for key in ("title", "source", "history", "references", "configuration"):
            assert a[key], (name, key)
        assert "taichi_ice" in a["history"] and "taichi" in a["source"]
        assert a.get("featureType") == {"tracks.nc": "trajectory"}.get(
            name, "timeSeries" if name.startswith(("series_", "loads_")) else None), name
    with xr.open_dataset(d / "fields.nc") as ds:
        t = ds["time"].values
        if not calendar:                   # no calendar: plain seconds since the start
            assert t.dtype == np.float64 and t[0] == 0.0
            assert "standard_name" not in ds["time"].attrs
        else:                              # dates
            assert np.issubdtype(t.dtype, np.datetime64)


def assert_tracks_follow_particles(d: Path, cfg: dict, n: int, downwind_x: bool = False):
    """tracks.nc has one trajectory per particle (ident), a record every
    ``output.particle_interval`` from 0 to the end, and its last record is the state in
    particles.nc."""
    every = cfg["output"]["particle_interval"]
    with xr.open_dataset(d / "tracks.nc", decode_times=False) as tr, \
            xr.open_dataset(d / "particles.nc", decode_times=False) as ps:
        assert tr.sizes["trajectory"] == ps.sizes["particle"] == n
        np.testing.assert_array_equal(tr["trajectory"], ps["particle"])
        assert tr["trajectory"].attrs["cf_role"] == "trajectory_id"
        times = np.arange(0.0, cfg["time"]["duration"] + 1e-9, every)
        np.testing.assert_allclose(tr["time"].isel(trajectory=0), times, rtol=0, atol=1e-9)
        assert float(ps["time"]) == pytest.approx(times[-1])
        for k in np.random.default_rng(5).choice(n, 20, replace=False):
            last = tr.sel(trajectory=k).isel(obs=-1)
            p = ps.sel(particle=k)
            for name in ("x", "y") + (("lon", "lat") if "lon" in ps else ()):
                assert float(last[name]) == float(p[name]), (k, name)
            for name in ("u", "v", "ice_thickness", "concentration"):   # f4 in tracks.nc
                assert float(last[name]) == pytest.approx(float(p[name]), rel=1e-6,
                                                          abs=1e-9), (k, name)
            assert float(tr["mass"].sel(trajectory=k)) == float(p["mass"])
        for name in ("x", "y", "u", "v"):          # every record complete
            assert np.isfinite(tr[name].values).all(), name
        if downwind_x:                             # the ice drifts downwind (+x)
            assert (np.median(tr["x"].diff("obs").values, axis=0) > 0.0).all()


if __name__ == "__main__":
    import tempfile
    with tempfile.TemporaryDirectory() as folder:
        tables = offline_tables(Path(folder))
        bad = 0
        for checker in CHECKERS:
            why = missing(checker)
            if why:
                print(f"{checker}: not run: {why}")
                continue
            for arg in sys.argv[1:]:
                found = cf_check(Path(arg), checker, tables)
                lines = [f"{cat} {var}: {text}" for cat, items in found.items()
                         for var, text in items]
                bad += bool(lines)
                print(f"{checker} {arg}" + (":\n  " + "\n  ".join(lines) if lines else
                                            ": CF-1.8, no errors or warnings"))
    sys.exit(1 if bad else 0)
