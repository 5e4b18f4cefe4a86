"""The design subcommands of ``resetfx``, as data: analyse, compare, init, generate, verify, build, fuzz.

Owns what each of these commands does with its arguments: load and check the spec, build the
design, open the output folder, call the stage, print the summary.  Each is a
:class:`~resetfx.app.common.Command` in :data:`COMMANDS` (and :data:`FUZZ`); :mod:`resetfx.app.cli`
turns them into the parser.  Heavy imports stay inside the run functions, so ``resetfx --help``
and a bad option answer at once.
"""
from __future__ import annotations

import sys

from resetfx.app import fuzz_cli
from resetfx.app.common import Command, add_common, add_sample_options, sample_counts, say, vhdl_plan
from resetfx.app.summary import emit_summary, summary_of_files
from resetfx.core.errors import EXIT_FAIL, EXIT_OK

__all__ = ["COMMANDS", "FUZZ"]


def cmd_analyse(args) -> int:
    """``resetfx analyse``: the DF/HOSIDF analysis into ``-o``; returns the exit status."""
    from resetfx.flow.spec import load_spec
    from resetfx.reports.analysis_report import analyse
    from resetfx.reports.outputs import OutputDir
    spec = load_spec(args.spec)
    out = OutputDir(args.out, args.force)
    report = analyse(spec, out)
    say(args, report.text, f"wrote {len(out.written)} files to {out.path}/")
    emit_summary(args, summary_of_files(out, "analysis.json"))
    return EXIT_OK


def cmd_compare(args) -> int:
    """``resetfx compare``: float vs fixed point of the design into ``-o``; returns the exit status."""
    from resetfx.flow.pipeline import design_from_spec
    from resetfx.flow.spec import load_spec
    from resetfx.reports.compare_report import run_compare
    from resetfx.reports.outputs import OutputDir
    spec = load_spec(args.spec)
    design = design_from_spec(spec)          # validate fully before creating the output folder
    out = OutputDir(args.out, args.force)
    report = run_compare(spec, out, quiet=args.quiet, design=design)
    say(args, report.text, f"wrote {len(out.written)} files to {out.path}/")
    emit_summary(args, summary_of_files(out, "compare.json"))
    return EXIT_OK


def _init_arguments(p):
    p.add_argument("path", help="where to write the spec (refused if it exists unless --force)")
    p.add_argument("--force", action="store_true", help="overwrite an existing file at PATH")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")


def cmd_init(args) -> int:
    """``resetfx init``: write the commented starter spec; returns the exit status."""
    from resetfx.flow.starter import STARTER_SPEC
    from resetfx.reports.outputs import write_new_file
    # the checks (empty path, a folder, below a file, exists) and the atomic write live with the
    # other output rules; the temporary file has a fresh name, never the user's <name>.tmp
    p = write_new_file(args.path, STARTER_SPEC, force=args.force, what="init")
    say(args, f"wrote starter spec {p}")
    emit_summary(args, {"spec": str(p), "bytes": len(STARTER_SPEC.encode())})
    return EXIT_OK


def _generate_arguments(p):
    add_common(p)
    p.add_argument("--name", default=None, help="C prefix / Verilog module name (default: the spec's name)")
    p.add_argument("--no-verilog", action="store_true", help="no Verilog module")
    p.add_argument("--no-vhdl", action="store_true", help="no VHDL entity (and no LabVIEW IPIN wrapper)")
    p.add_argument("--synth", action="store_true", help="also synthesise with Yosys (synth_xilinx, 7-series) into synth.json")
    p.add_argument("--timing", action="store_true",
                   help="also place and route on a Lattice ECP5 (Yosys synth_ecp5 + nextpnr-ecp5): Fmax against the "
                        "clock into synth.json and the manifest (implies --synth; minutes per design, cached)")
    p.add_argument("--paper-set", action="store_true",
                   help="the six committed defaults (sequences 1-4, and 1 and 4 with the shaping filter), one folder each")
    from resetfx.core.budget import DEFAULT_TESTBENCH_SAMPLES, MAX_TESTBENCH_SAMPLES, count_arg
    p.add_argument("--testbench", action="store_true",
                   help="also write the portable self-checking testbench (<name>_tb.v), its vector file "
                        "(<name>_vectors.hex) and README_testbench.txt with the simulator command lines")
    p.add_argument("--testbench-samples", type=count_arg, default=None, metavar="N",
                   help=f"samples of the vector file, 1..{MAX_TESTBENCH_SAMPLES} (default {DEFAULT_TESTBENCH_SAMPLES}: "
                        "the edge cases and random inputs of resetfx verify)")


