"""Design rules of second-order filter sections: the notch's dampings from its depth and width.

This module owns *how a notch is specified*: the notch

    N(s) = (s^2 + 2 zeta_z w s + w^2) / (s^2 + 2 zeta_p w s + w^2),   w = 2 pi freq_hz,

has unity gain at DC and at high frequency and |N(j w)| = zeta_z / zeta_p at the notch, so a depth of
``depth_db`` (attenuation at ``freq_hz``, > 0 dB) is zeta_z = zeta_p 10^(-depth_db/20).  Its -3 dB
band (where |N|^2 = 1/2) is [w1, w2] with w1 w2 = w^2 and

    w2 - w1 = 2 w sqrt(zeta_p^2 - 2 zeta_z^2),

(from |w^2 - omega^2| = 2 w omega sqrt(zeta_p^2 - 2 zeta_z^2)), so a width of ``width_hz`` gives
zeta_p = sqrt((width_hz / (2 freq_hz))^2 + 2 zeta_z^2); for zeta_z = 0 this is the textbook
width_hz = 2 zeta_p freq_hz.  The block itself is :func:`resetfx.model.blocks.notch`.

Derived dampings are snapped (:func:`resetfx.model.exact.snap`): they reach firmware coefficients, and
``10 ** x`` is libm's, whose last bit may vary by CPU.
"""
from __future__ import annotations

import math

from resetfx.core.errors import SpecError, check_positive
from resetfx.model import exact

__all__ = ["MAX_DAMPING", "notch_dampings", "check_damping"]

#: Largest damping ratio of a second-order section (notch poles, ``lowpass2``).  At 2 the poles are
#: real, 0.27 w and 3.73 w; a wider section is better written as two first-order ones.
MAX_DAMPING = 2.0
#: Depth of a notch whose -3 dB width is defined: |N(j w)|^2 < 1/2, i.e. deeper than 3.0103 dB.
MIN_DEPTH_FOR_WIDTH_DB = 20.0 * math.log10(math.sqrt(2.0))


def _finite(field_name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise SpecError(field_name, f"must be a number, got {value!r}", "a finite number") from None
    if not math.isfinite(v):
        raise SpecError(field_name, f"must be finite, got {value!r}", "a finite number")
    return v


def check_damping(field_name: str, value, *, zero_ok: bool = False) -> float:
    """A damping ratio in (0, :data:`MAX_DAMPING`] (``[0, ...]`` with ``zero_ok``).

    Parameters
    ----------
    field_name : str
        Field named in errors.
    value : float
        The damping ratio.
    zero_ok : bool
        Accept 0 (undamped zeros: an infinitely deep notch).

    Returns
    -------
    float
        The damping ratio.
    """
    v = _finite(field_name, value)
    lo_ok = v >= 0.0 if zero_ok else v > 0.0
    if not lo_ok or v > MAX_DAMPING:
        raise SpecError(field_name, f"damping {value!r} is out of range",
                        f"{'0 <=' if zero_ok else '0 <'} zeta <= {MAX_DAMPING:g}")
    return v


def _one_of(name: str, a: tuple[str, object], b: tuple[str, object]) -> str:
    (ka, va), (kb, vb) = a, b
    if va is None and vb is None:
        raise SpecError(f"{name}.{ka}", f"a notch needs {ka} or {kb}", f"{ka} or {kb}")
    if va is not None and vb is not None:
        raise SpecError(f"{name}.{kb}", f"give {ka} or {kb}, not both", f"{ka} or {kb}")
    return ka if va is not None else kb


def notch_dampings(freq_hz: float, *, depth_db: float | None = None, zero_damping: float | None = None,
                   width_hz: float | None = None, pole_damping: float | None = None,
                   name: str = "notch") -> tuple[float, float]:
    """The dampings (zeta_z, zeta_p) of a notch at ``freq_hz`` (formulas in the module docstring).

    Parameters
    ----------
    freq_hz : float
        Notch frequency in Hz, > 0.
    depth_db : float or None
        Attenuation at ``freq_hz`` in dB, > 0 (exactly one of ``depth_db`` and ``zero_damping``).
    zero_damping : float or None
        zeta_z, 0 <= zeta_z < zeta_p (0: infinitely deep).
    width_hz : float or None
        Width of the -3 dB band in Hz, > 0 (exactly one of ``width_hz`` and ``pole_damping``); with
        ``depth_db`` the notch must be deeper than 3.01 dB.
    pole_damping : float or None
        zeta_p, zeta_z < zeta_p <= :data:`MAX_DAMPING`.
    name : str
        Block name (the prefix of error fields).

    Returns
    -------
    tuple of float
        (zeta_z, zeta_p); the derived one(s) snapped to 7 significant digits.

    Raises
    ------
    SpecError
        Neither or both of a pair given, a value out of range, or dampings with zeta_z >= zeta_p or
        zeta_p > :data:`MAX_DAMPING`; the field named is the one given.
    """
    f = check_positive(f"{name}.freq_hz", freq_hz)
    by_depth = _one_of(name, ("depth_db", depth_db), ("zero_damping", zero_damping)) == "depth_db"
    by_width = _one_of(name, ("width_hz", width_hz), ("pole_damping", pole_damping)) == "width_hz"
    ratio = 0.0
    if by_depth:
        depth = _finite(f"{name}.depth_db", depth_db)
        if depth <= 0.0 or depth > 300.0:
            raise SpecError(f"{name}.depth_db", f"depth {depth_db!r} dB is out of range",
                            "0 < depth_db <= 300 (attenuation at freq_hz)")
        ratio = 10.0 ** (-depth / 20.0)       # |N(j w)| = zeta_z / zeta_p
        if by_width and depth <= MIN_DEPTH_FOR_WIDTH_DB:
            raise SpecError(f"{name}.depth_db", f"a notch of {depth:g} dB has no -3 dB band, so width_hz is undefined",
                            f"depth_db > {MIN_DEPTH_FOR_WIDTH_DB:.4f} with width_hz, or pole_damping")
    else:
        zeta_z = check_damping(f"{name}.zero_damping", zero_damping, zero_ok=True)
    if by_width:
        half = check_positive(f"{name}.width_hz", width_hz) / (2.0 * f)
        if by_depth:
            zeta_p = exact.snap(half / math.sqrt(1.0 - 2.0 * ratio * ratio))
            zeta_z = exact.snap(ratio * zeta_p)
        else:
            zeta_p = exact.snap(math.sqrt(half * half + 2.0 * zeta_z * zeta_z))
        if not zeta_p <= MAX_DAMPING:
            raise SpecError(f"{name}.width_hz", f"a -3 dB band of {width_hz!r} Hz at {f:g} Hz needs pole damping "
                            f"{zeta_p:.4g}", f"a width giving pole damping <= {MAX_DAMPING:g} "
                            f"(width_hz < about {2.0 * MAX_DAMPING * f:g} Hz)")
    else:
        zeta_p = check_damping(f"{name}.pole_damping", pole_damping)
        if by_depth:
            zeta_z = exact.snap(ratio * zeta_p)
    if not zeta_z < zeta_p:
        raise SpecError(f"{name}.zero_damping", f"zero damping {zeta_z:g} must be below the pole damping {zeta_p:g} "
                        "(else it is not a notch)", f"0 <= zero_damping < {zeta_p:g}")
    return zeta_z, zeta_p
