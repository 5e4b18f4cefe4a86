"""How the ``resetfx`` process ends (app/cli.run): once the command is done, the exit handlers run
and the process leaves without the interpreter's teardown (0.5-0.6 s of freeing numpy, scipy,
numba and matplotlib); nothing the command wrote or printed is lost, its status is kept, and a
thread still running is waited for as in any Python program.  (A file object a command left open
would lose its buffer: the commands write through OutputDir, which closes every file.)"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"

_COMMAND = r"""
import argparse, atexit, sys, threading, time
from resetfx.app import cli
out_dir = sys.argv[1]

def command(args):
    atexit.register(lambda: open(out_dir + "/atexit", "w").write("ran"))
    sys.stdout.write("x" * 200_000)                      # buffered, never flushed by the command
    if sys.argv[2] == "thread":
        def late():
            time.sleep(0.5)
            open(out_dir + "/thread", "w").write("done")
        threading.Thread(target=late).start()            # not a daemon: the exit waits for it
    return 3

class Parser:
    def parse_args(self, argv):
        return argparse.Namespace(command="c", func=command, json=False, quiet=True)

cli.build_parser = Parser
cli.run()
"""


@pytest.mark.parametrize("mode", ["plain", "thread"])
def test_the_process_ends_with_its_status_and_nothing_lost(tmp_path, mode):
    env = dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("RESETFX_EXIT_TEARDOWN", None)
    r = subprocess.run([sys.executable, "-c", _COMMAND, str(tmp_path), mode], env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 3, r.stderr[-2000:]
    assert r.stdout == "x" * 200_000
    assert (tmp_path / "atexit").read_text() == "ran"
    if mode == "thread":
        assert (tmp_path / "thread").read_text() == "done"
