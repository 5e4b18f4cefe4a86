"""SISO state space: the one numerical form of every block, plant and discretised system.

This module owns *how a linear SISO system is stored and evaluated*: :class:`StateSpace`, the
continuous-time system x' = A x + B u, y = C x + D u (no time base: continuous systems are in
rad/s throughout, ``omega_rad_s``), its transfer-function view, series connection and frequency
response; :func:`checked_siso`, the checks on matrices a user writes; the tuple <-> array conversions and the resolvent evaluation C (pI - A)^{-1} B + D that
the discrete counterpart (:class:`resetfx.model.discretise.DiscreteSS`, which carries its sample
time ``dt``) shares; and :func:`hz_to_rad_s`, the one conversion from the Hz that users write (as
in the paper's tables) to the rad/s used inside the models.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from resetfx.core.errors import SpecError
from resetfx.model.canonical import ss2tf, tf2ss
from resetfx.model.lti_objects import as_array, is_lti, ss_matrices, tf_coefficients

TWO_PI = 2.0 * math.pi

Matrices = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
Tuples = tuple[tuple[tuple[float, ...], ...], tuple[float, ...], tuple[float, ...], float]


def hz_to_rad_s(freq_hz: float) -> float:
    """Angular frequency in rad/s of a frequency in Hz (omega = 2 pi f).

    Parameters
    ----------
    freq_hz : float
        Frequency in Hz.

    Returns
    -------
    float
        omega in rad/s.
    """
    return TWO_PI * float(freq_hz)


def siso_arrays(A, B, C, D) -> Matrices:
    """The stored (tuple) form of a SISO system as numpy matrices.

    Parameters
    ----------
    A, B, C : nested sequences of float
        n x n, n and n numbers (n may be 0).
    D : float
        Feedthrough.

    Returns
    -------
    tuple of numpy.ndarray
        A (n, n), B (n, 1), C (1, n), D (1, 1), float64.
    """
    n = len(B)
    return (np.array(A, dtype=float).reshape(n, n), np.array(B, dtype=float).reshape(n, 1),
            np.array(C, dtype=float).reshape(1, n), np.array([[D]], dtype=float))


def siso_tuples(A, B, C, D) -> Tuples:
    """Array-like SISO matrices as the hashable tuple form the frozen dataclasses store.

    Parameters
    ----------
    A : array_like
        n x n (any shape with n*n elements, n = ``A.shape[0]``; empty for a static gain).
    B, C : array_like
        n numbers each.
    D : array_like
        One number (an empty D counts as 0).

    Returns
    -------
    tuple
        (A rows, B, C, D) as tuples of float and a float.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0] if A.size else 0
    B = np.asarray(B, dtype=float).reshape(n)
    C = np.asarray(C, dtype=float).reshape(n)
    D = float(np.asarray(D, dtype=float).reshape(-1)[0]) if np.size(D) else 0.0
    return (tuple(tuple(float(x) for x in row) for row in A.reshape(n, n)),
            tuple(float(x) for x in B), tuple(float(x) for x in C), D)


def transfer_at(matrices: Matrices, points) -> np.ndarray:
    """G(p) = C (p I - A)^{-1} B + D at each complex point p.

    Parameters
    ----------
    matrices : tuple of numpy.ndarray
        A (n, n), B (n, 1), C (1, n), D (1, 1) as from :func:`siso_arrays`, n >= 1.
    points : iterable of complex
        Evaluation points: p = j omega for a continuous system, z = e^{j omega dt} for a discrete one.

    Returns
    -------
    numpy.ndarray
        Complex G(p), one value per point.
    """
    A, B, C, D = matrices
    eye = np.eye(A.shape[0])
    # one solve per point (not an inverse): the same arithmetic for continuous and discrete systems
    return np.array([(C @ np.linalg.solve(p * eye - A, B))[0, 0] + D[0, 0] for p in points], dtype=complex)


