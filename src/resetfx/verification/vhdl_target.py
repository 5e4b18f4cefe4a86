"""Bit-exact verification of the generated VHDL against the IR emulator, simulated with GHDL.

Owns what the VHDL simulation is and what its output means.  :func:`verify_vhdl_many` renders each
controller's VHDL (:func:`resetfx.codegen.vhdl_lang.render_vhdl`) and its portable self-checking
testbench (:func:`render_vhdl_testbench`, ``templates/vhdl/tb_portable.vhd.j2``), writes the vector
file of the emulator's run (:func:`resetfx.verification.vectors.vector_file`: stimulus, DAC code and
every persisting register per sample), has GHDL analyse everything once (warnings as errors) and run
each testbench, and reads the testbench's verdict line:

* ``PASS <n> samples``: every sample's latency (rising edges from the strobe edge, counted as 1,
  until valid is seen high) equals ``ir.latency_cycles``, and the DAC code and every persisting
  register equal the emulator's, bit for bit;
* ``FAIL sample <k>: <field> = <got>, expected <want>``: the first difference, turned into a
  :class:`resetfx.verification.mismatch.Mismatch` (target ``"VHDL"``) with the emulator's values of
  that sample and the inputs before it.

The comparison itself runs inside the simulator (so the same testbench proves the same thing in
xsim or Questa); Python checks that the verdict covers every sample.  Several controllers share one
GHDL analysis (one ``ghdl -a`` of every file; each testbench then runs on its own): analysis costs
about a second per design, simulation about 1 to 5 ms per sample (GHDL's numeric_std products).
"""
from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from resetfx.codegen.vhdl_lang import TB_SUFFIX, render_vhdl
from resetfx.codegen.vhdl_tb import tb_context
from resetfx.core.errors import SpecError
from resetfx.core.templates import render
from resetfx.emulation import emulate
from resetfx.emulation.gain_writes import gain_writes as gain_writes_of
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.toolchain import ghdl
from resetfx.toolchain import run as toolrun
from resetfx.toolchain.hdl_work import work_folder
from resetfx.verification.concurrency import concurrent_map
from resetfx.verification.mismatch import HISTORY, Mismatch, dac_saturations, format_mismatch, split_cases
from resetfx.verification.tb_verdict import parse_verdict
from resetfx.verification.vectors import gain_write_slots, vector_columns, vector_file

__all__ = ["VhdlVerifyResult", "render_vhdl_testbench", "verify_vhdl", "verify_vhdl_many", "verify_vhdl_runs",
           "ENTITY_SAMPLES"]

#: Samples for which the delivered entity runs beside its core in :func:`verify_vhdl_many` (the
#: core's registers are compared on every sample; the entity is a port map of it, and checking
#: its outputs on every sample would double GHDL's time for nothing the core run does not show).
ENTITY_SAMPLES = 2_000

@dataclass(frozen=True)
class VhdlVerifyResult:
    """Outcome of one controller's GHDL run against the emulator.

    ``latency_cycles_measured``: the testbench checks every sample's latency against the IR's, so
    it is ``ir.latency_cycles`` unless the first failure is the latency (then the measured value,
    -1 for a time-out).  ``n_resets`` and ``n_dac_saturations`` come from the emulator run (equal
    to the VHDL's when ``ok``).  ``verdict`` is the testbench's PASS or FAIL line.
    """

    ok: bool
    module: str
    ir_digest: str
    n_samples: int
    n_resets: int
    n_dac_saturations: int
    latency_cycles_expected: int
    latency_cycles_measured: int
    first_mismatch: Mismatch | None
    verdict: str
    library: str = ""
    cached: bool = False
    analyse_seconds: float = 0.0
    sim_seconds: float = 0.0

    @property
    def samples_per_second(self) -> float:
        """Simulated samples per second of wall time (0 when not measured)."""
        return self.n_samples / self.sim_seconds if self.sim_seconds > 0 else 0.0

    def describe(self) -> str:
        """Verdict, latency, counts and times; the first mismatch's text when there is one."""
        head = "PASS" if self.ok else "FAIL"
        lines = [f"{head}: VHDL {self.module} (IR {self.ir_digest}) vs emulator under GHDL, {self.n_samples} samples, "
                 f"{self.n_resets} resets, {self.n_dac_saturations} DAC saturations",
                 f"  latency: measured {self.latency_cycles_measured} cycles, IR latency_cycles {self.latency_cycles_expected}",
                 f"  testbench: {self.verdict}",
                 f"  analysis: {self.library} ({'cached' if self.cached else f'{self.analyse_seconds:.1f} s'}), "
                 f"simulation {self.sim_seconds:.1f} s ({self.samples_per_second:.0f} samples/s)"]
        if self.first_mismatch is not None:
            lines.append(format_mismatch(self.first_mismatch, indent="  "))
        return "\n".join(lines)


