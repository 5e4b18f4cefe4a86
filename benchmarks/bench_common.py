"""Helpers the speed benchmark (``bench_all.py``) shares: the machine (CPU model, vector flags,
load), gcc builds of the generated C loop and the scalar limit of two gcc runs at once, the paper's
sweep mix and its runs, and ``resetfx`` commands timed in a subprocess.
"""
from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

import bench_loop as bl
from resetfx.emulation import batch_kernel
from resetfx.emulation.batch import Job
from resetfx.emulation.config import Scenario
from resetfx.experiments import closed_loop, paper


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def cpu_flags() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                f = set(line.split(":", 1)[1].split())
                return " ".join(x for x in ("avx2", "avx512f", "avx512dq", "avx512vl", "fma") if x in f)
    except OSError:
        pass
    return ""


def load() -> str:
    try:
        return Path("/proc/loadavg").read_text().split(" ")[0:3].__str__()
    except OSError:
        return "?"


def build_generated_flags(ir, workdir: Path, flags):
    import ctypes
    from resetfx.codegen import c_lang
    from resetfx.core.templates import render
    from resetfx.toolchain.tools import cc_command
    ctx = c_lang.c_context(ir)
    for name, text in c_lang.render_c_context(ctx).items():
        (workdir / name).write_text(text)
    harness = workdir / f"closed_loop_{ctx['prefix']}.c"
    harness.write_text(render(bl.BENCH_TEMPLATE, ctx))
    so = workdir / f"closed_loop_{ctx['prefix']}.so"
    subprocess.run([*cc_command(), *flags, "-std=c99", "-shared", "-fPIC", "-I", str(workdir), "-o", str(so),
                    str(harness), str(workdir / ctx["source"]), "-lm"], check=True)
    lib = ctypes.CDLL(str(so))
    lib.closed_loop.restype = ctypes.c_int
    return lib


def scalar_limit(lib, ir, cfg, sig, n: int, repeats: int) -> float:
    """Samples/s of two gcc -O2 runs at once on two threads (ctypes releases the GIL)."""
    best = 0.0
    for _ in range(repeats):
        ths = [threading.Thread(target=bl.run_generated, args=(lib, ir, cfg, sig, False)) for _ in range(2)]
        w0 = time.perf_counter()
        for th in ths:
            th.start()
        for th in ths:
            th.join()
        best = max(best, 2 * n / (time.perf_counter() - w0))
    return best


def sweep_mix(setup):
    """The jobs of the paper's sensitivity sweep (4 sequences x 3 noise levels x 20 frequencies)
    and of TABLES 1/2/3experiment, as two studies of (IR, scenario) jobs."""
    from resetfx.experiments import paper_tables
    sweep = []
    for s in paper.PAPER_SEQUENCES:
        for lvl in paper.PAPER_NOISE_LEVELS:
            for f in closed_loop.default_freqs_hz():
                sweep.append(Job(setup.ir(s), Scenario(amplitude_m=10e-6, freq_hz=float(f), noise_level=float(lvl),
                                                       disturbance_level=0.1, seed=0)))
    return [sweep, list(paper_tables.table_jobs(setup, paper_tables.ReproSettings()))]


@contextlib.contextmanager
def env_set(name: str, value: str | None):
    """The environment variable ``name`` set to ``value`` (None: left as it is) inside the block,
    restored after it."""
    old = os.environ.get(name)
    if value is not None:
        os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = old


def run_mix(studies, cfg, batched: bool, repeats: int):
    """(summaries, samples, kernel wall seconds) of the studies, each run as the experiments run it
    (:func:`resetfx.experiments.paper.run_jobs`: a few batches), best of ``repeats``."""
    with env_set(batch_kernel.BATCH_ENV, None if batched else "0"):
        best = None
        for _ in range(repeats):
            brs = [paper.run_jobs(jobs, cfg, quiet=True) for jobs in studies]
            wall = sum(b.wall_s for b in brs)
            if best is None or wall < best[2]:
                best = (np.concatenate([b.summary for b in brs]), sum(b.samples for b in brs), wall,
                        sum(b.batched_samples for b in brs), sum(b.lane_samples for b in brs),
                        sum(b.batched_cpu_s for b in brs))
        return best


def cli(args, env, cwd) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of one ``resetfx`` command in a subprocess."""
    import resource
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "resetfx", *args], env=env, cwd=cwd, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.perf_counter() - w0, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
