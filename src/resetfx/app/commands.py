"""Pipeline subcommands registered with :mod:`resetfx.app.cli`: generate, verify, build, reproduce,
sweep, step, optimise-sequence, fuzz."""
from __future__ import annotations

import json
import sys

from resetfx.app.cli import EXIT_FAIL, EXIT_OK, _common, _say, register


@register("generate", "write C and Verilog controller code plus a manifest (IR hash, formats, latency)")
def _setup_generate(p):
    _common(p)
    p.add_argument("--name", default=None, help="C prefix / Verilog module name (default: the spec's name)")
    p.add_argument("--no-verilog", action="store_true", help="C only")
    p.add_argument("--synth", action="store_true", help="also synthesise with Yosys (synth_xilinx, 7-series) into synth.json")
    p.add_argument("--paper-set", action="store_true",
                   help="the six committed defaults (sequences 1-4, and 1 and 4 with the shaping filter), one folder each")
    p.set_defaults(func=cmd_generate)


def cmd_generate(args) -> int:
    from resetfx.flow.generate import generated_files
    from resetfx.reports.outputs import OutputDir
    from resetfx.flow.pipeline import design_from_spec
    from resetfx.flow.spec import check_identifier, load_spec
    if args.paper_set:
        return _generate_paper_set(args)
    spec = load_spec(args.spec)
    name = check_identifier(args.name, "--name") if args.name else spec.name
    design = design_from_spec(spec)
    if args.name:
        from resetfx.flow.pipeline import check_name_free
        check_name_free(name, design.ir, "--name")
    out = OutputDir(args.out, args.force)
    files = out.write_files(generated_files(design.ir, name, verilog=not args.no_verilog, synth=args.synth))
    _say(args, f"generated {', '.join(sorted(files))} for {spec.controller.sequence_name} "
               f"(policy {design.policy.label()}, latency {design.ir.latency_cycles} cycles, IR {design.ir.digest()})",
         f"wrote {len(out.written)} files to {out.path}/")
    return EXIT_OK


def _generate_paper_set(args) -> int:
    from resetfx.flow.generate import paper_set_files
    from resetfx.reports.outputs import OutputDir
    if args.spec:
        from resetfx.core.errors import SpecError
        raise SpecError("--paper-set", "takes no spec", "resetfx generate --paper-set -o DIR")
    root = OutputDir(args.out, args.force)
    for folder, files in paper_set_files(verilog=not args.no_verilog, synth=args.synth).items():
        sub = root.sub(folder)
        for fname, text in files.items():
            sub.write_text(fname, text)
        _say(args, f"  {folder}: {len(files)} files")
    _say(args, f"wrote the paper set to {root.path}/")
    return EXIT_OK


@register("verify", "compile the generated C (gcc) and Verilog (Verilator) and compare with the emulator bit for bit")
def _setup_verify(p):
    _common(p)
    _sample_options(p)
    p.add_argument("--no-verilog", action="store_true")
    p.set_defaults(func=cmd_verify)


def _sample_options(p):
    from resetfx.core.budget import (MAX_VERIFY_SAMPLES_C, MAX_VERIFY_SAMPLES_VERILOG, MIN_VERIFY_SAMPLES,
                                     count_arg)
    p.add_argument("--samples-c", type=count_arg, default=None,
                   help=f"C verification samples, {MIN_VERIFY_SAMPLES}..{MAX_VERIFY_SAMPLES_C} "
                        "(default: the spec's verify_samples_c)")
    p.add_argument("--samples-verilog", type=count_arg, default=None,
                   help=f"Verilog verification samples, {MIN_VERIFY_SAMPLES}..{MAX_VERIFY_SAMPLES_VERILOG} "
                        "(default: the spec's verify_samples_verilog)")


def _sample_counts(args, spec) -> tuple[int, int]:
    """The verification lengths: the options when given (checked against the budgets before
    anything is built; 0 is refused, not read as "unset"), else the spec's."""
    from resetfx.core.budget import (MAX_VERIFY_SAMPLES_C, MAX_VERIFY_SAMPLES_VERILOG, MIN_VERIFY_SAMPLES,
                                     check_count)
    n_c = spec.experiments.verify_samples_c if args.samples_c is None else \
        check_count("--samples-c", args.samples_c, MAX_VERIFY_SAMPLES_C, MIN_VERIFY_SAMPLES)
    n_v = spec.experiments.verify_samples_verilog if args.samples_verilog is None else \
        check_count("--samples-verilog", args.samples_verilog, MAX_VERIFY_SAMPLES_VERILOG, MIN_VERIFY_SAMPLES)
    return n_c, n_v


