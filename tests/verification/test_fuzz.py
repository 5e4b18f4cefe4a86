"""Three-way equivalence under random designs (resetfx.verification.fuzz*): emulator = C = Verilog, bit for bit.

* Hypothesis draws random valid designs (1-4 linear blocks, 1-2 FORE/Clegg reset elements with
  partial reset and optional shaping filter, corners 0.1-5 kHz at 20 kHz, random word lengths,
  every rounding and overflow mode, adversarial input families) and checks the generated C (>= 50
  designs) and the generated Verilog (>= 10 designs in one Verilator build) against the emulator
  on every sample and every persisting register; the numba kernel is checked against the Python
  reference interpreter on a prefix of every design.
* Deliberately too-narrow formats (WordLengthPolicy.overrides): the emulator reports overflow
  events and C (and Verilog) still agree sample for sample.
* The range analysis' own formats never overflow on adversarial inputs, except at the
  anti-windup-clamped integrators (can_saturate), the input conditioning "e" and the DAC.
* The fuzz loop itself: reproducers for failing designs (a one-LSB fault in the C is caught),
  replay, the ``resetfx fuzz`` CLI.
"""
from __future__ import annotations

import argparse
import json
import shutil
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, given, note, settings, strategies as st

from resetfx.fixedpoint import ir_load
from resetfx.emulation import emulate
from resetfx.app import fuzz_cli
from resetfx.verification import fuzz_check, fuzz_design, fuzz_load, reproducer
from resetfx.verification import inputs as input_families
from resetfx.model import blocks
from resetfx.model.controller import Controller
from resetfx.fixedpoint import ir as irmod
from resetfx.model.discretise import DiscreteController, FloatController
from resetfx.core.errors import FormatError, OutputDirError, SpecError
from resetfx.fixedpoint.quantise import prove_bounds
from resetfx.verification import fuzz_plant

HAVE_GCC = shutil.which("gcc") is not None
needs_gcc = pytest.mark.skipif(not HAVE_GCC, reason="gcc not installed")
N = 20_000

try:
    from resetfx.verification import hdl_target as _verify_hdl  # noqa: F401
    from resetfx.toolchain.tools import verilator_command
    try:
        verilator_command()
        HDL_SKIP = ""
    except Exception as exc:  # ToolError: Verilator missing
        HDL_SKIP = f"Verilator not available: {exc}"
except ImportError as exc:
    HDL_SKIP = f"resetfx.verification.hdl_target is not importable (Verilog back-end absent): {exc}"

COMMON = dict(deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                                                       HealthCheck.data_too_large])


def _n(design) -> int:
    """Samples a target compares for ``design``: its N input samples, and the closed-loop error trace
    when it is closed around a plant (resetfx.verification.fuzz_plant)."""
    return N + (fuzz_plant.LOOP_SAMPLES if design.plant is not None else 0)


def _overflows(trace_events: dict, reg: str) -> int:
    return trace_events.get(reg, 0) + trace_events.get(f"{reg}(reset)", 0)


# ---------------------------------------------------------------------------------------------
# The generator
# ---------------------------------------------------------------------------------------------

def test_generator_is_deterministic_valid_and_round_trips():
    kinds_seen, resets_seen, gammas = set(), set(), []
    for i in range(300):
        a = fuzz_design.random_design(np.random.default_rng([7, i]), name=f"fz{i}")
        b = fuzz_design.random_design(np.random.default_rng([7, i]), name=f"fz{i}")
        assert a == b
        assert fuzz_design.FuzzDesign.from_dict(json.loads(json.dumps(a.to_dict(), sort_keys=True))) == a
        lin = [blk for blk in a.blocks if not blk.is_reset]
        rst = [blk for blk in a.blocks if blk.is_reset]
        assert 1 <= len(lin) <= 4 and 1 <= len(rst) <= 2
        assert 16 <= a.signal_bits <= 48 and 16 <= a.state_bits <= 48 and 8 <= a.coef_bits
        assert a.coef_bits + max(a.signal_bits, a.state_bits) <= 64 or a.coef_bits == 8
        assert a.fs_hz == 20_000.0
        for blk in a.blocks + tuple(r.shaping for r in rst if r.shaping is not None):
            for k, v in blk.params:
                if k.endswith("_hz"):
                    assert fuzz_design.F_LO_HZ <= v <= fuzz_design.F_HI_HZ < a.fs_hz / 2, (blk, k, v)
            kinds_seen.add(blk.kind)
        for r in rst:
            resets_seen.add((r.kind, r.shaping is not None))
            gammas.append(r.p("gamma"))
        a.controller()  # every block factory accepts the parameters
    assert kinds_seen >= set(fuzz_design.LINEAR_KINDS) | set(fuzz_design.RESET_KINDS)
    assert resets_seen == {(k, s) for k in fuzz_design.RESET_KINDS for s in (False, True)}
    assert min(gammas) == -1.0 and max(gammas) == 1.0 and 0.0 in gammas
    assert any(-1 < g < 0 for g in gammas) and any(0 < g < 1 for g in gammas)


