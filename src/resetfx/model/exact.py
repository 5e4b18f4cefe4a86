"""Machine-independent numerics for every number that decides a bit of the firmware.

Owns the rule that makes the firmware's identity independent of the CPU that generated it:

* numpy's linear algebra (OpenBLAS) picks its kernel per CPU at run time (``Prescott``, ``Haswell``,
  ``SkylakeX``, ...), and the kernels differ in the last bits (FMA, blocking, summation order); numpy's
  own transcendental functions have per-CPU SIMD variants too.  Everything on the path
  continuous block -> discrete block -> realisation -> coefficients and range bounds is therefore
  computed here with :mod:`mpmath` at :data:`MP_DPS` decimal digits (pure-Python integer
  arithmetic, the same on every machine) and rounded once to the nearest float64;
* the few float results that still come from a float algorithm (the auto-tuned ``Kp`` from the DF
  crossover, the shaping knob ``a``) are *snapped* to :data:`DESIGN_DIGITS` significant decimal
  digits before they enter the design (:func:`snap`).  Their machine noise is ~1e-14 relative; a
  machine difference can then change the snapped value only if the exact value lies within 1e-14 of
  a rounding boundary spaced 1e-7 apart (probability ~1e-7 per value);
* range bounds are stored rounded *outward* to :data:`BOUND_DIGITS` significant digits with a
  relative margin of :data:`BOUND_MARGIN` (:func:`snap_up`), so the stored bound is never below the
  computed one and reads as a short decimal in the IR and the headers.

Float diagnostics that stay float (frequency responses, margins, HOSIDF plots) do not enter the IR.
"""
from __future__ import annotations

import math
from decimal import ROUND_CEILING, ROUND_HALF_EVEN, Decimal

import mpmath

MP_DPS = 40            # decimal digits of the exact path (float64 has ~16)
DESIGN_DIGITS = 7      # significant digits of auto-tuned design parameters (Kp, a)
BOUND_DIGITS = 9       # significant digits of stored range bounds (outward)
BOUND_MARGIN = 1e-12   # relative margin added before rounding a bound outward

_MP = mpmath.MPContext()
_MP.dps = MP_DPS


def _check_finite(x: float, what: str) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{what}: non-finite value {x!r}")
    return x


def snap(x: float, digits: int = DESIGN_DIGITS) -> float:
    """``x`` rounded to ``digits`` significant decimal digits (ties to even), as the nearest float."""
    x = _check_finite(x, "snap")
    if x == 0.0:
        return 0.0
    d = Decimal(x)
    q = Decimal(1).scaleb(d.adjusted() - digits + 1)
    return float(d.quantize(q, rounding=ROUND_HALF_EVEN))


def snap_up(x: float, digits: int = BOUND_DIGITS) -> float:
    """The float nearest to the smallest ``digits``-significant-digit decimal >= ``|x| (1 + margin)``.

    Used for range bounds: the result is an upper bound of ``|x|`` on every machine, and the same
    on every machine unless ``|x|`` lies within ~1e-14 of a decimal boundary."""
    x = abs(_check_finite(x, "snap_up"))
    if x == 0.0:
        return 0.0
    d = Decimal(x) * (1 + Decimal(BOUND_MARGIN))
    q = Decimal(1).scaleb(d.adjusted() - digits + 1)
    r = d.quantize(q, rounding=ROUND_CEILING)
    # float(r) is within half an ulp (1e-16) of r >= |x| (1 + 1e-12): still above |x|, and its repr
    # is the short decimal
    return float(r)


# ---------------------------------------------------------------------------------------------
# mpmath matrices <-> float tuples
# ---------------------------------------------------------------------------------------------

def _mat(rows) -> "mpmath.matrix":
    rows = [[_MP.mpf(float(v)) for v in r] for r in rows]
    return _MP.matrix(rows) if rows else _MP.matrix(0, 0)


def _col(v) -> "mpmath.matrix":
    return _MP.matrix([[_MP.mpf(float(x))] for x in v])


def _flt(x) -> float:
    """Nearest float64 of an mpmath number (real part; the imaginary part must be negligible)."""
    if isinstance(x, _MP.mpc):
        x = x.real
    return float(x)


def _rows(M) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(_flt(M[i, j]) for j in range(M.cols)) for i in range(M.rows))