def cmd_verify(args) -> int:
    from resetfx.reports.outputs import OutputDir
    from resetfx.flow.pipeline import design_from_spec
    from resetfx.core.progress import Progress
    from resetfx.flow.spec import load_spec
    from resetfx.verification.plan import verify_design
    spec = load_spec(args.spec)
    n_c, n_v = _sample_counts(args, spec)
    design = design_from_spec(spec)
    out = OutputDir(args.out, args.force)
    verilog = spec.experiments.verilog and not args.no_verilog
    prog = Progress("verify", 3 if verilog else 2, args.quiet)
    rep = verify_design(design.ir, n_c, n_v, verilog,
                        closed_loop=_closed_loop_trace(spec, design), workdir=out.path / "build", progress=prog)
    prog.done()
    out.write_text("verify.json", json.dumps(rep.to_dict(), indent=1, sort_keys=True) + "\n")
    out.write_text("verify.md", f"# verification of {spec.name}\n\n{rep.table()}\n\n" +
                   "\n".join(r.detail for r in rep.results if r.detail) + "\n")
    _say(args, rep.table(), f"verification {'PASSED' if rep.ok else 'FAILED'}; wrote {out.path}/verify.md")
    if not rep.ok:
        for r in rep.results:
            if r.detail:
                print(r.detail, file=sys.stderr)
    return EXIT_OK if rep.ok else EXIT_FAIL


def _closed_loop_trace(spec, design, n: int = 40_000):
    """Error counts seen by the controller in a closed-loop run (many resets): vectors for verify."""
    try:
        from resetfx.flow.loop_setup import closed_loop_error_trace
    except ImportError:
        return None
    return closed_loop_error_trace(spec, design.ir, n)


@register("build", "the main job: analyse, choose formats, generate C and Verilog, verify bit for bit, compare, experiments, report")
def _setup_build(p):
    p.add_argument("spec", nargs="?", default=None, help="design spec (TOML); default: the paper's PI+CgLp, sequence 1")
    p.add_argument("-o", "--out", default="resetfx-build", help="output folder (default: ./resetfx-build)")
    p.add_argument("--force", action="store_true", help="write into a folder that holds other files")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    p.add_argument("--no-verilog", action="store_true", help="skip the Verilator verification")
    _sample_options(p)
    p.set_defaults(func=cmd_build)


def cmd_build(args) -> int:
    from resetfx.app.build import build
    from resetfx.reports.outputs import OutputDir
    from resetfx.flow.spec import load_spec
    from resetfx.flow.pipeline import design_from_spec
    spec = load_spec(args.spec)
    n_c, n_v = _sample_counts(args, spec)
    design = design_from_spec(spec)          # validate fully before creating the output folder
    out = OutputDir(args.out, args.force)
    res = build(spec, out, quiet=args.quiet, verify_verilog=False if args.no_verilog else None,
                n_c=n_c, n_verilog=n_v, design=design)
    print(res.summary)
    return EXIT_OK if res.ok else EXIT_FAIL


@register("optimise-sequence", "rank all distinct orderings of the parts around the reset element by the HOSIDF criterion")
def _setup_optimise(p):
    _common(p)
    p.add_argument("--band", nargs=2, type=float, default=(1.0, 1000.0), metavar=("F_LO_HZ", "F_HI_HZ"))
    p.add_argument("--harmonics", nargs="+", type=int, default=(3, 5, 7))
    p.add_argument("--no-plant", action="store_true", help="rank by the controller's harmonics alone")
    p.add_argument("--simulate", action="store_true",
                   help="also rank by closed-loop simulation (pseudo-sensitivity on the fixed-point loop emulator)")
    p.set_defaults(func=cmd_optimise)


