"""Bit-exact verification of the generated C against the IR emulator.

Owns: the test harness (``templates/c/harness.c.j2``) around the rendered controller, driving it
with integer error sequences through binary files, and comparing its DAC code and every persisting
register, sample by sample and bit for bit, with :func:`resetfx.emulation.emulate.run_controller`
(the first difference as a :class:`resetfx.verification.mismatch.Mismatch`).  It decides nothing
about the arithmetic: both sides come from the same IR.  Compiling (the compiler, its flags) is
:mod:`resetfx.toolchain.gcc`: the harness is built with the warning flags every generated file must
pass, and ``sanitize=True`` builds it with UBSan and ASan instead (the first undefined operation
aborts the run, which is reported as a verification failure).  A harness already built in the same
folder from the same compiler, flags and sources is reused (:mod:`resetfx.toolchain.build_cache`:
sealed with its hash; a damaged one is rebuilt).
"""
from __future__ import annotations

import os
import re
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from resetfx.codegen import c_lang
from resetfx.core.errors import EnvironmentProblem, SpecError, ToolError, VerificationError
from resetfx.emulation import emulate
from resetfx.emulation.gain_writes import gain_writes as gain_writes_of
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.toolchain import build_cache
from resetfx.toolchain import run as toolrun
from resetfx.toolchain.gcc import OPT_FLAGS, SANITIZE_FLAGS, WARNING_FLAGS, compile_c, compiler_version
from resetfx.toolchain.tools import cc_command
from resetfx.verification.mismatch import Mismatch, dac_saturations, first_mismatch, format_mismatch


#: Harness exit codes that mean "could not do its job" rather than "the controller misbehaved".
_HARNESS_USAGE, _HARNESS_IO = 2, 3
#: What the sanitizer runtime prints when it cannot start (address-space limits, ulimit -v, a
#: sandbox, a preloaded library): the machine's problem, raised before the controller runs at all.
_SANITIZER_STARTUP = re.compile(r"AddressSanitizer failed to|ReserveShadowMemoryRange|Shadow memory range interleaves|"
                                r"ASan cannot proceed|ASan runtime does not come first|AddressSanitizer: CHECK failed|"
                                r"Sanitizer: failed to (?:allocate|reserve|mmap)|ERROR: Failed to mmap")


