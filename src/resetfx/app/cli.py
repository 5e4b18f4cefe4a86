"""The ``resetfx`` command line: one subcommand per user task, built from the command tables.

Owns the parser (one subparser per :class:`~resetfx.app.common.Command` of
:mod:`resetfx.app.commands`, :mod:`resetfx.app.experiment_commands` and :mod:`resetfx.app.study_cli`, in the order of
:data:`COMMANDS`) and :func:`main`: running the command inside an output session, and turning
every error into one clear line on stderr with its exit status (2 bad input, 3 the machine, 1 a
finding, 130 interrupted; never a traceback for a user mistake).  ``--json`` on every subcommand
(:mod:`resetfx.app.summary`) prints the command's summary as one JSON document on stdout.  Each command reads an optional
TOML spec (the embedded default is the paper's PI+CgLp, sequence 1) and writes into the folder the
user names with ``-o``.
"""
from __future__ import annotations

import argparse
import atexit
import os
import signal
import sys
import threading

from resetfx.toolchain import run as toolrun  # light (stdlib only): its Terminated must exist before any import can be interrupted
from resetfx.app import calibrate_cli, commands, experiment_commands, study_cli
from resetfx.app.common import ArgumentParser, one_line
from resetfx.app.summary import add_json_option, json_stdout
from resetfx.core import cache_evict
from resetfx.core.errors import (EXIT_ENVIRONMENT, EXIT_FAIL, EXIT_INTERRUPTED, EXIT_USAGE, EnvironmentProblem,
                                 ResetfxError, ToolError, VerificationError)

__all__ = ["COMMANDS", "build_parser", "main"]

#: Every subcommand, in the order ``resetfx --help`` lists them.
COMMANDS = commands.COMMANDS + experiment_commands.COMMANDS + (calibrate_cli.CALIBRATE, study_cli.STUDY, commands.FUZZ)


