"""``resetfx --version``: the resetfx version and the versions of the libraries and tools it would use.

Owns the text ``--version`` prints: resetfx, Python, numpy, scipy, numba, and each external tool of
:data:`resetfx.toolchain.tools.TOOLS` as :func:`resetfx.toolchain.tools.require_tool` finds it (the
first line of its own version output), or "not found".  A tool that does not answer within
:data:`TOOL_TIMEOUT_S` seconds is reported as such; nothing here fails.
"""
from __future__ import annotations

import platform
import subprocess

from resetfx.core.errors import ToolMissingError
from resetfx.core.version import VERSION as __version__
from resetfx.toolchain.tools import TOOLS, require_tool

__all__ = ["version_text", "versions", "TOOL_TIMEOUT_S"]

#: Seconds a tool may take to print its version.
TOOL_TIMEOUT_S = 20.0
_VERSION_ARGS = {"cc": ("--version",), "verilator": ("--version",), "yosys": ("-V",), "iverilog": ("-V",), "vvp": ("-V",), "ghdl": ("--version",)}


def _library(name: str) -> str:
    try:
        mod = __import__(name)
    except ImportError:
        return "not installed"
    return str(getattr(mod, "__version__", "?"))


def _tool(name: str) -> str:
    try:
        cmd = require_tool(name)
    except ToolMissingError:
        return "not found"
    try:
        r = subprocess.run([*cmd, *_VERSION_ARGS.get(name, ("--version",))], capture_output=True, text=True,
                           timeout=TOOL_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"{cmd[0]} (no version: {type(exc).__name__})"
    lines = (r.stdout or r.stderr).strip().splitlines()
    return f"{lines[0].strip() if lines else '?'} ({cmd[0]})"


def versions() -> dict[str, str]:
    """resetfx, Python, the libraries and every tool as found, name -> version line (what a build
    records in its manifest and report: the tools that verified the firmware).

    Returns
    -------
    dict of str to str
    """
    rows = {"resetfx": __version__, "python": platform.python_version()}
    rows.update((lib, _library(lib)) for lib in ("numpy", "scipy", "numba"))
    rows.update((TOOLS[name].title, _tool(name)) for name in TOOLS)
    return rows


def version_text() -> str:
    """Every line ``resetfx --version`` prints.

    Returns
    -------
    str
        ``resetfx X``, then one ``name: version`` line per library and tool, and the back-end of
        the batched closed-loop kernel (:func:`resetfx.emulation.batch_backend.describe`).
    """
    rows = [(k, v) for k, v in versions().items() if k != "resetfx"]
    # which spelling of the batched closed-loop kernel runs here (not in versions(): a build's
    # manifest records the tools that verified the firmware, and this is no such tool); imported
    # here, as the text is asked for: the emulation package loads numba
    from resetfx.emulation.batch_backend import describe
    rows.append(("batched kernel", describe()))
    w = max(len(k) for k, _ in rows)
    return "\n".join([f"resetfx {__version__}"] + [f"  {k:<{w}}  {v}" for k, v in rows])
