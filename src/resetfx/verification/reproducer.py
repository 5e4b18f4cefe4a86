"""Fuzz reproducers: the record of a failing case, and its replay.

Owns the two ends of a reproducer's life:

* :func:`reproducer` / :func:`reproducer_text` turn a failing :class:`FuzzResult` into the JSON
  record a campaign hands to its sink: the IR JSON, the input vector, the design and the seed
  (the format and its keys are :mod:`resetfx.verification.fuzz_load`'s, which reads it back);
* :func:`replay` re-checks a stored reproducer.  The file is data anyone can hand over, so it is
  validated whole by :func:`resetfx.verification.fuzz_load.load_reproducer` before a folder is made
  or a compiler runs.

This module writes no file: the text goes to whoever keeps it (the app's output folder).
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Sequence

from resetfx.fixedpoint import ir as irmod
from resetfx.verification.fuzz_check import FuzzResult, check_design, check_irs, error_text
from resetfx.verification.fuzz_load import REPRODUCER_FORMAT, REPRODUCER_VERSION, load_reproducer


def reproducer(result: FuzzResult, seed: int | None = None, index: int | None = None,
               targets: Sequence[str] = ("c",)) -> dict:
    """The JSON-able record of a failing design.

    Parameters
    ----------
    result : FuzzResult
        The failing case (its IR and input, or its design when the builder itself failed).
    seed, index : int or None
        The campaign seed and the design's index in it (design ``index`` is a function of both).
    targets : sequence of str
        The targets the campaign checked (a replay checks the same ones by default).

    Returns
    -------
    dict
        Every key :data:`resetfx.verification.fuzz_load` expects; ``ir`` and ``ir_digest`` are
        None and ``ir_error`` says why when the IR cannot be written as JSON (the design still
        rebuilds it).
    """
    d = {
        "format": REPRODUCER_FORMAT, "version": REPRODUCER_VERSION, "seed": seed, "index": index,
        "status": result.status, "reason": result.reason, "targets": list(targets),
        "failures": dict(result.failures), "design": result.design.to_dict() if result.design else None,
        "design_text": result.design.describe() if result.design else "",
        "ir_digest": None, "ir": None,
        "n_samples": result.n_samples,
        "input": [int(v) for v in result.vector] if result.vector is not None else None,
    }
    if result.ir is not None:
        try:
            d["ir"] = json.loads(irmod.to_json(result.ir))
            d["ir_digest"] = result.ir.digest()
        except Exception as exc:  # the failure may be the JSON itself; the design still rebuilds it
            d["ir_error"] = error_text(exc)
    return d


def reproducer_text(result: FuzzResult, seed: int | None = None, index: int | None = None,
                    targets: Sequence[str] = ("c",)) -> str:
    """:func:`reproducer` as the text of a reproducer file (sorted keys, one line per value).

    Parameters
    ----------
    result, seed, index, targets
        As for :func:`reproducer`.

    Returns
    -------
    str
        JSON text ending in a newline.
    """
    return json.dumps(reproducer(result, seed, index, targets), indent=1, sort_keys=True) + "\n"


def replay(path: str | Path, targets: Sequence[str] | None = None, workdir=None) -> FuzzResult:
    """Re-check a stored reproducer: its IR on its input.

    Parameters
    ----------
    path : str or Path
        The reproducer file.
    targets : sequence of str or None
        Targets to check (default: those the reproducer names).
    workdir : path or None
        Scratch folder for builds (a temporary one when None).

    Returns
    -------
    FuzzResult
        With the stored design.  The design is rebuilt only when the reproducer has no IR (the
        builder itself failed).

    Raises
    ------
    SpecError
        The file is not a valid reproducer: raised before any folder is made or any compiler runs.
    """
    d = load_reproducer(path)
    targets = tuple(targets) if targets is not None else d["targets"]
    design = d["design"]
    if d["ir"] is None:
        return check_design(design, d["n_samples"] or 20_000, targets, workdir)
    res = check_irs([(d["ir"], d["input"])], targets, workdir)[0]
    return replace(res, design=design)
