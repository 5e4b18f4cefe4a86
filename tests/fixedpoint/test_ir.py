"""The quantised IR: JSON round trip, golden text form, range analysis guarantee, emulator kernels
agreeing with the plain-Python reference interpreter, and fixed vs float tracking."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from resetfx.fixedpoint import ir_load
from resetfx.flow import compare
from resetfx.emulation import emulate
from resetfx.fixedpoint import ir as irmod
from resetfx.model.blocks import fore
from resetfx.model.controller import Controller
from resetfx.model.paper import PiCgLpDesign
from resetfx.verification import inputs as input_families
from resetfx.model.discretise import DiscreteController, FloatController, discretise
from resetfx.core.errors import FormatError
from resetfx.fixedpoint.arithmetic import Overflow, Rounding
from resetfx.fixedpoint.quantise import POLICIES, WordLengthPolicy, build_ir, prove_bounds

FS = 20_000.0
GOLDEN = Path(__file__).parent / "golden"
DESIGN = PiCgLpDesign(kp=43.48)


def dc_for(seq, shaping=False):
    return discretise(DESIGN.controller(seq, shaping=shaping), FS)


@pytest.mark.parametrize("seq", [1, 2, 3, 4])
@pytest.mark.parametrize("shaping", [False, True])
@pytest.mark.parametrize("policy", ["default", "compact", "wide"])
def test_json_round_trip_is_lossless(seq, shaping, policy):
    ir = build_ir(dc_for(seq, shaping), POLICIES[policy])
    back = ir_load.from_json(irmod.to_json(ir))
    assert back == ir
    assert irmod.to_json(back) == irmod.to_json(ir)
    assert back.digest() == ir.digest()


def test_golden_text_form_of_default_design():
    text = irmod.to_text(build_ir(dc_for(1), POLICIES["default"]))
    golden = GOLDEN / "ir_seq1_default.txt"
    # committed; a missing file is a failure, not a fresh golden (a test that writes its own truth cannot fail)
    assert golden.is_file(), f"{golden} is missing"
    assert text == golden.read_text(), "IR text form changed; if intended, regenerate tests/fixedpoint/golden/ir_seq1_default.txt"


MODES = [(r, o) for r in Rounding for o in Overflow]


@pytest.mark.parametrize("rounding,overflow", MODES)
@pytest.mark.parametrize("seq,shaping", [(1, False), (2, True), (3, False), (4, True)])
def test_compiled_kernel_equals_reference_interpreter(rounding, overflow, seq, shaping):
    pol = WordLengthPolicy(signal_bits=20, state_bits=22, coef_bits=14, rounding=rounding, overflow=overflow)
    ir = build_ir(dc_for(seq, shaping), pol)
    e = np.concatenate([input_families.edge_cases(ir)[:6000], input_families.random_small(ir, 2000, seed=3)])
    a = emulate.run_controller(ir, e, record_states=True)
    b = emulate.reference_run(ir, e, record_states=True)
    np.testing.assert_array_equal(a.dac, b.dac)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.resets, b.resets)
    assert a.overflow_events == b.overflow_events
    assert a.resets.sum() > 0


def test_chunked_run_equals_whole_run():
    ir = build_ir(dc_for(1, True), POLICIES["default"])
    e = input_families.random_small(ir, 5000, seed=1)
    whole = emulate.run_controller(ir, e, record_states=True)
    regs = emulate.initial_registers(ir)
    parts = [emulate.run_controller(ir, c, record_states=True, regs=regs) for c in np.array_split(e, 7)]
    np.testing.assert_array_equal(whole.dac, np.concatenate([p.dac for p in parts]))
    np.testing.assert_array_equal(whole.states, np.concatenate([p.states for p in parts]))


def _signal_regs(ir):
    return [r.name for r in ir.registers if r.role in ("state", "signal", "trigger")]


def _linear_impulse_to(dc: DiscreteController, reg: str, n: int) -> np.ndarray:
    """Impulse response from e to register ``reg`` of the base linear chain (resets disabled)."""
    lin = DiscreteController(dc.name, tuple(replace(b, is_reset=False) for b in dc.blocks), dc.fs_hz, dc.method)
    fc = FloatController(lin)
    block, kind = reg.rsplit("_", 1)
    out = np.zeros(n)
    bi = [b.name for b in dc.blocks].index(block)
    for k in range(n):
        u = 1.0 if k == 0 else 0.0
        for i, b in enumerate(lin.blocks):
            A, B, C, D = fc._mats[i]
            x = fc.x[i]
            y = float(C[0] @ x + D[0, 0] * u) if x.size else float(D[0, 0] * u)
            if i == bi:
                out[k] = y if kind == "y" else x[int(kind[1:])]
            if x.size:
                fc.x[i] = A @ x + B[:, 0] * u
            u = y
    return out


@pytest.mark.parametrize("seq", [1, 2, 3, 4])
def test_no_overflow_on_adversarial_and_random_inputs(seq):
    dc = dc_for(seq)
    ir = build_ir(dc, POLICIES["default"])
    B = prove_bounds(ir)
    emax = ir.reg("e").fmt.max_int
    inputs = [input_families.random_full_range(ir, 200_000, seed=seq), input_families.random_small(ir, 100_000, seed=seq)]
    for reg in _signal_regs(ir):
        if ir.reg(reg).can_saturate or reg.endswith("_s") or "_sx" in reg:
            continue
        h = _linear_impulse_to(dc, reg, 4000)
        inputs.append((emax * np.sign(h[::-1])).astype(np.int64))   # maximises |reg| at the last sample
    names = _signal_regs(ir)
    for e in inputs:
        tr = emulate.run_controller(ir, e, probes=tuple(names))
        for name in names:
            r = ir.reg(name)
            peak = int(np.max(np.abs(tr.probes[name])))
            assert peak <= B[name] + 1e-9 or r.can_saturate, (name, peak, B[name])
            assert peak <= max(-r.fmt.min_int, r.fmt.max_int)
        # only the clamped integrator, the input conditioning and the DAC may saturate
        for node, count in tr.overflow_events.items():
            if count:
                assert node in ("e", "dac") or ir.reg(node.replace("(reset)", "")).can_saturate, (node, count)


def test_adversarial_input_reaches_a_good_part_of_the_bound():
    """The bound is not vacuous: the adversarial input drives the lead's state to > 50 % of it."""
    dc = dc_for(1)
    ir = build_ir(dc, POLICIES["default"])
    B = prove_bounds(ir)
    h = _linear_impulse_to(dc, "lead_x0", 4000)
    e = (ir.reg("e").fmt.max_int * np.sign(h[::-1])).astype(np.int64)
    tr = emulate.run_controller(ir, e, probes=("lead_x0",))
    assert np.max(np.abs(tr.probes["lead_x0"])) > 0.5 * B["lead_x0"]


