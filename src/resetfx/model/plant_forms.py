"""The two ways a plant is written (transfer function or state space) and what follows from them.

This module owns the plant's *numbers* before they become a :class:`resetfx.model.plant.PlantSpec`:

* :func:`check_tf_form` and :func:`check_ss_form` validate ``num/den`` or ``A, B, C, D`` (finite,
  proper, order 1 .. :data:`MAX_PLANT_ORDER`, shapes checked before anything is allocated from them)
  and return the hashable tuples the spec stores; every refusal is a
  :class:`resetfx.core.errors.SpecError` naming the field (``plant.num``, ``plant.a``, ...);
* :func:`low_frequency_form`: the plant's low-frequency asymptote ``P(s) ~ K s^-n`` (``n`` poles at
  the origin net of zeros there, ``K`` the leading low-frequency coefficient), from which the
  plant's *reference gain* and *feedback sign* are defined (``docs/plants.md``);
* :func:`feedback_sign`: the sign of controller gain that gives negative feedback;
* :func:`check_delay` and :func:`delay_split`: the input delay, and where it moves the switching
  instant of the plant input within a loop period.

The feedback sign
-----------------
For a stable plant it is the sign of the DC gain; for an integrating plant ``K / s^n`` it is the sign
of ``K`` (a double integrator ``1/(m s^2)`` needs ``Kp`` with the sign of ``1/m``, although its
phase at every frequency is -180 degrees).  Each real pole in the open right half plane flips the
sign once: ``1/(s^2 - a^2)`` has a negative DC gain ``-1/a^2`` but is stabilised by a positive gain
(the controller has to act above the unstable pole, where the factor ``(s - a)`` behaves like
``s``).  This is a rule of thumb, not a proof: an open-loop unstable plant is only accepted when the
linear closed loop is stable (:mod:`resetfx.model.loop_check`).
"""
from __future__ import annotations

import math

import numpy as np

from resetfx.core.errors import SpecError

#: Largest plant order accepted (states of the state space, degree of the denominator).
MAX_PLANT_ORDER = 32
#: Largest input delay of any plant, seconds (the loop bounds it in periods as well:
#: :data:`MAX_DELAY_PERIODS`).
MAX_INPUT_DELAY_S = 1.0
#: Largest input delay in loop periods (the emulator keeps this many past DAC codes).
MAX_DELAY_PERIODS = 100
#: The frequency at which an integrating plant's gain is taken when neither the plant
#: (``gain_ref_hz``) nor the spec (the PI+CgLp's ``wc_hz``) states one: the paper's crossover.
DEFAULT_GAIN_REF_HZ = 100.0
#: Relative size below which a coefficient computed from a state space counts as zero (a pole or a
#: zero at the origin); exact for the transfer-function form, whose zeros are the user's own.
SS_ZERO_TOL = 1e-12


