"""Calibration: fit the unknowns of the emulated experiment to measured statistics (``resetfx calibrate``).

Owns :func:`calibrate` and its frozen results.  The objective is the sum of squared log ratios
model / measured over the fitted cells, on the unknowns scaled to [0, 1] (their logarithm for scale
factors).  The model's cells are maxima of encoder counts and DAC codes, step functions of the
unknowns, so the fit minimises a surrogate (:mod:`resetfx.experiments.response_surface`): a
screening design (the nominal point and the 2^p points at 1/4 and 3/4 of the ranges) picks the
start; each round then evaluates a central composite design around the current point (radius 1/4
of the ranges), fits every cell's log ratio by a quadratic and moves to the quadratic's bounded
minimum.  Every evaluation runs every cell with the same noise seeds
(:class:`resetfx.experiments.calibrate_model.Evaluator`, common random numbers).

The hold-out check fits on the cells whose frequency is not in ``holdout_hz``: its screening pick
and rounds see only those cells; it then predicts the held-out cells by a simulation at its optimum.
The full fit shares the hold-out fit's first round (the same points, every cell scored) and refines
on its own.

Uncertainty (:class:`Fit`): the Gauss-Newton covariance of the surrogate at the optimum, scaled by
the misfit (``stderr``: how far the parameters can move before the residuals grow by one standard
deviation), and a bootstrap over the noise seeds (``seed_sd``: the last round's cells resampled over
seeds, its surface refitted and minimised again; with two seeds only three resamples differ, so it
is a rough indicator).  Nothing here writes a file.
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
from resetfx.experiments.response_surface import design_points, fit_surface, minimise

#: A model cell within this factor of the measured one counts as reproduced.
WITHIN = 1.5
#: Half-width of every round's design on the [0, 1]-scaled unknowns.  Not shrunk from round to
#: round: the paper's unknowns trade off along a valley of the objective (``Fit.valley``), and a
#: smaller box sees more of the model's steps than of the valley's curvature (tried: with the radius
#: halved, both fits stopped on the edge of their last box).
RADIUS = 0.25
#: Rounds of each fit (default), each centred on the previous round's minimum.
ROUNDS = 2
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
    #: The one-standard-deviation move of every unknown along the least determined combination of
    #: them (the eigenvector of the Gauss-Newton matrix with the smallest eigenvalue): a valley of
    #: the objective when the unknowns trade off against each other.
    valley: tuple[float, ...] = ()

    def point(self) -> ModelPoint:
        return ModelPoint.of(dict(zip(self.names, self.values)))

    def as_dict(self) -> dict:
        valley = self.valley or (0.0,) * len(self.names)
        return {n: {"value": v, "stderr": s, "seed_sd": b, "valley_1sd": d, "unit": UNKNOWNS[n].unit}
                for n, v, s, b, d in zip(self.names, self.values, self.stderr, self.seed_sd, valley)}

    def valley_text(self) -> str:
        """The least determined combination in words: ``"plant_gain +0.07, ..."`` (empty for one unknown)."""
        if len(self.names) < 2 or not self.valley:
            return ""
        return ", ".join(f"{n} {d:+.2g}" for n, d in zip(self.names, self.valley))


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
    #: The calibrated model's spread over the noise seeds (max - min), in the statistic's units.
    spread: float = 0.0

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

    def within_spread(self) -> list[tuple[str, str]]:
        """The rows out of the measured order at the calibrated point whose every inverted pair differs
        by no more than the model's own seed-to-seed spread of either cell: orders the model does not
        resolve with its seeds (the others are real differences from the measurement)."""
        rows: dict[tuple[str, str], list[CellResult]] = {}
        for c in self.cells:
            rows.setdefault((c.table, c.row), []).append(c)
        out = []
        for t, r, ok in self.rankings():
            if ok:
                continue
            cs = rows[(t, r)]
            pairs = [(a, b) for a in cs for b in cs if a.measured < b.measured and not a.calibrated < b.calibrated]
            if all(abs(a.calibrated - b.calibrated) <= max(a.spread, b.spread) for a, b in pairs):
                out.append((t, r))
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


def _cost(space: "_Space", ev: Evaluation, mask: np.ndarray) -> float:
    """The objective on the cells of ``mask``: the sum of squared log ratios."""
    r = space.residuals(ev)[mask]
    return float(np.sum(r * r))


def _snap(x: np.ndarray) -> np.ndarray:
    """A fit round's result on a 1e-9 grid of the ranges.  The regression and the minimiser run on
    LAPACK/BLAS, whose CPU-specific kernels differ in the last bits; the loop model is a step function
    of the unknowns, so the next round (and the fitted values) must not see those bits."""
    return np.round(np.asarray(x, dtype=float), 9)


def _sig(values) -> tuple[float, ...]:
    """Derived figures (uncertainties, the objective) to 6 significant digits, for the same reason."""
    return tuple(float(f"{float(v):.6g}") for v in values)


class _Space:
    """The fitted unknowns on [0, 1]: x <-> values <-> :class:`ModelPoint`, and the residuals of an evaluation."""

    def __init__(self, fit: tuple, measured: Measured):
        self.names = tuple(n for n, _ in fit)
        self.bounds = dict(fit)
        self.to_value, self.to_x = _scales(self.names)
        self.measured = measured
        self.meas = np.array([c.value for c in measured.cells])

    def value(self, name: str, x: float) -> float:
        lo, hi = self.bounds[name]
        return min(max(self.to_value(name, lo, hi, float(x)), lo), hi)

    def point(self, x) -> ModelPoint:
        return ModelPoint.of({n: self.value(n, xi) for n, xi in zip(self.names, x)})

    def x_of(self, values: dict) -> np.ndarray:
        x = [self.to_x(n, *self.bounds[n], values.get(n, UNKNOWNS[n].nominal)) for n in self.names]
        return np.clip(np.array(x, dtype=float), 0.0, 1.0)

    def residuals(self, ev: Evaluation, weights=None) -> np.ndarray:
        return np.log(np.maximum(_model_cells(ev, self.measured, weights), 1e-9) / self.meas)

    def dvalue_dx(self, x) -> np.ndarray:
        """d value / d x per unknown at ``x`` (the chain rule of the scaling, for the uncertainty)."""
        out = []
        for n, xi in zip(self.names, x):
            a, b = max(xi - 1e-6, 0.0), min(xi + 1e-6, 1.0)
            out.append((self.value(n, b) - self.value(n, a)) / (b - a))
        return np.abs(np.array(out))


@dataclass(frozen=True)
class _Round:
    """One round's design points, their evaluations and the fitted surface."""

    points: np.ndarray
    evaluations: tuple
    surface: object


