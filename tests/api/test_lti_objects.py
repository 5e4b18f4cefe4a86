"""Plants and controller blocks given as python-control / scipy.signal objects or numpy arrays are the
same design, to the last bit, as the same numbers written in a spec; what cannot be read is refused
with one line naming the field."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

import resetfx
from resetfx.core.errors import SpecError, SpecTypeError
from resetfx.model.lti_objects import tf_coefficients
from resetfx.model.statespace import StateSpace

import control  # noqa: E402  the "control" extra; the test extra installs it, so missing is a failure, not a skip

DEN = [1.077e-4, 0.0049, 4.2218]
T = 1 / 20_000.0
#: a custom controller whose first block is a plain tf (a lead), as the spec writes it
LEAD = ([1 / (2 * np.pi * 30.0), 1.0], [1 / (2 * np.pi * 900.0), 1.0])
CUSTOM = {"type": "custom", "sequence": ["lead", "ci", "k"],
          "blocks": {"ci": {"kind": "clegg", "ki": 200.0, "gamma": 0.3}, "k": {"kind": "gain", "k": 15.0}}}


def _custom(lead):
    return {**CUSTOM, "blocks": {"lead": lead, **CUSTOM["blocks"]}}


@pytest.fixture(scope="module")
def reference_digest():
    return resetfx.design({"plant": {"num": [1.0], "den": DEN}}).ir.digest()


@pytest.fixture(scope="module")
def custom_digest():
    return resetfx.design({"controller": _custom({"kind": "tf", "num": list(LEAD[0]), "den": list(LEAD[1])}),
                           "plant": {"num": [1.0], "den": DEN}}).ir.digest()


@pytest.mark.parametrize("make", [
    lambda: control.tf([1], DEN),
    lambda: control.tf(np.array([1.0]), np.array(DEN)),
    lambda: signal.lti([1], DEN),
    lambda: signal.TransferFunction([1.0], DEN),
    lambda: (np.array([1.0]), np.array(DEN)),
    lambda: resetfx.plant(np.array([1.0]), np.array(DEN)),
    lambda: {"num": np.array([1.0]), "den": np.array(DEN)},
], ids=["control.tf", "control.tf arrays", "scipy lti", "scipy TransferFunction", "numpy pair", "resetfx.plant",
        "dict of arrays"])
def test_plant_objects_give_the_spec_dicts_ir(make, reference_digest):
    assert resetfx.design(plant=make()).ir.digest() == reference_digest


def test_numpy_arrays_in_a_spec_dict_give_the_same_ir(reference_digest):
    d = resetfx.design({"plant": {"num": np.array([1.0]), "den": np.array(DEN)},
                        "loop": {"rate_hz": np.float64(20_000.0)}})
    assert d.ir.digest() == reference_digest


def test_control_tf_block_gives_the_spec_dicts_ir(custom_digest):
    lead = control.tf(*LEAD)
    assert resetfx.design(controller=_custom(lead), plant=control.tf([1], DEN)).ir.digest() == custom_digest
    assert resetfx.design(controller=_custom(signal.lti(*LEAD)), plant={"num": [1.0], "den": DEN}).ir.digest() \
        == custom_digest


def test_tf_coefficients_of_a_state_space_is_ss2tf_and_a_spec_keeps_the_state_space():
    num, den = tf_coefficients(control.ss(control.tf([1], DEN)), "plant")
    assert np.allclose(np.array(num) / den[0], [0, 0, 1 / DEN[0]], rtol=1e-12)
    assert np.allclose(np.array(den) / den[0], np.array(DEN) / DEN[0], rtol=1e-12)
    spec = resetfx.spec(plant=signal.lti([1], DEN).to_ss())
    assert spec.plant.form == "ss"
    assert spec.plant.ss().poles() == pytest.approx(StateSpace.from_tf([1], DEN).poles(), rel=1e-9)


def test_statespace_from_tf_takes_system_objects():
    ref = StateSpace.from_tf([1], DEN, "plant")
    assert StateSpace.from_tf(control.tf([1], DEN), field_name="plant") == ref
    assert StateSpace.from_tf(np.array([[1.0]]), np.array(DEN)) == ref
    ss = StateSpace.from_object(control.ss([[-1.0]], [[2.0]], [[3.0]], [[0.5]]))
    assert (ss.A, ss.B, ss.C, ss.D) == (((-1.0,),), (2.0,), (3.0,), 0.5)
    with pytest.raises(SpecError, match=r"^blk: a builtins.object is not a linear"):
        StateSpace.from_tf(object(), field_name="blk")


def _one_line(exc) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


def test_discrete_object_at_another_rate_is_refused_in_one_line():
    with pytest.raises(SpecError) as exc:
        resetfx.spec(plant=control.c2d(control.tf([1], DEN), 1e-3))
    assert _one_line(exc).startswith("plant: is a discrete-time system sampled at dt = 0.001 s, not the loop period 5e-05 s")
    with pytest.raises(SpecError, match=r"^controller\.blocks\.lead: is a discrete-time system"):
        resetfx.spec(controller=_custom(control.c2d(control.tf(*LEAD), 1e-4)))
    with pytest.raises(SpecError, match=r"unspecified sampling time"):
        resetfx.spec(plant=signal.dlti([1], [1, -0.5]))


def test_discrete_object_at_the_loop_period_is_inverted_exactly():
    plant_c = control.tf([1], DEN)
    p = resetfx.plant(control.c2d(plant_c, T), period_s=T)          # inverse ZOH
    assert np.allclose(np.array(p.den) / p.den[0], np.array(DEN) / DEN[0], rtol=1e-6)
    lead_c = control.tf(*LEAD)
    spec = resetfx.spec(controller=_custom(control.c2d(lead_c, T, "tustin")))     # inverse Tustin
    blk = spec.controller.blocks[0].ss
    w = np.array([10.0, 100.0, 1000.0]) * 2 * np.pi
    assert np.allclose(blk.freq_response(w), StateSpace.from_tf(*LEAD).freq_response(w), rtol=1e-8)


@pytest.mark.parametrize("bad, field", [
    ("not a system", "plant"),
    (control.frd(control.tf([1], DEN), [1.0, 2.0]), "plant"),
    (control.tf([[[1]], [[1]]], [[[1, 1]], [[1, 2]]]), "plant"),
    (42, "plant"),
])
def test_non_lti_plant_is_refused_naming_the_field(bad, field):
    with pytest.raises(SpecError) as exc:
        resetfx.spec(plant=bad)
    assert _one_line(exc).startswith(f"{field}:")


def test_non_lti_block_is_refused_naming_the_block():
    with pytest.raises((SpecError, SpecTypeError)) as exc:
        resetfx.spec(controller=_custom("lead"))
    assert _one_line(exc).startswith("controller.blocks.lead")