def _testbench_samples(args) -> int | None:
    """The vector count of ``--testbench`` (None without it), checked before any design is built."""
    from resetfx.core.budget import DEFAULT_TESTBENCH_SAMPLES, MAX_TESTBENCH_SAMPLES, check_count
    from resetfx.core.errors import SpecError
    if not args.testbench:
        if args.testbench_samples is not None:
            raise SpecError("--testbench-samples", "given without --testbench", "add --testbench")
        return None
    if args.no_verilog:
        raise SpecError("--testbench", "the testbench checks the Verilog module", "drop --no-verilog")
    if args.testbench_samples is None:
        return DEFAULT_TESTBENCH_SAMPLES
    return check_count("--testbench-samples", args.testbench_samples, MAX_TESTBENCH_SAMPLES)


def cmd_generate(args) -> int:
    """``resetfx generate``: C and Verilog (or the paper set) into ``-o``; returns the exit status."""
    from resetfx.flow.generate import generated_files
    from resetfx.flow.pipeline import design_from_spec
    from resetfx.flow.spec import check_identifier, load_spec
    from resetfx.reports.outputs import OutputDir
    n_tb = _testbench_samples(args)
    if args.paper_set:
        return _generate_paper_set(args, n_tb)
    spec = load_spec(args.spec)
    if spec.bundle is not None:
        from resetfx.app.build_bundle import cmd_generate_bundle
        return cmd_generate_bundle(args, spec)
    name = check_identifier(args.name, "--name") if args.name else spec.name
    design = design_from_spec(spec)
    if args.name:
        from resetfx.flow.pipeline import check_name_free
        check_name_free(name, design.ir, "--name")
    out = OutputDir(args.out, args.force)
    files = out.write_files(generated_files(design.ir, name, verilog=not args.no_verilog, synth=args.synth,
                                            testbench=n_tb, timing=args.timing, clock_hz=spec.loop.clock_hz,
                                            vhdl=not args.no_vhdl))
    say(args, f"generated {', '.join(sorted(files))} for {spec.controller.sequence_name} "
              f"(policy {design.policy.label()}, latency {design.ir.latency_cycles} cycles, IR {design.ir.digest()})",
        f"wrote {len(out.written)} files to {out.path}/")
    emit_summary(args, summary_of_files(out, "manifest.json"))
    return EXIT_OK


def _generate_paper_set(args, n_tb: int | None) -> int:
    from resetfx.core.errors import SpecError
    from resetfx.flow.generate import paper_set_files
    from resetfx.reports.outputs import OutputDir
    if args.spec:
        raise SpecError("--paper-set", "takes no spec", "resetfx generate --paper-set -o DIR")
    root = OutputDir(args.out, args.force)
    folders = []
    for folder, files in paper_set_files(verilog=not args.no_verilog, synth=args.synth, testbench=n_tb,
                                         timing=args.timing, vhdl=not args.no_vhdl).items():
        root.sub(folder).write_files(files)
        folders.append(folder)
        say(args, f"  {folder}: {len(files)} files")
    say(args, f"wrote the paper set to {root.path}/")
    # one manifest per folder, keyed by the folder (the design's name)
    emit_summary(args, {f: summary_of_files(root.path / f, "manifest.json") for f in folders})
    return EXIT_OK


def _verify_arguments(p):
    add_common(p)
    add_sample_options(p)
    p.add_argument("--no-verilog", action="store_true",
                   help="simulate no Verilog (neither Verilator nor Icarus): the C, and the VHDL unless --no-vhdl")
    p.add_argument("--no-icarus", action="store_true",
                   help="skip the portable testbench under Icarus Verilog (the 'Verilog (Icarus)' row)")


def cmd_verify(args) -> int:
    """``resetfx verify``: generated code against the emulator; status 1 when it differs."""
    from resetfx.app.build import BUILD_DIR, closed_loop_trace
    from resetfx.core.progress import Progress
    from resetfx.flow.pipeline import design_from_spec
    from resetfx.flow.spec import load_spec
    from resetfx.reports.outputs import OutputDir
    from resetfx.reports.verify_report import write_verification
    from resetfx.verification.plan import verify_design
    spec = load_spec(args.spec)
    n_c, n_v = sample_counts(args, spec)
    if spec.bundle is not None:
        from resetfx.app.build_bundle import cmd_verify_bundle
        return cmd_verify_bundle(args, spec, n_c, n_v)
    design = design_from_spec(spec)
    out = OutputDir(args.out, args.force)
    verilog = spec.experiments.verilog and not args.no_verilog
    vhdl, n_h = vhdl_plan(args)
    icarus = verilog and not args.no_icarus       # --no-verilog: no Verilog simulator at all
    prog = Progress("verify", 1, args.quiet)
    prog.phase("verifying")      # each target a task of it: samples, rate, ETA
    rep = verify_design(design.ir, n_c, n_v, verilog,
                        closed_loop=closed_loop_trace(spec, design), workdir=out.path / BUILD_DIR, progress=prog,
                        icarus=icarus, vhdl=vhdl, n_vhdl=n_h)
    prog.done()
    table = write_verification(out, spec.name, rep)
    say(args, table.markdown(), f"verification {'PASSED' if rep.ok else 'FAILED'}; wrote {out.path}/verify.md")
    emit_summary(args, summary_of_files(out, "verify.json"))
    if not rep.ok:
        for r in rep.results:
            if r.detail:
                print(r.detail, file=sys.stderr)
    return EXIT_OK if rep.ok else EXIT_FAIL


