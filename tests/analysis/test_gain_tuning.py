"""A gain "auto" of any controller structure: |L_1(j wc)| = 1, the sign of negative feedback, refusals.

|L_1| is evaluated independently of the tuning code: the product of each linear block's frequency
response, each reset element's describing function (:func:`resetfx.analysis.hosidf.describing_function`)
and the plant's num/den evaluated with numpy's polyval.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from resetfx.analysis.hosidf import describing_function
from resetfx.analysis.tuning import gain_for_crossover, real_axis_sign
from resetfx.core.errors import SpecError
from resetfx.flow.spec import parse_spec
from resetfx.model import blocks
from resetfx.model.controller import Controller
from resetfx.model.statespace import StateSpace


def independent_l1(controller: Controller, num, den, wc_hz: float) -> complex:
    w = 2 * math.pi * wc_hz
    out = complex(np.polyval(num, 1j * w) / np.polyval(den, 1j * w))
    for b in controller.blocks:
        out *= complex(describing_function(b, w)) if b.is_reset else complex(b.freq_response([w])[0])
    return out


def loop_sign_at(controller: Controller, num, den, sigma: float) -> float:
    """Sign of C_lin(sigma) G(sigma) on the real axis (negative feedback: > 0)."""
    c = 1.0
    for b in controller.blocks:
        nb, db_ = b.ss.tf()
        c *= np.polyval(nb, sigma) / np.polyval(db_, sigma)
    return float(np.sign(c * np.polyval(num, sigma) / np.polyval(den, sigma)))


def custom(blocks_t: dict, seq: list, plant: dict | None = None, **ct) -> dict:
    d = {"controller": {"type": "custom", "sequence": seq, "blocks": blocks_t, **ct}}
    if plant:
        d["plant"] = plant
    return d


LEAD = {"kind": "lead", "wd_hz": 60.0, "wt_hz": 400.0}
FORE = {"kind": "fore", "wr_hz": 40.0}
PI1 = {"kind": "pi", "kp": 1.0, "wi_hz": 10.0}
NOTCH = {"kind": "notch", "freq_hz": 800.0, "depth_db": 20.0, "width_hz": 200.0}
LP2 = {"kind": "lowpass2", "freq_hz": 1500.0, "damping": 0.5}
SS = {"kind": "ss", "A": [[0.0, 1.0], [-1e8, -4000.0]], "B": [0.0, 1.0], "C": [1e8, 0.0]}
CASES = {
    "gain_lead_fore_pi_notch_lp2": ({"g": {"kind": "gain", "k": "auto"}, "ld": LEAD, "r": FORE, "i": PI1, "n": NOTCH,
                                     "lp": LP2}, ["g", "ld", "r", "i", "n", "lp"], 100.0),
    "pi_auto_reset_first": ({"r": FORE, "ld": LEAD, "i": {"kind": "pi", "kp": "auto", "wi_hz": 10.0}},
                            ["r", "ld", "i"], 150.0),
    "clegg_with_shaping": ({"sh": {"kind": "lowpass", "wf_hz": 300.0}, "c": {"kind": "clegg", "gamma": 0.2, "ki": 300.0,
                                                                              "shaping": "sh"},
                            "ld": LEAD, "g": {"kind": "gain", "k": "auto"}}, ["ld", "c", "g"], 80.0),
    "linear_only": ({"i": {"kind": "pi", "kp": "auto", "wi_hz": 15.0}, "ld": LEAD, "n": NOTCH, "s": SS},
                    ["i", "ld", "n", "s"], 120.0),
    "gain_last_tf_complex": ({"t": {"kind": "tf", "num": [1.0, 100.0, 4e7], "den": [1.0, 3000.0, 4e7]}, "r": FORE,
                              "g": {"kind": "gain", "k": "auto"}}, ["t", "r", "g"], 60.0),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("plant_sign", [1.0, -1.0])
def test_auto_gain_puts_the_df_crossover_at_wc(case, plant_sign):
    blocks_t, seq, wc = CASES[case]
    plant = {"num": [plant_sign]}
    spec = parse_spec(custom(blocks_t, seq, plant, wc_hz=wc))
    assert spec.kp_auto
    l1 = independent_l1(spec.controller, spec.plant.num, spec.plant.den, wc)
    assert abs(abs(l1) - 1.0) < 1e-6, f"|L_1(j wc)| = {abs(l1)}"
    assert loop_sign_at(spec.controller, spec.plant.num, spec.plant.den, 2 * math.pi * wc) > 0
    auto = next(b for b in spec.controller.blocks if b.role in ("gain", "lag") and b.name in ("g", "i"))
    k = auto.param("k" if auto.role == "gain" else "kp")
    assert spec.tuned_gain == f"{auto.name}.{'k' if auto.role == 'gain' else 'kp'}"
    assert math.copysign(1.0, k) == plant_sign
    assert float(f"{abs(k):.7g}") == abs(k)          # snapped: the same on every CPU


def test_tuned_gain_is_the_same_whichever_order_the_blocks_are_in():
    """L_1 is a product of the factors: the tuned gain does not depend on the block order."""
    t = {"g": {"kind": "gain", "k": "auto"}, "ld": LEAD, "r": FORE, "i": PI1}
    ks = {parse_spec(custom(t, seq, wc_hz=100.0)).controller.blocks[seq.index("g")].param("k")
          for seq in (["g", "ld", "r", "i"], ["ld", "r", "i", "g"], ["i", "g", "r", "ld"])}
    assert len(ks) == 1


def test_auto_gain_on_a_paper_structure_equals_the_pi_cglp_kp():
    """A custom lead + FORE + PI with kp = "auto" gets the pi_cglp's tuned Kp (same DF, same rule)."""
    paper = parse_spec({"controller": {"sequence": 1}})
    d = paper.design
    t = {"lead": {"kind": "lead", "wd_hz": d.wd_hz, "wt_hz": d.wt_hz}, "reset": {"kind": "fore", "wr_hz": d.wr_hz,
                                                                                "gamma": d.gamma},
         "lag": {"kind": "pi", "kp": "auto", "wi_hz": d.wi_hz}}
    spec = parse_spec(custom(t, ["lead", "reset", "lag"], wc_hz=d.wc_hz))
    assert spec.controller.blocks[2].param("kp") == pytest.approx(d.kp, rel=1e-6)


