"""DF-based loop quantities: sensitivity, crossover frequency, phase margin, and a summary table.

This module owns *what the DF open loop L_1 says about the closed loop* (paper section on the
DF-based design): the sensitivity S = 1/(1 + L_1) (eq. (7) with L = L_1), the first
crossover of |L_1| = 1, the phase margin there, and :func:`analysis_table`, the small DF/HOSIDF
summary the CLI prints.  L_n itself is :func:`resetfx.analysis.hosidf.open_loop_hosidf`.

Units: user-facing frequencies in Hz (``freq_hz``), angular frequencies in rad/s (``omega_rad_s``),
phases in degrees where the name says ``_deg``.
"""
from __future__ import annotations

import math

import numpy as np

from resetfx.analysis.arguments import _freq_range_hz, _return_like
from resetfx.analysis.hosidf import open_loop_hosidf
from resetfx.core.errors import SpecError, check_positive as _check_positive
from resetfx.model.controller import Controller
from resetfx.model.statespace import StateSpace, hz_to_rad_s

__all__ = [
    "df_sensitivity",
    "crossover_hz",
    "phase_margin_deg",
    "analysis_table",
]


def df_sensitivity(controller: Controller, plant: StateSpace, omega_rad_s):
    """DF-based sensitivity S(j omega) = 1 / (1 + L_1(j omega)) (eq. (7) with L = L_1).

    Parameters
    ----------
    controller : Controller
        Series controller with at most one reset element.
    plant : StateSpace
        Plant G.
    omega_rad_s : float or array_like
        Angular frequencies in rad/s.

    Returns
    -------
    complex or numpy.ndarray
        S, scalar for scalar input.
    """
    l1 = np.atleast_1d(open_loop_hosidf(controller, plant, omega_rad_s, 1))
    return _return_like(1.0 / (1.0 + l1), omega_rad_s)


def crossover_hz(controller: Controller, plant: StateSpace, freq_min_hz: float = 0.01,
                 freq_max_hz: float = 1.0e5, points: int = 2000) -> float:
    """First frequency (Hz) at which the DF open loop |L_1| crosses 1.

    |L_1| is evaluated on a log grid from ``freq_min_hz`` to ``freq_max_hz``; the first bracket in
    which log|L_1| changes sign is refined with Brent's method on log(frequency).

    Parameters
    ----------
    controller : Controller
        Series controller with at most one reset element.
    plant : StateSpace
        Plant G.
    freq_min_hz, freq_max_hz : float
        Search range in Hz, 0 < min < max.
    points : int
        Grid points, >= 2.

    Returns
    -------
    float
        Crossover frequency in Hz.

    Raises
    ------
    SpecError
        For a bad grid, or when |L_1| does not cross 1 inside the grid.
    """
    f_lo, f_hi = _freq_range_hz(freq_min_hz, freq_max_hz)
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 2:
        raise SpecError("points", f"must be an integer >= 2, got {points!r}", ">= 2")

    def log_gain(log_f: float) -> float:
        return float(np.log(abs(open_loop_hosidf(controller, plant, hz_to_rad_s(math.exp(log_f)), 1))))

    log_f = np.linspace(math.log(f_lo), math.log(f_hi), int(points))
    g = np.log(np.abs(open_loop_hosidf(controller, plant, 2.0 * math.pi * np.exp(log_f), 1)))
    for k in range(len(g) - 1):
        if g[k] == 0.0:
            return float(math.exp(log_f[k]))
        if g[k] * g[k + 1] < 0.0:
            from scipy import optimize  # imported here: scipy.optimize costs ~1 s of every command's start-up
            root = optimize.brentq(log_gain, log_f[k], log_f[k + 1], xtol=1e-13, rtol=4 * np.finfo(float).eps)
            return float(math.exp(root))
    raise SpecError("controller", f"the DF open loop |L_1| does not cross 1 between {f_lo:g} Hz and {f_hi:g} Hz",
                    "a loop gain that crosses 1 inside the search range (check Kp)")


def phase_margin_deg(controller: Controller, plant: StateSpace, freq_hz: float | None = None) -> float:
    """DF phase margin in degrees: 180 + arg L_1(j omega_c), wrapped to (-180, 180].

    Parameters
    ----------
    controller : Controller
        Series controller with at most one reset element.
    plant : StateSpace
        Plant G.
    freq_hz : float or None
        Frequency in Hz at which to read the phase; None: :func:`crossover_hz`.

    Returns
    -------
    float
        Phase margin in degrees.
    """
    fc = crossover_hz(controller, plant) if freq_hz is None else _check_positive("freq_hz", freq_hz)
    l1 = open_loop_hosidf(controller, plant, hz_to_rad_s(fc), 1)
    pm = math.degrees(np.angle(l1)) + 180.0
    pm = (pm + 180.0) % 360.0 - 180.0
    return 180.0 if pm == -180.0 else float(pm)


# ---------------------------------------------------------------------------------------------
# Summary for the CLI and plots
# ---------------------------------------------------------------------------------------------

def _controller_kp(controller: Controller) -> float | None:
    for b in controller.blocks:
        params = dict(b.params)
        if "kp" in params:
            return float(params["kp"])
    return None


def analysis_table(controller: Controller, plant: StateSpace, freq_min_hz: float = 0.1,
                   freq_max_hz: float = 1000.0, points: int = 400) -> dict:
    """Small DF/HOSIDF summary of a loop, for the CLI.

    Parameters
    ----------
    controller : Controller
        Series controller with at most one reset element.
    plant : StateSpace
        Plant G.
    freq_min_hz, freq_max_hz : float
        Range in Hz of the log grid for the sensitivity peak and max |L_3|.
    points : int
        Grid points.

    Returns
    -------
    dict
        ``sequence``, ``kp`` (None if no block carries one), ``gamma``, ``shaping`` (bool),
        ``crossover_hz``, ``phase_margin_deg``, ``peak_df_sensitivity`` (max |1/(1+L_1)|),
        ``max_abs_l3`` and ``max_abs_l3_freq_hz`` (max |L_3| on the log grid
        ``freq_min_hz..freq_max_hz``), and ``l3_over_l1_at_crossover``.
    """
    f_lo, f_hi = _freq_range_hz(freq_min_hz, freq_max_hz)
    freq_hz = np.logspace(math.log10(f_lo), math.log10(f_hi), int(points))
    w = 2.0 * math.pi * freq_hz
    fc = crossover_hz(controller, plant)
    wc = hz_to_rad_s(fc)
    l3 = np.abs(open_loop_hosidf(controller, plant, w, 3))
    k = int(np.argmax(l3))
    resets = controller.reset_elements
    return {
        "sequence": controller.sequence_name,
        "kp": _controller_kp(controller),
        "gamma": resets[0].gamma if resets else None,
        "shaping": bool(resets and resets[0].shaping is not None),
        "crossover_hz": fc,
        "phase_margin_deg": phase_margin_deg(controller, plant, fc),
        "peak_df_sensitivity": float(np.max(np.abs(df_sensitivity(controller, plant, w)))),
        "max_abs_l3": float(l3[k]),
        "max_abs_l3_freq_hz": float(freq_hz[k]),
        "l3_over_l1_at_crossover": float(abs(open_loop_hosidf(controller, plant, wc, 3))
                                         / abs(open_loop_hosidf(controller, plant, wc, 1))),
    }
