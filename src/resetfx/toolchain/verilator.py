"""Running Verilator: lint, and building a simulator once per content.

Owns the Verilator command lines: :func:`lint_verilog` (``--lint-only -Wall`` as Verilog-2001),
:func:`build` (``--cc --exe --build`` into the work folder, cached by a hash of every source, the
tool version and the flags, sealed (:mod:`resetfx.toolchain.build_cache`: a corrupt entry is
rebuilt) and published atomically so concurrent runs can share the cache), and
:func:`pch_make_flags`, the make variables that repair the wheel's precompiled-header rules.
Which Verilator runs is :func:`resetfx.toolchain.tools.verilator_command`; what a simulation's
output means is :mod:`resetfx.verification.hdl_target`'s business.
"""
from __future__ import annotations

import os
import subprocess
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from resetfx.codegen.verilog_lang import check_identifier, render_verilog
from resetfx.core.errors import ToolError, ToolMissingError
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.toolchain import build_cache
from resetfx.toolchain import run as toolrun
from resetfx.toolchain.hdl_work import module_of, work_folder, write_sources
from resetfx.toolchain.tools import verilator_command

__all__ = ["VerilatorBuild", "verilator_version", "lint_verilog", "pch_make_flags", "build"]


@dataclass(frozen=True)
class VerilatorBuild:
    """A built simulator: ``exe`` (``<folder>/obj/sim``), whether it came from the cache, and the
    seconds the build took (0 when cached)."""

    exe: Path
    cached: bool
    seconds: float

    @property
    def folder(self) -> Path:
        """The build's cache folder (holds the sources and ``obj/``)."""
        return self.exe.parent.parent


def verilator_version() -> str:
    """``verilator --version`` of the Verilator :func:`verilator_command` finds now."""
    return _version(verilator_command())


@lru_cache(maxsize=None)
def _version(cmd: tuple[str, ...]) -> str:
    # keyed by the command: a changed RESETFX_VERILATOR is asked again, the same one only once
    return toolrun.run_checked([*cmd, "--version"], Path.cwd(), "verilator --version").stdout.strip()


def lint_verilog(design: ControllerIR | dict[str, str], workdir=None, module: str | None = None,
                 top: str | None = None) -> list[str]:
    """``verilator --lint-only -Wall --default-language 1364-2001`` on a controller module.

    Parameters
    ----------
    design : ControllerIR or dict of str to str
        An IR (rendered here, module name ``module``) or rendered sources ``{"<module>.v": text}``.
    workdir : str or Path, optional
        The HDL work folder (:func:`resetfx.toolchain.hdl_work.work_folder`).
    module : str, optional
        Module name when ``design`` is an IR (default: the IR's name).
    top : str, optional
        The top module when ``design`` holds several modules (a bundle and its members); by
        default ``design`` must be one module.

    Returns
    -------
    list of str
        The ``%Warning`` / ``%Error`` lines; empty means lint clean.

    Raises
    ------
    ToolMissingError
        No Verilator.
    ToolError
        Verilator failed without printing a message.
    """
    sources = render_verilog(design, module) if isinstance(design, ControllerIR) else dict(design)
    top = module_of(sources) if top is None else check_identifier(top, "top")
    with toolrun.temp_dir(work_folder(workdir), "lint-") as tmp:
        write_sources(tmp, sources)
        # Verilog-2001 as the language: SystemVerilog constructs would be errors here
        proc = toolrun.run_checked([*verilator_command(), "--lint-only", "-Wall", "--default-language", "1364-2001",
                                    "--top-module", top, *sorted(sources)],
                                   tmp, "verilator --lint-only", ok_codes=(0, 1))
    messages = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.startswith(("%Warning", "%Error"))]
    if proc.returncode != 0 and not messages:
        raise ToolError(f"verilator --lint-only failed without a message:\n{proc.stderr[-2000:]}")
    return messages