def render_vhdl_testbench(ir: ControllerIR, name: str | None = None, vector_file: str | None = None,
                          columns=None) -> dict[str, str]:
    """The portable self-checking testbench of ``ir``'s VHDL entity ``name``.

    Parameters
    ----------
    ir : ControllerIR
        The controller (its vector columns fix the testbench's fields).
    name : str, optional
        The entity name (default: the IR's name); the testbench entity is ``<name>_tb``.
    vector_file : str, optional
        Default of the testbench's ``vector_file`` generic (default ``"<name>_vectors.hex"``,
        relative to the simulator's working folder).
    columns : sequence, optional
        The vector file's columns (default :func:`resetfx.verification.vectors.vector_columns` of
        ``ir``: one gain-write slot per run-time gain).

    Returns
    -------
    dict of str to str
        ``{"<name>_tb.vhd": text}``, byte-reproducible.
    """
    name = ir.name if name is None else name
    vf = f"{name}_vectors.hex" if vector_file is None else vector_file
    ctx = tb_context(ir, name, vector_columns(ir) if columns is None else columns, vf)
    return {f"{ctx['tb']}.vhd": render("vhdl/tb_portable.vhd.j2", ctx)}


def _int_or_text(text: str):
    try:
        return int(text)
    except ValueError:
        return text


def _unique_modules(irs: Sequence[ControllerIR]) -> list[str]:
    """Entity names for one shared library: ir.name, suffixed by the IR digest where names repeat."""
    used: set[str] = set()
    out = []
    for i, ir in enumerate(irs):
        name = ir.name
        if name.lower() in used:
            name = f"{ir.name}_{ir.digest()[:8]}"
        if name.lower() in used:
            name = f"{ir.name}_{ir.digest()[:8]}_{i}"
        used.add(name.lower())
        out.append(name)
    return out


def _result(ir: ControllerIR, module: str, e: np.ndarray, trace: emulate.ControllerTrace, output: str,
            returncode: int) -> VhdlVerifyResult:
    L, n = ir.latency_cycles, int(e.shape[0])
    v = parse_verdict(output, returncode, n)       # the one reading of a portable testbench's verdict
    fm, measured = None, L
    if not v.ok:
        if v.sample is not None:
            k, fields, got = v.sample, (v.field,), {v.field: _int_or_text(v.got)}
            if v.field == "latency":
                g = _int_or_text(v.got)
                measured = g if isinstance(g, int) else -1      # "timeout": valid never came
        else:
            k, fields, got = (v.n_passed or 0), (f"missing ({v.line})",), {}
        k = max(0, min(k, n - 1))
        expected = {"latency": L, "dac_code": int(trace.dac[k])}
        expected.update({name: int(x) for name, x in zip(trace.state_names, trace.states[k])})
        fm = Mismatch(target="VHDL", sample=k, input=int(e[k]), fields=fields, expected=expected, got=got,
                      history=tuple(int(x) for x in e[max(0, k - HISTORY):k]),
                      notes=() if v.sample is not None else (f"simulator output: {output.strip()[-300:]}",))
    return VhdlVerifyResult(ok=v.ok, module=module, ir_digest=ir.digest(), n_samples=n,
                            n_resets=int(trace.resets.sum()), n_dac_saturations=dac_saturations(ir, trace.dac),
                            latency_cycles_expected=L, latency_cycles_measured=measured, first_mismatch=fm,
                            verdict=v.line)


