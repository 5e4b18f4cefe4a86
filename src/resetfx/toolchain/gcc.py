"""Compiling C with gcc (or a gcc-compatible compiler): the flags of the project's C contract.

Owns :func:`compile_c` and the flag sets every caller uses: :data:`WARNING_FLAGS` (what every
generated file must compile cleanly with, ``-Werror``), :data:`OPT_FLAGS` (the optimised build of
the long comparisons) and :data:`SANITIZE_FLAGS` (UBSan and ASan, ``-fno-sanitize-recover=all``: the
first undefined operation aborts the run).  Which compiler runs is :func:`resetfx.toolchain.tools.cc_command`.
What is compiled, and what its output means, is the caller's business.
"""
from __future__ import annotations

import subprocess
from functools import lru_cache
from pathlib import Path
from typing import Sequence

from resetfx.core.errors import ToolError, ToolTimeoutError
from resetfx.toolchain import run as toolrun
from resetfx.toolchain.tools import cc_command

__all__ = ["WARNING_FLAGS", "OPT_FLAGS", "SANITIZE_FLAGS", "COMPILE_TIMEOUT_S", "compile_c", "compiler_version"]

#: Flags the generated C must compile cleanly with (the project's C contract).
WARNING_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror")
#: Optimised build used for the long comparisons.
OPT_FLAGS = ("-O2",)
#: Sanitizer build: undefined behaviour and memory errors abort the run.
SANITIZE_FLAGS = ("-O1", "-g", "-fno-omit-frame-pointer", "-fsanitize=undefined,address",
                  "-fno-sanitize-recover=all")
#: Seconds one compilation may take (the largest generated controller takes well under one).
COMPILE_TIMEOUT_S = 300


def compiler_version(cc: str | None = None) -> str:
    """``<compiler> --version`` of the compiler :func:`~resetfx.toolchain.tools.cc_command` finds
    (part of the key of a cached build: another compiler is another build).

    Parameters
    ----------
    cc : str, optional
        The compiler, as for :func:`compile_c`.

    Returns
    -------
    str
        Its whole ``--version`` text (empty when it prints none).
    """
    return _version(cc_command(cc))


@lru_cache(maxsize=None)
def _version(cmd: tuple[str, ...]) -> str:
    try:
        proc = toolrun.run([*cmd, "--version"], timeout=60)
    except subprocess.TimeoutExpired as exc:
        raise ToolTimeoutError(f"{cmd[0]} --version did not answer within {exc.timeout} s") from exc
    return (proc.stdout or proc.stderr).strip()


def compile_c(sources: Sequence[Path], exe: Path, flags: Sequence[str], cc: str | None = None,
              workdir: Path | None = None) -> Path:
    """Compile ``sources`` into ``exe``.

    Parameters
    ----------
    sources : sequence of Path
        C files (absolute, or relative to ``workdir``).
    exe : Path
        The output (an executable, or an object file with ``-c`` in ``flags``).
    flags : sequence of str
        Compiler flags, e.g. ``(*WARNING_FLAGS, *OPT_FLAGS)``.
    cc : str, optional
        The compiler (default: :func:`~resetfx.toolchain.tools.cc_command`'s search).
    workdir : Path, optional
        Working folder of the compiler.

    Returns
    -------
    Path
        ``exe``.

    Raises
    ------
    ToolMissingError
        No compiler.
    ToolError
        The compilation failed or timed out (the message holds the compiler's stderr), or the
        compiler printed anything at all: with ``-Werror`` a warning is an error, and notes left on
        stderr are still worth failing for.
    """
    cmd = [*cc_command(cc), *flags, *[str(s) for s in sources], "-o", str(exe)]
    try:
        proc = toolrun.run(cmd, cwd=workdir, timeout=COMPILE_TIMEOUT_S)   # own process group, ended on signals
    except subprocess.TimeoutExpired as exc:
        raise ToolTimeoutError(f"C compilation timed out after {exc.timeout} s: {' '.join(cmd)}") from exc
    if proc.returncode != 0:
        raise ToolError(f"C compilation failed (exit {proc.returncode}): {' '.join(cmd)}\n{proc.stderr.strip()}")
    if proc.stderr.strip():
        raise ToolError(f"C compiler printed diagnostics: {' '.join(cmd)}\n{proc.stderr.strip()}")
    return exe
