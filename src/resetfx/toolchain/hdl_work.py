"""The HDL work folder shared by Verilator (lint, builds, simulation runs) and Yosys.

Owns where it is (the ``workdir`` argument, else ``$RESETFX_HDL_CACHE``, else ``~/.cache/resetfx/hdl``
or a private ``<tmp>/resetfx-hdl-<uid>``: a cache, so builds are reused between runs), that temporary folders of runs killed with SIGKILL
are cleaned up when a run opens it, which of its files make one cache entry (:func:`entries`:
each build folder, each verified row's record; the first run of a day removes those unused for a
month, :mod:`resetfx.core.cache_evict`), and what a single-module source dict is.  Everything in it is
tool scratch space; nothing a user reads is written there.
"""
from __future__ import annotations

import os
from pathlib import Path

from resetfx.core import cache_evict
from resetfx.core.cache_dirs import default_dirs, first_writable

from resetfx.codegen.verilog_lang import check_identifier
from resetfx.core.errors import EnvironmentProblem, SpecError
from resetfx.toolchain import run as toolrun

__all__ = ["CACHE_ENV", "TMP_PREFIXES", "default_workdir", "entries", "work_folder", "module_of", "write_sources"]

#: Variable naming the shared build cache (a folder, not a tool: not a :func:`~resetfx.toolchain.tools.tool_env_var`).
CACHE_ENV = "RESETFX_HDL_CACHE"
#: Prefixes of the temporary folders made in a work folder (builds, lint runs, simulation runs).
TMP_PREFIXES = (".build-", "lint-", "run-")
#: Folder of the verified rows' records (:mod:`resetfx.verification.reuse`), one entry per file.
VERIFIED = "verified"


def default_workdir() -> Path:
    """The build cache shared by a user's runs: ``$RESETFX_HDL_CACHE``, else the first usable of
    ``$XDG_CACHE_HOME/resetfx/hdl`` (``~/.cache/resetfx/hdl``) and a private ``<tmp>/resetfx-hdl-<uid>``
    (:func:`resetfx.core.cache_dirs.first_writable`: never a folder another user can write into,
    since the cache holds programs that are run)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    found = first_writable(default_dirs("hdl"))
    # none usable: the last candidate, which work_folder then fails to make (an environment problem)
    return found if found is not None else default_dirs("hdl")[-1]


def entries(folder: Path) -> list[cache_evict.Entry]:
    """The cache entries of an HDL work folder: every build folder (last used when the folder or any
    file directly in it was last modified: its seals, which a reuse refreshes) and every record in
    ``verified/``; temporary folders (:data:`TMP_PREFIXES`) and hidden files are not entries.

    Parameters
    ----------
    folder : Path
        The work folder.

    Returns
    -------
    list of Entry
    """
    out = []
    try:
        children = sorted(Path(folder).iterdir())
    except OSError:
        return out
    for p in children:
        if p.name.startswith(".") or p.name.startswith(TMP_PREFIXES) or p.is_symlink():
            continue
        if p.name == VERIFIED and p.is_dir():
            out.extend(cache_evict.Entry(f"{VERIFIED}/{r.name}", (r,)) for r in sorted(p.iterdir())
                       if r.is_file() and not r.name.startswith("."))
        elif p.is_dir():
            try:
                inside = tuple(sorted(q for q in p.iterdir() if q.is_file()))
            except OSError:
                inside = ()
            out.append(cache_evict.Entry(p.name, (p, *inside)))
    return out


def work_folder(workdir=None) -> Path:
    """``workdir`` (default :func:`default_workdir`), absolute and created, after removing the
    temporary folders of killed runs in it (they could not clean up themselves) and, on the first
    call of a process, the entries nobody used for a month (:func:`entries`).

    Parameters
    ----------
    workdir : str or Path, optional
        The folder.

    Returns
    -------
    Path
        The resolved folder.
    """
    d = (Path(workdir) if workdir is not None else default_workdir()).resolve()
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        # the folder is the machine's (or $RESETFX_HDL_CACHE's), not the spec's: an environment problem
        env = os.environ.get(CACHE_ENV)
        where = f"{CACHE_ENV}={env}: " if env and Path(env).resolve() == d else ""
        raise EnvironmentProblem(f"{where}cannot make the HDL work folder {d}: {exc.strerror or exc}") from exc
    toolrun.clean_stale(d, TMP_PREFIXES)
    cache_evict.sweep_once(d, entries)
    return d


def module_of(sources: dict[str, str]) -> str:
    """Module name of a single-module source dict ``{"<module>.v": text}``.

    Raises
    ------
    SpecError
        Not exactly one ``.v`` file, or its name is not a Verilog identifier.
    """
    names = [k for k in sources if k.endswith(".v")]
    if len(names) != 1:
        raise SpecError("sources", f"expected exactly one .v file, got {sorted(sources)}", "{'<module>.v': text}")
    return check_identifier(names[0][:-2], "sources")


def write_sources(folder: Path, files: dict[str, str]) -> None:
    """Write ``files`` (name -> text) into a tool's scratch ``folder``."""
    for name, text in files.items():
        (folder / name).write_text(text)
