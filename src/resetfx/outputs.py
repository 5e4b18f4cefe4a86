"""Output folders: where generated files go, written atomically, never over a user's files.

Owns the rules that keep users' work safe: a folder resetfx writes into is marked with a
``.resetfx`` file; a non-empty folder without that mark is refused unless the user passes
``--force``; every file is written to a temporary name in the same folder and renamed into place,
so an interrupted run never leaves a half-written file behind.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import OutputDirError

MARKER = ".resetfx"


class OutputDir:
    def __init__(self, path: str | Path, force: bool = False):
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            raise OutputDirError(f"output: {str(self.path)!r} exists and is not a folder (allowed: a new or resetfx-made folder)")
        if self.path.is_dir():
            entries = [p for p in self.path.iterdir() if p.name != MARKER]
            if entries and not (self.path / MARKER).exists() and not force:
                raise OutputDirError(
                    f"output: folder {str(self.path)!r} holds files resetfx did not make "
                    f"({', '.join(sorted(p.name for p in entries)[:3])}{'...' if len(entries) > 3 else ''}); "
                    f"choose another folder or pass --force to write into it")
        self.path.mkdir(parents=True, exist_ok=True)
        marker = self.path / MARKER
        if not marker.exists():
            self._atomic(marker, b"This folder was written by resetfx; it may be overwritten by resetfx runs.\n")
        self.written: list[Path] = []

    def _atomic(self, target: Path, data: bytes) -> None:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=str(target.parent))
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.replace(tmp, target)
        except BaseException:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            raise

    def write_text(self, name: str, text: str) -> Path:
        target = self.path / name
        self._atomic(target, text.encode("utf-8"))
        self.written.append(target)
        return target

    def write_bytes(self, name: str, data: bytes) -> Path:
        target = self.path / name
        self._atomic(target, data)
        self.written.append(target)
        return target

    def savefig(self, fig, name: str, dpi: int = 110) -> Path:
        import io
        buf = io.BytesIO()
        # fixed metadata: the same figure gives the same bytes
        fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
        return self.write_bytes(name, buf.getvalue())

    def sub(self, name: str) -> "OutputDir":
        return OutputDir(self.path / name, force=True)
