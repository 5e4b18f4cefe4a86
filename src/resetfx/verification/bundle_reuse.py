"""Reuse of a bundle's verified rows: the canonical text of a bundle, its rows' keys and the emulator's counts.

Owns what :mod:`resetfx.verification.reuse` needs to keep and recognise a passing row of a bundle
(:mod:`resetfx.verification.bundle_plan`): :func:`bundle_text` (the bundle as the generated code
sees it: its name, select width, inactive policy, and each member's name, label and IR text),
:func:`bundle_runs` (the bundle emulator's run of every family, states recorded, and the counts a
row reports) and :func:`bundle_row_key` (the digest of the target, the bundle, the tool, and every
family's errors, select schedule, DAC codes, latencies and every member's registers).  The Icarus
row, which runs each member's own testbench, is keyed by :func:`members_row_key`.  The rule is the
single design's: the emulator runs every time, a record is trusted only when its bytes are what
this run would write, and only a passing row is kept.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from resetfx.emulation.bundle import BundleTrace, run_bundle
from resetfx.fixedpoint.bundle import ControllerBundle
from resetfx.fixedpoint.ir import to_text
from resetfx.verification.mismatch import dac_saturations
from resetfx.verification.reuse import FamilyRun, digest, row_key

__all__ = ["bundle_text", "bundle_runs", "bundle_row_key", "members_row_key"]


def bundle_text(bundle: ControllerBundle) -> str:
    """The canonical text of ``bundle``: every property its generated code depends on.

    Returns
    -------
    str
    """
    lines = [f"bundle {bundle.name}", f"select_bits {bundle.select_bits}", f"inactive {bundle.inactive}"]
    for ir, name, label in zip(bundle.members, bundle.member_names, bundle.labels):
        lines += [f"member {name} {label!r}", to_text(ir)]
    return "\n".join(lines)


def bundle_runs(bundle: ControllerBundle, families: dict) -> tuple[list[BundleTrace], list[FamilyRun]]:
    """The bundle emulator's run of every family (states recorded) and the counts of each.

    Parameters
    ----------
    bundle : ControllerBundle
        The bundle.
    families : dict of str to (errors, select)
        The row's families.

    Returns
    -------
    traces : list of BundleTrace
    runs : list of FamilyRun
        Named as the row names its families.
    """
    traces, runs = [], []
    for name, (e, sel) in families.items():
        tr = run_bundle(bundle, e, sel, record_states=True)
        traces.append(tr)
        runs.append(FamilyRun(name, int(len(e)), int(tr.resets.sum()), int(dac_saturations(bundle.members[0], tr.dac))))
    return traces, runs


def bundle_row_key(target: str, bundle: ControllerBundle, families: dict, traces: Sequence[BundleTrace],
                   tool: Sequence[str]) -> str:
    """The key of a bundle row (module docstring).

    Parameters
    ----------
    target : str
        The row's name.
    bundle : ControllerBundle
        The bundle.
    families : dict of str to (errors, select)
        The row's families.
    traces : sequence of BundleTrace
        :func:`bundle_runs` of them.
    tool : sequence of str
        The tool's identity (:mod:`resetfx.toolchain.identity`).

    Returns
    -------
    str
        SHA-256 hex digest.
    """
    fams = []
    for (name, (e, sel)), tr in zip(families.items(), traces):
        fams.append((name, "none", (e, sel, tr.dac, tr.latency, tr.member, *tr.states)))
    return digest(target, bundle_text(bundle), tool, fams)


def members_row_key(target: str, bundle: ControllerBundle, families: Sequence[tuple[str, np.ndarray]], traces,
                    tool: Sequence[str]) -> str:
    """The key of a row that runs each member alone (the Icarus row: ``<member>: <family>``).

    Parameters
    ----------
    target : str
        The row's name.
    bundle : ControllerBundle
        The bundle (its text names every member's IR).
    families : sequence of (str, ndarray)
        Each family's name and error counts, in the row's order.
    traces : sequence of ControllerTrace
        The member's emulator run of each (states recorded).
    tool : sequence of str
        The tool's identity.

    Returns
    -------
    str
        SHA-256 hex digest.
    """
    fams = dict(families)          # the names are unique: "<member>: <family>"
    return row_key(target, bundle.members[0], fams, [None] * len(fams), traces, tool, subject=bundle_text(bundle))
