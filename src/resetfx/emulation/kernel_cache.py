"""The entries of the compiled-kernel cache, and its sweep: which files make one kernel.

Owns how the folder of :func:`resetfx.emulation.emulate.kernel_cache_dir` divides into cache entries
for :mod:`resetfx.core.cache_evict`, and the once-per-process sweep that removes those nobody used
for a month.  An entry is

* a generated numba kernel module: every file named ``resetfx_<kind>_<key>.*`` in the folder (the
  module, its ``.ok`` markers, the ``.used`` marker its import refreshes) and in ``__pycache__/``
  (numba's index and machine code, the bytecode);
* a batched C kernel's object folder, ``cbatch/<key>/`` (its seal is refreshed by every reuse).

The module's own source is never touched to mark a use: numba's cache index checks its
modification time, and a touched source would be compiled again.
"""
from __future__ import annotations

from pathlib import Path

from resetfx.core import cache_evict

__all__ = ["PREFIX", "CBATCH", "USED_SUFFIX", "entries", "sweep_once", "mark_module_used"]

#: Name prefix of every generated kernel module.
PREFIX = "resetfx_"
#: Sub-folder of the batched C kernels' objects.
CBATCH = "cbatch"
#: Suffix of the marker a module's import refreshes.
USED_SUFFIX = ".used"


def entries(folder: Path) -> list[cache_evict.Entry]:
    """The entries of the kernel cache ``folder`` (module docstring); other files are not entries.

    Parameters
    ----------
    folder : Path

    Returns
    -------
    list of Entry
    """
    from resetfx.toolchain.build_cache import SEAL
    folder = Path(folder)
    groups: dict[str, list[Path]] = {}
    for where in (folder, folder / "__pycache__"):
        try:
            files = sorted(where.iterdir())
        except OSError:
            continue
        for p in files:
            if p.name.startswith(PREFIX) and p.is_file():
                groups.setdefault(p.name.split(".", 1)[0], []).append(p)
    out = [cache_evict.Entry(stem, tuple(paths)) for stem, paths in sorted(groups.items())]
    try:
        objects = sorted(p for p in (folder / CBATCH).iterdir() if p.is_dir() and not p.name.startswith("."))
    except OSError:
        objects = []
    out.extend(cache_evict.Entry(f"{CBATCH}/{p.name}", (p, p / SEAL)) for p in objects)
    return out


def sweep_once(folder: Path) -> None:
    """Sweep ``folder`` (:func:`resetfx.core.cache_evict.sweep_once`) on this process's first use of it."""
    cache_evict.sweep_once(folder, entries)


def mark_module_used(path: Path) -> None:
    """Refresh the ``.used`` marker of the generated module at ``path`` (created if missing)."""
    marker = path.with_name(path.stem + USED_SUFFIX)
    try:
        marker.touch()
    except OSError:
        pass
