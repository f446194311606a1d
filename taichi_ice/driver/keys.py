"""The case-key reference, made from the schema: ``taichi-ice keys`` prints it, and
``docs/case-keys.md`` is its Markdown (``taichi-ice keys --markdown``), so the reference
cannot drift from what the loader accepts (tests/driver/test_docs.py compares the file)."""
from __future__ import annotations

import textwrap

from ..schema import STRUCTURE

HEADER = """# Case keys

Every key of a case file, as `taichi_ice.config` checks it: its unit, default and allowed
values. Made by `taichi-ice keys --markdown` from the schema; do not edit by hand (a test
fails when this file and the schema differ). Units are SI; a key left out takes its
default; an unknown key, a wrong type or a value out of range is a one-line error.
"""


def _default(key) -> str:
    d = key.default
    if d is None:
        return "(derived)"
    if isinstance(d, bool):
        return "true" if d else "false"
    if isinstance(d, str):
        return f'"{d}"'
    if isinstance(d, float):
        return f"{d:g}"
    return str(d)


def _rows(schema):
    for section, keys in [*schema.items(), ("structure", STRUCTURE)]:
        for name, key in keys.items():
            yield f"{section}.{name}", key


STRUCTURE_NOTE = """
Any number of `[[structure]]` tables, one per structure: the run writes the ice load on
each, `loads_<name>.nc` (see [Ice loads](loads.md)). The densities and gravity are
those of `[physics]`.
"""


def markdown(schema) -> str:
    """The reference as Markdown: a table per section, then the ``[[structure]]`` keys
    (:data:`taichi_ice.schema.STRUCTURE`)."""
    out = [HEADER]
    tables = [(f"[{s}]", s, keys, "") for s, keys in schema.items()]
    tables.append(("[[structure]]", "structure", STRUCTURE, STRUCTURE_NOTE))
    for title, section, keys, note in tables:
        out.append(f"\n## {title}\n" + note)
        out.append("| key | unit | default | allowed | meaning |")
        out.append("|---|---|---|---|---|")
        for name, key in keys.items():
            cells = (f"`{section}.{name}`", key.unit, f"`{_default(key)}`", key.allowed(),
                     key.doc)
            out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(out) + "\n"


def text(schema, width: int = 88, only: str | None = None) -> str:
    """The reference for a terminal: a key a line, its meaning indented below; ``only``: a
    section (``solver``) or one key (``solver.method``; ``structure`` for the
    ``[[structure]]`` keys), else :class:`ValueError` with the one line to print."""
    rows = list(_rows(schema))
    if only is not None:
        chosen = [(f, k) for f, k in rows if f == only or f.split(".", 1)[0] == only]
        if not chosen:
            sections = ", ".join([*schema, "structure"])
            raise ValueError(f"keys {only}: no such section or key; allowed: a section "
                             f"({sections}) or one of its keys, e.g. solver.method")
        rows = chosen
    out = []
    for full, key in rows:
        unit = f" [{key.unit}]" if key.unit else ""
        out.append(f"{full}{unit} = {_default(key)}   ({key.allowed()})")
        if key.doc:
            out.extend(textwrap.wrap(key.doc, width, initial_indent="    ",
                                     subsequent_indent="    "))
    return "\n".join(out) + "\n"
