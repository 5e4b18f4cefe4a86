"""Running GHDL: analysis with warnings as errors, a work library once per content, simulation runs.

Owns the GHDL command lines.  Which GHDL runs is :func:`resetfx.toolchain.tools.ghdl_command`
(``RESETFX_GHDL``, then ``ghdl-llvm``, ``ghdl-gcc``, ``ghdl`` on PATH); what a testbench's output
means is :mod:`resetfx.verification.vhdl_target`'s business.  The same three steps serve every
code generator: with llvm or gcc, ``-e`` links an executable per top in the library folder and
``-r`` runs it; with mcode, ``-e`` checks the design and ``-r`` compiles it in memory each time.
On the paper's designs llvm simulates 2.5 to 3 times as many samples per second as mcode (both
spend most of their time in numeric_std's bit-serial products); :func:`ghdl_backend` says which
one runs.

* :func:`lint_vhdl`: ``ghdl -a`` with every warning GHDL 2.0 has (:data:`WARNINGS`) and ``-Werror``
  (its ``--warn-error``), no ``-frelaxed``, under ``--std=08`` or ``--std=93``; returns the messages.
* :func:`analyse`: the same analysis of every source into a work library folder of the HDL work
  folder (:mod:`resetfx.toolchain.hdl_work`), then ``ghdl -e`` of each top, cached by a hash of the
  sources, the GHDL version text (its code generator included) and the flags, and sealed
  (:mod:`resetfx.toolchain.build_cache`; built under a lock in its final folder: GHDL's library
  index holds absolute paths), so a second run of the same files only simulates.
* :func:`simulate`: ``ghdl -r`` of a top with generics, in its own process group with a time-out
  (:mod:`resetfx.toolchain.run`).  ``--ieee-asserts=disable-at-0`` silences numeric_std's metavalue
  warnings of the first delta cycles (registers are 'U' until the first reset edge), nothing later.
"""
from __future__ import annotations

import fcntl
import re
import subprocess
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Sequence

from resetfx.core.errors import SpecError, ToolError
from resetfx.toolchain import build_cache
from resetfx.toolchain import run as toolrun
from resetfx.toolchain.hdl_work import work_folder
from resetfx.toolchain.tools import ghdl_command

__all__ = ["WARNINGS", "STANDARDS", "GhdlLibrary", "ghdl_version", "ghdl_version_text", "ghdl_backend", "analyse_flags", "lint_vhdl",
           "analyse", "simulate"]

#: Every warning class GHDL 2.0 accepts as ``-W<name>`` (``ghdl --options-help`` lists only some),
#: all turned into errors by ``-Werror``.
WARNINGS = ("binding", "reserved", "library", "vital-generic", "delayed-checks", "body", "specs", "unused",
            "nested-comment", "directive", "parenthesis", "pure", "analyze-assert", "attribute", "useless",
            "runtime-error", "shared", "hide", "port", "port-bounds", "others", "static", "default-binding",
            "universal")
#: The language revisions resetfx analyses with: VHDL-2008 (the testbench; the entity too) and
#: VHDL-93 (the entity alone: the subset NI's older tool flows take).
STANDARDS = ("08", "93")
#: A GHDL message: ``file:line:col:warning: ...``, ``file:line:col: <error>`` or a ``ghdl...: error`` line.
_MESSAGE = re.compile(r"^(?:\S+:\d+:\d+:|[^ :]*ghdl[^ :]*:\s*(?:error|warning))", re.I)


@dataclass(frozen=True)
class GhdlLibrary:
    """An analysed (and elaborated) work library: its folder, the standard, the tops elaborated,
    whether it came from the cache, and the seconds analysis took (0 when cached)."""

    folder: Path
    std: str
    tops: tuple[str, ...]
    cached: bool
    seconds: float


def ghdl_version() -> str:
    """The first line of ``ghdl --version`` of the GHDL :func:`ghdl_command` finds now, with its
    code generator (``GHDL 2.0.0 (...) [Dunoon edition], llvm code generator``): Debian's mcode and
    llvm builds print the same first line."""
    text = _version_text(ghdl_command())
    lines = text.splitlines() or ["ghdl (unknown version)"]
    gen = next((ln.strip() for ln in lines[1:] if "code generator" in ln), "")
    return f"{lines[0].strip()}, {gen}" if gen else lines[0].strip()


