"""The Python API (the names ``resetfx/__init__.py`` exports) is documented in numpydoc form, as
python-control checks its own with ``numpydoc.docscrape``: every exported function has a summary and
``Parameters`` (one entry per argument, with a description) and ``Returns`` sections; every exported
class has a summary and ``Parameters`` or ``Attributes``.  The lazily loaded names resolve, and none
comes from the app layer (the API sits below the CLI).
"""
from __future__ import annotations

import inspect

import numpydoc.docscrape as numpydoc   # the test extra has it: missing is a failure, not a skip
import pytest

import resetfx

EXPORTS = sorted(n for n in resetfx.__all__ if n != "__version__")


def test_the_api_exports_a_real_surface():
    assert len(EXPORTS) >= 15
    assert set(dir(resetfx)) >= set(EXPORTS)


@pytest.mark.parametrize("name", EXPORTS)
def test_export_resolves_below_the_app(name):
    obj = getattr(resetfx, name)
    mod = inspect.getmodule(obj).__name__
    assert mod.startswith("resetfx.") and not mod.startswith("resetfx.app"), mod


def _params(obj) -> list[str]:
    sig = inspect.signature(obj)
    return [p.name for p in sig.parameters.values()
            if p.name not in ("self", "cls") and not p.name.startswith("_") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


@pytest.mark.parametrize("name", EXPORTS)
def test_export_has_a_numpydoc_docstring(name):
    obj = getattr(resetfx, name)
    doc = inspect.getdoc(obj) or ""
    assert doc.strip(), f"{name} has no docstring"
    if inspect.isclass(obj):
        parsed = numpydoc.ClassDoc(obj, config={"show_class_members": False})
        assert parsed["Summary"], f"{name}: no summary line"
        if issubclass(obj, Exception):
            return
        assert parsed["Parameters"] or parsed["Attributes"], f"{name}: no Parameters or Attributes section"
        return
    parsed = numpydoc.FunctionDoc(obj)
    assert parsed["Summary"], f"{name}: no summary line"
    documented = {p.name.split(":")[0].strip() for p in parsed["Parameters"]}
    expanded = set()
    for d in documented:   # numpydoc allows "a, b : int"
        expanded |= {x.strip() for x in d.split(",")}
    missing = [p for p in _params(obj) if p not in expanded]
    assert not missing, f"{name}: parameters without a description: {missing}"
    for p in parsed["Parameters"]:
        assert p.desc and any(line.strip() for line in p.desc), f"{name}: parameter {p.name} has no description"
    assert parsed["Returns"] or parsed["Yields"], f"{name}: no Returns section"
