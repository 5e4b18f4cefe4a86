"""The paper's results reproduced on the fixed-point loop emulator, side by side with its numbers.

This module owns *the paper's published numbers (as data) and the comparison with them*:

* TABLE ``reference magnitude`` (reference amplitudes, noise levels), TABLE ``1experiment``
  (maximum steady-state error, 0.1 um), TABLE ``2experiment`` (maximum steady-state DAC counts)
  and TABLE ``3experiment`` (shaping filter at 1 Hz) are kept verbatim below;
* :func:`reproduce` runs the same experiments on the cycle-accurate compactRIO loop
  (:mod:`resetfx.emulation.batch`) with the fixed-point IR of each sequence, writes a markdown report with
  simulated / paper / ratio per cell, and evaluates the paper's qualitative claims (experiments,
  simulation sweeps, step responses), each marked as reproduced or not with its evidence;
* :func:`units_study` tries the readings of the plant's unstated units (docs/units.md) and ranks
  them by how well they reproduce TABLES ``1experiment`` and ``2experiment``.

Experiment model (documented choices): reference ``A sin(2 pi f t)`` with A from TABLE
``reference magnitude``; measurement noise uniform white with amplitude 100 nm (the paper: "the
amplitude of the noise in the system is found to be 100 nm"; = the table's percentages of A);
the band-limited 0.5-30 Hz disturbance of the simulation section (10 % open-loop deviation)
standing in for floor vibration; statistics over ``t >= t_ss = max(3 periods, 1 s)`` and a
window of ``max(5 periods, 1 s)``, averaged over seeds (the maximum of each run, then the mean).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from resetfx.analysis import hosidf as analysis
from resetfx.experiments import paper as experiments
from resetfx.emulation.batch import Job
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.emulation.loop_blocks import SUMMARY_INDEX
from resetfx.model.hardware import DAC_LSB_20V, DAC_LSB_NI9263
from resetfx.model import blocks as model
from resetfx.core.errors import OutputDirError, SpecError
from resetfx.experiments.paper import PaperSetup, run_jobs
from resetfx.reports.outputs import OutputDir
from resetfx.model.plant import PlantSpec

# ---------------------------------------------------------------------------------------------
# The paper's numbers (section EXPERIMENTAL VALIDATION)
# ---------------------------------------------------------------------------------------------

TABLE_FREQS_HZ = (1, 5, 10, 15, 20)
#: TABLE ``reference magnitude``: reference amplitude in 0.1 um and the noise level (%).
PAPER_REFERENCE_AMPLITUDE_01UM = {1: 100, 5: 120, 10: 120, 15: 150, 20: 200}
PAPER_NOISE_LEVEL_PCT = {1: 1.0, 5: 0.83, 10: 0.83, 15: 0.67, 20: 0.5}
#: "The amplitude of the noise in the system is found to be (100 nm) for the experiments."
PAPER_EXPERIMENT_NOISE_M = 100e-9
#: TABLE ``1experiment``: max steady-state |e| in 0.1 um, sequences No.1..No.4.
PAPER_TABLE1_ERROR_01UM = {1: (15, 73, 14, 15), 5: (37, 78, 56, 40), 10: (42, 73, 67, 48),
                           15: (54, 84, 86, 54), 20: (55, 97, 86, 55)}
#: TABLE ``2experiment``: max steady-state digital control input (DAC count), No.1..No.4.
PAPER_TABLE2_DAC = {1: (486, 26173, 3103, 1222), 5: (884, 26806, 12785, 1513), 10: (941, 24476, 16972, 1306),
                    15: (1364, 25718, 19539, 1473), 20: (1677, 27541, 22038, 1471)}
#: TABLE ``3experiment``: 1 Hz, max steady-state |e| (0.1 um) for No.1, No.3, No.4.
TABLE3_SEQUENCES = (1, 3, 4)
PAPER_TABLE3_ERROR_01UM = {("without", 0.01): (15, 14, 15), ("without", 0.03): (49, 20, 32),
                           ("with", 0.03): (19, 19, 21)}
#: TABLE ``Parameters of controller``.
PAPER_KP = 3980.0


# ---------------------------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ReproSettings:
    """Timing, seeds and signal models of the table runs (see the module docstring)."""

    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    settle_periods: float = 3.0
    settle_min_s: float = 1.0
    measure_periods: float = 5.0
    measure_min_s: float = 1.0
    noise_model: str = "uniform"
    disturbance_level: float = 0.1
    sweep_freqs: int = 20
    sweep_seeds: tuple[int, ...] = (0,)
    sweep_amplitude_m: float = 10e-6

    @staticmethod
    def fast() -> "ReproSettings":
        return ReproSettings(seeds=(0, 1), settle_periods=2.0, settle_min_s=0.5, measure_periods=2.0,
                             measure_min_s=0.5, sweep_freqs=9)

    def scenario(self, amplitude_m: float, freq_hz: float, noise_m: float, seed: int) -> Scenario:
        return Scenario(amplitude_m=amplitude_m, freq_hz=freq_hz, noise_m=noise_m, noise_model=self.noise_model,
                        disturbance_level=self.disturbance_level, seed=seed, settle_periods=self.settle_periods,
                        settle_min_s=self.settle_min_s, measure_periods=self.measure_periods,
                        measure_min_s=self.measure_min_s)


# ---------------------------------------------------------------------------------------------
# Tables
# ---------------------------------------------------------------------------------------------

@dataclass
class Tables:
    """Simulated tables in the paper's units (error in 0.1 um = counts of 100 nm, DAC codes)."""

    error_01um: dict[int, tuple[float, ...]]
    dac: dict[int, tuple[float, ...]]
    error_spread: dict[int, tuple[tuple[float, float], ...]]
    dac_spread: dict[int, tuple[tuple[float, float], ...]]
    table3: dict[tuple[str, float], tuple[float, ...]] = field(default_factory=dict)
    wall_s: float = 0.0
    samples: int = 0


