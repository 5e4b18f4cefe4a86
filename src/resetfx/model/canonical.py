"""A SISO transfer function's controllable canonical realisation and a state space's transfer
function: ``scipy.signal.tf2ss`` and ``scipy.signal.ss2tf`` for one input and one output, bit for bit.

Owns :func:`tf2ss` and :func:`ss2tf`.  They repeat scipy's arithmetic operation for operation (the
same normalisation by the leading denominator coefficient, the same removal of numerator
coefficients at or below 1e-14 after it, the same ``numpy.poly`` of the same matrices), so every
realisation, IR and digest is what scipy gives (``tests/model/test_canonical.py`` compares them on
random systems).  They exist because importing ``scipy.signal`` costs 1.5-3 s of every command's
start-up, and these two were all the pipeline called from it.
"""
from __future__ import annotations

import numpy as np

__all__ = ["tf2ss", "ss2tf"]


def tf2ss(num, den) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The controllable canonical form of num(s)/den(s) (coefficients highest power first).

    Parameters
    ----------
    num, den : array_like
        1-D coefficients; ``den`` not all zero, ``num`` not longer than ``den`` (after normalising).

    Returns
    -------
    tuple of numpy.ndarray
        ``A (n, n), B (n, 1), C (1, n), D (1, 1)``, as ``scipy.signal.tf2ss`` returns them.

    Raises
    ------
    ValueError
        An improper transfer function or a zero denominator.
    """
    den = np.atleast_1d(np.asarray(den))
    num = np.atleast_2d(np.asarray(num))
    if np.all(den == 0):
        raise ValueError("Denominator must have at least on nonzero element.")
    den = np.trim_zeros(den, "f")
    num, den = num / den[0], den / den[0]
    lead = 0
    while lead < num.shape[1] and np.all(np.abs(num[:, lead]) <= 1e-14):
        lead += 1
    if lead == num.shape[1]:
        lead -= 1
    num = num[:, lead:]
    m, k = num.shape[1], len(den)
    if m > k:
        raise ValueError("Improper transfer function. `num` is longer than `den`.")
    num = np.hstack((np.zeros((num.shape[0], k - m), dtype=num.dtype), num))
    d = np.atleast_2d(num[:, 0])
    if k == 1:
        return np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), d.reshape(num.shape)
    a = np.r_[-np.array([den[1:]]), np.eye(k - 2, k - 1)]
    b = np.eye(k - 1, 1)
    c = num[:, 1:] - np.outer(num[:, 0], den[1:])
    return a, b, c, d.reshape((c.shape[0], b.shape[1]))


def ss2tf(A, B, C, D) -> tuple[np.ndarray, np.ndarray]:
    """The transfer function of a SISO state space with at least one state.

    Parameters
    ----------
    A, B, C, D : array_like
        ``(n, n), (n, 1), (1, n), (1, 1)``, n >= 1.

    Returns
    -------
    tuple of numpy.ndarray
        ``num (1, n + 1)`` and ``den (n + 1,)``, as ``scipy.signal.ss2tf`` returns them.
    """
    A, B, C, D = (np.atleast_2d(np.asarray(m)) for m in (A, B, C, D))
    B, D = B[:, 0:1], D[:, 0:1]
    den = np.poly(A)
    kind = (A[:, 0] + B[:, 0] + C[0, :] + D + 0.0).dtype
    num = np.empty((D.shape[0], A.shape[0] + 1), kind)
    for k in range(D.shape[0]):
        num[k] = np.poly(A - np.dot(B, np.atleast_2d(C[k, :]))) + (D[k] - 1) * den
    return num, den
