"""Closed-loop experiments of the paper on the cycle-accurate loop: sweeps, step responses, float vs fixed.

This module owns *which simulations the paper's figures need and how their results are written*.
Every function runs its simulations through :func:`resetfx.emulation.batch.run_batch` (compiled, both cores)
and writes CSV + JSON + PNG (matplotlib, Agg back-end) into the folder it is given, a
:class:`resetfx.reports.outputs.OutputDir` or a path opened as one (atomic writes, PNGs with fixed
metadata, the README's folder rules):

* :func:`sensitivity_sweep`: pseudo-sensitivity ``S(w) = max|e(t)| / |r|`` over ``t >= t_ss``
  (paper eq. ``new sensitivity``) and the maximum control input in DAC codes, over frequency x
  sequence x noise level, beside the DF-based sensitivity ``|1/(1 + L_1)|`` of
  :func:`resetfx.analysis.hosidf.df_sensitivity` (paper Fig. ``S and C``); with ``shaping=True`` the
  shaping-filter variant (Fig. ``S with additional control2``);
* :func:`step_responses`: the four sequences' step responses with overshoot, rise time, settling
  time and the residual error (Fig. ``stepresponse``);
* :func:`float_vs_fixed`: the same scenarios with the fixed-point IR and with the float64
  controller in the identical loop, side by side.

``e(t)`` is the error the FPGA sees, ``ref_counts - count`` (the signal entering C(z) in Fig.
``Block diagram``, i.e. including measurement noise and encoder quantisation); the true position
error ``r - y`` is recorded as well (``max_abs_err_m``).

Steady state: ``t_ss = max(settle_periods / f, settle_min_s)`` and the statistics window is
``max(measure_periods / f, measure_min_s)`` long (defaults 3 periods / 0.5 s and 3 periods /
0.25 s, see :class:`resetfx.emulation.config.Scenario`).

:class:`PaperSetup` bundles the loop configuration, the proportional gain in counts -> codes and
the word-length policy, and builds (and caches) the IRs of the four sequences.
"""
from __future__ import annotations

import csv
import functools
import io
import json
import math
import sys
import time
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from resetfx.analysis import hosidf as analysis
from resetfx.core import budget
from resetfx.model import discretise, blocks as model
from resetfx.emulation.batch import BatchResult, Job, run_batch
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.emulation.float_controller import FloatLoopController
from resetfx.emulation.loop_blocks import N_SUMMARY, SUMMARY_INDEX
from resetfx.fixedpoint import quantise
from resetfx.core.errors import SpecError
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.reports.outputs import OutputDir
from resetfx.core.progress import Progress

PAPER_SEQUENCES = (1, 2, 3, 4)
PAPER_NOISE_LEVELS = (0.001, 0.01, 0.03)


@functools.lru_cache(maxsize=None)
def _kp_native_100hz() -> float:
    """Kp that gives the paper's 100 Hz DF crossover with P(s) numerically as written (43.48)."""
    return analysis.kp_for_crossover(model.PiCgLpDesign(), model.paper_plant_ss())