def verify_vhdl_many(cases: Sequence, workdir=None, entity_samples: int | Sequence[int] = ENTITY_SAMPLES,
                     timeout: float = 3600.0, jobs: int = 1,
                     on_done: Callable[[int], None] | None = None) -> list[VhdlVerifyResult]:
    """Verify several controllers' VHDL with ONE GHDL analysis.

    Parameters
    ----------
    cases : sequence
        ``(ir, vectors)``, ``(ir, vectors, sources)`` or ``(ir, vectors, sources, gain_writes)``;
        ``sources`` (or None) replaces the rendered VHDL (``{"<name>.vhd": text}`` with entities
        ``<name>`` and ``<name>_core``: files from an output folder, or a deliberately broken
        render); ``gain_writes`` are run-time gain writes the emulator applies and the testbench
        drives through the entity's write ports (from the vector file's gain-write columns).
    workdir : str or Path, optional
        The HDL work folder (default :func:`resetfx.toolchain.hdl_work.default_workdir`).
    entity_samples : int or sequence of int
        Samples during which the delivered entity runs beside its core (see :data:`ENTITY_SAMPLES`):
        one count for every case, or one per case.
    timeout : float
        Seconds each simulation may take.
    jobs : int
        Simulations run at the same time (each is one GHDL process).
    on_done : callable, optional
        Called with a simulation's sample count when it finishes (from the thread that ran it):
        progress.

    Returns
    -------
    list of VhdlVerifyResult
        One per case, in order; a difference is a result with ``ok`` False, not an exception.

    Raises
    ------
    SpecError
        Malformed cases or inputs the emulator refuses (before any tool runs).
    ToolMissingError, ToolError
        No GHDL, the analysis failed (a warning is an error) or a simulation timed out.
    """
    irs, vecs, srcs, gws = split_cases(cases)
    entity = [entity_samples] * len(irs) if isinstance(entity_samples, (int, np.integer)) else list(entity_samples)
    if len(entity) != len(irs) or any(isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 0
                                      for x in entity):
        raise SpecError("entity_samples", f"{entity_samples!r} for {len(irs)} cases",
                        "one count >= 0, or one per case")

    # emulator first: it validates the inputs (range, integrality) and the writes before any tool runs
    inputs, traces, writes = [], [], []
    for i, (ir, v, w) in enumerate(zip(irs, vecs, gws)):
        arr = np.asarray(v)
        if arr.ndim != 1 or arr.size == 0:
            raise SpecError(f"cases[{i}].vectors", f"need a non-empty 1-D sequence, got shape {arr.shape}",
                            "1-D int32 error counts")
        writes.append(gain_writes_of(ir, w, int(arr.size)))
        traces.append(emulate.run_controller(ir, arr, record_states=True, gain_writes=writes[-1]))
        inputs.append(arr.astype(np.int64))

    modules = _unique_modules(irs)
    for i, src in enumerate(srcs):
        if src is not None:
            names = [k for k in src if k.endswith(".vhd")]
            if len(names) != 1:
                raise SpecError(f"cases[{i}]", f"expected one .vhd file, got {sorted(src)}", "{'<name>.vhd': text}")
            modules[i] = names[0][:-4]
    rendered: dict[str, str] = {}       # IR digest -> entity name: one render and testbench per IR
    for i, (ir, src) in enumerate(zip(irs, srcs)):
        if src is None:
            modules[i] = rendered.setdefault(ir.digest(), modules[i])
    # one testbench per entity: as many gain-write slots per line as its busiest run needs
    slots: dict[str, int] = {}
    for mod, ir, w in zip(modules, irs, writes):
        slots[mod] = max(slots.get(mod, 1), gain_write_slots(ir, w))
    files: dict[str, str] = {}
    done: set[str] = set()
    for i, (ir, mod, src) in enumerate(zip(irs, modules, srcs)):
        if mod in done and src is None:
            continue
        src = render_vhdl(ir, mod) if src is None else src
        tb = render_vhdl_testbench(ir, mod, columns=vector_columns(ir, slots[mod]))
        if any(k in files for k in (*src, *tb)):
            raise SpecError(f"cases[{i}]", f"entity name {mod!r} used twice in one analysis", "distinct names")
        done.add(mod)
        files.update(src)
        files.update(tb)
    vfiles = [vector_file(ir, e, gain_writes=w, slots=slots[mod]) for ir, e, w, mod in zip(irs, inputs, writes, modules)]

    wd = work_folder(workdir)
    if len(irs) == 1:
        label = irs[0].digest()
    else:
        label = f"multi{len(irs)}_{hashlib.sha256(''.join(ir.digest() for ir in irs).encode()).hexdigest()[:8]}"
    tops = [m + TB_SUFFIX for m in modules]
    lib = ghdl.analyse(wd, label, files, sorted(set(tops)))
    with toolrun.temp_dir(wd, "run-") as tmp:
        def one(i: int) -> VhdlVerifyResult:
            ir, mod, top, e, tr, vf = irs[i], modules[i], tops[i], inputs[i], traces[i], vfiles[i]
            path = tmp / f"{mod}_vectors_{i}.hex"
            path.write_text(vf.text)
            t0 = time.perf_counter()
            proc = ghdl.simulate(lib, top, {"vector_file": str(path), "n_samples": vf.n_samples,
                                            "entity_samples": int(entity[i])}, timeout=timeout)
            sim_s = time.perf_counter() - t0
            r = _result(ir, mod, e, tr, proc.stdout, proc.returncode)
            if on_done is not None:
                on_done(vf.n_samples)
            return VhdlVerifyResult(**{**r.__dict__, "library": str(lib.folder), "cached": lib.cached,
                                       "analyse_seconds": lib.seconds, "sim_seconds": sim_s})

        # each simulation is its own GHDL process reading its own vector file: they run side by
        # side on ``jobs`` threads, and the results keep the order of ``cases``
        return concurrent_map(one, range(len(irs)), jobs)


