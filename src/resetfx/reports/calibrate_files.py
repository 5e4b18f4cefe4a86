"""The files of ``resetfx calibrate``: the calibrated spec, the fitted values, per-cell ratios, a plot, a report.

Owns how a :class:`resetfx.experiments.calibrate.Calibration` reads and is stored:
:func:`calibration_document` (the fitted unknowns with their uncertainty, cells within x1.5 per
table as printed / calibrated / held out, every cell measured vs model, the row rankings);
:func:`write_calibration` writes ``report.md``, ``cells.csv``, ``cells.json``, ``ratios.png``,
``calibration.toml`` (the fitted values, read back by ``resetfx reproduce --calibrated FILE``) and
``calibrated_spec.toml`` (the input spec with the emulated plant replaced by the calibrated one and
the controller gain pinned, so the design stays the one that ran); :func:`calibrated_comparison_document`
puts an as-printed and a calibrated reproduction side by side.  Every file goes through
:class:`~resetfx.reports.outputs.OutputDir`; the TOML is written by :func:`toml_text` (plain tables
of numbers, strings, booleans and lists: what a spec holds).
"""
from __future__ import annotations

import copy
import math
from pathlib import Path

from resetfx.core.errors import SpecError
from resetfx.experiments.calibrate import WITHIN, Calibration
from resetfx.experiments.calibrate_model import ModelPoint
from resetfx.experiments.unknowns import UNKNOWNS
from resetfx.reports.data_files import write_csv, write_json
from resetfx.reports.document import Document, Section, Table, to_markdown
from resetfx.reports.outputs import OutputDir

__all__ = ["calibration_document", "write_calibration", "toml_text", "calibrated_spec_data",
           "calibrated_comparison_document"]

_BARE = set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")


def _key(k: str) -> str:
    return k if k and set(k) <= _BARE else '"' + k.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise SpecError("toml", f"{v!r} cannot be written", "finite numbers")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise SpecError("toml", f"a {type(v).__name__} cannot be written", "numbers, strings, booleans, lists, tables")


def toml_text(data: dict, header: str = "") -> str:
    """TOML text of ``data`` (top-level keys first, then one ``[table]`` per nested table, in order).

    Parameters
    ----------
    data : dict
        Plain data; tables nest (arrays of tables are written as inline tables).
    header : str
        Comment lines put first (each prefixed ``# ``).

    Returns
    -------
    str
    """
    lines = [f"# {h}" if h else "#" for h in header.splitlines()]

    def emit(table: dict, path: list[str]):
        plain = [(k, v) for k, v in table.items() if not isinstance(v, dict)]
        subs = [(k, v) for k, v in table.items() if isinstance(v, dict)]
        if path and (plain or not subs):
            lines.append("")
            lines.append("[" + ".".join(_key(p) for p in path) + "]")
        lines.extend(f"{_key(k)} = {_value(v)}" for k, v in plain)
        for k, v in subs:
            emit(v, path + [k])
    emit(data, [])
    return "\n".join(lines).lstrip("\n") + "\n"