def test_input_families_hit_the_edges():
    ib = 14
    hi, lo = (1 << (ib - 1)) - 1, -(1 << (ib - 1))
    for kind in input_families.INPUT_KINDS:
        e = input_families.make_input(kind, 20_000, ib, seed=3)
        assert e.shape == (20_000,) and e.dtype == np.int64
        assert np.array_equal(e, input_families.make_input(kind, 20_000, ib, seed=3))
        assert e.min() >= -(2**31) and e.max() <= 2**31 - 1
    z = input_families.make_input("zeros", 20_000, ib, 1)
    assert np.mean(z == 0) > 0.9
    s = input_families.make_input("steps", 20_000, ib, 1)
    assert s.max() == hi and s.min() == lo
    f = input_families.make_input("flip", 20_000, ib, 1)
    assert np.all(np.sign(f[1:]) == -np.sign(f[:-1]))
    b = input_families.make_input("beyond", 20_000, ib, 1)
    assert b.max() == 2**31 - 1 and b.min() == -(2**31)
    with pytest.raises(SpecError, match="fuzz.input_kind"):
        input_families.make_input("sawtooth", 10, ib, 0)


@pytest.mark.parametrize("method", ["tustin", "zoh", "matched"])
def test_second_order_block_with_real_poles_discretises_and_quantises(method):
    """A stable 2nd-order tf block (real poles near 0.3 and 1.2 kHz, constant numerator) must pass
    the fs/2 check and quantise.

    StateSpace.tf() (scipy ss2tf) leaves a ~1e-12 leading numerator coefficient where the true one
    is 0; its root is a spurious zero near 1e19 rad/s.  Today discretise._fastest_corner_hz then
    refuses the block ("sampling rate 20000 Hz is below twice the highest corner frequency
    2e+18 Hz"); with only that check relaxed, the matched method overflows exp(s T) and the
    builder crashes with a NaN ValueError (found by resetfx fuzz).  Fix in statespace.StateSpace.tf."""
    from resetfx.model.discretise import discretise
    from resetfx.fixedpoint.quantise import build_ir
    wn = 2 * np.pi * 600.0
    blk = blocks.custom_tf([wn * wn], [1.0, 2 * 1.25 * wn, wn * wn], name="lp2")
    ctrl = Controller("c2", (blk, blocks.fore(200.0, 0.0, name="r")))
    dc = discretise(ctrl, 20_000.0, method)   # must not raise
    assert all(np.all(np.isfinite(m)) for b in dc.blocks for m in b.ss.matrices())
    ir = build_ir(dc)
    tr = emulate.run_controller(ir, np.full(4000, 1000, dtype=np.int64))
    gain = ir.reg("dac").fmt.lsb * tr.dac[-1] / 1000.0   # DC gain 1 through lp2 and the FORE
    assert abs(gain - 1.0) < 0.01


# ---------------------------------------------------------------------------------------------
# Emulator vs C (and the numba kernel vs the reference interpreter)
# ---------------------------------------------------------------------------------------------

@needs_gcc
@pytest.mark.tools
@settings(max_examples=50, **COMMON)
@given(design=fuzz_design.design_strategy(name="fzh", narrow_prob=0.25))
def test_random_designs_c_is_bit_exact(design, tmp_path_factory):
    note(design.describe())
    r = fuzz_check.check_design(design, N, ("c",), workdir=tmp_path_factory.mktemp("fz"))
    assume(r.status != "rejected")
    assert r.status == "equal", r.describe()
    assert r.samples_compared["c"] == _n(design)
    assert r.samples_compared["reference"] == fuzz_check.REFERENCE_PREFIX


