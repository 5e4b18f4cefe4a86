"""Bit-exact verification of a VHDL bundle under GHDL against :func:`resetfx.emulation.bundle.run_bundle`.

Owns the bundle's VHDL target: :func:`verify_bundle_vhdl` renders the members and the wrapper
(:func:`resetfx.codegen.vhdl_bundle.render_vhdl_bundle`) and the bundle's self-checking testbench
(``templates/vhdl/tb_bundle.vhd.j2``), writes the vector file of the emulator's run
(:func:`bundle_vector_file`: per sample the select value, the stimulus, the sample's latency, the DAC
code and every member's persisting registers, packed as the portable testbenches' lines are,
:mod:`resetfx.verification.vectors`), has GHDL analyse everything (warnings as errors) and run the
testbench, and reads its verdict: ``PASS n samples`` when every sample's latency (its member's), DAC
code and every member's registers (so a member that should hold, or should have been reset, is
checked at every sample) equal the emulator's, else the first difference as a
:class:`resetfx.verification.mismatch.Mismatch` (target ``"VHDL"``) whose note names the select
value and the member.  The comparison runs inside the simulator; GHDL is :mod:`resetfx.toolchain.ghdl`'s.
"""
from __future__ import annotations

import hashlib
import time

import numpy as np

from resetfx.codegen.vhdl_bundle import render_vhdl_bundle, tb_bundle_context
from resetfx.core.templates import render
from resetfx.emulation.bundle import BundleTrace
from resetfx.fixedpoint.bundle import ControllerBundle
from resetfx.toolchain import ghdl
from resetfx.toolchain import run as toolrun
from resetfx.toolchain.hdl_work import work_folder
from resetfx.verification.bundle_target import BundleVerifyResult, _inputs, expected_rows
from resetfx.verification.mismatch import HISTORY, Mismatch, dac_saturations
from resetfx.verification.tb_verdict import parse_verdict
from resetfx.verification.vectors import VectorColumn, _hex_field

__all__ = ["TB_BUNDLE_VHDL", "bundle_vector_columns", "bundle_vector_file", "verify_bundle_vhdl"]

#: Entity name of the bundle's GHDL testbench.
TB_BUNDLE_VHDL = "rfx_tb_bundle_vhdl"
#: Width of the latency field of a bundle vector line (latencies are far below 2000 cycles).
_LATENCY_BITS = 12