def _floats(values, field_name: str, what: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(field_name, f"must be {what}, got {type(values).__name__} {values!r:.60}", what) from None
    if arr.size > (MAX_PLANT_ORDER + 1) ** 2:
        raise SpecError(field_name, f"has {arr.size} entries", f"{what} of a plant of order <= {MAX_PLANT_ORDER}")
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise SpecError(field_name, "must be non-empty and finite", f"finite {what}")
    return arr


def check_poly(values, field_name: str) -> tuple[float, ...]:
    """Polynomial coefficients (highest power first) as a tuple of finite floats.

    Parameters
    ----------
    values : sequence of float or numpy.ndarray
        The coefficients (at most ``MAX_PLANT_ORDER + 1``).
    field_name : str
        Named in the refusal (``plant.num``).

    Returns
    -------
    tuple of float
    """
    if isinstance(values, (str, bytes)):
        raise SpecError(field_name, f"must be a sequence of numbers, got {values!r:.60}", "polynomial coefficients")
    arr = _floats(values, field_name, "polynomial coefficients")
    if arr.ndim > 1 and sum(d > 1 for d in arr.shape) > 1:
        raise SpecError(field_name, f"is a {arr.shape} array", "one row of polynomial coefficients")
    arr = arr.reshape(-1)
    if arr.size > MAX_PLANT_ORDER + 1:
        raise SpecError(field_name, f"has {arr.size} coefficients", f"at most {MAX_PLANT_ORDER + 1} (order <= {MAX_PLANT_ORDER})")
    return tuple(float(v) for v in arr)


def check_tf_form(num, den) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Validate a transfer function ``num(s)/den(s)`` of a plant.

    Parameters
    ----------
    num, den : sequence of float
        Coefficients, highest power first.

    Returns
    -------
    tuple
        ``(num, den)`` as tuples of float.

    Raises
    ------
    SpecError
        Non-finite, empty, a zero leading denominator coefficient, improper, static, or of order
        above :data:`MAX_PLANT_ORDER`.
    """
    num_t, den_t = check_poly(num, "plant.num"), check_poly(den, "plant.den")
    if all(v == 0.0 for v in den_t):
        raise SpecError("plant", "denominator is zero", "a non-zero polynomial")
    if den_t[0] == 0.0:
        raise SpecError("plant.den", "leading denominator coefficient is zero", "den[0] != 0")
    if len(den_t) == 1:
        raise SpecError("plant.den", "a static gain is not a dynamic plant", "a denominator of degree >= 1")
    if all(v == 0.0 for v in num_t):
        raise SpecError("plant.num", "is zero: the plant has no effect", "a non-zero numerator")
    lead = next(i for i, v in enumerate(num_t) if v != 0.0)
    if len(num_t) - lead > len(den_t):
        raise SpecError("plant", f"improper transfer function (numerator degree {len(num_t) - lead - 1} > "
                        f"denominator degree {len(den_t) - 1})", "proper plants: deg(num) <= deg(den)")
    return num_t, den_t


def check_ss_form(a, b, c, d) -> tuple[tuple[tuple[float, ...], ...], tuple[float, ...], tuple[float, ...], float]:
    """Validate a state space ``x' = A x + B u, y = C x + D u`` of a SISO plant.

    Parameters
    ----------
    a : array_like
        n x n state matrix, 1 <= n <= :data:`MAX_PLANT_ORDER`.
    b, c : array_like
        n numbers each (flat, a column or a row).
    d : float or array_like
        Feedthrough (one number; None counts as 0).

    Returns
    -------
    tuple
        ``(A rows, B, C, D)`` as tuples of float and a float.

    Raises
    ------
    SpecError
        Naming ``plant.a``, ``plant.b``, ``plant.c`` or ``plant.d``.
    """
    A = _floats(a, "plant.a", "a square matrix of numbers")
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise SpecError("plant.a", f"is an array of shape {A.shape}", "a square n x n matrix")
    n = A.shape[0]
    if n > MAX_PLANT_ORDER:
        raise SpecError("plant.a", f"is {n} x {n}", f"order 1 .. {MAX_PLANT_ORDER}")
    out = []
    for name, v in (("plant.b", b), ("plant.c", c)):
        if v is None:
            raise SpecError(name, "is required with plant.a", f"{n} numbers (the order of A)")
        arr = _floats(v, name, f"{n} numbers (the order of A)")
        if sum(s > 1 for s in arr.shape) > 1 or arr.size != n:
            raise SpecError(name, f"has shape {arr.shape}", f"{n} numbers (the order of A), flat, a column or a row")
        out.append(tuple(float(x) for x in arr.reshape(-1)))
    D = _floats(0.0 if d is None else d, "plant.d", "one number")
    if D.size != 1:
        raise SpecError("plant.d", f"has {D.size} entries", "one number (a SISO plant)")
    return tuple(tuple(float(x) for x in row) for row in A), out[0], out[1], float(D.reshape(-1)[0])


def _trailing_zeros(p: np.ndarray) -> int:
    nz = np.flatnonzero(p)
    return int(p.size - 1 - nz[-1]) if nz.size else int(p.size)


def low_frequency_form(num, den) -> tuple[int, float]:
    """The low-frequency asymptote ``P(s) ~ K s^-n`` of ``num(s)/den(s)``.

    Parameters
    ----------
    num, den : sequence of float
        Coefficients, highest power first; exact zeros at the end mean roots at the origin.

    Returns
    -------
    tuple
        ``(n, K)``: ``n`` poles at the origin net of zeros at the origin (0 for a plant with a
        finite, non-zero DC gain; 2 for a free mass) and ``K = lim_{s->0} s^n P(s)``.

    Examples
    --------
    >>> low_frequency_form([1.0], [2.0, 0.0, 0.0])
    (2, 0.5)
    >>> low_frequency_form([3.0], [1.0, 2.0])
    (0, 1.5)
    """
    nu, de = np.asarray(num, dtype=float), np.asarray(den, dtype=float)
    zn, zd = _trailing_zeros(nu), _trailing_zeros(de)
    k = float(nu[nu.size - 1 - zn] / de[de.size - 1 - zd])
    return zd - zn, k


def nonzero_poles(den) -> np.ndarray:
    """The poles away from the origin: the roots of ``den`` with its exact trailing zeros (the poles
    at the origin, counted exactly by :func:`low_frequency_form`) removed first, so that a double
    integrator is never split by rounding into a pole pair at +-1e-8.

    Parameters
    ----------
    den : sequence of float
        Denominator coefficients, highest power first.

    Returns
    -------
    numpy.ndarray
        Complex roots (rad/s).
    """
    de = np.asarray(den, dtype=float)
    zd = _trailing_zeros(de)
    de = np.trim_zeros(de[: de.size - zd], "f")
    return np.roots(de) if de.size > 1 else np.array([], dtype=complex)


def unstable_pole_count(den) -> int:
    """Poles with ``Re > 0`` (relative tolerance 1e-9 of the largest pole, so undamped modes
    ``s^2 + w^2`` and poles at the origin count as marginally stable).

    Parameters
    ----------
    den : sequence of float
        Denominator coefficients, highest power first.

    Returns
    -------
    int
    """
    p = nonzero_poles(den)
    tol = 1e-9 * (1.0 + float(np.max(np.abs(p), initial=0.0)))
    return int(np.sum(p.real > tol))


def is_unstable(den) -> bool:
    """True when :func:`unstable_pole_count` is not zero.

    Parameters
    ----------
    den : sequence of float
        Denominator coefficients, highest power first.

    Returns
    -------
    bool
    """
    return unstable_pole_count(den) > 0


def feedback_sign(num, den, poles=None) -> float:
    """The sign of controller gain that closes a negative-feedback loop around this plant (module
    docstring): the sign of the low-frequency coefficient ``K``, flipped once per real pole with
    ``Re > 0``.

    Parameters
    ----------
    num, den : sequence of float
        The transfer function.
    poles : array_like of complex or None
        Its poles away from the origin (None: :func:`nonzero_poles` of ``den``).

    Returns
    -------
    float
        +1.0 or -1.0.

    Examples
    --------
    >>> feedback_sign([1.0], [1.0, 0.0, -4.0])
    1.0
    """
    _, k = low_frequency_form(num, den)
    s = -1.0 if k < 0 else 1.0
    p = np.asarray(nonzero_poles(den) if poles is None else poles, dtype=complex)
    tol = 1e-9 * (1.0 + float(np.max(np.abs(p), initial=0.0)))
    n_real_rhp = int(np.sum((p.real > tol) & (np.abs(p.imag) <= tol)))
    return s * (-1.0) ** n_real_rhp


def tf_of_ss(ss) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The transfer function of a state-space plant, with coefficients below :data:`SS_ZERO_TOL`
    (relative to the largest of their polynomial) set to exactly zero, so that a pole at the origin
    of A is one (used for the gain and the sign of a state-space plant, never for its stepping).

    Parameters
    ----------
    ss : resetfx.model.statespace.StateSpace
        The plant.

    Returns
    -------
    tuple
        ``(num, den)`` as tuples of float, highest power first.
    """
    num, den = ss.tf()
    out = []
    for p in (np.asarray(num, dtype=float), np.asarray(den, dtype=float)):
        big = float(np.max(np.abs(p), initial=0.0))
        out.append(tuple(0.0 if abs(v) <= SS_ZERO_TOL * big else float(v) for v in p))
    return out[0], out[1]


def check_delay(value, field_name: str = "plant.input_delay_s") -> float:
    """An input delay in seconds: finite, ``0 <= delay <= MAX_INPUT_DELAY_S``.

    Parameters
    ----------
    value : float
        The delay.
    field_name : str
        Named in the refusal.

    Returns
    -------
    float
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SpecError(field_name, f"must be a number, got {value!r:.60}", f"0 .. {MAX_INPUT_DELAY_S:g} s") from None
    if isinstance(value, bool) or not math.isfinite(v) or not (0.0 <= v <= MAX_INPUT_DELAY_S):
        raise SpecError(field_name, f"{value!r:.60} is out of range", f"0 .. {MAX_INPUT_DELAY_S:g} s "
                        f"(and at most {MAX_DELAY_PERIODS} loop periods)")
    return v


def delay_split(period_s: float, split_s: float, delay_s: float) -> tuple[int, float]:
    """Where the plant input switches within a period: ``split_s + delay_s = q T + r``, ``0 <= r < T``.

    Parameters
    ----------
    period_s : float
        The loop period T.
    split_s : float
        The DAC update instant within the period (``0 <= split_s < T``).
    delay_s : float
        The plant's input delay (>= 0).

    Returns
    -------
    tuple
        ``(q, r)``: within period ``k`` the plant input is code ``u[k-q-1]`` on ``[0, r)`` and
        ``u[k-q]`` on ``[r, T)``.  ``delay_s = 0`` gives ``(0, split_s)`` exactly.
    """
    if delay_s == 0.0:
        return 0, split_s
    total = split_s + delay_s
    q = int(math.floor(total / period_s))
    r = total - q * period_s
    if r < 0.0:
        q, r = q - 1, r + period_s
    elif r >= period_s:
        q, r = q + 1, r - period_s
    return q, min(max(r, 0.0), math.nextafter(period_s, 0.0))
