"""Readers for the values of a spec file: the TOML file itself, numbers, strings, lists, matrices.

Every reader either returns a value of the promised type and range or raises a
:class:`~resetfx.core.errors.SpecError` / :class:`~resetfx.core.errors.SpecTypeError` naming the dotted field
and what is allowed.  They also keep hostile data harmless: an integer with hundreds of digits, a
TOML file nested thousands deep, a key holding a newline or a huge file end in one error line, not a
traceback or a message split over lines.  :mod:`resetfx.flow.spec` uses them for each section.

A spec may also come from Python (:func:`resetfx.flow.spec.parse_spec` on a dict): wherever a number
is read, a numpy scalar is accepted, and wherever a list of numbers (or a matrix) is read, a numpy
array (1-D, or 2-D for a matrix) or a tuple is too (:func:`plain`); the values read are the same
Python floats and ints a TOML file gives, so a design does not depend on how its numbers were written.
"""
from __future__ import annotations

import difflib
import json
import math
import re
import stat
import tomllib
from pathlib import Path

import numpy as np

from resetfx.core.errors import SpecError, SpecTypeError

#: A spec is a short hand-written file; anything larger is refused before it is read.
MAX_SPEC_BYTES = 1 << 20
#: Corner frequencies a controller block may have (Hz).  Far outside this the realisations lose
#: every digit (1/wd next to 1) or overflow, and no FPGA loop can act on them.
FREQ_RANGE_HZ = (1e-6, 1e9)
#: The ``matrices`` of a general reset element: small, hand-written.
MAX_RESET_ORDER = 16

_PLAIN_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def plain(v):
    """``v`` with numpy arrays and scalars (and tuples) turned into the lists and Python numbers a TOML
    file gives; anything else is returned unchanged (and then judged by the reader that asked).

    Parameters
    ----------
    v : object
        A value read from a spec dict.

    Returns
    -------
    object
        A list for an ndarray or a tuple (recursively), a Python ``int``/``float``/``bool`` for a
        numpy scalar, otherwise ``v`` itself.
    """
    if isinstance(v, np.ndarray):
        return v.tolist() if v.ndim else v.item()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (list, tuple)) and any(isinstance(x, (np.ndarray, np.generic, tuple)) for x in v):
        return [plain(x) for x in v]
    if isinstance(v, tuple):
        return list(v)
    return v


def key_path(where: str, key) -> str:
    """``where.key`` as TOML spells it: a key that is not a bare key (a newline, a quote, a ';', a
    non-ASCII letter) is shown quoted and escaped, so the field path stays one line and readable."""
    k = key if isinstance(key, str) and _PLAIN_KEY.match(key) else json.dumps(str(key))
    return f"{where}.{k}" if where else k


def show(v, limit: int = 40) -> str:
    """``repr(v)`` cut to ``limit`` characters: an integer of 300 digits must not fill the message."""
    r = repr(v)
    return r if len(r) <= limit else f"{r[:limit - 12]}... ({len(r)} characters)"


