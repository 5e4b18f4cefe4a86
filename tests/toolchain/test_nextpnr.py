"""Placed-and-routed timing (resetfx.toolchain.nextpnr): Fmax from a real nextpnr-ecp5 run.

Independent truth: nextpnr's own log (the "Max frequency for clock" line after routing), read here
separately from the ``--report`` JSON the module parses, and the cell counts of the design (it
has a multiplier and registers).  One small design (a first-order recursion with one multiplying
node), placed and routed once: the run is cached in the HDL work folder (``RESETFX_HDL_CACHE`` or
``~/.cache/resetfx/hdl``), so a second run of the suite reads the cache.  The manifest and
``synth.json`` carry the figure, and the build report says it in words.  The verdict and the report
reading are also checked without the tool, on made-up figures.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from resetfx.core.errors import SpecError, ToolError
from resetfx.fixedpoint.arithmetic import Overflow, QFormat, Rounding, accumulator_bits, accumulator_bound
from resetfx.fixedpoint.ir import ControllerIR, Node, Register, Step, Term
from resetfx.flow.generate import render_all, timing_dict
from resetfx.reports.timing_report import timing_blocks
from resetfx.toolchain import nextpnr, tools


def small_ir() -> ControllerIR:
    """e = sat(e_raw); x = round((29491 x + 3277 e << 8) >> 15); dac = sat(x >> 8): one multiplier path."""
    e, x = QFormat(14, 0), QFormat(24, 8)
    regs = (Register("e_raw", QFormat(32, 0), "raw_input"), Register("e", e, "input"),
            Register("x", x, "state", can_saturate=True), Register("dac", QFormat(16, 0), "output"))
    terms = (Term(29491, QFormat(16, 15), "x", 0), Term(3277, QFormat(16, 15), "e", 8))
    acc = accumulator_bits(accumulator_bound((t.coef, {"x": x, "e": e}[t.src], t.align) for t in terms), "x")
    steps = (Step((Node("e", (Term(1, QFormat(2, 0), "e_raw", 0),), 0, 33, 0, Rounding.FLOOR, Overflow.SATURATE),)),
             Step((Node("x", terms, 23, acc, 15, Rounding.HALF_UP, Overflow.SATURATE),)),
             Step((Node("dac", (Term(1, QFormat(2, 0), "x", 0),), 8, 25, 8, Rounding.HALF_UP, Overflow.SATURATE),)))
    return ControllerIR("pnr_small", 20000.0, "hand", regs, steps, (), "e_raw", "dac")


def _made_up(**kw) -> nextpnr.TimingReport:
    base = dict(module="m", part="LFE5U-45F-6BG256", clock_mhz=40.0, fmax_mhz=31.24, seed=1, cells={"LUT4": 3},
                utilisation={}, critical_path_ns=32.0, critical_logic_ns=10.0, critical_routing_ns=22.0,
                critical_from="a", critical_to="b", io_flow=nextpnr.IO_FLOW, seconds=1.0, workdir="")
    return nextpnr.TimingReport(**{**base, **kw})


def test_verdict_in_words():
    assert _made_up().verdict() == "misses 40 MHz (Fmax 31.2 MHz)" and not _made_up().meets
    ok = _made_up(fmax_mhz=44.06)
    assert ok.meets and ok.verdict() == "meets 40 MHz (Fmax 44.1 MHz)"
    assert _made_up(fmax_mhz=40.0).meets
    assert "mac_stages = 2" in timing_blocks(small_ir(), _made_up())[0]
    assert "mac_stages" not in timing_blocks(small_ir(), ok)[0]


def test_a_design_that_misses_the_clock_names_the_remedy_in_report_and_manifest():
    """The manifest's ``timing`` and the report's words say ``mac_stages = 2`` for a design with
    one-cycle multiply-accumulates that misses the clock, nothing for one that meets it, and that
    the pipelining is spent for a pipelined design that still misses."""
    from resetfx.fixedpoint.quantise import pipelined
    ir, piped = small_ir(), pipelined(small_ir(), 2)
    assert dict(piped.meta)["mac_stages"] == "2"

    def manifest_timing(design, rep):
        files = render_all(design, None, True, {"family": "xc7", "lut": 1, "ff": 1, "dsp": 1}, timing_dict(rep, design))
        return json.loads(files["manifest.json"])["timing"]

    miss, ok = _made_up(), _made_up(fmax_mhz=44.06)
    t = manifest_timing(ir, miss)
    assert t["verdict"] == "misses 40 MHz (Fmax 31.2 MHz)" and t["remedy"] == nextpnr.MAC_REMEDY
    assert "mac_stages = 2" in t["remedy"] and nextpnr.MAC_REMEDY in timing_blocks(ir, miss)[0]
    assert manifest_timing(ir, ok)["remedy"] is None
    assert manifest_timing(piped, miss)["remedy"] == nextpnr.PIPELINED_REMEDY
    words = timing_blocks(piped, miss)[0]
    assert nextpnr.PIPELINED_REMEDY in words and nextpnr.MAC_REMEDY not in words


def test_report_without_a_clk_clock_is_refused():
    with pytest.raises(ToolError, match="one clock named clk"):
        nextpnr._clock_key({"$glbnet$sysclk": {"achieved": 50.0}})
    assert nextpnr._clock_key({"$glbnet$clk$TRELLIS_IO_IN": {"achieved": 50.0}}) == "$glbnet$clk$TRELLIS_IO_IN"


def test_part_and_arguments_are_checked():
    assert nextpnr.DEFAULT_PART.name == "LFE5U-45F-6BG256"
    assert nextpnr.DEFAULT_PART.arguments() == ("--45k", "--package", "CABGA256", "--speed", "6")
    with pytest.raises(SpecError, match="part.speed"):
        nextpnr.EcpPart(speed=9)
    with pytest.raises(SpecError, match="clock_hz"):
        nextpnr.place_and_route(small_ir(), clock_hz=0.0)
    with pytest.raises(SpecError, match="seed"):
        nextpnr.place_and_route(small_ir(), seed=True)


@pytest.mark.tools
def test_fmax_of_a_real_run_matches_nextpnrs_log_and_reaches_the_manifest():
    if not (tools.has_tool("nextpnr-ecp5") and tools.has_tool("yosys")):
        pytest.skip("nextpnr-ecp5 or Yosys not installed (pip install 'resetfx[hdl]')")
    ir = small_ir()
    rep = nextpnr.place_and_route(ir)               # the default work folder: cached between runs
    log = (Path(rep.workdir) / "nextpnr.log").read_text()
    lines = re.findall(r"Max frequency for clock '([^']*)': ([0-9.]+) MHz \((PASS|FAIL) at ([0-9.]+) MHz\)", log)
    assert lines, "no Fmax in nextpnr's log"
    clock, fmax, verdict, target = lines[-1]        # the last one is after routing
    assert "clk" in clock and float(target) == 40.0
    assert abs(float(fmax) - rep.fmax_mhz) < 0.01 and rep.meets == (verdict == "PASS")
    assert rep.cells.get("MULT18X18D", 0) >= 1 and rep.cells.get("TRELLIS_FF", 0) >= 24 + 16
    assert rep.utilisation["MULT18X18D"][0] >= 1 and rep.part == "LFE5U-45F-6BG256" and rep.seed == 1
    assert 0 < rep.critical_logic_ns <= rep.critical_path_ns <= 1e3 / rep.fmax_mhz + 0.01
    again = nextpnr.place_and_route(ir)
    assert again.cached and again.to_dict() == rep.to_dict()
    # the manifest and synth.json carry it, with the verdict in words
    tim = timing_dict(rep)
    files = render_all(ir, None, True, {"family": "xc7", "lut": 1, "ff": 1, "dsp": 1}, tim)
    man = json.loads(files["manifest.json"])
    assert man["timing"]["fmax_mhz"] == rep.fmax_mhz and man["timing"]["verdict"] == rep.verdict()
    assert man["timing"]["mult18x18d"] == rep.cells["MULT18X18D"] and man["resources"]["lut"] == 1
    words = timing_blocks(ir, rep)[0]
    assert rep.verdict() in words and ("meets 40 MHz" in words or "misses 40 MHz" in words)
