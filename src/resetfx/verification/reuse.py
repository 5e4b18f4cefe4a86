"""Reuse of a verified row: a passing target's result kept under a digest of everything it depends on.

Owns when ``resetfx build`` may report a verification row (a target over its vector families) as
passed without running its tool again.  A row's simulation is a deterministic function of

* the sources the tool compiles and the testbench around them: they are rendered from the IR by
  resetfx's code and templates, so the key holds the IR's canonical text, the digest of every file of
  the installed resetfx package (:func:`code_digest`: code, templates, the comparison itself) and
  the Jinja version;
* the stimulus and the expected outputs: every family's input vector, its run-time gain writes and
  the emulator's DAC codes and persisting registers on it, computed in *this* run (the emulator
  runs every time: a changed emulator, IR, spec or template gives other vectors or sources, hence
  another key);
* the tool: :mod:`resetfx.toolchain.identity` (resolved programs, whole version texts, flags).

:func:`row_key` digests them.  :func:`record` keeps a row that passed (never one that failed) as a
small JSON file named by its key in ``verified/`` of the shared HDL cache
(:func:`resetfx.toolchain.hdl_work.default_workdir`, ``$RESETFX_HDL_CACHE``).  Everything a record
says is derivable from the current run (the key, the target, the families' names and the
emulator's counts, the latency the IR requires), so :func:`lookup` trusts a record only when its
bytes are exactly those :func:`record` would write now: a truncated, damaged or hand-edited record,
or one copied under another key's name, is a miss (and is rewritten after the row runs again).
The record carries no information beyond "this key passed"; it is a file resetfx did not just
write, and nothing read from it reaches a path, a tool or generated code.
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from resetfx.core import cache_evict
from resetfx.emulation import emulate
from resetfx.fixedpoint.ir import ControllerIR, to_text
from resetfx.verification.mismatch import dac_saturations

__all__ = ["FORMAT", "REUSED_NOTE", "FamilyRun", "ReusedRow", "code_digest", "expected_runs", "row_key",
           "record_bytes", "record_path", "lookup", "record"]

#: Format tag of a record (and the first part of every key): another format is another key.
FORMAT = "resetfx-verified-row/1"
#: What verify.json, the report and the progress line say of a reused row.
REUSED_NOTE = "reused: identical sources, vectors and tool"
#: Folder of the records inside the shared HDL cache.
FOLDER = "verified"
#: A record is a few hundred bytes; anything much larger is not one (read no further).
_MAX_RECORD_BYTES = 1 << 16


@dataclass(frozen=True)
class FamilyRun:
    """One family of a row as the emulator ran it: the counts every target reports for it."""

    family: str
    n_samples: int
    n_resets: int
    n_dac_saturations: int


@dataclass(frozen=True)
class ReusedRow:
    """A hit: the row's key and the families' counts (from this run's emulator)."""

    key: str
    families: tuple[FamilyRun, ...]
    latency: int | None


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """SHA-256 of every file of the resetfx package this module belongs to (``.py``, templates, data),
    by relative path: the code that renders the sources, runs the tools and compares.

    Returns
    -------
    str
        Hex digest; computed once per process (the package does not change under a running build).
    """
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if "__pycache__" in p.parts or not p.is_file() or p.suffix in (".pyc", ".pyo"):
            continue
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()


def _writes_text(writes) -> str:
    """A canonical text of a family's gain writes (None, or (sample, register, code) triples)."""
    if writes is None:
        return "none"
    return json.dumps([[int(s), str(r), int(c)] for s, r, c in writes])


def expected_runs(ir: ControllerIR, families: dict[str, np.ndarray], writes: Sequence) -> tuple[list, list[FamilyRun]]:
    """The emulator's run of every family (states recorded, with its gain writes), and the counts.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    families : dict of str to ndarray
        The row's families (name -> error counts).
    writes : sequence
        Each family's gain writes (None for none).

    Returns
    -------
    traces : list of ControllerTrace
        One per family.
    runs : list of FamilyRun
        Their counts, named as the row names them (``... + gain writes`` with writes).
    """
    traces, runs = [], []
    for (name, v), w in zip(families.items(), writes):
        tr = emulate.run_controller(ir, v, record_states=True, gain_writes=w)
        traces.append(tr)
        runs.append(FamilyRun(name if w is None else f"{name} + gain writes", int(len(v)), int(tr.resets.sum()),
                              int(dac_saturations(ir, tr.dac))))
    return traces, runs


def row_key(target: str, ir: ControllerIR, families: dict[str, np.ndarray], writes: Sequence, traces: Sequence,
            tool: Sequence[str], subject: str | None = None) -> str:
    """The digest of everything a row's verdict depends on (module docstring).

    Parameters
    ----------
    target : str
        The row's name (``"VHDL (GHDL)"``).
    ir : ControllerIR
        The controller.
    families, writes, traces
        The row's families, their gain writes and the emulator's runs of them (:func:`expected_runs`).
    tool : sequence of str
        The tool's identity (:mod:`resetfx.toolchain.identity`).
    subject : str, optional
        The canonical text of what the row verifies, when it is more than ``ir`` (a bundle whose
        members each run their own families: :func:`resetfx.verification.bundle_reuse.members_row_key`).

    Returns
    -------
    str
        SHA-256 hex digest.
    """
    return digest(target, to_text(ir) if subject is None else subject, tool,
                  [(name, _writes_text(w), (v, tr.dac, tr.states)) for (name, v), w, tr in zip(families.items(), writes,
                                                                                               traces)])


def digest(target: str, subject: str, tool: Sequence[str], families: Sequence[tuple[str, str, Sequence]]) -> str:
    """The digest of a row: its target, what it verifies, the tool, and each family's name, writes
    and arrays (inputs and the emulator's expected outputs), with the package's code and Jinja's
    version (the rendering); :func:`row_key` and :func:`bundle_row_key` spell their rows with it.

    Parameters
    ----------
    target : str
        The row's name.
    subject : str
        The canonical text of what is verified (an IR's, a bundle's).
    tool : sequence of str
        The tool's identity.
    families : sequence of (str, str, sequence of array_like)
        Per family: its name, a canonical text of its run-time writes, its integer arrays.

    Returns
    -------
    str
        SHA-256 hex digest.
    """
    import jinja2
    h = hashlib.sha256()

    def part(data: bytes) -> None:
        # length-prefixed: no two different sequences of parts give the same stream
        h.update(len(data).to_bytes(8, "little") + data)

    for text in (FORMAT, target, code_digest(), f"jinja2 {jinja2.__version__}", subject, *tool):
        part(str(text).encode())
    for name, writes, arrays in families:
        part(name.encode())
        part(writes.encode())
        part(str(len(arrays)).encode())
        for arr in arrays:
            a = np.ascontiguousarray(arr, dtype="<i8")
            part(str(a.shape).encode())
            part(a.tobytes())
    return h.hexdigest()


def record_bytes(key: str, target: str, runs: Sequence[FamilyRun], latency: int | None) -> bytes:
    """The exact bytes of the record of a passing row (canonical JSON, one line).

    Returns
    -------
    bytes
    """
    body = {"format": FORMAT, "key": key, "target": target, "latency_cycles": latency,
            "families": [[r.family, r.n_samples, r.n_resets, r.n_dac_saturations] for r in runs]}
    return (json.dumps(body, sort_keys=True, separators=(",", ":")) + "\n").encode()


def record_path(key: str, cache: Path | None = None) -> Path:
    """Where the record of ``key`` lives: ``<cache>/verified/<key>.json``.

    Parameters
    ----------
    key : str
        A :func:`row_key` (64 hex digits; anything else is refused).
    cache : Path, optional
        The shared HDL cache (default :func:`resetfx.toolchain.hdl_work.default_workdir`).

    Returns
    -------
    Path
    """
    from resetfx.core.errors import SpecError
    from resetfx.toolchain.hdl_work import default_workdir
    if len(key) != 64 or any(c not in "0123456789abcdef" for c in key):
        raise SpecError("key", f"{key!r} is not a row key", "64 lower-case hex digits")
    return Path(cache if cache is not None else default_workdir()) / FOLDER / f"{key}.json"


def lookup(key: str, target: str, runs: Sequence[FamilyRun], latency: int | None,
           cache: Path | None = None) -> ReusedRow | None:
    """The kept result of ``key``, or None (no record, or one that is not exactly what this run's
    :func:`record_bytes` would be: damaged, edited, or another key's).

    Parameters
    ----------
    key, target, runs, latency
        The row as this run derives it: its key, its name, its families' emulator counts and the
        latency a passing row measures (``ir.latency_cycles`` for the HDL rows, None for C).
    cache : Path, optional
        The shared HDL cache.

    Returns
    -------
    ReusedRow or None
    """
    path = record_path(key, cache)
    want = record_bytes(key, target, runs, latency)
    try:
        with open(path, "rb") as fh:
            got = fh.read(_MAX_RECORD_BYTES)
    except OSError:
        return None
    if got != want:
        return None
    cache_evict.mark_used(path)
    return ReusedRow(key, tuple(runs), latency)


def record(key: str, target: str, runs: Sequence[FamilyRun], latency: int | None, cache: Path | None = None) -> bool:
    """Keep the record of a row that passed (atomically: written to a unique name, then renamed).

    The caller records only a row whose every family was bit-exact and whose counts equal ``runs``.
    A cache that cannot be written is not an error: the row simply runs again next time.

    Returns
    -------
    bool
        Whether the record was written.
    """
    path = record_path(key, cache)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(record_bytes(key, target, runs, latency))
        os.replace(tmp, path)
        return True
    except OSError:
        try:
            tmp.unlink()
        except OSError:
            pass
        return False