@needs_gcc
@pytest.mark.tools
@settings(max_examples=15, **COMMON)
@given(design=fuzz_design.design_strategy(name="fzn", force_narrow="any", input_kind="mixed"))
def test_too_narrow_formats_overflow_and_c_agrees_sample_for_sample(design, tmp_path_factory):
    note(design.describe())
    r = fuzz_check.check_design(design, N, ("c",), workdir=tmp_path_factory.mktemp("fzn"))
    assume(r.status != "rejected" and r.narrow_format is not None)
    reg = design.narrow[0]
    note(f"{reg} forced to {r.narrow_format}; overflow events {r.overflow_events}")
    assert r.ir.reg(reg).fmt == r.narrow_format
    assert _overflows(r.overflow_events, reg) > 0, r.describe()
    # the whole state (every persisting register) and the DAC agree on every sample, so C wraps or
    # saturates at exactly the samples the emulator does
    assert r.status == "equal", r.describe()
    assert r.samples_compared["c"] == _n(design)


@needs_gcc
@pytest.mark.tools
@pytest.mark.parametrize("overflow", ["wrap", "saturate"])
def test_narrow_signal_wraps_or_saturates_identically_in_c(overflow, tmp_path):
    """The gain output forced 6 integer bits short of its peak: with ``wrap`` it changes sign
    although the input does not, with ``saturate`` it sits at the format limits; the low-pass and
    FORE states it feeds (compared on every sample) and the DAC code agree with C."""
    base = fuzz_design.random_design(np.random.default_rng([11, 0]), name="fzw", narrow_prob=0.0, input_kind="steps")
    d = replace(base, blocks=(fuzz_design.BlockSpec("gain", "g", (("k", 3.0),)),
                              fuzz_design.BlockSpec("lowpass", "lp", (("wf_hz", 300.0),)),
                              fuzz_design.BlockSpec("fore", "rs", (("wr_hz", 800.0), ("gamma", -0.5)))),
                overflow=overflow, narrow=("g_y", 12, 6), method="tustin", input_bits=14)
    r = fuzz_check.check_design(d, N, ("c",), workdir=tmp_path)
    assert r.status == "equal", r.describe()
    assert r.narrow_format is not None and r.ir.reg("g_y").fmt == r.narrow_format
    tr = emulate.run_controller(r.ir, r.vector, probes=("g_y", "e"))
    assert _overflows(tr.overflow_events, "g_y") > 100
    g, e = tr.probes["g_y"], tr.probes["e"]
    fmt = r.narrow_format
    if overflow == "saturate":
        assert np.count_nonzero((g == fmt.max_int) | (g == fmt.min_int)) > 100
        assert np.all(np.sign(g[e != 0]) == np.sign(e[e != 0]))
    else:
        assert np.any((g < 0) & (e > 0)) or np.any((g > 0) & (e < 0))


# ---------------------------------------------------------------------------------------------
# Emulator vs Verilog (one Verilator build for all designs)
# ---------------------------------------------------------------------------------------------

N_VERILOG_DESIGNS = 12


@needs_gcc
@pytest.mark.tools
@pytest.mark.skipif(bool(HDL_SKIP), reason=HDL_SKIP or "ok")
@settings(max_examples=1, phases=[Phase.explicit, Phase.generate], **COMMON)
@given(data=st.data())
def test_random_designs_verilog_and_c_are_bit_exact(data, tmp_path_factory):
    """12 random designs (4 of them with a too-narrow register) in one Verilator build."""
    designs, tries = [], 0
    while len(designs) < N_VERILOG_DESIGNS and tries < 80:
        tries += 1
        kw = dict(force_narrow="any") if len(designs) < 4 else dict(narrow_prob=0.25)
        d = data.draw(fuzz_design.design_strategy(name=f"fzv{len(designs)}", **kw))
        try:
            d.build_ir()
        except (SpecError, FormatError):
            continue
        designs.append(d)
    assert len(designs) == N_VERILOG_DESIGNS, f"only {len(designs)} accepted designs in {tries} draws"
    for d in designs:
        note(d.describe())
    results = fuzz_check.check_designs(designs, N, ("c", "verilog"), workdir=tmp_path_factory.mktemp("fzv"))
    for r in results:
        assert r.status == "equal", r.describe()
        assert r.samples_compared["verilog"] == _n(r.design) and r.samples_compared["c"] == _n(r.design)
    narrowed = [r for r in results[:4] if r.narrow_format is not None]
    assert narrowed and all(_overflows(r.overflow_events, r.design.narrow[0]) > 0 for r in narrowed)


# ---------------------------------------------------------------------------------------------
# The range analysis' own formats do not overflow
# ---------------------------------------------------------------------------------------------

