"""The API reference, generated from the docstrings with pdoc (HTML, offline).

    python tools/api_docs.py [--out docs/api]

pdoc rather than Sphinx autodoc: one pip-installable package with no configuration tree
(conf.py, index.rst, a theme) to keep beside the Markdown docs, it reads the numpy-style
docstrings and the type hints as they are, needs no network, and builds in seconds.  The
modules are the public API (:data:`MODULES`); a warning while building (a docstring or
annotation pdoc cannot read) makes this tool fail, so that the slow layer keeps the
reference clean (tests/tools/test_api_docs.py).  Importing them initialises nothing
(taichi_ice never calls ti.init at import).
"""
from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

MODULES = ["taichi_ice", "taichi_ice.config", "taichi_ice.cases_data",
           "taichi_ice.output.result", "taichi_ice.driver.simulation",
           "taichi_ice.driver.ensemble", "taichi_ice.backend"]


def build(out: Path) -> list[str]:
    """Write the HTML reference of :data:`MODULES` into ``out``; returns the warnings
    (other packages' DeprecationWarnings aside)."""
    import os
    os.environ.setdefault("PDOC_ALLOW_EXEC", "1")   # Taichi's import asks `uname -p`
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "false")
    os.environ.setdefault("TI_LOG_LEVEL", "warn")
    import pdoc
    import pdoc.render
    pdoc.render.configure(docformat="numpy", show_source=False,
                          footer_text="taichi_ice API reference")
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    here = os.getcwd()
    # pdoc takes a name that is also a folder of the working directory (the checkout's
    # taichi_ice/ beside an installed, non-editable copy) for either, and warns: the names
    # are looked up from the output folder, so they are the package Python imports
    os.chdir(out)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            pdoc.pdoc(*MODULES, output_directory=out)
    finally:
        os.chdir(here)
    return [f"{w.category.__name__}: {w.message}" for w in caught
            if w.category is not DeprecationWarning or "taichi_ice" in str(w.filename)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="docs/api", help="output folder (HTML)")
    args = ap.parse_args(argv)
    found = build(Path(args.out))
    for line in found:
        print(f"api_docs: warning: {line}", file=sys.stderr)
    print(f"{args.out}/index.html ({len(MODULES)} modules)")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
