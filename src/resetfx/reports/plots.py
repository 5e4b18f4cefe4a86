"""Every figure resetfx draws, as PNG files written through :class:`resetfx.reports.outputs.OutputDir`.

Owns the plotting back-end (matplotlib with the non-interactive Agg back-end, chosen once in
:func:`pyplot`, imported only when a figure is drawn) and the look of each figure: the DF Bode plot
and |L_3| of the analysis, the float vs quantised blocks, the word-length sweep and the bit-true
HOSIDF of the comparison, the orderings ranked by the HOSIDF criterion, and the closed-loop
experiments (pseudo-sensitivity sweeps, step responses, float vs fixed in the loop).  Each function
takes the numbers a study computed, draws, and saves with :meth:`OutputDir.savefig` (fixed PNG
metadata: the same figure gives the same bytes) and returns what it drew
(:class:`resetfx.reports.drawn.Drawn`: every line's data, the axes' labels, ticks and legends),
so that tests check the plotted data, not pixels.  Figures are drawn to be read at report size:
legends and labels at :data:`LEGEND_FONTSIZE` points or more, and where two curves coincide to
the eye (float and fixed point), their difference on an axis of its own, in units.
"""
from __future__ import annotations

import math

import numpy as np

from resetfx.analysis.hosidf import controller_hosidf, open_loop_hosidf
from resetfx.model.controller import SEQUENCE_NAMES, build_controller
from resetfx.reports import figure_worker
from resetfx.reports.drawn import Drawn, read_figure
from resetfx.reports.log_ticks import minor_ticks_in_view
from resetfx.reports.outputs import OutputDir

#: Colour of each of the paper's four sequences (Table I), the same in every figure.
SEQ_COLORS = {1: "tab:green", 2: "tab:red", 3: "tab:blue", 4: "tab:orange"}
#: Font size (points) of legends: readable where the report shows a figure at column width.
LEGEND_FONTSIZE = 9


