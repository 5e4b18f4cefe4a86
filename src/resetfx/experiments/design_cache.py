"""The word-length searches of the experiments' firmware, kept on disk between runs.

Owns :func:`cached_design`: :func:`resetfx.flow.pipeline.design_from_spec` for a spec whose word
length is searched (``policy = "auto"``), with the search's outcome (the chosen uniform word length
and the rows of the search) kept in a per-user cache folder, so that ``resetfx reproduce`` and the
other experiment commands do not repeat the seven searches of the paper's firmware on every run.

The search is deterministic: its outcome is a function of the spec, of the discrete controller the
spec gives, of the resetfx source that runs it (the search, the emulator, the IR builder, every
module of the package: the digest covers them all) and of the versions of Python and of the
numerical libraries.  The key of an entry is a digest of all of these, so a changed spec, source or
version misses.  Only the outcome is kept: on a hit the IR is built again, by the pipeline itself,
from the kept word length (the IR builder is cheap, the search is not), so the IR that runs is
always the current code's.

An entry is untrusted data: it is read with a size limit, its checksum must match, and its rows
must be a search's (word lengths in the search's order, the last one the first within the spec's
error budget).  An entry that fails any check, or cannot be read at all, is ignored and rewritten.

Where: ``$RESETFX_CACHE_DIR/designs``, else ``$XDG_CACHE_HOME/resetfx/designs``
(``~/.cache/resetfx/designs``), else a per-user folder in the temporary directory; no cache when
none is writable, or when ``RESETFX_DESIGN_CACHE=0``.  Nothing here raises because of the cache: a
cache that cannot be used only costs the search.  A hit refreshes its entry's modification time; the
first use of a process removes entries nobody used for a month (:mod:`resetfx.core.cache_evict`).
"""
from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import math
import os
import platform
import sys
import threading
from pathlib import Path

import numpy as np

from resetfx.core import cache_evict
from resetfx.core.cache_dirs import ROOT_ENV, cache_folder
from resetfx.core.version import VERSION
from resetfx.flow.compare import SweepRow, uniform_policy
from resetfx.flow.pipeline import Design, design_from_spec, discrete_controller
from resetfx.flow.spec import Spec

__all__ = ["cached_design", "cache_dir", "entry_key", "CACHE_ENV", "DISABLE_ENV"]

#: Environment variable naming the folder of resetfx's caches (the designs go into ``designs/``).
CACHE_ENV = ROOT_ENV
#: Environment variable that turns the design cache off (``0``, ``off``, ``no``, ``false``).
DISABLE_ENV = "RESETFX_DESIGN_CACHE"
#: Version of the entry format: bumped when an entry's meaning changes.
FORMAT = 1
#: Largest entry read (bytes): a search has at most 17 rows of a few numbers each.
MAX_ENTRY_BYTES = 64 << 10
#: The word lengths a search tries, in order (:func:`resetfx.flow.compare.choose_policy`'s default).
SEARCH_WORDS = tuple(range(16, 49, 2))

_ROW_FIELDS = tuple(f.name for f in dataclasses.fields(SweepRow))
_SOURCE_DIGEST: list[str] = []
_LOCK = threading.Lock()


def cache_dir() -> Path | None:
    """The design cache folder (module docstring), created if needed; None when the cache is off or
    no candidate folder is writable."""
    if os.environ.get(DISABLE_ENV, "").strip().lower() in ("0", "off", "no", "false"):
        return None
    folder = cache_folder("designs")
    if folder is not None:
        cache_evict.sweep_once(folder, _entries)
    return folder


def _entries(folder: Path) -> list[cache_evict.Entry]:
    """Every ``<key>.json`` of the folder is one entry."""
    try:
        return [cache_evict.Entry(p.name, (p,)) for p in sorted(folder.glob("*.json")) if p.is_file()]
    except OSError:
        return []


def _source_digest() -> str:
    """Digest of every source file and template of the installed resetfx package (computed once
    per process): any change to the code a search runs makes every key new."""
    with _LOCK:
        if not _SOURCE_DIGEST:
            root = Path(__file__).resolve().parents[1]
            h = hashlib.sha256()
            for p in sorted(q for q in root.rglob("*") if q.suffix in (".py", ".j2") and q.is_file()):
                h.update(p.relative_to(root).as_posix().encode() + b"\0")
                h.update(p.read_bytes() + b"\0")
            _SOURCE_DIGEST.append(h.hexdigest())
        return _SOURCE_DIGEST[0]


def _versions() -> dict[str, str]:
    """The versions a search's numbers can depend on."""
    import llvmlite
    import mpmath
    import numba
    import scipy
    return {"resetfx": VERSION, "python": sys.version.split()[0], "numpy": np.__version__,
            "scipy": scipy.__version__, "numba": numba.__version__, "llvmlite": llvmlite.__version__,
            "mpmath": mpmath.__version__, "machine": platform.machine()}


