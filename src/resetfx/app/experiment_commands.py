"""The experiment subcommands of ``resetfx``, as data: optimise-sequence, reproduce, sweep, step, float-vs-fixed.

Owns what each of these commands does with its arguments: check them (one-line errors naming the
option), run the study of :mod:`resetfx.experiments` (which returns a result and writes nothing),
hand the result to its writer in :mod:`resetfx.reports`, print the summary.  Each is a
:class:`~resetfx.app.common.Command` in :data:`COMMANDS`.
"""
from __future__ import annotations

from resetfx.app.common import Command, add_common, say
from resetfx.app.scale_options import add_scale_options, check_scale_options, scale_runner
from resetfx.app.summary import emit_summary, summary_of_files
from resetfx.core.errors import EXIT_OK, SpecError

__all__ = ["COMMANDS"]


def _paper_spec(args, why: str):
    """The spec of a command that needs the PI+CgLp structure (the paper's four sequences)."""
    from resetfx.flow.spec import load_spec
    spec = load_spec(args.spec)
    if spec.design is None:
        raise SpecError("controller.type", why, "pi_cglp")
    return spec


def _optimise_arguments(p):
    add_common(p)
    p.add_argument("--band", nargs=2, type=float, default=(1.0, 1000.0), metavar=("F_LO_HZ", "F_HI_HZ"),
                   help="band in Hz of the score J = mean of sum_n |L_n| / |L_1| over log-spaced frequencies (default: 1 1000)")
    p.add_argument("--harmonics", nargs="+", type=int, default=(3, 5, 7),
                   help="odd harmonics of the HOSIDF to rank by, 3..99, at most 20 (default: 3 5 7)")
    p.add_argument("--no-plant", action="store_true", help="rank by the controller's harmonics alone")
    p.add_argument("--simulate", action="store_true",
                   help="also rank by closed-loop simulation (pseudo-sensitivity on the fixed-point loop emulator)")
    add_scale_options(p)


def cmd_optimise(args) -> int:
    """``resetfx optimise-sequence``: rank the orderings, write the ranking; returns the exit status."""
    from resetfx.experiments.orderings import check_band, rank_by_simulation, rank_orderings
    from resetfx.flow.spec import load_spec
    from resetfx.reports.experiment_files import criterion_text, write_orderings, write_simulated_ranking
    from resetfx.reports.outputs import OutputDir
    check_scale_options(args)
    spec = load_spec(args.spec)
    if len(args.harmonics) > 20:
        raise SpecError("--harmonics", f"{len(args.harmonics)} harmonics given", "at most 20 odd harmonics")
    for n in args.harmonics:
        if n < 2 or n % 2 == 0 or n > 99:
            raise SpecError("--harmonics", f"{n} is not an odd harmonic in 3..99 (even HOSIDFs of reset elements vanish)",
                            "3, 5, 7, ..., 99")
    check_band(args.band)
    parts = spec.design.parts(spec.shaping) if spec.design is not None else {b.name: b for b in spec.controller.blocks}
    plant = None if args.no_plant else spec.plant.ss()
    scores = rank_orderings(parts, plant, tuple(args.band), tuple(args.harmonics))
    out = OutputDir(args.out, args.force)
    table = write_orderings(out, spec.name, tuple(args.band), tuple(args.harmonics), scores, parts, plant)
    say(args, criterion_text(tuple(args.band), tuple(args.harmonics)), table.markdown(),
        f"best: {scores[0].name}; wrote {out.path}/ranking.md and orderings_l3.png")
    if args.simulate:
        with scale_runner(args):
            sim = rank_by_simulation(spec, parts)
        table = write_simulated_ranking(out, sim)
        say(args, table.markdown(), f"best in closed loop: {sim[0].name}")
    emit_summary(args, summary_of_files(out, "ranking.json", *(("ranking_simulated.json",) if args.simulate else ()),
                                        keyed=True))
    return EXIT_OK


def _reproduce_arguments(p):
    add_common(p)
    p.add_argument("--fast", action="store_true", help="fewer seeds, shorter runs, 9 sweep frequencies")
    p.add_argument("--units-study", action="store_true", help="also rank the readings of the plant's units (docs/units.md)")
    p.add_argument("--no-sweeps", action="store_true", help="the tables and step responses only, no sweeps")
    p.add_argument("--calibrated", nargs="?", const="builtin:paper", default=None, metavar="CALIBRATION",
                   help="also the calibrated reproduction, side by side with the as-printed one: a calibration.toml "
                        "written by resetfx calibrate (default: the paper's calibration, docs/reproduce.md)")
    add_scale_options(p)


