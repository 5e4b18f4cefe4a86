"""State-space objects stay state space: a python-control or scipy.signal ``StateSpace`` plant is the
spec's ``[plant] A, B, C, D`` (same IR digest, bit for bit), a state-space controller block is a
``kind = "ss"`` block, and an integrating plant (a free mass 1/(m s^2)) is accepted from python-control."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

import resetfx
from resetfx.core.errors import SpecError
from resetfx.model.lti_objects import block_fields, plant_fields

import control  # noqa: E402  the "control" extra; the test extra installs it, so missing is a failure, not a skip

#: the paper's stage, x = (y, y'), as a state space written by hand
M, C_, K_ = 1.077e-4, 0.0049, 4.2218
A = [[0.0, 1.0], [-K_ / M, -C_ / M]]
B = [0.0, 1.0 / M]
C = [1.0, 0.0]
D = 0.0
#: a custom controller with a state-space lead block (x' = -wt x + u, y = ...)
WD, WT = 2 * np.pi * 30.0, 2 * np.pi * 900.0
LEAD_SS = ([[-WT]], [[1.0]], [[WT * (1 - WT / WD)]], [[WT / WD]])
CUSTOM = {"type": "custom", "sequence": ["lead", "ci", "k"],
          "blocks": {"ci": {"kind": "clegg", "ki": 200.0, "gamma": 0.3}, "k": {"kind": "gain", "k": 15.0}}}


def _col(v):
    return np.array(v, dtype=float).reshape(-1, 1)


@pytest.fixture(scope="module")
def ss_digest():
    return resetfx.design({"plant": {"A": A, "B": B, "C": C, "D": D}}).ir.digest()


@pytest.mark.parametrize("make", [
    lambda: control.ss(A, _col(B), _col(C).T, D),
    lambda: signal.StateSpace(np.array(A), _col(B), _col(C).T, np.array([[D]])),
    lambda: (np.array(A), np.array(B), np.array(C), D),
    lambda: resetfx.plant(control.ss(A, _col(B), _col(C).T, D)),
], ids=["control.ss", "scipy StateSpace", "numpy quadruple", "resetfx.plant"])
def test_state_space_plant_objects_give_the_spec_dicts_ir(make, ss_digest):
    d = resetfx.design(plant=make())
    assert d.spec.plant.form == "ss"
    assert d.ir.digest() == ss_digest


def test_plant_fields_keep_the_form():
    fields = plant_fields(control.ss(A, _col(B), _col(C).T, D))
    assert fields == {"a": A, "b": B, "c": C, "d": D}
    assert plant_fields(control.tf([1], [M, C_, K_])) == {"num": [1.0], "den": [M, C_, K_]}
    s = resetfx.spec({"plant": {"num": [1.0], "den": [1.0, 1.0], "input_unit": "V"}},
                     plant=control.ss(A, _col(B), _col(C).T, D))
    assert s.plant.form == "ss" and s.plant.input_unit == "V"      # the form replaced, the units kept


def test_free_mass_from_control_tf():
    """1/(m s^2), volts -> metres, with an input delay: the spec dict's design, bit for bit."""
    m = 2.0
    table = {"input_unit": "V", "output_unit": "m", "input_delay_s": 5e-6}
    ref = resetfx.design({"plant": {"num": [1.0], "den": [m, 0.0, 0.0], **table}, "controller": {"wc_hz": 100.0}})
    d = resetfx.design({"plant": table, "controller": {"wc_hz": 100.0}}, plant=control.tf([1], [m, 0, 0]))
    assert d.spec.plant.integrators == 2 and d.spec.plant.input_delay_s == 5e-6
    assert d.ir.digest() == ref.ir.digest()
    p = resetfx.plant(control.tf([1], [m, 0, 0]), input_unit="V", output_unit="m", input_delay_s=5e-6,
                      gain_ref_hz=100.0)
    assert (p.input_delay_s, p.gain_ref_hz, p.gain_ref_freq_hz()) == (5e-6, 100.0, 100.0)
    assert resetfx.design(plant=p, controller={"wc_hz": 100.0}).ir.digest() == ref.ir.digest()