def pyplot():
    """``matplotlib.pyplot`` on the Agg back-end (no display needed; imported on first use only,
    so commands that draw nothing do not pay for matplotlib)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(out: OutputDir, fig, name: str, dpi: int | None = None) -> Drawn:
    # one render at the saved resolution: the layout pass that fixes the ticks read_figure sees
    # is the picture saved (fig.savefig would render the whole figure a second time)
    fig.set_dpi(out.PNG_DPI if dpi is None else dpi)
    fig.canvas.draw()
    drawn = read_figure(fig, name)
    out.save_rendered(fig, name)
    pyplot().close(fig)
    return drawn


def _title(ax, text: str, **kw) -> None:
    # the title at the top of the axes, placed once: matplotlib otherwise re-places it on every
    # render by measuring the y axis (every tick label), a quarter of a log-log figure's draw, to
    # find the spot it finds anyway (nothing of these axes is above them)
    ax.set_title(text, y=1.0, **kw)


# ---------------------------------------------------------------------------------------------
# Analysis and comparison of one design
# ---------------------------------------------------------------------------------------------

def plot_df_bode(out: OutputDir, f, c1, l1, s, title: str, name: str = "df_bode.png",
                 crossover_hz: float | None = None, phase_margin_deg: float | None = None) -> Drawn:
    """DF Bode plot: |C_1|, |L_1|, |S_DF| in dB and the phases of C_1 and L_1 over ``f`` (Hz), with
    the DF crossover and the phase margin marked and their values in the legend.

    Parameters
    ----------
    out : OutputDir
        Where the PNG goes.
    f : ndarray
        Frequencies (Hz).
    c1, l1, s : ndarray
        Complex DF of the controller and the open loop, and the DF sensitivity, at ``f``.
    title : str
        The controller's sequence name.
    name : str
        File name.
    crossover_hz, phase_margin_deg : float, optional
        From :func:`resetfx.analysis.margins.crossover_hz` and :func:`~resetfx.analysis.margins.phase_margin_deg`;
        not marked when None (no crossover).

    Returns
    -------
    Drawn
    """
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    a1.semilogx(f, 20 * np.log10(np.abs(c1)), label="controller DF $C_1$")
    a1.semilogx(f, 20 * np.log10(np.abs(l1)), label="open loop DF $L_1$")
    a1.semilogx(f, 20 * np.log10(np.abs(s)), label="DF sensitivity $S$")
    a1.axhline(0, color="k", lw=0.6)
    a1.set_ylabel("magnitude (dB)")
    a1.grid(True, which="both", alpha=0.3)
    a2.semilogx(f, np.degrees(np.angle(c1)), label="$C_1$")
    phase_l1 = np.degrees(np.unwrap(np.angle(l1)))
    a2.semilogx(f, phase_l1, label="$L_1$")
    if crossover_hz is not None and math.isfinite(crossover_hz):
        a1.axvline(crossover_hz, color="k", ls="--", lw=0.8, label=f"DF crossover {crossover_hz:.1f} Hz")
        a2.axvline(crossover_hz, color="k", ls="--", lw=0.8)
        if phase_margin_deg is not None and math.isfinite(phase_margin_deg):
            # the phase is unwrapped, so the -180 deg line is drawn on its branch at the crossover
            # (-180 + k 360), and the margin as the distance from that line to the phase of L_1
            p_c = float(np.interp(math.log(crossover_hz), np.log(f), phase_l1))
            floor_deg = p_c - phase_margin_deg
            a2.axhline(floor_deg, color="tab:red", lw=0.8, ls=":", label=f"{floor_deg:.0f} deg")
            a2.plot([crossover_hz, crossover_hz], [floor_deg, p_c], color="tab:red", lw=2.5,
                    label=f"phase margin {phase_margin_deg:.1f} deg")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a2.grid(True, which="both", alpha=0.3)
    a1.legend(fontsize=LEGEND_FONTSIZE)
    a2.legend(fontsize=LEGEND_FONTSIZE)
    a1.set_title(f"DF Bode plot: {title}")
    minor_ticks_in_view(a1, a2)
    fig.tight_layout()
    return _save(out, fig, name)


def plot_l3_sequences(out: OutputDir, f, l3s: dict, name: str = "l3_sequences.png") -> Drawn:
    """|L_3| of the four sequences of Table I (``l3s``: sequence number -> complex L_3 at ``f``)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for n in sorted(l3s):
        ax.loglog(f, np.abs(l3s[n]), label=f"No.{n} {SEQUENCE_NAMES[n]}")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("$|L_3(j\\omega)|$")
    ax.set_title("third-harmonic open loop of the four sequences (Table I)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=LEGEND_FONTSIZE)
    minor_ticks_in_view(ax)
    fig.tight_layout()
    return _save(out, fig, name)


def plot_block_responses(dc, ir, out: OutputDir, name: str = "block_responses.png") -> Drawn:
    """Bode magnitude/phase of every float block of ``dc`` beside its quantised realisation in
    ``ir``, and, since the two coincide to the eye, their difference |H_fixed - H_float| / |H_float|
    on an axis of its own.

    Parameters
    ----------
    dc : resetfx.model.discretise.DiscreteController
        The float64 discrete controller.
    ir : resetfx.fixedpoint.ir.ControllerIR
        Its fixed-point IR.
    out : OutputDir
        Where the PNG goes.
    name : str
        File name.

    Returns
    -------
    Drawn
    """
    from resetfx.flow.compare import quantised_block_ss
    plt = pyplot()
    f = np.logspace(-1, math.log10(dc.fs_hz / 2 * 0.99), 400)
    w = 2 * np.pi * f
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    for b in dc.blocks:
        hf = b.ss.freq_response(w)
        hq = quantised_block_ss(ir, b.name).freq_response(w)
        l, = a1.semilogx(f, 20 * np.log10(np.abs(hf)), lw=2.5, alpha=0.5, label=f"{b.name} float64")
        a1.semilogx(f, 20 * np.log10(np.abs(hq)), "--", color=l.get_color(), label=f"{b.name} fixed point")
        a2.semilogx(f, np.degrees(np.angle(hf)), lw=2.5, alpha=0.5, color=l.get_color())
        a2.semilogx(f, np.degrees(np.angle(hq)), "--", color=l.get_color())
        # relative, so that blocks of any gain share one axis; floored at 1e-16 (float64 resolution)
        rel = np.maximum(np.abs(hq - hf) / np.maximum(np.abs(hf), 1e-300), 1e-16)
        a3.loglog(f, rel, color=l.get_color(), label=b.name)
    a1.set_ylabel("|H| (dB)")
    a2.set_ylabel("phase (deg)")
    a3.set_ylabel("|H_fixed - H_float| / |H_float|")
    a3.set_xlabel("frequency (Hz)")
    a3.set_title("difference fixed point - float64 (relative, dimensionless)", fontsize=10)
    for ax in (a1, a2, a3):
        ax.grid(True, which="both", alpha=0.3)
    a1.legend(fontsize=LEGEND_FONTSIZE, ncol=min(3, len(dc.blocks)))
    a3.legend(fontsize=LEGEND_FONTSIZE, ncol=min(3, len(dc.blocks)))
    a1.set_title(f"float64 vs quantised blocks ({ir.meta_dict().get('policy', '')})")
    minor_ticks_in_view(a1, a2, a3)
    fig.tight_layout()
    return _save(out, fig, name)


def plot_sweep(rows, out: OutputDir, name: str = "wordlength_sweep.png", budget_counts: float | None = None) -> Drawn:
    """Word length against the maximum and RMS deviation from float (rows of
    :func:`resetfx.flow.compare.wordlength_sweep`; unrealisable word lengths left out).

    Parameters
    ----------
    rows : sequence of resetfx.flow.compare.SweepRow
        The sweep.
    out : OutputDir
        Where the PNG goes.
    name : str
        File name.
    budget_counts : float, optional
        The error budget, drawn as a dotted line.

    Returns
    -------
    Drawn
    """
    plt = pyplot()
    ok = [r for r in rows if math.isfinite(r.max_dev_counts)]
    bits = [r.word_bits for r in ok]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(bits, [max(r.max_dev_counts, 1e-3) for r in ok], "o-", label="max |deviation|")
    ax.semilogy(bits, [max(r.rms_dev_counts, 1e-3) for r in ok], "s--", label="RMS deviation")
    if budget_counts:
        ax.axhline(budget_counts, color="k", lw=0.8, ls=":", label=f"budget {budget_counts:g} DAC count" + ("" if budget_counts == 1 else "s"))
    # one tick per swept word length: bits are integers, never 17.5
    ax.set_xticks(bits)
    ax.set_xticklabels([str(b) for b in bits])
    ax.set_xlabel("signal/state word length (bits)")
    ax.set_ylabel("deviation from float64 (DAC counts)")
    ax.set_title("word length vs deviation of the DAC code from the float64 controller")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=LEGEND_FONTSIZE)
    minor_ticks_in_view(ax)
    fig.tight_layout()
    return _save(out, fig, name)