@dataclass(frozen=True)
class CBuild:
    """A compiled harness for one IR (compile once, run many vector sets)."""

    ir: ControllerIR
    workdir: Path
    exe: Path
    sanitize: bool
    sources: dict[str, str]
    compile_seconds: float
    state_names: tuple[str, ...]

    def run(self, vectors: np.ndarray, reset_at: int | None = None, tag: str = "run",
            gain_writes=None) -> tuple[np.ndarray, np.ndarray]:
        """Run the harness on ``vectors``; returns (dac codes, states) as int64 arrays of shapes
        (n,) and (n, n_state_registers).  ``reset_at`` calls ``_reset`` before that sample;
        ``gain_writes`` (:func:`resetfx.emulation.gain_writes.gain_writes`) calls the gain setters
        before the samples it names."""
        e = _as_int32(vectors)
        inp = self.workdir / f"{tag}_in.bin"
        out = self.workdir / f"{tag}_out.bin"
        e.tofile(inp)
        cmd = [str(self.exe), str(inp), str(out)]
        coefs = [r.name for r in self.ir.coef_registers]
        writes = gain_writes_of(self.ir, gain_writes, e.size)
        if coefs:
            gains = self.workdir / f"{tag}_gains.bin"
            np.array([(k, coefs.index(nm), c) for k, nm, c in writes.writes], dtype=np.int64).reshape(-1, 3).tofile(gains)
            cmd.append(str(gains))
        elif writes:
            raise SpecError("gain_writes", f"{self.ir.name} has no run-time gain", "no gain writes")
        cmd += [str(int(reset_at))] if reset_at is not None else []
        env = dict(os.environ)
        if self.sanitize:
            # the controller and harness use no heap; LeakSanitizer only adds a failure mode
            # (it cannot run under some ptrace/seccomp sandboxes), so leaks are not checked
            env.setdefault("ASAN_OPTIONS", "detect_leaks=0")
            env.setdefault("UBSAN_OPTIONS", "print_stacktrace=1:halt_on_error=1")
        proc = toolrun.run(cmd, env=env, timeout=3600)
        if proc.returncode in (_HARNESS_USAGE, _HARNESS_IO):
            raise ToolError(f"C harness could not run (exit {proc.returncode}): {proc.stderr.strip()}")
        if self.sanitize and proc.returncode != 0 and _SANITIZER_STARTUP.search(proc.stderr):
            first = next((ln for ln in proc.stderr.splitlines() if _SANITIZER_STARTUP.search(ln)), "").strip()
            raise EnvironmentProblem(f"the sanitizer runtime could not start the C harness (exit {proc.returncode}): "
                                     f"{first[:300]}; raise the address-space limit (ulimit -v) or run without "
                                     f"the sanitizer build")
        if proc.returncode != 0 or proc.stderr.strip():
            what = "sanitizer report" if self.sanitize else "crash"
            raise VerificationError(f"generated C for {self.ir.name} failed at run time ({what}, exit "
                                    f"{proc.returncode}):\n{proc.stderr.strip()[-4000:]}")
        width = 1 + len(self.state_names)
        raw = np.fromfile(out, dtype=np.int64)
        if raw.size != e.size * width:
            raise ToolError(f"C harness wrote {raw.size} values, expected {e.size} samples x {width}")
        rows = raw.reshape(e.size, width)
        inp.unlink(missing_ok=True)
        out.unlink(missing_ok=True)
        return rows[:, 0].copy(), rows[:, 1:].copy()


def _as_int32(vectors) -> np.ndarray:
    arr = np.asarray(vectors)
    if arr.ndim != 1:
        raise SpecError("vectors", f"expected a 1-D sequence of error counts, got shape {arr.shape}", "1-D int array")
    if arr.dtype.kind not in "iu":
        raise SpecError("vectors", f"expected integer error counts, got dtype {arr.dtype}", "integer dtype")
    if arr.size and (arr.min() < -(1 << 31) or arr.max() > (1 << 31) - 1):
        raise SpecError("vectors", "error counts outside int32", f"{-(1 << 31)}..{(1 << 31) - 1}")
    return np.ascontiguousarray(arr, dtype=np.int32)


