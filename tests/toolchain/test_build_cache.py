"""Tool builds cached by a content key and sealed (:mod:`resetfx.toolchain.build_cache`).

The seal's own rules on small files; then the three cached builds: the C harness with the real
gcc (a second build in the same folder compiles nothing, a damaged executable is rebuilt, changed
sources are another build and a broken constant is still caught), and the Verilator model and the
GHDL library with stand-in tools (shell scripts that count their runs and make the artefacts), so
that the cache logic is tested in milliseconds; the real tools build through the same code in
tests/verification and tests/codegen.
"""
from __future__ import annotations

import json
import re
import stat
from pathlib import Path

import pytest

from resetfx.codegen import c_lang
from resetfx.toolchain import build_cache, ghdl, verilator
from resetfx.toolchain.tools import has_tool

ROOT = Path(__file__).resolve().parents[2]


# --- the seal ------------------------------------------------------------------------------------

def test_the_key_separates_its_parts():
    assert build_cache.key(["ab", "c"]) != build_cache.key(["a", "bc"])
    assert build_cache.key(["x"]) == build_cache.key(["x"])


def test_seal_round_trip_and_every_way_an_entry_goes_bad(tmp_path):
    (tmp_path / "exe").write_bytes(b"\x7fELF" + bytes(100))
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "lib.o").write_bytes(b"object")
    k = build_cache.key(["tool 1.0", "-O2", "a.c\0int x;"])
    assert build_cache.unsealed_files(tmp_path, k) == ["no seal"]
    build_cache.seal(tmp_path, k, ["exe", "sub/lib.o"])
    assert build_cache.is_sealed(tmp_path, k)
    assert not build_cache.is_sealed(tmp_path, build_cache.key(["tool 1.1"]))          # a changed input: a miss
    (tmp_path / "exe").write_bytes(b"\x7fELF" + bytes(50))                              # truncated
    assert build_cache.unsealed_files(tmp_path, k) == ["exe changed"]
    (tmp_path / "exe").unlink()
    assert build_cache.unsealed_files(tmp_path, k) == ["exe missing"]
    # the seal itself is read as untrusted: garbage, a wrong shape, a path out of the entry
    seal = tmp_path / build_cache.SEAL
    for text, why in (("{not json", "unreadable seal"), ('["a"]', "malformed seal"),
                      (json.dumps({"key": k, "files": {}}), "malformed seal")):
        seal.write_text(text)
        assert build_cache.unsealed_files(tmp_path, k) == [why]
    seal.write_text(json.dumps({"key": k, "files": {"../etc/passwd": "0" * 64}}))
    assert "not a path inside" in build_cache.unsealed_files(tmp_path, k)[0]
    with pytest.raises(ValueError, match="plain path"):
        build_cache.seal(tmp_path, k, ["/etc/passwd"])


def test_discard_moves_the_entry_out_of_the_way(tmp_path):
    entry = tmp_path / "model_abc"
    entry.mkdir()
    (entry / "junk").write_text("x")
    build_cache.discard(entry)
    assert list(tmp_path.iterdir()) == []
    build_cache.discard(entry)                       # already gone: nothing to do


# --- the C harness, real gcc -----------------------------------------------------------------------

@pytest.mark.tools
@pytest.mark.skipif(not has_tool("cc"), reason="no C compiler")
def test_c_harness_is_built_once_and_a_damaged_one_is_rebuilt(tmp_path):
    from resetfx.fixedpoint import ir_load
    from resetfx.verification import inputs as vec
    from resetfx.verification.c_target import build_c, verify_build
    ir = ir_load.from_json((ROOT / "generated" / "picglp_seq1" / "ir.json").read_text())
    e = vec.random_small(ir, 3000, 1)
    first = build_c(ir, tmp_path)
    assert first.compile_seconds > 0 and verify_build(first, e).ok
    again = build_c(ir, tmp_path)
    assert again.compile_seconds == 0.0 and verify_build(again, e).ok             # nothing recompiled
    first.exe.write_bytes(first.exe.read_bytes()[:1000])                            # a truncated binary
    fixed = build_c(ir, tmp_path)
    assert fixed.compile_seconds > 0 and verify_build(fixed, e).ok
    # other sources are another build: a coefficient off by one is compiled and caught
    files = c_lang.render_c(ir)
    src = next(k for k in files if k.endswith(".c"))
    m = re.search(r"INT64_C\((-?\d{5,})\) \*", files[src])         # the first coefficient of a product
    broken = {**files, src: files[src][:m.start(1)] + str(int(m.group(1)) + 1) + files[src][m.end(1):]}
    bad = build_c(ir, tmp_path, sources=broken)
    assert bad.compile_seconds > 0 and not verify_build(bad, e).ok
    assert build_c(ir, tmp_path).compile_seconds > 0        # the broken build replaced it: the good one is rebuilt


# --- Verilator and GHDL, stand-in tools ---------------------------------------------------------------

def _script(path, body: str):
    path.write_text("#!/bin/sh\n" + body)
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return path