def _eye(n):
    return _MP.eye(n)


# ---------------------------------------------------------------------------------------------
# Discretisation (the formulas of scipy.signal.cont2discrete, computed exactly)
# ---------------------------------------------------------------------------------------------

def bilinear(A, B, C, D: float, dt: float):
    """Tustin: ``Ad = (I - A dt/2)^-1 (I + A dt/2)``, ``Bd = (I - A dt/2)^-1 B dt``,
    ``Cd = C (I - A dt/2)^-1``, ``Dd = D + C Bd / 2`` (scipy's ``bilinear``, alpha = 1/2).

    Returns ``(Ad rows, Bd, Cd, Dd)`` as floats rounded once from :data:`MP_DPS` digits."""
    n = len(B)
    Am, Bm, Cm = _mat(A), _col(B), _col(C).T
    h = _MP.mpf(float(dt)) / 2
    ima = _eye(n) - h * Am
    inv = _MP.inverse(ima)
    ad = inv * (_eye(n) + h * Am)
    bd = inv * (Bm * (2 * h))
    cd = Cm * inv
    dd = _MP.mpf(float(D)) + (Cm * bd)[0, 0] / 2
    return _rows(ad), tuple(_flt(bd[i, 0]) for i in range(n)), tuple(_flt(cd[0, i]) for i in range(n)), _flt(dd)


def zoh(A, B, C, D: float, dt: float):
    """Zero-order hold: ``[[Ad, Bd], [0, 1]] = expm([[A, B], [0, 0]] dt)``, ``Cd = C``, ``Dd = D``."""
    n = len(B)
    M = _MP.zeros(n + 1, n + 1)
    for i in range(n):
        for j in range(n):
            M[i, j] = _MP.mpf(float(A[i][j])) * _MP.mpf(float(dt))
        M[i, n] = _MP.mpf(float(B[i])) * _MP.mpf(float(dt))
    E = _MP.expm(M)
    ad = tuple(tuple(_flt(E[i, j]) for j in range(n)) for i in range(n))
    bd = tuple(_flt(E[i, n]) for i in range(n))
    return ad, bd, tuple(float(c) for c in C), float(D)


def _charpoly(Am, n):
    """Coefficients (highest first) of det(s I - A), from the eigenvalues (exact path)."""
    if n == 0:
        return [_MP.mpf(1)]
    lam, _ = _MP.eig(Am)
    return _poly_from_roots(list(lam))


def _poly_from_roots(roots):
    c = [_MP.mpc(1)]
    for r in roots:
        c = [a - r * b for a, b in zip(c + [_MP.mpc(0)], [_MP.mpc(0)] + c)]
    return c


def _polyval(c, z):
    acc = _MP.mpc(0)
    for a in c:
        acc = acc * z + a
    return acc


def _eval_s(Am, Bm, Cm, D, s, n):
    if n == 0:
        return _MP.mpc(D)
    x = _MP.lu_solve(s * _eye(n) - Am, Bm)
    return (Cm * x)[0, 0] + D


def _roots(c):
    """Roots of the polynomial ``c`` (highest first), as eigenvalues of its companion matrix."""
    c = list(c)
    while c and abs(c[0]) == 0:
        c.pop(0)
    m = len(c) - 1
    if m <= 0:
        return []
    comp = _MP.zeros(m, m)
    for j in range(m):
        comp[0, j] = -c[j + 1] / c[0]
    for i in range(1, m):
        comp[i, i - 1] = 1
    lam, _ = _MP.eig(comp)
    return list(lam)


