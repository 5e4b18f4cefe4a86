"""Pipeline subcommands registered with :mod:`resetfx.cli`: generate, verify, build, reproduce,
sweep, step, optimise-sequence, fuzz."""
from __future__ import annotations

import json
import sys

from .cli import EXIT_FAIL, EXIT_OK, _common, _say, register


@register("generate", "write C and Verilog controller code plus a manifest (IR hash, formats, latency)")
def _setup_generate(p):
    _common(p)
    p.add_argument("--name", default=None, help="C prefix / Verilog module name (default: the spec's name)")
    p.add_argument("--no-verilog", action="store_true", help="C only")
    p.add_argument("--synth", action="store_true", help="also synthesise with Yosys (synth_xilinx, 7-series) into synth.json")
    p.set_defaults(func=cmd_generate)


def cmd_generate(args) -> int:
    from .generate import write_generated
    from .outputs import OutputDir
    from .pipeline import design_from_spec
    from .spec import check_identifier, load_spec
    spec = load_spec(args.spec)
    name = check_identifier(args.name, "--name") if args.name else spec.name
    design = design_from_spec(spec)
    out = OutputDir(args.out, args.force)
    files = write_generated(design.ir, out, name, verilog=not args.no_verilog, synth=args.synth)
    _say(args, f"generated {', '.join(sorted(files))} for {spec.controller.sequence_name} "
               f"(policy {design.policy.label()}, latency {design.ir.latency_cycles} cycles, IR {design.ir.digest()})",
         f"wrote {len(out.written)} files to {out.path}/")
    return EXIT_OK


@register("verify", "compile the generated C (gcc) and Verilog (Verilator) and compare with the emulator bit for bit")
def _setup_verify(p):
    _common(p)
    p.add_argument("--samples-c", type=int, default=None)
    p.add_argument("--samples-verilog", type=int, default=None)
    p.add_argument("--no-verilog", action="store_true")
    p.set_defaults(func=cmd_verify)


def cmd_verify(args) -> int:
    from .outputs import OutputDir
    from .pipeline import design_from_spec
    from .progress import Progress
    from .spec import load_spec
    from .verify import verify_design
    spec = load_spec(args.spec)
    design = design_from_spec(spec)
    out = OutputDir(args.out, args.force)
    verilog = spec.experiments.verilog and not args.no_verilog
    prog = Progress("verify", 3 if verilog else 2, args.quiet)
    rep = verify_design(design.ir, args.samples_c or spec.experiments.verify_samples_c,
                        args.samples_verilog or spec.experiments.verify_samples_verilog, verilog,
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
        from .loop import closed_loop_error_trace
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
    p.add_argument("--samples-c", type=int, default=None)
    p.add_argument("--samples-verilog", type=int, default=None)
    p.set_defaults(func=cmd_build)


def cmd_build(args) -> int:
    from .build import build
    from .outputs import OutputDir
    from .spec import load_spec
    spec = load_spec(args.spec)
    out = OutputDir(args.out, args.force)
    res = build(spec, out, quiet=args.quiet, verify_verilog=False if args.no_verilog else None,
                n_c=args.samples_c, n_verilog=args.samples_verilog)
    print(res.summary)
    return EXIT_OK if res.ok else EXIT_FAIL
