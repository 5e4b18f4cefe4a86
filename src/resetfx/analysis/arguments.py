"""Argument checks shared by the analysis modules (private to :mod:`resetfx.analysis`).

This module owns how the analysis functions accept their inputs: angular frequencies in rad/s
(positive and finite, a number or an array), harmonic orders, reset elements, the paper's design,
a frequency range in Hz, and the scalar-in/scalar-out convention of the results.  Every refusal
is a :class:`resetfx.core.errors.SpecError` naming the argument.  The names are private: other
packages call the public functions of :mod:`resetfx.analysis.hosidf`, ``margins``, ``tuning`` and
``reference``, which do these checks themselves.
"""
from __future__ import annotations

import numpy as np

from resetfx.core.errors import SpecError, check_positive
from resetfx.model.blocks import ResetElement
from resetfx.model.paper import PiCgLpDesign


def _omega_array(omega_rad_s, field_name: str = "omega_rad_s") -> np.ndarray:
    try:
        w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
    except (TypeError, ValueError):
        raise SpecError(field_name, f"must be a number or an array of numbers, got {omega_rad_s!r}",
                        "positive finite angular frequencies in rad/s") from None
    if w.ndim != 1:
        w = w.reshape(-1)
    if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0.0):
        raise SpecError(field_name, f"must be positive and finite, got {omega_rad_s!r}",
                        "positive finite angular frequencies in rad/s")
    return w


def _omega_scalar(omega_rad_s, field_name: str = "omega_rad_s") -> float:
    w = _omega_array(omega_rad_s, field_name)
    if w.size != 1:
        raise SpecError(field_name, f"must be a single frequency, got {w.size} values", "one positive number")
    return float(w[0])


def _check_order(n, field_name: str = "n") -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or int(n) < 1:
        raise SpecError(field_name, f"harmonic order must be an integer >= 1, got {n!r}", "1, 2, 3, ...")
    return int(n)


def _check_reset(reset, field_name: str = "reset") -> ResetElement:
    if not isinstance(reset, ResetElement):
        raise SpecError(field_name, f"expected a ResetElement, got {type(reset).__name__}",
                        "a resetfx.model.blocks.ResetElement")
    if reset.ss.order == 0:
        raise SpecError(f"{reset.name}.ss", "a reset element needs at least one state", "order >= 1")
    return reset


def _check_design(design) -> PiCgLpDesign:
    if not isinstance(design, PiCgLpDesign):
        raise SpecError("design", f"expected a PiCgLpDesign, got {type(design).__name__}", "a PiCgLpDesign")
    return design


def _freq_range_hz(freq_min_hz, freq_max_hz) -> tuple[float, float]:
    """(low, high) of a frequency range in Hz: both positive, high above low."""
    f_lo = check_positive("freq_min_hz", freq_min_hz)
    f_hi = check_positive("freq_max_hz", freq_max_hz)
    if f_hi <= f_lo:
        raise SpecError("freq_max_hz", f"must exceed freq_min_hz = {f_lo:g}, got {f_hi:g}", "> freq_min_hz")
    return f_lo, f_hi


def _return_like(values: np.ndarray, omega_rad_s):
    """Scalar in, scalar out; array in, array out."""
    return complex(values[0]) if np.ndim(omega_rad_s) == 0 else values
