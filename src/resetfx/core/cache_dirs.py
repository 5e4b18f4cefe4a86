"""Where resetfx keeps its on-disk caches (compiled kernels, the firmware's word-length searches).

Owns :func:`default_dirs` (the per-user candidates of one cache: ``$XDG_CACHE_HOME/resetfx/<name>``,
else ``~/.cache/resetfx/<name>``, then a per-user folder in the temporary directory),
:func:`first_writable` (the first candidate that can be made and written) and :func:`cache_folder`
(``$RESETFX_CACHE_DIR/<name>`` when that variable is set, else the first writable default: the
caches that share the root, the design searches and the compiled templates).  A cache of its own
(the kernels, the HDL tool builds) puts its own environment variable in front of the candidates.

The caches hold programs resetfx runs (a Verilator model, a compiled kernel), so a candidate in the
shared temporary directory is used only when it is this user's and nobody else may write into it
(made with mode 0700; one another user made, or one writable by the group or others, is skipped):
another user could otherwise plant a build under a name resetfx trusts.  A folder named by an
environment variable is the user's choice and is not judged.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["default_dirs", "first_writable", "private", "cache_folder", "ROOT_ENV"]

#: Environment variable naming the folder of resetfx's shared caches (each in a sub-folder).
ROOT_ENV = "RESETFX_CACHE_DIR"


def default_dirs(name: str) -> list[Path]:
    """The per-user candidate folders of the cache ``name`` (module docstring), in order."""
    xdg = os.environ.get("XDG_CACHE_HOME")
    uid = os.getuid() if hasattr(os, "getuid") else "u"
    return [(Path(xdg) if xdg else Path.home() / ".cache") / "resetfx" / name,
            Path(tempfile.gettempdir()) / f"resetfx-{name}-{uid}"]


def _in_shared_tmp(p: Path) -> bool:
    tmp = Path(tempfile.gettempdir())
    return p.parent == tmp or tmp in p.parents


def private(p: Path) -> bool:
    """Whether the folder ``p`` is this user's and writable by nobody else (always True where the
    platform has no user ids)."""
    if not hasattr(os, "getuid"):
        return True
    try:
        st = os.stat(p)
    except OSError:
        return False
    return st.st_uid == os.getuid() and not st.st_mode & 0o022


def first_writable(candidates) -> Path | None:
    """The first of ``candidates`` that exists or can be created and is writable (and, in the shared
    temporary directory, :func:`private`); None if none is."""
    for c in candidates:
        c = Path(c)
        try:
            shared = _in_shared_tmp(c)
            c.mkdir(mode=0o700 if shared else 0o777, parents=True, exist_ok=True)
            if os.access(c, os.W_OK) and (not shared or private(c)):
                return c
        except OSError:
            continue
    return None


def cache_folder(name: str) -> Path | None:
    """The cache folder ``name``: ``$RESETFX_CACHE_DIR/<name>`` when set (only that one), else the
    first writable of :func:`default_dirs`; created if needed; None when none is writable."""
    env = os.environ.get(ROOT_ENV)
    return first_writable([Path(env) / name] if env else default_dirs(name))
