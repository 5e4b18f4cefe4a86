"""The unknowns a calibration may fit: physical parameters the identified plant and the noise model leave out.

Owns :class:`Unknown` and :data:`UNKNOWNS` (each one's nominal value, the widest range a user may
give it, its unit, whether it is fitted on its logarithm, and what it means) and the rule of at most
:data:`MAX_FITTED` fitted at once.  What each does to the emulated loop is
:class:`resetfx.experiments.calibrate_model.ModelPoint`; which are plausible for the paper's
compactRIO stage, and why, is docs/reproduce.md.
"""
from __future__ import annotations

from dataclasses import dataclass

from resetfx.core.errors import SpecError

@dataclass(frozen=True)
class Unknown:
    """One parameter a calibration may fit.

    ``limits`` is the widest range a user may give (a range must also contain ``nominal``);
    ``log`` says the fit works on its logarithm (a scale factor: 0.5 and 2 are equally far from 1).
    """

    name: str
    nominal: float
    limits: tuple[float, float]
    unit: str
    log: bool
    meaning: str


#: The unknowns, by name (docs/commands/calibrate.md and docs/reproduce.md say which are plausible
#: for the paper's compactRIO stage and why).
UNKNOWNS = {u.name: u for u in (
    Unknown("plant_gain", 1.0, (0.05, 20.0), "x", True,
            "factor on the plant's gain (amplifier gain, motor force constant, identification error)"),
    Unknown("actuator_tau_ms", 0.0, (0.0, 20.0), "ms", False,
            "time constant of an extra first-order actuator lag 1/(tau s + 1) (current-amplifier or coil bandwidth)"),
    Unknown("stiffness_scale", 1.0, (0.05, 20.0), "x", True,
            "factor on the plant's stiffness (the s^0 term of its denominator): moves the stage's resonance by "
            "its square root and its static gain by its inverse (flexure or guide stiffness, an identification error)"),
    Unknown("loop_delay_samples", 0.0, (0.0, 20.0), "samples", False,
            "pure delay at the plant input in loop periods (I/O conversion, DAC update, computation)"),
    Unknown("noise_scale", 1.0, (0.01, 100.0), "x", True,
            "factor on every measurement-noise amplitude of MEASURED (the 100 nm of the paper)"),
    Unknown("disturbance_scale", 1.0, (0.0, 100.0), "x", False,
            "factor on the disturbance level (the 10 % open-loop floor vibration)"),
)}
#: At most this many unknowns are fitted at once (the issue: "at most three fitted parameters").
MAX_FITTED = 3


def check_unknown(name, where: str) -> Unknown:
    """The :class:`Unknown` called ``name``, or a :class:`SpecError` at ``where`` naming the choices."""
    if not isinstance(name, str) or name not in UNKNOWNS:
        raise SpecError(where, f"unknown parameter {str(name)[:60]!r}", ", ".join(UNKNOWNS))
    return UNKNOWNS[name]
