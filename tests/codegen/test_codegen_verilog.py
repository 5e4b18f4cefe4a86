"""Tests of the Verilog back-end: resetfx.codegen.verilog_lang, templates/verilog, resetfx.verification.hdl_target.

Independent truth: the IR emulator (resetfx.emulation.emulate.run_controller, itself checked against the
plain-Python reference interpreter).  The Verilog is simulated cycle by cycle with Verilator and
must agree bit for bit on the DAC code and every persisting register, with the strobe-to-valid
latency equal to ir.latency_cycles, for

* sequences 1-4, with and without the shaping filter, under four word-length policies covering all
  four rounding modes and both overflow modes (one Verilator build for all of them: builds take
  seconds, simulations a fraction);
* an IR whose formats are overridden so that nodes really wrap (the proven bounds otherwise make
  wrap mode never trigger), a gamma != 0 / no-Zeno-guard design, and a hand-written IR exercising
  template branches the builder does not produce (unsigned registers, left shifts, s >= acc width,
  half_even with s = 1, multi-bit flag, raw input read after step 0, saturating unsigned nodes);
* a deliberately broken render (one coefficient literal changed) that must fail with a report.

Tool tests are marked ``tools``.  Set RESETFX_HDL_CACHE to keep Verilator builds between runs.
"""
from __future__ import annotations

import os
import re
from dataclasses import replace

import numpy as np
import pytest

from resetfx.model import discretise
from resetfx.model.paper import PiCgLpDesign
from resetfx.emulation import emulate
from resetfx.fixedpoint import quantise
from resetfx.toolchain import verilator, yosys
from resetfx.verification import inputs, hdl_target as verify_hdl
from resetfx.codegen import verilog_lang
from resetfx.core.errors import FormatError, SpecError, ToolError
from resetfx.fixedpoint.arithmetic import Overflow, QFormat, Rounding, bits_for_int_range
from resetfx.fixedpoint.ir import ControllerIR, Node, Register, ResetTest, Step, Term

N_RANDOM = 100_000
DESIGN = PiCgLpDesign(kp=43.48)

#: all four rounding modes and both overflow modes
POLICIES = {
    "default": quantise.POLICIES["default"],                                                   # half_up, saturate
    "dsp48_trunc": replace(quantise.POLICIES["dsp48"], rounding=Rounding.TRUNC),                # trunc, saturate
    "compact_floor_wrap": replace(quantise.POLICIES["compact"], rounding=Rounding.FLOOR, overflow=Overflow.WRAP),
    "even_wrap": quantise.WordLengthPolicy(28, 30, 20, rounding=Rounding.HALF_EVEN, overflow=Overflow.WRAP),
}
MATRIX = [(seq, sh, pol) for pol in POLICIES for seq in (1, 2, 3, 4) for sh in (False, True)]


def matrix_id(seq, shaping, pol) -> str:
    return f"seq{seq}{'_shaping' if shaping else ''}-{pol}"


def build(seq=1, shaping=False, policy=quantise.POLICIES["default"], design=DESIGN) -> ControllerIR:
    return quantise.build_ir(discretise.discretise(design.controller(seq, shaping=shaping), 20000), policy)


def stimulus(ir: ControllerIR, seed: int) -> np.ndarray:
    """standard_set (edge cases, small and full-range random) plus tiny errors (exact zeros)."""
    return np.concatenate([inputs.standard_set(ir, N_RANDOM, seed=seed),
                           inputs.random_small(ir, 10_000, seed=seed + 100, amplitude=3)])


def _acc(terms, regs, extra=1) -> int:
    return bits_for_int_range(sum((abs(t.coef) * max(abs(regs[t.src].fmt.min_int), regs[t.src].fmt.max_int)) << t.align
                                  for t in terms)) + extra


