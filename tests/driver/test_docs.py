"""The documentation that is made from the code stays made from it: docs/case-keys.md is
`taichi-ice keys --markdown`, and `taichi-ice keys` lists every key of the schema."""
from pathlib import Path

from taichi_ice.config import SCHEMA, load_case
from taichi_ice.driver.cli import main
from taichi_ice.driver.keys import markdown

DOC = Path(__file__).resolve().parents[2] / "docs" / "case-keys.md"


def test_case_keys_doc_is_the_schema():
    assert DOC.read_text(encoding="utf-8") == markdown(SCHEMA), (
        "docs/case-keys.md is out of date: run `taichi-ice keys --markdown > "
        "docs/case-keys.md`")


def test_keys_command_lists_every_key_with_its_default(capsys):
    assert main(["keys"]) == 0
    out = capsys.readouterr().out
    cfg = load_case({}, check_files=False)          # every default, as the loader gives
    for section, keys in SCHEMA.items():
        for name, key in keys.items():
            assert f"\n{section}.{name}" in "\n" + out, f"{section}.{name}"
    assert 'wind.direction [degree] = 270   (a number >= 0 and <= 360 (degree))' in out
    assert cfg["wind"]["direction"] == 270.0
    assert main(["keys", "--markdown"]) == 0
    assert capsys.readouterr().out == DOC.read_text(encoding="utf-8")