def _round(evaluate: Evaluator, space: _Space, center, radius: float, prog: Progress) -> _Round:
    pts = design_points(center, radius)
    evs = []
    for x in pts:
        before = len(evaluate.cache)
        evs.append(evaluate(space.point(x)))
        if len(evaluate.cache) > before:
            prog.step("evaluations")
    surface = fit_surface(pts, np.array([space.residuals(ev) for ev in evs]), radius)
    return _Round(pts, tuple(evs), surface)


def _fit(evaluate: Evaluator, space: _Space, mask: np.ndarray, start: np.ndarray, rounds: int,
         prog: Progress) -> tuple[Fit, Evaluation]:
    """Rounds of response surfaces on the cells of ``mask`` from ``start`` (x on [0, 1]).  A point
    evaluated before (the evaluator is memoised) costs nothing: two fits from the same start share
    their first round."""
    before = len(evaluate.cache)
    x = np.asarray(start, dtype=float)
    for _ in range(rounds):
        rnd = _round(evaluate, space, x, RADIUS, prog)
        costs = [_cost(space, ev, mask) for ev in rnd.evaluations]
        x = _snap(minimise(rnd.surface, mask, [rnd.surface.center, rnd.points[int(np.argmin(costs))], x]))
    ev = evaluate(space.point(x))
    surf = rnd.surface
    # uncertainty, in the unknowns' own units, from the surrogate at the optimum
    J = surf.jacobian(x)[mask]
    r = space.residuals(ev)[mask]
    m, p = J.shape
    JtJ_inv = np.linalg.pinv(J.T @ J)
    s2 = float(np.sum(r * r)) / max(m - p, 1)
    dv = space.dvalue_dx(x)
    stderr = np.sqrt(np.maximum(np.diag(JtJ_inv) * s2, 0.0)) * dv
    # the least determined combination: the eigenvector of J^T J with the smallest eigenvalue, as the
    # one-standard-deviation move of every unknown along it (signed, in their units)
    lam, vec = np.linalg.eigh(J.T @ J)
    v = vec[:, 0] * (1.0 if vec[np.argmax(np.abs(vec[:, 0])), 0] > 0 else -1.0)
    valley = v * math.sqrt(s2 / max(lam[0], 1e-300)) * dv
    # bootstrap over seeds: the last round's cells resampled over the seeds, its surface refitted
    rng = np.random.default_rng(12345)
    ns = len(evaluate.seeds)
    moves = []
    for _ in range(BOOTSTRAP if ns > 1 else 0):
        w = np.bincount(rng.integers(0, ns, ns), minlength=ns).astype(float)
        sb = fit_surface(rnd.points, np.array([space.residuals(e, w) for e in rnd.evaluations]), surf.radius)
        moves.append(minimise(sb, mask, [x]) - x)
    seed_sd = (np.std(np.array(moves), axis=0) * dv) if moves else np.zeros(p)
    values = tuple(space.value(n, xi) for n, xi in zip(space.names, x))
    how = (f"{rounds} rounds of {len(rnd.points)} points, radius {surf.radius:g} of each range; "
           f"the quadratics' lack of fit {surf.lack_of_fit:.3f} (rms log ratio)")
    # a minimum on the last box's edge (not at a range's end): the objective still falls beyond it
    edge = [n for n, xi, ci in zip(space.names, x, surf.center)
            if abs(xi - ci) >= surf.radius * (1.0 - 1e-6) and 1e-9 < xi < 1.0 - 1e-9]
    if edge:
        how += "; the minimum is on the edge of the last round's box in " + ", ".join(edge)
    return (Fit(space.names, values, _sig(stderr), _sig(seed_sd), _sig([np.sum(r * r)])[0], int(m),
                len(evaluate.cache) - before, how, _sig(valley)), ev)


