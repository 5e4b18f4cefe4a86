"""``resetfx verify`` of a bundle: select schedules, and the C and Verilog bundles against the emulator.

Owns the select schedules a bundle is verified with (:func:`select_schedule`: long stays in every
member, a switch at every sample for a stretch, a switch every few samples, repeated values that
are no switch, and -- when the select port can name more values than there are members -- the
values past the last member), the vectors (:func:`bundle_vectors`: each error family of
:mod:`resetfx.verification.plan` with its own schedule), and the plan (:func:`verify_bundle`): the C
bundle (``-O2`` and UBSan+ASan), the Verilog bundle under Verilator, and each member's range proof
under attack (a bundle gives a member an input sequence like any other, or restarts it from its
initial values, so the members' proven bounds still hold).  It returns the same
:class:`~resetfx.verification.plan.VerifyReport` rows a single design's verification does.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from resetfx.fixedpoint.bundle import ControllerBundle
from resetfx.verification import inputs as vec
from resetfx.verification import linear_families as linear
from resetfx.verification import bundle_reuse as breuse
from resetfx.verification.plan import (ICARUS_SAMPLES, N_VHDL_DEFAULT, RANGE_CHECK_SAMPLES, FamilyCount, TargetResult,
                                       VerifyReport, combine, reuse_or_run, vector_families)
from resetfx.verification.range_check import attack

__all__ = ["select_schedule", "bundle_families", "bundle_vectors", "verify_bundle"]


def select_schedule(bundle: ControllerBundle, n: int, seed: int = 0) -> np.ndarray:
    """Select values for ``n`` samples that switch in every way the bundle must survive.

    In order, each part a share of ``n``: every member for a long stay (each in turn, then back to
    the first: 40 %); a switch at every sample (round robin, then a random other member each
    sample: 20 %); a random member every 2 to 9 samples (30 %); random values over the whole select
    range, repeats and values past the last member included (the rest).  Every member is visited
    whenever ``n >= 4 * n_members``.

    Parameters
    ----------
    bundle : ControllerBundle
        The bundle (members, select width).
    n : int
        Samples.
    seed : int
        Seed of the random parts.

    Returns
    -------
    np.ndarray
        ``n`` int64 select values in ``0 .. 2**select_bits - 1``.
    """
    rng = np.random.default_rng(seed)
    k = bundle.n_members
    top = 1 << bundle.select_bits
    parts = []
    stay = max(1, int(0.4 * n) // (k + 1))
    parts += [np.full(stay, j) for j in [*range(k), 0]]
    each = max(1, int(0.2 * n))
    parts.append(np.arange(each // 2) % k)
    other = [int(rng.integers(0, k))]
    for _ in range(each - each // 2 - 1):
        other.append((other[-1] + int(rng.integers(1, k))) % k)     # never the same member twice
    parts.append(np.array(other))
    few, total = [], 0
    while total < int(0.3 * n):
        run = int(rng.integers(2, 10))
        few.append(np.full(run, int(rng.integers(0, k))))
        total += run
    parts += few
    used = sum(p.size for p in parts)
    parts.append(rng.integers(0, top, max(0, n - used)))
    return np.concatenate(parts)[:n].astype(np.int64)


def bundle_families(bundle: ControllerBundle, n: int, seed: int = 0,
                    closed_loop: np.ndarray | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The verification families of a single design (:func:`resetfx.verification.plan.vector_families`:
    edge cases, random small and full-range inputs, sines, ramps and steps in the linear range, a
    trigger landed on exact zero, the closed-loop trace when given), each with its own
    :func:`select_schedule`; each is meant to run from the power-up state.

    Parameters
    ----------
    bundle : ControllerBundle
        The bundle (its first member sizes the families: every member shares its input format).
    n : int
        Samples of the sized families.
    seed : int
        Seed.
    closed_loop : np.ndarray, optional
        Error counts of a closed-loop run.

    Returns
    -------
    dict of str to (errors, select)
        Family name -> int64 arrays of equal lengths.
    """
    fams = vector_families(bundle.members[0], n, seed, closed_loop)
    return {name: (e, select_schedule(bundle, e.size, seed + 10 + i)) for i, (name, e) in enumerate(fams.items())}


