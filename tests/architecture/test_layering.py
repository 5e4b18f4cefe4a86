"""The package layering of resetfx, checked over every import in ``src/resetfx`` (top level and inside
functions, ``import`` and ``from ... import``, relative and absolute), by parsing the source.

The rule (docs/architecture.md): packages form a stack, each imports only from packages *below* it
(or from itself); the CLI (``app``) sits on top and nothing imports it; no module imports a private
name (``_x``) of another package; the module graph has no cycle.  There is no exception list.

The checker is tested as an adversary would test it: fed small synthetic trees with an upward edge,
a cycle, a function-level import, a relative import and a private cross-package name, it must refuse
each one (otherwise a checker that never finds anything would pass).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src" / "resetfx"

#: bottom to top; a package may import from any package listed before it.
LAYERS = ("core", "model", "analysis", "fixedpoint", "codegen", "toolchain", "emulation",
          "verification", "flow", "experiments", "reports", "app")
#: modules directly in resetfx/ (not in a package): where they sit in the stack.  ``resetfx`` itself is
#: the Python API (it re-exports names of the packages) and sits just below the app; ``__main__`` runs the app.
ROOT_MODULES = {"resetfx": len(LAYERS) - 1.5, "resetfx.__main__": len(LAYERS)}


def _modules(root: Path, top: str = "resetfx") -> dict[str, Path]:
    mods = {}
    for f in sorted(root.rglob("*.py")):
        rel = f.relative_to(root).with_suffix("")
        name = ".".join((top,) + rel.parts)
        if name.endswith(".__init__"):
            name = name[: -len(".__init__")]
        mods[name] = f
    return mods


def _imports(name: str, path: Path, mods: dict[str, Path], top: str = "resetfx"):
    """(imported module, imported name or None, line) for every import of a module of the package."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name == top or a.name.startswith(top + "."):
                    yield a.name, None, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                if not is_pkg:
                    base = base[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not (mod == top or mod.startswith(top + ".")):
                continue
            for a in node.names:
                sub = f"{mod}.{a.name}"
                if sub in mods:
                    yield sub, None, node.lineno
                else:
                    yield mod, a.name, node.lineno


def _layer(mod: str, top: str = "resetfx") -> tuple[str, int]:
    if mod in ROOT_MODULES:
        return mod, ROOT_MODULES[mod]
    pkg = mod.split(".")[1]
    if pkg not in LAYERS:
        raise LookupError(f"{mod}: package {pkg!r} is not in LAYERS")
    return pkg, LAYERS.index(pkg)


def violations(root: Path = SRC, top: str = "resetfx") -> list[str]:
    """Every breach of the layering rule in the tree below ``root``, one line each."""
    mods = _modules(root, top)
    out, graph = [], {m: set() for m in mods}
    for name, path in mods.items():
        try:
            here, lvl = _layer(name, top)
        except LookupError as exc:
            out.append(str(exc))
            continue
        for mod, imported, line in _imports(name, path, mods, top):
            where = f"{path.relative_to(root.parent)}:{line}"
            if mod not in mods:
                out.append(f"{where}: imports {mod}, which does not exist")
                continue
            if mod != name:
                graph[name].add(mod)
            try:
                there, tl = _layer(mod, top)
            except LookupError as exc:
                out.append(f"{where}: {exc}")
                continue
            if tl > lvl:
                out.append(f"{where}: {here} imports {mod} from the layer above ({there})")
            if imported and imported.startswith("_") and not imported.endswith("__") and there != here:
                out.append(f"{where}: {here} imports the private name {imported} of {there}")
    # cycles (Tarjan-free: DFS with colours; the graph is small)
    colour, stack = {}, []

    def visit(m):
        colour[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            # a package __init__ importing its own modules is not a cycle with them
            if m.startswith(n + ".") or n.startswith(m + "."):
                continue
            if colour.get(n) == 1:
                out.append("import cycle: " + " -> ".join(stack[stack.index(n):] + [n]))
            elif n not in colour:
                visit(n)
        stack.pop()
        colour[m] = 2

    for m in sorted(graph):
        if m not in colour:
            visit(m)
    return out


def test_the_package_has_no_upward_edge_no_cycle_and_no_private_cross_package_import():
    found = violations()
    assert not found, "layering violations:\n" + "\n".join(found)


def test_every_layer_exists_and_holds_modules():
    for pkg in LAYERS:
        assert (SRC / pkg / "__init__.py").is_file(), pkg
        assert len(list((SRC / pkg).glob("*.py"))) >= 2, f"{pkg} has no module besides __init__"


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "resetfx"
    for rel, text in files.items():
        f = root / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    for pkg in LAYERS:
        (root / pkg).mkdir(parents=True, exist_ok=True)
        (root / pkg / "__init__.py").touch()
    (root / "__init__.py").touch()
    return root


@pytest.mark.parametrize("files, expected", [
    ({"core/a.py": "from resetfx.model import b\n", "model/b.py": ""}, "from the layer above"),
    ({"core/a.py": "def f():\n    import resetfx.app.c\n", "app/c.py": ""}, "from the layer above"),
    ({"model/a.py": "def f():\n    from ..flow import spec\n", "flow/spec.py": ""}, "from the layer above"),
    ({"flow/a.py": "from resetfx.core.b import _secret\n", "core/b.py": "_secret = 1\n"}, "private name"),
    ({"core/a.py": "from . import b\n", "core/b.py": "from resetfx.core import a\n"}, "import cycle"),
    ({"core/a.py": "from resetfx.nowhere import x\n"}, "does not exist"),
    ({"extra/a.py": ""}, "not in LAYERS"),
])
def test_the_checker_finds_each_kind_of_breach(tmp_path, files, expected):
    found = violations(_tree(tmp_path, files))
    assert any(expected in v for v in found), found


def test_the_checker_accepts_a_downward_tree(tmp_path):
    root = _tree(tmp_path, {"app/a.py": "from resetfx.flow import b\nfrom resetfx.core.c import x\n",
                            "flow/b.py": "def f():\n    from ..core import c\n", "core/c.py": "x = 1\n"})
    assert violations(root) == []
