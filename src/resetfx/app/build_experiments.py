"""The closed-loop parts of ``resetfx build``: step responses, float vs fixed in the loop, sweeps and
the paper's tables, for the spec's own design on the spec's own stage.

Owns the bridge from a :class:`resetfx.flow.spec.Spec` to the loop emulator (:mod:`resetfx.emulation.batch`) and the
experiments (:mod:`resetfx.experiments.paper`, :mod:`resetfx.experiments.reproduce`): the spec's loop hardware, plant
units, controller gain and word-length policy become a :class:`~resetfx.experiments.paper.PaperSetup`.
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from resetfx.experiments import paper as experiments
from resetfx.emulation.batch import Job, run_batch
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.emulation.float_controller import FloatLoopController
from resetfx.flow.loop_setup import loop_config_from_spec
from resetfx.model import blocks as model
from resetfx.experiments.paper import PaperSetup


def setup_from_spec(spec, design=None) -> PaperSetup | None:
    """The experiments' setup for a PI+CgLp spec (None for custom controllers)."""
    if spec.design is None:
        return None
    cfg = loop_config_from_spec(spec)
    policy = design.policy if design is not None else spec.fixed_point.policy
    return PaperSetup(cfg, spec.design.kp, policy, spec.method, spec.design)


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def own_step_response(spec, design, out, amplitude_m: float = 10e-6, duration_s: float = 1.0) -> dict:
    """Step response of the spec's controller, fixed point (IR) and float64, in the spec's loop."""
    cfg = replace(loop_config_from_spec(spec), latency_ticks=design.ir.latency_cycles) \
        if "latency_ticks" in LoopConfig.__dataclass_fields__ else loop_config_from_spec(spec)
    sc = Scenario(reference="step", amplitude_m=amplitude_m, duration_s=duration_s, t_ss_s=duration_s / 2)
    fl = FloatLoopController(design.dc, "half_up", design.policy.input_bits, design.ir.latency_cycles,
                             *design.ir.reset_law)
    br = run_batch([Job(design.ir, sc), Job(fl, sc)], cfg, record=True, parallel=False)
    rows = []
    for label, tr in zip(("fixed point (IR)", "float64"), br.traces):
        m = experiments.step_metrics(tr.t_s, tr.position_m, amplitude_m)
        rows.append({"controller": label, **m, "max_abs_dac_code": float(np.max(np.abs(tr.dac))),
                     "resets": int(np.sum(tr.resets))})
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6))
    for (label, tr), ls in zip(zip(("fixed point (IR)", "float64"), br.traces), ("-", "--")):
        axes[0].plot(tr.t_s, tr.position_m / amplitude_m, ls, lw=1, label=label)
        axes[1].plot(tr.t_s, tr.dac, ls, lw=0.8, label=label)
    axes[0].set_ylabel("y / r")
    axes[1].set_ylabel("DAC code")
    axes[0].set_title(f"{spec.name}: {amplitude_m * 1e6:g} um step on the emulated stage")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_xlabel("time (s)")
        ax.set_xlim(0, min(0.2, duration_s))
    fig.tight_layout()
    out.savefig(fig, "own_step.png")
    plt.close(fig)
    out.write_text("own_step.json", json.dumps(rows, indent=1, default=float) + "\n")
    return {"rows": rows}


def _fmt(v):
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def closed_loop_section(spec, design, out, section) -> None:
    from resetfx.app.build import Image, Table
    res = own_step_response(spec, design, out)
    keys = [k for k in res["rows"][0] if k != "controller"]
    section.paragraphs.append("Closed loop on the cycle-accurate compactRIO loop emulator (encoder counts, fixed-point IR, "
                              f"DAC codes at tick {design.ir.latency_cycles}, exact sub-period ZOH plant).")
    section.tables.append(Table(["controller"] + keys, [[r["controller"]] + [_fmt(r[k]) for k in keys] for r in res["rows"]],
                                "step response of this design: fixed point vs float64"))
    section.images.append(Image("experiments/own_step.png", "step response, fixed point vs float64"))
    setup = setup_from_spec(spec, design)
    if setup is None:
        return
    if spec.experiments.step_response:
        st = experiments.step_responses(out.sub("steps"), setup, quiet=True)
        cols = ["sequence", "name", "overshoot_pct", "rise_time_s", "settling_time_s", "final_error_pct", "max_abs_dac_code"]
        cols = [c for c in cols if c in st["rows"][0]]
        section.tables.append(Table(cols, [[_fmt(r[c]) for c in cols] for r in st["rows"]],
                                    "step responses of the four sequences (paper Fig. stepresponse)"))
        section.images.append(Image("experiments/steps/steps.png", "step responses of the four sequences"))
    if spec.experiments.float_vs_fixed:
        n = model.sequence_number(spec.sequence) or 1
        rows = experiments.float_vs_fixed(out.sub("float_vs_fixed"), setup, sequences=(n,), quiet=True)
        cols = list(rows[0])
        section.tables.append(Table(cols, [[_fmt(r[c]) for c in cols] for r in rows],
                                    "float64 vs fixed point in the same loop (same noise and disturbance)"))
        section.images.append(Image("experiments/float_vs_fixed/float_vs_fixed.png", "closed loop, fixed point vs float64"))
    if spec.experiments.sensitivity_sweep:
        sweep = out.sub("sweep")
        experiments.sensitivity_sweep(sweep, setup, quiet=True)
        for png in sorted(sweep.path.glob("*.png")):
            section.images.append(Image(f"experiments/sweep/{png.name}", "pseudo-sensitivity and max control input"))


def reproduce_section(spec, out, section, fast: bool = False) -> None:
    from resetfx.app.build import Image, _md_table
    from resetfx.experiments.reproduce import reproduce
    setup = setup_from_spec(spec)
    res = reproduce(out, setup=setup, fast=fast, quiet=True, print_report=False)
    text = res.report_path.read_text()
    block, title = [], None
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            block.append(line)
        elif block:
            t = _md_table("\n".join(block))
            t.caption = title or ""
            section.tables.append(t)
            block = []
        if line.startswith("#"):
            title = line.lstrip("# ").strip()
    held = sum(c.holds for c in res.claims)
    section.paragraphs.append(f"{held}/{len(res.claims)} of the paper's qualitative claims reproduced; full report: reproduce/report.md")
    for png in sorted(out.path.rglob("*.png"))[:6]:
        section.images.append(Image(f"reproduce/{png.relative_to(out.path)}", png.stem.replace("_", " ")))
