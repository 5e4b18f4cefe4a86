"""Figures drawn in a second process while the first one computes: the other core's share of a run.

Owns :class:`FigureWorker` and :func:`figure_worker`, the block inside which a command may hand a
result's figures to a child process as soon as the result exists (:func:`prefetch`), and the plot
functions of :mod:`resetfx.reports.plots` that support it take the drawn PNG from there
(:func:`take`) instead of drawing it themselves.  The same child runs other work handed to it
with :meth:`FigureWorker.call` (``reproduce`` has it compile the kernels of its later parts into the
on-disk kernel cache while the first parts run).  Drawing a figure is pure Python in matplotlib
(seconds per figure) and a run's simulations leave a core idle part of the time, so ``resetfx
reproduce`` draws its sweep figures while the later sweeps and the step responses run.

The child draws with the very plot function the parent would call, on a copy of the same result
(pickled), into a stand-in for the output folder that keeps the PNG bytes
(:meth:`resetfx.reports.outputs.OutputDir.save_rendered`, the same encoding); the parent writes
those bytes through its own :class:`~resetfx.reports.outputs.OutputDir`.  So the files are the
bytes the parent would have drawn, and everything on disk is still written by the parent.

The child is forked (it inherits the imported modules, nothing is imported twice) when the block
starts, before the command runs anything multi-threaded.  Where ``fork`` is not available, under
``RESETFX_FIGURE_WORKER=0``, or when the child fails in any way (it died, a figure raised), the
parent draws the figure itself, as without a worker: the worker can only make a run faster.
"""
from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor

from resetfx.reports.outputs import OutputDir
from resetfx.verification.concurrency import default_jobs

__all__ = ["FigureWorker", "figure_worker", "prefetch", "take", "ENV"]

#: Environment variable: ``0`` (``off``, ``no``, ``false``) draws every figure in the command's process.
ENV = "RESETFX_FIGURE_WORKER"
#: Child processes of a worker: two at most (the figures of a run are a handful), one per core.
WORKERS = min(2, default_jobs())

_ACTIVE: list["FigureWorker"] = []      # the worker of the current block (none in the child)


class _Captured:
    """The part of an output folder a plot function uses, keeping the PNG bytes instead of writing them."""

    PNG_DPI = OutputDir.PNG_DPI
    save_rendered = OutputDir.save_rendered      # the same encoding as the real folder's

    def __init__(self):
        self.files: dict[str, bytes] = {}

    def write_bytes(self, name: str, data: bytes) -> None:
        self.files[name] = data


def _child_init() -> None:
    # Ctrl-C goes to the whole process group: the parent handles it (and ends the child by
    # closing the pool); the child has no worker of its own; matplotlib is imported here, while
    # the parent still loads its designs
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _ACTIVE.clear()
    from matplotlib import pyplot  # noqa: F401 - imported for its side effect (the child's warm-up)


def _draw(fn, res, name: str):
    """In the child: ``fn(res, captured, name)``; returns (PNG files by name, what was drawn)."""
    out = _Captured()
    drawn = fn(res, out, name)
    return out.files, drawn


def _enabled() -> bool:
    if os.environ.get(ENV, "").strip().lower() in ("0", "off", "no", "false"):
        return False
    return "fork" in multiprocessing.get_all_start_methods() and sys.platform.startswith("linux")


