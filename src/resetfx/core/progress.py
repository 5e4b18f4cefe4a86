"""Progress on stderr for long phases: a bar when stderr is a terminal, nothing under --quiet."""
from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, label: str, total: int, quiet: bool = False):
        self.label, self.total, self.n = label, max(1, total), 0
        self.enabled = not quiet and sys.stderr.isatty()
        self.t0 = time.monotonic()

    def step(self, what: str = "", n: int = 1) -> None:
        self.n += n
        if self.enabled:
            frac = min(1.0, self.n / self.total)
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r{self.label} [{bar:<30}] {self.n}/{self.total} {what[:40]:<40}")
            sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write(f"\r{self.label} done in {time.monotonic() - self.t0:.1f} s{' ' * 60}\n")
            sys.stderr.flush()
