"""The command's own help (issue 37): examples, exit codes and where the docs are in
``--help`` and ``run --help``; ``taichi-ice keys SECTION|KEY`` prints one section or key,
an unknown one is one line and exit code 2."""
import pytest

from taichi_ice.config import SCHEMA
from taichi_ice.driver.cli import main


def _run(capsys, *args):
    try:
        code = main(list(args))
    except SystemExit as exc:           # --help exits through argparse
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("args", [["--help"], ["run", "--help"]])
def test_help_has_examples_exit_codes_and_the_docs(capsys, args):
    code, out, _ = _run(capsys, *args)
    assert code == 0
    assert "examples:" in out and "taichi-ice run ridging" in out
    for line in ("  0 ", "  2 ", "  3 ", "  130 "):
        assert line in out, line
    if args == ["--help"]:
        assert "docs/cli.md" in out and "taichi-ice cases" in out
    else:
        assert "--resume" in out and "whole numbers of time.dt" in out


def test_keys_of_one_section_and_one_key(capsys):
    code, everything, _ = _run(capsys, "keys")
    assert code == 0
    code, solver, _ = _run(capsys, "keys", "solver")
    assert code == 0
    heads = [ln.split(" ", 1)[0] for ln in solver.splitlines() if not ln.startswith(" ")]
    assert heads == [f"solver.{k}" for k in SCHEMA["solver"]]
    assert solver in everything
    code, one, _ = _run(capsys, "keys", "solver.method")
    assert code == 0 and one.startswith("solver.method = ") and one in solver
    assert len([ln for ln in one.splitlines() if not ln.startswith(" ")]) == 1
    code, structure, _ = _run(capsys, "keys", "structure")
    assert code == 0 and structure.startswith("structure.name")


@pytest.mark.parametrize("what", ["solvr", "solver.methd", "solver."])
def test_an_unknown_section_or_key_is_one_line(capsys, what):
    code, out, err = _run(capsys, "keys", what)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert what in err and "solver" in err and "Traceback" not in err
