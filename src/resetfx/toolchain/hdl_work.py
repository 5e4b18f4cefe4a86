"""The HDL work folder shared by Verilator (lint, builds, simulation runs) and Yosys.

Owns where it is (the ``workdir`` argument, else ``$RESETFX_HDL_CACHE``, else ``<tmp>/resetfx-hdl``:
a cache, so builds are reused between runs), that temporary folders of runs killed with SIGKILL
are cleaned up when a run opens it, and what a single-module source dict is.  Everything in it is
tool scratch space; nothing a user reads is written there.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from resetfx.codegen.verilog_lang import check_identifier
from resetfx.core.errors import SpecError
from resetfx.toolchain import run as toolrun

__all__ = ["CACHE_ENV", "TMP_PREFIXES", "default_workdir", "work_folder", "module_of", "write_sources"]

#: Variable naming the shared build cache (a folder, not a tool: not a :func:`~resetfx.toolchain.tools.tool_env_var`).
CACHE_ENV = "RESETFX_HDL_CACHE"
#: Prefixes of the temporary folders made in a work folder (builds, lint runs, simulation runs).
TMP_PREFIXES = (".build-", "lint-", "run-")


def default_workdir() -> Path:
    """The build cache shared by runs: ``$RESETFX_HDL_CACHE`` or ``<tmp>/resetfx-hdl``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else Path(tempfile.gettempdir()) / "resetfx-hdl"


def work_folder(workdir=None) -> Path:
    """``workdir`` (default :func:`default_workdir`), absolute and created, after removing the
    temporary folders of killed runs in it (they could not clean up themselves).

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
    d.mkdir(parents=True, exist_ok=True)
    toolrun.clean_stale(d, TMP_PREFIXES)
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