@dataclass(frozen=True)
class StateSpace:
    """SISO continuous-time state space, stored as tuples so it is hashable and frozen.

    Attributes
    ----------
    A : tuple of tuple of float
        State matrix (n x n), 1/s.
    B : tuple of float
        Input vector (n).
    C : tuple of float
        Output vector (n).
    D : float
        Feedthrough."""

    A: tuple[tuple[float, ...], ...]
    B: tuple[float, ...]
    C: tuple[float, ...]
    D: float

    @property
    def order(self) -> int:
        return len(self.B)

    def matrices(self) -> Matrices:
        """A (n, n), B (n, 1), C (1, n), D (1, 1) as float64 arrays."""
        return siso_arrays(self.A, self.B, self.C, self.D)

    @staticmethod
    def from_matrices(A, B, C, D) -> "StateSpace":
        return StateSpace(*siso_tuples(A, B, C, D))

    @staticmethod
    def from_object(system, field_name: str = "block") -> "StateSpace":
        """The state space of a python-control or scipy.signal system, ``(num, den)`` or ``(A, B, C, D)``.

        Parameters
        ----------
        system : object
            A continuous SISO system (:mod:`resetfx.model.lti_objects`; a discrete one is refused here,
            as no loop period is known).
        field_name : str
            The field named in errors.

        Returns
        -------
        StateSpace
            The matrices of a state-space object as given; a transfer function realised by
            :meth:`from_tf`.

        Raises
        ------
        SpecError
            Not a SISO linear system, or discrete-time.
        """
        ctl = sys.modules.get("control")
        sig = sys.modules.get("scipy.signal")     # a scipy.signal object exists only once it is imported
        if sig is not None and isinstance(system, sig.StateSpace) or ctl is not None and isinstance(system, ctl.StateSpace) \
                or isinstance(system, (tuple, list)) and len(system) == 4:
            return StateSpace.from_matrices(*ss_matrices(system, field_name))
        return StateSpace.from_tf(*tf_coefficients(system, field_name), field_name)

    @staticmethod
    def from_tf(num, den=None, field_name: str = "block") -> "StateSpace":
        """Controllable realisation of num(s)/den(s) (coefficients highest power first).

        Parameters
        ----------
        num : array_like or system object
            Numerator coefficients (a list, tuple or numpy array), or, with ``den`` None, a
            python-control / scipy.signal transfer function or state space (read by
            :func:`resetfx.model.lti_objects.tf_coefficients`).
        den : array_like, optional
            Denominator coefficients.
        field_name : str
            The field named in errors.

        Returns
        -------
        StateSpace
            The controllable canonical realisation (a static gain for a constant denominator).

        Raises
        ------
        SpecError
            For a zero denominator, an improper transfer function, coefficients that are not 1-D
            numbers, or coefficients whose realisation overflows.
        """
        if den is None or is_lti(num):
            if den is not None:
                raise SpecError(field_name, f"a {type(num).__name__} was given together with a denominator",
                                "a system object alone, or num and den")
            num, den = tf_coefficients(num, field_name)
        num = as_array(num, f"{field_name}.num", 1, finite=False)
        den = as_array(den, f"{field_name}.den", 1, finite=False)
        num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
        if den.size == 0:
            raise SpecError(field_name, "denominator is zero", "a non-zero polynomial")
        if num.size == 0:
            num = np.array([0.0])
        if num.size > den.size:
            raise SpecError(field_name, f"improper transfer function (numerator degree {num.size - 1} > "
                            f"denominator degree {den.size - 1})", "proper blocks: deg(num) <= deg(den)")
        if den.size == 1:
            d = float(num[-1] / den[0])
            if not math.isfinite(d):
                raise SpecError(field_name, "the gain num/den is not finite", "finite coefficients")
            return StateSpace((), (), (), d)
        with np.errstate(all="ignore"):
            A, B, C, D = tf2ss(num, den)
        ss = StateSpace.from_matrices(A, B, C, D) if all(np.all(np.isfinite(m)) for m in (A, B, C, D)) else None
        if ss is None or not ss.round_trips():
            # e.g. den = [1e-308, 1]: normalising by 1e-308 gives a realisation whose poles, or the
            # transfer function recomputed from it, overflow (ss2tf raises LinAlgError on NaN)
            raise SpecError(field_name, "the coefficients span too wide a range: their realisation overflows "
                            "(normalising by the leading denominator coefficient)", "finite coefficients of moderate range")
        return ss

    def round_trips(self) -> bool:
        """True when the poles and the transfer function of this realisation are finite."""
        try:
            with np.errstate(all="ignore"):
                num, den = self.tf()
                poles = self.poles()
        except (np.linalg.LinAlgError, ValueError, OverflowError):
            return False
        return bool(np.all(np.isfinite(num)) and np.all(np.isfinite(den)) and np.all(np.isfinite(poles)))

    def tf(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator coefficients (highest power of s first)."""
        if self.order == 0:
            return np.array([self.D]), np.array([1.0])
        num, den = ss2tf(*self.matrices())
        num = np.asarray(num[0], dtype=float)
        # ss2tf leaves round-off (~1e-16 relative) where leading numerator coefficients are exactly
        # zero (e.g. a constant numerator over a 2nd-order denominator); their roots would be
        # spurious zeros near 1e19 rad/s (rate check refuses the block, matched z = exp(s T) overflows)
        num = np.where(np.abs(num) <= 1e-12 * np.max(np.abs(num), initial=0.0), 0.0, num)
        return num, np.asarray(den)

    def freq_response(self, omega_rad_s) -> np.ndarray:
        """G(j omega) for an array of angular frequencies in rad/s."""
        w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
        if self.order == 0:
            return np.full(w.shape, self.D, dtype=complex)
        return transfer_at(self.matrices(), (1j * wi for wi in w)).reshape(w.shape)

    def eval_s(self, s: complex) -> complex:
        """G(s) at one complex point s (rad/s)."""
        if self.order == 0:
            return complex(self.D)
        return complex(transfer_at(self.matrices(), (s,))[0])

    def poles(self) -> np.ndarray:
        if self.order == 0:
            return np.array([], dtype=complex)
        return np.linalg.eigvals(self.matrices()[0])

    def series(self, other: "StateSpace") -> "StateSpace":
        """self followed by other (other(self(u)))."""
        if self.order == 0 and other.order == 0:
            return StateSpace((), (), (), self.D * other.D)
        A1, B1, C1, D1 = self.matrices()
        A2, B2, C2, D2 = other.matrices()
        n1, n2 = self.order, other.order
        A = np.zeros((n1 + n2, n1 + n2))
        A[:n1, :n1] = A1
        A[n1:, n1:] = A2
        A[n1:, :n1] = B2 @ C1
        B = np.vstack([B1, B2 @ D1])
        C = np.hstack([D2 @ C1, C2])
        D = D2 @ D1
        return StateSpace.from_matrices(A, B, C, D)


def checked_siso(name: str, A, B, C, D, max_order: int | None = None) -> "StateSpace":
    """The state space of user matrices (A, B, C, D) of one SISO system, every shape and value checked.

    Parameters
    ----------
    name : str
        Prefix of the error fields (``<name>.A`` ...).
    A, B, C, D : array_like
        A n x n (n >= 1, at most ``max_order``), B and C n numbers, D one number, all finite.
    max_order : int or None
        Largest n accepted (None: any).

    Returns
    -------
    StateSpace

    Raises
    ------
    SpecError
        Not numbers, a wrong shape, too high an order, non-finite values, or matrices whose poles or
        transfer function overflow.
    """
    try:
        a = np.asarray(A, dtype=float)
        b, c, d = (np.asarray(m, dtype=float) for m in (B, C, D))
    except (TypeError, ValueError, OverflowError) as exc:
        raise SpecError(f"{name}", f"state-space matrices are not arrays of numbers: {exc}",
                        "A n x n, B n, C n, D scalar") from None
    # the shapes are checked, not reshaped: a 3-D A of one element would otherwise pass as 1 x 1
    n = a.shape[0] if a.ndim == 2 else -1
    if a.ndim != 2 or a.shape != (n, n) or n == 0:
        raise SpecError(f"{name}.A", f"has shape {a.shape}", "a square n x n matrix, n >= 1")
    if max_order is not None and n > max_order:
        raise SpecError(f"{name}.A", f"is {n} x {n}", f"a system of order at most {max_order}")
    for key, m in (("B", b), ("C", c)):
        if m.size != n or m.ndim > 2 or (m.ndim == 2 and 1 not in m.shape):
            raise SpecError(f"{name}.{key}", f"has shape {m.shape}", f"{n} numbers (a vector as long as A)")
    if d.size != 1 or d.ndim > 2:
        raise SpecError(f"{name}.D", f"has shape {d.shape}", "one number")
    if not all(np.all(np.isfinite(m)) for m in (a, b, c, d)):
        raise SpecError(f"{name}", "state-space matrices must be finite", "finite numbers")
    ss = StateSpace.from_matrices(a, b, c, d)
    if not ss.round_trips():
        raise SpecError(f"{name}", "the state-space matrices span too wide a range: their poles or transfer "
                        "function overflow", "finite numbers of moderate range")
    return ss