def _build_arguments(p):
    add_common(p)      # -o is required, as on every other command: one rule
    p.add_argument("--no-verilog", action="store_true",
                   help="simulate no Verilog (neither Verilator nor Icarus); the Verilog is still generated")
    p.add_argument("--no-icarus", action="store_true",
                   help="skip the portable testbench under Icarus Verilog (the 'Verilog (Icarus)' row)")
    p.add_argument("--timing", action="store_true",
                   help="add the placed-and-routed timing (Yosys synth_ecp5 + nextpnr-ecp5 on a Lattice ECP5: does the "
                        "datapath meet the loop clock?) and the synth_xilinx estimate to the report (minutes, cached)")
    p.add_argument("--reverify", action="store_true",
                   help="run every verification row's tool again, even when a row with identical sources, vectors "
                        "and tool passed before (such a row is otherwise reused, and the report says so)")
    add_sample_options(p)


def cmd_build(args) -> int:
    """``resetfx build``: the main job; status 1 when verification failed."""
    from resetfx.app.build import build
    from resetfx.flow.pipeline import design_from_spec
    from resetfx.flow.spec import load_spec
    from resetfx.reports.outputs import OutputDir
    spec = load_spec(args.spec)
    n_c, n_v = sample_counts(args, spec)
    if spec.bundle is not None:
        from resetfx.app.build_bundle import build_bundle
        from resetfx.flow.bundle import design_bundle
        design_bundle(spec)                  # validate fully before creating the output folder
        vhdl, n_h = vhdl_plan(args)
        res = build_bundle(spec, OutputDir(args.out, args.force), quiet=args.quiet,
                           verify_verilog=False if args.no_verilog else None, n_c=n_c, n_verilog=n_v,
                           synth=args.timing, icarus=not args.no_icarus, reverify=args.reverify,
                           verify_vhdl=vhdl, n_vhdl=n_h)
        print(res.summary)
        emit_summary(args, summary_of_files(res.out, "manifest.json"))
        return EXIT_OK if res.ok else EXIT_FAIL
    design = design_from_spec(spec)          # validate fully before creating the output folder
    out = OutputDir(args.out, args.force)
    vhdl, n_h = vhdl_plan(args)
    res = build(spec, out, quiet=args.quiet, verify_verilog=False if args.no_verilog else None,
                n_c=n_c, n_verilog=n_v, design=design, icarus=not args.no_icarus, timing=args.timing,
                verify_vhdl=vhdl, n_vhdl=n_h, reverify=args.reverify)
    print(res.summary)
    emit_summary(args, summary_of_files(res.out, "manifest.json"))
    return EXIT_OK if res.ok else EXIT_FAIL


COMMANDS = (
    Command("analyse", "DF/HOSIDF analysis: crossover, phase margin, Kp, |L_3| of the four sequences",
            add_common, cmd_analyse),
    Command("compare", "float vs fixed-point controller: deviation, SQNR, poles/zeros, word-length sweep, "
            "fixed-point HOSIDF", add_common, cmd_compare),
    Command("init", "write a commented starter spec", _init_arguments, cmd_init),
    Command("generate", "write C, Verilog and VHDL controller code plus a manifest (IR hash, formats, latency)",
            _generate_arguments, cmd_generate),
    Command("verify", "compile the generated C (gcc), Verilog (Verilator) and VHDL (GHDL) and compare with the emulator "
            "bit for bit",
            _verify_arguments, cmd_verify),
    Command("build", "the main job: analyse, choose formats, generate C and Verilog, verify bit for bit, compare, "
            "experiments, report", _build_arguments, cmd_build),
)

#: Listed last in ``resetfx --help``, after the experiment commands.
FUZZ = Command("fuzz", "random designs: emulator vs C (vs Verilog) bit for bit; failing designs saved as JSON reproducers",
               fuzz_cli.setup_cli, fuzz_cli.cmd_fuzz)