class _VersionAction(argparse.Action):
    """``--version``: the versions of resetfx, its libraries and the tools it would use (looked up
    only when asked, so that no other command pays for starting the tools)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings=option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from resetfx.app.about import version_text
        print(version_text())
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    """The ``resetfx`` parser: one subparser per entry of :data:`COMMANDS`.

    Returns
    -------
    argparse.ArgumentParser
        Parsing sets ``command`` (the name) and ``func`` (the command's run function).
    """
    ap = ArgumentParser(prog="resetfx", description="Reset controllers to bit-exact fixed-point C and Verilog firmware.")
    ap.add_argument("--version", action=_VersionAction,
                    help="print the resetfx version and those of numpy, scipy, numba and every tool found, and exit")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)
    for cmd in COMMANDS:
        p = sub.add_parser(cmd.name, help=cmd.help)
        cmd.arguments(p)
        add_json_option(p)              # every subcommand, from here: a new command cannot miss it
        p.set_defaults(func=cmd.run)    # after the arguments: the table, not a setup function, decides what runs
    return ap


#: Environment variable: ``1`` lets the interpreter tear itself down at exit (as any Python
#: program), instead of :func:`run` leaving once the exit handlers have run.
TEARDOWN_ENV = "RESETFX_EXIT_TEARDOWN"


class _SigintSeen:
    """Notes that SIGINT arrived and keeps the interrupt alive until :func:`main` handles it.

    Python's default handler raises KeyboardInterrupt once and forgets it; code that catches broad
    errors while it imports (a fallback ``except ImportError``, a C extension that turns the interrupt
    into its own error) can swallow it, and the run would go on for minutes.  So after the first
    SIGINT, KeyboardInterrupt is raised again every :attr:`REPEAT_S` seconds (SIGALRM) until
    :meth:`restore`; the interval leaves the ``finally`` blocks that end tool processes and remove
    temporary folders time to finish.

    An interrupt that lands inside a callback from C (llvmlite's object-cache callback while numba
    compiles) cannot propagate: Python prints it as "Exception ignored in ..." with a traceback.
    After the first SIGINT such a KeyboardInterrupt is dropped silently (:func:`sys.unraisablehook`);
    the next repeat raises it where it can propagate.
    """

    REPEAT_S = 2.0

    def __init__(self):
        self.received = False
        self._old = None
        self._old_alarm = None
        self._old_hook = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)

    def _handler(self, signum, frame):
        if not self.received:
            self.received = True
            self._old_hook = sys.unraisablehook
            sys.unraisablehook = self._unraisable
            self._old_alarm = signal.signal(signal.SIGALRM, self._again)
            signal.setitimer(signal.ITIMER_REAL, self.REPEAT_S, self.REPEAT_S)
        raise KeyboardInterrupt

    @staticmethod
    def _again(signum, frame):
        raise KeyboardInterrupt

    def _unraisable(self, unraisable) -> None:
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            (self._old_hook or sys.__unraisablehook__)(unraisable)

    def restore(self) -> None:
        if self._old_hook is not None:
            sys.unraisablehook = self._old_hook
            self._old_hook = None
        if self._old_alarm is not None:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._old_alarm)
            self._old_alarm = None
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None


def main(argv=None) -> int:
    """Run ``resetfx`` with ``argv`` (default: the process's arguments).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name.

    Returns
    -------
    int
        The exit status.
    """
    seen = _SigintSeen()
    try:
        try:
            # the imports and parsing are inside: Ctrl-C at any moment gives status 130 and one line
            from resetfx.reports import outputs
            ap = build_parser()
            args = ap.parse_args(argv)
            # the caches' sweeps only skip a bad value (keeping entries is safe): reported here
            cache_evict.max_age_days()
            # SIGTERM raises (toolrun.Terminated) so `finally` blocks end tool process groups and
            # remove temporary folders; the output folders opened by the command stay locked until
            # it returns, and a command that returned has its stale files of earlier runs removed
            with toolrun.terminate_raises(), outputs.session(args.command), json_stdout(args):
                rc = int(args.func(args) or 0)
                outputs.finish_all()
            return rc
        except Exception as exc:
            # a C extension interrupted while it initialises turns the KeyboardInterrupt into its
            # own error (pybind11: "ImportError: initialization failed"): after a Ctrl-C, any
            # error is the interrupt
            if seen.received:
                raise KeyboardInterrupt from exc
            raise
        finally:
            seen.restore()
    except toolrun.Terminated:
        print("resetfx: terminated", file=sys.stderr)
        return toolrun.EXIT_TERMINATED
    except EnvironmentProblem as exc:
        print(f"resetfx: environment: {one_line(exc)}", file=sys.stderr)
        return EXIT_ENVIRONMENT
    except ToolError as exc:
        # a tool that started and failed on what resetfx generated: a finding, like a mismatch
        print(f"resetfx: tool failed: {one_line(exc)}", file=sys.stderr)
        return EXIT_FAIL
    except VerificationError as exc:
        # a finding about the generated code (e.g. a sanitizer report), not a mistake in the input
        print(f"resetfx: verification FAILED: {one_line(exc)}", file=sys.stderr)
        return EXIT_FAIL
    except ResetfxError as exc:
        print(f"resetfx: error: {one_line(exc)}", file=sys.stderr)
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


def run() -> None:
    """The process entry point (the ``resetfx`` console script and ``python -m resetfx``): run
    :func:`main` on the process's arguments and exit with its status."""
    rc = main()
    if rc == EXIT_INTERRUPTED:
        # CPython remembers a KeyboardInterrupt that passed through C-level code run during an
        # import (a C extension's PyRun_*), even once handled, and then re-kills the process with
        # SIGINT at exit (status -2, not 130); leaving here gives the documented status
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)
    if threading.active_count() == 1 and os.environ.get(TEARDOWN_ENV, "") != "1":
        # the command is done and its files are closed: the interpreter's teardown of numpy,
        # scipy, numba and matplotlib (0.5-0.6 s here, a tenth of a warm reproduce) frees memory
        # the operating system frees anyway.  The exit handlers still run (logging, pools, Dask);
        # with a thread still running, the normal exit waits for it instead.
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)
    sys.exit(rc)


if __name__ == "__main__":  # pragma: no cover
    run()
