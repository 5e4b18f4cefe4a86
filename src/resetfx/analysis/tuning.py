"""Design rules of PI+CgLp: Kp for a DF crossover, the shaping-filter knob a, the CgLp factor alpha.

This module owns *how the paper's design parameters are chosen*: the proportional gain that puts
the DF crossover |L_1(j omega_c)| = 1 at the design bandwidth, the shaping-filter spread ``a`` of
eq. ``aaa``, and the CgLp correction factor alpha = omega_d / omega_r of a FORE with reset value
gamma.  Values that become firmware coefficients are snapped (:func:`resetfx.model.exact.snap`) so
that they are the same on every CPU.

Units: frequencies in Hz (``*_hz``), angular frequencies in rad/s.
"""
from __future__ import annotations

import math

from resetfx.analysis.arguments import _check_design
from resetfx.analysis.hosidf import open_loop_hosidf
from resetfx.core.errors import SpecError, check_positive as _check_positive
from resetfx.model import exact
from resetfx.model.paper import PiCgLpDesign
from resetfx.model.statespace import StateSpace, hz_to_rad_s

__all__ = [
    "kp_for_crossover",
    "shaping_a_for",
    "cglp_alpha",
]


def kp_for_crossover(design: PiCgLpDesign, plant: StateSpace, sequence=1, shaping: bool = False) -> float:
    """Proportional gain Kp that puts the DF crossover |L_1(j omega_c)| = 1 at ``design.wc_hz``.

    L_1 is linear in Kp (Kp only scales the PI block), so Kp = design.kp / |L_1(j omega_c)|.
    The DF is the same for the four orderings of TABLE ``T1``, but not for a sequence without the
    reset element (``["lead", "lag"]``, a linear controller) or with only some parts: ``sequence``
    must be the one that is built.

    Parameters
    ----------
    design : PiCgLpDesign
        The design; ``design.kp`` is the starting gain, ``design.wc_hz`` the target in Hz.
    plant : StateSpace
        Plant G.
    sequence : int, str or sequence of str
        The ordering that is built (:func:`resetfx.model.controller.parse_sequence`).
    shaping : bool
        With the design's shaping filter.

    Returns
    -------
    float
        Kp (the sign of ``design.kp``), snapped to 7 significant digits.
    """
    design = _check_design(design)
    wc = hz_to_rad_s(_check_positive("design.wc_hz", design.wc_hz))
    l1 = open_loop_hosidf(design.controller(sequence, shaping=shaping), plant, wc, 1)
    if l1 == 0:
        raise SpecError("plant", "the DF open loop is zero at the crossover frequency", "a non-zero loop gain")
    # snapped to 7 significant digits: the DF goes through LAPACK, whose last bits depend on the
    # CPU, and Kp reaches every coefficient of the firmware (resetfx.model.exact)
    return exact.snap(float(design.kp / abs(l1)))


def shaping_a_for(wc_hz: float, wf_hz: float) -> float:
    """Shaping-filter knob a solving eq. ``aaa``: atan(a) - atan(1/a) = atan(wc/wf).

    For a > 0, atan(a) - atan(1/a) = 2 atan(a) - pi/2, hence a = tan(pi/4 + atan(wc/wf)/2): the
    lead (1 + s a/wc)/(1 + s/(wc a)) then cancels the LPF phase -atan(wc/wf) at wc.
    wf = 2 wc gives the golden ratio 1.618.

    Parameters
    ----------
    wc_hz : float
        Bandwidth in Hz, > 0.
    wf_hz : float
        Shaping low-pass corner in Hz, > 0.

    Returns
    -------
    float
        a > 1, snapped to 7 significant digits.
    """
    wc = _check_positive("wc_hz", wc_hz)
    wf = _check_positive("wf_hz", wf_hz)
    phi_c = -math.atan(wc / wf)          # phase of the LPF at the bandwidth
    return exact.snap(math.tan(math.pi / 4.0 - phi_c / 2.0))   # libm's tan/atan vary by CPU in the last bit


def cglp_alpha(gamma: float) -> float:
    """CgLp correction factor alpha = omega_d / omega_r for a FORE with reset value gamma.

    Not given by a formula in the paper (it cites Saikumar et al. 2019 and uses 1.62 for
    gamma = 0).  Derived here from the high-frequency DF asymptote of the FORE: for omega >> wr,
    Theta_rho -> 4 (1 - gamma) / (pi (1 + gamma)), so |N_DF| -> alpha wr / omega with
    alpha = |1 + j 4 (1 - gamma) / (pi (1 + gamma))|.  Placing the lead zero at wd = alpha wr
    makes the DF gain of lead x FORE flat.  gamma = 0 gives sqrt(1 + 16/pi^2) = 1.619.

    Parameters
    ----------
    gamma : float
        Reset value, -1 < gamma <= 1.

    Returns
    -------
    float
        alpha >= 1.
    """
    try:
        g = float(gamma)
    except (TypeError, ValueError):
        raise SpecError("gamma", f"must be a number, got {gamma!r}", "-1 < gamma <= 1") from None
    if not math.isfinite(g) or g <= -1.0 or g > 1.0:
        raise SpecError("gamma", f"alpha is undefined for gamma = {gamma!r}", "-1 < gamma <= 1")
    return math.hypot(1.0, 4.0 * (1.0 - g) / (math.pi * (1.0 + g)))