@dataclass(frozen=True)
class PaperSetup:
    """Loop hardware, controller gain and word lengths of a run of the paper's PI+CgLp.

    ``kp_native`` is the proportional gain in the plant's own units (plant-input unit per
    plant-output unit); None means "tuned for the 100 Hz DF crossover" (43.48 with P numerically
    as written, identical in every units reading).  :attr:`kp_counts_codes` converts it to the
    FPGA's DAC codes per encoder count with :meth:`resetfx.model.plant.PlantSpec.gain_to_counts_codes`.
    """

    cfg: LoopConfig = field(default_factory=LoopConfig)
    kp_native: float | None = None
    policy: quantise.WordLengthPolicy = field(default_factory=lambda: quantise.POLICIES["default"])
    method: str = "tustin"
    design: model.PiCgLpDesign = field(default_factory=model.PiCgLpDesign)
    _cache: dict = field(default=None, init=False, compare=False, hash=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "_cache", {})     # per instance; dataclasses.replace() starts afresh
        if not isinstance(self.cfg, LoopConfig):
            raise SpecError("setup.cfg", f"expected a LoopConfig, got {type(self.cfg).__name__}", "a LoopConfig")
        if isinstance(self.policy, str):
            if self.policy not in quantise.POLICIES:
                raise SpecError("setup.policy", f"unknown policy {self.policy!r}", ", ".join(quantise.POLICIES))
            object.__setattr__(self, "policy", quantise.POLICIES[self.policy])
        if self.kp_native is not None:
            v = float(self.kp_native)
            if not math.isfinite(v) or v <= 0:
                raise SpecError("setup.kp_native", f"must be positive, got {self.kp_native!r}", "> 0")
        if self.policy.dac_bits != self.cfg.dac_bits:
            raise SpecError("setup.policy.dac_bits", f"IR DAC width {self.policy.dac_bits} differs from the loop's "
                            f"{self.cfg.dac_bits}", "the same DAC width in policy and LoopConfig")

    @staticmethod
    def ideal(kp_native: float | None = None) -> "PaperSetup":
        """An idealised loop for the paper's *simulation* section: 1 nm encoder, 24-bit DAC (no
        saturation, negligible quantisation), same plant and controller."""
        cfg = LoopConfig(encoder_resolution_m=1e-9, dac_bits=24)
        pol = replace(quantise.POLICIES["default"], input_bits=24, dac_bits=24)
        return PaperSetup(cfg, kp_native, pol)

    @property
    def kp_native_value(self) -> float:
        return float(self.kp_native) if self.kp_native is not None else _kp_native_100hz()

    @property
    def kp_counts_codes(self) -> float:
        c = self.cfg
        return c.plant.gain_to_counts_codes(self.kp_native_value, c.dac_lsb_v, c.encoder_resolution_m)

    def counts_design(self) -> model.PiCgLpDesign:
        return replace(self.design, kp=self.kp_counts_codes)

    def discrete(self, sequence: int, shaping: bool = False) -> discretise.DiscreteController:
        key = ("dc", sequence, shaping)
        if key not in self._cache:
            ctrl = self.counts_design().controller(sequence, shaping=shaping)
            self._cache[key] = discretise.discretise(ctrl, self.cfg.rate_hz, self.method)
        return self._cache[key]

    def ir(self, sequence: int, shaping: bool = False) -> ControllerIR:
        key = ("ir", sequence, shaping)
        if key not in self._cache:
            self._cache[key] = quantise.build_ir(self.discrete(sequence, shaping), self.policy)
        return self._cache[key]

    def float_controller(self, sequence: int, shaping: bool = False) -> FloatLoopController:
        key = ("fl", sequence, shaping)
        if key not in self._cache:
            ir = self.ir(sequence, shaping)
            self._cache[key] = FloatLoopController(self.discrete(sequence, shaping), "half_up",
                                                   self.policy.input_bits, ir.latency_cycles, *ir.reset_law)
        return self._cache[key]

    def describe(self) -> dict:
        c = self.cfg
        return {"plant_units": c.plant.label(), "kp_native": self.kp_native_value,
                "kp_counts_codes": self.kp_counts_codes, "encoder_resolution_m": c.encoder_resolution_m,
                "encoder_rounding": c.encoder_rounding, "dac_bits": c.dac_bits, "dac_lsb_v": c.dac_lsb_v,
                "clock_hz": c.clock_hz, "rate_hz": c.rate_hz, "policy": self.policy.label(), "method": self.method}


# ---------------------------------------------------------------------------------------------
# Running many jobs with progress
# ---------------------------------------------------------------------------------------------

