"""``resetfx verify``: the generated C, Verilog and VHDL against the emulator, bit for bit.

Owns the verification plan: which vector families drive which target (edge cases, small random
inputs with many resets, full-range random inputs that saturate, sines, ramps and steps sized to keep
the DAC inside its range (:mod:`resetfx.verification.linear_families`), a trigger landed on exact
zero after the states moved, closed-loop error traces from the loop emulator), each family run from
the power-up state in its own simulation, running gcc, Verilator, Icarus and GHDL through
:mod:`resetfx.verification.c_target`, :mod:`resetfx.verification.hdl_target`,
:mod:`resetfx.verification.icarus_target` and :mod:`resetfx.verification.vhdl_target`, and the verdict:
every output sample and every persisting register equal, the Verilog and VHDL latency equal to the
IR's, and no register beyond its proven bound under the
adversary of :mod:`resetfx.verification.range_check` (its tightness per register is kept).  The first mismatch is reported with the inputs
and the states of all sides.  A design with a run-time gain runs every family under a schedule of
gain writes (:func:`resetfx.verification.inputs.gain_write_schedule`: the interval's ends, refused
codes, a write before every sample for a stretch; the family is named "... + gain writes"), on every
target (Icarus and GHDL through the gain-write columns of the portable testbench's vectors), and has
its range proof attacked at every corner of its coefficient codes.  The targets run side by side
(each tool run is its own process; :mod:`resetfx.verification.concurrency`), GHDL first and its
families longest first, and the report does not depend on that order.  It returns data (:class:`VerifyReport`, one :class:`TargetResult` row
per target); its table is :func:`resetfx.reports.verify_report.verification_table`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from resetfx.verification import inputs as vec
from resetfx.verification import linear_families as linear
from resetfx.verification.concurrency import SharedProgress, concurrent_map, default_jobs
from resetfx.verification.range_check import RangeCheck, attack_interval
from resetfx.fixedpoint.ir import ControllerIR

#: Samples per adversarial input of the range check.
RANGE_CHECK_SAMPLES = 20_000
#: ``n`` of :func:`vector_families` for the Icarus row (the portable testbench, a run per family):
#: the edge cases (13 450 samples) and 9 000 of the sized families, 22 450 samples, most of them
#: with the DAC inside its range.  Icarus runs about 4 000 samples/s of the paper's designs on an
#: idle core (1 500 on a loaded one), so the row adds 6 to 15 s to ``resetfx build``.
ICARUS_SAMPLES = 10_000


@dataclass(frozen=True)
class FamilyCount:
    """One vector family as one target ran it: its samples, resets, samples with the DAC at a limit,
    and whether it was bit-exact.  Every family runs from the power-up state."""

    family: str
    ok: bool
    n_samples: int
    n_resets: int
    n_dac_saturations: int

    @property
    def n_unsaturated(self) -> int:
        """Samples with the DAC code strictly inside its range (the linear region)."""
        return self.n_samples - self.n_dac_saturations
#: ``n`` of :func:`vector_families` for the VHDL row by default (at most ``n_verilog``): GHDL 2.0
#: (mcode) simulates numeric_std products bit by bit, about 220 samples per CPU second for the
#: paper's sequence 1 (measured: 113 450 samples in 518 CPU s), so the Verilator row's 100 000
#: would cost 8 CPU minutes per design; ``n_vhdl`` (``--samples-vhdl``) asks for more.
N_VHDL_DEFAULT = 10_000


@dataclass(frozen=True)
class TargetResult:
    """One row of the verification: a target (a build of the C, the Verilog) over its vector families.

    ``n_dac_saturations`` is :func:`resetfx.verification.mismatch.dac_saturations` for every target;
    ``detail`` the target's own description of a failure (empty when bit-exact);
    ``latency_measured`` the HDL's strobe-to-valid latency (None for C); ``families`` the
    per-family counts (each family runs from power-up, in its own simulation).
    """

    target: str
    family: str
    ok: bool
    n_samples: int
    n_resets: int
    n_dac_saturations: int
    detail: str = ""
    latency_measured: int | None = None
    families: tuple[FamilyCount, ...] = ()
    #: The key digest (:func:`resetfx.verification.reuse.row_key`) when the row was not run again
    #: but reused (identical sources, vectors and tool); empty when its tool ran.
    reused: str = ""

    @property
    def n_unsaturated(self) -> int:
        """Samples with the DAC code strictly inside its range."""
        return self.n_samples - self.n_dac_saturations

    @property
    def reuse_note(self) -> str:
        """``"reused: identical sources, vectors and tool (key ...)"`` for a reused row, else empty."""
        from resetfx.verification.reuse import REUSED_NOTE
        return f"{REUSED_NOTE} (key {self.reused})" if self.reused else ""

    def to_dict(self) -> dict:
        """The JSON form of the row."""
        d = {k: v for k, v in self.__dict__.items() if k != "families"}
        d["n_unsaturated"] = self.n_unsaturated
        d["families"] = [{**f.__dict__, "n_unsaturated": f.n_unsaturated} for f in self.families]
        return d


def combine(target: str, counts: Sequence[FamilyCount], details: Sequence[str] = (),
            latency: int | None = None) -> TargetResult:
    """One target's row from its per-family runs: totals, ``ok`` when every family was bit-exact."""
    return TargetResult(target, " + ".join(c.family for c in counts), all(c.ok for c in counts),
                        sum(c.n_samples for c in counts), sum(c.n_resets for c in counts),
                        sum(c.n_dac_saturations for c in counts), "\n".join(d for d in details if d), latency,
                        tuple(counts))