def bundle_vectors(bundle: ControllerBundle, n: int, seed: int = 0,
                   closed_loop: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The families of :func:`bundle_families` end to end, as one run (errors, select).

    Parameters
    ----------
    bundle : ControllerBundle
        The bundle.
    n : int
        Samples of the sized families.
    seed : int
        Seed.
    closed_loop : np.ndarray, optional
        Error counts of a closed-loop run.

    Returns
    -------
    errors, select : np.ndarray
        int64, of equal lengths.
    """
    fams = list(bundle_families(bundle, n, seed, closed_loop).values())
    return np.concatenate([e for e, _ in fams]).astype(np.int64), np.concatenate([s for _, s in fams])


def _row(name: str, families: dict, results) -> TargetResult:
    """One target's row from its per-family runs."""
    counts = [FamilyCount(fam, r.ok, r.n_samples, r.n_resets, r.n_dac_saturations) for fam, r in zip(families, results)]
    return combine(name, counts, ["" if r.ok else f"[{fam}] {r.describe()}" for fam, r in zip(families, results)])


def _tell(progress, target: str) -> None:
    """``target`` starts (a task of ``progress``'s running phase; a bundle target runs every family in one call)."""
    if progress is not None:
        progress.task(target, 1, "targets")


def _reused(reuse: bool, cache, target: str, kind: str, key_and_runs, go) -> TargetResult:
    """``go()``, or under ``reuse`` the row kept under its key (:func:`resetfx.verification.plan.reuse_or_run`);
    ``key_and_runs(tool)`` gives the key and the emulator's counts for the tool's identity."""
    if not reuse:
        return go()
    from resetfx.toolchain.identity import IDENTITIES
    key, runs = key_and_runs(IDENTITIES[kind]())
    return reuse_or_run(key, target, runs, None, go, None, cache)


def _bundle_key(target: str, bundle: ControllerBundle, fams: dict):
    def key_and_runs(tool):
        traces, runs = breuse.bundle_runs(bundle, fams)
        return breuse.bundle_row_key(target, bundle, fams, traces, tool), runs
    return key_and_runs


def verify_bundle(bundle: ControllerBundle, n_c: int = 1_000_000, n_verilog: int = 100_000, verilog: bool = True,
                  closed_loop: np.ndarray | None = None, workdir=None, seed: int = 0, progress=None,
                  icarus: bool = False, reuse: bool = False, reuse_cache=None, hdl_workdir=None, vhdl: bool = False,
                  n_vhdl: int | None = None, jobs: int | None = None) -> VerifyReport:
    """Verify the C bundle (``-O2`` and sanitizer builds) and, if ``verilog``, the Verilog bundle,
    each over :func:`bundle_families`, every family from the power-up state (one build per target).

    Parameters
    ----------
    bundle : ControllerBundle
        The bundle.
    n_c, n_verilog : int
        Samples of the sized families per target (checked against the budgets first).
    verilog : bool
        Also simulate the Verilog.
    closed_loop : np.ndarray, optional
        Error counts of a closed-loop run, one more family.
    workdir : str or Path, optional
        Tool work folder.
    seed : int
        Seed of the random families and schedules.
    progress : Progress, optional
        Each target is named as a task of its running phase when it starts.
    icarus : bool
        Also run each member's portable testbench under Icarus Verilog (the members' modules are the
        bundle's, byte for byte; the wrapper itself is simulated by Verilator only): one
        ``"Verilog (Icarus)"`` row whose families are named ``<member>: <family>`` (the edge cases
        for the first member only).
    reuse : bool
        Report a row whose sources, vectors, expected outputs and tool passed before as passed,
        without running its tool (:mod:`resetfx.verification.bundle_reuse`; ``resetfx build`` does
        unless ``--reverify``).
    reuse_cache : Path, optional
        Where the records are (default: the shared HDL cache).
    hdl_workdir : str or Path, optional
        The Verilator, Icarus and GHDL rows' work folder (default ``workdir``; ``resetfx build``
        passes the shared HDL cache, whose builds are content-keyed and sealed).
    vhdl : bool
        Also simulate the VHDL bundle under GHDL (a ``"VHDL bundle (GHDL)"`` row over
        :func:`bundle_families` of ``n_vhdl``; ``resetfx verify`` and ``build`` turn it on when GHDL
        is found, unless ``--no-vhdl``).
    n_vhdl : int, optional
        ``n`` of the VHDL row's families (default ``min(n_verilog, N_VHDL_DEFAULT)``).
    jobs : int, optional
        GHDL simulations at once (default :func:`resetfx.verification.concurrency.default_jobs`).

    Returns
    -------
    VerifyReport
        ``ir_digest`` is the bundle digest, ``latency_cycles`` the longest member latency; one row
        per target (the Verilog row fails when any sample's latency is not its member's), and every
        member's range checks (named ``<member>.<register>``).
    """
    from pathlib import Path

    from resetfx.core.budget import MAX_VERIFY_SAMPLES_C, MAX_VERIFY_SAMPLES_VERILOG, check_verify
    from resetfx.verification.bundle_target import verify_bundle_c_runs, verify_bundle_verilog_runs
    n_states = sum(len(ir.state_registers) for ir in bundle.members)
    n_c = check_verify("experiments.verify_samples_c", n_c, MAX_VERIFY_SAMPLES_C, n_states)
    if verilog:
        n_verilog = check_verify("experiments.verify_samples_verilog", n_verilog, MAX_VERIFY_SAMPLES_VERILOG, n_states)
    if vhdl:        # checked before any tool runs, as the others
        n_h = min(n_verilog, N_VHDL_DEFAULT) if n_vhdl is None else n_vhdl
        n_h = check_verify("--samples-vhdl", n_h, MAX_VERIFY_SAMPLES_VERILOG, n_states)
    hdl = workdir if hdl_workdir is None else hdl_workdir
    rows = []
    cdir = None if workdir is None else Path(workdir) / "c_bundle"

    def add(target: str, kind: str, fams: dict, runs) -> None:
        # one row: named to the progress, reused or run (``runs(families)``: the per-family results)
        _tell(progress, target)
        rows.append(_reused(reuse, reuse_cache, target, kind, _bundle_key(target, bundle, fams),
                            lambda: _row(target, fams, runs(list(fams.values())))))

    def hdl_families(n: int, seed_offset: int) -> dict:
        # an HDL row's families: half its length of the closed-loop trace
        cl = None if closed_loop is None else closed_loop[: n // 2]
        return bundle_families(bundle, n, seed + seed_offset, cl)

    add("C bundle (gcc -O2)", "c", bundle_families(bundle, n_c, seed, closed_loop),
        lambda runs: verify_bundle_c_runs(bundle, runs, cdir))
    ir = bundle.members[0]
    san = {"edge cases": vec.edge_cases(ir, seed), "random small (resets)": vec.random_small(ir, 20_000, seed + 5),
           "sines, linear range": linear.linear_sines(ir, 10_000, seed + 6)}
    san = {k: (e, select_schedule(bundle, e.size, seed + 30 + i)) for i, (k, e) in enumerate(san.items())}
    add("C bundle (UBSan+ASan)", "c-sanitize", san, lambda runs: verify_bundle_c_runs(bundle, runs, cdir, sanitize=True))
    if verilog:
        # the latency of every sample is compared with its member's (a wrong one fails the family)
        add("Verilog bundle (Verilator)", "verilator", hdl_families(n_verilog, 20),
            lambda runs: verify_bundle_verilog_runs(bundle, runs, hdl))
    if icarus:
        _tell(progress, "members under Icarus")
        rows.append(_icarus_row(bundle, seed, hdl, reuse, reuse_cache))
    if vhdl:
        add("VHDL bundle (GHDL)", "ghdl", hdl_families(n_h, 50), lambda runs: _vhdl_runs(bundle, runs, hdl, jobs))
    checks = []
    _tell(progress, "range proofs attacked")
    for ir, m in zip(bundle.members, bundle.member_names):
        checks += [dataclasses.replace(c, name=f"{m}.{c.name}") for c in attack(ir, RANGE_CHECK_SAMPLES, seed)]
    return VerifyReport(bundle.digest(), max(bundle.latencies), tuple(rows), tuple(checks))


def _icarus_row(bundle: ControllerBundle, seed: int, workdir, reuse: bool, cache) -> TargetResult:
    """The ``"Verilog (Icarus)"`` row: each member's portable testbench (see :func:`verify_bundle`)."""
    from resetfx.verification.icarus_target import verify_icarus
    from resetfx.verification.reuse import expected_runs
    per_member = []                           # (member IR, its families named "<member>: <family>")
    for i, (ir, m) in enumerate(zip(bundle.members, bundle.member_names)):
        fams = vector_families(ir, ICARUS_SAMPLES, seed + 40)
        if i:
            # the edge cases (mostly at the DAC limits) once, for the first member: the members
            # share the input and DAC formats, and the Verilator rows drive every member with them
            del fams["edge cases"]
        per_member.append((ir, {f"{m}: {fam}": v for fam, v in fams.items()}))

    def go() -> TargetResult:
        counts, details = [], []
        for ir, fams in per_member:
            for fam, v in fams.items():
                r = verify_icarus(ir, v, workdir, family=fam)
                counts.append(FamilyCount(fam, r.ok, r.n_samples, r.n_resets, r.n_dac_saturations))
                details.append("" if r.ok else f"[{fam}] {r.describe()}")
        return combine("Verilog (Icarus)", counts, details)

    def key_and_runs(tool):
        named, traces, runs = [], [], []
        for ir, fams in per_member:
            tr, rn = expected_runs(ir, fams, [None] * len(fams))
            named += list(fams.items())
            traces += tr
            runs += rn
        return breuse.members_row_key("Verilog (Icarus)", bundle, named, traces, tool), runs
    return _reused(reuse, cache, "Verilog (Icarus)", "icarus", key_and_runs, go)


def _vhdl_runs(bundle: ControllerBundle, runs: list, workdir, jobs: int | None) -> list:
    """The GHDL row's results: one simulation per ``(errors, select)`` run (each from reset), the
    longest first, ``jobs`` at once (the first analyses the library; GHDL's analysis is
    content-keyed and sealed, so the others reuse it)."""
    from resetfx.verification.bundle_vhdl_target import verify_bundle_vhdl
    from resetfx.verification.concurrency import concurrent_map, default_jobs
    order = sorted(range(len(runs)), key=lambda i: -len(runs[i][0]))
    first, rest = order[0], order[1:]
    done = {first: verify_bundle_vhdl(bundle, *runs[first], workdir)}
    for i, r in zip(rest, concurrent_map(lambda i: verify_bundle_vhdl(bundle, *runs[i], workdir), rest,
                                         default_jobs() if jobs is None else max(1, int(jobs)))):
        done[i] = r
    return [done[i] for i in range(len(runs))]
