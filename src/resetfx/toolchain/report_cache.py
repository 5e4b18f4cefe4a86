"""The cached results of the FPGA tools (Yosys synthesis, nextpnr place and route): written whole, read as untrusted data.

Owns :func:`write` and :func:`read` of a ``report.json`` in the HDL work folder
(:mod:`resetfx.toolchain.yosys`, :mod:`resetfx.toolchain.nextpnr`).  An entry is a file resetfx did
not just write, and its figures reach the report, ``synth.json`` and the build's summary, so
:func:`read` accepts it only when it has exactly the fields of the result's dataclass, each of the
type the dataclass declares (integers that are not booleans, finite numbers, short printable
strings, mappings of names to integers or to integer lists), within a size limit.  Anything else is
a miss: the tool runs again and the entry is rewritten.  The work folder a result names is the
folder it was found in, never a path read from the file.  A hit refreshes the entry's time for the
cache's sweep (:mod:`resetfx.core.cache_evict`).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

from resetfx.core import cache_evict

__all__ = ["MAX_BYTES", "MAX_TEXT", "write", "read"]

#: Largest entry read, bytes (a report is about a kilobyte).
MAX_BYTES = 1 << 16
#: Longest string accepted in an entry (module, part and cell names).
MAX_TEXT = 512
#: Fields that are not the tool's figures: the run's time is kept, the folder and the hit are this run's.
_NOT_READ = ("workdir", "cached")


def write(path: Path, data: dict) -> None:
    """Write a cache entry (JSON), whole or not at all: a concurrent run reading it must never see
    half a file (it would run the tool again, but a torn entry would stay).

    Parameters
    ----------
    path : Path
        The entry.
    data : dict
        Its content (a result's fields, without ``cached``).
    """
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


def _text(v) -> bool:
    return isinstance(v, str) and len(v) <= MAX_TEXT and v.isprintable()


def _int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _number(v) -> bool:
    return (_int(v) or isinstance(v, float)) and math.isfinite(v)


_CHECKS = {
    "int": _int,
    "float": _number,
    "str": _text,
    "bool": lambda v: isinstance(v, bool),
    "dict[str, int]": lambda v: isinstance(v, dict) and all(_text(k) and _int(x) for k, x in v.items()),
    "dict[str, list[int]]": lambda v: isinstance(v, dict) and all(
        _text(k) and isinstance(x, list) and all(_int(i) for i in x) for k, x in v.items()),
}


def read(path: Path, cls, workdir: Path):
    """The result of class ``cls`` kept in ``path``, or None (no entry, or one that is not exactly a
    result of that class: module docstring).

    Parameters
    ----------
    path : Path
        The entry.
    cls : type
        The result's frozen dataclass (with ``workdir: str`` and ``cached: bool`` fields).
    workdir : Path
        The folder the entry is in (the result's ``workdir``).

    Returns
    -------
    cls or None
        With ``cached=True``.
    """
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_BYTES + 1)
        data = json.loads(raw) if len(raw) <= MAX_BYTES else None
    except (OSError, ValueError):
        return None
    fields = {f.name: f.type for f in dataclasses.fields(cls) if f.name not in _NOT_READ}
    if not isinstance(data, dict) or set(data) - {"workdir"} != set(fields):
        return None
    for name, kind in fields.items():
        check = _CHECKS.get(str(kind))
        if check is None or not check(data[name]):
            return None
    try:
        result = cls(**{k: data[k] for k in fields}, workdir=str(workdir), cached=True)
    except (TypeError, ValueError):
        return None
    cache_evict.mark_used(path)
    return result