def plot_fixed_point_hosidf(out: OutputDir, data, name: str = "fixed_point_hosidf.png") -> Drawn:
    """|H_n| of the bit-true controller (points) against the analytic HOSIDF (lines), the test's
    sine amplitude and why it was chosen in the title.

    Parameters
    ----------
    out : OutputDir
        Where the PNG goes.
    data : resetfx.flow.bit_true_hosidf.HosidfComparison
        The bit-true and analytic harmonics at the test frequencies, and the linear range the
        amplitude was chosen in.
    name : str
        File name.

    Returns
    -------
    Drawn
    """
    plt = pyplot()
    lin, fixed = data.linear, data.fixed
    fig, ax = plt.subplots(figsize=(8, 5))
    for n, an in data.analytic.items():
        l, = ax.loglog(data.freq_hz, np.abs(an), label=f"analytic $H_{n}$")
        ax.loglog(data.freq_hz, np.abs(fixed.harmonics[n]), "o", color=l.get_color(), label=f"bit-true $H_{n}$")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|H_n| (DAC counts per error count)")
    ax.set_title(f"HOSIDF of the bit-true controller (sine of {fixed.amplitude_counts:g} counts) vs the continuous "
                 f"design\n{100 * lin.margin:g} % of the largest unsaturated amplitude ({lin.limit_counts:.4g} counts; "
                 f"bound by the {lin.kind}, register {lin.node}, at {lin.freq_hz:g} Hz)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=LEGEND_FONTSIZE, ncol=3)
    minor_ticks_in_view(ax)
    fig.tight_layout()
    return _save(out, fig, name)


def plot_orderings(parts, plant, scores, band_hz, out: OutputDir, name: str = "orderings_l3.png") -> Drawn:
    """|L_3| (|C_3| without a plant) of every ordering, labelled with its HOSIDF criterion J.

    Parameters
    ----------
    parts : dict
        The controller's parts (:func:`resetfx.experiments.orderings.rank_orderings`).
    plant : resetfx.model.statespace.StateSpace or None
        The plant; None plots the controller's harmonic alone.
    scores : sequence of resetfx.experiments.orderings.OrderingScore
        The ranking, best first.
    band_hz : (float, float)
        The frequency band (Hz).
    out : OutputDir
        Where the PNG goes.
    name : str
        File name.
    """
    plt = pyplot()
    f = np.logspace(math.log10(band_hz[0]), math.log10(band_hz[1]), 200)
    w = 2 * np.pi * f
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for s in scores:
        c = build_controller(parts, s.order, name="candidate")
        l3 = open_loop_hosidf(c, plant, w, 3) if plant is not None else controller_hosidf(c, w, 3)
        tag = f" (No.{s.paper_number})" if s.paper_number else ""
        ax.loglog(f, np.abs(l3), label=f"{s.name}{tag}: J = {s.score:.3g}")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("$|L_3(j\\omega)|$")
    ax.set_title("orderings ranked by the HOSIDF criterion (smallest J first)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=LEGEND_FONTSIZE)
    minor_ticks_in_view(ax)
    fig.tight_layout()
    return _save(out, fig, name)


# ---------------------------------------------------------------------------------------------
# Closed-loop experiments (resetfx.experiments.paper)
# ---------------------------------------------------------------------------------------------

def plot_pseudo_sensitivity(res, out: OutputDir, name: str) -> Drawn:
    """Pseudo-sensitivity and maximum DAC code per noise level (one row of axes each), DF
    sensitivity dashed (paper Fig. 7); ``res`` is a :class:`resetfx.experiments.paper.SweepResult`."""
    drawn = figure_worker.take(plot_pseudo_sensitivity, res, out, name)      # drawn by a worker process already
    if drawn is not None:
        return drawn
    plt = pyplot()
    n = len(res.noise_levels)
    fig, axes = plt.subplots(n, 2, figsize=(11, 3.2 * n), squeeze=False)
    for r, lvl in enumerate(res.noise_levels):
        ax_s, ax_u = axes[r]
        for s in res.sequences:
            ax_s.loglog(res.freqs_hz, res.value("s_pseudo", s, lvl), "o-", ms=3, color=SEQ_COLORS.get(s),
                        label=f"No.{s} {SEQUENCE_NAMES[s]}")
            ax_u.loglog(res.freqs_hz, res.value("max_abs_dac_code", s, lvl), "o-", ms=3, color=SEQ_COLORS.get(s),
                        label=f"No.{s}")
        ax_s.loglog(res.freqs_hz, res.df_sensitivity, "k--", label="DF sensitivity")
        _title(ax_s, f"pseudo-sensitivity, noise {100 * lvl:g} %" + (" (shaping filter)" if res.shaping else ""))
        _title(ax_u, f"max |control input| (DAC code), noise {100 * lvl:g} %")
        for ax in (ax_s, ax_u):
            ax.grid(True, which="both", alpha=0.3)
            ax.set_xlabel("frequency (Hz)")
            minor_ticks_in_view(ax)
        ax_s.legend(fontsize=LEGEND_FONTSIZE - 1)
    # fixed margins instead of tight_layout: a grid of log-log axes whose layout pass (every tick
    # label measured) cost as much as rendering it, for the same margins every time (titles,
    # labels and ticks of this figure do not change size with the data)
    fig.subplots_adjust(left=0.065, right=0.985, bottom=0.22 / n, top=1 - 0.13 / n, wspace=0.2, hspace=0.5)
    return _save(out, fig, name, dpi=90)


def plot_shaping_compare(res, out: OutputDir, name: str = "sweep_shaping_compare.png") -> Drawn:
    """Pseudo-sensitivity with and without the shaping filter (paper Fig. 10);
    ``res`` is a :class:`resetfx.experiments.paper.ShapingResult`."""
    drawn = figure_worker.take(plot_shaping_compare, res, out, name)      # drawn by a worker process already
    if drawn is not None:
        return drawn
    plain, shaped, noise_level = res.plain, res.shaped, res.noise_level
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for s in plain.sequences:
        ax.loglog(plain.freqs_hz, plain.value("s_pseudo", s, noise_level), "o--", ms=3, color=SEQ_COLORS[s],
                  label=f"No.{s} without shaping")
        ax.loglog(shaped.freqs_hz, shaped.value("s_pseudo", s, noise_level), "o-", ms=3, color=SEQ_COLORS[s],
                  label=f"No.{s} with shaping")
    ax.loglog(plain.freqs_hz, plain.df_sensitivity, "k:", label="DF sensitivity")
    _title(ax, f"pseudo-sensitivity with {100 * noise_level:g} % noise: shaping filter")
    ax.set_xlabel("frequency (Hz)")
    ax.grid(True, which="both", alpha=0.3)
    minor_ticks_in_view(ax)
    ax.legend(fontsize=LEGEND_FONTSIZE - 1)
    fig.tight_layout()
    return _save(out, fig, name, dpi=90)


def plot_steps(res, out: OutputDir, name: str = "steps.png") -> Drawn:
    """Step responses y / r of the sequences, whole run and first 100 ms (paper
    Fig. 11); ``res`` is a :class:`resetfx.experiments.paper.StepResult`."""
    drawn = figure_worker.take(plot_steps, res, out, name)      # drawn by a worker process already
    if drawn is not None:
        return drawn
    plt = pyplot()
    amplitude_m = res.amplitude_m
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5))
    for s, tr in res.traces.items():
        for ax in axes:
            ax.plot(tr.t_s, tr.position_m / amplitude_m, color=SEQ_COLORS[s], lw=1,
                    label=f"No.{s} {SEQUENCE_NAMES[s]}")
    axes[1].set_xlim(0, min(0.1, res.duration_s))
    _title(axes[0], f"step responses ({amplitude_m * 1e6:g} um step), y / r")
    _title(axes[1], "first 100 ms")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.set_xlabel("time (s)")
    axes[0].legend(fontsize=LEGEND_FONTSIZE - 1)
    fig.tight_layout()
    return _save(out, fig, name, dpi=90)


