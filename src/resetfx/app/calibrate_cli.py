"""``resetfx calibrate SPEC MEASURED -o DIR``: fit the emulated experiment to measured statistics.

Owns the command: read the spec (a file, or ``builtin:paper`` for the embedded default) and the
MEASURED file (:mod:`resetfx.experiments.measured`), take the unknowns from ``--fit NAME=LO,HI`` or
the file's ``[calibrate]`` table, check everything before any folder is made (one-line errors, exit
2), run :func:`resetfx.experiments.calibrate.calibrate` (progress with rate and ETA on a terminal,
silent under ``-q``), write its files (:mod:`resetfx.reports.calibrate_files`) and print the fitted
values with their uncertainty and the per-cell ratios.  ``docs/commands/calibrate.md`` describes it.
"""
from __future__ import annotations

import math
import re

from resetfx.app.common import Command, add_common, say
from resetfx.app.scale_options import add_scale_options, check_scale_options, scale_runner
from resetfx.app.summary import emit_summary, summary_of_files
from resetfx.core.errors import EXIT_OK, SpecError

__all__ = ["CALIBRATE", "parse_fit_args"]

BUILTIN_PAPER = "builtin:paper"
_FIT = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*\[?\s*([^,\]]+?)\s*,\s*([^,\]]+?)\s*\]?\s*$")


def parse_fit_args(items) -> tuple:
    """``--fit NAME=LO,HI`` (or ``NAME=[LO,HI]``) options as a checked fit (see
    :func:`resetfx.experiments.measured.check_fit`)."""
    from resetfx.experiments.measured import check_fit
    fit = {}
    for it in items:
        m = _FIT.match(it) if isinstance(it, str) and len(it) < 200 else None
        if not m:
            raise SpecError("--fit", f"{str(it)[:60]!r} is not NAME=LO,HI", "e.g. --fit plant_gain=0.5,1.5")
        try:
            lo, hi = float(m.group(2)), float(m.group(3))
        except ValueError:
            raise SpecError(f"--fit {m.group(1)}", f"{m.group(2)!r}, {m.group(3)!r} are not numbers", "LO,HI numbers") from None
        if m.group(1) in fit:
            raise SpecError(f"--fit {m.group(1)}", "is given twice", "each unknown once")
        fit[m.group(1)] = [lo, hi]
    return check_fit(fit, "--fit")


def _arguments(p):
    p.add_argument("spec", help=f"design spec (TOML) of the firmware that ran, or {BUILTIN_PAPER} (the embedded default)")
    p.add_argument("measured", help="measured statistics: TOML ([[table]] entries, optional [calibrate]) or CSV (long form)")
    add_common(p, spec=False)
    p.add_argument("--fit", action="append", default=[], metavar="NAME=LO,HI",
                   help="an unknown to fit and its range (repeatable, at most 3; replaces MEASURED's [calibrate] fit): "
                        "plant_gain, actuator_tau_ms, stiffness_scale, loop_delay_samples, noise_scale, disturbance_scale")
    p.add_argument("--holdout-hz", nargs="+", type=float, default=None, metavar="HZ",
                   help="frequencies the hold-out fit leaves out (default: MEASURED's holdout_hz)")
    p.add_argument("--no-holdout", action="store_true", help="no hold-out fit")
    p.add_argument("--seeds", nargs="+", type=int, default=None, metavar="SEED",
                   help="noise seeds, the same at every evaluation, 1..16 of them (default: MEASURED's, else 0 1)")
    p.add_argument("--rounds", type=int, default=2, help="response-surface rounds per fit, 1..6, each 1 + 2p + 2^p "
                   "evaluations for p unknowns; the hold-out and the full fit share the first (default: 2)")
    add_scale_options(p)


def _check(args, measured):
    fit = parse_fit_args(args.fit) if args.fit else measured.fit
    if not fit:
        raise SpecError("--fit", "no unknown named (neither --fit nor MEASURED's [calibrate] fit)",
                        "--fit NAME=LO,HI, e.g. plant_gain=0.5,1.5")
    hz = () if args.no_holdout else (tuple(args.holdout_hz) if args.holdout_hz is not None else measured.holdout_hz)
    freqs = {e.freq_hz for e in measured.experiments}
    for f in hz:
        if f not in freqs:
            raise SpecError("--holdout-hz", f"{f:g} Hz is not a frequency of the measured cells",
                            ", ".join(f"{x:g}" for x in sorted(freqs)))
    if hz and set(freqs) <= set(hz):
        raise SpecError("--holdout-hz", "holds out every cell", "some frequencies left to fit on")
    seeds = measured.seeds
    if args.seeds is not None:
        if not 1 <= len(args.seeds) <= 16 or len(set(args.seeds)) != len(args.seeds) or min(args.seeds) < 0:
            raise SpecError("--seeds", f"{args.seeds!r:.60}", "1..16 distinct non-negative seeds")
        seeds = tuple(args.seeds)
    if not 1 <= args.rounds <= 6:
        raise SpecError("--rounds", f"{args.rounds} is out of range", "1..6")
    return fit, hz, seeds


