"""The reproduction report: the paper's tables beside the simulated ones, and its claims.

Owns how a :class:`resetfx.experiments.reproduce.Reproduction` reads: :func:`reproduction_document`
builds the :class:`~resetfx.reports.document.Document` (setup, Tables IV,
V and VI as simulated / paper (ratio) per cell with the match metrics,
and the qualitative claims, each reproduced or not with its evidence), which the build report
reuses table by table; :func:`write_reproduction` writes ``report.md``, ``tables.json`` and the
experiment files of the sweeps and step responses (``sweep_hardware/``, ``sweep_ideal/``,
``steps/``) through an :class:`~resetfx.reports.outputs.OutputDir`.
"""
from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from resetfx.experiments.paper_tables import (PAPER_TABLE1_ERROR_01UM, PAPER_TABLE2_DAC, PAPER_TABLE3_ERROR_01UM,
                                              TABLE3_SEQUENCES, match_metrics)
from resetfx.reports import figure_worker, plots
from resetfx.reports.data_files import as_output_dir, write_json
from resetfx.reports.document import Document, Section, Table, to_markdown
from resetfx.reports.experiment_files import write_shaping, write_steps, write_sweep

__all__ = ["REPORT_TITLE", "comparison_section", "reproduction_document", "reproduction_figures",
           "write_reproduction"]

REPORT_TITLE = "resetfx: the paper's experiments reproduced on the fixed-point loop emulator"


def _row_label(k) -> str:
    return f"{k[0]} shaping, {100 * k[1]:g} %" if isinstance(k, tuple) else str(k)


def comparison_section(title: str, sim: dict, paper: dict, cols: tuple, fmt: str, row_label: str = "Hz") -> Section:
    """One of the paper's tables, simulated beside published, as a section (heading level 3).

    Parameters
    ----------
    title : str
        The heading (it names the paper's table).
    sim, paper : dict
        Row key -> cells, simulated and published.
    cols : tuple of int
        The sequences of the columns.
    fmt : str
        Format of a simulated cell (``.1f``).
    row_label : str
        Header of the row keys' column.

    Returns
    -------
    Section
        The table (``sim / paper (ratio)`` per cell) and a paragraph of match metrics.
    """
    table = Table([row_label] + [f"No.{c} sim / paper (ratio)" for c in cols],
                  [[_row_label(k)] + [f"{s:{fmt}} / {p} ({s / p:.2f})" for s, p in zip(sim[k], paper[k])]
                   for k in paper])
    m = match_metrics(sim, paper)
    summary = (f"geometric-mean ratio sim/paper {m['geo_mean_ratio']:.2f}; typical factor "
               f"{m['mean_abs_log_factor']:.2f}; worst factor {m['worst_factor']:.2f}; "
               f"{m['cells_within_2x']}/{m['cells']} cells within 2x")
    return Section(title, (table, summary), level=3)


def _setup_item(key: str, value) -> str:
    """``key = value`` of the setup line; the per-IR tables (``ir_digests``) as ``1: ..., 2: ...``."""
    if isinstance(value, float):
        return f"{key} = {value:.6g}"
    if isinstance(value, dict):
        return f"{key} = " + ("; ".join(f"{k}: {v}" for k, v in value.items()) or "-")
    return f"{key} = {value}"


def reproduction_document(res) -> Document:
    """The reproduction report of a :class:`resetfx.experiments.reproduce.Reproduction`.

    Parameters
    ----------
    res : resetfx.experiments.reproduce.Reproduction
        What :func:`resetfx.experiments.reproduce.reproduce` ran.

    Returns
    -------
    Document
        Setup and settings, one section per table of the paper, and the claims.
    """
    st, t = res.settings, res.tables
    intro = ("Setup: " + ", ".join(_setup_item(k, v) for k, v in res.setup.items()),
             f"Table runs: seeds {list(st.seeds)}, noise {st.noise_model} +-100 nm, disturbance "
             f"{100 * st.disturbance_level:g} %, t_ss = max({st.settle_periods:g} periods, "
             f"{st.settle_min_s:g} s), window max({st.measure_periods:g} periods, "
             f"{st.measure_min_s:g} s); cells = mean over seeds of the per-run maximum.")
    sections = [comparison_section("Table IV: max steady-state |e| (0.1 um)", t.error_01um,
                                   PAPER_TABLE1_ERROR_01UM, (1, 2, 3, 4), ".1f"),
                comparison_section("Table V: max steady-state control input (DAC counts)", t.dac,
                                   PAPER_TABLE2_DAC, (1, 2, 3, 4), ".0f")]
    if t.table3:
        sections.append(comparison_section("Table VI: 1 Hz, max steady-state |e| (0.1 um)", t.table3,
                                           PAPER_TABLE3_ERROR_01UM, TABLE3_SEQUENCES, ".1f", "configuration"))
    claims = Table(["", "claim", "source", "reproduced", "evidence"],
                   [[c.id, c.text, c.source, "yes" if c.holds else "**no**", c.evidence] for c in res.claims])
    held = sum(c.holds for c in res.claims)
    sections.append(Section("Qualitative claims", (
        claims, f"{held}/{len(res.claims)} claims reproduced.",
        "Timings: " + ", ".join(f"{k} {v:.1f}" for k, v in res.timings.items()))))
    return Document(REPORT_TITLE, intro, tuple(sections))


