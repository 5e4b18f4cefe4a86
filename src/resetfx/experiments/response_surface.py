"""Quadratic response surfaces of the calibration residuals: the surrogate the fit minimises.

Owns the design of the points a fit round evaluates (:func:`design_points`, a face-centred central
composite design in the unknowns scaled to [0, 1]), the per-cell quadratic regression of the log
ratios model / measured over those points (:func:`fit_surface` -> :class:`Surface`) and the bounded
minimisation of the sum of their squares (:func:`minimise`).

Why a surrogate and not a derivative-based least squares on the simulations: the measured
statistics are maxima of encoder counts and DAC codes, so each cell of the model is a step function
of the unknowns (a 1.5 um cell moves in steps of 0.1 um / number of seeds), and the objective jumps
by ~0.1-0.2 between neighbouring points while the minima of interest differ by less.  Finite
differences then see the steps, not the slope: the trust-region fit stopped wherever it started.
A quadratic fitted through 15 points per round averages the steps out (the regression's residual,
``lack_of_fit``, is the size of the steps), and its minimum is a property of the design, not of one
lucky point.  Nothing here runs a simulation or writes a file.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

__all__ = ["Surface", "design_points", "fit_surface", "minimise"]


def design_points(center, radius: float) -> np.ndarray:
    """The points of one round: the box ``center +- radius`` (moved inside [0, 1]^p, so that it
    keeps its size), its corners, face centres and centre; with one unknown, also the quarter points.

    Parameters
    ----------
    center : sequence of float
        The round's centre, each unknown in [0, 1].
    radius : float
        Half the box's width, 0 < radius <= 0.5.

    Returns
    -------
    numpy.ndarray
        ``(n, p)`` points in [0, 1]^p, the centre first.
    """
    c = np.clip(np.asarray(center, dtype=float), radius, 1.0 - radius)
    p = c.size
    z = [np.zeros(p)]
    for k in range(p):
        for s in (-1.0, 1.0):
            e = np.zeros(p)
            e[k] = s
            z.append(e)
    if p > 1:
        z += [np.array(corner) for corner in itertools.product((-1.0, 1.0), repeat=p)]
    else:
        z += [np.array([-0.5]), np.array([0.5])]
    return c + radius * np.array(z)


def _terms(z: np.ndarray) -> np.ndarray:
    """The regressors of a full quadratic in ``z`` (n, p): 1, z_k, z_k z_l (k <= l)."""
    n, p = z.shape
    cols = [np.ones(n)] + [z[:, k] for k in range(p)]
    cols += [z[:, k] * z[:, l] for k in range(p) for l in range(k, p)]
    return np.stack(cols, axis=1)


def _terms_grad(z: np.ndarray) -> np.ndarray:
    """d terms / d z at one point ``z`` (p,): ``(q, p)``."""
    p = z.size
    rows = [np.zeros(p)] + [np.eye(p)[k] for k in range(p)]
    for k in range(p):
        for l in range(k, p):
            g = np.zeros(p)
            g[k] += z[l]
            g[l] += z[k]
            rows.append(g)
    return np.array(rows)


@dataclass(frozen=True)
class Surface:
    """Per-cell quadratics of the residuals around ``center`` (scaled by ``radius``).

    ``coef[:, i]`` are cell ``i``'s coefficients on :func:`_terms` of ``(x - center) / radius``;
    ``lack_of_fit`` is the root-mean-square of the regression's residuals over points and cells
    (the objective's quantisation steps).
    """

    center: np.ndarray
    radius: float
    coef: np.ndarray
    lack_of_fit: float

    def _z(self, x) -> np.ndarray:
        return (np.asarray(x, dtype=float) - self.center) / self.radius

    def residuals(self, x) -> np.ndarray:
        """The surrogate's residual of every cell at ``x`` (the unknowns on [0, 1])."""
        return (_terms(self._z(x)[None, :]) @ self.coef)[0]

    def jacobian(self, x) -> np.ndarray:
        """d residuals / d x at ``x``: ``(cells, p)``."""
        return (_terms_grad(self._z(x)).T @ self.coef).T / self.radius


def fit_surface(points: np.ndarray, residuals: np.ndarray, radius: float) -> Surface:
    """Least-squares quadratics through the residuals (``(n, cells)``) at ``points`` (``(n, p)``,
    the centre first, as :func:`design_points` returns them)."""
    center = points[0]
    X = _terms((points - center) / radius)
    coef, *_ = np.linalg.lstsq(X, residuals, rcond=None)
    dof = max(X.shape[0] - X.shape[1], 1)
    lof = float(np.sqrt(np.sum((residuals - X @ coef) ** 2) / (dof * residuals.shape[1])))
    return Surface(center, float(radius), coef, lof)


def minimise(surface: Surface, mask: np.ndarray, starts) -> np.ndarray:
    """The point of the surface's box (within [0, 1]^p) with the least sum of squared residuals of
    the cells in ``mask``; L-BFGS-B from each of ``starts``, the best kept (deterministic)."""
    from scipy.optimize import minimize
    lo = np.clip(surface.center - surface.radius, 0.0, 1.0)
    hi = np.clip(surface.center + surface.radius, 0.0, 1.0)

    def cost(x):
        r = surface.residuals(x)[mask]
        return float(r @ r), 2.0 * (surface.jacobian(x)[mask].T @ r)
    best = None
    for s in starts:
        res = minimize(cost, np.clip(np.asarray(s, dtype=float), lo, hi), jac=True, method="L-BFGS-B",
                       bounds=list(zip(lo, hi)), options={"ftol": 1e-12, "gtol": 1e-9, "maxiter": 200})
        if best is None or res.fun < best.fun:
            best = res
    return np.asarray(best.x, dtype=float)