def _linear_impulse(dc: DiscreteController, upto: int, n: int) -> np.ndarray:
    """Impulse response from e to the output of block ``upto`` with every reset disabled."""
    sub = DiscreteController(dc.name, tuple(replace(b, gamma=1.0) for b in dc.blocks[:upto + 1]), dc.fs_hz, dc.method)
    fc = FloatController(sub)
    x = np.zeros(n)
    x[0] = 1.0
    return fc.run(x)[0]


def test_most_negative_input_is_inside_the_proven_range():
    """The input node saturates e to [-2^(b-1), 2^(b-1)-1], but analyse_ranges/prove_bounds use
    |e| <= 2^(b-1)-1.  A gain whose bound sits just below a power of two then overflows at
    e = -2^(b-1): with wrap, -129 becomes +127 (the controller output flips sign).  Found by the
    adversarial test below (bug in quantise.py; see the report)."""
    from resetfx.model.discretise import discretise
    from resetfx.fixedpoint.arithmetic import Overflow
    from resetfx.fixedpoint.quantise import WordLengthPolicy, build_ir
    k = 128 / 127 * (1 - 1e-4)
    ctrl = Controller("g1", (blocks.gain(k, name="g"), blocks.fore(100.0, 0.0, name="r")))
    ir = build_ir(discretise(ctrl, 20_000.0), WordLengthPolicy(input_bits=8, overflow=Overflow.WRAP))
    e = np.array([-128] * 50 + [127] * 50 + [-(2**31)] * 10, dtype=np.int64)
    tr = emulate.run_controller(ir, e, probes=("g_y",))
    B = prove_bounds(ir)
    assert int(np.max(np.abs(tr.probes["g_y"]))) <= B["g_y"]
    assert tr.overflow_events["g_y"] == 0
    assert np.all(tr.probes["g_y"][e < 0] < 0), "the negative full-scale input must not wrap to a positive output"


@settings(max_examples=30, **COMMON)
@given(design=fuzz_design.design_strategy(name="fzr", narrow_prob=0.0))
def test_range_analysis_formats_never_overflow_on_adversarial_inputs(design):
    note(design.describe())
    try:
        dc = design.discrete()
        ir = design.build_ir()
    except (SpecError, FormatError):
        assume(False)
    B = prove_bounds(ir)
    emax = ir.reg("e").fmt.max_int
    inputs = [input_families.random_full_range(ir, 20_000, seed=1), input_families.edge_cases(ir, seed=2),
              input_families.make_input("steps", 20_000, design.input_bits, 3),
              input_families.make_input("flip", 4_000, design.input_bits, 4),
              input_families.make_input("beyond", 5_000, design.input_bits, 5)]
    for i in range(len(dc.blocks)):   # sign of the reversed impulse response: maximises |y_i|
        h = _linear_impulse(dc, i, 3000)
        if np.all(np.isfinite(h)) and np.any(h):
            inputs.append((emax * np.sign(h[::-1])).astype(np.int64))
    names = tuple(r.name for r in ir.registers if r.role in ("state", "signal", "trigger"))
    allowed = {"e", "dac"} | {r.name for r in ir.registers if r.can_saturate}
    for e in inputs:
        tr = emulate.run_controller(ir, e, probes=names)
        bad = {k: v for k, v in tr.overflow_events.items() if v and k.replace("(reset)", "") not in allowed}
        assert not bad, f"overflow outside the clamped integrators / input / DAC: {bad}"
        for name in names:
            r = ir.reg(name)
            peak = int(np.max(np.abs(tr.probes[name])))
            assert peak <= max(-r.fmt.min_int, r.fmt.max_int)
            if not r.can_saturate:
                assert peak <= B[name] + 1e-9, (name, peak, B[name])


# ---------------------------------------------------------------------------------------------
# The fuzz loop: failing designs are caught and stored; replay; CLI
# ---------------------------------------------------------------------------------------------