class FigureWorker:
    """A child process that draws figures handed to it with :meth:`submit`; :meth:`take` collects them.

    Without a usable child (see the module docstring) :meth:`submit` does nothing and :meth:`take`
    finds nothing, so callers draw as they would without a worker.
    """

    def __init__(self):
        self._pool = None
        self._pending: dict[tuple, tuple] = {}
        self._submitted: list = []          # every future handed to the child
        if _enabled():
            try:
                # two children where there are two cores: the figures of a reproduction come in a
                # burst at the end of its sweeps, and one child drew them for seconds after the
                # simulations had ended
                self._pool = ProcessPoolExecutor(WORKERS, mp_context=multiprocessing.get_context("fork"),
                                                 initializer=_child_init)
                # fork now: the command has not started any thread yet (numba's come with the
                # first parallel simulation)
                self._submitted.append(self._pool.submit(int))
            except Exception:  # noqa: BLE001 - no worker (e.g. no processes left): draw in-process
                self._close_pool()

    @property
    def active(self) -> bool:
        """Whether a child is there to draw."""
        return self._pool is not None

    def submit(self, fn, res, name: str) -> None:
        """Have the child draw ``fn(res, <folder>, name)`` (a plot function of :mod:`resetfx.reports.plots`)."""
        if self._pool is None:
            return
        try:
            fut = self._pool.submit(_draw, fn, res, name)
            self._submitted.append(fut)
        except Exception:  # noqa: BLE001 - a broken pool: the parent draws
            self._close_pool()
            return
        # the result is kept referenced: its id names the figure until take() collects it
        self._pending[(fn.__qualname__, id(res), name)] = (fut, res)

    def call(self, fn, *args):
        """Run ``fn(*args)`` in the child (any picklable function: e.g. compiling kernels the command
        will need later into the on-disk cache).  Returns a function that waits for it and returns
        its result, or None when it failed or there is no child; without a child, None."""
        if self._pool is None:
            return None
        try:
            fut = self._pool.submit(fn, *args)
            self._submitted.append(fut)
        except Exception:  # noqa: BLE001 - a broken pool: nothing runs ahead
            self._close_pool()
            return None

        def wait():
            try:
                return fut.result()
            except Exception:  # noqa: BLE001 - whatever the child did, the caller goes on without it
                return None
        return wait

    def take(self, fn, res, name: str):
        """The (PNG files, drawn record) of a figure handed to :meth:`submit`, or None (not handed
        over, or the child failed: the caller draws it)."""
        hit = self._pending.pop((fn.__qualname__, id(res), name), None)
        if hit is None:
            return None
        if hit[0].cancel():
            # the child has not started it (busy with earlier figures): drawing it here is sooner
            # than waiting, and keeps both processes busy
            return None
        try:
            return hit[0].result()
        except Exception:  # noqa: BLE001 - whatever went wrong in the child, the parent draws
            return None

    def _close_pool(self) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        busy = any(not f.done() for f in self._submitted)
        # taken before shutdown, which lets the pool forget them
        procs = list((getattr(pool, "_processes", None) or {}).values())
        manager = getattr(pool, "_executor_manager_thread", None)
        pool.shutdown(wait=not busy, cancel_futures=True)
        if busy:
            # work nobody waits for any more (a command that stopped early while the child compiled
            # kernels ahead, for minutes on a first run): the child is ended, not waited for.
            # ProcessPoolExecutor has no public way to end a running worker before Python 3.14
            for proc in procs:
                proc.terminate()
            # the pool's manager thread sees the ended children and reaps them itself: waiting
            # for it first means no two threads wait for one child (the one that loses that race
            # is told the child is still alive, as CI once saw)
            if manager is not None:
                manager.join(5)
            for proc in procs:
                proc.join(5)

    def close(self) -> None:
        """End the child (figures not taken are dropped)."""
        self._pending.clear()
        self._close_pool()


@contextlib.contextmanager
def figure_worker():
    """The block inside which :func:`prefetch` hands figures to a child process (module docstring).

    Yields
    ------
    FigureWorker
    """
    worker = FigureWorker()
    _ACTIVE.append(worker)
    try:
        yield worker
    finally:
        _ACTIVE.remove(worker)
        worker.close()


def prefetch(fn, res, name: str) -> None:
    """Start drawing ``fn(res, <folder>, name)`` in the current block's child, if any.

    Parameters
    ----------
    fn : callable
        A plot function of :mod:`resetfx.reports.plots` that calls :func:`take` first.
    res : object
        Its result argument (the very object the later call passes).
    name : str
        Its file name.
    """
    if _ACTIVE:
        _ACTIVE[-1].submit(fn, res, name)


def take(fn, res, out, name: str):
    """What :func:`prefetch` drew for ``fn(res, out, name)``, written into ``out``; None when nothing
    was (the caller draws it).

    Parameters
    ----------
    fn : callable
        The plot function.
    res : object
        Its result argument.
    out : OutputDir
        Where the PNG goes.
    name : str
        Its file name.

    Returns
    -------
    resetfx.reports.drawn.Drawn or None
    """
    if not _ACTIVE:
        return None
    got = _ACTIVE[-1].take(fn, res, name)
    if got is None:
        return None
    files, drawn = got
    for fname, data in files.items():
        out.write_bytes(fname, data)
    return drawn