@dataclass(frozen=True)
class VerifyReport:
    """The verdict of :func:`verify_design`: one row per target, in the order they ran."""

    ir_digest: str
    latency_cycles: int
    results: tuple[TargetResult, ...] = ()
    range_checks: tuple[RangeCheck, ...] = ()

    @property
    def ok(self) -> bool:
        """Every target ran and was bit-exact (and the Verilog latency right), and no register
        exceeded its proven bound."""
        return bool(self.results) and all(r.ok for r in self.results) and all(c.holds for c in self.range_checks)

    def to_dict(self) -> dict:
        """The JSON form (``verify.json``)."""
        return {"ok": self.ok, "ir_digest": self.ir_digest, "latency_cycles": self.latency_cycles,
                "results": [r.to_dict() for r in self.results],
                "range_checks": [{"register": c.name, "max_seen_lsb": c.max_seen, "bound_lsb": c.bound,
                                  "tightness": c.tightness, "worst_input": c.worst_input, "holds": c.holds}
                                 for c in self.range_checks]}


#: Shares of the verification length ``n`` per sized family (edge cases and the closed-loop trace
#: come on top); more than half of the compared samples keep the DAC inside its range.
FAMILY_SHARES = {"random small (resets)": 0.2, "random full range (saturation)": 0.15,
                 "sines, linear range": 0.3, "ramps and steps, linear range": 0.15,
                 "trigger to exact zero": 0.05}