def cmd_reproduce(args) -> int:
    """``resetfx reproduce``: the paper's tables and claims (and the units study); returns the exit status."""
    from resetfx.experiments.paper import setup_from_spec
    from resetfx.experiments.reproduce import batched_kernels, generic_kernel, ideal_kernels, reproduce, units_study
    from resetfx.reports.document import to_markdown
    from resetfx.reports.experiment_files import write_units_study
    from resetfx.reports.outputs import OutputDir
    from resetfx.reports.figure_worker import figure_worker
    from resetfx.reports.paper_report import prefetch_figures, reproduction_document, write_reproduction
    check_scale_options(args)
    spec = _paper_spec(args, "the paper's tables need the PI+CgLp structure")
    calibration = _calibration(args.calibrated) if args.calibrated is not None else None
    out = OutputDir(args.out, args.force)         # once: the units study goes into a subfolder of the same run
    # child processes compile the idealised sweeps' kernels and the generic kernel of the step
    # responses while the hardware sweeps run, and draw
    # the figures while the later parts run (the same bytes as drawn here)
    with figure_worker() as worker, scale_runner(args):
        setup = setup_from_spec(spec)
        ready = worker.call(ideal_kernels, setup.kp_native) if not args.no_sweeps else None
        generic = worker.call(generic_kernel, setup.cfg)
        res = reproduce(setup=setup, fast=args.fast, quiet=args.quiet, sweeps=not args.no_sweeps,
                        on_result=prefetch_figures, before_ideal=ready, before_steps=generic,
                        compile_ahead=lambda irs, cfg, record=False: worker.call(batched_kernels, irs, cfg, record))
        report = write_reproduction(out, res)
        if not args.quiet:
            print(to_markdown(reproduction_document(res)))
        if calibration is not None:
            report = _calibrated_reproduction(args, out, setup, res, *calibration)
        if args.units_study:
            write_units_study(out.sub("units"), units_study(quiet=args.quiet))
    held = sum(c.holds for c in res.claims)
    print(f"{held}/{len(res.claims)} qualitative claims reproduced; report {report}")
    emit_summary(args, summary_of_files(out, "tables.json"))
    return EXIT_OK


def _calibration(arg: str):
    """The calibrated unknowns ``reproduce --calibrated`` uses: the paper's, or a calibration file's."""
    from resetfx.experiments.calibrate_model import PAPER_CALIBRATION, PAPER_NOISE_MODEL, load_calibration
    if arg == "builtin:paper":
        return PAPER_CALIBRATION, PAPER_NOISE_MODEL
    return load_calibration(arg)


def _calibrated_reproduction(args, out, setup, res, point, noise_model):
    """The reproduction on the calibrated model (same settings), written to ``calibrated/``, and the
    side-by-side report ``calibrated.md``; returns its path."""
    from dataclasses import replace
    from resetfx.experiments.reproduce import (PAPER_TABLE1_ERROR_01UM, PAPER_TABLE2_DAC, PAPER_TABLE3_ERROR_01UM,
                                               TABLE3_SEQUENCES, reproduce)
    from resetfx.reports.calibrate_files import calibrated_comparison_document
    from resetfx.reports.document import to_markdown
    from resetfx.reports.paper_report import prefetch_figures, write_reproduction
    settings = point.settings(replace(res.settings, noise_model=noise_model))
    # inside reproduce's figure-worker block: its figures too are drawn while the later parts run
    cal = reproduce(setup=point.setup(setup), settings=settings, quiet=args.quiet, sweeps=not args.no_sweeps,
                    on_result=prefetch_figures)
    write_reproduction(out.sub("calibrated"), cal)
    doc = calibrated_comparison_document(res, cal, point, {
        "Table IV: max steady-state |e| (0.1 um)": (PAPER_TABLE1_ERROR_01UM, "error_01um", (1, 2, 3, 4)),
        "Table V: max steady-state control input (DAC counts)": (PAPER_TABLE2_DAC, "dac", (1, 2, 3, 4)),
        "Table VI: 1 Hz, max steady-state |e| (0.1 um)": (PAPER_TABLE3_ERROR_01UM, "table3", TABLE3_SEQUENCES)})
    text = to_markdown(doc)
    if not args.quiet:
        print(text)
    held = sum(c.holds for c in cal.claims)
    print(f"calibrated: {held}/{len(cal.claims)} qualitative claims reproduced")
    return out.write_text("calibrated.md", text)


def _sweep_arguments(p):
    add_common(p)
    p.add_argument("--freqs", type=int, default=20, help="number of frequencies, log-spaced from 1 to 1000 Hz, 2..200 (default: 20)")
    p.add_argument("--shaping", action="store_true", help="also the shaping-filter sweep of sequences 1 and 4 at 3 %% noise (paper Fig. 10)")


