"""The README keeps its promises: the parameter table is the one params/ declares."""

from __future__ import annotations

import re
from pathlib import Path

from params.__main__ import markdown_table

ROOT = Path(__file__).resolve().parent.parent


def test_readme_parameter_table_is_current() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    match = re.search(r"<!-- params:start -->\n(.*?)<!-- params:end -->", text, flags=re.S)
    assert match, "README.md lost its <!-- params:start/end --> markers"
    assert match.group(1) == markdown_table(), "README parameter table is stale: run bash scripts/readme_params"


def test_readme_quick_start_commands_exist() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "bash scripts/setup && .venv/bin/nsb-run" in text
    assert "bash scripts/test" in text
    assert (ROOT / "scripts" / "setup").exists()
    assert (ROOT / "scripts" / "test").exists()