def pch_make_flags() -> tuple[str, ...]:
    """Make variables for Verilator's precompiled-header rules.

    The verilator PyPI wheel ships a ``verilated.mk`` with an empty ``CFG_CXXFLAGS_PCH_I``, so
    once a model is big enough for Verilator to split it into several files (parallel builds),
    the PCH file name is handed to the compiler as an input file and the build fails ("linker
    input file not found: V..__pch.h.fast").  Passing the compiler's own spelling fixes that and
    is harmless for a correctly configured Verilator.

    Returns
    -------
    tuple of str
        ``("-MAKEFLAGS", "...")`` for gcc or clang; empty when the compiler cannot be asked.
    """
    # $CXX, not a RESETFX_ variable: it is the compiler Verilator's make itself runs
    return _pch_flags(os.environ.get("CXX", "c++"))


@lru_cache(maxsize=None)
def _pch_flags(cxx: str) -> tuple[str, ...]:
    try:
        ver = toolrun.run([cxx, "--version"], timeout=60).stdout
    except (OSError, ToolMissingError, subprocess.TimeoutExpired):
        return ()
    if "clang" in ver.lower():
        return ("-MAKEFLAGS", "CFG_CXXFLAGS_PCH_I=-include-pch CFG_GCH_IF_CLANG=.gch")
    return ("-MAKEFLAGS", "CFG_CXXFLAGS_PCH_I=-include")


def build(workdir: Path, label: str, files: dict[str, str], top: str, jobs: int) -> VerilatorBuild:
    """Build the Verilator simulator of ``files`` once per content.

    Parameters
    ----------
    workdir : Path
        The HDL work folder (already opened with :func:`~resetfx.toolchain.hdl_work.work_folder`).
    label : str
        Start of the cache folder's name (the IR digest(s)); a hash of every source, the tool
        version and the flags follows it.
    files : dict of str to str
        Every ``.v`` and ``.cpp`` source (name -> text).
    top : str
        The top module.
    jobs : int
        Parallel compile jobs.

    Returns
    -------
    VerilatorBuild
        The simulator, from the cache when an identical build exists.

    Raises
    ------
    ToolMissingError, ToolError
        No Verilator, or the build failed.
    """
    # Lint is lint_verilog's job; the build only has to simulate what it is given (a hand-edited
    # or deliberately broken module must give a mismatch report, not a build failure).
    flags = ["--cc", "--exe", "--build", "-Wno-fatal", "--top-module", top, "-Mdir", "obj", "-o", "sim",
             *pch_make_flags()]
    build_key = build_cache.key([verilator_version(), *flags] + [f"{k}\0{files[k]}" for k in sorted(files)])
    final = workdir / f"{label}_{build_key[:12]}"
    exe = final / "obj" / "sim"
    if build_cache.is_sealed(final, build_key):
        return VerilatorBuild(exe, True, 0.0)
    if final.exists():
        # an entry without a good seal (killed, truncated, from a resetfx that did not seal): moved
        # aside as a temporary folder, so that it is removed now or by the next run, never reused
        build_cache.discard(final)
    t0 = time.perf_counter()
    # marked temporary folder: removed on any exit here, and by the next run if this one is killed
    with toolrun.temp_dir(workdir, f".build-{label}-", family=".build-") as tmp:
        write_sources(tmp, files)
        srcs = sorted(k for k in files if k.endswith(".v")) + sorted(k for k in files if k.endswith(".cpp"))
        toolrun.run_checked([*verilator_command(), *flags, "-j", str(jobs), *srcs], tmp, "Verilator build")
        build_cache.seal(tmp, build_key, ["obj/sim"])
        try:
            os.replace(tmp, final)      # atomic publish; a concurrent identical build may win
        except OSError:
            if not build_cache.is_sealed(final, build_key):
                raise
        else:
            (final / toolrun.TMP_MARKER).unlink(missing_ok=True)   # a cache entry now, not temporary
    return VerilatorBuild(exe, False, time.perf_counter() - t0)