def _unresolved(cal) -> str:
    """How many of the rows out of order differ by less than the model's own seed spread."""
    bad = sum(not r[2] for r in cal.rankings())
    if not bad:
        return ""
    return f" ({len(cal.within_spread())} of the {bad} rows out of order within the model's seed-to-seed spread)"


def cmd_calibrate(args) -> int:
    """``resetfx calibrate``: fit, write the files, print the fitted values and ratios; returns the exit status."""
    from resetfx.core.spec_values import read_toml
    from resetfx.experiments.calibrate import calibrate
    from resetfx.experiments.measured import load_measured
    from resetfx.experiments.paper import setup_from_spec
    from resetfx.flow.spec import load_spec
    from resetfx.reports.calibrate_files import write_calibration
    from resetfx.reports.outputs import OutputDir
    check_scale_options(args)
    path = None if args.spec == BUILTIN_PAPER else args.spec
    spec = load_spec(path)
    if spec.design is None:
        raise SpecError("controller.type", "calibrate runs the PI+CgLp sequences of the measured tables", "pi_cglp")
    spec_data = read_toml(path)[0] if path is not None else {}
    measured = load_measured(args.measured)
    fit, hz, seeds = _check(args, measured)
    setup = setup_from_spec(spec)
    with scale_runner(args):
        cal = calibrate(setup, measured, fit, hz, seeds, quiet=args.quiet, rounds=args.rounds)
    point = cal.fit.point()
    out = OutputDir(args.out, args.force)
    report = write_calibration(out, cal, spec_data, point.loop(setup.cfg).plant, setup.kp_native_value)
    f = cal.fit
    lines = [f"fitted ({cal.evaluations} evaluations, {cal.runs} closed-loop runs; objective {f.cost:.3f} over "
             f"{f.cells} cells):"]
    lines += [f"  {n} = {v:.4g} +- {s:.2g} (misfit), +- {b:.2g} (seeds)" for n, v, s, b in
              zip(f.names, f.values, f.stderr, f.seed_sd)]
    if f.valley_text():
        lines.append(f"  least determined (one sd along the objective's valley): {f.valley_text()}")
    if cal.holdout is not None:
        lines.append("hold-out fit (without " + ", ".join(f"{x:g}" for x in hz) + " Hz): "
                     + ", ".join(f"{n} = {v:.4g}" for n, v in zip(cal.holdout.names, cal.holdout.values)))
    lines.append("cells: table row No. statistic measured -> calibrated (ratio) [hold-out prediction]")
    for c in cal.cells:
        flag = "" if abs(math.log(c.ratio)) <= math.log(1.5) else "  outside x1.5"
        ho = f" [{c.holdout_ratio:.2f}]" if c.held_out else ""
        lines.append(f"  {c.table} {c.row} No.{c.sequence} {c.statistic} {c.measured:.4g} -> {c.calibrated:.4g} "
                     f"({c.ratio:.2f}){ho}{flag}")
    say(args, *lines)
    within, hold = cal.within(), cal.within("holdout")
    ranks = cal.rankings()
    print("within x1.5: " + ", ".join(f"{t} {a}/{b}" for t, (a, b) in within.items())
          + (("; hold-out " + ", ".join(f"{t} {a}/{b}" for t, (a, b) in hold.items())) if hold else "")
          + f"; rankings {sum(r[2] for r in ranks)}/{len(ranks)}{_unresolved(cal)}; {cal.wall_s:.1f} s; report {report}")
    emit_summary(args, summary_of_files(out, "cells.json"))
    return EXIT_OK


CALIBRATE = Command("calibrate", "fit unknowns of the emulated experiment (plant gain, actuator lag, loop delay, "
                    "noise, disturbance) to measured statistics", _arguments, cmd_calibrate)