def verify_vhdl_runs(ir: ControllerIR, runs: Sequence, workdir=None,
                     entity_samples: int | Sequence[int] = ENTITY_SAMPLES, gain_writes: Sequence | None = None,
                     jobs: int = 1, on_done: Callable[[int], None] | None = None) -> list[VhdlVerifyResult]:
    """One render and analysis of ``ir``, one simulation per input sequence of ``runs`` (each from
    power-up: the plan's vector families); ``gain_writes`` (one schedule per run, or None) are the
    run-time gain writes of each run; ``jobs`` and ``on_done`` as for :func:`verify_vhdl_many`.

    Returns
    -------
    list of VhdlVerifyResult
        One per run, in order.
    """
    gws = list(gain_writes) if gain_writes is not None else [None] * len(runs)
    if len(gws) != len(runs):
        raise SpecError("gain_writes", f"{len(gws)} schedules for {len(runs)} runs", "one schedule per run")
    return verify_vhdl_many([(ir, v, None, w) for v, w in zip(runs, gws)], workdir, entity_samples=entity_samples,
                            jobs=jobs, on_done=on_done)


def verify_vhdl(ir: ControllerIR, vectors, workdir=None, *, module: str | None = None,
                sources: dict[str, str] | None = None, entity_samples: int = ENTITY_SAMPLES,
                gain_writes=None) -> VhdlVerifyResult:
    """Render ``ir`` (entity ``module``, default ir.name) or take ``sources``, simulate it under GHDL on
    ``vectors`` (int error counts) with the run-time gain writes ``gain_writes`` and compare with the
    emulator bit for bit; one case of :func:`verify_vhdl_many`.

    Returns
    -------
    VhdlVerifyResult
        The outcome.
    """
    if sources is None and module is not None:
        sources = render_vhdl(ir, module)
    return verify_vhdl_many([(ir, vectors, sources, gain_writes)], workdir, entity_samples=entity_samples)[0]
