"""Closed-loop experiments of the paper on the cycle-accurate loop: sweeps, step responses, float vs fixed.

This module owns *which simulations the paper's figures need and what they measure*.  Every study
runs its simulations through :func:`resetfx.emulation.batch.run_batch` (compiled, both cores) and
returns a frozen result; it writes nothing (the CSV, JSON and PNG files of each result are written
by :mod:`resetfx.reports.experiment_files`):

* :func:`sensitivity_sweep`: pseudo-sensitivity ``S(w) = max|e(t)| / |r|`` over ``t >= t_ss``
  (paper eq. (8)) and the maximum control input in DAC codes, over frequency x
  sequence x noise level, beside the DF-based sensitivity ``|1/(1 + L_1)|`` of
  :func:`resetfx.analysis.margins.df_sensitivity` (paper Fig. 7); with ``shaping=True`` the
  shaping-filter variant, and :func:`shaping_sweep` both side by side (Fig. 10);
* :func:`step_responses`: the four sequences' step responses with overshoot, rise time, settling
  time and the residual error (Fig. 11);
* :func:`float_vs_fixed`: the same scenarios with the fixed-point IR and with the float64
  controller in the identical loop, side by side;
* :func:`own_step_response`: the step response of a spec's own design, fixed point and float64.

``e(t)`` is the error the FPGA sees, ``ref_counts - count`` (the signal entering C(z) in Fig. 6,
i.e. including measurement noise and encoder quantisation); the true position
error ``r - y`` is recorded as well (``max_abs_err_m``).

Steady state: ``t_ss = max(settle_periods / f, settle_min_s)`` and the statistics window is
``max(measure_periods / f, measure_min_s)`` long (defaults 3 periods / 0.5 s and 3 periods /
0.25 s, see :class:`resetfx.emulation.config.Scenario`).

The loop, gain and word lengths of a run are a :class:`resetfx.experiments.paper.PaperSetup`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from resetfx.analysis.margins import df_sensitivity
from resetfx.core.errors import SpecError
from resetfx.emulation import batch, config, float_controller
from resetfx.flow import loop_setup
from resetfx.emulation.batch import Job
from resetfx.emulation.config import Scenario
from resetfx.experiments.paper import PAPER_NOISE_LEVELS, PAPER_SEQUENCES, SUMMARY_COLUMN, PaperSetup, run_jobs
from resetfx.model.controller import SEQUENCE_NAMES


# ---------------------------------------------------------------------------------------------
# Pseudo-sensitivity sweep
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepResult:
    """Rows of a sweep: one per (sequence, noise level, frequency), statistics averaged over seeds,
    with the run's settings (what its JSON file records)."""

    rows: tuple[dict, ...]
    freqs_hz: np.ndarray
    sequences: tuple[int, ...]
    noise_levels: tuple[float, ...]
    shaping: bool
    df_sensitivity: np.ndarray        # |S_DF| at freqs_hz (same for every sequence)
    wall_s: float
    samples: int
    setup: dict = field(default_factory=dict)      # PaperSetup.describe()
    amplitude_m: float = 10e-6
    disturbance_level: float = 0.1
    noise_model: str = "uniform"
    seeds: tuple[int, ...] = (0,)

    def value(self, key: str, sequence: int, noise_level: float) -> np.ndarray:
        """Column ``key`` of the rows of one sequence and noise level, over frequency."""
        out = [r[key] for r in self.rows if r["sequence"] == sequence and r["noise_level"] == noise_level]
        return np.array(out, dtype=float)


def default_freqs_hz(n: int = 20, f_min_hz: float = 1.0, f_max_hz: float = 1000.0) -> np.ndarray:
    """``n`` log-spaced frequencies from ``f_min_hz`` to ``f_max_hz`` (the sweeps' grid)."""
    return np.logspace(math.log10(f_min_hz), math.log10(f_max_hz), int(n))