# -- integrating and unstable plants, through the tuning function (the spec's plant is a later change) --

@pytest.mark.parametrize("num,den,sign", [
    ([1.0], [2.0, 0.0, 0.0], 1.0),               # free mass 1/(m s^2)
    ([-3.0], [2.0, 0.0, 0.0], -1.0),
    ([1.0], [2.0, 5.0, 0.0], 1.0),               # damped mass 1/(m s^2 + c s)
    ([1.0], [1.0, 0.0, -100.0], 1.0),            # levitated mass 1/(s^2 - a^2), a = 10 rad/s below wc
    ([1.0, 0.0], [1.0, 30.0, 1e4], 1.0),         # zero at the origin
])
def test_gain_for_crossover_on_integrating_and_unstable_plants(num, den, sign):
    plant = StateSpace.from_tf(num, den)
    ctrl = Controller("c", (blocks.gain(1.0, "g"), blocks.lead(60.0, 400.0, "ld"), blocks.fore(40.0, name="r"),
                            blocks.pi(1.0, 10.0, "i")))
    wc = 100.0
    k = gain_for_crossover(ctrl, plant, wc, "g")
    assert math.copysign(1.0, k) == sign
    tuned = Controller("c", (blocks.gain(k, "g"),) + ctrl.blocks[1:])
    assert abs(abs(independent_l1(tuned, num, den, wc)) - 1.0) < 1e-6


def test_real_axis_sign_is_the_dc_sign_for_stable_minimum_phase_plants():
    for num, den in (([2.0], [1.0, 3.0]), ([-2.0], [1e-4, 5e-3, 4.2]), ([1.0, 5.0], [1.0, 2.0, 50.0, 10.0])):
        g = StateSpace.from_tf(num, den)
        for sigma in (1e-3, 1.0, 1e3, 1e6):
            assert real_axis_sign(g, sigma) == math.copysign(1.0, np.polyval(num, 0) / np.polyval(den, 0))


def test_real_axis_sign_refuses_a_zero_gain():
    with pytest.raises(SpecError) as exc:
        real_axis_sign(StateSpace((), (), (), 0.0), 10.0, "plant.num")
    assert exc.value.field == "plant.num"


# -- refusals naming the blocks ---------------------------------------------------------------------

