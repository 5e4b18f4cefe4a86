"""Every ```python block of docs/api.md runs: in order, in one namespace (as a reader types them into
one session), in a temporary folder.  An example that stops working fails here."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

import control  # noqa: E402,F401  the examples use python-control: the test extra installs it; missing is a failure

DOC = Path(__file__).resolve().parents[2] / "docs" / "api.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```", DOC.read_text(encoding="utf-8"), flags=re.S | re.M)


def test_the_page_has_examples():
    assert len(BLOCKS) >= 8


@pytest.mark.tools
def test_every_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "api_md"}
    for i, code in enumerate(BLOCKS):
        try:
            exec(compile(code, f"docs/api.md block {i + 1}", "exec"), ns)
        except Exception as exc:   # name the block: the traceback's file name is the block
            raise AssertionError(f"docs/api.md example {i + 1} failed: {type(exc).__name__}: {exc}\n{code}") from exc