def sensitivity_sweep(setup: PaperSetup | None = None, freqs_hz=None, sequences=PAPER_SEQUENCES,
                      noise_levels=PAPER_NOISE_LEVELS, amplitude_m: float = 10e-6, disturbance_level: float = 0.1,
                      noise_model: str = "uniform", seeds=(0,), shaping: bool = False, scenario_kw: dict | None = None,
                      quiet: bool = False, label: str | None = None) -> SweepResult:
    """Pseudo-sensitivity and maximum control input over frequency x sequence x noise level.

    Parameters
    ----------
    setup : PaperSetup, optional
        Loop, gain and word lengths (default: the paper's).
    freqs_hz : array_like, optional
        Reference frequencies (default :func:`default_freqs_hz`).
    sequences, noise_levels : sequence
        The sequences of Table I and the noise levels (fractions of the amplitude).
    amplitude_m, disturbance_level, noise_model, seeds, scenario_kw
        The scenarios (see :class:`resetfx.emulation.config.Scenario`); statistics are averaged over seeds.
    shaping : bool
        With the shaping filter.
    quiet : bool
        No progress output.
    label : str, optional
        Progress label (default ``sweep`` / ``sweep_shaping``).

    Returns
    -------
    SweepResult
    """
    setup = setup or PaperSetup()
    freqs = default_freqs_hz() if freqs_hz is None else np.asarray(freqs_hz, dtype=float)
    if freqs.ndim != 1 or freqs.size == 0 or np.any(freqs <= 0):
        raise SpecError("sweep.freqs_hz", "must be a non-empty 1-D array of positive frequencies", "> 0 Hz")
    for s in sequences:
        if s not in PAPER_SEQUENCES:
            raise SpecError("sweep.sequences", f"unknown sequence {s!r}", "1, 2, 3, 4")
    kw = dict(scenario_kw or {})
    jobs = []
    for s in sequences:
        ir = setup.ir(s, shaping)
        for lvl in noise_levels:
            for f in freqs:
                for sd in seeds:
                    sc = Scenario(amplitude_m=amplitude_m, freq_hz=float(f), noise_level=float(lvl),
                                  noise_model=noise_model, disturbance_level=disturbance_level, seed=int(sd), **kw)
                    jobs.append(Job(ir, sc, tag=(s, float(lvl), float(f), int(sd))))
    br = run_jobs(jobs, setup.cfg, label or ("sweep_shaping" if shaping else "sweep"), quiet)
    amp_counts = amplitude_m / setup.cfg.encoder_resolution_m
    acc: dict = {}
    for j, row in zip(jobs, br.summary):
        acc.setdefault(j.tag[:3], []).append(row)
    w = 2 * np.pi * freqs
    sdf = df_sensitivity_abs(setup, w, shaping)
    F = SUMMARY_COLUMN
    rows = []
    for s in sequences:
        for lvl in noise_levels:
            for i, f in enumerate(freqs):
                a = np.array(acc[(s, float(lvl), float(f))])
                rows.append({
                    "sequence": s, "shaping": int(shaping), "noise_level": float(lvl), "freq_hz": float(f),
                    "amplitude_m": amplitude_m, "s_pseudo": float(np.mean(a[:, F["max_abs_e_counts"]]) / amp_counts),
                    "s_pseudo_true": float(np.mean(a[:, F["max_abs_err_m"]]) / amplitude_m),
                    "max_abs_e_counts": float(np.mean(a[:, F["max_abs_e_counts"]])),
                    "max_abs_dac_code": float(np.mean(a[:, F["max_abs_dac"]])),
                    "dac_saturated_samples": float(np.mean(a[:, F["dac_saturated"]])),
                    "resets": float(np.mean(a[:, F["resets"]])),
                    "overflow_events": float(np.sum(a[:, F["overflow_events"]])),
                    "df_sensitivity_abs": float(sdf[i]), "seeds": len(seeds)})
    return SweepResult(tuple(rows), freqs, tuple(sequences), tuple(float(x) for x in noise_levels), shaping, sdf,
                       br.wall_s, br.samples, setup.describe([(s, shaping) for s in sequences]), amplitude_m, disturbance_level, noise_model,
                       tuple(seeds))


def df_sensitivity_abs(setup: PaperSetup, omega_rad_s, shaping: bool = False) -> np.ndarray:
    """|1/(1 + L_1(j omega))| of the continuous loop (DF of the reset element); the loop gain is the
    same in every units reading, so it is evaluated with Kp and P in the plant's own units."""
    ctrl = replace(setup.design, kp=setup.kp_native_value).controller(1, shaping=shaping)
    return np.abs(np.atleast_1d(df_sensitivity(ctrl, setup.cfg.plant.ss(), omega_rad_s)))


@dataclass(frozen=True)
class ShapingResult:
    """The same sweep without (``plain``) and with (``shaped``) the shaping filter, at one noise level."""

    plain: SweepResult
    shaped: SweepResult
    noise_level: float


#: The sequences of the shaping comparison (Fig. 10).
SHAPING_SEQUENCES = (1, 4)