def run_jobs(jobs: Sequence[Job], cfg: LoopConfig, label: str = "loop", quiet: bool = False, record: bool = False,
             parallel: bool = True, chunks: int = 8) -> BatchResult:
    """:func:`resetfx.emulation.batch.run_batch` in a few chunks, to show progress; results identical."""
    jobs = list(jobs)
    prog = Progress(label, len(jobs), quiet)
    if not jobs:
        return run_batch(jobs, cfg, record, parallel)
    n_chunks = max(1, min(int(chunks), len(jobs) // 4 or 1))
    # more chunks when the jobs are long (a high loop rate): each batch's arrays then stay within
    # half the memory budget, which run_batch checks (the interleaving keeps chunks alike)
    total = sum(j.scenario.n_samples(cfg.rate_hz) for j in jobs)
    need = math.ceil(budget.loop_batch_bytes(total, record) / (budget.MEMORY_BUDGET_BYTES / 2))
    n_chunks = min(len(jobs), max(n_chunks, need))
    # interleave so every chunk has a similar mix of long (low-frequency) and short runs
    idx = np.arange(len(jobs))
    parts = [idx[i::n_chunks] for i in range(n_chunks)]
    summary = np.zeros((len(jobs), N_SUMMARY))
    traces = [None] * len(jobs) if record else None
    wall, samples = 0.0, 0
    for p in parts:
        br = run_batch([jobs[i] for i in p], cfg, record, parallel)
        summary[p] = br.summary
        if record:
            for k, i in enumerate(p):
                traces[i] = br.traces[k]
        wall += br.wall_s
        samples += br.samples
        prog.step("simulations", len(p))
    prog.done()
    return BatchResult(tuple(jobs), summary, traces, wall, samples)


# ---------------------------------------------------------------------------------------------
# Output helpers
# ---------------------------------------------------------------------------------------------

def _outdir(outdir) -> OutputDir:
    """The folder to write into.  An OutputDir (or a ``sub`` of one) is used as it is, so the files
    are recorded with the caller's run and cleaned up by it; a path is opened as a new OutputDir.
    A caller writing several times into one folder converts it once and passes the OutputDir: two
    OutputDirs opened on one folder would each keep their own record of it."""
    return outdir if isinstance(outdir, OutputDir) else OutputDir(outdir)


def _write_csv(out: OutputDir, name: str, rows: list[dict]):
    buf = io.StringIO(newline="")
    if rows:
        # csv's own line ends (\r\n), byte for byte what a file opened with newline="" held
        w = csv.DictWriter(buf, fieldnames=list(rows[0].keys()))
        w.writeheader()
        for r in rows:
            w.writerow(r)
    out.write_text(name, buf.getvalue())


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


def _write_json(out: OutputDir, name: str, obj):
    out.write_text(name, json.dumps(obj, indent=1, default=_json_default))


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


SEQ_COLORS = {1: "tab:green", 2: "tab:red", 3: "tab:blue", 4: "tab:orange"}


# ---------------------------------------------------------------------------------------------
# Pseudo-sensitivity sweep
# ---------------------------------------------------------------------------------------------

@dataclass
class SweepResult:
    """Rows of a sweep: one per (sequence, noise level, frequency), statistics averaged over seeds."""

    rows: list[dict]
    freqs_hz: np.ndarray
    sequences: tuple[int, ...]
    noise_levels: tuple[float, ...]
    shaping: bool
    df_sensitivity: np.ndarray        # |S_DF| at freqs_hz (same for every sequence)
    wall_s: float
    samples: int

    def value(self, key: str, sequence: int, noise_level: float) -> np.ndarray:
        out = [r[key] for r in self.rows if r["sequence"] == sequence and r["noise_level"] == noise_level]
        return np.array(out, dtype=float)


def default_freqs_hz(n: int = 20, f_min_hz: float = 1.0, f_max_hz: float = 1000.0) -> np.ndarray:
    return np.logspace(math.log10(f_min_hz), math.log10(f_max_hz), int(n))


def sensitivity_sweep(outdir, setup: PaperSetup | None = None, freqs_hz=None, sequences=PAPER_SEQUENCES,
                      noise_levels=PAPER_NOISE_LEVELS, amplitude_m: float = 10e-6, disturbance_level: float = 0.1,
                      noise_model: str = "uniform", seeds=(0,), shaping: bool = False, scenario_kw: dict | None = None,
                      quiet: bool = False, plot: bool = True, name: str | None = None) -> SweepResult:
    """Pseudo-sensitivity and maximum control input over frequency x sequence x noise level.

    Writes ``<name>.csv`` (one row per sequence, noise level and frequency), ``<name>.json`` and
    ``<name>.png`` (S and max DAC code per noise level, DF sensitivity dashed) into ``outdir``.
    """
    setup = setup or PaperSetup()
    freqs = default_freqs_hz() if freqs_hz is None else np.asarray(freqs_hz, dtype=float)
    if freqs.ndim != 1 or freqs.size == 0 or np.any(freqs <= 0):
        raise SpecError("sweep.freqs_hz", "must be a non-empty 1-D array of positive frequencies", "> 0 Hz")
    for s in sequences:
        if s not in PAPER_SEQUENCES:
            raise SpecError("sweep.sequences", f"unknown sequence {s!r}", "1, 2, 3, 4")
    name = name or ("sweep_shaping" if shaping else "sweep")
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
    br = run_jobs(jobs, setup.cfg, name, quiet)
    amp_counts = amplitude_m / setup.cfg.encoder_resolution_m
    acc: dict = {}
    for j, row in zip(jobs, br.summary):
        acc.setdefault(j.tag[:3], []).append(row)
    w = 2 * np.pi * freqs
    sdf = df_sensitivity_abs(setup, w, shaping)
    rows = []
    for s in sequences:
        for lvl in noise_levels:
            for i, f in enumerate(freqs):
                a = np.array(acc[(s, float(lvl), float(f))])
                F = SUMMARY_INDEX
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
    res = SweepResult(rows, freqs, tuple(sequences), tuple(float(x) for x in noise_levels), shaping, sdf,
                      br.wall_s, br.samples)
    out = _outdir(outdir)
    _write_csv(out, f"{name}.csv", rows)
    _write_json(out, f"{name}.json", {"setup": setup.describe(), "amplitude_m": amplitude_m,
                                        "disturbance_level": disturbance_level, "noise_model": noise_model,
                                        "seeds": list(seeds), "kernel_wall_s": br.wall_s, "samples": br.samples,
                                        "rows": rows})
    if plot:
        _plot_sweep(res, out, f"{name}.png")
    return res


def df_sensitivity_abs(setup: PaperSetup, omega_rad_s, shaping: bool = False) -> np.ndarray:
    """|1/(1 + L_1(j omega))| of the continuous loop (DF of the reset element); the loop gain is the
    same in every units reading, so it is evaluated with Kp and P in the plant's own units."""
    ctrl = replace(setup.design, kp=setup.kp_native_value).controller(1, shaping=shaping)
    return np.abs(np.atleast_1d(analysis.df_sensitivity(ctrl, setup.cfg.plant.ss(), omega_rad_s)))


def _plot_sweep(res: SweepResult, out: OutputDir, name: str):
    plt = _plt()
    n = len(res.noise_levels)
    fig, axes = plt.subplots(n, 2, figsize=(11, 3.2 * n), squeeze=False)
    for r, lvl in enumerate(res.noise_levels):
        ax_s, ax_u = axes[r]
        for s in res.sequences:
            ax_s.loglog(res.freqs_hz, res.value("s_pseudo", s, lvl), "o-", ms=3, color=SEQ_COLORS.get(s),
                        label=f"No.{s} {model.SEQUENCE_NAMES[s]}")
            ax_u.loglog(res.freqs_hz, res.value("max_abs_dac_code", s, lvl), "o-", ms=3, color=SEQ_COLORS.get(s),
                        label=f"No.{s}")
        ax_s.loglog(res.freqs_hz, res.df_sensitivity, "k--", label="DF sensitivity")
        ax_s.set_title(f"pseudo-sensitivity, noise {100 * lvl:g} %" + (" (shaping filter)" if res.shaping else ""))
        ax_u.set_title(f"max |control input| (DAC code), noise {100 * lvl:g} %")
        for ax in (ax_s, ax_u):
            ax.grid(True, which="both", alpha=0.3)
            ax.set_xlabel("frequency (Hz)")
        ax_s.legend(fontsize=7)
    fig.tight_layout()
    out.savefig(fig, name, dpi=90)
    plt.close(fig)


def shaping_sweep(outdir, setup: PaperSetup | None = None, freqs_hz=None, sequences=(1, 4), noise_level: float = 0.03,
                  quiet: bool = False, **kw) -> tuple[SweepResult, SweepResult]:
    """Fig. ``S with additional control2``: sequences 1 and 4 at 3 % noise with and without the
    shaping filter.  Writes ``sweep_shaping.*`` and ``sweep_shaping_compare.png``."""
    setup = setup or PaperSetup()
    outdir = _outdir(outdir)          # once: the three writers below share one record of the folder
    plain = sensitivity_sweep(outdir, setup, freqs_hz, sequences, (noise_level,), shaping=False, quiet=quiet,
                              plot=False, name="sweep_noshaping", **kw)
    shaped = sensitivity_sweep(outdir, setup, freqs_hz, sequences, (noise_level,), shaping=True, quiet=quiet,
                               plot=False, name="sweep_shaping", **kw)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for s in sequences:
        ax.loglog(plain.freqs_hz, plain.value("s_pseudo", s, noise_level), "o--", ms=3, color=SEQ_COLORS[s],
                  label=f"No.{s} without shaping")
        ax.loglog(shaped.freqs_hz, shaped.value("s_pseudo", s, noise_level), "o-", ms=3, color=SEQ_COLORS[s],
                  label=f"No.{s} with shaping")
    ax.loglog(plain.freqs_hz, plain.df_sensitivity, "k:", label="DF sensitivity")
    ax.set_title(f"pseudo-sensitivity with {100 * noise_level:g} % noise: shaping filter")
    ax.set_xlabel("frequency (Hz)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    outdir.savefig(fig, "sweep_shaping_compare.png", dpi=90)
    plt.close(fig)
    return plain, shaped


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


def step_responses(outdir, setup: PaperSetup | None = None, amplitude_m: float = 10e-6, duration_s: float = 2.0,
                   sequences=PAPER_SEQUENCES, quiet: bool = False, plot: bool = True) -> dict:
    """Step responses of the four sequences (no noise, no disturbance); ``steps.csv/json/png``."""
    setup = setup or PaperSetup()
    jobs = [Job(setup.ir(s), Scenario(reference="step", amplitude_m=amplitude_m, duration_s=duration_s,
                                      t_ss_s=duration_s / 2), tag=(s,)) for s in sequences]
    br = run_jobs(jobs, setup.cfg, "steps", quiet, record=True)
    rows = []
    for j, tr, summ in zip(jobs, br.traces, br.summary):
        m = step_metrics(tr.t_s, tr.position_m, amplitude_m)
        rows.append({"sequence": j.tag[0], "name": model.SEQUENCE_NAMES[j.tag[0]], "amplitude_m": amplitude_m, **m,
                     "max_abs_dac_code": float(np.max(np.abs(tr.dac))),
                     "dac_saturated_samples": int(np.sum(np.abs(tr.dac) >= setup.cfg.dac_max)),
                     "resets": int(np.sum(tr.resets))})
    out = _outdir(outdir)
    _write_csv(out, "steps.csv", rows)
    _write_json(out, "steps.json", {"setup": setup.describe(), "rows": rows})
    if plot:
        plt = _plt()
        fig, axes = plt.subplots(2, 1, figsize=(8, 6.5))
        for j, tr in zip(jobs, br.traces):
            s = j.tag[0]
            for ax in axes:
                ax.plot(tr.t_s, tr.position_m / amplitude_m, color=SEQ_COLORS[s], lw=1,
                        label=f"No.{s} {model.SEQUENCE_NAMES[s]}")
        axes[1].set_xlim(0, min(0.1, duration_s))
        axes[0].set_title(f"step responses ({amplitude_m * 1e6:g} um step), y / r")
        axes[1].set_title("first 100 ms")
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.set_xlabel("time (s)")
        axes[0].legend(fontsize=7)
        fig.tight_layout()
        out.savefig(fig, "steps.png", dpi=90)
        plt.close(fig)
    return {"rows": rows, "traces": {j.tag[0]: tr for j, tr in zip(jobs, br.traces)}}


# ---------------------------------------------------------------------------------------------
# Float vs fixed point
# ---------------------------------------------------------------------------------------------

def float_vs_fixed(outdir, setup: PaperSetup | None = None, freqs_hz=(1.0, 10.0, 100.0), sequences=PAPER_SEQUENCES,
                   noise_level: float = 0.01, amplitude_m: float = 10e-6, disturbance_level: float = 0.1,
                   noise_model: str = "uniform", seed: int = 0, quiet: bool = False, plot: bool = True) -> list[dict]:
    """The same scenarios with the fixed-point IR and the float64 controller, identical loop and
    signals.  ``float_vs_fixed.csv/json/png`` (the PNG overlays the traces of the first case)."""
    setup = setup or PaperSetup()
    jobs = []
    for s in sequences:
        for f in freqs_hz:
            sc = Scenario(amplitude_m=amplitude_m, freq_hz=float(f), noise_level=noise_level, noise_model=noise_model,
                          disturbance_level=disturbance_level, seed=seed)
            jobs.append(Job(setup.ir(s), sc, tag=(s, float(f), "fixed")))
            jobs.append(Job(setup.float_controller(s), sc, tag=(s, float(f), "float")))
    br = run_jobs(jobs, setup.cfg, "float-vs-fixed", quiet, record=True)
    rows = []
    F = SUMMARY_INDEX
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
    out = _outdir(outdir)
    _write_csv(out, "float_vs_fixed.csv", rows)
    _write_json(out, "float_vs_fixed.json", {"setup": setup.describe(), "rows": rows})
    if plot and jobs:
        plt = _plt()
        fig, axes = plt.subplots(2, 1, figsize=(8, 6))
        ta, tb = br.traces[0], br.traces[1]
        axes[0].plot(ta.t_s, ta.position_m * 1e6, lw=1, label="fixed point (IR)")
        axes[0].plot(tb.t_s, tb.position_m * 1e6, "--", lw=1, label="float64")
        axes[0].set_ylabel("position (um)")
        axes[1].plot(ta.t_s, ta.dac, lw=0.8, label="fixed point (IR)")
        axes[1].plot(tb.t_s, tb.dac, "--", lw=0.8, label="float64")
        axes[1].set_ylabel("DAC code")
        s, f, _ = jobs[0].tag
        axes[0].set_title(f"No.{s}, {f:g} Hz, {100 * noise_level:g} % noise: fixed point vs float64")
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
            ax.set_xlabel("time (s)")
        fig.tight_layout()
        out.savefig(fig, "float_vs_fixed.png", dpi=90)
        plt.close(fig)
    return rows