def plot_float_vs_fixed(res, out: OutputDir, name: str = "float_vs_fixed.png") -> Drawn:
    """Position and DAC code of the first case, fixed point against float64 in the same loop
    (left), and their difference fixed - float64 (right: nm and DAC codes), which the traces hide;
    ``res`` is a :class:`resetfx.experiments.paper.FloatVsFixedResult` with an example."""
    plt = pyplot()
    s, f, ta, tb = res.example
    n = min(len(ta.t_s), len(tb.t_s))      # the same scenario: the same samples
    t_s = ta.t_s[:n]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    (a_pos, a_dpos), (a_dac, a_ddac) = axes
    a_pos.plot(t_s, ta.position_m[:n] * 1e6, lw=1.5, label="fixed point (IR)")
    a_pos.plot(t_s, tb.position_m[:n] * 1e6, "--", lw=1, label="float64")
    a_pos.set_ylabel("position (um)")
    a_dac.plot(t_s, ta.dac[:n], lw=1.2, label="fixed point (IR)")
    a_dac.plot(t_s, tb.dac[:n], "--", lw=0.8, label="float64")
    a_dac.set_ylabel("DAC code")
    a_dpos.plot(t_s, (ta.position_m[:n] - tb.position_m[:n]) * 1e9, lw=0.8, color="tab:purple",
                label="fixed - float64")
    a_dpos.set_ylabel("position difference (nm)")
    a_ddac.plot(t_s, ta.dac[:n].astype(float) - tb.dac[:n].astype(float), lw=0.8, color="tab:purple",
                label="fixed - float64")
    a_ddac.set_ylabel("DAC code difference (codes)")
    a_pos.set_title("fixed point and float64")
    a_dpos.set_title("their difference")
    fig.suptitle(f"No.{s}, {f:g} Hz, {100 * res.noise_level:g} % noise: fixed point vs float64 in the loop")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        # a fixed corner: "best" searches every point of these long traces (slow, and matplotlib warns)
        ax.legend(fontsize=LEGEND_FONTSIZE, loc="upper right")
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    return _save(out, fig, name, dpi=90)


