"""The compiled-template cache (core/templates, core/cache_dirs): what it writes, that it changes no
rendered byte, and that a damaged cache file is compiled anew instead of breaking a render."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: Renders the C files of the committed paper controller from its committed IR (the truth: the
#: committed ``generated/picglp_seq1/*.c|h``, rendered when they were generated).
RENDER = f"""
import json, sys
from resetfx.codegen.c_lang import render_c
from resetfx.fixedpoint.ir_load import from_dict
files = render_c(from_dict(json.load(open({str(ROOT / "generated/picglp_seq1/ir.json")!r}))))
sys.stdout.write("".join(files[k] for k in sorted(files)))
"""
COMMITTED = "".join((ROOT / "generated/picglp_seq1" / n).read_text() for n in ("picglp_seq1.c", "picglp_seq1.h"))


def _render_in_process(tmp: Path, code: str) -> str:
    env = dict(os.environ, RESETFX_CACHE_DIR=str(tmp))
    return subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True).stdout


def test_cache_folder_follows_the_root_variable(tmp_path, monkeypatch):
    from resetfx.core.cache_dirs import cache_folder
    monkeypatch.setenv("RESETFX_CACHE_DIR", str(tmp_path / "root"))
    assert cache_folder("templates") == tmp_path / "root" / "templates"
    assert (tmp_path / "root" / "templates").is_dir()


def test_compiled_templates_are_kept_and_render_the_same_bytes(tmp_path):
    first = _render_in_process(tmp_path, RENDER)
    kept = sorted((tmp_path / "templates").glob("__jinja2_*.cache"))
    assert len(kept) >= 2                       # one file per template compiled
    second = _render_in_process(tmp_path, RENDER)   # from the kept code
    assert second == first
    assert first == COMMITTED


def test_a_damaged_cache_file_is_compiled_anew(tmp_path):
    first = _render_in_process(tmp_path, RENDER)
    assert first == COMMITTED
    for f in (tmp_path / "templates").glob("__jinja2_*.cache"):
        data = f.read_bytes()
        f.write_bytes(data[: len(data) // 2] + b"\x00garbage" * 8)   # truncated and overwritten
    assert _render_in_process(tmp_path, RENDER) == first
    for f in (tmp_path / "templates").glob("__jinja2_*.cache"):
        f.write_bytes(b"")                          # empty
    assert _render_in_process(tmp_path, RENDER) == first


def test_no_writable_folder_means_no_cache(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "templates").write_text("a file where the folder would be")
    code = RENDER + "\nfrom resetfx.core.templates import environment\nassert environment().bytecode_cache is None\n"
    env = dict(os.environ, RESETFX_CACHE_DIR=str(ro))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout == _render_in_process(tmp_path / "other", RENDER)