def calibrate(setup: PaperSetup, measured: Measured, fit: tuple | None = None, holdout_hz=None, seeds=None,
              settings: ReproSettings = ReproSettings(), quiet: bool = False, rounds: int = ROUNDS) -> Calibration:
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
    rounds : int
        Response-surface rounds of each fit (1..6); each evaluates 1 + 2p + 2^p points (5 for one
        unknown), the hold-out and the full fit share the first.

    Returns
    -------
    Calibration
    """
    t0 = time.perf_counter()
    fit = tuple(measured.fit if fit is None else fit)
    if not fit:
        raise SpecError("calibrate.fit", "names no unknown", "name = [lo, hi] of: " + ", ".join(UNKNOWNS))
    if not (isinstance(rounds, int) and 1 <= rounds <= 6):
        raise SpecError("calibrate.rounds", f"{rounds!r:.20} is out of range", "1..6")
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
    space = _Space(fit, measured)
    held = np.array([measured.experiments[c.experiment].freq_hz in hz for c in measured.cells])
    p = len(fit)
    per_round = len(design_points(np.full(p, 0.5), RADIUS))
    est = 1 + 2 ** p + per_round * (2 * rounds - 1 if hz else rounds) + 2
    prog = Progress("calibrate", est, quiet, unit="evaluations")
    nominal = _model_cells(evaluate(ModelPoint.of({})), measured)
    prog.step("evaluations")
    # the start: the best of a small screening design on the cells the (first) fit may see
    design = [(pt, evaluate(ModelPoint.of(pt))) for pt in _design(fit)]
    prog.step("evaluations", len(design) - 1)
    fitted = ~held if hz else np.ones(len(measured.cells), dtype=bool)
    start = space.x_of(min(design, key=lambda d: _cost(space, d[1], fitted))[0])
    hold = None
    hold_cells = np.full(len(measured.cells), np.nan)
    if hz:
        hold, hev = _fit(evaluate, space, ~held, start, rounds, prog)
        hold_cells = _model_cells(hev, measured)
    # from the same start: the first round's points are the hold-out fit's, every cell scored
    full, fev = _fit(evaluate, space, np.ones(len(measured.cells), dtype=bool), start, rounds, prog)
    prog.done()
    cal = _model_cells(fev, measured)
    spread = np.ptp(fev.per_seed, axis=1)
    cells = tuple(CellResult(c.table, c.row, measured.experiments[c.experiment].sequence, c.statistic,
                             measured.experiments[c.experiment].freq_hz, c.value, float(nominal[i]), float(cal[i]),
                             bool(held[i]), float(hold_cells[i]), float(spread[c.experiment, c.stat_index]))
                  for i, c in enumerate(measured.cells))
    return Calibration(measured.source, full, hold, hz, cells, seeds, measured.noise_model, setup.describe(),
                       time.perf_counter() - t0, evaluate.runs, evaluate.samples, len(evaluate.cache))