def test_free_mass_as_control_ss():
    """A state-space free mass (x = position, velocity) is accepted and keeps its matrices."""
    m = 2.0
    G = control.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1 / m]], [[1.0, 0.0]], 0.0)
    s = resetfx.spec(plant=resetfx.plant(G, input_unit="V", output_unit="m"), controller={"wc_hz": 100.0})
    assert s.plant.form == "ss" and s.plant.integrators == 2
    assert s.plant.a == ((0.0, 1.0), (0.0, 0.0))


def test_state_space_block_is_an_ss_block():
    blk = block_fields(control.ss(*LEAD_SS), "controller.blocks.lead")
    assert blk == {"kind": "ss", "A": [[-WT]], "B": [1.0], "C": [WT * (1 - WT / WD)], "D": WT / WD}
    ref = resetfx.design({"controller": {**CUSTOM, "blocks": {"lead": blk, **CUSTOM["blocks"]}}})
    for obj in (control.ss(*LEAD_SS), signal.StateSpace(*(np.array(x, float) for x in LEAD_SS))):
        d = resetfx.design(controller={**CUSTOM, "blocks": {"lead": obj, **CUSTOM["blocks"]}})
        assert d.ir.digest() == ref.ir.digest()


def test_bad_plant_delay_is_refused_naming_the_field():
    with pytest.raises(SpecError, match=r"^plant\.input_delay_s"):
        resetfx.plant(control.tf([1], [1.0, 0.0, 0.0]), input_delay_s=-1.0)
    with pytest.raises(SpecError, match=r"^plant\.gain_ref_hz"):
        resetfx.plant(control.tf([1], [1.0, 0.0, 0.0]), gain_ref_hz=0.0)


def test_numpy_arrays_in_state_space_tables_are_the_lists():
    """MATLAB shapes as numpy arrays (B n x 1, C 1 x n, D 1 x 1) read as the spec's lists."""
    ref = resetfx.spec({"plant": {"A": A, "B": B, "C": C, "D": D}})
    for d_value in (np.array([[D]]), np.array([D]), np.float64(D), [[D]]):
        s = resetfx.spec({"plant": {"A": np.array(A), "B": _col(B), "C": _col(C).T, "D": d_value}})
        assert s.plant == ref.plant
    blocks = {"ci": {"kind": "clegg", "ki": 200.0, "gamma": 0.3}}
    lists = {"kind": "ss", "A": [[-100.0]], "B": [1.0], "C": [100.0], "D": 0.5}
    arrays = {"kind": "ss", "A": np.array([[-100.0]]), "B": np.array([[1.0]]), "C": np.array([[100.0]]),
              "D": np.array([[0.5]])}
    specs = [resetfx.spec(controller={"type": "custom", "sequence": ["b", "ci"], "blocks": {"b": b, **blocks}})
             for b in (lists, arrays)]
    assert specs[0].controller.blocks == specs[1].controller.blocks
    with pytest.raises(SpecError, match=r"^controller\.blocks\.b\.D"):
        resetfx.spec(controller={"type": "custom", "sequence": ["b", "ci"],
                                 "blocks": {"b": {**lists, "D": np.array([0.5, 1.0])}, **blocks}})


def test_discrete_state_space_objects_keep_their_form():
    """At the loop period a discrete state space is inverted (ZOH for a plant, the spec's Tustin for a
    block) and stays a state space, with the continuous object's response."""
    T = 1 / 20_000.0
    G = control.ss(A, _col(B), _col(C).T, D)
    p = resetfx.plant(control.c2d(G, T), period_s=T)
    assert p.form == "ss"
    w = 2 * np.pi * np.array([10.0, 100.0, 1000.0])
    assert np.allclose(p.freq_response(w), resetfx.plant(G).freq_response(w), rtol=1e-6)
    lead = control.ss(*LEAD_SS)
    blk = block_fields(control.c2d(lead, T, "tustin"), "controller.blocks.lead", period_s=T)
    assert blk["kind"] == "ss"
    s = resetfx.spec(controller={**CUSTOM, "blocks": {"lead": blk, **CUSTOM["blocks"]}})
    ref = resetfx.spec(controller={**CUSTOM, "blocks": {"lead": lead, **CUSTOM["blocks"]}})
    assert np.allclose(s.controller.blocks[0].ss.freq_response(w), ref.controller.blocks[0].ss.freq_response(w),
                       rtol=1e-8)