def matched(A, B, C, D: float, dt: float):
    """Matched pole-zero: poles and finite zeros mapped by ``z = exp(s dt)``, zeros at infinity to
    ``z = -1``, the gain matched at DC, or at ``j 2 pi fs / 100`` when the DC gain is 0 or infinite;
    realised in scipy's ``tf2ss`` controller canonical form."""
    n = len(B)
    Am, Bm, Cm = _mat(A), _col(B), _col(C).T
    Dm = _MP.mpf(float(D))
    den = _charpoly(Am, n)
    num_part = _charpoly(Am - Bm * Cm, n)
    num = [a + (Dm - 1) * b for a, b in zip(num_part, den)]
    scale = max([abs(v) for v in num] + [_MP.mpf(0)])
    while len(num) > 1 and abs(num[0]) <= _MP.mpf(10) ** (-30) * max(scale, 1):
        num.pop(0)
    zeros = _roots(num)
    poles = _roots(den)
    n_inf = len(poles) - len(zeros)
    T = _MP.mpf(float(dt))
    zd = [_MP.exp(z * T) for z in zeros] + [_MP.mpc(-1)] * n_inf
    pd = [_MP.exp(p * T) for p in poles]
    numd = _poly_from_roots(zd)
    dend = _poly_from_roots(pd)
    fs = 1 / T
    s0 = _MP.mpc(0)
    gc = None
    if all(abs(p) > _MP.mpf("1e-12") for p in poles):
        gc = _eval_s(Am, Bm, Cm, Dm, s0, n)
    if gc is None or abs(gc) < _MP.mpf("1e-300"):
        s0 = _MP.mpc(0, 2 * _MP.pi * fs / 100)
        gc = _eval_s(Am, Bm, Cm, Dm, s0, n)
    z0 = _MP.exp(s0 * T)
    gd = _polyval(numd, z0) / _polyval(dend, z0)
    sign = 1 if _MP.re(gc / gd) >= 0 else -1
    k = abs(gc) / abs(gd) * sign
    numd = [_MP.re(v) * k for v in numd]
    dend = [_MP.re(v) for v in dend]
    # scipy.signal.tf2ss: controller canonical form of numd / dend (dend monic)
    m = len(dend) - 1
    numd = [_MP.mpf(0)] * (m + 1 - len(numd)) + numd
    dd = numd[0] / dend[0]
    ad = [[-dend[j + 1] / dend[0] for j in range(m)]] + [[1 if j == i - 1 else 0 for j in range(m)] for i in range(1, m)]
    bd = [1] + [0] * (m - 1)
    cd = [numd[j + 1] - dd * dend[j + 1] for j in range(m)]
    return (tuple(tuple(_flt(v) for v in r) for r in ad), tuple(float(v) for v in bd),
            tuple(_flt(v) for v in cd), _flt(dd))


# ---------------------------------------------------------------------------------------------
# Realisation and range-analysis helpers
# ---------------------------------------------------------------------------------------------

def modal(A, B, C, rel_imag: float = 1e-12, min_sep: float = 1e-9):
    """Real diagonal realisation when all eigenvalues of ``A`` are real and distinct: returns
    ``(lambdas descending, Bm, Cm)`` with eigenvectors scaled so that ``b_i = 1`` (or left as mpmath
    normalises them when ``b_i = 0``), or ``None`` when the poles are complex or (nearly) repeated."""
    m = modal_blocks(A, B, C, rel_imag, min_sep)
    if m is None or any(size == 2 for size in m[3]):
        return None
    Ad, bm, cm, _sizes = m
    return tuple(Ad[i][i] for i in range(len(bm))), bm, cm