def bundle_vector_columns(bundle: ControllerBundle) -> tuple[VectorColumn, ...]:
    """The fields of a bundle vector line, left to right: ``select``, ``error_counts``, ``latency``,
    ``dac_code``, then every member's persisting registers as ``<member>.<register>``."""
    first = bundle.members[0]
    out = first.reg(first.output).fmt
    spec = [("select", bundle.select_bits, False), ("error_counts", 32, True), ("latency", _LATENCY_BITS, False),
            ("dac_code", out.word_bits, out.signed)]
    spec += [(f"{m}.{r.name}", r.fmt.word_bits, r.fmt.signed)
             for m, ir in zip(bundle.member_names, bundle.members) for r in ir.state_registers]
    cols, offset = [], 0
    for name, width, signed in spec:
        digits = -(-width // 4)
        cols.append(VectorColumn(name, width, signed, offset, digits))
        offset += digits
    return tuple(cols)


def bundle_vector_file(bundle: ControllerBundle, errors: np.ndarray, select: np.ndarray, trace: BundleTrace) -> str:
    """The vector file of a run of ``bundle`` (``trace`` from :func:`run_bundle` with states).

    Returns
    -------
    str
        A comment header and one packed hex line per sample.
    """
    cols = bundle_vector_columns(bundle)
    _, table = expected_rows(bundle, trace)
    series = [select, errors, trace.latency.astype(np.int64), *table.T]
    fields = [_hex_field(s, c) for s, c in zip(series, cols)]
    head = [f"// resetfx bundle vectors: bundle {bundle.digest()} ({bundle.name}), {errors.size} samples",
            *(f"//   {c.name}: {c.width} bits {'signed' if c.signed else 'unsigned'}, digits "
              f"{c.digit_offset} .. {c.digit_offset + c.digits - 1}" for c in cols)]
    return "\n".join(head + ["".join(p) for p in zip(*fields)]) + "\n"


def _int_or_text(text):
    try:
        return int(text)
    except (TypeError, ValueError):
        return text


def verify_bundle_vhdl(bundle: ControllerBundle, errors, select, workdir=None,
                       sources: dict[str, str] | None = None, timeout: float = 3600.0) -> BundleVerifyResult:
    """Simulate the VHDL bundle under GHDL on ``errors`` and ``select``; compare with :func:`run_bundle`.

    Parameters
    ----------
    bundle : ControllerBundle
        The bundle.
    errors : array_like of int
        Error counts, one per sample.
    select : array_like of int
        Select values, one per sample (``0 .. 2**select_bits - 1``).
    workdir : str or Path, optional
        The HDL work folder (:func:`resetfx.toolchain.hdl_work.work_folder`).
    sources : dict of str to str, optional
        Files replacing the rendered ones of the same name (a deliberately broken wrapper).
    timeout : float
        Seconds the simulation may take.

    Returns
    -------
    BundleVerifyResult
        Target ``"VHDL"``; a difference is a result with ``ok`` False (the testbench stops at the
        first one, so ``n_mismatched_samples`` is 1 then), not an exception.

    Raises
    ------
    SpecError
        Inputs the emulator refuses (before any tool runs).
    ToolMissingError, ToolError
        No GHDL, or the analysis failed (a warning is an error).
    """
    e, sel, trace = _inputs(bundle, errors, select)
    trace_states = expected_rows(bundle, trace)     # refuses a trace without states
    cols = bundle_vector_columns(bundle)
    files = {**render_vhdl_bundle(bundle), **(sources or {})}
    files[f"{TB_BUNDLE_VHDL}.vhd"] = render("vhdl/tb_bundle.vhd.j2", tb_bundle_context(bundle, cols, TB_BUNDLE_VHDL))
    wd = work_folder(workdir)
    label = "bundle_" + hashlib.sha256(bundle.digest().encode()).hexdigest()[:8]
    t0 = time.perf_counter()
    lib = ghdl.analyse(wd, label, files, [TB_BUNDLE_VHDL])
    with toolrun.temp_dir(wd, "run-") as tmp:
        path = tmp / "bundle_vectors.hex"
        path.write_text(bundle_vector_file(bundle, e, sel, trace))
        proc = ghdl.simulate(lib, TB_BUNDLE_VHDL, {"vector_file": str(path), "n_samples": int(e.size)}, timeout=timeout)
    seconds = time.perf_counter() - t0
    n = int(e.size)
    v = parse_verdict(proc.stdout, proc.returncode, n)
    names, table = trace_states
    fm, latency_ok = None, True
    if not v.ok:
        k = max(0, min(v.sample if v.sample is not None else (v.n_passed or 0), n - 1))
        field = v.field if v.sample is not None else f"missing ({v.line})"
        latency_ok = field != "latency"
        m = int(trace.member[k])
        expected = {"latency": int(trace.latency[k]), **{c: int(x) for c, x in zip(names, table[k])}}
        fm = Mismatch(target="VHDL", sample=k, input=int(e[k]), fields=(field,), expected=expected,
                      got={field: _int_or_text(v.got)} if v.sample is not None else {},
                      history=tuple(int(x) for x in e[max(0, k - HISTORY):k]),
                      notes=(f"select {int(sel[k])} -> member {m} ({bundle.member_names[m]}); previous member "
                             f"{int(trace.member[k - 1]) if k else '-'}",
                             *(() if v.sample is not None else (f"simulator output: {proc.stdout.strip()[-300:]}",))))
    per = tuple(int(np.count_nonzero(trace.member == j)) for j in range(bundle.n_members))
    return BundleVerifyResult(ok=v.ok, target="VHDL", bundle=bundle.name, bundle_digest=bundle.digest(), n_samples=n,
                              n_switches=trace.n_switches, per_member=per, n_resets=int(trace.resets.sum()),
                              n_dac_saturations=dac_saturations(bundle.members[0], trace.dac),
                              n_mismatched_samples=0 if v.ok else 1, first_mismatch=fm, latency_ok=latency_ok,
                              seconds=round(seconds, 3))