def _write_if_changed(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` unless it already holds it, through a fresh name and a rename: the
    ``-O2`` and sanitizer builds of one IR share their folder and compile at the same time, and a
    compiler reading a file that another thread is rewriting in place would see it half-written."""
    try:
        if path.read_text() == text:
            return
    except (OSError, UnicodeDecodeError):
        pass
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def build_c(ir: ControllerIR, workdir: Path, sanitize: bool = False, sources: dict[str, str] | None = None,
            prefix: str | None = None, cc: str | None = None) -> CBuild:
    """Render (or take ``sources``), write and compile the controller and its harness in ``workdir``.

    Parameters
    ----------
    ir : ControllerIR
        The controller; its state registers define the harness output layout.
    workdir : Path
        Folder for the sources, binary and I/O files (created if missing).
    sanitize : bool
        UBSan + ASan build instead of the ``-O2`` one.
    sources : dict, optional
        Pre-rendered ``{"<prefix>.h": ..., "<prefix>.c": ...}`` (e.g. hand-modified) to compile
        instead of ``render_c(ir, prefix)``; their prefix must be the one of ``prefix``/``ir.name``.
    """
    workdir = Path(workdir).resolve()  # gcc runs with cwd=workdir: absolute paths only
    workdir.mkdir(parents=True, exist_ok=True)
    ctx = c_lang.c_context(ir, prefix)
    files = dict(sources) if sources is not None else c_lang.render_c_context(ctx)
    if set(files) != {ctx["header"], ctx["source"]}:
        raise SpecError("sources", f"expected files {ctx['header']!r} and {ctx['source']!r}, got {sorted(files)}",
                        "the two files render_c returns")
    harness = c_lang.render_harness(ctx)
    flags = (*WARNING_FLAGS, *(SANITIZE_FLAGS if sanitize else OPT_FLAGS))
    exe = workdir / ("harness_san" if sanitize else "harness")
    # reused when the same compiler, flags and sources built it here before and it is intact
    # (toolchain.build_cache); the sources are written either way, for whoever reads the folder
    build_key = build_cache.key([*cc_command(cc), compiler_version(cc), *flags, f"harness.c\0{harness}"]
                                + [f"{k}\0{files[k]}" for k in sorted(files)])
    seal = f".{exe.name}.seal.json"
    for name, text in {**files, "harness.c": harness}.items():
        _write_if_changed(workdir / name, text)
    if build_cache.is_sealed(workdir, build_key, seal):
        return CBuild(ir, workdir, exe, sanitize, files, 0.0, tuple(r.name for r in ir.state_registers))
    t0 = time.perf_counter()
    compile_c([workdir / "harness.c", workdir / ctx["source"]], exe, flags, cc=cc, workdir=workdir)
    build_cache.seal(workdir, build_key, [exe.name], seal)
    return CBuild(ir, workdir, exe, sanitize, files, time.perf_counter() - t0,
                  tuple(r.name for r in ir.state_registers))


@dataclass(frozen=True)
class CVerifyResult:
    """Outcome of one C-versus-emulator comparison.

    ``n_resets`` counts reset events (samples x reset elements whose flag was set);
    ``n_dac_saturations`` is :func:`~resetfx.verification.mismatch.dac_saturations` of the
    emulator's DAC codes.  ``first_mismatch`` is ``None`` or the first differing sample (target
    ``"C"``; compared values: ``ir.output`` and every state register).
    """

    ok: bool
    n_samples: int
    n_resets: int
    n_dac_saturations: int
    first_mismatch: Mismatch | None
    ir_name: str = ""
    ir_digest: str = ""
    sanitize: bool = False
    n_mismatched_samples: int = 0
    overflow_events: dict = field(default_factory=dict, hash=False)
    compile_seconds: float = 0.0
    run_seconds: float = 0.0

    def describe(self) -> str:
        """What was compared and the verdict; the first mismatch's text when there is one."""
        build = "sanitizer build" if self.sanitize else "-O2 build"
        head = (f"C target of {self.ir_name} (IR {self.ir_digest}, {build}): {self.n_samples} samples, "
                f"{self.n_resets} reset events, {self.n_dac_saturations} samples at a DAC limit")
        if self.ok:
            return head + " -- bit-exact with the emulator (DAC code and every state register)."
        lines = [head + f" -- MISMATCH in {self.n_mismatched_samples} samples."]
        if self.first_mismatch is not None:
            lines.append(format_mismatch(self.first_mismatch))
        return "\n".join(lines)


def compare(ir: ControllerIR, vectors, c_dac: np.ndarray, c_states: np.ndarray,
            trace: emulate.ControllerTrace) -> tuple[int, Mismatch | None]:
    """Compare the harness output with the emulator trace, sample by sample.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    vectors : array_like
        The inputs.
    c_dac, c_states : np.ndarray
        The harness's DAC codes (n,) and state registers (n, n_states).
    trace : ControllerTrace
        The emulator's run on ``vectors`` with recorded states.

    Returns
    -------
    n_bad : int
        Differing samples.
    mismatch : Mismatch or None
        The first one (``None`` when bit-exact).
    """
    names = (ir.output, *trace.state_names)
    expected = np.column_stack([np.asarray(trace.dac, dtype=np.int64), np.asarray(trace.states, dtype=np.int64)])
    got = np.column_stack([np.asarray(c_dac, dtype=np.int64), np.asarray(c_states, dtype=np.int64)])
    return first_mismatch("C", names, expected, got, np.asarray(vectors, dtype=np.int64))


def verify_build(build: CBuild, vectors, trace: emulate.ControllerTrace | None = None,
                 tag: str = "run", gain_writes=None) -> CVerifyResult:
    """Run a compiled harness on ``vectors`` and compare with the emulator (``trace`` if given,
    which must come from ``run_controller(ir, vectors, record_states=True, gain_writes=...)``);
    ``gain_writes``: the run-time gain writes both sides apply."""
    ir = build.ir
    e = np.asarray(vectors)
    if trace is None:
        trace = emulate.run_controller(ir, e, record_states=True, gain_writes=gain_writes)
    if trace.states is None or trace.states.shape[0] != e.shape[0]:
        raise SpecError("trace", "emulator trace must have recorded states for every sample",
                        "run_controller(ir, vectors, record_states=True)")
    t0 = time.perf_counter()
    c_dac, c_states = build.run(e, tag=tag, gain_writes=gain_writes)
    run_s = time.perf_counter() - t0
    n_bad, first = compare(ir, e, c_dac, c_states, trace)
    n_sat = dac_saturations(ir, trace.dac)
    return CVerifyResult(ok=n_bad == 0, n_samples=int(e.shape[0]), n_resets=int(trace.resets.sum()),
                         n_dac_saturations=n_sat, first_mismatch=first, ir_name=ir.name, ir_digest=ir.digest(),
                         sanitize=build.sanitize, n_mismatched_samples=n_bad,
                         overflow_events=dict(trace.overflow_events), compile_seconds=build.compile_seconds,
                         run_seconds=run_s)


def verify_c(ir: ControllerIR, vectors: np.ndarray, workdir: Path | None = None, sanitize: bool = False, *,
             sources: dict[str, str] | None = None, prefix: str | None = None, cc: str | None = None,
             gain_writes=None) -> CVerifyResult:
    """Compile the generated C with gcc, run it on ``vectors`` and compare it bit for bit with the
    emulator (the DAC code and every persisting register after every sample).

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    vectors : np.ndarray
        1-D integer error counts (int32 range).
    workdir : Path, optional
        Where sources, binary and I/O files go (kept); a temporary folder (removed) by default.
    sanitize : bool
        Build with ``-fsanitize=undefined,address -fno-sanitize-recover=all`` instead of ``-O2``.
    sources : dict, optional
        Compile these rendered files instead of ``render_c(ir, prefix)`` (fault injection, review
        of edited code).
    prefix, cc : str, optional
        C prefix (default ``ir.name``) and compiler (default: :func:`resetfx.toolchain.tools.cc_command`).
    gain_writes : mapping, optional
        Run-time gain writes ``{sample: code}`` applied by the emulator and, through the C setters,
        by the harness (:mod:`resetfx.emulation.gain_writes`).

    Returns
    -------
    CVerifyResult
        ``ok`` is False on any differing sample; nothing is raised for a mismatch.

    Raises
    ------
    ToolError
        gcc missing, compilation failed (message holds the compiler's stderr) or the harness could
        not read/write its files.
    VerificationError
        The compiled controller crashed or a sanitizer reported undefined behaviour.
    """
    e = _as_int32(vectors)  # validate before spending a compile
    gain_writes_of(ir, gain_writes, e.size)
    if workdir is None:
        with toolrun.temp_dir(Path(tempfile.gettempdir()), "resetfx_c_") as tmp:
            return verify_build(build_c(ir, tmp, sanitize, sources, prefix, cc), e, gain_writes=gain_writes)
    return verify_build(build_c(ir, Path(workdir), sanitize, sources, prefix, cc), e, gain_writes=gain_writes)