def shaping_sweep(setup: PaperSetup | None = None, freqs_hz=None, sequences=SHAPING_SEQUENCES, noise_level: float = 0.03,
                  quiet: bool = False, **kw) -> ShapingResult:
    """Fig. 10: sequences 1 and 4 at 3 % noise with and without the
    shaping filter.

    Parameters
    ----------
    setup, freqs_hz, sequences, quiet
        As for :func:`sensitivity_sweep`.
    noise_level : float
        The one noise level (fraction of the amplitude).
    **kw
        Further arguments of :func:`sensitivity_sweep` (amplitude, disturbance, seeds, ...).

    Returns
    -------
    ShapingResult
    """
    setup = setup or PaperSetup()
    plain = sensitivity_sweep(setup, freqs_hz, sequences, (noise_level,), shaping=False, quiet=quiet,
                              label="sweep_noshaping", **kw)
    shaped = sensitivity_sweep(setup, freqs_hz, sequences, (noise_level,), shaping=True, quiet=quiet,
                               label="sweep_shaping", **kw)
    return ShapingResult(plain, shaped, noise_level)


# ---------------------------------------------------------------------------------------------
# Step responses
# ---------------------------------------------------------------------------------------------

def step_metrics(t_s: np.ndarray, y: np.ndarray, final: float, tail_s: float = 0.5) -> dict:
    """Overshoot (% of the step), 10-90 % rise time, 2 % settling time, and the residual error
    over the last ``tail_s`` (max |y - final| as % of the step, and its mean)."""
    y = np.asarray(y, dtype=float) / final
    t = np.asarray(t_s)
    i10 = int(np.argmax(y >= 0.1)) if np.any(y >= 0.1) else len(y) - 1
    i90 = int(np.argmax(y >= 0.9)) if np.any(y >= 0.9) else len(y) - 1
    outside = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
    settle = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < len(t) else (
        float("inf") if outside.size else 0.0)
    tail = t >= t[-1] - tail_s
    return {"overshoot_pct": float(100 * max(0.0, y.max() - 1.0)), "rise_time_s": float(t[i90] - t[i10]),
            "settling_time_2pct_s": settle, "tail_max_abs_error_pct": float(100 * np.max(np.abs(y[tail] - 1.0))),
            "tail_mean_error_pct": float(100 * np.mean(1.0 - y[tail]))}


@dataclass(frozen=True)
class StepResult:
    """Step responses: one row of metrics per sequence and the traces (sequence -> trace)."""

    rows: tuple[dict, ...]
    traces: dict
    amplitude_m: float
    duration_s: float
    setup: dict = field(default_factory=dict)      # PaperSetup.describe()


def step_responses(setup: PaperSetup | None = None, amplitude_m: float = 10e-6, duration_s: float = 2.0,
                   sequences=PAPER_SEQUENCES, quiet: bool = False) -> StepResult:
    """Step responses of the four sequences (no noise, no disturbance).

    Parameters
    ----------
    setup : PaperSetup, optional
        Loop, gain and word lengths (default: the paper's).
    amplitude_m, duration_s : float
        Step height (m) and run length (s).
    sequences : sequence of int
        Which sequences of Table I.
    quiet : bool
        No progress output.

    Returns
    -------
    StepResult
    """
    setup = setup or PaperSetup()
    jobs = [Job(setup.ir(s), Scenario(reference="step", amplitude_m=amplitude_m, duration_s=duration_s,
                                      t_ss_s=duration_s / 2), tag=(s,)) for s in sequences]
    br = run_jobs(jobs, setup.cfg, "steps", quiet, record=True)
    rows = []
    for j, tr in zip(jobs, br.traces):
        m = step_metrics(tr.t_s, tr.position_m, amplitude_m)
        rows.append({"sequence": j.tag[0], "name": SEQUENCE_NAMES[j.tag[0]], "amplitude_m": amplitude_m, **m,
                     "max_abs_dac_code": float(np.max(np.abs(tr.dac))),
                     "dac_saturated_samples": int(np.sum(np.abs(tr.dac) >= setup.cfg.dac_max)),
                     "resets": int(np.sum(tr.resets))})
    return StepResult(tuple(rows), {j.tag[0]: tr for j, tr in zip(jobs, br.traces)}, amplitude_m, duration_s,
                      setup.describe([(s, False) for s in sequences]))


@dataclass(frozen=True)
class OwnStepResult:
    """Step response of one design: metric rows and traces of the fixed-point IR and float64."""

    rows: tuple[dict, ...]
    labels: tuple[str, ...]
    traces: tuple
    amplitude_m: float
    duration_s: float


