"""``resetfx analyse``: the DF/HOSIDF summary of a design, as a table, CSV and PNG plots.

Owns the analysis report: crossover and phase margin from the DF, the tuned Kp next to the paper's
Kp = 3980 (with what the difference means), the DF Bode plot of the controller and open loop, and
|L_3| of the four sequences of TABLE T1.
"""
from __future__ import annotations

import csv
import io
import math

import numpy as np

from resetfx.analysis.hosidf import controller_hosidf, open_loop_hosidf, sequence_l3
from resetfx.analysis.margins import analysis_table
from resetfx.model.controller import SEQUENCE_NAMES
from resetfx.model.paper import PAPER_KP
from resetfx.reports.outputs import OutputDir
from resetfx.flow.spec import Spec

KP_NOTE = ("The paper's Kp = 3980 gives a 756 Hz DF crossover with P(s) as written; Kp = 43.48 gives the designed "
           "100 Hz / 29.3 deg. 3980 / wr (wr = 2*pi*15.43 rad/s) = 41.05 gives 97.4 Hz / 29.2 deg, so the paper's "
           "number is consistent with the FORE written as 1/(s + wr) instead of 1/(s/wr + 1) (to 6 %). resetfx "
           "tunes Kp for the DF crossover (kp = \"auto\"); docs/units.md settles the plant's units.")


def analyse(spec: Spec, out: OutputDir) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plant = spec.plant.ss()
    ctrl = spec.controller
    f = np.logspace(-1, math.log10(spec.loop.rate_hz / 2 * 0.9), 300)
    w = 2 * np.pi * f
    has_one_reset = len(ctrl.reset_elements) == 1
    rows = {}
    if has_one_reset:
        rows = analysis_table(ctrl, plant)
    lines = [f"design {spec.name}: {ctrl.sequence_name} ({spec.source})"]
    if rows:
        lines += [f"  DF crossover      {rows['crossover_hz']:.2f} Hz",
                  f"  DF phase margin   {rows['phase_margin_deg']:.2f} deg",
                  f"  peak |S_DF|       {rows['peak_df_sensitivity']:.3f}"]
    if spec.design is not None:
        lines.append(f"  Kp                {spec.design.kp:.4g} ({'tuned for the DF crossover at wc' if spec.kp_auto else 'from the spec'}); "
                     f"paper: {PAPER_KP:g}")
        lines.append(f"  note: {KP_NOTE}")
    # CSV of the DF of controller and open loop, and |L_n|
    buf = io.StringIO()
    wr = csv.writer(buf)
    header = ["freq_hz", "C1_mag", "C1_phase_deg", "L1_mag", "L1_phase_deg", "S_df_mag", "L3_mag", "L5_mag"]
    wr.writerow(header)
    if has_one_reset:
        c1 = controller_hosidf(ctrl, w, 1)
        l1 = open_loop_hosidf(ctrl, plant, w, 1)
        l3 = open_loop_hosidf(ctrl, plant, w, 3)
        l5 = open_loop_hosidf(ctrl, plant, w, 5)
    else:
        lin = ctrl.linear_equivalent()
        c1 = lin.freq_response(w)
        l1 = c1 * plant.freq_response(w)
        l3 = l5 = np.zeros_like(l1)
    s = 1 / (1 + l1)
    for i in range(len(f)):
        wr.writerow([f"{f[i]:.6g}", f"{abs(c1[i]):.6g}", f"{np.degrees(np.angle(c1[i])):.4f}", f"{abs(l1[i]):.6g}",
                     f"{np.degrees(np.angle(l1[i])):.4f}", f"{abs(s[i]):.6g}", f"{abs(l3[i]):.6g}", f"{abs(l5[i]):.6g}"])
    out.write_text("df_bode.csv", buf.getvalue())

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.loglog(f, np.abs(c1), label="controller DF $C_1$")
    a1.loglog(f, np.abs(l1), label="open loop DF $L_1$")
    a1.loglog(f, np.abs(s), label="DF sensitivity")
    a1.axhline(1, color="k", lw=0.5)
    a1.set_ylabel("magnitude")
    a1.legend()
    a1.grid(True, which="both", alpha=0.3)
    a2.semilogx(f, np.degrees(np.angle(c1)), label="$C_1$")
    a2.semilogx(f, np.degrees(np.unwrap(np.angle(l1))), label="$L_1$")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a2.grid(True, which="both", alpha=0.3)
    a1.set_title(f"DF Bode plot: {ctrl.sequence_name}")
    fig.tight_layout()
    out.savefig(fig, "df_bode.png")
    plt.close(fig)

    if spec.design is not None:
        l3s = sequence_l3(spec.design, plant, w, shaping=spec.shaping)
        buf = io.StringIO()
        wr = csv.writer(buf)
        wr.writerow(["freq_hz"] + [f"L3_seq{n}" for n in sorted(l3s)])
        for i in range(len(f)):
            wr.writerow([f"{f[i]:.6g}"] + [f"{abs(l3s[n][i]):.6g}" for n in sorted(l3s)])
        out.write_text("l3_sequences.csv", buf.getvalue())
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for n in sorted(l3s):
            ax.loglog(f, np.abs(l3s[n]), label=f"No.{n} {SEQUENCE_NAMES[n]}")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("$|L_3(j\\omega)|$")
        ax.set_title("third-harmonic open loop of the four sequences (TABLE T1)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        out.savefig(fig, "l3_sequences.png")
        plt.close(fig)
        at_wc = {n: float(np.interp(spec.design.wc_hz, f, np.abs(l3s[n]))) for n in l3s}
        lines.append("  |L_3| at wc: " + ", ".join(f"No.{n} {v:.3g}" for n, v in sorted(at_wc.items())))
    summary = {"design": spec.name, "sequence": ctrl.sequence_name, **{k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                                                                     for k, v in rows.items()}}
    if spec.design is not None:
        summary.update(kp=spec.design.kp, kp_paper=PAPER_KP, kp_note=KP_NOTE)
    import json
    out.write_text("analysis.json", json.dumps(summary, indent=1, sort_keys=True, default=str) + "\n")
    return "\n".join(lines)
