"""The spec's ``[plant]`` table: state space, integrating and unstable plants, the input delay, ``.mat`` files.

* a PI+CgLp (Kp auto at 100 Hz) on a 1 kg free mass in volts -> metres: the fixed-point closed loop
  settles after a step;
* ``1/(s^2 - a^2)``: accepted with the PI+CgLp at 100 Hz (DF loop stable) and with a stabilising
  linear lead, refused with a gain too low to stabilise it (one line naming ``plant``);
* ``.mat`` files written by ``scipy.io.savemat`` in both forms, relative to the spec file's folder,
  and each refusal.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import io as sio

from resetfx.core.errors import SpecError
from resetfx.emulation.batch import simulate
from resetfx.emulation.config import Scenario
from resetfx.flow.loop_setup import loop_config_from_spec
from resetfx.flow.pipeline import design_from_spec
from resetfx.flow.spec import load_spec, parse_spec

MASS = {"num": [1.0], "den": [1.0, 0.0, 0.0], "input_unit": "V", "output_unit": "m"}
UNSTABLE = {"num": [1.0], "den": [1.0, 0.0, -100.0], "input_unit": "V", "output_unit": "m"}


def test_free_mass_picglp_closed_loop_settles():
    spec = parse_spec({"plant": MASS})
    assert spec.plant.integrators == 2 and spec.plant.gain_ref_hz == spec.design.wc_hz == 100.0
    # Kp auto: |L_1(j 2 pi 100)| = 1 with the sign of 1/m (positive)
    assert spec.design.kp > 0
    design = design_from_spec(spec)
    cfg = loop_config_from_spec(spec)
    sc = Scenario(reference="step", amplitude_m=20e-6, duration_s=0.4, t_ss_s=0.3, step_time_s=0.01)
    res = simulate(design.ir, cfg, sc, record=True)
    s = res.summary
    assert s["diverged"] == 0
    assert s["max_abs_e_counts"] <= 3, s                    # settled to within a few 100 nm counts of 20 um
    e = res.trace.error_counts
    assert np.max(np.abs(e[: int(0.05 * cfg.rate_hz)])) > 100      # the step did happen


def test_state_space_spec_keys_and_gain_reference():
    spec = parse_spec({"plant": {"A": [[0.0, 1.0], [0.0, -2.0]], "B": [[0.0], [1.0]], "C": [1.0, 0.0], "D": 0.0,
                                 "input_unit": "V", "output_unit": "m", "gain_ref_hz": 20.0}})
    assert spec.plant.form == "ss" and spec.plant.integrators == 1 and spec.plant.gain_ref_hz == 20.0
    w = 2 * math.pi * 20.0
    assert abs(spec.plant.reference_gain()) == pytest.approx(1 / abs(1j * w * (1j * w + 2)), rel=1e-9)
    d_matlab = parse_spec({"plant": {"A": [[-1.0]], "B": [1.0], "C": [1.0], "D": [[0.5]]}})
    assert d_matlab.plant.d == 0.5
    with pytest.raises(SpecError, match=r"^plant\.D: has 2 entries"):
        parse_spec({"plant": {"A": [[-1.0]], "B": [1.0], "C": [1.0], "D": [0.5, 1.0]}})


def test_unstable_plant_accepted_with_stabilising_controllers():
    spec = parse_spec({"plant": UNSTABLE})
    assert spec.plant.unstable() and spec.design.kp > 0       # DC gain < 0, one real RHP pole: Kp > 0
    lead = {"type": "custom", "sequence": ["ld", "k"],
            "blocks": {"ld": {"kind": "lead", "wd_hz": 2.0, "wt_hz": 60.0}, "k": {"kind": "gain", "k": 3000.0}}}
    parse_spec({"plant": {**UNSTABLE, "output_unit": "counts", "input_unit": "dac_code"}, "controller": lead})


def test_unstable_plant_accepted_design_settles_in_the_fixed_point_loop():
    """The DF check is an approximation: the accepted PI+CgLp on 1/(s^2 - 100) also settles in the
    cycle-accurate fixed-point loop (a small step, the DAC far from saturation)."""
    spec = parse_spec({"plant": UNSTABLE})
    design = design_from_spec(spec)           # checked again at the IR's latency
    cfg = loop_config_from_spec(spec)
    sc = Scenario(reference="step", amplitude_m=5e-6, duration_s=0.4, t_ss_s=0.3, step_time_s=0.01)
    s = simulate(design.ir, cfg, sc).summary
    assert s["diverged"] == 0 and s["max_abs_e_counts"] <= 3 and s["dac_saturated"] == 0, s


def test_unstable_plant_refused_with_destabilising_controllers():
    weak = {"type": "custom", "sequence": ["ld", "k"],
            "blocks": {"ld": {"kind": "lead", "wd_hz": 2.0, "wt_hz": 60.0}, "k": {"kind": "gain", "k": 5.0}}}
    with pytest.raises(SpecError, match=r"^plant: the plant is open-loop unstable \(1 pole\(s\) with Re > 0\) and the "
                       r"linear closed loop .* unstable too"):
        parse_spec({"plant": {**UNSTABLE, "output_unit": "counts", "input_unit": "dac_code"}, "controller": weak})
    # the PI+CgLp with its crossover far below the unstable pole (1.6 Hz): the DF loop is unstable
    with pytest.raises(SpecError, match=r"^plant: .* DF closed loop with this controller is unstable too"):
        parse_spec({"plant": UNSTABLE, "controller": {"wc_hz": 0.2, "wd_hz": 0.05, "wt_hz": 1.0, "wi_hz": 0.01,
                                                       "wr_hz": 0.1, "wf_hz": 5.0}})


def test_input_delay_spec_key_and_bound():
    spec = parse_spec({"plant": {"input_delay_s": 65e-6}})
    assert spec.plant.input_delay_s == 65e-6
    assert loop_config_from_spec(spec).plant.input_delay_s == 65e-6
    with pytest.raises(SpecError, match=r"^plant\.input_delay_s: .* more than 100 loop periods"):
        parse_spec({"plant": {"input_delay_s": 0.006}})
    with pytest.raises(SpecError, match=r"^plant\.input_delay_s"):
        parse_spec({"plant": {"input_delay_s": -1.0}})


# ---------------------------------------------------------------------------------------------
# .mat files
# ---------------------------------------------------------------------------------------------

def write_spec(tmp_path, mat_name="plant.mat", extra=""):
    sub = tmp_path / "specs"
    sub.mkdir(exist_ok=True)
    p = sub / "spec.toml"
    p.write_text(f'[plant]\nmat = "{mat_name}"\ninput_unit = "V"\noutput_unit = "m"\n{extra}', encoding="utf-8")
    return p


def test_mat_file_transfer_function_and_state_space(tmp_path):
    spec_path = write_spec(tmp_path)
    sio.savemat(spec_path.parent / "plant.mat", {"num": np.array([[1.0]]), "den": np.array([[1.0, 0.0, 0.0]])})
    spec = load_spec(spec_path)
    assert spec.plant.form == "tf" and spec.plant.den == (1.0, 0.0, 0.0)
    sio.savemat(spec_path.parent / "plant.mat", {"A": np.array([[0.0, 1.0], [0.0, 0.0]]), "B": np.array([[0.0], [1.0]]),
                                                 "C": np.array([[1.0, 0.0]]), "D": np.array([[0.0]])})
    spec2 = load_spec(spec_path)
    assert spec2.plant.form == "ss" and spec2.plant.integrators == 2
    w = 2 * math.pi * np.array([10.0, 300.0])
    np.testing.assert_allclose(spec2.plant.freq_response(w), spec.plant.freq_response(w), rtol=1e-12)
    assert spec2.design.kp == pytest.approx(spec.design.kp, rel=1e-9)


@pytest.mark.parametrize("variables, message", [
    ({"num": np.array([[1.0]])}, r"has num but not den"),
    ({"x": np.array([[1.0]])}, r"holds neither num/den nor A, B, C \(variables: x\)"),
    ({"num": np.array([[1.0]]), "den": np.array([[1.0, 1.0]]), "A": np.array([[1.0]])}, r"holds both num, den and A"),
    ({"num": np.array([[1.0 + 1j]]), "den": np.array([[1.0, 1.0]])}, r"variable num .* is complex"),
    ({"num": np.array([[np.inf]]), "den": np.array([[1.0, 1.0]])}, r"variable num .* non-finite"),
    ({"num": np.ones((1, 40)), "den": np.array([[1.0, 1.0]])}, r"variable num .* has shape \(1, 40\)"),
    ({"num": np.ones((2, 2)), "den": np.array([[1.0, 1.0]])}, r"row vectors"),
    ({"num": np.array([[1.0, 0.0, 0.0]]), "den": np.array([[1.0, 1.0]])}, r"refused: improper transfer function"),
    ({"A": np.array([[1.0, 2.0]]), "B": np.array([[1.0]]), "C": np.array([[1.0]])}, r"refused: a is an array of shape"),
    ({"num": "abc", "den": np.array([[1.0, 1.0]])}, r"variable num .* is of class char"),
])
def test_mat_file_refusals(tmp_path, variables, message):
    spec_path = write_spec(tmp_path)
    sio.savemat(spec_path.parent / "plant.mat", variables)
    with pytest.raises(SpecError, match=r"^plant\.mat: .*" + message):
        load_spec(spec_path)


def test_mat_file_path_size_and_form_refusals(tmp_path):
    with pytest.raises(SpecError, match=r"^plant\.mat: file 'nope\.mat' not found"):
        load_spec(write_spec(tmp_path, "nope.mat"))
    (tmp_path / "specs" / "bad.mat").write_bytes(b"this is not a mat file at all" * 10)
    with pytest.raises(SpecError, match=r"^plant\.mat: 'bad\.mat' is not a readable \.mat file"):
        load_spec(write_spec(tmp_path, "bad.mat"))
    big = tmp_path / "specs" / "big.mat"
    with open(big, "wb") as fh:
        fh.truncate((16 << 20) + 1)
    with pytest.raises(SpecError, match=r"^plant\.mat: 'big\.mat' is 16777217 bytes"):
        load_spec(write_spec(tmp_path, "big.mat"))
    (tmp_path / "specs" / "dir.mat").mkdir()
    with pytest.raises(SpecError, match=r"^plant\.mat: 'dir\.mat' is not a regular file"):
        load_spec(write_spec(tmp_path, "dir.mat"))
    with pytest.raises(SpecError, match=r"^plant\.mat: the plant is given twice"):
        load_spec(write_spec(tmp_path, "x.mat", "num = [1.0]\n"))
    with pytest.raises(SpecError, match=r"^plant\.mat: expected a file name"):
        parse_spec({"plant": {"mat": 3}})
