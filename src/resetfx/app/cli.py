"""The ``resetfx`` command line: one subcommand per user task.

Owns argument parsing, turning errors into one clear line on stderr with exit status 2 (never a
traceback for a user mistake), and wiring the pipeline stages for each subcommand.  Each command
reads an optional TOML spec (the embedded default is the paper's PI+CgLp, sequence 1) and writes
into the folder the user names with ``-o``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from resetfx.toolchain import run as toolrun  # light (stdlib only): its Terminated must exist before any import can be interrupted
from resetfx.core.errors import (EXIT_ENVIRONMENT, EXIT_FAIL, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE,
                                 EnvironmentProblem, ResetfxError, VerificationError)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: status 2, one line
        self.print_usage(sys.stderr)
        print(f"resetfx: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _common(p: argparse.ArgumentParser, spec: bool = True, out_default: str | None = None):
    if spec:
        p.add_argument("spec", nargs="?", default=None, help="design spec (TOML); default: the paper's PI+CgLp, sequence 1")
    p.add_argument("-o", "--out", default=out_default, required=out_default is None,
                   help="output folder (created; refused if it holds files resetfx did not make)")
    p.add_argument("--force", action="store_true", help="write into a folder that holds other files")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="resetfx", description="Reset controllers to bit-exact fixed-point C and Verilog firmware.")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("analyse", help="DF/HOSIDF analysis: crossover, phase margin, Kp, |L_3| of the four sequences")
    _common(p)
    p.set_defaults(func=cmd_analyse)

    p = sub.add_parser("compare", help="float vs fixed-point controller: deviation, SQNR, poles/zeros, word-length sweep, fixed-point HOSIDF")
    _common(p)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("init", help="write a commented starter spec")
    p.add_argument("path", help="where to write the spec (refused if it exists unless --force)")
    p.add_argument("--force", action="store_true")
    p.set_defaults(func=cmd_init)

    for name, fn, helptext in _EXTRA_COMMANDS:
        p = sub.add_parser(name, help=helptext)
        fn(p)
    return ap


_EXTRA_COMMANDS: list = []


def register(name: str, helptext: str):
    """Subcommands defined in other modules register here (keeps this module small)."""
    def deco(setup):
        _EXTRA_COMMANDS.append((name, setup, helptext))
        return setup
    return deco


def main(argv=None) -> int:
    try:
        # the imports and parsing are inside: Ctrl-C at any moment gives status 130 and one line
        from resetfx.app import commands as cli_commands  # noqa: F401  (registers the pipeline subcommands)
        from resetfx.reports import outputs
        ap = build_parser()
        args = ap.parse_args(argv)
        # SIGTERM raises (toolrun.Terminated) so `finally` blocks end tool process groups and
        # remove temporary folders; the output folders opened by the command stay locked until
        # it returns, and a command that returned has its stale files of earlier runs removed
        with toolrun.terminate_raises(), outputs.session(args.command):
            rc = int(args.func(args) or 0)
            outputs.finish_all()
        return rc
    except toolrun.Terminated:
        print("resetfx: terminated", file=sys.stderr)
        return toolrun.EXIT_TERMINATED
    except EnvironmentProblem as exc:
        print(f"resetfx: environment: {_one_line(exc)}", file=sys.stderr)
        return EXIT_ENVIRONMENT
    except VerificationError as exc:
        # a finding about the generated code (e.g. a sanitizer report), not a mistake in the input
        print(f"resetfx: verification FAILED: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAIL
    except ResetfxError as exc:
        print(f"resetfx: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        # the machine refused (read-only or full file system, permissions, limits): not the input
        where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
        print(f"resetfx: environment: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_ENVIRONMENT
    except MemoryError:
        print("resetfx: environment: out of memory", file=sys.stderr)
        return EXIT_ENVIRONMENT
    except KeyboardInterrupt:
        print("resetfx: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line: a newline in a field path or a tool's output must not
    split what a script reads as one message."""
    return " ".join(str(exc).split("\n")).replace("\r", " ")


def _say(args, *lines):
    if not getattr(args, "quiet", False):
        for line in lines:
            print(line)


# ---------------------------------------------------------------------------------------------
# analyse
# ---------------------------------------------------------------------------------------------

def cmd_analyse(args) -> int:
    from resetfx.reports.outputs import OutputDir
    from resetfx.flow.spec import load_spec
    from resetfx.reports.analysis_report import analyse
    spec = load_spec(args.spec)
    out = OutputDir(args.out, args.force)
    summary = analyse(spec, out)
    _say(args, summary, f"wrote {len(out.written)} files to {out.path}/")
    return EXIT_OK


def cmd_compare(args) -> int:
    from resetfx.reports.outputs import OutputDir
    from resetfx.flow.spec import load_spec
    from resetfx.reports.compare_report import run_compare
    from resetfx.flow.pipeline import design_from_spec
    spec = load_spec(args.spec)
    design = design_from_spec(spec)          # validate fully before creating the output folder
    out = OutputDir(args.out, args.force)
    summary = run_compare(spec, out, quiet=args.quiet, design=design)
    _say(args, summary, f"wrote {len(out.written)} files to {out.path}/")
    return EXIT_OK


def cmd_init(args) -> int:
    from resetfx.reports.outputs import write_new_file
    from resetfx.flow.starter import STARTER_SPEC
    # the checks (empty path, a folder, below a file, exists) and the atomic write live with the
    # other output rules; the temporary file has a fresh name, never the user's <name>.tmp
    p = write_new_file(args.path, STARTER_SPEC, force=args.force, what="init")
    print(f"wrote starter spec {p}")
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    # run through the package module so subcommands register on the same module object
    from resetfx.app.cli import main as _main
    sys.exit(_main())