def _lsb_fault(monkeypatch):
    """Make the C target compile a rendering whose largest coefficient is one LSB off."""
    from resetfx.verification import c_target as verify_c
    from resetfx.codegen import c_lang
    real_build = verify_c.build_c

    def faulty_build(ir, workdir, sanitize=False, sources=None, prefix=None, cc=None):
        nodes = [(si, oi, op) for si, s in enumerate(ir.steps) for oi, op in enumerate(s.ops)
                 if isinstance(op, irmod.Node) and op.terms and op.dst != "e"]
        si, oi, nd = max(nodes, key=lambda t: max(abs(x.coef) for x in t[2].terms))
        k = max(range(len(nd.terms)), key=lambda j: abs(nd.terms[j].coef))
        terms = list(nd.terms)
        terms[k] = replace(terms[k], coef=terms[k].coef + 1)
        steps = list(ir.steps)
        ops = list(steps[si].ops)
        ops[oi] = replace(nd, terms=tuple(terms))
        steps[si] = replace(steps[si], ops=tuple(ops))
        bad = replace(ir, steps=tuple(steps))
        return real_build(ir, workdir, sanitize, c_lang.render_c(bad, prefix), prefix, cc)

    monkeypatch.setattr(verify_c, "build_c", faulty_build)


def _cli(argv):
    p = argparse.ArgumentParser(prog="resetfx fuzz")
    fuzz_cli.setup_cli(p)
    args = p.parse_args(argv)
    return args.func(args)


@needs_gcc
@pytest.mark.tools
def test_one_lsb_fault_in_c_is_caught_stored_and_replayable(monkeypatch, tmp_path, capsys):
    out = tmp_path / "fz"
    _lsb_fault(monkeypatch)
    rc = _cli(["--seed", "5", "--designs", "3", "--samples", "5000", "-o", str(out), "-q"])
    assert rc == 1
    summary = json.loads((out / "fuzz_summary.json").read_text())
    assert summary["failed"] >= 1 and summary["designs"] == 3
    assert summary["reproducers"]
    rep_path = out / summary["reproducers"][0]
    rep = json.loads(rep_path.read_text())
    assert rep["format"] == fuzz_load.REPRODUCER_FORMAT and rep["seed"] == 5
    assert rep["status"] == "mismatch" and "c" in rep["failures"]
    assert "MISMATCH" in rep["failures"]["c"]
    d = fuzz_design.FuzzDesign.from_dict(rep["design"])
    assert len(rep["input"]) == 5000 + (fuzz_plant.LOOP_SAMPLES if d.plant is not None else 0)
    ir = ir_load.from_dict(rep["ir"])
    assert ir.digest() == rep["ir_digest"]
    assert fuzz_design.FuzzDesign.from_dict(rep["design"]) == fuzz_design.random_design(
        np.random.default_rng([5, rep["index"]]), name=f"fz{rep['index']}")
    err = capsys.readouterr().err
    assert "failing design" in err and "--replay" in err
    # with the fault still in place the replay fails; without it the stored design is bit-exact
    assert reproducer.replay(rep_path).status == "mismatch"
    monkeypatch.undo()
    res = reproducer.replay(rep_path)
    assert res.status == "equal", res.describe()
    assert _cli(["--replay", str(rep_path)]) == 0


@needs_gcc
@pytest.mark.tools
def test_fuzz_cli_run_summary_and_output_folder_rules(tmp_path, capsys):
    out = tmp_path / "fz"
    rc = _cli(["--minutes", "3", "--seed", "1", "--designs", "4", "--samples", "3000", "-o", str(out), "-q"])
    assert rc == 0
    s = json.loads((out / "fuzz_summary.json").read_text())
    assert s["designs"] == 4 and s["failed"] == 0 and s["checked"] + s["rejected"] == 4
    # each checked design: its 3000 input samples, plus the closed-loop trace of a design with a plant
    extra = s["samples_compared"]["c"] - 3000 * s["checked"]
    assert extra >= 0 and extra % fuzz_plant.LOOP_SAMPLES == 0
    assert s["designs_per_s"] > 0
    assert "designs/s" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == [".resetfx", "fuzz_summary.json"]
    # a folder with the user's files is refused, and the files are left alone
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("keep me")
    with pytest.raises(OutputDirError, match="--force"):
        _cli(["--designs", "1", "--samples", "1000", "-o", str(user), "-q"])
    assert sorted(p.name for p in user.iterdir()) == ["notes.txt"]
    assert (user / "notes.txt").read_text() == "keep me"
    with pytest.raises(SpecError, match="out"):
        _cli(["--designs", "1"])


def test_fuzz_subcommand_is_registered_in_the_cli(tmp_path):
    """`resetfx fuzz` is a registered subcommand and runs."""
    from resetfx.app import cli
    names = [c.name for c in cli.COMMANDS]
    assert "fuzz" in names
    if not HAVE_GCC:
        pytest.skip("gcc not installed")
    assert cli.main(["fuzz", "--designs", "1", "--samples", "1000", "-o", str(tmp_path / "f"), "-q"]) == 0
