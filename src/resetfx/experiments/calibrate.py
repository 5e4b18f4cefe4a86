"""Calibration: fit the unknowns of the emulated experiment to measured statistics (``resetfx calibrate``).

Owns :func:`calibrate` and its frozen results.  The objective is the sum of squared log ratios
model / measured over the fitted cells; it is minimised by :func:`scipy.optimize.least_squares`
(bounded, trust-region reflective) on the unknowns scaled to [0, 1] (their logarithm for scale
factors), with forward differences of a fixed step of 5 % of each range (:data:`DIFF_STEP`): the
loop quantises the position, so the model is only smooth on scales above a few percent of a range,
and scipy's relative step would collapse to ~1e-8 at a range's lower end.  Each fit starts from the
best of a small design (the nominal point and the 2^p points at 1/4 and 3/4 of the ranges, shared by
the hold-out and the full fit: every evaluation runs every cell).  Every evaluation runs
the measured experiments with the same noise seeds (:class:`resetfx.experiments.calibrate_model.Evaluator`,
common random numbers).

Uncertainty (:class:`Fit`): the Gauss-Newton covariance of the fit, scaled by the misfit
(``stderr``: how far the parameters can move before the residuals grow by one standard deviation),
and a bootstrap over the noise seeds (``seed_sd``: the cells resampled over seeds, each resample
refitted by one linearised step from the optimum; with two seeds only three resamples differ, so it
is a rough indicator).  The hold-out check fits on the cells whose
frequency is not in ``holdout_hz`` first, predicts the held-out cells, then the full fit starts from
the hold-out optimum.  Nothing here writes a file.
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from resetfx.core.errors import SpecError
from resetfx.core.progress import Progress
from resetfx.experiments.calibrate_model import Evaluation, Evaluator, ModelPoint
from resetfx.experiments.unknowns import UNKNOWNS
from resetfx.experiments.measured import Measured
from resetfx.experiments.paper import PaperSetup
from resetfx.experiments.paper_tables import ReproSettings

#: A model cell within this factor of the measured one counts as reproduced.
WITHIN = 1.5
#: Relative finite-difference step on the [0, 1]-scaled unknowns (see the module docstring).
DIFF_STEP = 0.05
#: Seed-bootstrap resamples (each is one linearised step: no simulation).
BOOTSTRAP = 200


@dataclass(frozen=True)
class Fit:
    """One least-squares fit: the values, their uncertainty and the objective."""

    names: tuple[str, ...]
    values: tuple[float, ...]
    stderr: tuple[float, ...]
    seed_sd: tuple[float, ...]
    cost: float
    cells: int
    evaluations: int
    converged: str

    def point(self) -> ModelPoint:
        return ModelPoint.of(dict(zip(self.names, self.values)))

    def as_dict(self) -> dict:
        return {n: {"value": v, "stderr": s, "seed_sd": b, "unit": UNKNOWNS[n].unit}
                for n, v, s, b in zip(self.names, self.values, self.stderr, self.seed_sd)}


@dataclass(frozen=True)
class CellResult:
    """One measured cell beside the model: as printed (nominal), calibrated, and predicted by the hold-out fit."""

    table: str
    row: str
    sequence: int
    statistic: str
    freq_hz: float
    measured: float
    nominal: float
    calibrated: float
    held_out: bool
    holdout_model: float

    @property
    def ratio(self) -> float:
        return self.calibrated / self.measured

    @property
    def nominal_ratio(self) -> float:
        return self.nominal / self.measured

    @property
    def holdout_ratio(self) -> float:
        return self.holdout_model / self.measured


@dataclass(frozen=True)
class Calibration:
    """Everything :func:`calibrate` found (see the module docstring)."""

    source: str
    fit: Fit
    holdout: Fit | None
    holdout_hz: tuple[float, ...]
    cells: tuple[CellResult, ...]
    seeds: tuple[int, ...]
    noise_model: str
    setup: dict
    wall_s: float
    runs: int
    samples: int
    evaluations: int = 0

    def within(self, which: str = "calibrated") -> dict[str, tuple[int, int]]:
        """Per table: (cells within :data:`WITHIN`, cells), of ``which`` ("calibrated", "nominal", "holdout").
        For "holdout", only the held-out cells count."""
        out: dict[str, list[int]] = {}
        for c in self.cells:
            if which == "holdout" and not c.held_out:
                continue
            r = {"calibrated": c.ratio, "nominal": c.nominal_ratio, "holdout": c.holdout_ratio}[which]
            t = out.setdefault(c.table, [0, 0])
            t[0] += int(abs(math.log(r)) <= math.log(WITHIN))
            t[1] += 1
        return {k: (v[0], v[1]) for k, v in out.items()}

    def rankings(self, which: str = "calibrated") -> list[tuple[str, str, bool]]:
        """Per row of each table: (table, row, whether the model orders the sequences as measured).
        Pairs the measurement ties (equal printed values) may come in either order."""
        rows: dict[tuple[str, str], list[CellResult]] = {}
        for c in self.cells:
            rows.setdefault((c.table, c.row), []).append(c)
        out = []
        for (t, r), cs in rows.items():
            ok = True
            for a in cs:
                for b in cs:
                    ma = a.calibrated if which == "calibrated" else a.nominal
                    mb = b.calibrated if which == "calibrated" else b.nominal
                    if a.measured < b.measured and not ma < mb:
                        ok = False
            out.append((t, r, ok))
        return out


def _scales(names):
    """x in [0, 1] <-> value, per unknown (logarithmic for scale factors)."""
    def to_value(name, lo, hi, x):
        if UNKNOWNS[name].log:
            return math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo)))
        return lo + x * (hi - lo)

    def to_x(name, lo, hi, v):
        if UNKNOWNS[name].log:
            return (math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo))
        return (v - lo) / (hi - lo)
    return to_value, to_x


def _model_cells(ev: Evaluation, measured: Measured, weights=None) -> np.ndarray:
    cells = ev.cells(weights)
    return np.array([cells[c.experiment, c.stat_index] for c in measured.cells])


def _design(fit: tuple) -> list[dict]:
    """The starting candidates: the nominal point and the 2^p points at 1/4 and 3/4 of each range."""
    names = tuple(n for n, _ in fit)
    to_value, _ = _scales(names)
    pts = [{}]
    for corner in itertools.product((0.25, 0.75), repeat=len(names)):
        pts.append({n: to_value(n, lo, hi, x) for (n, (lo, hi)), x in zip(fit, corner)})
    return pts


def _cost(ev: Evaluation, measured: Measured, mask: np.ndarray) -> float:
    meas = np.array([c.value for c in measured.cells])
    r = np.log(np.maximum(_model_cells(ev, measured)[mask], 1e-9) / meas[mask])
    return float(r @ r)


def _fit(evaluate: Evaluator, measured: Measured, fit: tuple, mask: np.ndarray, start: dict,
         prog: Progress, max_steps: int) -> tuple[Fit, Evaluation]:
    """Least squares over the unknowns of ``fit`` on the cells of ``mask``, from ``start``."""
    from scipy.optimize import least_squares
    names = tuple(n for n, _ in fit)
    bounds = dict(fit)
    to_value, to_x = _scales(names)
    meas = np.array([c.value for c in measured.cells])
    n_eval = [0]

    def point_of(x):
        return ModelPoint.of({n: min(max(to_value(n, *bounds[n], float(xi)), bounds[n][0]), bounds[n][1])
                              for n, xi in zip(names, x)})

    def resid(x):
        before = len(evaluate.cache)
        ev = evaluate(point_of(x))
        if len(evaluate.cache) > before:
            n_eval[0] += 1
            prog.step("evaluations")
        return np.log(np.maximum(_model_cells(ev, measured)[mask], 1e-9) / meas[mask])

    def jac(x):
        # forward differences of a fixed absolute step on the [0, 1] scale, inward at an upper bound
        # (scipy's relative step collapses to ~1e-8 at x = 0, below the model's quantisation)
        f0 = resid(x)
        J = np.empty((f0.size, x.size))
        for k in range(x.size):
            h = DIFF_STEP if x[k] + DIFF_STEP <= 1.0 else -DIFF_STEP
            xk = x.copy()
            xk[k] += h
            J[:, k] = (resid(xk) - f0) / h
        return J

    x0 = np.array([to_x(n, *bounds[n], start.get(n, UNKNOWNS[n].nominal)) for n in names])
    x0 = np.clip(x0, 0.0, 1.0)
    res = least_squares(resid, x0, jac=jac, bounds=(0.0, 1.0), method="trf", x_scale=1.0,
                        xtol=1e-3, ftol=1e-3, gtol=1e-6, max_nfev=max_steps)
    best = point_of(res.x)
    ev = evaluate(best)
    # uncertainty, in the unknowns' own units: dvalue/dx at the optimum (chain rule of the scaling)
    dv = np.array([(to_value(n, *bounds[n], min(xi + 1e-6, 1.0)) - to_value(n, *bounds[n], max(xi - 1e-6, 0.0)))
                   / (min(xi + 1e-6, 1.0) - max(xi - 1e-6, 0.0)) for n, xi in zip(names, res.x)])
    J = res.jac
    m, p = J.shape
    JtJ_inv = np.linalg.pinv(J.T @ J)
    s2 = float(res.fun @ res.fun) / max(m - p, 1)
    stderr = np.sqrt(np.maximum(np.diag(JtJ_inv) * s2, 0.0)) * np.abs(dv)
    # bootstrap over seeds: resampled seed weights move the residuals; one Gauss-Newton step each
    rng = np.random.default_rng(12345)
    ns = len(evaluate.seeds)
    base = np.log(np.maximum(_model_cells(ev, measured)[mask], 1e-9) / meas[mask])
    steps = []
    for _ in range(BOOTSTRAP if ns > 1 else 0):
        w = np.bincount(rng.integers(0, ns, ns), minlength=ns).astype(float)
        rb = np.log(np.maximum(_model_cells(ev, measured, w)[mask], 1e-9) / meas[mask])
        steps.append(-(JtJ_inv @ J.T @ (rb - base)))
    seed_sd = (np.std(np.array(steps), axis=0) * np.abs(dv)) if steps else np.zeros(p)
    values = tuple(best.get(n) for n in names)
    return Fit(names, values, tuple(float(s) for s in stderr), tuple(float(s) for s in seed_sd),
               float(res.fun @ res.fun), int(m), n_eval[0], str(res.message)), ev


def calibrate(setup: PaperSetup, measured: Measured, fit: tuple | None = None, holdout_hz=None, seeds=None,
              settings: ReproSettings = ReproSettings(), quiet: bool = False, max_steps: int = 8) -> Calibration:
    """Fit the unknowns to the measured cells, with uncertainty and a hold-out check.

    Parameters
    ----------
    setup : PaperSetup
        The loop hardware and the design that ran (its IRs are not changed).
    measured : Measured
        The measured cells (and, by default, the unknowns, hold-out frequencies, seeds, noise model).
    fit : tuple of (name, (lo, hi)), optional
        The unknowns and their ranges (default ``measured.fit``).
    holdout_hz : sequence of float, optional
        Frequencies left out by the hold-out fit (default ``measured.holdout_hz``; empty: no hold-out).
    seeds : sequence of int, optional
        Noise seeds (default ``measured.seeds``).
    settings : ReproSettings
        Timing and the disturbance (the noise model is the MEASURED file's).
    quiet : bool
        No progress output.
    max_steps : int
        Iterations of each fit, at most: each evaluates the objective once and its Jacobian (one
        evaluation per unknown), so a fit costs at most max_steps * (1 + unknowns) evaluations.

    Returns
    -------
    Calibration
    """
    t0 = time.perf_counter()
    fit = tuple(measured.fit if fit is None else fit)
    if not fit:
        raise SpecError("calibrate.fit", "names no unknown", "name = [lo, hi] of: " + ", ".join(UNKNOWNS))
    hz = tuple(measured.holdout_hz if holdout_hz is None else holdout_hz)
    seeds = tuple(measured.seeds if seeds is None else seeds)
    # a variation the plant cannot take (a lag on a state-space plant) is refused before any run
    ModelPoint.of({n: hi for n, (lo, hi) in fit}).loop(setup.cfg)
    plant = setup.cfg.plant
    if "stiffness_scale" in dict(fit) and plant.form == "tf" and plant.den[-1] == 0.0:
        # a free mass: the factor would multiply zero, an unknown the cells cannot see
        raise SpecError("calibrate.fit.stiffness_scale", "the plant has no stiffness (its denominator's s^0 term is 0)",
                        "a plant with a spring term, or another unknown")
    setup.prepare(sorted({(e.sequence, e.shaping) for e in measured.experiments}), quiet)
    evaluate = Evaluator(setup, measured, seeds, settings)
    held = np.array([measured.experiments[c.experiment].freq_hz in hz for c in measured.cells])
    p = len(fit)
    est = 1 + 2 ** p + (2 if hz else 1) * max_steps * (p + 1)
    prog = Progress("calibrate", est, quiet, unit="evaluations")
    nominal = _model_cells(evaluate(ModelPoint.of({})), measured)
    prog.step("evaluations")
    # the starting point of each fit: the best of a small design (shared: every evaluation runs
    # every cell, the hold-out fit only scores the cells it may see)
    design = [(pt, evaluate(ModelPoint.of(pt))) for pt in _design(fit)]
    prog.step("evaluations", len(design) - 1)
    everything = np.ones(len(measured.cells), dtype=bool)
    hold = None
    hold_cells = np.full(len(measured.cells), np.nan)
    start = min(design, key=lambda d: _cost(d[1], measured, everything))[0]
    if hz:
        hstart = min(design, key=lambda d: _cost(d[1], measured, ~held))[0]
        hold, hev = _fit(evaluate, measured, fit, ~held, hstart, prog, max_steps)
        hold_cells = _model_cells(hev, measured)
        if _cost(hev, measured, everything) < _cost(evaluate(ModelPoint.of(start)), measured, everything):
            start = dict(zip(hold.names, hold.values))
    full, fev = _fit(evaluate, measured, fit, everything, start, prog, max_steps)
    prog.done()
    cal = _model_cells(fev, measured)
    cells = tuple(CellResult(c.table, c.row, measured.experiments[c.experiment].sequence, c.statistic,
                             measured.experiments[c.experiment].freq_hz, c.value, float(nominal[i]), float(cal[i]),
                             bool(held[i]), float(hold_cells[i]))
                  for i, c in enumerate(measured.cells))
    return Calibration(measured.source, full, hold, hz, cells, seeds, measured.noise_model, setup.describe(),
                       time.perf_counter() - t0, evaluate.runs, evaluate.samples, len(evaluate.cache))