def exotic_ir() -> ControllerIR:
    """A hand-written IR for template branches the builder never emits (see module docstring)."""
    R = {r.name: r for r in [
        Register("e_raw", QFormat(32, 0), "raw_input"),
        Register("u", QFormat(8, 0, signed=False), "state"),
        Register("a", QFormat(20, 0), "state", init=-5),
        Register("b", QFormat(40, 0), "state"),
        Register("d", QFormat(16, 0, signed=False), "state", init=7),
        Register("g", QFormat(4, 0), "state"),
        Register("h", QFormat(12, 0), "state"),
        Register("sg", QFormat(2, 0), "sign"),
        Register("fl", QFormat(3, 0, signed=False), "flag"),
        Register("k", QFormat(16, 0, signed=False), "state"),
        Register("dac", QFormat(12, 0), "output"),
    ]}
    q = QFormat(12, 0)

    def node(dst, terms, shift, rnd, ovf, when="", label=""):
        terms = tuple(Term(c, q, s, a) for c, s, a in terms)
        return Node(dst, terms, 0, _acc(terms, R, 1 + max(0, -shift)), shift, rnd, ovf, when, label or dst)

    steps = (
        Step((node("u", [(1, "e_raw", 0)], 0, Rounding.FLOOR, Overflow.WRAP),
              node("a", [(5, "e_raw", 0), (-3, "u", 2)], 3, Rounding.TRUNC, Overflow.SATURATE)), "s0"),
        Step((node("b", [(1, "e_raw", 0), (7, "a", 0)], -2, Rounding.HALF_UP, Overflow.SATURATE),
              node("d", [(1, "u", 0)], 0, Rounding.FLOOR, Overflow.WRAP),
              node("g", [(1, "u", 0)], 12, Rounding.FLOOR, Overflow.SATURATE),
              node("h", [(1, "a", 0)], 1, Rounding.HALF_EVEN, Overflow.WRAP),
              ResetTest("fl", "a", "sg", zero_test=False, zeno_guard=False, label="test"),
              node("dac", [(3, "a", 0), (-128, "u", 0), (1, "b", 0)], 4, Rounding.HALF_EVEN, Overflow.SATURATE)),
             "s1: raw input read again, left shift"),
        Step((node("a", [(-1, "a", 0)], 0, Rounding.HALF_UP, Overflow.SATURATE, when="fl"),
              node("d", [(1, "a", 0)], 2, Rounding.HALF_UP, Overflow.SATURATE),
              node("k", [(1, "sg", 0)], 0, Rounding.FLOOR, Overflow.SATURATE)), "s2: gated negation"),
    )
    return ControllerIR("exotic_ctrl", 1000.0, "hand", tuple(R.values()), steps, (), "e_raw", "dac")


def tiny_ir() -> ControllerIR:
    """One step, no persisting registers: the whole sample in the strobe cycle (latency 1)."""
    regs = (Register("e_raw", QFormat(32, 0), "raw_input"), Register("dac", QFormat(10, 0), "output"))
    t = (Term(3, QFormat(4, 0), "e_raw", 0),)
    return ControllerIR("tiny_ctrl", 1000.0, "hand", regs,
                        (Step((Node("dac", t, 0, 35, 20, Rounding.HALF_UP, Overflow.SATURATE),)),), (), "e_raw", "dac")


