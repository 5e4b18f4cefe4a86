"""The verification's pieces side by side (:mod:`resetfx.verification.concurrency`) give the same
report as one after another.

* :func:`concurrent_map` keeps the input order whatever finishes first, raises the first failure in
  input order, and on Ctrl-C ends the tool processes its threads wait on (real ``sleep``
  processes, not mocks) instead of waiting for them;
* the plan with ``jobs=1`` and ``jobs=2`` writes the same ``verify.json`` (C rows and the range
  attack: a second of gcc), and GHDL's simulations run side by side give the same verdicts, a
  deliberately broken coefficient included, as run one by one.
"""
from __future__ import annotations

import _thread
import re
import threading
import time
from pathlib import Path

import pytest

from resetfx.toolchain import run as toolrun
from resetfx.toolchain.tools import has_tool
from resetfx.verification.concurrency import concurrent_map, default_jobs

ROOT = Path(__file__).resolve().parents[2]


def _ir(name="picglp_seq1"):
    from resetfx.fixedpoint import ir_load
    return ir_load.from_json((ROOT / "generated" / name / "ir.json").read_text())


def test_results_keep_the_input_order_whatever_finishes_first():
    def slow_first(x):
        time.sleep(0.05 * (5 - x))
        return x * x
    assert concurrent_map(slow_first, range(5), 4) == concurrent_map(slow_first, range(5), 1) == [0, 1, 4, 9, 16]
    assert default_jobs() >= 1


def test_the_first_failure_in_input_order_is_raised():
    started = []

    def piece(x):
        started.append(x)
        if x in (1, 2):
            time.sleep(0.1 if x == 1 else 0.0)
            raise ValueError(f"piece {x}")
        return x
    with pytest.raises(ValueError, match="piece 1"):
        concurrent_map(piece, range(3), 3)
    with pytest.raises(ValueError, match="piece 1"):
        concurrent_map(piece, range(3), 1)


def _sleepers():
    """Our own ``sleep 30`` children still running (ps: pid, ppid-independent: matched by the
    marker argument)."""
    import subprocess
    out = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
    return [ln for ln in out.splitlines() if "sleep 30.123" in ln]


def test_ctrl_c_ends_the_tools_the_threads_wait_on():
    def piece(x):
        toolrun.run(["sleep", "30.123"], timeout=60)
        return x
    threading.Timer(0.5, _thread.interrupt_main).start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        concurrent_map(piece, range(4), 2)
    assert time.monotonic() - t0 < 10, "waited for the tools instead of ending them"
    assert not _sleepers()
    assert toolrun.run(["true"]).returncode == 0           # and tools start again afterwards


def test_the_plan_reports_the_same_with_one_or_two_jobs(tmp_path):
    if not has_tool("cc"):
        pytest.skip("no C compiler")
    from resetfx.verification.plan import verify_design
    ir = _ir()
    one = verify_design(ir, 20_000, verilog=False, workdir=tmp_path / "a", jobs=1)
    two = verify_design(ir, 20_000, verilog=False, workdir=tmp_path / "b", jobs=2)
    assert one.ok and one.to_dict() == two.to_dict()
    assert [r.target for r in two.results] == ["C (gcc -O2)", "C (UBSan+ASan)"]


@pytest.mark.tools
@pytest.mark.skipif(not has_tool("ghdl"), reason="GHDL not installed (apt-get install ghdl-llvm)")
def test_ghdl_simulations_side_by_side_give_the_same_verdicts(tmp_path):
    from resetfx.codegen import vhdl_lang
    from resetfx.verification import inputs as vec
    from resetfx.verification.vhdl_target import verify_vhdl_many
    ir = _ir()
    (name, text), = vhdl_lang.render_vhdl(ir, "seq1_bad").items()
    m = re.search(r"to_signed\((-?\d{5,}), (\d+)\) \*", text)        # the first coefficient of a product
    broken = {name: text[:m.start(1)] + str(int(m.group(1)) + 1) + text[m.end(1):]}
    e = [vec.random_small(ir, 300, 1), vec.random_full_range(ir, 200, 2), vec.random_small(ir, 250, 3)]
    cases = [(ir, e[0]), (ir, e[1], broken), (ir, e[2])]
    seen = []
    par = verify_vhdl_many(cases, tmp_path, entity_samples=[50, 0, 0], jobs=3, on_done=seen.append)
    ser = verify_vhdl_many(cases, tmp_path, entity_samples=[50, 0, 0], jobs=1)
    assert sorted(seen) == [200, 250, 300]
    assert [r.ok for r in par] == [r.ok for r in ser] == [True, False, True]
    assert par[1].first_mismatch == ser[1].first_mismatch and par[1].first_mismatch is not None
    assert [r.n_samples for r in par] == [300, 200, 250]


def test_one_bar_for_every_target_naming_the_one_heard_from_last(monkeypatch):
    # a wide line: a narrow terminal (or COLUMNS=80) shortens the names, which is not what is tested
    monkeypatch.setenv("COLUMNS", "200")
    from resetfx.core.progress import Progress
    from resetfx.verification.concurrency import SharedProgress
    p = Progress("build", 7, quiet=True)
    p.phase("verifying (C, GHDL)")
    shared = SharedProgress(p, "C (gcc -O2)", 1000)
    c, g = shared.for_target("C (gcc -O2)"), shared.for_target("VHDL (GHDL)")
    threads = [threading.Thread(target=lambda t=t: [t.advance(10) for _ in range(25)]) for t in (c, g)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    g.advance(1)
    line = p.line()
    assert "verifying (C, GHDL): VHDL (GHDL)" in line and "501/1000" in line     # no advance lost
