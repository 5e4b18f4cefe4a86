"""Content-keyed cache entries of tool builds (a Verilator model, a GHDL elaboration, a C harness): the key, the seal, the check on reuse.

Owns when a built artefact may be reused instead of rebuilt.  A build is keyed by :func:`key`, a
digest of everything that decides its output (the tool's full version text, which names GHDL's
back-end; the flags; every source).  When the build is complete its folder gets a *seal*, written
last: the key and the SHA-256 of every artefact the entry is used for.  :func:`is_sealed` accepts an
entry only when the seal is there, names the same key and every artefact still hashes as sealed:

* a run killed half-way leaves no seal (the next run rebuilds);
* a truncated, overwritten or deleted artefact (a full disk, a stray ``make clean``) fails the
  check, so the entry is rebuilt rather than trusted;
* a changed input gives another key: a miss.

The seal is read like any file resetfx did not just write: it must be a JSON object of the
expected shape, with plain relative paths, or it counts as absent.  Hashing the artefacts costs
milliseconds (a Verilator model is about 1 MB); rebuilding costs seconds to minutes.  An entry
nobody used for a month is removed by its cache's sweep (:mod:`resetfx.core.cache_evict`).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Iterable, Sequence

from resetfx.core import cache_evict

__all__ = ["SEAL", "key", "seal", "is_sealed", "unsealed_files", "discard"]

#: File name of the seal inside an entry's folder.
SEAL = ".resetfx-seal.json"


def key(parts: Iterable[str]) -> str:
    """The digest of a build's inputs.

    Parameters
    ----------
    parts : iterable of str
        Everything that decides the build's output, in a fixed order (tool version text, flags,
        ``name\\0text`` of every source in name order).

    Returns
    -------
    str
        SHA-256 hex digest; each part is terminated by a NUL, so ``("ab", "c")`` and ``("a", "bc")``
        differ.
    """
    h = hashlib.sha256()
    for part in parts:
        h.update(part.encode() + b"\0")
    return h.hexdigest()


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _plain(rel: str) -> bool:
    """A relative path inside the entry: no absolute path, no ``..``, no empty part."""
    p = Path(rel)
    return bool(rel) and not p.is_absolute() and all(part not in ("", ".", "..") for part in p.parts)


def seal(folder: Path, build_key: str, artefacts: Sequence[str], name: str = SEAL) -> None:
    """Seal a complete build: write the key and the hash of each artefact, atomically, last.

    Parameters
    ----------
    folder : Path
        The entry's folder.
    build_key : str
        :func:`key` of the build's inputs.
    artefacts : sequence of str
        Paths relative to ``folder`` of the files the entry is used for (executables, object
        files, library indexes).
    name : str
        The seal's file name (several builds may share a folder, each with its own seal).
    """
    files = {}
    for rel in artefacts:
        if not _plain(rel):
            raise ValueError(f"artefact {rel!r} is not a plain path inside {folder}")
        files[rel] = _sha256(folder / rel)
    tmp = folder / f".{name}.tmp"
    tmp.write_text(json.dumps({"key": build_key, "files": files}, sort_keys=True))
    os.replace(tmp, folder / name)


def unsealed_files(folder: Path, build_key: str, name: str = SEAL) -> list[str] | None:
    """Why an entry cannot be reused: ``None`` when it is sealed and intact, else the reasons.

    Returns
    -------
    list of str or None
        ``None`` for a good entry; otherwise one short reason per problem (no seal, another key,
        an artefact missing or changed), for the caller's log and the tests.
    """
    path = folder / name
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return ["no seal"]
    except (OSError, UnicodeDecodeError, ValueError):
        return ["unreadable seal"]
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, dict) or not files or not all(isinstance(k, str) and isinstance(v, str)
                                                           for k, v in files.items()):
        return ["malformed seal"]
    if data.get("key") != build_key:
        return ["sealed with another key"]
    bad = []
    for rel, digest in sorted(files.items()):
        if not _plain(rel):
            return [f"seal names {rel!r}, not a path inside the entry"]
        try:
            if _sha256(folder / rel) != digest:
                bad.append(f"{rel} changed")
        except OSError:
            bad.append(f"{rel} missing")
    return bad or None


def is_sealed(folder: Path, build_key: str, name: str = SEAL) -> bool:
    """True when ``folder`` holds a complete, intact build of ``build_key`` (see :func:`unsealed_files`);
    a good entry is marked used (its seal's modification time, :mod:`resetfx.core.cache_evict`)."""
    if unsealed_files(folder, build_key, name) is not None:
        return False
    cache_evict.mark_used(Path(folder) / name)
    return True


def discard(folder: Path) -> None:
    """Remove an entry that failed :func:`is_sealed`: renamed to a unique name first (a concurrent
    run that still holds the folder open keeps a consistent view; a new build can publish under
    the entry's name at once), then deleted."""
    folder = Path(folder)
    gone = folder.with_name(f".discarded-{folder.name}-{uuid.uuid4().hex[:8]}")
    try:
        os.replace(folder, gone)
    except FileNotFoundError:
        return                     # a concurrent run discarded it first
    shutil.rmtree(gone, ignore_errors=True)
