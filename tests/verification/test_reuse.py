"""Reuse of a verified row (:mod:`resetfx.verification.reuse`): a row that passed is kept under the
digest of its sources, vectors, the emulator's expected outputs and the tool, and reported as reused
(with its key) only when a record is exactly what this run would write.

* the C rows of the plan (a second of gcc): a second run reuses both rows without running a tool
  (the target is replaced by one that raises), with the same counts, and says so;
* a truncated, edited, swapped or padded record is a miss: the row runs again and the record is
  rewritten;
* a failing row is never recorded; ``reuse=False`` (``build --reverify``) runs every row;
* the key changes with one input sample, one expected output, the tool's identity, the target.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from resetfx.toolchain.tools import has_tool
from resetfx.verification import plan
from resetfx.verification import reuse as rz

ROOT = Path(__file__).resolve().parents[2]
N = 3000        # the families' floor is 1 000 samples each: a few thousand samples in all


def _ir():
    from resetfx.fixedpoint import ir_load
    return ir_load.from_json((ROOT / "generated" / "picglp_seq1" / "ir.json").read_text())


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """One tool work folder for the module: the harnesses are compiled once (they are sealed
    builds), each test has its own record cache."""
    return tmp_path_factory.mktemp("reuse_work")


@pytest.fixture(autouse=True)
def _no_range_attack(monkeypatch, work):
    # the range attack (seconds of Python) is not a row and not what is tested here
    monkeypatch.setattr(plan, "attack_interval", lambda *a, **k: ())
    global _WORK
    _WORK = work


def _verify(tmp_path, **kw):
    kw.setdefault("reuse", True)
    return plan.verify_design(_ir(), N, verilog=False, workdir=_WORK, jobs=1,
                              reuse_cache=tmp_path / "cache", **kw)


def _records(tmp_path):
    return sorted((tmp_path / "cache" / rz.FOLDER).glob("*.json"))


class _Counting:
    """Stands in for plan._c_target: counts the rows it runs (and runs them, or refuses to)."""

    def __init__(self, real, refuse=False, fail=False):
        self.real, self.refuse, self.fail, self.calls = real, refuse, fail, 0

    def __call__(self, *a, **k):
        self.calls += 1
        if self.refuse:
            raise AssertionError("a tool ran although the row should have been reused")
        r = self.real(*a, **k)
        return dataclasses.replace(r, ok=False, detail="broken on purpose") if self.fail else r


_WORK = None


@pytest.mark.tools
@pytest.mark.skipif(not has_tool("cc"), reason="no C compiler")
def test_a_passing_row_is_recorded_then_reused_without_running_its_tool(tmp_path, monkeypatch):
    first = _verify(tmp_path)
    assert first.ok and not any(r.reused for r in first.results)
    recs = _records(tmp_path)
    assert len(recs) == 2
    monkeypatch.setattr(plan, "_c_target", _Counting(plan._c_target, refuse=True))
    monkeypatch.setenv("COLUMNS", "300")        # the whole line: a narrow one shortens the names
    from resetfx.core.progress import Progress
    prog = Progress("build", 7, quiet=True)
    prog.phase("verifying (C)")
    again = _verify(tmp_path, progress=prog)
    assert again.ok
    # the progress line says so, with the key
    assert f"{rz.REUSED_NOTE} (key {again.results[-1].reused[:16]})" in prog.line()
    assert sorted(r.reused for r in again.results) == sorted(p.stem for p in recs)
    for a, b in zip(first.results, again.results):
        assert a.reuse_note == "" and b.reuse_note == f"{rz.REUSED_NOTE} (key {b.reused})"
        da, db = a.to_dict(), b.to_dict()
        assert db.pop("reused") == b.reused and da.pop("reused") == ""
        assert da == db            # the same counts, family by family, from this run's emulator
    assert json.loads(json.dumps(again.to_dict()))["results"][0]["reused"] == again.results[0].reused
    # reuse=False (build --reverify) runs the rows whatever is kept
    counting = _Counting(plan._c_target.real)
    monkeypatch.setattr(plan, "_c_target", counting)
    assert _verify(tmp_path, reuse=False).ok and counting.calls == 2


@pytest.mark.tools
@pytest.mark.skipif(not has_tool("cc"), reason="no C compiler")
def test_a_damaged_or_edited_record_is_a_miss_and_is_rewritten(tmp_path, monkeypatch):
    _verify(tmp_path)
    a, b = _records(tmp_path)
    good = a.read_bytes()
    for damage in ("truncate", "edit a count", "swap", "pad", "not json"):
        _damaged_is_a_miss(tmp_path, monkeypatch, a, b, good, damage)


def _damaged_is_a_miss(tmp_path, monkeypatch, a, b, good, damage):
    if damage == "truncate":
        a.write_bytes(good[:-20])
    elif damage == "edit a count":
        body = json.loads(good)
        body["families"][0][2] += 1
        a.write_text(json.dumps(body, sort_keys=True, separators=(",", ":")) + "\n")
    elif damage == "swap":                     # a valid record, of another key
        a.write_bytes(b.read_bytes())
    elif damage == "pad":
        a.write_bytes(good + b" ")
    else:
        a.write_bytes(b"\x00garbage")
    counting = _Counting(plan._c_target if not isinstance(plan._c_target, _Counting) else plan._c_target.real)
    monkeypatch.setattr(plan, "_c_target", counting)
    rep = _verify(tmp_path)
    assert rep.ok and counting.calls == 1, damage      # the damaged row ran, the intact one was reused
    assert sum(bool(r.reused) for r in rep.results) == 1
    assert a.read_bytes() == good              # rewritten by the row that ran and passed


@pytest.mark.tools
@pytest.mark.skipif(not has_tool("cc"), reason="no C compiler")
def test_a_failing_row_is_never_recorded(tmp_path, monkeypatch):
    monkeypatch.setattr(plan, "_c_target", _Counting(plan._c_target, fail=True))
    rep = _verify(tmp_path)
    assert not rep.ok and _records(tmp_path) == []
    monkeypatch.setattr(plan, "_c_target", plan._c_target.real)
    rep = _verify(tmp_path)                    # nothing to reuse: the rows run, pass, are recorded
    assert rep.ok and not any(r.reused for r in rep.results) and len(_records(tmp_path)) == 2


def test_the_key_covers_vectors_expected_outputs_tool_and_target():
    ir = _ir()
    fams = {"random small (resets)": np.arange(-50, 50, dtype=np.int64)}
    traces, runs = rz.expected_runs(ir, fams, [None])
    tool = ("cc", "/usr/bin/gcc", "gcc 12", "-O2")
    k = rz.row_key("C (gcc -O2)", ir, fams, [None], traces, tool)
    assert len(k) == 64 and k == rz.row_key("C (gcc -O2)", ir, dict(fams), [None], traces, tool)
    other = {"random small (resets)": fams["random small (resets)"].copy()}
    other["random small (resets)"][7] += 1
    assert rz.row_key("C (gcc -O2)", ir, other, [None], rz.expected_runs(ir, other, [None])[0], tool) != k
    wrong = [dataclasses.replace(traces[0], dac=traces[0].dac + 1)]       # an emulator that changed
    assert rz.row_key("C (gcc -O2)", ir, fams, [None], wrong, tool) != k
    assert rz.row_key("C (gcc -O2)", ir, fams, [None], traces, tool[:-1] + ("-O3",)) != k
    assert rz.row_key("C (UBSan+ASan)", ir, fams, [None], traces, tool) != k
    assert runs[0].n_samples == 100


def test_a_record_path_is_only_ever_a_key_in_the_cache(tmp_path):
    from resetfx.core.errors import SpecError
    for bad in ("../../etc/passwd", "A" * 64, "0" * 63, ""):
        with pytest.raises(SpecError):
            rz.record_path(bad, tmp_path)
    assert rz.record_path("0" * 64, tmp_path) == tmp_path / rz.FOLDER / ("0" * 64 + ".json")
    # a missing cache folder is a miss, and a cache that cannot be written is not an error
    assert rz.lookup("0" * 64, "C (gcc -O2)", [], None, tmp_path / "none") is None
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert rz.record("0" * 64, "C (gcc -O2)", [], None, blocker) is False


@pytest.mark.skipif(not (has_tool("cc") and has_tool("verilator")), reason="needs a C compiler and Verilator")
def test_the_tool_identity_holds_the_environment_its_programs_read(monkeypatch):
    # CXXFLAGS reaches the C++ compiler through Verilator's make, CPATH the C compiler's includes:
    # a row reused across a change of either would report a build nobody ran
    from resetfx.toolchain import identity
    for name in {n for names in identity.TOOL_ENVIRONMENT.values() for n in names}:
        monkeypatch.delenv(name, raising=False)
    base = {kind: identity.IDENTITIES[kind]() for kind in ("c", "verilator")}
    monkeypatch.setenv("CXXFLAGS", "-O0")
    assert identity.IDENTITIES["verilator"]() == base["verilator"] + ("CXXFLAGS=-O0",)
    assert identity.IDENTITIES["c"]() == base["c"]                  # gcc itself does not read it
    monkeypatch.setenv("CXXFLAGS", "")                               # set but empty: make sees it
    assert identity.IDENTITIES["verilator"]() == base["verilator"] + ("CXXFLAGS=",)
    monkeypatch.setenv("CPATH", "/opt/other/include")
    assert identity.IDENTITIES["c"]() == base["c"] + ("CPATH=/opt/other/include",)
    assert base["c"][-1] == "env" and base["verilator"][-1] == "env"