def test_widest_formats_track_float_within_1e_4_of_output_range():
    dc = dc_for(1)
    ir = build_ir(dc, compare.uniform_policy(40))
    rng = np.random.default_rng(7)
    e = rng.integers(-30, 31, size=40_000)
    yf, rf = FloatController(dc).run(e)
    tr = emulate.run_controller(ir, e, probes=("lag_y",))
    y = emulate.to_real(ir, "lag_y", tr.probes["lag_y"])
    assert np.max(np.abs(y - yf)) <= 1e-4 * np.max(np.abs(yf))
    np.testing.assert_array_equal(tr.resets[:, 0], rf[:, 1])


@pytest.mark.parametrize("seq", [1, 4])
def test_chosen_policy_meets_the_error_budget(seq):
    dc = dc_for(seq)
    pol, rows = compare.choose_policy(dc, budget_counts=1.0, words=range(24, 45, 4))
    ir = build_ir(dc, pol)
    rep = compare.compare(dc, ir)
    assert rep.max_dev_counts <= 1.0
    # and a cheaper word length in the sweep did not
    assert rows[0].max_dev_counts > 1.0


def test_policy_needing_more_than_64_bits_is_rejected():
    with pytest.raises(FormatError, match="64"):
        # 48-bit signals x 48-bit coefficients with a coefficient needing them all
        build_ir(dc_for(1), WordLengthPolicy(signal_bits=48, state_bits=48, coef_bits=48, input_bits=32))


def test_fixed_point_hosidf_of_fore_matches_analytic():
    from resetfx.analysis.hosidf import hosidf
    c = Controller("fore", (fore(15.43, 0.0),))
    ir = build_ir(discretise(c, FS), POLICIES["wide"])
    fh = compare.fixed_point_hosidf(ir, [1.5, 5, 15.43, 50, 100, FS / 100])
    for n in (1, 3):
        an = hosidf(c.blocks[0], 2 * np.pi * fh.freq_hz, n)
        assert np.max(np.abs(np.abs(fh.harmonics[n]) / np.abs(an) - 1)) < 0.02