def _canonical(v):
    """A JSON-able, exact form of a value of a spec or a discrete controller (floats as hex, arrays
    as their bytes): two values with the same canonical form are the same input to a search."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return [type(v).__qualname__] + [[f.name, _canonical(getattr(v, f.name))]
                                         for f in dataclasses.fields(v) if f.compare]
    if isinstance(v, enum.Enum):
        return [type(v).__qualname__, _canonical(v.value)]
    if isinstance(v, (bool, int, str)) or v is None:
        return v
    if isinstance(v, float):
        return ["f", v.hex()]
    if isinstance(v, np.ndarray):
        a = np.ascontiguousarray(v)
        return ["nd", a.dtype.str, list(a.shape), hashlib.sha256(a.tobytes()).hexdigest()]
    if isinstance(v, np.generic):
        return _canonical(v.item())
    if isinstance(v, (tuple, list)):
        return [_canonical(x) for x in v]
    if isinstance(v, dict):
        return [["k", _canonical(k), _canonical(x)] for k, x in v.items()]
    # anything else has no exact form here: its repr, with its type (a repr that hides data only
    # makes two inputs share a key if their reprs are equal, which the dataclasses above never hit)
    return [type(v).__qualname__, repr(v)]


def entry_key(spec: Spec) -> str:
    """The key of ``spec``'s search: a digest of the spec, its discrete controller, the package's
    source and the versions (:func:`_versions`).

    Parameters
    ----------
    spec : Spec
        A spec whose word length is searched.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    # the spec's ``source`` (where it was read from) is no input of the search: the same spec read
    # from another file, or built in Python, shares the entry
    data = {"format": FORMAT, "spec": _canonical(dataclasses.replace(spec, source="")),
            "dc": _canonical(discrete_controller(spec)),
            "source": _source_digest(), "versions": _versions(), "words": list(SEARCH_WORDS)}
    return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _checksum(payload: dict) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _number(v, field: str) -> float:
    # JSON writes inf as Infinity (rows of word lengths that do not build); nothing else non-finite
    if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or v < 0:
        raise ValueError(field)
    return float(v)


def _count(v, field: str, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= hi:
        raise ValueError(field)
    return v


def _read_entry(path: Path, key: str, budget_counts: float) -> tuple[int, tuple[SweepRow, ...]] | None:
    """The (word length, rows) of the entry at ``path``, or None when it is missing, unreadable or
    fails a check (module docstring)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_ENTRY_BYTES + 1)
        if len(raw) > MAX_ENTRY_BYTES:
            return None
        doc = json.loads(raw.decode("utf-8"))
        if not isinstance(doc, dict) or set(doc) != {"payload", "sha256"}:
            return None
        payload = doc["payload"]
        if not isinstance(payload, dict) or doc["sha256"] != _checksum(payload):
            return None
        if set(payload) != {"format", "key", "word_bits", "rows"} or payload["format"] != FORMAT \
                or payload["key"] != key or not isinstance(payload["rows"], list):
            return None
        rows = []
        for i, r in enumerate(payload["rows"]):
            if not isinstance(r, dict) or set(r) != set(_ROW_FIELDS) or not isinstance(r["error"], str) \
                    or len(r["error"]) > 4000:
                return None
            rows.append(SweepRow(_count(r["word_bits"], "word_bits", 64), _count(r["total_bits"], "total_bits", 1 << 20),
                                 _number(r["max_dev_counts"], "max_dev_counts"),
                                 _number(r["rms_dev_counts"], "rms_dev_counts"),
                                 _count(r["reset_instants_differing"], "reset_instants_differing", 1 << 40),
                                 r["error"]))
        w = payload["word_bits"]
        # the rows must be a search's: the word lengths in the order it tries them, stopping at the
        # first within the budget, which is the kept word length
        if not rows or tuple(r.word_bits for r in rows) != SEARCH_WORDS[:len(rows)] or rows[-1].word_bits != w \
                or not rows[-1].max_dev_counts <= budget_counts \
                or any(r.max_dev_counts <= budget_counts for r in rows[:-1]):
            return None
        return w, tuple(rows)
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return None


def _write_entry(path: Path, key: str, design: Design) -> None:
    """Keep ``design``'s search outcome at ``path`` (atomically: a reader sees the old entry or the
    new one); a folder that cannot be written only loses the entry."""
    payload = {"format": FORMAT, "key": key, "word_bits": design.sweep[-1].word_bits,
               "rows": [dataclasses.asdict(r) for r in design.sweep]}
    text = json.dumps({"payload": payload, "sha256": _checksum(payload)}, sort_keys=True, indent=1)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        tmp.write_text(text + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        try:
            tmp.unlink()
        except OSError:
            pass


def _from_word_length(spec: Spec, word_bits: int, rows: tuple[SweepRow, ...]) -> Design:
    """The design the search of ``spec`` makes when it stops at ``word_bits``: the pipeline with that
    uniform word length given (so the IR is built, checked and named by the pipeline itself), as
    the searched design (``spec`` and ``rows`` its own)."""
    fp = spec.fixed_point
    fixed = dataclasses.replace(spec, fixed_point=dataclasses.replace(fp, auto=False,
                                                                      policy=uniform_policy(word_bits, fp.policy)))
    return dataclasses.replace(design_from_spec(fixed), spec=spec, sweep=rows)


def cached_design(spec: Spec) -> Design:
    """:func:`resetfx.flow.pipeline.design_from_spec`, with the word-length search kept on disk.

    Parameters
    ----------
    spec : Spec
        A validated spec.

    Returns
    -------
    Design
        Equal to ``design_from_spec(spec)`` (the same IR to the bit, policy and search rows).

    Raises
    ------
    SpecError, FormatError
        As :func:`~resetfx.flow.pipeline.design_from_spec` (a failed search is not kept).
    """
    folder = cache_dir() if spec.fixed_point.auto else None
    if folder is None:
        return design_from_spec(spec)
    try:
        key = entry_key(spec)
    except (OSError, ValueError, TypeError):
        return design_from_spec(spec)
    path = folder / f"{key}.json"
    hit = _read_entry(path, key, spec.fixed_point.error_budget_counts)
    if hit is not None:
        cache_evict.mark_used(path)
        return _from_word_length(spec, *hit)
    design = design_from_spec(spec)
    # kept only when the kept word length rebuilds exactly this design's policy
    if design.sweep and uniform_policy(design.sweep[-1].word_bits, spec.fixed_point.policy) == design.policy:
        _write_entry(path, key, design)
    return design