def cmd_sweep(args) -> int:
    """``resetfx sweep``: the pseudo-sensitivity sweep (and the shaping comparison); returns the exit status."""
    from resetfx.experiments import closed_loop
    from resetfx.experiments.paper import setup_from_spec
    from resetfx.reports.experiment_files import write_shaping, write_sweep
    from resetfx.reports.outputs import OutputDir
    spec = _paper_spec(args, "the sweep compares the four sequences of a PI+CgLp")
    if not 2 <= args.freqs <= 200:
        raise SpecError("--freqs", f"{args.freqs} is out of range", "2..200")
    out = OutputDir(args.out, args.force)
    setup = setup_from_spec(spec)
    freqs = closed_loop.default_freqs_hz(args.freqs)
    write_sweep(out, closed_loop.sensitivity_sweep(setup, freqs, quiet=args.quiet))
    if args.shaping:
        write_shaping(out, closed_loop.shaping_sweep(setup, freqs, quiet=args.quiet))
    say(args, f"wrote the sweep to {out.path}/")
    emit_summary(args, summary_of_files(out, "sweep.json", *(("sweep_noshaping.json", "sweep_shaping.json")
                                                              if args.shaping else ()), keyed=True))
    return EXIT_OK


def _step_arguments(p):
    add_common(p)
    p.add_argument("--amplitude-um", type=float, default=10.0, help="step height in micrometres, 0 < A <= 10000 (default: 10)")


def cmd_step(args) -> int:
    """``resetfx step``: the four sequences' step responses; returns the exit status."""
    from resetfx.experiments import closed_loop
    from resetfx.experiments.paper import setup_from_spec
    from resetfx.reports.experiment_files import write_steps
    from resetfx.reports.outputs import OutputDir
    spec = _paper_spec(args, "step compares the four sequences of a PI+CgLp; use build for custom designs")
    if not (0 < args.amplitude_um <= 1e4):
        raise SpecError("--amplitude-um", f"{args.amplitude_um} is out of range", "0 < A <= 10000 um")
    out = OutputDir(args.out, args.force)
    st = closed_loop.step_responses(setup_from_spec(spec), amplitude_m=args.amplitude_um * 1e-6, quiet=args.quiet)
    write_steps(out, st)
    for r in st.rows:
        say(args, "  " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()))
    emit_summary(args, summary_of_files(out, "steps.json"))
    return EXIT_OK


def _fvf_arguments(p):
    add_common(p)
    p.add_argument("--freqs", nargs="+", type=float, default=(1.0, 10.0, 100.0), help="reference frequencies (Hz)")
    p.add_argument("--noise", type=float, default=1.0, help="measurement noise, %% of the reference amplitude")


def cmd_fvf(args) -> int:
    """``resetfx float-vs-fixed``: fixed point against float64 in the loop; returns the exit status."""
    from resetfx.experiments import closed_loop
    from resetfx.experiments.paper import setup_from_spec
    from resetfx.model.controller import sequence_number
    from resetfx.reports.experiment_files import write_float_vs_fixed
    from resetfx.reports.outputs import OutputDir
    spec = _paper_spec(args, "float-vs-fixed runs the PI+CgLp sequences; use build for custom designs")
    if len(args.freqs) > 50:
        raise SpecError("--freqs", f"{len(args.freqs)} frequencies given", "at most 50")
    for f in args.freqs:
        if not (0 < f < spec.loop.rate_hz / 2):
            raise SpecError("--freqs", f"{f} Hz is out of range", f"0 < f < {spec.loop.rate_hz / 2:g} Hz")
    if not (0 <= args.noise <= 100):
        raise SpecError("--noise", f"{args.noise:g} % is out of range", "0 .. 100 %")
    out = OutputDir(args.out, args.force)
    n = sequence_number(spec.sequence) or 1
    res = closed_loop.float_vs_fixed(setup_from_spec(spec), freqs_hz=tuple(args.freqs), sequences=(n,),
                                     noise_level=args.noise / 100, quiet=args.quiet, shaping=spec.shaping)
    write_float_vs_fixed(out, res)
    for r in res.rows:
        say(args, f"  {r['freq_hz']:g} Hz: max|e| fixed {r['fixed_max_abs_e_counts']:g} / float {r['float_max_abs_e_counts']:g} counts, "
                  f"max DAC fixed {r['fixed_max_abs_dac_code']:g} / float {r['float_max_abs_dac_code']:g}")
    emit_summary(args, summary_of_files(out, "float_vs_fixed.json"))
    return EXIT_OK


COMMANDS = (
    Command("optimise-sequence", "rank all distinct orderings of the parts around the reset element by the HOSIDF "
            "criterion", _optimise_arguments, cmd_optimise),
    Command("reproduce", "the paper's Tables IV, V and VI on the fixed-point loop emulator",
            _reproduce_arguments, cmd_reproduce),
    Command("sweep", "pseudo-sensitivity and max control input over frequency x sequence x noise (paper Fig. 7)",
            _sweep_arguments, cmd_sweep),
    Command("step", "step responses of the four sequences on the emulated stage", _step_arguments, cmd_step),
    Command("float-vs-fixed", "the same closed-loop scenarios with the fixed-point IR and the float64 controller, "
            "side by side", _fvf_arguments, cmd_fvf),
)