def modal_blocks(A, B, C, rel_imag: float = 1e-12, min_sep: float = 1e-9):
    """Real block-diagonal (modal) realisation when the eigenvalues of ``A`` are distinct.

    Real eigenvalues come first (descending), each a 1x1 block ``x <- lambda x + u`` (eigenvector
    scaled so that ``b = 1``); then each complex pair ``sigma +- j omega`` (``omega > 0``, by
    decreasing modulus) as the 2x2 rotation block ``[[sigma, omega], [-omega, sigma]]`` in the basis
    ``[Re v, Im v]`` of its eigenvector, rotated and scaled so that its ``b = [1, 0]``.

    Returns
    -------
    tuple or None
        ``(Ad rows, Bm, Cm, block sizes)`` as floats, or ``None`` when eigenvalues are (nearly)
        repeated (no modal form: the caller keeps its realisation)."""
    n = len(B)
    Am, Bm, Cm = _mat(A), _col(B), _col(C).T
    lam, V = _MP.eig(Am)
    mx = max([abs(v) for v in lam] + [_MP.mpf(1)])
    for i in range(n):
        for j in range(i + 1, n):
            if abs(lam[i] - lam[j]) < min_sep * mx:
                return None
    real = [i for i in range(n) if abs(_MP.im(lam[i])) <= rel_imag * mx]
    upper = [i for i in range(n) if _MP.im(lam[i]) > rel_imag * mx]
    if len(real) + 2 * len(upper) != n:
        return None
    real.sort(key=lambda i: -_MP.re(lam[i]))
    upper.sort(key=lambda i: (-abs(lam[i]), -_MP.im(lam[i])))
    T = _MP.matrix(n, n)
    sizes, col = [], 0
    for i in real:
        for r in range(n):
            T[r, col] = _MP.re(V[r, i])
        sizes.append(1)
        col += 1
    for i in upper:
        for r in range(n):
            T[r, col] = _MP.re(V[r, i])
            T[r, col + 1] = _MP.im(V[r, i])
        sizes.append(2)
        col += 2
    bt = _MP.lu_solve(T, Bm)
    # scale each block so that its input gain is 1 (real) or [1, 0] (complex): a 2x2 scaling
    # [[p, -q], [q, p]] commutes with the rotation block, so the block keeps its form
    col = 0
    tiny = _MP.mpf("1e-300")
    for size in sizes:
        if size == 1:
            sc = bt[col, 0] if abs(bt[col, 0]) > tiny else 1
            for r in range(n):
                T[r, col] *= sc
        else:
            p, q = bt[col, 0], bt[col + 1, 0]
            if abs(p) + abs(q) > tiny:
                for r in range(n):
                    a, b = T[r, col], T[r, col + 1]
                    T[r, col], T[r, col + 1] = a * p + b * q, -a * q + b * p
        col += size
    bt = _MP.lu_solve(T, Bm)
    ct = Cm * T
    Ad = [[0.0] * n for _ in range(n)]
    col = 0
    lam_real = [lam[i] for i in real]
    for k, size in enumerate(sizes):
        if size == 1:
            Ad[col][col] = _flt(_MP.re(lam_real[k]))
        else:
            z = lam[upper[k - len(real)]]
            sg, om = _flt(_MP.re(z)), _flt(_MP.im(z))
            Ad[col][col], Ad[col][col + 1], Ad[col + 1][col], Ad[col + 1][col + 1] = sg, om, -om, sg
        col += size
    bm = []
    col = 0
    for size in sizes:
        if size == 1:
            bm.append(_flt(bt[col, 0]))
        else:
            # exactly [1, 0] after the scaling (the solve's residue is below 1e-35)
            bm += [_flt(bt[col, 0]), _flt(bt[col + 1, 0])]
            if abs(bt[col, 0] - 1) < _MP.mpf("1e-30") and abs(bt[col + 1, 0]) < _MP.mpf("1e-30"):
                bm[-2:] = [1.0, 0.0]
        col += size
    return (tuple(tuple(r) for r in Ad), tuple(bm), tuple(_flt(ct[0, i]) for i in range(n)), tuple(sizes))


def dc_gain(A, B, C, D: float) -> float:
    """``|C (I - A)^-1 B + D|`` of a discrete block (inf when ``I - A`` is singular)."""
    n = len(B)
    if n == 0:
        return abs(float(D))
    try:
        x = _MP.lu_solve(_eye(n) - _mat(A), _col(B))
    except ZeroDivisionError:
        return math.inf
    g = (_col(C).T * x)[0, 0] + _MP.mpf(float(D))
    v = abs(_flt(g))
    return v if math.isfinite(v) else math.inf


def spectral_radius(A) -> float:
    """max |eig(A)|, rounded from the exact path."""
    lam, _ = _MP.eig(_mat(A))
    return max(_flt(abs(v)) for v in lam)


def impulse_l1(A, B, C, D: float, n_terms: int) -> tuple[list[float], float]:
    """``sum_k |A^k B|`` (per state) and ``|D| + sum_k |C A^k B|`` over ``n_terms`` terms, in plain
    float64 arithmetic in a fixed order (Python floats, no BLAS: the same bits on every CPU)."""
    n = len(B)
    X = [0.0] * n
    Y = abs(float(D))
    v = [float(b) for b in B]
    A = [[float(a) for a in row] for row in A]
    C = [float(c) for c in C]
    for _ in range(n_terms):
        y = 0.0
        for i in range(n):
            X[i] += abs(v[i])
            y += C[i] * v[i]
        Y += abs(y)
        w = []
        for i in range(n):
            acc = 0.0
            row = A[i]
            for j in range(n):
                acc += row[j] * v[j]
            w.append(acc)
        v = w
    return X, Y