def run_tables(setup: PaperSetup, settings: ReproSettings = ReproSettings(), quiet: bool = False,
               table3: bool = True) -> Tables:
    """TABLES ``1experiment``, ``2experiment`` (and ``3experiment``) on the fixed-point loop."""
    res_01um = 1e-7
    to_01um = setup.cfg.encoder_resolution_m / res_01um      # error counts -> 0.1 um
    jobs = []
    for f in TABLE_FREQS_HZ:
        amp = PAPER_REFERENCE_AMPLITUDE_01UM[f] * res_01um
        for s in experiments.PAPER_SEQUENCES:
            for sd in settings.seeds:
                jobs.append(Job(setup.ir(s), settings.scenario(amp, f, PAPER_EXPERIMENT_NOISE_M, sd), tag=("t12", f, s)))
    if table3:
        for (cfgname, lvl) in PAPER_TABLE3_ERROR_01UM:
            for s in TABLE3_SEQUENCES:
                for sd in settings.seeds:
                    sc = settings.scenario(10e-6, 1.0, lvl * 10e-6, sd)
                    jobs.append(Job(setup.ir(s, shaping=(cfgname == "with")), sc, tag=("t3", (cfgname, lvl), s)))
    br = run_jobs(jobs, setup.cfg, "tables", quiet)
    F = SUMMARY_INDEX
    acc: dict = {}
    for j, row in zip(jobs, br.summary):
        acc.setdefault(j.tag, []).append((row[F["max_abs_e_counts"]] * to_01um, row[F["max_abs_dac"]]))
    err, dac, es, ds = {}, {}, {}, {}
    for f in TABLE_FREQS_HZ:
        a = [np.array(acc[("t12", f, s)]) for s in experiments.PAPER_SEQUENCES]
        err[f] = tuple(float(x[:, 0].mean()) for x in a)
        dac[f] = tuple(float(x[:, 1].mean()) for x in a)
        es[f] = tuple((float(x[:, 0].min()), float(x[:, 0].max())) for x in a)
        ds[f] = tuple((float(x[:, 1].min()), float(x[:, 1].max())) for x in a)
    t3 = {}
    if table3:
        for key in PAPER_TABLE3_ERROR_01UM:
            t3[key] = tuple(float(np.mean([v[0] for v in acc[("t3", key, s)]])) for s in TABLE3_SEQUENCES)
    return Tables(err, dac, es, ds, t3, br.wall_s, br.samples)