def ghdl_backend() -> str:
    """The code generator of the GHDL :func:`ghdl_command` finds now: ``"llvm"``, ``"gcc"``,
    ``"mcode"``, or ``"unknown"`` when ``--version`` does not say.

    Returns
    -------
    str
        ``llvm`` and ``gcc`` compile the design to machine code at elaboration (an executable per
        top); ``mcode`` compiles it in memory at every run.
    """
    # "llvm code generator", "mcode code generator", "GCC back-end code generator"
    m = re.search(r"\b(llvm|gcc|mcode)\b[^\n]*code generator", _version_text(ghdl_command()), re.I)
    return m.group(1).lower() if m else "unknown"


def ghdl_version_text() -> str:
    """The whole ``ghdl --version`` text of the GHDL :func:`ghdl_command` finds now (it names the
    code generator; part of the tool's identity, :mod:`resetfx.toolchain.identity`).

    Returns
    -------
    str
    """
    return _version_text(ghdl_command())


@lru_cache(maxsize=None)
def _version_text(cmd: tuple[str, ...]) -> str:
    # keyed by the command: a changed RESETFX_GHDL is asked again, the same one only once
    return toolrun.run_checked([*cmd, "--version"], Path.cwd(), "ghdl --version").stdout.strip()


def analyse_flags(std: str = "08") -> tuple[str, ...]:
    """The analysis flags: the standard, every warning of :data:`WARNINGS`, ``-Werror``.

    Parameters
    ----------
    std : str
        ``"08"`` or ``"93"``.

    Returns
    -------
    tuple of str
        Flags for ``ghdl -a`` (and ``-e``/``-r``, which must name the same standard).
    """
    if std not in STANDARDS:
        raise SpecError("std", f"unknown VHDL standard {std!r}", ", ".join(STANDARDS))
    return (f"--std={std}", *(f"-W{w}" for w in WARNINGS), "-Werror")


_DECLARES = re.compile(r"^entity\s+(\w+)\s+is\b", re.I | re.M)
_USES = re.compile(r"\bentity\s+work\.(\w+)", re.I)


def _order(files: dict[str, str]) -> list[str]:
    """The ``.vhd`` files in analysis order: a file after every file declaring an entity it
    instantiates (``entity work.<name>``: members before a bundle wrapper, designs before their
    testbenches), otherwise by name, testbenches last."""
    names = sorted((k for k in files if k.endswith(".vhd")), key=lambda k: (k.endswith("_tb.vhd"), k))
    where = {e.lower(): k for k in names for e in _DECLARES.findall(files[k])}
    done: list[str] = []
    seen: set[str] = set()

    def visit(k: str, path: tuple[str, ...]) -> None:
        if k in seen or k in path:      # a cycle is GHDL's error to report, not a reason to loop
            return
        for used in _USES.findall(files[k]):
            dep = where.get(used.lower())
            if dep is not None and dep != k:
                visit(dep, path + (k,))
        seen.add(k)
        done.append(k)

    for k in names:
        visit(k, ())
    return done


def lint_vhdl(sources: dict[str, str], workdir=None, std: str = "08") -> list[str]:
    """Analyse ``sources`` with every warning as an error; return GHDL's messages.

    Parameters
    ----------
    sources : dict of str to str
        ``{"<name>.vhd": text}`` (analysed in name order, testbenches last).
    workdir : str or Path, optional
        The HDL work folder (:func:`resetfx.toolchain.hdl_work.work_folder`).
    std : str
        ``"08"`` or ``"93"``.

    Returns
    -------
    list of str
        The warning and error lines; empty means clean.

    Raises
    ------
    ToolMissingError
        No GHDL.
    ToolError
        GHDL failed without printing a message.
    """
    flags = analyse_flags(std)
    with toolrun.temp_dir(work_folder(workdir), "lint-") as tmp:
        _write(tmp, sources)
        proc = toolrun.run_checked([*ghdl_command(), "-a", *flags, f"--workdir={tmp}", *_order(sources)], tmp,
                                   "ghdl -a", ok_codes=range(256))
    messages = [ln for ln in (proc.stdout + proc.stderr).splitlines() if _MESSAGE.match(ln)]
    if proc.returncode != 0 and not messages:
        raise ToolError(f"ghdl -a failed without a message:\n{(proc.stdout + proc.stderr)[-2000:]}")
    return messages