def cmd_optimise(args) -> int:
    from resetfx.experiments.orderings import plot_orderings, rank_orderings
    from resetfx.reports.outputs import OutputDir
    from resetfx.flow.spec import load_spec
    spec = load_spec(args.spec)
    from resetfx.core.errors import SpecError
    if len(args.harmonics) > 20:
        raise SpecError("--harmonics", f"{len(args.harmonics)} harmonics given", "at most 20 odd harmonics")
    for n in args.harmonics:
        if n < 2 or n % 2 == 0 or n > 99:
            raise SpecError("--harmonics", f"{n} is not an odd harmonic in 3..99 (even HOSIDFs of reset elements vanish)",
                            "3, 5, 7, ..., 99")
    from resetfx.experiments.orderings import check_band
    check_band(args.band)
    parts = spec.design.parts(spec.shaping) if spec.design is not None else {b.name: b for b in spec.controller.blocks}
    plant = None if args.no_plant else spec.plant.ss()
    scores = rank_orderings(parts, plant, tuple(args.band), tuple(args.harmonics))
    out = OutputDir(args.out, args.force)
    rows = ["| rank | ordering | paper No. | J (higher harmonics / DF) | |L_3| at band centre |", "|---:|---|---:|---:|---:|"]
    for i, s in enumerate(scores, 1):
        rows.append(f"| {i} | {s.name} | {s.paper_number or ''} | {s.score:.4g} | {s.l3_at_band_mid:.4g} |")
    table = "\n".join(rows)
    out.write_text("ranking.md", f"# orderings of {spec.name} ranked by the HOSIDF criterion\n\nband {args.band[0]:g}-"
                   f"{args.band[1]:g} Hz, harmonics {list(args.harmonics)}\n\n{table}\n")
    out.write_text("ranking.json", json.dumps([s.__dict__ for s in scores], indent=1, default=str) + "\n")
    plot_orderings(parts, plant, scores, tuple(args.band), out)
    _say(args, table, f"best: {scores[0].name}; wrote {out.path}/ranking.md and orderings_l3.png")
    if args.simulate:
        from resetfx.experiments.orderings import rank_by_simulation
        sim = rank_by_simulation(spec, parts)
        rows = ["| rank | ordering | paper No. | mean pseudo-sensitivity | max DAC code |", "|---:|---|---:|---:|---:|"]
        for i, s in enumerate(sim, 1):
            rows.append(f"| {i} | {s.name} | {s.paper_number or ''} | {s.mean_pseudo_sensitivity:.4g} | {s.max_dac_code:.0f} |")
        out.write_text("ranking_simulated.md", "# closed-loop ranking (fixed-point loop emulator, 0.1 % noise)\n\n"
                       + "\n".join(rows) + "\n")
        out.write_text("ranking_simulated.json", json.dumps([s.__dict__ for s in sim], indent=1, default=str) + "\n")
        _say(args, "\n".join(rows), f"best in closed loop: {sim[0].name}")
    return EXIT_OK


@register("reproduce", "the paper's TABLES 1experiment, 2experiment and 3experiment on the fixed-point loop emulator")
def _setup_reproduce(p):
    _common(p)
    p.add_argument("--fast", action="store_true", help="fewer seeds and shorter runs")
    p.add_argument("--units-study", action="store_true", help="also rank the readings of the plant's units (docs/units.md)")
    p.set_defaults(func=cmd_reproduce)


def cmd_reproduce(args) -> int:
    from resetfx.app.build_experiments import setup_from_spec
    from resetfx.reports.outputs import OutputDir
    from resetfx.experiments.reproduce import reproduce, units_study
    from resetfx.flow.spec import load_spec
    spec = load_spec(args.spec)
    if spec.design is None:
        from resetfx.core.errors import SpecError
        raise SpecError("controller.type", "the paper's tables need the PI+CgLp structure", "pi_cglp")
    out = OutputDir(args.out, args.force)
    res = reproduce(out, setup=setup_from_spec(spec), fast=args.fast, quiet=args.quiet, print_report=not args.quiet)
    if args.units_study:
        units_study(out.sub("units"))
    held = sum(c.holds for c in res.claims)
    print(f"{held}/{len(res.claims)} qualitative claims reproduced; report {res.report_path}")
    return EXIT_OK