def _ratios(sim: dict, paper: dict) -> dict:
    return {k: tuple(s / p for s, p in zip(sim[k], paper[k])) for k in paper if k in sim}


def match_metrics(sim: dict, paper: dict) -> dict:
    """Geometric-mean ratio sim/paper, mean |log ratio| as a factor, worst factor, cells within 2x."""
    r = np.array([x for v in _ratios(sim, paper).values() for x in v], dtype=float)
    r = np.maximum(r, 1e-6)
    lg = np.log(r)
    return {"geo_mean_ratio": float(np.exp(lg.mean())), "mean_abs_log_factor": float(np.exp(np.abs(lg).mean())),
            "worst_factor": float(np.exp(np.abs(lg).max())), "cells_within_2x": int(np.sum(np.abs(lg) <= math.log(2))),
            "cells": int(r.size)}


# ---------------------------------------------------------------------------------------------
# Claims
# ---------------------------------------------------------------------------------------------

@dataclass
class Claim:
    id: str
    text: str
    source: str
    holds: bool
    evidence: str


def table_claims(t: Tables) -> list[Claim]:
    E, D = t.error_01um, t.dac
    out = []
    ok = all(D[f][1] > D[f][2] > max(D[f][0], D[f][3]) for f in TABLE_FREQS_HZ)
    out.append(Claim("T2-rank", "DAC counts per row: No.2 > No.3 > No.1 and No.4 at every frequency",
                     "TABLE 2experiment", ok, "; ".join(f"{f} Hz: " + "/".join(f"{v:.0f}" for v in D[f])
                                                        for f in TABLE_FREQS_HZ)))
    ok = all(D[f][3] > D[f][0] for f in (1, 5, 10))
    out.append(Claim("T2-4gt1", "No.4 needs more control input than No.1 at 1, 5 and 10 Hz", "TABLE 2experiment", ok,
                     ", ".join(f"{f} Hz: No.4 {D[f][3]:.0f} vs No.1 {D[f][0]:.0f}" for f in (1, 5, 10))))
    r = [x for v in _ratios(D, PAPER_TABLE2_DAC).values() for x in v]
    out.append(Claim("T2-factor2", "every DAC-count cell within a factor 2 of the paper's", "TABLE 2experiment",
                     all(0.5 <= x <= 2.0 for x in r), f"ratios sim/paper {min(r):.2f} .. {max(r):.2f}"))
    ok = all(D[f][0] <= min(D[f][1:]) for f in (1, 5, 10, 15))
    out.append(Claim("T2-1min", "No.1 has the smallest control input (paper's table: at 1-15 Hz; at 20 Hz No.4 is "
                     "lower)", "TABLE 2experiment / CONCLUSIONS", ok,
                     ", ".join(f"{f} Hz: No.1 {D[f][0]:.0f}, min other {min(D[f][1:]):.0f}" for f in (1, 5, 10, 15))))
    out.append(Claim("T1-1Hz", "at 1 Hz No.3 has a lower error than No.1", "TABLE 1experiment", E[1][2] < E[1][0],
                     f"No.3 {E[1][2]:.1f} vs No.1 {E[1][0]:.1f} (0.1 um)"))
    fails = [f for f in (5, 10, 15, 20) if not (E[f][0] <= min(E[f][1], E[f][2]))]
    out.append(Claim("T1-1best", "No.1 has a lower error than No.2 and No.3 at 5-20 Hz", "TABLE 1experiment",
                     not fails, "; ".join(f"{f} Hz: " + "/".join(f"{v:.1f}" for v in E[f]) for f in (5, 10, 15, 20))
                     + (f" -- fails at {fails} Hz" if fails else "")))
    ok = all(abs(E[f][0] - E[f][3]) <= 0.15 * max(E[f][0], E[f][3]) for f in (15, 20))
    out.append(Claim("T1-1eq4", "at 15 and 20 Hz No.1 and No.4 perform the same (within 15 %)", "TABLE 1experiment",
                     ok, ", ".join(f"{f} Hz: {E[f][0]:.1f} vs {E[f][3]:.1f}" for f in (15, 20))))
    ok = all(E[f][1] > max(E[f][0], E[f][3]) for f in TABLE_FREQS_HZ)
    out.append(Claim("T1-2worst", "No.2 is worse than No.1 and No.4 at every frequency", "TABLE 1experiment", ok,
                     ", ".join(f"{f} Hz: No.2 {E[f][1]:.1f}" for f in TABLE_FREQS_HZ)))
    if t.table3:
        w1, w3, s3 = t.table3[("without", 0.01)], t.table3[("without", 0.03)], t.table3[("with", 0.03)]
        ok = w3[0] >= 1.5 * w1[0] and w3[2] >= 1.5 * w1[2] and w3[1] <= 1.5 * w1[1]
        out.append(Claim("T3-noise", "without shaping, 1 % -> 3 % noise deteriorates No.1 and No.4 significantly "
                         "(>= 1.5x) while No.3 changes little (< 1.5x)", "TABLE 3experiment", ok,
                         f"No.1 {w1[0]:.1f} -> {w3[0]:.1f}, No.3 {w1[1]:.1f} -> {w3[1]:.1f}, "
                         f"No.4 {w1[2]:.1f} -> {w3[2]:.1f}"))
        ok = s3[0] <= 0.7 * w3[0] and s3[2] <= 0.7 * w3[2]
        out.append(Claim("T3-shaping", "the shaping filter improves No.1 and No.4 at 3 % noise significantly "
                         "(<= 0.7x)", "TABLE 3experiment", ok,
                         f"No.1 {w3[0]:.1f} -> {s3[0]:.1f}, No.4 {w3[2]:.1f} -> {s3[2]:.1f}"))
    return out