def _write(folder: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        (folder / name).write_text(text)


def analyse(workdir: Path, label: str, files: dict[str, str], tops: Sequence[str], std: str = "08") -> GhdlLibrary:
    """Analyse ``files`` into a work library and elaborate ``tops``, once per content.

    Parameters
    ----------
    workdir : Path
        The HDL work folder (already opened with :func:`~resetfx.toolchain.hdl_work.work_folder`).
    label : str
        Start of the library folder's name (IR digests); a hash of the sources, the GHDL version and
        the flags follows.
    files : dict of str to str
        Every ``.vhd`` source (name -> text).
    tops : sequence of str
        The entities to elaborate (the testbenches).
    std : str
        ``"08"`` or ``"93"``.

    Returns
    -------
    GhdlLibrary
        The library, from the cache when an identical one exists.

    Raises
    ------
    ToolMissingError, ToolError
        No GHDL, or analysis or elaboration failed (a warning is a failure: ``-Werror``).
    """
    flags = analyse_flags(std)
    cmd = ghdl_command()
    # the whole --version text: it names the code generator, and an mcode library (sources and an
    # index) is no use to llvm (object files and executables), nor the other way round
    build_key = build_cache.key([_version_text(cmd), *flags, *tops] + [f"{k}\0{files[k]}" for k in sorted(files)])
    final = workdir / f"ghdl-{label}_{build_key[:12]}"
    if build_cache.is_sealed(final, build_key):
        return GhdlLibrary(final, std, tuple(tops), True, 0.0)
    # GHDL's library index records the absolute folder of every analysed file (mcode reads the
    # sources again when it elaborates), so the library cannot be built elsewhere and moved into
    # place: it is built in its final folder under an exclusive lock, and the seal written last
    # (build_cache) says it is complete and intact (a run killed half-way leaves none, a damaged
    # file fails its hash: the next run rebuilds).
    final.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with open(final / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if build_cache.is_sealed(final, build_key):     # a concurrent identical analysis finished first
            return GhdlLibrary(final, std, tuple(tops), True, 0.0)
        for old in final.iterdir():
            if old.name != ".lock":
                old.unlink()
        _write(final, files)
        toolrun.run_checked([*cmd, "-a", *flags, "--workdir=.", *_order(files)], final, "GHDL analysis")
        for top in tops:
            # llvm and gcc link an executable named after the top here; mcode only checks the design
            toolrun.run_checked([*cmd, "-e", *flags, "--workdir=.", top], final, f"GHDL elaboration of {top}")
        build_cache.seal(final, build_key, sorted(p.name for p in final.iterdir()
                                                  if p.is_file() and p.name not in (".lock", build_cache.SEAL)))
    return GhdlLibrary(final, std, tuple(tops), False, time.perf_counter() - t0)


def simulate(lib: GhdlLibrary, top: str, generics: dict[str, object] | None = None,
             timeout: float = 3600.0) -> subprocess.CompletedProcess:
    """``ghdl -r`` of ``top`` in ``lib`` with ``generics`` (``-g<name>=<value>``).

    Parameters
    ----------
    lib : GhdlLibrary
        From :func:`analyse`.
    top : str
        One of ``lib.tops``.
    generics : dict, optional
        Generic name -> value (strings are passed as they are: no quoting needed in an argument).
    timeout : float
        Seconds before the simulation's process group is ended (a :class:`ToolError`).

    Returns
    -------
    subprocess.CompletedProcess
        With the simulation's stdout and stderr; any exit status (the testbench's verdict is in
        its output, read by the caller).

    Raises
    ------
    ToolMissingError, ToolError
        No GHDL, or the simulation did not finish in time.
    """
    if top not in lib.tops:
        raise SpecError("top", f"{top!r} was not elaborated in {lib.folder}", ", ".join(lib.tops))
    gen = [f"-g{k}={v}" for k, v in (generics or {}).items()]
    flags = analyse_flags(lib.std)
    # the exit status is the testbench's (finish(1) on a mismatch): every status is accepted here
    return toolrun.run_checked([*ghdl_command(), "-r", *flags, "--workdir=.", top, *gen,
                                "--ieee-asserts=disable-at-0"], lib.folder, f"GHDL simulation of {top}",
                               timeout=timeout, ok_codes=range(256))