def read_toml(path) -> tuple[dict, str]:
    """Parse the spec file at ``path``; returns (data, source name)."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise SpecError("spec", f"file {str(p)!r} not found", "a readable TOML file") from None
    except NotADirectoryError:
        raise SpecError("spec", f"file {str(p)!r} not found (a part of the path is not a folder)",
                        "a readable TOML file") from None
    if stat.S_ISDIR(st.st_mode):
        raise SpecError("spec", f"{str(p)!r} is a folder, not a file", "a readable TOML file")
    if not stat.S_ISREG(st.st_mode):
        # a FIFO or a device would block or never end: do not open it
        raise SpecError("spec", f"{str(p)!r} is not a regular file (a FIFO, socket or device)", "a readable TOML file")
    if st.st_size > MAX_SPEC_BYTES:
        raise SpecError("spec", f"{p.name} is {st.st_size} bytes", f"a TOML file of at most {MAX_SPEC_BYTES} bytes")
    raw = p.read_bytes()[:MAX_SPEC_BYTES + 1]
    if len(raw) > MAX_SPEC_BYTES:      # grew between stat and read
        raise SpecError("spec", f"{p.name} is over {MAX_SPEC_BYTES} bytes", f"a TOML file of at most {MAX_SPEC_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SpecError("spec", f"{p.name} is not UTF-8 text", "a UTF-8 TOML file") from None
    return parse_toml(text, p.name), str(p)


def parse_toml(text: str, name: str = "spec") -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError("spec", f"{name} is not valid TOML: {exc}", "TOML 1.0") from None
    except RecursionError:
        # tomllib recurses once per nested array or inline table
        raise SpecError("spec", f"{name} nests arrays or inline tables too deeply to parse",
                        "TOML nested at most a few hundred levels") from None
    except ValueError as exc:
        # Python refuses to convert integers of more than 4300 digits (int_max_str_digits)
        reason = "an integer has too many digits" if "digits" in str(exc) else str(exc)
        raise SpecError("spec", f"{name} is not valid TOML: {reason}", "TOML 1.0 with numbers a float can hold") from None


def unknown_keys(table: dict, allowed: set[str], where: str) -> None:
    for k in table:
        if k not in allowed:
            near = difflib.get_close_matches(str(k), sorted(allowed), n=1, cutoff=0.5)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise SpecError(key_path(where, k), f"unknown key{hint}", ", ".join(sorted(allowed)))


def as_float(v, field_name: str) -> float:
    """A TOML number as a float; an integer too large for a float is refused, not an OverflowError."""
    try:
        f = float(v)
    except OverflowError:
        raise SpecError(field_name, f"integer {show(v)} is too large", "a finite number (|x| < 1.8e308)") from None
    if not math.isfinite(f):
        raise SpecError(field_name, f"must be finite, got {show(v)}", "a finite number")
    return f


def num(table: dict, key: str, where: str, default=None, *, positive=False, lo=None, hi=None, integer=False):
    field_name = key_path(where, key)
    if key not in table:
        if default is None:
            raise SpecError(field_name, "is required", "a number")
        return default
    v = plain(table[key])
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SpecTypeError(field_name, "an integer" if integer else "a number", v)
    if integer and not isinstance(v, int):
        raise SpecTypeError(field_name, "an integer", v)
    if isinstance(v, float) and not math.isfinite(v):
        raise SpecError(field_name, f"must be finite, got {v!r}", "a finite number")
    if not (positive and v <= 0) and (lo is not None and v < lo or hi is not None and v > hi):
        # Python compares an int with a float exactly, so a 400-digit integer is refused here, by range
        raise SpecError(field_name, f"{show(v)} is out of range", f"{lo} .. {hi}")
    as_float(v, field_name)            # an integer too large for a float
    if positive and v <= 0:
        raise SpecError(field_name, f"must be positive, got {show(v)}", "> 0")
    return v


def freq(table: dict, key: str, where: str, default=None) -> float:
    """A corner frequency in Hz: positive and inside :data:`FREQ_RANGE_HZ`."""
    return float(num(table, key, where, default, positive=True, lo=FREQ_RANGE_HZ[0], hi=FREQ_RANGE_HZ[1]))


def string(table: dict, key: str, where: str, default=None, choices=None):
    field_name = key_path(where, key)
    if key not in table:
        if default is None:
            raise SpecError(field_name, "is required", ", ".join(choices) if choices else "a string")
        return default
    v = table[key]
    if not isinstance(v, str):
        raise SpecTypeError(field_name, "a string", v)
    if choices is not None and v not in choices:
        raise SpecError(field_name, f"unknown value {show(v)}", ", ".join(choices))
    return v


def boolean(table: dict, key: str, where: str, default: bool) -> bool:
    v = plain(table.get(key, default))
    if not isinstance(v, bool):
        raise SpecTypeError(key_path(where, key), "true or false", v)
    return v


def table_of(d: dict, key: str, where: str = "") -> dict:
    v = d.get(key, {})
    if not isinstance(v, dict):
        raise SpecTypeError(key_path(where, key), "a table", v)
    return v


def num_list(v, field_name: str, max_len: int = 64) -> list[float]:
    """A non-empty list of at most ``max_len`` finite numbers (polynomial coefficients); a 1-D numpy
    array or a tuple is read as the list it holds."""
    v = plain(v)
    if not isinstance(v, list) or not v or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise SpecTypeError(field_name, "a non-empty list of numbers", v)
    if len(v) > max_len:
        raise SpecError(field_name, f"has {len(v)} coefficients", f"at most {max_len}")
    out = []
    for i, x in enumerate(v):
        try:
            f = float(x)
        except OverflowError:
            raise SpecError(f"{field_name}[{i}]", f"integer {show(x)} is too large", "finite numbers (|x| < 1.8e308)") from None
        if not math.isfinite(f):
            raise SpecError(field_name, "contains a non-finite number", "finite numbers")
        out.append(f)
    return out


def matrix(v, field_name: str, rows: int | None, cols: int | None, limit: int = MAX_RESET_ORDER) -> list[list[float]]:
    """A matrix written as a list of rows of numbers, of the given shape (``None``: any, at most
    ``limit``, :data:`MAX_RESET_ORDER` by default).  A 3-D array, ragged rows or strings are refused by name."""
    shape = f"{rows or 'n'} x {cols or 'n'}"
    v = plain(v)
    if not isinstance(v, list) or not v or not all(isinstance(r, list) for r in v):
        raise SpecTypeError(field_name, f"a matrix ({shape}, a list of rows of numbers)", v)
    n_rows, n_cols = len(v), len(v[0])
    if n_rows > limit or n_cols > limit or n_cols == 0:
        raise SpecError(field_name, f"is {n_rows} x {n_cols}", f"a matrix ({shape}) with 1 .. {limit} rows and columns")
    if (rows is not None and n_rows != rows) or (cols is not None and n_cols != cols) or any(len(r) != n_cols for r in v):
        raise SpecError(field_name, f"has rows of lengths {[len(r) for r in v][:8]}", f"a matrix ({shape})")
    return [num_list(r, f"{field_name}[{i}]", limit) for i, r in enumerate(v)]


def vector(v, field_name: str, n: int, limit: int = MAX_RESET_ORDER) -> list[float]:
    """``n`` numbers (at most ``limit``), written flat ``[1, 2]`` or as a column ``[[1], [2]]``/row
    ``[[1, 2]]`` (or numpy arrays of those shapes)."""
    v = plain(v)
    if isinstance(v, list) and v and all(isinstance(r, list) for r in v):
        flat = [x for r in v for x in (r if isinstance(r, list) else [r])]
        if any(isinstance(x, list) for x in flat) or not (len(v) == 1 or all(len(r) == 1 for r in v)):
            raise SpecTypeError(field_name, f"a list of {n} numbers", v)
        v = flat
    vals = num_list(v, field_name, limit)
    if len(vals) != n:
        raise SpecError(field_name, f"has {len(vals)} entries", f"{n} numbers (the order of A)")
    return vals