def raw_stimulus(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    edges = np.array([0, 1, -1, 2**31 - 1, -(2**31), 2**19, -(2**19), 4095, -4096] * 20, dtype=np.int64)
    return np.concatenate([edges, rng.integers(-(2**31), 2**31, size=n // 2, dtype=np.int64),
                           rng.integers(-3000, 3000, size=n - n // 2, dtype=np.int64)])


def broken_sources(ir: ControllerIR, module: str) -> tuple[dict[str, str], int]:
    """Render with one coefficient literal (first term of the first step-1 node) changed by +1."""
    ctx = verilog_lang.verilog_context(ir, module)
    term = ctx["steps"][1]["ops"][0]["terms"][0]
    src = verilog_lang.render_verilog(ir, module)
    text = src[f"{module}.v"]
    old = f"* {term['lit']};"
    assert text.count(old) == 1
    new = f"* {verilog_lang.signed_literal(term['coef'] + 1, ctx['steps'][1]['ops'][0]['acc_width'])};"
    return {f"{module}.v": text.replace(old, new)}, term["coef"]


def edited(ir: ControllerIR, module: str, old: str, new: str) -> dict[str, str]:
    text = verilog_lang.render_verilog(ir, module)[f"{module}.v"]
    assert text.count(old) == 1, old
    return {f"{module}.v": text.replace(old, new)}


@pytest.fixture(scope="module")
def hdl_workdir(tmp_path_factory):
    env = os.environ.get("RESETFX_HDL_CACHE")
    return env if env else str(tmp_path_factory.mktemp("hdl"))


@pytest.fixture(scope="module")
def irs():
    out = {matrix_id(*k): build(k[0], k[1], POLICIES[k[2]]) for k in MATRIX}
    # formats overridden below the proven range: lead_y wraps in most samples
    out["forced_wrap"] = build(1, True, replace(POLICIES["even_wrap"], overrides=(("lead_y", QFormat(20, 8)),),
                                                        wrap_ok=("lead_y",)))
    out["gamma_nozeno"] = build(2, True, replace(POLICIES["default"], zeno_guard=False),
                                design=replace(DESIGN, gamma=0.3))
    out["exotic"] = exotic_ir()
    return out


@pytest.fixture(scope="module")
def matrix(irs, hdl_workdir):
    """ONE Verilator build and run for every IR of the module (plus the broken render)."""
    keys, cases = [], []
    for i, (key, ir) in enumerate(irs.items()):
        v = raw_stimulus(N_RANDOM, i) if key == "exotic" else stimulus(ir, seed=i)
        keys.append(key)
        cases.append((ir, v))
    base = irs[matrix_id(1, False, "default")]
    L = base.latency_cycles
    src, _ = broken_sources(base, "picglp_seq1_broken")
    keys += ["broken", "early_valid", "no_valid"]
    cases += [(base, stimulus(base, seed=0), src),
              (base, stimulus(base, seed=0), edited(base, "picglp_seq1_early", f"valid <= stage[{L - 1}];",
                                                    f"valid <= stage[{L - 2}];")),
              (base, stimulus(base, seed=0), edited(base, "picglp_seq1_novalid", f"valid <= stage[{L - 1}];",
                                                    "valid <= 1'b0;"))]
    results = verify_hdl.verify_verilog_many(cases, hdl_workdir)
    return dict(zip(keys, results))


# ---------------------------------------------------------------------------------------------
# Rendering (no tools)
# ---------------------------------------------------------------------------------------------

def test_render_is_deterministic_and_documented():
    ir = build(1, True)
    a, b = verilog_lang.render_verilog(ir), verilog_lang.render_verilog(build(1, True))
    assert a == b and list(a) == [f"{ir.name}.v"]
    text = a[f"{ir.name}.v"]
    assert f"module {ir.name} (" in text and text.rstrip().endswith("endmodule")
    assert f"latency = {ir.latency_cycles} clock cycles" in text
    assert ir.digest() in text
    for r in ir.registers:             # header documents every register format
        if r.role != "raw_input":
            assert re.search(rf"^//   {re.escape(r.name)}\s+{r.role}\s+{re.escape(r.fmt.q())}\s+{re.escape(r.fmt.labview())}",
                             text, re.M), r.name
    # every coefficient of the IR appears as a literal at its node's accumulator width
    for node in ir.nodes:
        for t in node.terms:
            assert verilog_lang.signed_literal(t.coef, max(node.acc_bits, node.shift + 2)) in text


def test_module_name_validation():
    ir = build(1)
    assert list(verilog_lang.render_verilog(ir, "my_ctrl")) == ["my_ctrl.v"]
    for bad in ("1abc", "my-ctrl", "", "wire", "logic", "always_ff", "clk", 3):
        with pytest.raises(SpecError) as exc:
            verilog_lang.render_verilog(ir, bad)
        assert exc.value.field == "module"
    with pytest.raises(SpecError) as exc:
        verilog_lang.render_verilog(replace(ir, name="module"))
    assert exc.value.field == "ir.name"


def test_register_name_validation():
    ir = exotic_ir()
    regs = tuple(replace(r, name="valid") if r.name == "h" else r for r in ir.registers)
    steps = tuple(Step(tuple(replace(op, dst="valid") if isinstance(op, Node) and op.dst == "h" else op
                             for op in s.ops), s.label) for s in ir.steps)
    with pytest.raises(SpecError) as exc:
        verilog_lang.render_verilog(replace(ir, registers=regs, steps=steps))
    assert "valid" in exc.value.field


def test_literals():
    assert verilog_lang.signed_literal(5, 64) == "64'sd5"
    assert verilog_lang.signed_literal(-123, 64) == "-64'sd123"
    assert verilog_lang.signed_literal(-128, 8) == "8'sh80"
    assert verilog_lang.signed_literal(127, 8) == "8'sd127"
    assert verilog_lang.unsigned_literal(255, 8) == "8'd255"
    with pytest.raises(FormatError):
        verilog_lang.signed_literal(128, 8)
    with pytest.raises(FormatError):
        verilog_lang.unsigned_literal(-1, 8)


def test_wrong_acc_bits_and_raw_input_are_refused():
    ir = tiny_ir()
    node = ir.steps[0].ops[0]
    with pytest.raises(FormatError, match="acc_bits"):
        verilog_lang.render_verilog(replace(ir, steps=(Step((replace(node, acc_bits=20),)),)))
    regs = (Register("e_raw", QFormat(16, 0), "raw_input"), ir.registers[1])
    with pytest.raises(FormatError, match="32-bit"):
        verilog_lang.render_verilog(replace(ir, registers=regs))


def test_missing_tool_is_a_tool_error(monkeypatch, tmp_path):
    # nothing to clear: the finder caches nothing, the version cache is keyed by the command
    monkeypatch.setenv("RESETFX_VERILATOR", str(tmp_path / "no-such-verilator"))
    with pytest.raises(ToolError, match="no-such-verilator"):
        verilator.lint_verilog(tiny_ir(), tmp_path)


# ---------------------------------------------------------------------------------------------
# Verilator
# ---------------------------------------------------------------------------------------------

@pytest.mark.tools
def test_lint_clean(irs, hdl_workdir):
    for key, ir in irs.items():
        assert verilator.lint_verilog(ir, hdl_workdir) == [], key


@pytest.mark.tools
def test_lint_reports_warnings(hdl_workdir):
    """The lint check is not vacuous: an implicit width extension is reported."""
    bad = {"badmod.v": "module badmod (input wire [3:0] a, output wire [7:0] y);\n"
                       "    assign y = a;\nendmodule\n"}
    msgs = verilator.lint_verilog(bad, hdl_workdir)
    assert any("WIDTH" in m for m in msgs)


@pytest.mark.tools
@pytest.mark.parametrize("seq,shaping,pol", MATRIX, ids=[matrix_id(*k) for k in MATRIX])
def test_verilog_bit_exact(matrix, irs, seq, shaping, pol):
    key = matrix_id(seq, shaping, pol)
    r, ir = matrix[key], irs[key]
    assert r.ok, r.describe()
    assert r.n_samples >= N_RANDOM
    assert r.n_resets > 0 and r.n_dac_saturations > 0, r.describe()
    assert r.latency_cycles_measured == ir.latency_cycles and r.latency_constant
    assert r.protocol_errors == 0 and r.first_mismatch is None


@pytest.mark.tools
def test_forced_wrap_bit_exact(matrix, irs):
    r = matrix["forced_wrap"]
    assert r.ok, r.describe()
    assert r.overflow_events["lead_y"] > 1000          # the wrap path really ran
    assert r.n_resets > 0


@pytest.mark.tools
def test_gamma_and_no_zeno_guard_bit_exact(matrix, irs):
    ir = irs["gamma_nozeno"]
    assert any(op.when for op in ir.nodes if op.terms)  # a real x <- gamma x node
    r = matrix["gamma_nozeno"]
    assert r.ok and r.n_resets > 0, r.describe()


@pytest.mark.tools
def test_exotic_ir_bit_exact(matrix, irs):
    r = matrix["exotic"]
    assert r.ok, r.describe()
    assert r.latency_cycles_measured == 3 == irs["exotic"].latency_cycles
    ev = r.overflow_events
    assert ev["u"] > 0 and ev["dac"] > 0 and ev["h"] > 0 and ev["d"] > 0 and ev["k"] > 0  # wrap/saturate ran
    assert r.n_resets == 0                                                # no reset blocks declared
    flags = emulate.run_controller(irs["exotic"], raw_stimulus(N_RANDOM, list(irs).index("exotic")),
                                   record_states=True).states[:, irs["exotic"].state_registers.index(
                                       irs["exotic"].reg("fl"))]
    assert 0 < flags.sum() < flags.size                                   # the gated node ran sometimes


@pytest.mark.tools
def test_broken_render_fails_with_first_mismatch(matrix):
    r = matrix["broken"]
    assert not r.ok and r.n_mismatched_samples > 0
    fm = r.first_mismatch
    assert fm is not None and fm.fields
    assert fm.target == "HDL" and set(fm.fields) <= set(fm.expected) == set(fm.got)
    for name in fm.fields:
        assert fm.expected[name] != fm.got[name]
    assert r.latency_cycles_measured == r.latency_cycles_expected     # the timing is still right
    assert "first mismatch at sample" in r.describe()


@pytest.mark.tools
def test_latency_is_checked(matrix, irs):
    """valid one cycle early: the old DAC code is read and the latency differs; valid never: the
    instance times out (the others sharing the build are unaffected)."""
    L = irs[matrix_id(1, False, "default")].latency_cycles
    early, never = matrix["early_valid"], matrix["no_valid"]
    assert not early.ok and early.latency_cycles_measured == L - 1
    assert "latency" in early.first_mismatch.fields
    assert not never.ok and never.latency_cycles_measured == -1
    assert never.first_mismatch.sample == 0 and never.first_mismatch.got["latency"] == -1
    assert matrix[matrix_id(1, False, "default")].ok


@pytest.mark.tools
def test_single_step_ir_and_build_cache(hdl_workdir):
    ir = tiny_ir()
    v = raw_stimulus(20_000, 5)
    first = verify_hdl.verify_verilog(ir, v, hdl_workdir)
    assert first.ok and first.latency_cycles_measured == 1, first.describe()
    again = verify_hdl.verify_verilog(ir, v, hdl_workdir)
    assert again.ok and again.build_cached and again.build_dir == first.build_dir


# ---------------------------------------------------------------------------------------------
# Yosys
# ---------------------------------------------------------------------------------------------

@pytest.mark.tools
def test_synthesis_report(hdl_workdir):
    rep = yosys.synthesise(build(1, False), hdl_workdir)
    assert rep.lut > 0 and rep.ff > 0 and rep.dsp > 0
    assert rep.longest_path_cells > 0 and rep.path_loops == 0
    assert "ltp -noff" in rep.describe() and "DSP48E1" in rep.describe()