def calibrated_spec_data(spec_data: dict, plant, kp_native: float) -> dict:
    """The input spec's TOML data with ``[plant]`` replaced by the calibrated plant and
    ``[controller] kp`` pinned to the gain that ran (a calibrated plant must not re-tune the design).

    Parameters
    ----------
    spec_data : dict
        The spec file's parsed TOML (``{}`` for the embedded default).
    plant : resetfx.model.plant.PlantSpec
        The calibrated emulated plant.
    kp_native : float
        The controller's proportional gain in the plant's units.

    Returns
    -------
    dict
    """
    data = copy.deepcopy(spec_data)
    old = data.get("plant", {}) if isinstance(data.get("plant"), dict) else {}
    new = {k: old[k] for k in ("input_unit", "output_unit", "gain_ref_hz") if k in old}
    if plant.form == "tf":
        new["num"], new["den"] = [float(x) for x in plant.num], [float(x) for x in plant.den]
    else:
        new["A"] = [[float(x) for x in row] for row in plant.a]
        new["B"], new["C"], new["D"] = [float(x) for x in plant.b], [float(x) for x in plant.c], float(plant.d or 0.0)
    if plant.input_delay_s > 0.0:
        new["input_delay_s"] = float(plant.input_delay_s)
    data["plant"] = new
    ctrl = data.setdefault("controller", {})
    ctrl["kp"] = float(kp_native)
    return data


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def calibration_document(cal: Calibration) -> Document:
    """The calibration as a person reads it (see the module docstring).

    Parameters
    ----------
    cal : Calibration

    Returns
    -------
    Document
    """
    f = cal.fit
    params = Table(["unknown", "value", "stderr (misfit)", "sd over seeds", "unit", "meaning"],
                   [[n, _fmt(v), _fmt(s), _fmt(b), UNKNOWNS[n].unit, UNKNOWNS[n].meaning]
                    for n, v, s, b in zip(f.names, f.values, f.stderr, f.seed_sd)])
    blocks: list = [params, f"objective (sum of squared log ratios) {f.cost:.3f} over {f.cells} cells; "
                    f"{f.evaluations} evaluations in the last fit; {f.converged}"
                    + (f"; least determined (one sd along the objective's valley): {f.valley_text()}"
                       if f.valley_text() else "")]
    if cal.holdout is not None:
        h = cal.holdout
        blocks.append(f"hold-out fit (without {', '.join(f'{x:g}' for x in cal.holdout_hz)} Hz): "
                      + ", ".join(f"{n} = {_fmt(v)} +- {_fmt(s)}" for n, v, s in zip(h.names, h.values, h.stderr)))
    nom, calw, hold = cal.within("nominal"), cal.within("calibrated"), cal.within("holdout")
    counts = Table(["table", f"as printed within x{WITHIN:g}", f"calibrated within x{WITHIN:g}",
                    f"held-out cells predicted within x{WITHIN:g}"],
                   [[t, f"{nom[t][0]}/{nom[t][1]}", f"{calw[t][0]}/{calw[t][1]}",
                     f"{hold[t][0]}/{hold[t][1]}" if t in hold else "-"] for t in calw])
    total = sum(v[0] for v in calw.values()), sum(v[1] for v in calw.values())
    ranks = cal.rankings()
    ranks_nom = cal.rankings("nominal")
    rank_line = (f"row rankings as measured: calibrated {sum(r[2] for r in ranks)}/{len(ranks)}, "
                 f"as printed {sum(r[2] for r in ranks_nom)}/{len(ranks_nom)}")
    bad = [f"{t} {r}" for t, r, ok in ranks if not ok]
    if bad:
        rank_line += "; differing rows: " + "; ".join(bad)
        near = cal.within_spread()
        rank_line += (f" ({len(near)} of them within the model's seed-to-seed spread: "
                      + ("; ".join(f"{t} {r}" for t, r in near) or "none") + ")")
    cells = Table(["table", "row", "No.", "statistic", "measured", "as printed (ratio)", "calibrated (ratio)",
                   "hold-out prediction (ratio)"],
                  [[c.table, c.row, str(c.sequence), c.statistic, _fmt(c.measured),
                    f"{_fmt(c.nominal)} ({c.nominal_ratio:.2f})", f"{_fmt(c.calibrated)} ({c.ratio:.2f})",
                    f"{_fmt(c.holdout_model)} ({c.holdout_ratio:.2f})" if c.held_out else "-"] for c in cal.cells])
    return Document("resetfx calibrate: the emulated experiment fitted to measured statistics", (
        f"Measured: {cal.source}; seeds {list(cal.seeds)}, noise model {cal.noise_model}; "
        f"{cal.evaluations} evaluations, {cal.runs} closed-loop runs, {cal.samples} samples, {cal.wall_s:.1f} s.",), (
        Section("Fitted unknowns", tuple(blocks), level=2),
        Section("Cells within a factor 1.5", (counts, f"calibrated: {total[0]}/{total[1]} cells", rank_line), level=2),
        Section("Every cell", (cells,), level=2)))


def _rows(cal: Calibration) -> list[dict]:
    return [{"table": c.table, "row": c.row, "sequence": c.sequence, "statistic": c.statistic, "freq_hz": c.freq_hz,
             "measured": c.measured, "nominal": c.nominal, "nominal_ratio": c.nominal_ratio,
             "calibrated": c.calibrated, "ratio": c.ratio, "seed_spread": c.spread, "held_out": c.held_out,
             "holdout_model": c.holdout_model if c.held_out else None,
             "holdout_ratio": c.holdout_ratio if c.held_out else None} for c in cal.cells]


def _plot(out: OutputDir, cal: Calibration, name: str = "ratios.png") -> Path:
    from resetfx.reports.plots import pyplot
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    x = range(len(cal.cells))
    ax.scatter(x, [c.nominal_ratio for c in cal.cells], marker="x", color="0.5", label="as printed")
    ax.scatter(x, [c.ratio for c in cal.cells], marker="o", color="C0", label="calibrated")
    ho = [(i, c.holdout_ratio) for i, c in enumerate(cal.cells) if c.held_out]
    if ho:
        ax.scatter([i for i, _ in ho], [r for _, r in ho], marker="s", facecolors="none", edgecolors="C3",
                   label="hold-out prediction")
    for y in (1 / WITHIN, 1.0, WITHIN):
        ax.axhline(y, color="k" if y == 1.0 else "0.6", lw=0.8, ls="-" if y == 1.0 else "--")
    ax.set_yscale("log")
    ax.set_xlabel("cell (in the order of the MEASURED file)")
    ax.set_ylabel("model / measured")
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    p = out.savefig(fig, name)
    plt.close(fig)
    return p


