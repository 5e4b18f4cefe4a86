"""The closed-loop parts of ``resetfx build``: step responses, float vs fixed in the loop, sweeps and
the paper's tables, for the spec's own design on the spec's own stage.

Owns which experiments the build runs for a spec (its ``[experiments]`` switches) and what of them
the build report shows: each study of :mod:`resetfx.experiments` runs with the spec's setup
(:func:`resetfx.experiments.paper.setup_from_spec`: the firmware ``generate`` writes, per sequence;
one setup for both sections, so each sequence's word-length search runs once), its files are written by
:mod:`resetfx.reports.experiment_files` and :mod:`resetfx.reports.paper_report`, and its results
become the blocks (paragraphs, then tables, then images) of the report's sections.
"""
from __future__ import annotations

from dataclasses import replace

from resetfx.experiments import closed_loop
from resetfx.experiments.paper import setup_from_spec
from resetfx.model.controller import sequence_number
from resetfx.reports import experiment_files as files
from resetfx.reports.document import Block, Image, Table
from resetfx.reports.labels import alignment, headers
from resetfx.reports.outputs import OutputDir

__all__ = ["closed_loop_blocks", "reproduce_blocks"]


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def closed_loop_blocks(spec, design, out: OutputDir, folder: str, setup=None) -> list[Block]:
    """The closed-loop section: the design's own step response, and for a PI+CgLp the four
    sequences' step responses, float vs fixed in the loop and the sweep (as the spec asks).

    Parameters
    ----------
    spec : resetfx.flow.spec.Spec
        The spec.
    design : resetfx.flow.pipeline.Design
        The built design.
    out : OutputDir
        The experiments' folder.
    folder : str
        ``out`` relative to the report (for the images' paths).
    setup : PaperSetup, optional
        The experiments' setup (default :func:`resetfx.experiments.paper.setup_from_spec` of the
        spec and design).

    Returns
    -------
    list of Block
        A paragraph, the tables, the images.
    """
    own = closed_loop.own_step_response(spec, design)
    files.write_own_step(out, own, spec.name)
    keys = [k for k in own.rows[0] if k != "controller"]
    paragraphs = ["Closed loop on the cycle-accurate compactRIO loop emulator (encoder counts, fixed-point IR, "
                  f"DAC codes at tick {design.ir.latency_cycles}, exact sub-period ZOH plant)."]
    rows = [[r["controller"]] + [_fmt(r[k]) for k in keys] for r in own.rows]
    tables = [Table(headers(["controller"] + keys), rows, "step response of this design: fixed point vs float64",
                    alignment(rows))]
    images = [Image(f"{folder}/own_step.png", "step response, fixed point vs float64")]
    setup = setup if setup is not None else setup_from_spec(spec, design)
    ex = spec.experiments
    if setup is not None and ex.step_response:
        st = closed_loop.step_responses(setup, quiet=True)
        files.write_steps(out.sub("steps"), st)
        cols = ["sequence", "name", "overshoot_pct", "rise_time_s", "settling_time_s", "final_error_pct", "max_abs_dac_code"]
        cols = [c for c in cols if c in st.rows[0]]
        rows = [[_fmt(r[c]) for c in cols] for r in st.rows]
        tables.append(Table(headers(cols), rows, "step responses of the four sequences (paper Fig. 11)",
                            alignment(rows)))
        images.append(Image(f"{folder}/steps/steps.png", "step responses of the four sequences"))
    if setup is not None and ex.float_vs_fixed:
        n = sequence_number(spec.sequence) or 1
        fvf = closed_loop.float_vs_fixed(setup, sequences=(n,), quiet=True, shaping=spec.shaping)
        files.write_float_vs_fixed(out.sub("float_vs_fixed"), fvf)
        cols = list(fvf.rows[0])
        rows = [[_fmt(r[c]) for c in cols] for r in fvf.rows]
        tables.append(Table(headers(cols), rows, "float64 vs fixed point in the same loop (same noise and "
                            "disturbance): the DAC difference counts codes where the two loops' noise-driven "
                            "trajectories part (different reset instants), not the arithmetic error of the "
                            "firmware, which section 5 measures on the same input", alignment(rows)))
        images.append(Image(f"{folder}/float_vs_fixed/float_vs_fixed.png", "closed loop, fixed point vs float64"))
    if setup is not None and ex.sensitivity_sweep:
        files.write_sweep(out.sub("sweep"), closed_loop.sensitivity_sweep(setup, quiet=True))
        images.append(Image(f"{folder}/sweep/sweep.png", "pseudo-sensitivity and max control input"))
    return paragraphs + tables + images


def reproduce_blocks(spec, out: OutputDir, folder: str, fast: bool = False, setup=None) -> list[Block]:
    """The paper-reproduction section: the paper's tables and claims (the tables of the
    reproduction report, captioned with their headings) and its figures.

    Parameters
    ----------
    spec : resetfx.flow.spec.Spec
        A PI+CgLp spec.
    out : OutputDir
        The reproduction's folder.
    folder : str
        ``out`` relative to the report.
    fast : bool
        Fewer seeds, shorter runs.
    setup : PaperSetup, optional
        The experiments' setup (default :func:`resetfx.experiments.paper.setup_from_spec`).

    Returns
    -------
    list of Block
        A paragraph, the tables, the images.
    """
    from resetfx.experiments.reproduce import reproduce
    from resetfx.reports.paper_report import reproduction_document, reproduction_figures, write_reproduction
    res = reproduce(setup=setup if setup is not None else setup_from_spec(spec), fast=fast, quiet=True)
    write_reproduction(out, res)
    doc = reproduction_document(res)
    tables = [replace(t, caption=s.title) for s in doc.sections for t in s.tables]
    held = sum(c.holds for c in res.claims)
    blocks: list[Block] = [f"{held}/{len(res.claims)} of the paper's qualitative claims reproduced; "
                           f"full report: {folder}/report.md"]
    images = [Image(f"{folder}/{p}", p.rsplit("/", 1)[-1][:-len(".png")].replace("_", " "))
              for p in reproduction_figures(res)[:6]]
    return blocks + tables + images
