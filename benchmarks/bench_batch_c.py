"""The flags of the batched C kernel: compile CPU per IR and throughput on the paper's sweep mix.

Run:  PYTHONPATH=src python benchmarks/bench_batch_c.py [--rounds R]

For each flag set (-O2 / -O3, ``-march=native`` / the portable x86-64 baseline, each with the two
flags that decide the bits: ``-ffp-contract=off``, no ``-ffast-math``), compiles the batched
kernels of the sweep mix's IRs into a fresh cache (the compiler's CPU seconds, as children of this
process) and then runs the mix, the flag sets interleaved round by round (the machine may be
shared: the best of ``--rounds`` per set, and the load average beside it), reporting the kernel's
CPU ns per sample.  Every flag set must give the same summaries (the bits do not depend on them).
The numba compile of the same kernels is measured once for comparison (``--numba``).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))

import bench_common as bb  # noqa: E402
from resetfx.emulation import batch_backend, batch_c, kernel_args as ka  # noqa: E402
from resetfx.experiments import paper  # noqa: E402

BITS = ("-ffp-contract=off", "-fno-trapping-math", "-fopenmp-simd", "-fno-builtin-lfloor", "-fPIC", "-shared",
        "-fvisibility=hidden")
SETS = {
    "chosen (batch_c.FLAGS)": batch_c.FLAGS,
    "-O3 -march=native, no epilogue": ("-std=c99", "-O3", "-march=native", "--param=vect-epilogues-nomask=0", *BITS),
    "-O1 -ftree-vectorize -march=native": ("-std=c99", "-O1", "-ftree-vectorize", "-march=native", *BITS),
    "-O2 -march=native 512, no epilogue": ("-std=c99", "-O2", "-march=native", "-mprefer-vector-width=512",
                                           "--param=vect-epilogues-nomask=0", *BITS),
    "-O2 -march=native": ("-std=c99", "-O2", "-march=native", *BITS),
    "-O3 -march=native": ("-std=c99", "-O3", "-march=native", *BITS),
    "-O2 portable": ("-std=c99", "-O2", *BITS),
    "-O3 portable": ("-std=c99", "-O3", *BITS),
}


def children_cpu() -> float:
    t = os.times()
    return t.children_user + t.children_system


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args(argv)
    os.environ[batch_backend.BACKEND_ENV] = "c"
    setup = paper.PaperSetup()
    cfg = setup.cfg
    studies = bb.sweep_mix(setup)
    irs = list({j.controller: None for jobs in studies for j in jobs})
    order = int(ka.controller_tables([irs[0]], cfg).phi1_all[0].shape[0])
    print(f"CPU: {bb.cpu_model()}; {len(irs)} IRs; load {bb.load()}", flush=True)
    with tempfile.TemporaryDirectory() as td:
        os.environ["RESETFX_KERNEL_CACHE"] = td
        for name, flags in SETS.items():
            batch_c.FLAGS = flags
            c0, w0 = children_cpu(), time.perf_counter()
            p0 = time.process_time()
            for ir in irs:
                batch_c.c_blocks(ir, order)
            cpu = children_cpu() - c0
            print(f"{name:36s} compile: {cpu / len(irs):.2f} CPU-s per IR (compiler) + "
                  f"{(time.process_time() - p0) / len(irs):.3f} s rendering/loading; wall "
                  f"{(time.perf_counter() - w0) / len(irs):.2f} s per IR; load {bb.load()}", flush=True)
        best = {name: np.inf for name in SETS}
        summaries = {}
        for r in range(a.rounds):
            for name, flags in SETS.items():
                batch_c.FLAGS = flags
                res = bb.run_mix(studies, cfg, True, 1)
                summaries[name] = res[0]
                best[name] = min(best[name], res[5] / max(1, res[3]) * 1e9)
            print(f"round {r + 1}: " + ", ".join(f"{k} {v:.1f}" for k, v in best.items()) + f" ns/sample (CPU, best so far); "
                  f"load {bb.load()}", flush=True)
        same = all(np.array_equal(s, next(iter(summaries.values()))) for s in summaries.values())
        print(f"summaries identical across flag sets: {'yes' if same else 'NO'}", flush=True)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