@pytest.fixture
def fake_verilator(tmp_path, monkeypatch):
    """A 'verilator' that counts builds and writes obj/sim (argument after -Mdir, -o)."""
    log = tmp_path / "builds.log"
    exe = _script(tmp_path / "fake-verilator", f"""
if [ "$1" = "--version" ]; then echo "Verilator 0.0 fake"; exit 0; fi
echo build >> {log}
mkdir -p obj && printf '#!/bin/sh\\necho sim\\n' > obj/sim && chmod +x obj/sim
""")
    monkeypatch.setenv("RESETFX_VERILATOR", str(exe))
    verilator._version.cache_clear()
    yield log
    verilator._version.cache_clear()


def test_verilator_build_is_cached_and_a_damaged_entry_rebuilt(tmp_path, fake_verilator):
    wd = tmp_path / "work"
    wd.mkdir()
    files = {"m.v": "module m; endmodule\n", "tb.cpp": "int main() { return 0; }\n"}
    b1 = verilator.build(wd, "lab", files, "m", 1)
    b2 = verilator.build(wd, "lab", files, "m", 1)
    assert not b1.cached and b2.cached and b1.exe == b2.exe
    assert fake_verilator.read_text().count("build") == 1
    b1.exe.write_text("garbage")                                 # damaged: rebuilt, not trusted
    b3 = verilator.build(wd, "lab", files, "m", 1)
    assert not b3.cached and fake_verilator.read_text().count("build") == 2 and "echo sim" in b3.exe.read_text()
    b4 = verilator.build(wd, "lab", {**files, "m.v": "module m; wire w; endmodule\n"}, "m", 1)
    assert not b4.cached and b4.exe != b3.exe                    # a changed source: another entry
    # an entry killed before its seal (no seal at all) is rebuilt too
    (b4.folder / build_cache.SEAL).unlink()
    assert not verilator.build(wd, "lab", {**files, "m.v": "module m; wire w; endmodule\n"}, "m", 1).cached
    assert not [p for p in wd.iterdir() if p.name.startswith(".discarded-")]


@pytest.fixture
def fake_ghdl(tmp_path, monkeypatch):
    """A 'ghdl' whose --version names a code generator ($GEN), counting analyses; -e writes an
    executable named after the top, as llvm does."""
    log = tmp_path / "ghdl.log"
    exe = _script(tmp_path / "fake-ghdl", f"""
case "$1" in
  --version) echo "GHDL 9.9 (fake) [test edition]"; echo " $GEN code generator"; exit 0 ;;
  -a) echo analyse >> {log}; echo lib > work-obj08.cf ;;
  -e) for a in "$@"; do top="$a"; done; printf 'exe' > "$top" ;;
  -r) echo "PASS 0 samples" ;;
esac
""")
    monkeypatch.setenv("RESETFX_GHDL", str(exe))
    ghdl._version_text.cache_clear()
    yield log, monkeypatch
    ghdl._version_text.cache_clear()


def test_ghdl_library_cached_per_code_generator_and_rebuilt_when_damaged(tmp_path, fake_ghdl):
    log, monkeypatch = fake_ghdl
    monkeypatch.setenv("GEN", "llvm")
    assert ghdl.ghdl_backend() == "llvm" and ghdl.ghdl_version().endswith("llvm code generator")
    wd = tmp_path / "work"
    wd.mkdir()
    files = {"d.vhd": "entity d is end;\n", "d_tb.vhd": "entity d_tb is end;\n"}
    a = ghdl.analyse(wd, "lab", files, ["d_tb"])
    b = ghdl.analyse(wd, "lab", files, ["d_tb"])
    assert not a.cached and b.cached and (a.folder / "d_tb").is_file()
    assert log.read_text().count("analyse") == 1
    (a.folder / "d_tb").write_text("truncated")                 # the executable damaged: rebuilt
    c = ghdl.analyse(wd, "lab", files, ["d_tb"])
    assert not c.cached and (c.folder / "d_tb").read_text() == "exe"
    # the same GHDL version with the mcode code generator is another build (Debian prints the same
    # first line for both): never an llvm library handed to mcode or the other way round
    monkeypatch.setenv("GEN", "mcode")
    ghdl._version_text.cache_clear()
    assert ghdl.ghdl_backend() == "mcode"
    m = ghdl.analyse(wd, "lab", files, ["d_tb"])
    assert not m.cached and m.folder != c.folder
    assert log.read_text().count("analyse") == 3


def test_the_c_sources_are_never_rewritten_in_place(tmp_path):
    """The -O2 and sanitizer builds of one IR share their folder and compile at once (the plan runs
    them side by side): a source is left alone when it already holds the text, and otherwise
    replaced by a rename, so a compiler that has it open never reads a half-written file."""
    from resetfx.verification.c_target import _write_if_changed
    p = tmp_path / "a.h"
    _write_if_changed(p, "one\n")
    with open(p) as reader:                      # a compiler reading the first version
        ino = p.stat().st_ino
        _write_if_changed(p, "one\n")
        assert p.stat().st_ino == ino           # untouched
        _write_if_changed(p, "two\n")
        assert p.stat().st_ino != ino and p.read_text() == "two\n"
        assert reader.read() == "one\n"         # the open file still reads whole
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.h"]