def own_step_response(spec, design, amplitude_m: float = 10e-6, duration_s: float = 1.0) -> OwnStepResult:
    """Step response of the spec's controller, fixed point (IR) and float64, in the spec's loop.

    Parameters
    ----------
    spec : resetfx.flow.spec.Spec
        The design spec (its loop hardware).
    design : resetfx.flow.pipeline.Design
        The built design (IR, discrete controller, policy).
    amplitude_m, duration_s : float
        Step height (m) and run length (s).

    Returns
    -------
    OwnStepResult
    """
    cfg = replace(loop_setup.loop_config_from_spec(spec), latency_ticks=design.ir.latency_cycles) \
        if "latency_ticks" in config.LoopConfig.__dataclass_fields__ else loop_setup.loop_config_from_spec(spec)
    sc = Scenario(reference="step", amplitude_m=amplitude_m, duration_s=duration_s, t_ss_s=duration_s / 2)
    fl = float_controller.FloatLoopController(design.dc, "half_up", design.policy.input_bits, design.ir.latency_cycles,
                                  *design.ir.reset_law)
    br = batch.run_batch([Job(design.ir, sc), Job(fl, sc)], cfg, record=True, parallel=False)
    labels = ("fixed point (IR)", "float64")
    rows = []
    for label, tr in zip(labels, br.traces):
        m = step_metrics(tr.t_s, tr.position_m, amplitude_m)
        rows.append({"controller": label, **m, "max_abs_dac_code": float(np.max(np.abs(tr.dac))),
                     "resets": int(np.sum(tr.resets))})
    return OwnStepResult(tuple(rows), labels, tuple(br.traces), amplitude_m, duration_s)


# ---------------------------------------------------------------------------------------------
# Float vs fixed point
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FloatVsFixedResult:
    """One row per (sequence, frequency): fixed point and float64 side by side; ``example`` is
    (sequence, frequency, fixed trace, float trace) of the first case (None without cases)."""

    rows: tuple[dict, ...]
    noise_level: float
    example: tuple | None
    setup: dict = field(default_factory=dict)      # PaperSetup.describe()


def float_vs_fixed(setup: PaperSetup | None = None, freqs_hz=(1.0, 10.0, 100.0), sequences=PAPER_SEQUENCES,
                   noise_level: float = 0.01, amplitude_m: float = 10e-6, disturbance_level: float = 0.1,
                   noise_model: str = "uniform", seed: int = 0, quiet: bool = False,
                   shaping: bool = False) -> FloatVsFixedResult:
    """The same scenarios with the fixed-point IR and the float64 controller, identical loop and signals.

    Parameters
    ----------
    setup : PaperSetup, optional
        Loop, gain and word lengths (default: the paper's).
    freqs_hz, sequences : sequence
        The cases: every sequence at every reference frequency.
    noise_level, amplitude_m, disturbance_level, noise_model, seed
        The scenario (see :class:`resetfx.emulation.config.Scenario`).
    quiet : bool
        No progress output.
    shaping : bool
        The shaping filter decides the reset instants (both controllers), as in a ``shaping = true`` spec.

    Returns
    -------
    FloatVsFixedResult
    """
    setup = setup or PaperSetup()
    jobs = []
    for s in sequences:
        for f in freqs_hz:
            sc = Scenario(amplitude_m=amplitude_m, freq_hz=float(f), noise_level=noise_level, noise_model=noise_model,
                          disturbance_level=disturbance_level, seed=seed)
            jobs.append(Job(setup.ir(s, shaping), sc, tag=(s, float(f), "fixed")))
            jobs.append(Job(setup.float_controller(s, shaping), sc, tag=(s, float(f), "float")))
    br = run_jobs(jobs, setup.cfg, "float-vs-fixed", quiet, record=True)
    rows = []
    F = SUMMARY_COLUMN
    for i in range(0, len(jobs), 2):
        s, f, _ = jobs[i].tag
        a, b = br.summary[i], br.summary[i + 1]
        ta, tb = br.traces[i], br.traces[i + 1]
        k = ta.k_ss
        rows.append({"sequence": s, "freq_hz": f, "noise_level": noise_level,
                     "fixed_max_abs_e_counts": a[F["max_abs_e_counts"]], "float_max_abs_e_counts": b[F["max_abs_e_counts"]],
                     "fixed_max_abs_dac_code": a[F["max_abs_dac"]], "float_max_abs_dac_code": b[F["max_abs_dac"]],
                     "max_abs_position_diff_m": float(np.max(np.abs(ta.position_m[k:] - tb.position_m[k:]))),
                     "max_abs_dac_diff_code": float(np.max(np.abs(ta.dac[k:].astype(float) - tb.dac[k:]))),
                     "fixed_resets": a[F["resets"]], "float_resets": b[F["resets"]],
                     "fixed_overflow_events": a[F["overflow_events"]]})
    # only the first case's traces are kept (the figure's): the others could be large
    example = (jobs[0].tag[0], jobs[0].tag[1], br.traces[0], br.traces[1]) if jobs else None
    # which firmware ran: the digest of each fixed-point IR (the generated code's, for the spec's own)
    described = {**setup.describe([(s, shaping) for s in sequences]), "shaping": bool(shaping),
                 "ir_digests": {str(s): setup.ir(s, shaping).digest() for s in sequences}}
    return FloatVsFixedResult(tuple(rows), noise_level, example, described)
