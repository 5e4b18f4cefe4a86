"""Eviction of cache entries nobody used for a long time: what keeps resetfx's caches from growing forever.

Owns the rule every on-disk cache of resetfx follows (the HDL tool builds and verified rows, the
compiled kernels, the firmware's word-length searches): an *entry* (one build folder, one kernel's
files, one record) whose last use is older than :func:`max_age_days` days is removed, and nothing
else.  Each cache says what its entries are (:class:`Entry`: a name and the paths that make it up)
and marks an entry used when it reuses it (:func:`mark_used`: the modification time of a file or
folder resetfx owns, never a file another program checks the time of, such as a numba kernel's
source).  An entry's last use is the newest modification time among its paths.

A folder is swept at most once a day (:data:`SWEEP_INTERVAL_S`, a stamp file in the folder, which
the sweeping process touches first, so two runs starting together do not both sweep).  Entries are
removed one by one; a folder is renamed out of the way before it is deleted (a concurrent run that
has it open keeps a consistent view).  Removing a cache entry is never wrong, only slower: the next
run that needs it builds it again.

``RESETFX_CACHE_MAX_AGE_DAYS`` (:data:`MAX_AGE_ENV`) sets the age, default 30 days; ``0`` keeps
everything.  The CLI checks it at start (:func:`max_age_days` raises a :class:`SpecError` naming the
variable); deep inside a run a bad value only means no eviction, since keeping an entry is safe.
"""
from __future__ import annotations

import math
import os
import shutil
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

from resetfx.core.errors import SpecError

__all__ = ["MAX_AGE_ENV", "DEFAULT_MAX_AGE_DAYS", "MAX_AGE_LIMIT_DAYS", "SWEEP_INTERVAL_S", "STAMP",
           "Entry", "SweepResult", "max_age_days", "mark_used", "last_use", "sweep", "sweep_once"]

#: Environment variable: days after its last use an entry is removed (``0``: never).
MAX_AGE_ENV = "RESETFX_CACHE_MAX_AGE_DAYS"
#: The default age, days.
DEFAULT_MAX_AGE_DAYS = 30.0
#: The largest age accepted, days (100 years: "never" is spelled ``0``).
MAX_AGE_LIMIT_DAYS = 36500.0
#: A folder is swept at most this often, seconds.
SWEEP_INTERVAL_S = 86400.0
#: File in a swept folder whose modification time says when it was last swept.
STAMP = ".resetfx-last-sweep"

_SWEPT: set[Path] = set()              # the folders this process has swept (sweep_once)
_SWEPT_LOCK = threading.Lock()


@dataclass(frozen=True)
class Entry:
    """One cache entry: a name (for the result) and the paths removed together (files or folders)."""

    name: str
    paths: tuple[Path, ...]


@dataclass(frozen=True)
class SweepResult:
    """What one :func:`sweep` did: whether it ran, the entries it removed and how many it kept."""

    swept: bool
    removed: tuple[str, ...] = ()
    kept: int = 0


def max_age_days() -> float:
    """The age from :data:`MAX_AGE_ENV` (default :data:`DEFAULT_MAX_AGE_DAYS`).

    Returns
    -------
    float
        Days; 0 means entries are never removed.

    Raises
    ------
    SpecError
        The variable is not a number in [0, :data:`MAX_AGE_LIMIT_DAYS`].
    """
    raw = os.environ.get(MAX_AGE_ENV, "").strip()
    if not raw:
        return DEFAULT_MAX_AGE_DAYS
    try:
        days = float(raw)
    except ValueError:
        days = math.nan
    if not (0.0 <= days <= MAX_AGE_LIMIT_DAYS):
        raise SpecError(MAX_AGE_ENV, f"{raw!r} is not an age in days",
                        f"a number from 0 (keep every entry) to {MAX_AGE_LIMIT_DAYS:g}")
    return days


def mark_used(path: Path) -> None:
    """Note that the entry ``path`` belongs to was used now (its modification time; a read-only
    cache simply keeps the old time)."""
    try:
        os.utime(path)
    except OSError:
        pass


def last_use(entry: Entry) -> float | None:
    """The newest modification time among the entry's paths (seconds since the epoch), None when
    none of them exists any more."""
    times = []
    for p in entry.paths:
        try:
            times.append(os.stat(p).st_mtime)
        except OSError:
            continue
    return max(times) if times else None


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        gone = path.with_name(f".evicted-{path.name}-{uuid.uuid4().hex[:8]}")
        try:
            os.replace(path, gone)
        except OSError:
            return                    # gone already, or cannot be moved: left as it is
        shutil.rmtree(gone, ignore_errors=True)
    else:
        try:
            path.unlink()
        except OSError:
            pass


def sweep(folder: Path, entries: Callable[[Path], Iterable[Entry]], now: float | None = None,
          force: bool = False) -> SweepResult:
    """Remove the entries of ``folder`` unused for longer than :func:`max_age_days`.

    Parameters
    ----------
    folder : Path
        The cache folder.
    entries : callable
        ``entries(folder)`` lists its entries (the cache's own rule).
    now : float, optional
        The time to judge by (seconds since the epoch; default the clock).
    force : bool
        Sweep even when the folder was swept less than :data:`SWEEP_INTERVAL_S` ago.

    Returns
    -------
    SweepResult
        ``swept=False`` when nothing was looked at (swept recently, eviction off, a bad
        :data:`MAX_AGE_ENV`, or the folder cannot be written).
    """
    now = time.time() if now is None else float(now)
    try:
        days = max_age_days()
    except SpecError:
        return SweepResult(False)          # the CLI reports it; keeping every entry is safe
    folder = Path(folder)
    stamp = folder / STAMP
    if days <= 0:
        return SweepResult(False)
    try:
        if not force and now - stamp.stat().st_mtime < SWEEP_INTERVAL_S:
            return SweepResult(False)
    except OSError:
        pass                               # never swept
    try:
        stamp.touch()
        os.utime(stamp, (now, now))
    except OSError:
        return SweepResult(False)          # a read-only cache is left alone
    limit = now - days * 86400.0
    removed, kept = [], 0
    for entry in entries(folder):
        t = last_use(entry)
        if t is None:
            continue
        if t < limit:
            t = last_use(entry)             # again: a run may have just reused it (narrows the race)
            if t is not None and t >= limit:
                kept += 1
                continue
            for p in entry.paths:
                _remove(p)
            removed.append(entry.name)
        else:
            kept += 1
    return SweepResult(True, tuple(removed), kept)


def sweep_once(folder: Path, entries: Callable[[Path], Iterable[Entry]]) -> SweepResult:
    """:func:`sweep` on this process's first use of ``folder``; later calls do nothing.

    Parameters
    ----------
    folder : Path
        The cache folder (as its owner names it: each owner resolves its own).
    entries : callable
        As for :func:`sweep`.

    Returns
    -------
    SweepResult
    """
    with _SWEPT_LOCK:
        if folder in _SWEPT:
            return SweepResult(False)
        _SWEPT.add(folder)
    return sweep(folder, entries)