def sweep_claims(sw: experiments.SweepResult, label: str, shaped: tuple | None = None) -> list[Claim]:
    out = []
    f = sw.freqs_hz
    lo = min(sw.noise_levels)
    hi = max(sw.noise_levels)
    S = {(s, l): sw.value("s_pseudo", s, l) for s in sw.sequences for l in sw.noise_levels}
    U = {(s, l): sw.value("max_abs_dac_code", s, l) for s in sw.sequences for l in sw.noise_levels}
    def freqs_str(x):
        return ", ".join(f"{v:.3g}" for v in x)

    others = np.min(np.vstack([S[(s, lo)] for s in (2, 3, 4)]), axis=0)
    bad = f[S[(1, lo)] > others]
    out.append(Claim(f"S-1best[{label}]", f"with {100 * lo:g} % noise No.1 has the smallest pseudo-sensitivity at all "
                     "frequencies", "Fig. S and C (a)", bad.size == 0,
                     "holds at all frequencies" if bad.size == 0 else
                     f"fails at {freqs_str(bad)} Hz (No.1 at most {np.max(S[(1, lo)] / others):.3f}x the best other)"))
    low = f < 25.0
    if np.any(low):
        badl = f[low][S[(1, lo)][low] > others[low]]
        out.append(Claim(f"S-1best-low[{label}]", f"with {100 * lo:g} % noise No.1 has the smallest pseudo-sensitivity "
                         "below w_d = 25 Hz", "Fig. S and C (a)", badl.size == 0,
                         "holds" if badl.size == 0 else f"fails at {freqs_str(badl)} Hz (No.1 "
                         f"{np.max(S[(1, lo)][low] / others[low]):.2f}x the best other)"))
        deg = {s: S[(s, hi)][low] / S[(s, lo)][low] for s in sw.sequences}
        ok = (np.all(deg[1] >= 1.5) and np.all(deg[4] >= 1.5) and np.all(deg[2] <= 1.5) and np.all(deg[3] <= 1.5))
        out.append(Claim(f"S-noise[{label}]", f"with {100 * hi:g} % noise No.1 and No.4 deteriorate at low frequencies "
                         "(< 25 Hz, >= 1.5x the low-noise value) while No.2 and No.3 change little (< 1.5x)",
                         "Fig. S and C", bool(ok), "; ".join(f"No.{s}: {deg[s].min():.2f}x..{deg[s].max():.2f}x"
                                                              for s in sw.sequences)))
    ratio = np.min(np.vstack([U[(2, l)] for l in sw.noise_levels] + [U[(3, l)] for l in sw.noise_levels]), axis=0) / \
        np.max(np.vstack([U[(1, l)] for l in sw.noise_levels] + [U[(4, l)] for l in sw.noise_levels]), axis=0)
    good = ratio >= 1.5
    out.append(Claim(f"S-input[{label}]", "No.2 and No.3 always need a much larger (>= 1.5x) control input than No.1 "
                     "and No.4 (all noise levels)", "Fig. S and C (b, d, f)", bool(np.all(good)),
                     f"min(No.2, No.3) / max(No.1, No.4) = {ratio.min():.2f}x..{ratio.max():.1f}x"
                     + ("" if np.all(good) else f"; below 1.5x at {freqs_str(f[~good])} Hz")))
    dev = {s: np.max(np.maximum(S[(s, lo)] / sw.df_sensitivity, sw.df_sensitivity / S[(s, lo)])) for s in sw.sequences}
    out.append(Claim(f"S-DF[{label}]", "the DF-based sensitivity does not predict the closed-loop performance of any "
                     "sequence (off by >= 2x somewhere)", "Fig. S and C", all(v >= 2.0 for v in dev.values()),
                     ", ".join(f"No.{s} worst {v:.1f}x" for s, v in dev.items())))
    if shaped is not None:
        plain, shp = shaped
        lvl = plain.noise_levels[0]
        msg, ok = [], True
        lowf = plain.freqs_hz < 10.0
        for s in plain.sequences:
            r = shp.value("s_pseudo", s, lvl)[lowf] / plain.value("s_pseudo", s, lvl)[lowf]
            ok &= bool(np.all(r <= 0.7))
            msg.append(f"No.{s}: shaped/plain {r.min():.2f}..{r.max():.2f} below 10 Hz")
        out.append(Claim(f"S-shaping[{label}]", f"the shaping filter drastically reduces the effect of {100 * lvl:g} % "
                         "noise on No.1 and No.4 at low frequencies (<= 0.7x below 10 Hz)",
                         "Fig. S with additional control2", ok, "; ".join(msg)))
        near = (plain.freqs_hz > 50) & (plain.freqs_hz < 200)
        if np.any(near):
            r = [np.max(shp.value("s_pseudo", s, lvl)[near] / plain.value("s_pseudo", s, lvl)[near])
                 for s in plain.sequences]
            out.append(Claim(f"S-shaping-bw[{label}]", "with the shaping filter performance deteriorates slightly "
                             "around the bandwidth (50-200 Hz)", "Fig. S with additional control2",
                             bool(all(1.0 < x < 1.5 for x in r)),
                             ", ".join(f"No.{s}: up to {x:.2f}x" for s, x in zip(plain.sequences, r))))
    return out


