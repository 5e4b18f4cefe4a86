"""GHDL speed on the generated VHDL: one paper design through the portable testbench, bit for bit.

Run:  PYTHONPATH=src python benchmarks/bench_ghdl.py [--samples N] [--sequence S] [--shaping] [--mac-stages M]

Builds the paper design (:func:`resetfx.flow.generate.paper_spec`: the committed design, the shaping
ones with pipelined multiply-accumulates unless ``--mac-stages`` says otherwise), drives it with the
VHDL row's vector families of ``resetfx verify`` (edge cases + the sized families: small random
inputs with resets, full range, sines, ramps and steps, a trigger to exact zero), each family in its
own simulation from power-up as the row runs them
(:func:`resetfx.verification.vhdl_target.verify_vhdl_runs`: one GHDL analysis, one simulation per
family), and prints the verdict per family, the wall and CPU seconds of GHDL and the samples per second.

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

from resetfx.flow.generate import paper_spec
from resetfx.flow.pipeline import design_from_spec
from resetfx.verification.plan import FAMILY_SHARES, vector_families
from resetfx.verification.vhdl_target import verify_vhdl_runs


def families_for(ir, total: int, seed: int = 10) -> dict:
    """The plan's families with the smallest ``n`` whose samples add up to at least ``total``."""
    edge = len(vector_families(ir, 0, seed)["edge cases"])
    # a first guess from the shares, then up until the per-family int() truncations are covered
    n = max(0, math.ceil((total - edge) / sum(FAMILY_SHARES.values())))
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
    ap.add_argument("--mac-stages", type=int, default=None, help="[hardware] mac_stages (default: the committed design's)")
    ap.add_argument("--workdir", default=None, help="HDL work folder (default: the shared cache)")
    a = ap.parse_args()
    ir = design_from_spec(paper_spec(a.sequence, a.shaping, a.mac_stages)).ir
    fams = families_for(ir, a.samples)
    t0 = time.perf_counter()
    results = verify_vhdl_runs(ir, list(fams.values()), workdir=a.workdir)
    wall = time.perf_counter() - t0
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = ru.ru_utime + ru.ru_stime
    n = sum(r.n_samples for r in results)
    ok = all(r.ok for r in results)
    print(f"{ir.name} (IR {ir.digest()}, latency {ir.latency_cycles} cycles, {dict(ir.meta).get('mac_stages', '1')} "
          f"cycle(s) per multiply-accumulate): {'PASS' if ok else 'FAIL'}, {n} samples in {len(results)} families")
    for fam, r in zip(fams, results):
        print(f"  {fam}: {r.verdict}; latency {r.latency_cycles_measured} (IR {r.latency_cycles_expected}); "
              f"{r.n_resets} resets, {r.n_dac_saturations} DAC saturations")
        if not r.ok:
            print(r.describe())
    print(f"{n} samples: {wall:.1f} s wall, {cpu:.1f} s GHDL CPU; "
          f"{n / wall:.0f} samples/s wall, {n / cpu:.0f} samples/s CPU")


if __name__ == "__main__":
    main()