def test_a_notch_on_the_crossover_is_refused_naming_it():
    t = {"g": {"kind": "gain", "k": "auto"}, "r": FORE, "i": PI1,
         "nz": {"kind": "notch", "freq_hz": 100.0, "zero_damping": 0.0, "pole_damping": 0.3}}
    with pytest.raises(SpecError, match=r"zero at wc_hz = 100 Hz \(zero there: nz\)") as exc:
        parse_spec(custom(t, ["g", "r", "i", "nz"], wc_hz=100.0))
    assert exc.value.field == "controller.blocks.g.k"
    assert "blocks: g, r, i, nz" in exc.value.message


def test_two_auto_gains_are_refused_naming_both():
    t = {"g": {"kind": "gain", "k": "auto"}, "r": FORE, "i": {"kind": "pi", "kp": "auto", "wi_hz": 10.0}}
    with pytest.raises(SpecError, match=r"blocks g, i all ask for \"auto\"") as exc:
        parse_spec(custom(t, ["g", "r", "i"], wc_hz=100.0))
    assert exc.value.field == "controller.blocks"


def test_wc_without_a_tunable_gain_is_refused_naming_the_blocks():
    t = {"ld": LEAD, "r": FORE, "l": {"kind": "lag", "wi_hz": 10.0}}
    with pytest.raises(SpecError, match=r"no block's gain is \"auto\".*tunable gains: none; blocks: ld, r, l") as exc:
        parse_spec(custom(t, ["ld", "r", "l"], wc_hz=100.0))
    assert exc.value.field == "controller.wc_hz"


def test_auto_without_wc_is_refused():
    t = {"g": {"kind": "gain", "k": "auto"}, "r": FORE}
    with pytest.raises(SpecError, match=r"is required: block g has its gain \"auto\"") as exc:
        parse_spec(custom(t, ["g", "r"]))
    assert exc.value.field == "controller.wc_hz"


def test_auto_on_a_block_outside_the_sequence_is_refused():
    t = {"g": {"kind": "gain", "k": "auto"}, "r": FORE, "i": PI1}
    with pytest.raises(SpecError, match=r"not in controller\.sequence") as exc:
        parse_spec(custom(t, ["r", "i"], wc_hz=100.0))
    assert exc.value.field == "controller.blocks.g.k"


def test_auto_gain_used_as_a_shaping_filter_is_refused():
    t = {"g": {"kind": "gain", "k": "auto"}, "r": {**FORE, "shaping": "g"}, "i": PI1}
    with pytest.raises(SpecError, match=r"has its gain tuned") as exc:
        parse_spec(custom(t, ["g", "r", "i"], wc_hz=100.0))
    assert exc.value.field == "controller.blocks.r.shaping"


def test_two_reset_elements_cannot_be_tuned_by_the_df():
    t = {"g": {"kind": "gain", "k": "auto"}, "r": FORE, "r2": FORE, "i": PI1}
    with pytest.raises(SpecError, match=r"exactly one reset element"):
        parse_spec(custom(t, ["g", "r", "r2", "i"], wc_hz=100.0))


def test_gain_for_crossover_refuses_a_block_that_is_not_in_the_controller():
    ctrl = Controller("c", (blocks.gain(1.0, "g"), blocks.fore(40.0, name="r")))
    with pytest.raises(SpecError, match="not in the sequence"):
        gain_for_crossover(ctrl, StateSpace.from_tf([1.0], [1.0, 1.0]), 100.0, "nope")


# -- the pi_cglp's kp = "auto" takes the same sign rule (not the DC gain, infinite for a free mass) --

@pytest.mark.parametrize("m", [1e-3, -1e-3])
def test_pi_cglp_auto_kp_on_a_free_mass(m):
    from resetfx.flow.spec_controller import picglp_from_table
    num, den = [1.0], [m, 0.0, 0.0]
    from resetfx.model.plant import PlantSpec
    design, ctrl, _, auto = picglp_from_table({}, PlantSpec(num=tuple(num), den=tuple(den)), "x")
    assert auto and math.copysign(1.0, design.kp) == math.copysign(1.0, m)
    assert abs(abs(independent_l1(ctrl, num, den, design.wc_hz)) - 1.0) < 1e-6
    with pytest.raises(SpecError, match=r"opposite sign of the plant's low-frequency gain \(K/s\^2"):
        picglp_from_table({"kp": -math.copysign(40.0, m)}, PlantSpec(num=tuple(num), den=tuple(den)), "x")