@register("sweep", "pseudo-sensitivity and max control input over frequency x sequence x noise (paper Fig. S and C)")
def _setup_sweep(p):
    _common(p)
    p.add_argument("--freqs", type=int, default=20, help="number of log-spaced frequencies, 1-1000 Hz")
    p.add_argument("--shaping", action="store_true", help="also the shaping-filter sweep of sequences 1 and 4 at 3 % noise")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args) -> int:
    from resetfx.experiments import paper as experiments
    from resetfx.app.build_experiments import setup_from_spec
    from resetfx.reports.outputs import OutputDir
    from resetfx.flow.spec import load_spec
    spec = load_spec(args.spec)
    if spec.design is None:
        from resetfx.core.errors import SpecError
        raise SpecError("controller.type", "the sweep compares the four sequences of a PI+CgLp", "pi_cglp")
    if not 2 <= args.freqs <= 200:
        from resetfx.core.errors import SpecError
        raise SpecError("--freqs", f"{args.freqs} is out of range", "2..200")
    out = OutputDir(args.out, args.force)
    setup = setup_from_spec(spec)
    freqs = experiments.default_freqs_hz(args.freqs)
    experiments.sensitivity_sweep(out, setup, freqs, quiet=args.quiet)
    if args.shaping:
        experiments.shaping_sweep(out, setup, freqs, quiet=args.quiet)
    _say(args, f"wrote the sweep to {out.path}/")
    return EXIT_OK


@register("step", "step responses of the four sequences on the emulated stage")
def _setup_step(p):
    _common(p)
    p.add_argument("--amplitude-um", type=float, default=10.0)
    p.set_defaults(func=cmd_step)


def cmd_step(args) -> int:
    from resetfx.experiments import paper as experiments
    from resetfx.app.build_experiments import setup_from_spec
    from resetfx.reports.outputs import OutputDir
    from resetfx.flow.spec import load_spec
    spec = load_spec(args.spec)
    if spec.design is None:
        from resetfx.core.errors import SpecError
        raise SpecError("controller.type", "step compares the four sequences of a PI+CgLp; use build for custom designs", "pi_cglp")
    if not (0 < args.amplitude_um <= 1e4):
        from resetfx.core.errors import SpecError
        raise SpecError("--amplitude-um", f"{args.amplitude_um} is out of range", "0 < A <= 10000 um")
    out = OutputDir(args.out, args.force)
    st = experiments.step_responses(out, setup_from_spec(spec), amplitude_m=args.amplitude_um * 1e-6, quiet=args.quiet)
    for r in st["rows"]:
        _say(args, "  " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()))
    return EXIT_OK


@register("float-vs-fixed", "the same closed-loop scenarios with the fixed-point IR and the float64 controller, side by side")
def _setup_fvf(p):
    _common(p)
    p.add_argument("--freqs", nargs="+", type=float, default=(1.0, 10.0, 100.0), help="reference frequencies (Hz)")
    p.add_argument("--noise", type=float, default=1.0, help="measurement noise, %% of the reference amplitude")
    p.set_defaults(func=cmd_fvf)


def cmd_fvf(args) -> int:
    from resetfx.experiments import paper as experiments
    from resetfx.model import blocks as model
    from resetfx.app.build_experiments import setup_from_spec
    from resetfx.core.errors import SpecError
    from resetfx.reports.outputs import OutputDir
    from resetfx.flow.spec import load_spec
    spec = load_spec(args.spec)
    if spec.design is None:
        raise SpecError("controller.type", "float-vs-fixed runs the PI+CgLp sequences; use build for custom designs", "pi_cglp")
    if len(args.freqs) > 50:
        raise SpecError("--freqs", f"{len(args.freqs)} frequencies given", "at most 50")
    for f in args.freqs:
        if not (0 < f < spec.loop.rate_hz / 2):
            raise SpecError("--freqs", f"{f} Hz is out of range", f"0 < f < {spec.loop.rate_hz / 2:g} Hz")
    if not (0 <= args.noise <= 100):
        raise SpecError("--noise", f"{args.noise:g} % is out of range", "0 .. 100 %")
    out = OutputDir(args.out, args.force)
    n = model.sequence_number(spec.sequence) or 1
    rows = experiments.float_vs_fixed(out, setup_from_spec(spec), freqs_hz=tuple(args.freqs), sequences=(n,),
                                      noise_level=args.noise / 100, quiet=args.quiet)
    for r in rows:
        _say(args, f"  {r['freq_hz']:g} Hz: max|e| fixed {r['fixed_max_abs_e_counts']:g} / float {r['float_max_abs_e_counts']:g} counts, "
                   f"max DAC fixed {r['fixed_max_abs_dac_code']:g} / float {r['float_max_abs_dac_code']:g}")
    return EXIT_OK


@register("fuzz", "random designs: emulator vs C (vs Verilog) bit for bit; failing designs saved as JSON reproducers")
def _setup_fuzz(p):
    from resetfx.verification.fuzz import setup_cli
    setup_cli(p)