def vector_families(ir: ControllerIR, n: int, seed: int = 0, closed_loop: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The input families, name -> error counts, each meant to run from the power-up state: edge
    cases, then ``n`` samples split by :data:`FAMILY_SHARES` (small random inputs with many resets,
    full-range random inputs that saturate, sines, ramps and steps sized to keep the DAC inside its
    range, a trigger landed on exact zero after the states moved), and ``closed_loop`` when given."""
    sizes = {k: max(1000, int(n * f)) for k, f in FAMILY_SHARES.items()}
    fams = {
        "edge cases": vec.edge_cases(ir, seed),
        "random small (resets)": vec.random_small(ir, sizes["random small (resets)"], seed + 1),
        "random full range (saturation)": vec.random_full_range(ir, sizes["random full range (saturation)"], seed + 2),
        "sines, linear range": linear.linear_sines(ir, sizes["sines, linear range"], seed + 3),
        "ramps and steps, linear range": linear.ramps_and_steps(ir, sizes["ramps and steps, linear range"], seed + 4),
        "trigger to exact zero": linear.zero_trigger(ir, sizes["trigger to exact zero"], seed + 5),
    }
    if closed_loop is not None and len(closed_loop):
        fams["closed-loop trace"] = np.asarray(closed_loop, dtype=np.int64)
    return fams


def _gain_writes(ir: ControllerIR, families: dict, seed: int) -> list:
    """A gain-write schedule per family for a design with a run-time gain (None for each otherwise):
    every target of a tunable design is verified while its gain changes."""
    if not ir.coef_registers:
        return [None] * len(families)
    return [vec.gain_write_schedule(ir, len(v), seed + i) for i, v in enumerate(families.values())]


def _c_target(name: str, ir: ControllerIR, families: dict, workdir, sanitize: bool, seed: int = 0,
              progress=None, traces=None) -> TargetResult:
    """The C target over ``families``: one build, one harness run per family (each from power-up),
    with the gain writes of :func:`_gain_writes`; ``progress`` (anything with ``advance(n)``)
    advances by each family's samples; ``traces`` the emulator's runs of the families when the
    caller has them already (else each is run here)."""
    import tempfile
    from pathlib import Path
    from resetfx.toolchain import run as toolrun
    from resetfx.verification.c_target import build_c, verify_build

    tag = "san" if sanitize else "o2"     # both builds share the folder and may run at once

    def runs(folder):
        build = build_c(ir, folder, sanitize)
        counts, details = [], []
        for i, ((fam, v), w) in enumerate(zip(families.items(), _gain_writes(ir, families, seed))):
            r = verify_build(build, v, trace=None if traces is None else traces[i], tag=f"{tag}-f{i}", gain_writes=w)
            _advance(progress, len(v))
            fam = fam if w is None else f"{fam} + gain writes"
            counts.append(FamilyCount(fam, r.ok, r.n_samples, r.n_resets, r.n_dac_saturations))
            details.append("" if r.ok else f"[{fam}] {r.describe()}")
        return combine(name, counts, details)

    if workdir is None:
        with toolrun.temp_dir(Path(tempfile.gettempdir()), "resetfx_c_") as tmp:
            return runs(tmp)
    return runs(Path(workdir))


def _advance(progress, n: int) -> None:
    if progress is not None:
        progress.advance(n)


def _verilator_target(ir: ControllerIR, families: dict, workdir, seed: int = 0, progress=None) -> TargetResult:
    """The Verilog under Verilator over ``families``: one build, one simulation per family, with
    the gain writes of :func:`_gain_writes`; ``progress`` advances once, at the end."""
    from resetfx.verification.hdl_target import verify_verilog_runs
    results = verify_verilog_runs(ir, list(families.values()), workdir, _gain_writes(ir, families, seed))
    counts, details, lats = [], [], set()
    for fam, rv in zip((f if not ir.coef_registers else f"{f} + gain writes" for f in families), results):
        lat = rv.latency_cycles_measured
        ok = rv.ok and lat == ir.latency_cycles
        lats.add(lat)
        counts.append(FamilyCount(fam, ok, rv.n_samples, rv.n_resets, rv.n_dac_saturations))
        details.append("" if ok else f"[{fam}] {rv.describe()}")
    latency = lats.pop() if len(lats) == 1 else max(lats)
    _advance(progress, sum(c.n_samples for c in counts))
    return combine("Verilog (Verilator)", counts, details, latency)


def _icarus_target(ir: ControllerIR, families: dict, workdir, seed: int = 0, progress=None,
                   jobs: int = 1) -> TargetResult:
    """The Verilog under Icarus through the portable testbench over ``families``: a compile and run
    per family (``jobs`` at a time), with the gain writes of :func:`_gain_writes` (carried by the
    vector files)."""
    from resetfx.verification.icarus_target import verify_icarus
    items = [(fam if w is None else f"{fam} + gain writes", v, w)
             for (fam, v), w in zip(families.items(), _gain_writes(ir, families, seed))]

    def one(item):
        fam, v, w = item
        r = verify_icarus(ir, v, workdir, family=fam, gain_writes=w)
        _advance(progress, len(v))
        return r

    counts, details, lats = [], [], set()
    for (fam, _, _), r in zip(items, concurrent_map(one, items, jobs)):
        if r.latency_cycles_measured is not None:
            lats.add(r.latency_cycles_measured)
        counts.append(FamilyCount(fam, r.ok, r.n_samples, r.n_resets, r.n_dac_saturations))
        details.append("" if r.ok else f"[{fam}] {r.describe()}")
    return combine("Verilog (Icarus)", counts, details, max(lats) if lats else None)


def _ghdl_target(ir: ControllerIR, families: dict, workdir, seed: int = 0, progress=None,
                 jobs: int = 1) -> TargetResult:
    """The VHDL under GHDL through the portable testbench over ``families``: one analysis, one
    simulation per family (``jobs`` at a time, the longest first), with the gain writes of
    :func:`_gain_writes` (carried by the vector files, driven by the testbench)."""
    from resetfx.verification.vhdl_target import ENTITY_SAMPLES, verify_vhdl_runs
    names = [f if not ir.coef_registers else f"{f} + gain writes" for f in families]
    vectors, writes = list(families.values()), _gain_writes(ir, families, seed)
    # longest first, so that the last simulation to start is a short one (the report keeps the
    # families' order: the results are put back below)
    order = sorted(range(len(vectors)), key=lambda i: -len(vectors[i]))
    # the delivered entity is a port map of the core the testbench probes: it runs beside the core
    # (its valid and dac_code compared on every sample) for ENTITY_SAMPLES samples of the longest
    # family, not of every family: a second instance doubles GHDL's cost per sample, and the same
    # wiring checked again on other inputs shows nothing new (the core's every register is compared
    # on every sample of every family)
    entity = [ENTITY_SAMPLES if k == 0 else 0 for k in range(len(order))]
    done = verify_vhdl_runs(ir, [vectors[i] for i in order], workdir, entity_samples=entity,
                            gain_writes=[writes[i] for i in order], jobs=jobs,
                            on_done=None if progress is None else progress.advance)
    results = [None] * len(order)
    for k, i in enumerate(order):
        results[i] = done[k]
    counts, details, lats = [], [], set()
    for fam, r in zip(names, results):
        lats.add(r.latency_cycles_measured)
        ok = r.ok and r.latency_cycles_measured == ir.latency_cycles
        counts.append(FamilyCount(fam, ok, r.n_samples, r.n_resets, r.n_dac_saturations))
        details.append("" if ok else f"[{fam}] {r.describe()}")
    return combine("VHDL (GHDL)", counts, details, lats.pop() if len(lats) == 1 else max(lats))


def _reusing(ir: ControllerIR, target: str, families: dict, writes: list, kind: str, go, progress, shared,
             cache) -> TargetResult:
    """One row under reuse (:mod:`resetfx.verification.reuse`): the emulator's runs of its families
    and the key first; a kept record of the key is the row (every count from this run's emulator);
    otherwise the row runs, and is recorded when it passed with exactly those counts."""
    from resetfx.toolchain.identity import IDENTITIES
    from resetfx.verification import reuse as rz
    traces, runs = rz.expected_runs(ir, families, writes)
    latency = None if kind.startswith("c") else ir.latency_cycles
    key = rz.row_key(target, ir, families, writes, traces, IDENTITIES[kind]())
    return reuse_or_run(key, target, runs, latency, lambda: go(families, progress, traces), shared, cache)


def reuse_or_run(key: str, target: str, runs: Sequence, latency: int | None, go, shared=None,
                 cache=None) -> TargetResult:
    """A row under reuse (:mod:`resetfx.verification.reuse`), once its key and the emulator's counts
    are known: a kept record of the key is the row (every count from this run's emulator);
    otherwise ``go()`` runs it, and it is recorded when it passed with exactly those counts.

    Parameters
    ----------
    key : str
        The row's key.
    target : str
        Its name.
    runs : sequence of FamilyRun
        The emulator's counts of its families.
    latency : int or None
        The latency a passing row measures (None for rows that measure none).
    go : callable
        Runs the row's tool: ``go() -> TargetResult``.
    shared : Progress, optional
        Told the reused row's samples.
    cache : Path, optional
        The records' HDL cache.

    Returns
    -------
    TargetResult
        ``reused`` set to the key when it was reused.
    """
    from resetfx.verification import reuse as rz
    hit = rz.lookup(key, target, runs, latency, cache)
    if hit is not None:
        if shared is not None:
            shared.advance(sum(r.n_samples for r in runs), f"{target}: {rz.REUSED_NOTE} (key {key[:16]})")
        counts = [FamilyCount(r.family, True, r.n_samples, r.n_resets, r.n_dac_saturations) for r in runs]
        return dataclasses.replace(combine(target, counts, (), latency), reused=key)
    res = go()
    ran = [(c.family, c.n_samples, c.n_resets, c.n_dac_saturations) for c in res.families]
    if res.ok and res.latency_measured == latency and ran == [(r.family, r.n_samples, r.n_resets,
                                                              r.n_dac_saturations) for r in runs]:
        rz.record(key, target, runs, latency, cache)
    return res


def verify_design(ir: ControllerIR, n_c: int = 1_000_000, n_verilog: int = 100_000, verilog: bool = True,
                  closed_loop: np.ndarray | None = None, workdir=None, seed: int = 0, progress=None,
                  icarus: bool = False, vhdl: bool = False, n_vhdl: int | None = None,
                  jobs: int | None = None, reuse: bool = False, reuse_cache=None,
                  hdl_workdir=None) -> VerifyReport:
    """Verify the C (``-O2`` and sanitizer builds) and, if ``verilog``, the Verilog of ``ir`` (and its
    VHDL if ``vhdl``), each over the vector families of :func:`vector_families`, every family from the
    power-up state.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    n_c, n_verilog : int
        Samples of the sized families per target (checked against the budgets first).
    verilog : bool
        Also simulate the Verilog.
    icarus : bool
        Also run the portable testbench under Icarus Verilog (:data:`ICARUS_SAMPLES`).
    vhdl : bool
        Also simulate the VHDL under GHDL (``resetfx verify`` and ``build`` turn it on when GHDL is
        found, unless ``--no-vhdl``; off here so that API callers do not pay GHDL's minutes unasked).
    n_vhdl : int, optional
        ``n`` of the VHDL row's families (default ``min(n_verilog, N_VHDL_DEFAULT)``).
    closed_loop : np.ndarray, optional
        Error counts of a closed-loop run, one more vector family.
    workdir : str or Path, optional
        Tool work folder (builds, harness I/O).
    hdl_workdir : str or Path, optional
        The Verilator, Icarus and GHDL rows' work folder (default ``workdir``).  Their builds are
        content-keyed and sealed and each simulation runs in a folder of its own, so the shared HDL
        cache (:func:`resetfx.toolchain.hdl_work.default_workdir`) may hold them for every output
        folder (``resetfx build`` passes it; ``verify`` keeps every build in its ``-o`` folder); the C
        harnesses stay in ``workdir``.
    seed : int
        Seed of the random families.
    progress : Progress, optional
        One task of its running phase for every target together, advanced by the samples of each
        family as it finishes (Verilator runs every family in one call: advanced once, at its end).
    jobs : int, optional
        Tool processes running at once (default :func:`resetfx.verification.concurrency.default_jobs`,
        the CPUs this process may use).  The targets run side by side, and Icarus's and GHDL's
        families too (the longest first); 1 runs everything one after another.  The report is the
        same whatever ``jobs`` is: rows in the order C, sanitizer C, Verilator, Icarus, GHDL, and
        every family in its row's order.
    reuse : bool
        Report a row as passed without running its tool when a row with the same key passed before
        (:mod:`resetfx.verification.reuse`: identical sources, vectors, expected outputs and tool;
        the emulator runs every time, for the key).  Such a row says so (``reused``: its key).  A
        row that runs and passes is recorded.  Off by default (``resetfx build`` turns it on,
        ``--reverify`` off).
    reuse_cache : Path, optional
        Where the records are (default: the shared HDL cache, ``$RESETFX_HDL_CACHE``).

    Returns
    -------
    VerifyReport
        One row per target; a mismatch is a row with ``ok`` False, not an exception.
    """
    from resetfx.core.budget import MAX_VERIFY_SAMPLES_C, MAX_VERIFY_SAMPLES_VERILOG, check_verify
    # the lengths size every vector and trace below: checked (and refused with one line) first
    n_states = len(ir.state_registers)
    n_c = check_verify("experiments.verify_samples_c", n_c, MAX_VERIFY_SAMPLES_C, n_states)
    if verilog:
        n_verilog = check_verify("experiments.verify_samples_verilog", n_verilog, MAX_VERIFY_SAMPLES_VERILOG, n_states)
    if vhdl:
        n_vhdl = min(n_verilog, N_VHDL_DEFAULT) if n_vhdl is None else n_vhdl
        n_vhdl = check_verify("--samples-vhdl", n_vhdl, MAX_VERIFY_SAMPLES_VERILOG, n_states)
    jobs = default_jobs() if jobs is None else max(1, int(jobs))
    hdl_dir = workdir if hdl_workdir is None else hdl_workdir
    # every row's vectors first (cheap, and deterministic: they do not depend on the order rows run in)
    # (target, families, the seed of its gain writes, its tool kind, run(families, progress, traces))
    rows: list[tuple[str, dict, int, str, object]] = []
    fams = vector_families(ir, n_c, seed, closed_loop)
    rows.append(("C (gcc -O2)", fams, seed, "c",
                 lambda f, p, t: _c_target("C (gcc -O2)", ir, f, workdir, False, seed, p, t)))
    san = {"edge cases": vec.edge_cases(ir, seed), "random small (resets)": vec.random_small(ir, 50_000, seed + 5),
           "sines, linear range": linear.linear_sines(ir, 20_000, seed + 6)}
    rows.append(("C (UBSan+ASan)", san, seed + 20, "c-sanitize",
                 lambda f, p, t: _c_target("C (UBSan+ASan)", ir, f, workdir, True, seed + 20, p, t)))
    if verilog:
        fams = vector_families(ir, n_verilog, seed + 10, None if closed_loop is None else closed_loop[: n_verilog // 2])
        rows.append(("Verilog (Verilator)", fams, seed + 10, "verilator",
                     lambda f, p, t: _verilator_target(ir, f, hdl_dir, seed + 10, p)))
    if icarus:
        fams = vector_families(ir, ICARUS_SAMPLES, seed + 20)
        rows.append(("Verilog (Icarus)", fams, seed + 20, "icarus",
                     lambda f, p, t: _icarus_target(ir, f, hdl_dir, seed + 20, p, jobs)))
    if vhdl:
        fams = vector_families(ir, n_vhdl, seed + 30, None if closed_loop is None else closed_loop[: n_vhdl // 2])
        rows.append(("VHDL (GHDL)", fams, seed + 30, "ghdl",
                     lambda f, p, t: _ghdl_target(ir, f, hdl_dir, seed + 30, p, jobs)))

    total = sum(len(v) for _, f, _, _, _ in rows for v in f.values())
    # one bar for every target's samples; it names the target heard from last
    shared = SharedProgress(progress, rows[0][0], total, "samples") if progress is not None else None
    # each row in its own thread (its tools are separate processes); GHDL, the slowest per sample,
    # starts first; the range attack (Python) runs beside them
    pieces = [("rows", i) for i in sorted(range(len(rows)), key=lambda i: rows[i][0] != "VHDL (GHDL)")]
    pieces.append(("range", None))

    def run(piece):
        kind, i = piece
        if kind == "range":
            return attack_interval(ir, RANGE_CHECK_SAMPLES, seed)
        target, f, row_seed, kind, go = rows[i]
        p = None if shared is None else shared.for_target(target)
        if not reuse:
            return go(f, p, None)
        return _reusing(ir, target, f, _gain_writes(ir, f, row_seed), kind, go, p, shared, reuse_cache)

    out = concurrent_map(run, pieces, len(pieces) if jobs > 1 else 1)
    results = {piece: r for piece, r in zip(pieces, out)}
    return VerifyReport(ir.digest(), ir.latency_cycles, tuple(results[("rows", i)] for i in range(len(rows))),
                        results[("range", None)])