def step_claims(steps: dict) -> list[Claim]:
    rows = {r["sequence"]: r for r in steps["rows"]}
    tail = {s: rows[s]["tail_max_abs_error_pct"] for s in rows}
    os_ = {s: rows[s]["overshoot_pct"] for s in rows}
    rise = {s: rows[s]["rise_time_s"] for s in rows}
    st = {s: rows[s]["settling_time_2pct_s"] for s in rows}
    out = [
        Claim("ST-sserr", "a steady-state error remains when the integrator precedes the reset element (No.2, No.4: "
              "residual > 3 % of the step and >= 3x that of No.1 and No.3)", "Fig. stepresponse",
              min(tail[2], tail[4]) > 3 and min(tail[2], tail[4]) >= 3 * max(tail[1], tail[3]),
              ", ".join(f"No.{s} residual {tail[s]:.1f} %" for s in sorted(tail))),
        Claim("ST-overshoot", "overshoot occurs when the lead follows the reset element (No.2, No.3 overshoot more than "
              "No.1, No.4)", "Fig. stepresponse", min(os_[2], os_[3]) > max(os_[1], os_[4]),
              ", ".join(f"No.{s} {os_[s]:.1f} %" for s in sorted(os_))),
        Claim("ST-rise", "lead after the reset element gives a shorter rise time than lead before it (No.3 vs No.1)",
              "Fig. stepresponse", rise[3] < rise[1], f"No.3 {1e3 * rise[3]:.2f} ms, No.1 {1e3 * rise[1]:.2f} ms"),
        Claim("ST-settle", "No.1 and No.3 have the same settling time (2 % band, within 30 %)", "Fig. stepresponse",
              math.isfinite(st[1]) and math.isfinite(st[3]) and abs(st[1] - st[3]) <= 0.3 * max(st[1], st[3]),
              f"No.1 {st[1]:.3f} s, No.3 {st[3]:.3f} s"),
    ]
    return out