def plot_own_step(res, title: str, out: OutputDir, name: str = "own_step.png") -> Drawn:
    """Step response of one design, fixed point against float64 (the build's closed-loop section);
    ``res`` is a :class:`resetfx.experiments.paper.OwnStepResult`, ``title`` the design's name."""
    plt = pyplot()
    amplitude_m, duration_s = res.amplitude_m, res.duration_s
    fig, axes = plt.subplots(2, 1, figsize=(8, 6))
    for (label, tr), ls in zip(zip(res.labels, res.traces), ("-", "--")):
        axes[0].plot(tr.t_s, tr.position_m / amplitude_m, ls, lw=1, label=label)
        axes[1].plot(tr.t_s, tr.dac, ls, lw=0.8, label=label)
    axes[0].set_ylabel("y / r")
    axes[1].set_ylabel("DAC code")
    axes[0].set_title(f"{title}: {amplitude_m * 1e6:g} um step on the emulated stage")
    for ax in axes:
        ax.grid(alpha=0.3)
        # a fixed corner (the traces are long, see above): below the settled y / r, above the DAC's tail
        ax.legend(fontsize=LEGEND_FONTSIZE, loc="lower right" if ax is axes[0] else "upper right")
        ax.set_xlabel("time (s)")
        ax.set_xlim(0, min(0.2, duration_s))
    fig.tight_layout()
    return _save(out, fig, name)


# ---------------------------------------------------------------------------------------------
# User-defined studies
# ---------------------------------------------------------------------------------------------

def plot_study_lines(out: OutputDir, name: str, lines: dict, xlabel: str, ylabel: str, title: str,
                     logx: bool = False, logy: bool = False, markers_only: bool = False) -> Drawn:
    """One line per series of a study (``resetfx study``'s ``[[plots]]``): ``lines`` maps a series
    label to (x, y) arrays, in the order to draw; points with y <= 0 are dropped on a log y axis;
    ``markers_only`` for random x values (a Monte Carlo field), where a line would mean nothing."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for label, (x, y) in lines.items():
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        keep = np.isfinite(x) & np.isfinite(y) & ((y > 0) if logy else True) & ((x > 0) if logx else True)
        ax.plot(x[keep], y[keep], "o" if markers_only else "o-", ms=3, label=label)
    ax.set_xscale("log" if logx else "linear")
    ax.set_yscale("log" if logy else "linear")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    if len(lines) > 1 or next(iter(lines), "") != "":
        ax.legend(fontsize=LEGEND_FONTSIZE)
    minor_ticks_in_view(ax)
    fig.tight_layout()
    return _save(out, fig, name, dpi=90)
