"""The float64 reference resets by the IR's law: zero test and Zeno guard taken from the policy/IR.

Truth is the bit-true integer emulator (``emulate.run_controller``) running an IR built with the
same switches: on inputs whose sign float and integers see identically (the reset element is the
first block, so its trigger is the error itself), every reset instant must agree.  Then the three
float implementations of the law (``FloatController``, the loop's float kernel called directly and
through ``batch.simulate``) must agree with each other, and ``compare``/the word-length sweep must
report no differing reset instants where the old hard-coded guard produced many.
"""
from dataclasses import replace

import numpy as np
import pytest

from resetfx.flow import compare
from resetfx.emulation import batch, config, float_controller
from resetfx.model.blocks import fore
from resetfx.model.controller import Controller
from resetfx.fixedpoint import quantise
from resetfx.model.discretise import FloatController, discretise
from resetfx.model.reset_law import reset_fires
from resetfx.emulation.emulate import run_controller
from resetfx.core.errors import FormatError, SpecError
from resetfx.fixedpoint.ir import ResetTest, Step

FS = 20_000.0
ALT = np.tile([5, -5], 50).astype(np.int64)                     # 100 alternating +-5
RANDOM = np.random.default_rng(11).integers(-2, 3, size=600)    # many zeros, runs of zeros, sign flips
LAWS = [(zt, zg) for zt in (True, False) for zg in (True, False)]


@pytest.fixture(scope="module")
def dc():
    # FORE with gamma = 0 as the only block: its trigger is the error register, exact in both worlds
    return discretise(Controller("fore", (fore(15.43, 0.0),)), FS)


def _ir(dc, zero_test: bool, zeno_guard: bool):
    ir = quantise.build_ir(dc, replace(quantise.POLICIES["default"], zeno_guard=zeno_guard))
    if zero_test:
        return ir
    # build_ir always tests for zero; a hand-edited (or loaded) IR may not
    steps = tuple(Step(tuple(replace(op, zero_test=False) if isinstance(op, ResetTest) else op for op in s.ops),
                       s.label) for s in ir.steps)
    return replace(ir, steps=steps)


def _kernel_resets(dc, e, zero_test, zeno_guard):
    """The loop's compiled float controller, one sample at a time."""
    fi, fc = float_controller._flatten_float(dc, zero_test, zeno_guard)
    x, xs = np.zeros(max(fi[1], 1)), np.zeros(max(fi[2], 1))
    ps, pr = np.zeros(max(fi[0], 1), dtype=np.int64), np.zeros(max(fi[0], 1), dtype=np.int64)
    tmp = np.zeros(max(fi[1], fi[2], 1) + 1)
    out = np.zeros((len(e), 2))
    for k, ek in enumerate(e):
        out[k] = float_controller._float_ctrl_step(float(ek), fi, fc, x, xs, ps, pr, tmp)
    return out[:, 0], out[:, 1].astype(np.int64)


@pytest.mark.parametrize("zero_test,zeno_guard", LAWS)
@pytest.mark.parametrize("signal", ["alternating", "random"])
def test_float_resets_equal_the_integer_emulator(dc, zero_test, zeno_guard, signal):
    e = ALT if signal == "alternating" else RANDOM
    ir = _ir(dc, zero_test, zeno_guard)
    assert ir.reset_law == (zero_test, zeno_guard)
    truth = run_controller(ir, e).resets[:, 0]
    y, r = FloatController(dc, zero_test, zeno_guard).run(e.astype(float))
    np.testing.assert_array_equal(r[:, 0].astype(int), truth)
    yk, rk = _kernel_resets(dc, e, zero_test, zeno_guard)
    np.testing.assert_array_equal(rk, truth)
    np.testing.assert_array_equal(yk, y)               # same float arithmetic, same resets -> same bits
    # the law taken from the IR itself gives the same
    np.testing.assert_array_equal(FloatController(dc, *ir.reset_law).run(e.astype(float))[1][:, 0], r[:, 0])


