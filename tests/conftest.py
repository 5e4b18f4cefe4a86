"""Shared test configuration.

Tests that need external tools (gcc, Verilator, Yosys, Chromium) are marked ``tools``.  Where the
tools are missing they skip locally; under ``RESETFX_REQUIRE_TOOLS=1`` (set by ``.ci/run``) *every*
skip is turned into a failure (whatever its marker), so CI cannot pass by silently skipping a proof.
"""
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))  # source checkout without install


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if os.environ.get("RESETFX_REQUIRE_TOOLS") == "1" and rep.skipped:
        rep.outcome = "failed"
        rep.longrepr = f"test skipped under RESETFX_REQUIRE_TOOLS=1 (CI must have every tool): {rep.longrepr}"


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    # a module-level skip (pytest.importorskip, pytest.skip(allow_module_level=True)) happens at
    # collection, not in a test's phases: under RESETFX_REQUIRE_TOOLS=1 it is a failure too
    outcome = yield
    rep = outcome.get_result()
    if os.environ.get("RESETFX_REQUIRE_TOOLS") == "1" and rep.skipped:
        rep.outcome = "failed"
        rep.longrepr = f"module skipped under RESETFX_REQUIRE_TOOLS=1 (CI must have every tool): {rep.longrepr}"


def _plain_paper_ir(committed):
    """The unpipelined IR of a committed paper design whose multiply-accumulates are pipelined
    (``resetfx.flow.generate.PAPER_MAC_STAGES``): the same spec with ``mac_stages = 1``, quantised with
    the word lengths the committed IR names in its policy label (so no word-length search runs)."""
    import re
    from dataclasses import replace

    from resetfx.fixedpoint import quantise
    from resetfx.fixedpoint.arithmetic import Overflow, Rounding
    from resetfx.flow.generate import PAPER_SET, paper_spec
    from resetfx.flow.pipeline import discrete_controller

    (seq, shaping), = [k for k in PAPER_SET if paper_spec(*k).name == committed.name]
    m = re.fullmatch(r"s(\d+)x(\d+)c(\d+)-(\w+)-(\w+)-mac2", dict(committed.meta)["policy"])
    assert m, committed.meta
    policy = quantise.WordLengthPolicy(signal_bits=int(m[1]), state_bits=int(m[2]), coef_bits=int(m[3]),
                                       rounding=Rounding(m[4]), overflow=Overflow(m[5]))
    plain = quantise.build_ir(discrete_controller(paper_spec(seq, shaping, mac_stages=1)), policy)
    # the committed IR is exactly this one pipelined (but for the policy label in the meta)
    assert replace(quantise.pipelined(plain, 2), meta=()) == replace(committed, meta=()), committed.name
    return plain


@pytest.fixture(scope="session")
def paper_mac_pairs():
    """name -> (plain, pipelined) IRs of every committed paper design (``generated/*/ir.json``): a
    design committed with one-cycle multiply-accumulates is the plain one and its pipelined IR is
    derived; a design committed pipelined (the shaping designs) is the pipelined one and its plain IR
    is rebuilt from its spec (:func:`_plain_paper_ir`)."""
    from resetfx.fixedpoint import ir_load, quantise
    root = Path(__file__).resolve().parents[1] / "generated"
    out = {}
    for folder in sorted(p for p in root.iterdir() if (p / "ir.json").is_file()):
        ir = ir_load.from_json((folder / "ir.json").read_text())
        if dict(ir.meta).get("mac_stages", "1") == "1":
            out[folder.name] = (ir, quantise.pipelined(ir, 2))
        else:
            out[folder.name] = (_plain_paper_ir(ir), ir)
    return out
