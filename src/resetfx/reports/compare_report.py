"""``resetfx compare``: the float vs fixed-point report of one design (tables, CSV/JSON, PNG)."""
from __future__ import annotations

import csv
import io
import json
import math

import numpy as np

from resetfx.analysis.hosidf import controller_hosidf
from resetfx.flow import compare as cmp
from resetfx.reports.outputs import OutputDir
from resetfx.flow.pipeline import design_from_spec
from resetfx.flow.spec import Spec


def run_compare(spec: Spec, out: OutputDir, quiet: bool = False, design=None) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from resetfx.core.progress import Progress

    prog = Progress("compare", 4, quiet)
    design = design if design is not None else design_from_spec(spec)
    prog.step("policy chosen")
    dc, ir = design.dc, design.ir
    rep = cmp.compare(dc, ir, dac_lsb_v=spec.loop.dac_lsb_v)
    cmp.plot_block_responses(dc, ir, out)
    prog.step("compared")
    rows = design.sweep or tuple(cmp.wordlength_sweep(dc, range(16, 49, 4), spec.fixed_point.policy))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["word_bits", "total_register_bits", "max_dev_counts", "rms_dev_counts", "reset_instants_differing", "error"])
    for r in rows:
        w.writerow([r.word_bits, r.total_bits, f"{r.max_dev_counts:.6g}", f"{r.rms_dev_counts:.6g}", r.reset_instants_differing, r.error])
    out.write_text("wordlength_sweep.csv", buf.getvalue())
    cmp.plot_sweep(list(rows), out, budget_counts=spec.fixed_point.error_budget_counts)
    prog.step("word-length sweep")
    # fixed-point HOSIDF of the whole controller against the analytic one
    lines = []
    if len(spec.controller.reset_elements) == 1:
        f = np.array([1, 2, 5, 10, 20, 50, 100, 200])
        fh = cmp.fixed_point_hosidf(ir, f, amplitude_counts=0.5 * ir.reg("e").fmt.max_int)
        ctrl = spec.controller
        g = spec.units_gain
        fig, ax = plt.subplots(figsize=(8, 4.5))
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["freq_hz", "n", "fixed_mag", "analytic_mag", "fixed_phase_deg", "analytic_phase_deg"])
        for n in (1, 3, 5):
            an = controller_hosidf(ctrl, 2 * np.pi * fh.freq_hz, n) * g
            l, = ax.loglog(fh.freq_hz, np.abs(an), label=f"analytic $H_{n}$")
            ax.loglog(fh.freq_hz, np.abs(fh.harmonics[n]), "o", color=l.get_color(), label=f"bit-true $H_{n}$")
            for i, fr in enumerate(fh.freq_hz):
                w.writerow([f"{fr:.6g}", n, f"{abs(fh.harmonics[n][i]):.6g}", f"{abs(an[i]):.6g}",
                            f"{np.degrees(np.angle(fh.harmonics[n][i])):.3f}", f"{np.degrees(np.angle(an[i])):.3f}"])
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("|H_n| (DAC counts per count)")
        ax.set_title("HOSIDF of the bit-true controller vs the continuous design")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, ncol=3)
        fig.tight_layout()
        out.savefig(fig, "fixed_point_hosidf.png")
        plt.close(fig)
        out.write_text("fixed_point_hosidf.csv", buf.getvalue())
    prog.step("fixed-point HOSIDF")
    prog.done()
    data = {
        "policy": design.policy.label(), "ir_digest": ir.digest(),
        "signals": [s.__dict__ for s in rep.signals],
        "blocks": [{"block": b.block, "max_pole_shift": b.max_pole_shift, "max_zero_shift": b.max_zero_shift,
                    "dc_gain_error_rel": b.dc_gain_error_rel,
                    "poles_float": [str(p) for p in b.poles_float], "poles_fixed": [str(p) for p in b.poles_fixed]}
                   for b in rep.blocks],
        "saturating_nodes": rep.saturating_nodes, "overflow_events": rep.overflow_events,
        "budget_counts": spec.fixed_point.error_budget_counts,
    }
    out.write_text("compare.json", json.dumps(data, indent=1, sort_keys=True, default=str) + "\n")
    md = [f"# float vs fixed point: {spec.name}", "", f"policy `{design.policy.label()}`, IR `{ir.digest()}`", "",
          rep.table(), "", "| block | max pole shift | max zero shift | DC gain error |", "|---|---:|---:|---:|"]
    for b in rep.blocks:
        md.append(f"| {b.block} | {b.max_pole_shift:.3g} | {b.max_zero_shift:.3g} | {b.dc_gain_error_rel:.3g} |")
    md += ["", f"saturating nodes (anti-windup clamp / DAC): {', '.join(rep.saturating_nodes) or 'none'}", ""]
    out.write_text("compare.md", "\n".join(md) + "\n")
    lines.append(f"policy {design.policy.label()}: max deviation {rep.max_dev_counts:.3g} DAC counts "
                 f"(budget {spec.fixed_point.error_budget_counts:g})")
    lines.append(rep.table())
    return "\n".join(lines)