def reproduction_figures(res) -> list[str]:
    """The PNGs :func:`write_reproduction` writes for ``res``, relative to its folder, sorted."""
    names = []
    for folder, pair in (("sweep_hardware", res.sweep_hardware), ("sweep_ideal", res.sweep_ideal)):
        if pair is not None:
            names += [f"{folder}/sweep.png", f"{folder}/sweep_shaping_compare.png"]
    if res.steps is not None:
        names.append("steps/steps.png")
    return sorted(names)


def prefetch_figures(part: str, result) -> None:
    """Start drawing the figures :func:`write_reproduction` writes for one part of a reproduction
    (``reproduce(on_result=prefetch_figures)``) in the figure worker of the current
    :func:`resetfx.reports.figure_worker.figure_worker` block, if any.

    Parameters
    ----------
    part : str
        ``"sensitivity_hardware"``, ``"sensitivity_ideal"`` (``result``: the sweep),
        ``"sweep_hardware"``, ``"sweep_ideal"`` (the (sweep, shaping) pair) or ``"steps"``.
    result : object
        That part of the :class:`resetfx.experiments.reproduce.Reproduction`.
    """
    # the calls write_sweep, write_shaping and write_steps make below, with the same names
    if part in ("sensitivity_hardware", "sensitivity_ideal"):
        figure_worker.prefetch(plots.plot_pseudo_sensitivity, result, "sweep.png")
    elif part in ("sweep_hardware", "sweep_ideal"):
        figure_worker.prefetch(plots.plot_shaping_compare, result[1], "sweep_shaping_compare.png")
    elif part == "steps":
        figure_worker.prefetch(plots.plot_steps, result, "steps.png")


def write_reproduction(outdir, res) -> Path:
    """Write the reproduction: ``report.md``, ``tables.json`` (every number of the report) and the
    files of the sweeps (``sweep_hardware/``, ``sweep_ideal/``) and step responses (``steps/``).

    Parameters
    ----------
    outdir : OutputDir or path
        The folder.
    res : resetfx.experiments.reproduce.Reproduction
        What :func:`resetfx.experiments.reproduce.reproduce` ran.

    Returns
    -------
    Path
        ``report.md``.
    """
    out = as_output_dir(outdir)
    for folder, pair in (("sweep_hardware", res.sweep_hardware), ("sweep_ideal", res.sweep_ideal)):
        if pair is not None:
            sub = out.sub(folder)
            write_sweep(sub, pair[0])
            write_shaping(sub, pair[1])
    if res.steps is not None:
        write_steps(out.sub("steps"), res.steps)
    report = out.write_text("report.md", to_markdown(reproduction_document(res)))
    t, settings = res.tables, res.settings
    write_json(out, "tables.json", {
        "setup": res.setup, "settings": {k: getattr(settings, k) for k in settings.__dataclass_fields__},
        "table1_sim": t.error_01um, "table1_paper": PAPER_TABLE1_ERROR_01UM,
        "table2_sim": t.dac, "table2_paper": PAPER_TABLE2_DAC,
        "table3_sim": {f"{k[0]}_{k[1]}": v for k, v in t.table3.items()},
        "table3_paper": {f"{k[0]}_{k[1]}": v for k, v in PAPER_TABLE3_ERROR_01UM.items()},
        "metrics": res.metrics, "claims": [asdict(c) for c in res.claims], "timings": res.timings})
    return report
