"""The experiments run the firmware ``generate`` writes: the setup of the embedded default spec has, in
sequence 2 and in sequence 4 with the shaping filter, the IRs committed in ``generated/`` (their
manifests' digests, written by ``generate --paper-set``), which the spec's base word lengths do not
give (the check can fail); a calibration's copy of the setup with another plant runs the same IRs;
and the setup's description names the digests that ran."""
import json
from dataclasses import replace
from pathlib import Path

import pytest

from resetfx.core.errors import SpecError
from resetfx.experiments.calibrate_model import ModelPoint
from resetfx.experiments.firmware import Firmware, spec_in_sequence
from resetfx.experiments.paper import setup_from_spec
from resetfx.flow.spec import default_spec, parse_spec

GENERATED = Path(__file__).resolve().parents[2] / "generated"


def _committed(folder: str) -> str:
    return json.loads((GENERATED / folder / "manifest.json").read_text())["ir_digest"]


@pytest.fixture(scope="module")
def setup():
    return setup_from_spec(default_spec())


@pytest.mark.parametrize("seq, shaping, folder", [(2, False, "picglp_seq2"), (4, True, "picglp_seq4_shaping")])
def test_the_setup_runs_the_committed_firmware(setup, seq, shaping, folder):
    assert setup.ir(seq, shaping).digest() == _committed(folder)
    # the broken variant: the same design rebuilt with the spec's base word lengths is other firmware
    assert replace(setup, firmware=None).ir(seq, shaping).digest() != _committed(folder)


def test_a_calibrated_copy_runs_the_same_controllers_and_says_which(setup):
    ir = setup.ir(2)
    varied = ModelPoint.of({"plant_gain": 0.7, "actuator_tau_ms": 0.3}).setup(setup)
    assert varied.cfg != setup.cfg and varied.ir(2) is ir
    d = varied.describe([(2, False)])
    assert d["ir_digests"] == {"2": _committed("picglp_seq2")} and d["ir_policies"]["2"].startswith("s30x30c30")


def test_spec_in_sequence_keeps_the_design_and_refuses_what_is_not_a_paper_sequence():
    spec = default_spec()
    s3 = spec_in_sequence(spec, 3, True)
    assert s3.sequence == ("reset", "lead", "lag") and s3.shaping and s3.design == spec.design
    with pytest.raises(SpecError):
        spec_in_sequence(spec, 5, False)
    custom = parse_spec({"controller": {"type": "custom", "sequence": ["g"], "blocks": {"g": {"kind": "gain", "k": 2.0}}}})
    with pytest.raises(SpecError):
        Firmware(custom)
