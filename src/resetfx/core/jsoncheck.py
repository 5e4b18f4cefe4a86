"""Typed, bounded readers for values that come from a JSON file (an IR, a fuzz reproducer).

A file is data, never code: every value read from one is checked for its type, its range and (for
text) a safe character set before anything else sees it, and every refusal is a
:class:`~resetfx.core.errors.SpecError` whose field is the value's JSON path (``ir.registers[3].name``),
so the command line prints one line and exits with status 2.  Python's own exceptions
(``KeyError``, ``TypeError``, ``AttributeError``) never escape from a reader: the callers index
only dicts and lists these functions have already checked.

Text that reaches generated code (labels, meta data, block roles) must match :data:`SAFE_TEXT`:
letters, digits, space and ``_ . , : ; = + - ( ) [ ] < > %``.  That excludes everything that can
end or extend a comment or a string in C, Verilog or Python (``*/``, ``//``, newlines, backslash,
quotes, ``?`` (trigraphs), backtick, ``$``, control characters, NUL, non-ASCII).  The back-ends
escape comment text again on their own (:func:`resetfx.codegen.c_lang.comment_text` and friends),
so a hand-built IR cannot break out of a comment either.
"""
from __future__ import annotations

import math
import re
from typing import Any, Iterable

from resetfx.core.errors import SpecError
from resetfx.core.identifiers import check_identifier
from resetfx.core.spec_values import show

#: Characters allowed in free text that ends up in generated comments (see the module docstring).
SAFE_TEXT = re.compile(r"[A-Za-z0-9 _.,:;=+\-()\[\]<>%]*\Z")
SAFE_TEXT_ALLOWED = "letters, digits, space and _ . , : ; = + - ( ) [ ] < > %"
#: The most a text field holds (labels are about 60 characters; 200 leaves room, bounds the output).
MAX_TEXT_CHARS = 200
#: Longest register name: a spec name is at most 48 characters, registers add a suffix (``_flag``).
MAX_REGISTER_NAME_CHARS = 64
INT64_MIN, INT64_MAX = -(1 << 63), (1 << 63) - 1


def type_name(x: Any) -> str:
    return "null" if x is None else {dict: "object", list: "array", str: "string", bool: "boolean",
                                     int: "integer", float: "number"}.get(type(x), type(x).__name__)


def _show(x: Any) -> str:
    """A short, one-line rendering of a refused value (never the whole of a huge one): the spec
    readers' own :func:`resetfx.core.spec_values.show`, at 60 characters."""
    return show(x, 60)


def obj(x: Any, path: str, required: Iterable[str], optional: Iterable[str] = ()) -> dict:
    """``x`` as a JSON object with exactly the ``required`` keys and some of ``optional``."""
    if not isinstance(x, dict):
        raise SpecError(path, f"expected an object, got {type_name(x)} {_show(x)}", "a JSON object")
    required, optional = tuple(required), tuple(optional)
    for k in x:
        if k not in required and k not in optional:
            raise SpecError(f"{path}.{k}" if isinstance(k, str) and SAFE_TEXT.match(k) and len(k) <= 64 else path,
                            f"unknown key {_show(k)}", ", ".join(required + optional))
    for k in required:
        if k not in x:
            raise SpecError(f"{path}.{k}", "is missing", "a complete record as resetfx writes it")
    return x


def array(x: Any, path: str, max_len: int, min_len: int = 0) -> list:
    if not isinstance(x, list):
        raise SpecError(path, f"expected an array, got {type_name(x)} {_show(x)}", "a JSON array")
    if not min_len <= len(x) <= max_len:
        raise SpecError(path, f"has {len(x)} entries", f"{min_len} .. {max_len}")
    return x


def integer(x: Any, path: str, lo: int = INT64_MIN, hi: int = INT64_MAX) -> int:
    if isinstance(x, bool) or not isinstance(x, int):
        raise SpecError(path, f"expected an integer, got {type_name(x)} {_show(x)}", f"an integer in {lo} .. {hi}")
    if not lo <= x <= hi:
        raise SpecError(path, f"{_show(x)} is out of range", f"{lo} .. {hi}")
    return x


def optional_integer(x: Any, path: str, lo: int = INT64_MIN, hi: int = INT64_MAX) -> int | None:
    return None if x is None else integer(x, path, lo, hi)


def boolean(x: Any, path: str) -> bool:
    if not isinstance(x, bool):
        raise SpecError(path, f"expected true or false, got {type_name(x)} {_show(x)}", "true, false")
    return x


def real(x: Any, path: str, lo: float = -math.inf, hi: float = math.inf, *, positive: bool = False) -> float:
    """A finite float written as ``float.hex()`` text (how resetfx stores floats losslessly) or
    as a JSON number."""
    if isinstance(x, str) and len(x) <= 40:
        try:
            v = float.fromhex(x)
        except (ValueError, OverflowError):
            raise SpecError(path, f"{_show(x)} is not a hexadecimal float", "float.hex() text or a number") from None
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        try:
            v = float(x)
        except OverflowError:
            raise SpecError(path, "number too large", "a finite number") from None
    else:
        raise SpecError(path, f"expected a number, got {type_name(x)} {_show(x)}", "float.hex() text or a number")
    if not math.isfinite(v):
        raise SpecError(path, f"must be finite, got {v!r}", "a finite number")
    if positive and v <= 0.0:
        raise SpecError(path, f"must be positive, got {v!r}", "> 0")
    if not lo <= v <= hi:
        raise SpecError(path, f"{v!r} is out of range", f"{lo:g} .. {hi:g}")
    return v


def string(x: Any, path: str, max_chars: int) -> str:
    """Any string of at most ``max_chars`` characters (for text that never reaches code)."""
    if not isinstance(x, str):
        raise SpecError(path, f"expected a string, got {type_name(x)} {_show(x)}", "a string")
    if len(x) > max_chars:
        raise SpecError(path, f"string of {len(x)} characters", f"at most {max_chars}")
    return x


def text(x: Any, path: str, max_chars: int = MAX_TEXT_CHARS) -> str:
    """Free text that reaches generated code: :data:`SAFE_TEXT`, at most ``max_chars``."""
    string(x, path, max_chars)
    if not SAFE_TEXT.match(x):
        bad = next(c for c in x if not SAFE_TEXT.match(c))
        raise SpecError(path, f"character {bad!r} is not allowed in text that reaches generated code",
                        SAFE_TEXT_ALLOWED)
    return x


def choice(x: Any, path: str, choices: Iterable[str]) -> str:
    choices = tuple(choices)
    if not isinstance(x, str) or x not in choices:
        raise SpecError(path, f"unknown value {_show(x)}", ", ".join(choices))
    return x


def identifier(x: Any, path: str, max_chars: int = 48) -> str:
    """A name that reaches generated code: the one rule (:func:`resetfx.core.identifiers.check_identifier`:
    an identifier of C, Verilog, VHDL and Python, no reserved word, no internal Verilog net)."""
    return check_identifier(x, path, max_chars=max_chars)
