"""The shipped cases: ``taichi_ice/cases/*.toml`` and the input files they name, installed
with the package (as Veros' ``copy-setup`` and Oceananigans' examples come with theirs).

``taichi-ice run ridging`` runs one by name from any directory, ``taichi-ice cases`` lists
them and ``taichi-ice cases copy bohai DIR`` copies one with its input files, to edit.  In a
git checkout ``taichi_ice/cases`` is a link to the repository's ``cases/``; a wheel holds
the files themselves.
"""
from __future__ import annotations

import shutil
import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:                                   # (the same reader as taichi_ice.config's)
    import tomli as tomllib

from .errors import ConfigError
from .schema import FILE_KEYS

CASES_DIR = Path(__file__).parent / "cases"


def names() -> list[str]:
    """The shipped cases' names (their file names without ``.toml``), sorted."""
    return sorted(p.stem for p in CASES_DIR.glob("*.toml"))


def path(name: str) -> Path | None:
    """The case file of the shipped case ``name``, or None."""
    p = CASES_DIR / f"{name}.toml"
    return p if name in names() else None


def _tables(name: str) -> dict[str, Any]:
    """A shipped case's tables (load_case checks them when the case is run; this module
    stays below taichi_ice.config, which resolves names through it)."""
    tables: dict[str, Any] = tomllib.loads((CASES_DIR / f"{name}.toml").read_text("utf-8"))
    return tables


def description(name: str) -> str:
    """The case's ``case.description``, or its first comment line."""
    text = (CASES_DIR / f"{name}.toml").read_text(encoding="utf-8")
    desc = _tables(name).get("case", {}).get("description", "")
    if not desc:
        comments = [ln.lstrip("# ").strip() for ln in text.splitlines() if ln.startswith("#")]
        desc = comments[0] if comments else ""
    desc = " ".join(desc.split()).rstrip(":")
    if "case" not in _tables(name) and "ensemble" in _tables(name):
        desc = f"[ensemble] table for taichi-ice ensemble --ensemble: {desc}"
    return desc


def input_files(name: str) -> list[Path]:
    """The input files the case names (relative to the case file), as paths relative to
    :data:`CASES_DIR`, with the other files of their folders (a README of their
    sources)."""
    tables = _tables(name)
    found: set[Path] = set()
    for section, key in FILE_KEYS:
        value = tables.get(section, {}).get(key)
        if isinstance(value, str) and value and not Path(value).is_absolute():
            rel = Path(value)
            found.add(rel)
            if rel.parent != Path("."):
                found.update(p.relative_to(CASES_DIR) for p in (CASES_DIR / rel.parent).iterdir()
                             if p.is_file())
    return sorted(found)


def copy(name: str, dest: str | Path) -> list[Path]:
    """Copy the shipped case ``name`` and its input files into the folder ``dest`` (made if
    missing), keeping their relative paths; refuses (:class:`ConfigError`, nothing
    copied) where a file would be overwritten.  Returns the files written."""
    if path(name) is None:
        raise unknown(name)
    dest = Path(dest)
    files = [Path(f"{name}.toml")] + input_files(name)
    if dest.exists() and not dest.is_dir():
        raise ConfigError(f"{dest}: not a directory; allowed: a folder to copy the case into")
    there = [dest / f for f in files if (dest / f).exists()]
    if there:
        raise ConfigError(f"{there[0]}: exists; allowed: a folder without the case's files "
                          "(nothing is overwritten)")
    written = []
    for f in files:
        (dest / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(CASES_DIR / f, dest / f)
        written.append(dest / f)
    return written


def unknown(name: str) -> ConfigError:
    """The one-line error for a name that is neither a file nor a shipped case."""
    return ConfigError(f"{name}: no such case file and no shipped case of that name; "
                       "allowed: a case file (.toml) or one of " + ", ".join(names()))


def resolve(case: str | Path) -> Path:
    """The case file ``case`` names: the path itself when it exists or looks like a path
    (has a folder or ``.toml``), else the shipped case of that name; a bare name that is
    neither is one line (:func:`unknown`)."""
    p = Path(case)
    if p.exists() or p.suffix == ".toml" or len(p.parts) > 1:
        return p
    shipped = path(str(case))
    if shipped is None:
        raise unknown(str(case))
    return shipped