def test_alternating_counts_and_the_switches_matter(dc):
    """100 alternating +-5: 99 sign changes; the guard lets every other one through."""
    n = {law: int(FloatController(dc, *law).run(ALT.astype(float))[1].sum()) for law in LAWS}
    assert n[(True, False)] == n[(False, False)] == 99
    assert n[(True, True)] == n[(False, True)] == 50
    # zeros: the zero test fires on them, without it a zero neither fires nor carries a sign change
    z = {law: int(FloatController(dc, *law).run(RANDOM.astype(float))[1].sum()) for law in LAWS}
    assert z[(True, False)] > z[(False, False)] and z[(True, True)] != z[(False, True)]


def test_reset_fires_truth_table():
    # independent enumeration of docs/arithmetic.md "The reset law"
    for s in (-1, 0, 1):
        for p in (-1, 0, 1):
            for last in (False, True):
                for zt in (False, True):
                    for zg in (False, True):
                        want = ((zt and s == 0) or (s > 0 and p < 0) or (s < 0 and p > 0)) and not (zg and last)
                        assert reset_fires(s, p, last, zt, zg) == want, (s, p, last, zt, zg)


@pytest.mark.parametrize("zero_test,zeno_guard", LAWS)
def test_loop_float_controller_takes_the_law(dc, zero_test, zeno_guard):
    """Through run_batch (open loop, error = reference counts): float kernel resets = IR kernel resets."""
    cfg = config.LoopConfig()
    e = np.concatenate([ALT, RANDOM])
    sc = config.Scenario(reference_m=tuple(e * cfg.encoder_resolution_m), t_ss_s=0.0)
    ir = _ir(dc, zero_test, zeno_guard)
    fl = float_controller.FloatLoopController(dc, "none", 16, ir.latency_cycles, *ir.reset_law)
    tf = batch.simulate(fl, cfg, sc, record=True, feedback=False).trace
    ti = batch.simulate(ir, cfg, sc, record=True, feedback=False, fast=False).trace
    np.testing.assert_array_equal(tf.error_counts, e)
    np.testing.assert_array_equal(tf.resets, ti.resets)
    np.testing.assert_array_equal(tf.resets, run_controller(ir, e).resets[:, 0])


def test_compare_and_sweep_use_the_policy_law(dc):
    """The issue's symptom: without the Zeno guard, compare reported 49 differing reset instants."""
    ir = _ir(dc, True, False)
    rep = compare.compare(dc, ir, {"alt": ALT, "random": RANDOM})
    for s in rep.signals:
        assert s.reset_instants_differing == 0, s
        assert s.resets_float == s.resets_fixed
    assert rep.signals[0].resets_fixed == 99
    base = replace(quantise.POLICIES["default"], zeno_guard=False)
    rows = compare.wordlength_sweep(dc, words=[24, 32], base=base, signals={"alt": ALT, "random": RANDOM})
    assert [r.reset_instants_differing for r in rows] == [0, 0]
    assert base.reset_law == (True, False)


def test_bad_switches_and_mixed_laws_are_refused(dc):
    with pytest.raises(SpecError, match="zeno_guard"):
        FloatController(dc, True, 1)
    with pytest.raises(SpecError, match="zero_test"):
        float_controller.FloatLoopController(dc, zero_test="yes")
    two = discretise(Controller("two", (fore(15.43, 0.0, name="r1"), fore(30.0, 0.0, name="r2"))), FS)
    ir = quantise.build_ir(two, quantise.POLICIES["default"])
    first = True
    steps = []
    for s in ir.steps:
        ops = []
        for op in s.ops:
            if isinstance(op, ResetTest) and first:
                op, first = replace(op, zeno_guard=False), False
            ops.append(op)
        steps.append(Step(tuple(ops), s.label))
    with pytest.raises(FormatError, match="different laws"):
        _ = replace(ir, steps=tuple(steps)).reset_law