# ---------------------------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------------------------

def _table_md(title: str, sim: dict, paper: dict, cols: tuple, fmt: str, row_label: str = "Hz") -> list[str]:
    lines = [f"### {title}", "", f"| {row_label} | " + " | ".join(f"No.{c} sim / paper (ratio)" for c in cols) + " |",
             "|---|" + "---|" * len(cols)]
    for k in paper:
        cells = [f"{s:{fmt}} / {p} ({s / p:.2f})" for s, p in zip(sim[k], paper[k])]
        lines.append(f"| {k if not isinstance(k, tuple) else f'{k[0]} shaping, {100 * k[1]:g} %'} | "
                     + " | ".join(cells) + " |")
    m = match_metrics(sim, paper)
    lines += ["", f"geometric-mean ratio sim/paper {m['geo_mean_ratio']:.2f}; typical factor "
              f"{m['mean_abs_log_factor']:.2f}; worst factor {m['worst_factor']:.2f}; "
              f"{m['cells_within_2x']}/{m['cells']} cells within 2x", ""]
    return lines


@dataclass
class ReproduceResult:
    tables: Tables
    claims: list[Claim]
    metrics: dict
    report_path: Path
    setup: dict
    timings: dict


def reproduce(outdir, setup: PaperSetup | None = None, settings: ReproSettings | None = None, fast: bool = False,
              quiet: bool = False, sweeps: bool = True, steps: bool = True, ideal_sweep: bool = True,
              print_report: bool = True) -> ReproduceResult:
    """Run TABLES 1experiment, 2experiment, 3experiment (and the sweeps and step responses behind the
    simulation claims) on the fixed-point emulator; write ``report.md``, ``tables.json`` and the
    experiment files into ``outdir``; print the report unless ``print_report`` is False."""
    t_start = time.perf_counter()
    setup = setup or PaperSetup()
    settings = settings or (ReproSettings.fast() if fast else ReproSettings())
    out = experiments._outdir(outdir)
    timings = {}
    t0 = time.perf_counter()
    tables = run_tables(setup, settings, quiet)
    timings["tables_s"] = time.perf_counter() - t0
    claims = table_claims(tables)
    freqs = experiments.default_freqs_hz(settings.sweep_freqs)
    sweep_kw = dict(amplitude_m=settings.sweep_amplitude_m, disturbance_level=settings.disturbance_level,
                    noise_model=settings.noise_model, seeds=settings.sweep_seeds, quiet=quiet)
    if sweeps:
        t0 = time.perf_counter()
        hw = out.sub("sweep_hardware")
        sw = experiments.sensitivity_sweep(hw, setup, freqs, **sweep_kw)
        shaped = experiments.shaping_sweep(hw, setup, freqs, **sweep_kw)
        claims += sweep_claims(sw, "hardware", shaped)
        timings["sweep_hardware_s"] = time.perf_counter() - t0
        if ideal_sweep:
            t0 = time.perf_counter()
            ideal = PaperSetup.ideal(setup.kp_native)
            idl = out.sub("sweep_ideal")
            swi = experiments.sensitivity_sweep(idl, ideal, freqs, **sweep_kw)
            shi = experiments.shaping_sweep(idl, ideal, freqs, **sweep_kw)
            claims += sweep_claims(swi, "ideal", shi)
            timings["sweep_ideal_s"] = time.perf_counter() - t0
    if steps:
        t0 = time.perf_counter()
        st = experiments.step_responses(out.sub("steps"), setup, quiet=quiet)
        claims += step_claims(st)
        timings["steps_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_start
    metrics = {"table1": match_metrics(tables.error_01um, PAPER_TABLE1_ERROR_01UM),
               "table2": match_metrics(tables.dac, PAPER_TABLE2_DAC)}
    if tables.table3:
        metrics["table3"] = match_metrics(tables.table3, PAPER_TABLE3_ERROR_01UM)
    lines = ["# resetfx: the paper's experiments reproduced on the fixed-point loop emulator", "",
             "Setup: " + ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}"
                                   for k, v in setup.describe().items()), "",
             f"Table runs: seeds {list(settings.seeds)}, noise {settings.noise_model} +-100 nm, disturbance "
             f"{100 * settings.disturbance_level:g} %, t_ss = max({settings.settle_periods:g} periods, "
             f"{settings.settle_min_s:g} s), window max({settings.measure_periods:g} periods, "
             f"{settings.measure_min_s:g} s); cells = mean over seeds of the per-run maximum.", ""]
    lines += _table_md("TABLE 1experiment: max steady-state |e| (0.1 um)", tables.error_01um, PAPER_TABLE1_ERROR_01UM,
                       (1, 2, 3, 4), ".1f")
    lines += _table_md("TABLE 2experiment: max steady-state control input (DAC counts)", tables.dac, PAPER_TABLE2_DAC,
                       (1, 2, 3, 4), ".0f")
    if tables.table3:
        lines += _table_md("TABLE 3experiment: 1 Hz, max steady-state |e| (0.1 um)", tables.table3,
                           PAPER_TABLE3_ERROR_01UM, TABLE3_SEQUENCES, ".1f", "configuration")
    lines += ["## Qualitative claims", "", "| | claim | source | reproduced | evidence |", "|---|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.id} | {c.text} | {c.source} | {'yes' if c.holds else '**no**'} | {c.evidence} |")
    held = sum(c.holds for c in claims)
    lines += ["", f"{held}/{len(claims)} claims reproduced.", "",
              "Timings: " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()), ""]
    text = "\n".join(lines)
    report = out.write_text("report.md", text)
    experiments._write_json(out, "tables.json", {
        "setup": setup.describe(), "settings": {k: getattr(settings, k) for k in settings.__dataclass_fields__},
        "table1_sim": tables.error_01um, "table1_paper": PAPER_TABLE1_ERROR_01UM,
        "table2_sim": tables.dac, "table2_paper": PAPER_TABLE2_DAC,
        "table3_sim": {f"{k[0]}_{k[1]}": v for k, v in tables.table3.items()},
        "table3_paper": {f"{k[0]}_{k[1]}": v for k, v in PAPER_TABLE3_ERROR_01UM.items()},
        "metrics": metrics, "claims": [c.__dict__ for c in claims], "timings": timings})
    if print_report:
        print(text)
    return ReproduceResult(tables, claims, metrics, report, setup.describe(), timings)


