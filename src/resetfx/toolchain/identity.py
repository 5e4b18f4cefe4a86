"""The identity of each verification tool: the resolved program, its whole version text and its flags.

Owns what names "the same tool" for a result that is kept between runs (the reuse of a verified
row, :mod:`resetfx.verification.reuse`): the command :mod:`resetfx.toolchain.tools` finds now
(``RESETFX_<TOOL>``, venv, PATH), each program of it resolved to a real path (a symlink switched to
another compiler is another tool), the full ``--version`` text the tool prints (GHDL's names its code
generator), the flags the toolchain modules pass it, and the environment variables the programs
themselves read (:data:`TOOL_ENVIRONMENT`: ``CXXFLAGS`` or ``MAKEFLAGS`` change what Verilator's make
builds, ``CPATH`` what gcc includes, ``LD_PRELOAD`` what every program runs with).  A target that
runs several programs (Verilator and the C++ compiler its make runs; ``iverilog`` and ``vvp``) names
all of them.

Every function returns a tuple of strings in a fixed order, for a digest; asking costs one
``--version`` run per program and process (the toolchain modules cache those per command).
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

from resetfx.toolchain import tools

__all__ = ["TOOL_ENVIRONMENT", "environment", "resolved", "c_identity", "verilator_identity", "icarus_identity", "ghdl_identity", "IDENTITIES"]


#: Environment variables each kind of tool (or a program it starts) reads, beyond its command line:
#: the dynamic loader's (every program), gcc's search paths, and the variables Verilator's make and
#: ``verilated.mk`` take flags from.  Their values are part of the tool's identity.
_LOADER = ("LD_LIBRARY_PATH", "LD_PRELOAD")
_GCC = ("COMPILER_PATH", "CPATH", "C_INCLUDE_PATH", "CPLUS_INCLUDE_PATH", "GCC_EXEC_PREFIX", "LIBRARY_PATH")
TOOL_ENVIRONMENT = {
    "c": _LOADER + _GCC,
    "verilator": _LOADER + _GCC + ("CPPFLAGS", "CXXFLAGS", "LDFLAGS", "LDLIBS", "MAKEFLAGS", "MFLAGS", "OPT",
                                   "OPT_FAST", "OPT_GLOBAL", "OPT_SLOW", "VERILATOR_ROOT"),
    "icarus": _LOADER,
    "ghdl": _LOADER + _GCC + ("GHDL_PREFIX",),
}


def environment(kind: str) -> tuple[str, ...]:
    """The variables of :data:`TOOL_ENVIRONMENT` ``[kind]`` that are set, as ``NAME=value``.

    Parameters
    ----------
    kind : str
        ``"c"``, ``"verilator"``, ``"icarus"`` or ``"ghdl"``.

    Returns
    -------
    tuple of str
        ``("env", "NAME=value", ...)`` in the table's order (an empty value counts as set: make
        treats ``CXXFLAGS=`` differently from no ``CXXFLAGS``).
    """
    return ("env", *(f"{name}={os.environ[name]}" for name in TOOL_ENVIRONMENT[kind] if name in os.environ))


def resolved(cmd: tuple[str, ...]) -> tuple[str, ...]:
    """``cmd`` with its program (and any argument that names an existing file) as a real path.

    Parameters
    ----------
    cmd : tuple of str
        A command as :mod:`resetfx.toolchain.tools` returns it.

    Returns
    -------
    tuple of str
        The command, paths resolved (symlinks followed); a program that cannot be found is kept as
        given (the tool's run will then fail on its own).
    """
    out = []
    for i, part in enumerate(cmd):
        found = shutil.which(part) if i == 0 else (part if os.path.isfile(part) else None)
        out.append(str(Path(found).resolve()) if found else part)
    return tuple(out)


def c_identity(sanitize: bool) -> tuple[str, ...]:
    """The C compiler of the C rows: resolved command, ``--version`` text, the build's flags.

    Parameters
    ----------
    sanitize : bool
        The UBSan+ASan build's flags instead of ``-O2``'s.

    Returns
    -------
    tuple of str
    """
    from resetfx.toolchain.gcc import OPT_FLAGS, SANITIZE_FLAGS, WARNING_FLAGS, compiler_version
    cmd = tools.cc_command()
    return ("cc", *resolved(cmd), compiler_version(), *WARNING_FLAGS, *(SANITIZE_FLAGS if sanitize else OPT_FLAGS),
            *environment("c"))


def verilator_identity() -> tuple[str, ...]:
    """Verilator and the C++ compiler its make runs (``$CXX``, default ``c++``).

    Returns
    -------
    tuple of str
    """
    from resetfx.toolchain.gcc import compiler_version
    from resetfx.toolchain.verilator import pch_make_flags, verilator_version
    cxx = os.environ.get("CXX", "c++")
    return ("verilator", *resolved(tools.verilator_command()), verilator_version(), *pch_make_flags(),
            "cxx", *resolved((cxx,)), compiler_version(cxx), *environment("verilator"))


def icarus_identity() -> tuple[str, ...]:
    """Icarus Verilog: ``iverilog`` (its ``-V`` line and flags) and ``vvp``.

    Returns
    -------
    tuple of str
    """
    from resetfx.toolchain.icarus import IVERILOG_FLAGS, icarus_version
    return ("iverilog", *resolved(tools.iverilog_command()), icarus_version(), *IVERILOG_FLAGS,
            "vvp", *resolved(tools.vvp_command()), *environment("icarus"))


def ghdl_identity() -> tuple[str, ...]:
    """GHDL: resolved command, its whole ``--version`` text (the code generator), the analysis flags.

    Returns
    -------
    tuple of str
    """
    from resetfx.toolchain.ghdl import analyse_flags, ghdl_version_text
    cmd = tools.ghdl_command()
    return ("ghdl", *resolved(cmd), ghdl_version_text(), *analyse_flags(), *environment("ghdl"))


#: Target kind -> its identity function (the kinds :mod:`resetfx.verification.plan` runs).
IDENTITIES = {"c": lambda: c_identity(False), "c-sanitize": lambda: c_identity(True),
              "verilator": verilator_identity, "icarus": icarus_identity, "ghdl": ghdl_identity}