def write_calibration(out: OutputDir, cal: Calibration, spec_data: dict, plant, kp_native: float) -> Path:
    """Write the calibration's files into ``out`` (see the module docstring).

    Parameters
    ----------
    out : OutputDir
        The folder.
    cal : Calibration
        The result.
    spec_data : dict
        The input spec's TOML data (``{}`` for the embedded default).
    plant : resetfx.model.plant.PlantSpec
        The calibrated emulated plant.
    kp_native : float
        The controller gain that ran, pinned in the calibrated spec.

    Returns
    -------
    Path
        The report (``report.md``).
    """
    f = cal.fit
    values = dict(zip(f.names, f.values))
    cal_data = {"calibration": {**values, "noise_model": cal.noise_model},
                "uncertainty": {n: {"stderr": s, "seed_sd": b} for n, s, b in zip(f.names, f.stderr, f.seed_sd)}}
    out.write_text("calibration.toml", toml_text(cal_data, "resetfx calibrate: fitted unknowns "
                                                 "(resetfx reproduce --calibrated FILE reads [calibration])"))
    out.write_text("calibrated_spec.toml", toml_text(calibrated_spec_data(spec_data, plant, kp_native),
                                                     "resetfx calibrate: the spec with the calibrated emulated plant; "
                                                     "kp pinned to the gain that ran.\nNoise and disturbance "
                                                     "scales are in calibration.toml (not spec keys)."))
    write_csv(out, "cells.csv", _rows(cal))
    write_json(out, "cells.json", {"source": cal.source, "fit": f.as_dict(), "cost": f.cost,
                                   "holdout_hz": list(cal.holdout_hz),
                                   "holdout_fit": cal.holdout.as_dict() if cal.holdout else None,
                                   "within": {k: list(v) for k, v in cal.within().items()},
                                   "holdout_within": {k: list(v) for k, v in cal.within("holdout").items()},
                                   "rankings": [list(r) for r in cal.rankings()],
                                   "rankings_within_seed_spread": [list(r) for r in cal.within_spread()],
                                   "cells": _rows(cal),
                                   "seeds": list(cal.seeds), "setup": cal.setup}, newline=True)
    _plot(out, cal)
    return out.write_text("report.md", to_markdown(calibration_document(cal)))


def calibrated_comparison_document(nominal, calibrated, point: ModelPoint, paper: dict) -> Document:
    """An as-printed and a calibrated reproduction side by side: every table cell and every claim.

    Parameters
    ----------
    nominal, calibrated : resetfx.experiments.reproduce.Reproduction
        The two reproductions (same settings).
    point : ModelPoint
        The calibrated unknowns.
    paper : dict
        Table name -> (paper's table as a dict, sim attribute name, columns).

    Returns
    -------
    Document
    """
    sections = []
    for title, (ref, attr, cols) in paper.items():
        a, b = getattr(nominal.tables, attr), getattr(calibrated.tables, attr)
        rows = []
        for k in ref:
            rows.append([f"{k[0]} shaping, {100 * k[1]:g} %" if isinstance(k, tuple) else str(k)]
                        + [f"{p}; {x:.4g} ({x / p:.2f}); {y:.4g} ({y / p:.2f})" for p, x, y in zip(ref[k], a[k], b[k])])
        n_a = sum(abs(math.log(x / p)) <= math.log(WITHIN) for k in ref for p, x in zip(ref[k], a[k]))
        n_b = sum(abs(math.log(y / p)) <= math.log(WITHIN) for k in ref for p, y in zip(ref[k], b[k]))
        n = sum(len(v) for v in ref.values())
        sections.append(Section(title, (Table(["row"] + [f"No.{c}: paper; as printed (ratio); calibrated (ratio)"
                                                         for c in cols], rows),
                                        f"within x{WITHIN:g}: as printed {n_a}/{n}, calibrated {n_b}/{n}"), level=3))
    by_id = {c.id: c for c in calibrated.claims}

    def verdict(c) -> str:
        return "yes" if c.holds else "**no**"
    claims = Table(["claim", "as printed", "calibrated", "calibrated evidence"],
                   [[c.id, verdict(c), verdict(by_id[c.id]) if c.id in by_id else "-",
                     by_id[c.id].evidence if c.id in by_id else ""] for c in nominal.claims])
    held = (sum(c.holds for c in nominal.claims), sum(c.holds for c in calibrated.claims), len(nominal.claims))
    return Document("resetfx: the paper reproduced as printed and calibrated, side by side", (
        "Calibrated unknowns: " + (", ".join(f"{k} = {v:.4g}" for k, v in point.values) or "none") + ".",), (
        *sections, Section("Qualitative claims", (claims, f"as printed {held[0]}/{held[2]}, calibrated "
                                                  f"{held[1]}/{held[2]} claims reproduced"), level=3)))
