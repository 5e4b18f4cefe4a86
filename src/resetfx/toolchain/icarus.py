"""Running Icarus Verilog: compiling a testbench with ``iverilog`` and simulating it with ``vvp``.

Owns the Icarus command lines and how long they may run.  ``iverilog -g2001 -Wall`` (the
generated module and the portable testbench are Verilog-2001; ``-Wall`` so that every warning
Icarus has is reported, and :attr:`IcarusRun.warnings` carries them to the caller), then
``vvp -n`` (``-n``: a ``$stop`` ends the run instead of opening the interactive prompt) in the
folder that holds the vector file, because the testbench opens it by a relative name.  Both run
through :func:`resetfx.toolchain.run.run` (own process group, ended on a time-out or an
interrupt).  :func:`run_testbench` works in a given folder (files a user has, as written);
:func:`simulate` writes sources into a temporary ``run-`` folder of the HDL work folder
(:mod:`resetfx.toolchain.hdl_work`) and removes it afterwards.

``vvp`` exits with status 1 after ``$fatal(1)`` and 0 after ``$finish`` (Icarus 11, checked); what
the ``PASS``/``FAIL`` line means is :mod:`resetfx.verification.icarus_target`'s business.
"""
from __future__ import annotations

import subprocess
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Mapping, Sequence

from resetfx.codegen.verilog_lang import check_identifier
from resetfx.core.errors import SpecError, ToolMissingError, ToolTimeoutError
from resetfx.toolchain import run as toolrun
from resetfx.toolchain.hdl_work import work_folder, write_sources
from resetfx.toolchain.tools import iverilog_command, vvp_command

__all__ = ["IVERILOG_FLAGS", "IcarusRun", "icarus_version", "sim_timeout", "run_testbench", "simulate"]

#: Language and warnings of every compile.
IVERILOG_FLAGS = ("-g2001", "-Wall")
#: Seconds the compile may take.
COMPILE_TIMEOUT_S = 300.0
#: Simulation time-out: a fixed allowance plus this many seconds per sample (measured: about 4 000
#: samples/s of the paper's designs on one core; 100 samples/s leaves room for a loaded machine).
SIM_BASE_S = 120.0
SIM_S_PER_SAMPLE = 0.01


@dataclass(frozen=True)
class IcarusRun:
    """One compile and simulation: the simulator's exit status and output, every warning of
    ``iverilog`` and ``vvp`` (lines with ``warning``), and the seconds each step took."""

    returncode: int
    stdout: str
    stderr: str
    warnings: tuple[str, ...]
    compile_seconds: float
    sim_seconds: float
    folder: str


def icarus_version() -> str:
    """The first line of ``iverilog -V`` of the Icarus that :func:`iverilog_command` finds now."""
    return _version(iverilog_command())


@lru_cache(maxsize=None)
def _version(cmd: tuple[str, ...]) -> str:
    # "iverilog -V" prints its version, then complains that no source was given (exit status 1)
    proc = toolrun.run([*cmd, "-V"], timeout=60)
    lines = (proc.stdout or proc.stderr).strip().splitlines()
    return lines[0].strip() if lines else "?"


def sim_timeout(n_samples: int) -> float:
    """Seconds a simulation of ``n_samples`` samples may run before its process group is ended."""
    return SIM_BASE_S + SIM_S_PER_SAMPLE * max(0, int(n_samples))


def _warnings(text: str) -> list[str]:
    return [ln.strip() for ln in text.splitlines() if "warning" in ln.lower()]


def run_testbench(folder, sources: Sequence[str], top: str, params: Mapping[str, int | str] | None = None,
                  timeout: float | None = None) -> IcarusRun:
    """Compile ``sources`` (files in ``folder``) with top module ``top`` and simulate it there.

    Parameters
    ----------
    folder : str or Path
        The working folder: holds the sources and whatever the testbench reads (the vector file).
    sources : sequence of str
        Verilog files, relative to ``folder``.
    top : str
        The top (testbench) module.
    params : mapping, optional
        Parameter overrides of the top module (``-P<top>.<name>=<value>``): ints, or strings
        (quoted for Verilog here).
    timeout : float, optional
        Seconds the simulation may run (default :func:`sim_timeout` of 10 000 samples).

    Returns
    -------
    IcarusRun
        The simulation's exit status and output; a non-zero status is data, not an exception.

    Raises
    ------
    ToolMissingError
        No ``iverilog`` or ``vvp``.
    ToolError
        The compile failed, or a step did not finish in time.
    """
    folder = Path(folder)
    top = check_identifier(top, "top")
    defs = []
    for name, value in sorted((params or {}).items()):
        check_identifier(name, "params")
        if isinstance(value, bool) or not isinstance(value, (int, str)):
            raise SpecError(f"params[{name!r}]", f"expected an int or a string, got {value!r}", "int or str")
        if isinstance(value, str) and any(c in value for c in '"\\\n\r'):
            raise SpecError(f"params[{name!r}]", "a string parameter must not hold quotes, backslashes or newlines",
                            "a plain file name")
        defs.append(f"-P{top}.{name}={value}" if isinstance(value, int) else f'-P{top}.{name}="{value}"')
    t0 = time.perf_counter()
    comp = toolrun.run_checked([*iverilog_command(), *IVERILOG_FLAGS, "-o", "sim.vvp", "-s", top, *defs,
                                *[str(s) for s in sources]], folder, "iverilog compile", timeout=COMPILE_TIMEOUT_S)
    t1 = time.perf_counter()
    limit = sim_timeout(10_000) if timeout is None else float(timeout)
    try:
        proc = toolrun.run([*vvp_command(), "-n", "sim.vvp"], cwd=folder, timeout=limit)
    except ToolMissingError as exc:
        raise ToolMissingError(f"vvp simulation: {exc}") from exc
    except subprocess.TimeoutExpired as exc:
        raise ToolTimeoutError(f"vvp simulation in {folder} did not finish within {limit:.0f} s") from exc
    t2 = time.perf_counter()
    warns = _warnings(comp.stdout + "\n" + comp.stderr) + _warnings(proc.stderr + "\n" + proc.stdout)
    return IcarusRun(proc.returncode, proc.stdout, proc.stderr, tuple(warns), t1 - t0, t2 - t1, str(folder))


def simulate(files: Mapping[str, str], top: str, workdir=None, params: Mapping[str, int | str] | None = None,
             timeout: float | None = None) -> IcarusRun:
    """Write ``files`` (name -> text: Verilog sources and data files such as the vector file) into
    a temporary ``run-`` folder of the HDL work folder, compile the ``.v`` files with top module
    ``top``, simulate, and remove the folder.

    Parameters
    ----------
    files : mapping of str to str
        Plain file names (no folders) and their text.
    top : str
        The top (testbench) module.
    workdir : str or Path, optional
        The HDL work folder (:func:`resetfx.toolchain.hdl_work.work_folder`).
    params : mapping, optional
        Parameter overrides of the top module, as for :func:`run_testbench`.
    timeout : float, optional
        Seconds the simulation may run.

    Returns
    -------
    IcarusRun
        As :func:`run_testbench` (``folder`` names the removed folder).
    """
    for name in files:
        if not isinstance(name, str) or "/" in name or "\\" in name or name in ("", ".", ".."):
            raise SpecError("files", f"{name!r} is not a plain file name", "file names without folders")
    with toolrun.temp_dir(work_folder(workdir), "run-") as tmp:
        write_sources(tmp, dict(files))
        return run_testbench(tmp, sorted(k for k in files if k.endswith(".v")), top, params, timeout)
