"""Progress on stderr for long phases: a bar with rate and ETA when stderr is a terminal, nothing
under --quiet (and nothing when stderr is a file or a pipe: logs stay clean).

The one progress helper of resetfx.  Two ways to use it, on the same line:

* a **loop** (closed-loop runs, study points, fuzz designs): ``step(what, n)`` after each piece of
  work; the bar shows ``n/total``, the rate and the ETA;
* **phases** of a command (``build``, ``verify``, ``compare``): ``phase("verifying (C, Verilator)")``
  names the phase that is *starting* (``build 4/7 verifying (C, Verilator)...``), and a long phase
  shows its own loop with ``task(what, total, unit)`` and ``advance(n)`` (the verification samples of
  each target: ``build 4/7 verifying (C, Verilator): C (gcc -O2) [###   ] 300000/1000000 2.1e+05 samples/s
  ETA 0:03``; on a narrow terminal the names are shortened, never the numbers).
"""
from __future__ import annotations

import shutil
import sys
import time

__all__ = ["Progress"]

def _width() -> int:
    """Columns of the line: the terminal's less one (a full line would wrap), at least 60."""
    return max(60, shutil.get_terminal_size((120, 24)).columns - 1)


def _fit(head: str, tail: str, width: int) -> str:
    """``head + tail`` in ``width`` columns, shortening the names (head), never the numbers (tail)."""
    if len(head) + len(tail) <= width:
        return head + tail
    return head[:max(8, width - len(tail) - 1)] + "~" + tail


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def _bar(frac: float, width: int = 30) -> str:
    return f"[{'#' * int(width * min(1.0, max(0.0, frac))):<{width}}]"


def _rate_eta(done: float, left: float, dt: float, unit: str) -> str:
    rate = done / dt if dt > 0 and done > 0 else 0.0
    if rate <= 0:
        return ""
    return f" {rate:.3g} {unit + '/s' if unit else '/s'} ETA {_clock(max(0.0, left) / rate)}"


class Progress:
    """A one-line progress bar: ``label [####    ] n/total  rate unit/s  ETA m:ss  what``.

    Parameters
    ----------
    label : str
        The command or loop (``build``, ``sweep``).
    total : int
        Pieces of work of the loop, or phases of the command.
    quiet : bool
        Print nothing (``-q``).
    unit : str
        Unit of the rate (``runs``, ``points``, ``designs``).
    start : int
        Work already done before this run (a resumed study): it fills the bar but not the rate,
        which is measured on this run's work only.
    until : float, optional
        A deadline (``time.monotonic()`` seconds) for a loop bounded by time, not by a count (a fuzz
        campaign of N minutes): the bar fills and the ETA counts down with the clock.
    """

    def __init__(self, label: str, total: int, quiet: bool = False, unit: str = "", start: int = 0,
                 until: float | None = None):
        self.label, self.total, self.n, self.unit = label, max(1, total), int(start), unit
        self.start = int(start)
        self.until = until
        self.enabled = not quiet and sys.stderr.isatty()
        self.t0 = time.monotonic()
        self.current: str | None = None          # the running phase
        self._task: list | None = None           # [what, total, done, unit, t0] of the running task

    # --- a loop -------------------------------------------------------------------------------
    def line(self, what: str = "", now: float | None = None) -> str:
        """The text of the bar now (also used by the tests)."""
        now = time.monotonic() if now is None else now
        dt = now - self.t0
        if self.current is not None:
            head = f"{self.label} {min(self.n + 1, self.total)}/{self.total} {self.current}"
            if self._task is None:
                return f"{head}..."
            name, total, done, unit, t0 = self._task
            return _fit(f"{head}: {name}", f" {_bar(done / max(1, total), 16)} {done}/{total}"
                        f"{_rate_eta(done, total - done, now - t0, unit)}", _width())
        if self.until is not None:
            span = max(1e-9, self.until - self.t0)
            tail = f" {(self.n - self.start) / dt:.3g} {self.unit or ''}/s ETA {_clock(max(0.0, self.until - now))}" \
                if dt > 0 else ""
            return f"{self.label} {_bar(dt / span)} {self.n}{' ' + self.unit if self.unit else ''}{tail} {what[:40]}"
        return (f"{self.label} {_bar(self.n / self.total)} {self.n}/{self.total}"
                f"{_rate_eta(self.n - self.start, self.total - self.n, dt, self.unit)} {what[:40]}")

    def _show(self, text: str) -> None:
        if self.enabled:
            w = _width()
            sys.stderr.write(f"\r{text[:w]:<{w}}")
            sys.stderr.flush()

    def step(self, what: str = "", n: int = 1) -> None:
        """``n`` more pieces of work of the loop are done (``what``: the last one)."""
        self.n += n
        self._show(self.line(what))

    # --- phases of a command ------------------------------------------------------------------
    def phase(self, what: str) -> None:
        """The phase ``what`` starts now (the one before it, if any, is done)."""
        if self.current is not None:
            self.n += 1
        self.current, self._task = what, None
        self._show(self.line())

    def task(self, what: str, total: int, unit: str = "") -> None:
        """A loop of ``total`` pieces (``unit``) inside the running phase, with its own rate and ETA."""
        if self.current is None:
            self.current = self.label
        self._task = [what, max(1, int(total)), 0, unit, time.monotonic()]
        self._show(self.line())

    def rename_task(self, what: str) -> None:
        """The running task is now called ``what`` (its count, rate and ETA go on); shown at the next update."""
        if self._task is not None:
            self._task[0] = what

    def advance(self, n: int = 1) -> None:
        """``n`` more pieces of the running task are done."""
        if self._task is not None:
            self._task[2] += int(n)
            self._show(self.line())

    def done(self) -> None:
        """The whole job is done: the line says how long it took."""
        if self.enabled:
            sys.stderr.write(f"\r{f'{self.label} done in {time.monotonic() - self.t0:.1f} s':<{_width()}}\n")
            sys.stderr.flush()
