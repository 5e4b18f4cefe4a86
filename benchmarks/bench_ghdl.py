"""GHDL speed on the generated VHDL: one paper design through the portable testbench, bit for bit.

Run:  PYTHONPATH=src python benchmarks/bench_ghdl.py [--samples N] [--sequence S] [--shaping] [--mac-stages M]

Builds the design from the embedded default spec, drives it with the VHDL row's vector families of
``resetfx verify`` (edge cases + the sized families: small random inputs with resets, full range,
sines, ramps and steps, a trigger to exact zero), runs
:func:`resetfx.verification.vhdl_target.verify_vhdl` (one GHDL analysis, one simulation) and
prints the verdict, the wall and CPU seconds of GHDL and the samples per second.

``--samples`` is the number of samples compared, counted after the family split: the families' own
``n`` (:func:`resetfx.verification.plan.vector_families`) is the smallest that gives at least that
many.  Counting the ``n`` instead would fall short, because the edge cases are a fixed 13 450
samples and the sized families share only 85 % of ``n`` (:data:`~resetfx.verification.plan.FAMILY_SHARES`):
``n`` = 100 000 compares 98 450 samples.  The default, 100 000, is issue 13's count per design.
"""
from __future__ import annotations

import argparse
import math
import resource
import time

import numpy as np

from resetfx.flow.pipeline import design_from_spec
from resetfx.flow.spec import parse_spec
from resetfx.verification.plan import FAMILY_SHARES, vector_families
from resetfx.verification.vhdl_target import verify_vhdl


def families_for(ir, total: int, seed: int = 10) -> dict:
    """The plan's families with the smallest ``n`` whose samples add up to at least ``total``."""
    fams = vector_families(ir, 0, seed)
    # a first guess from the shares, then up until the per-family int() truncations are covered
    n = max(0, math.ceil((total - sum(map(len, fams.values())) + 1000 * len(FAMILY_SHARES)) / sum(FAMILY_SHARES.values())))
    while True:
        fams = vector_families(ir, n, seed)
        if sum(map(len, fams.values())) >= total:
            return fams
        n += 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000,
                    help="samples compared, after the family split (default 100000)")
    ap.add_argument("--sequence", type=int, default=1, help="paper sequence 1..4 (default 1)")
    ap.add_argument("--shaping", action="store_true", help="with the shaping filter")
    ap.add_argument("--mac-stages", type=int, default=1, help="[hardware] mac_stages (default 1)")
    ap.add_argument("--workdir", default=None, help="HDL work folder (default: the shared cache)")
    a = ap.parse_args()
    spec = parse_spec({"controller": {"sequence": a.sequence, "shaping": a.shaping},
                       "hardware": {"mac_stages": a.mac_stages}})
    ir = design_from_spec(spec).ir
    e = np.concatenate(list(families_for(ir, a.samples).values()))
    t0 = time.perf_counter()
    r = verify_vhdl(ir, e, workdir=a.workdir)
    wall = time.perf_counter() - t0
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = ru.ru_utime + ru.ru_stime
    print(r.describe())
    print(f"{r.n_samples} samples: {wall:.1f} s wall, {cpu:.1f} s GHDL CPU; "
          f"{r.n_samples / wall:.0f} samples/s wall, {r.n_samples / cpu:.0f} samples/s CPU")


if __name__ == "__main__":
    main()
