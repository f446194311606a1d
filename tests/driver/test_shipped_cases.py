"""The shipped cases as package data (issue 37): ``taichi-ice cases`` lists them,
``taichi-ice run NAME`` runs one from any directory, ``taichi-ice cases copy NAME DIR``
copies one with its input files; the wheel's package-data patterns hold every file of
cases/ (.ci/run builds the wheel, installs it in a fresh venv and runs a case by name)."""
import fnmatch
import subprocess

from conftest import ROOT
from test_cli import cli

from taichi_ice import cases_data
from taichi_ice.config import load_case, tomllib

SHIPPED = sorted((ROOT / "cases").glob("*.toml"))


def test_the_package_finds_the_repository_cases():
    assert cases_data.names() == [p.stem for p in SHIPPED] and len(SHIPPED) >= 5
    assert cases_data.path("ridging").read_bytes() == (ROOT / "cases" / "ridging.toml").read_bytes()
    assert cases_data.path("no_such_case") is None


def test_every_file_of_cases_is_package_data():
    """What git holds under cases/ matches one of pyproject's package-data patterns for
    taichi_ice (taichi_ice/cases is the link to cases/): a new input folder one level
    deeper would not install with the wheel."""
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())[
        "tool"]["setuptools"]["package-data"]["taichi_ice"]
    files = subprocess.run(["git", "ls-files", "cases"], cwd=ROOT, capture_output=True,
                           text=True).stdout.split()
    if not files:               # not a git checkout: the folder as it is
        files = [str(p.relative_to(ROOT)) for p in (ROOT / "cases").rglob("*") if p.is_file()]
    assert "cases/bohai/wind_jz20-2_standin.csv" in files
    assert all(any(fnmatch.fnmatch(f, pat) for pat in patterns) for f in files), files
    assert (ROOT / "taichi_ice" / "cases").resolve() == (ROOT / "cases").resolve()
    assert "py.typed" in patterns and (ROOT / "taichi_ice" / "py.typed").is_file()


def test_cases_lists_each_with_its_description(tmp_path):
    r = cli("cases", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert [ln.split()[0] for ln in lines] == [p.stem for p in SHIPPED]
    ridging = tomllib.loads((ROOT / "cases" / "ridging.toml").read_text())["case"]
    assert lines[[p.stem for p in SHIPPED].index("ridging")].split(None, 1)[1] == \
        ridging["description"]


def test_a_bare_name_that_is_no_case_is_one_line_naming_the_cases(tmp_path):
    r = cli("run", "ridgin", cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "ridgin" in r.stderr and "ridging, ridging_225" in r.stderr
    assert "Traceback" not in r.stderr and not any(tmp_path.iterdir())


def test_copy_writes_the_case_and_its_inputs_and_never_overwrites(tmp_path):
    r = cli("cases", "copy", "bohai", "mine", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    dest = tmp_path / "mine"
    for rel in ["bohai.toml", "bohai/ice_standin_20040122.nc", "bohai/tides_nao99b.csv",
                "bohai/wind_jz20-2_standin.csv", "bohai/README.md"]:
        assert (dest / rel).read_bytes() == (ROOT / "cases" / rel).read_bytes(), rel
    cfg = load_case(dest / "bohai.toml")            # its files found beside the copy
    assert cfg["wind"]["file"] == str((dest / "bohai" / "wind_jz20-2_standin.csv").resolve())
    (dest / "bohai" / "tides_nao99b.csv").write_text("edited")
    r = cli("cases", "copy", "bohai", "mine", cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "exists" in r.stderr
    assert (dest / "bohai" / "tides_nao99b.csv").read_text() == "edited"
    r = cli("cases", "copy", "bohia", "other", cwd=tmp_path)
    assert r.returncode == 2 and "bohai, bohai_ensemble" in r.stderr
    assert not (tmp_path / "other").exists()


def test_a_shipped_case_by_name_from_an_empty_directory(tmp_path, monkeypatch):
    """``taichi-ice run ridging`` and ``taichi_ice.run("ridging")`` read the case through
    load_case, which takes a shipped case's name in a folder without cases/ (.ci/run runs
    one so, from the installed wheel); a file of that name there comes first."""
    monkeypatch.chdir(tmp_path)
    by_name = load_case("ridging", ["time.duration=18"])
    assert by_name == load_case(ROOT / "cases" / "ridging.toml", ["time.duration=18"])
    (tmp_path / "ridging").write_text('[case]\nname = "mine"\n')
    assert load_case("ridging")["case"]["name"] == "mine"


def test_an_ensemble_of_shipped_files_by_name(tmp_path, monkeypatch):
    """``taichi-ice ensemble bohai --ensemble bohai_ensemble`` from any directory: the
    shipped case and its 16-member table (checked, not run)."""
    from taichi_ice.driver.members import load_ensemble
    monkeypatch.chdir(tmp_path)
    ens = load_ensemble("bohai", "bohai_ensemble")
    assert ens.base["case"]["name"] == "bohai" and ens.n_members == 16
