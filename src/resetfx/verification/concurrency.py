"""Running the verification's independent pieces side by side: targets, and the simulations of one target.

Owns how the verification plan uses the machine's cores.  Every target (gcc, Verilator, Icarus,
GHDL) is a separate external process per run, so Python threads that wait on them are enough: the
processes run in parallel, the threads only start them and compare their output.  Nothing here
decides what is compared: each piece returns what it would return alone, and
:func:`concurrent_map` hands the results back in the order of its inputs, so the report is the same
whatever the number of jobs and whichever piece finished first.

* :func:`default_jobs`: the CPUs this process may run on (its affinity mask, not the machine's
  count: a container or ``taskset`` limits it);
* :func:`concurrent_map`: ``[fn(x) for x in items]`` on up to ``jobs`` threads; the first
  exception (in input order) is raised once every started piece has ended; Ctrl-C or SIGTERM
  ends the tool processes still running (:func:`resetfx.toolchain.run.end_all`) instead of waiting
  for them;
* :class:`SharedProgress`: a :class:`~resetfx.core.progress.Progress` task that several threads
  advance (one line, one lock).
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from typing import Callable, Iterable, TypeVar

from resetfx.toolchain import run as toolrun

__all__ = ["default_jobs", "concurrent_map", "SharedProgress"]

T = TypeVar("T")
R = TypeVar("R")


def default_jobs() -> int:
    """The CPUs this process may run on (at least 1).

    Returns
    -------
    int
        ``len(os.sched_getaffinity(0))`` where the platform has it, else ``os.cpu_count()``.
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def concurrent_map(fn: Callable[[T], R], items: Iterable[T], jobs: int) -> list[R]:
    """``[fn(x) for x in items]``, with up to ``jobs`` calls running at once.

    Parameters
    ----------
    fn : callable
        One piece of work (typically: run a tool on one vector family and compare).
    items : iterable
        Its arguments; started in this order (put the longest first).
    jobs : int
        Pieces running at once; 1 (or a single item) runs them in this thread, one after another.

    Returns
    -------
    list
        ``fn(x)`` for each item, in the order of ``items``.

    Raises
    ------
    Exception
        The exception of the first failing piece in input order, after every piece that had
        started has ended (pieces not yet started are not started).
    KeyboardInterrupt
        Ctrl-C or SIGTERM while waiting: the tool processes still running are ended first.
    """
    todo = list(items)
    if jobs <= 1 or len(todo) <= 1:
        return [fn(x) for x in todo]
    pool = ThreadPoolExecutor(max_workers=min(int(jobs), len(todo)), thread_name_prefix="resetfx-verify")
    futures = [pool.submit(fn, x) for x in todo]
    try:
        # short waits in a loop: the main thread stays responsive to Ctrl-C and SIGTERM however the
        # interpreter delivers them
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.25, return_when=FIRST_EXCEPTION)
            if any(not f.cancelled() and f.exception() is not None for f in done):
                for f in futures:
                    f.cancel()          # not started yet: never started
                while pending:
                    _, pending = wait(pending, timeout=0.25)
    except BaseException:
        # interrupted while waiting (the threads cannot be): end their tools, then let them finish
        for f in futures:
            f.cancel()
        toolrun.end_all()
        try:
            wait(futures)
        finally:
            toolrun.end_all(stop=False)
            pool.shutdown(wait=True)
        raise
    pool.shutdown(wait=True)
    for f in futures:
        if not f.cancelled() and f.exception() is not None:
            raise f.exception()
    return [f.result() for f in futures]


class SharedProgress:
    """One progress task advanced from several threads.

    Parameters
    ----------
    progress : Progress or None
        The command's progress line (None: nothing is shown).
    what : str
        The task's name.
    total : int
        Its pieces (samples).
    unit : str
        Their unit.
    """

    def __init__(self, progress, what: str, total: int, unit: str = "samples"):
        self._progress = progress
        self._lock = threading.Lock()
        if progress is not None:
            progress.task(what, total, unit)

    def advance(self, n: int, who: str | None = None) -> None:
        """``n`` more pieces are done (thread-safe); ``who`` (a target) did them.

        The line then names ``who`` beside the bar of every target's samples together
        (``verifying (C, Verilator, GHDL): VHDL (GHDL) [####   ] 41000/1175000``): the target
        heard from last, so the line shows what is still running.
        """
        if self._progress is None:
            return
        with self._lock:
            if who is not None:
                self._progress.rename_task(who)
            self._progress.advance(n)

    def for_target(self, who: str) -> "_TargetProgress":
        """A view of this task whose ``advance(n)`` says that ``who`` did the work."""
        return _TargetProgress(self, who)


class _TargetProgress:
    """``advance(n)`` of one target on a :class:`SharedProgress`."""

    def __init__(self, shared: SharedProgress, who: str):
        self._shared, self._who = shared, who

    def advance(self, n: int) -> None:
        """``n`` more samples of this target are done."""
        self._shared.advance(n, self._who)