# ---------------------------------------------------------------------------------------------
# Units study
# ---------------------------------------------------------------------------------------------

UNIT_READINGS = tuple((i, o) for i in ("dac_code", "V") for o in ("counts", "um", "mm", "m"))


def kp_candidates() -> dict[str, float]:
    """Kp readings in the plant's own units: tuned for 100 Hz, 3980 with FORE written 1/(s + wr),
    and 3980 literally."""
    wr = 2 * math.pi * model.PiCgLpDesign().wr_hz
    return {"Kp for 100 Hz DF crossover (43.48)": experiments._kp_native_100hz(),
            "Kp = 3980 / wr (FORE read as 1/(s + wr), 41.05)": PAPER_KP / wr,
            "Kp = 3980 literally": PAPER_KP}


def units_study(outdir, settings: ReproSettings | None = None, quiet: bool = False, readings=UNIT_READINGS,
                print_report: bool = True, kp_readings: dict[str, float] | None = None) -> list[dict]:
    """Every plant-units reading x Kp reading (x DAC LSB for volt inputs) against TABLES 1 and 2.

    Rows are sorted best first by (DAC factor) x (error factor); ``units_study.md`` and
    ``units_study.csv`` are written into ``outdir``."""
    settings = settings or replace(ReproSettings(), seeds=(0, 1, 2))
    kps = kp_readings if kp_readings is not None else kp_candidates()
    rows = []
    for (iu, ou) in readings:
        lsbs = (DAC_LSB_20V, DAC_LSB_NI9263) if iu == "V" else (DAC_LSB_20V,)
        for kname, kv in kps.items():
            try:
                fc = analysis.crossover_hz(model.PiCgLpDesign(kp=kv).controller(1), model.paper_plant_ss())
                pm = analysis.phase_margin_deg(model.PiCgLpDesign(kp=kv).controller(1), model.paper_plant_ss(), fc)
            except SpecError:
                fc, pm = float("nan"), float("nan")
            for lsb in lsbs:
                cfg = LoopConfig(plant=PlantSpec(input_unit=iu, output_unit=ou), dac_lsb_v=lsb)
                setup = PaperSetup(cfg, kp_native=kv)
                t = run_tables(setup, settings, quiet=True, table3=False)
                m1 = match_metrics(t.error_01um, PAPER_TABLE1_ERROR_01UM)
                m2 = match_metrics(t.dac, PAPER_TABLE2_DAC)
                sat = sum(1 for f in TABLE_FREQS_HZ for v in t.dac[f] if v >= cfg.dac_max)
                rows.append({"input_unit": iu, "output_unit": ou, "kp": kname, "kp_native": kv,
                             "dac_lsb": f"{lsb * 2 ** 16:.1f} V/2^16" if iu == "V" else "-",
                             "kp_counts_codes": setup.kp_counts_codes, "df_crossover_hz": fc, "df_pm_deg": pm,
                             "err_geo_mean_ratio": m1["geo_mean_ratio"], "err_factor": m1["mean_abs_log_factor"],
                             "dac_geo_mean_ratio": m2["geo_mean_ratio"], "dac_factor": m2["mean_abs_log_factor"],
                             "dac_cells_within_2x": m2["cells_within_2x"], "dac_cells_saturated": sat,
                             "dac_1hz_no1": t.dac[1][0]})
                if not quiet:
                    sys.stderr.write(f"\r[units] {len(rows)} readings")
                    sys.stderr.flush()
    if not quiet:
        sys.stderr.write("\n")
    rows.sort(key=lambda r: (r["dac_factor"] * r["err_factor"]))
    out = experiments._outdir(outdir)
    experiments._write_csv(out, "units_study.csv", rows)
    lines = ["| input | output | Kp reading | DAC LSB | Kp (codes/count) | DF crossover (Hz) | error gm ratio | "
             "error factor | DAC gm ratio | DAC factor | DAC cells within 2x | DAC cells saturated | No.1 1 Hz DAC |",
             "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['input_unit']} | {r['output_unit']} | {r['kp']} | {r['dac_lsb']} | {r['kp_counts_codes']:.4g} "
                     f"| {r['df_crossover_hz']:.1f} | {r['err_geo_mean_ratio']:.3g} | {r['err_factor']:.3g} | "
                     f"{r['dac_geo_mean_ratio']:.3g} | {r['dac_factor']:.3g} | {r['dac_cells_within_2x']}/20 | "
                     f"{r['dac_cells_saturated']}/20 | {r['dac_1hz_no1']:.0f} |")
    text = "\n".join(lines) + "\n"
    out.write_text("units_study.md", text)
    if print_report:
        print(text)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m resetfx.experiments.reproduce", description=__doc__.splitlines()[0])
    ap.add_argument("outdir")
    ap.add_argument("--fast", action="store_true", help="fewer seeds, shorter runs, 9 sweep frequencies")
    ap.add_argument("--quiet", "-q", action="store_true")
    ap.add_argument("--units-study", action="store_true", help="also run the plant-units study")
    ap.add_argument("--no-sweeps", action="store_true")
    a = ap.parse_args(argv)
    try:
        out = OutputDir(a.outdir)         # once: the units study goes into a subfolder of the same run
        reproduce(out, fast=a.fast, quiet=a.quiet, sweeps=not a.no_sweeps)
        if a.units_study:
            units_study(out.sub("units"), quiet=a.quiet)
        out.finish()                       # complete: drop what an earlier run wrote and this one did not
    except (SpecError, OutputDirError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
