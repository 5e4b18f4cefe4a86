"""Closed-loop emulator speed: numba kernel vs a gcc -O2 build of the same loop, and the paper sweep.

Run:  PYTHONPATH=src python benchmarks/bench_loop.py [--samples N] [--quick]

Measures, in one run:

1. the fixed-point closed loop (paper PI+CgLp, sequence 1, default policy, 16-bit DAC, 100 nm
   encoder) in the numba kernel, one simulation, one thread: samples/s;
2. the same loop compiled from ``benchmarks/closed_loop_ref.c`` with ``gcc -O2`` (a generic
   interpreter of the same flat IR arrays plus the plant), checked bit for bit against (1);
3. many simulations over both cores (``run_batch``, prange): samples/s;
4. the full paper sweep (4 sequences x 3 noise levels x 20 frequencies) plus TABLES
   1/2/3experiment (5 seeds), wall time.
"""
from __future__ import annotations

import argparse
import ctypes
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from resetfx import emulate, experiments, loop, reproduce  # noqa: E402
from resetfx.loop import Job, Scenario  # noqa: E402

I64P = ctypes.POINTER(ctypes.c_int64)
F64P = ctypes.POINTER(ctypes.c_double)


def build_c(workdir: Path) -> ctypes.CDLL:
    so = workdir / "closed_loop_ref.so"
    cmd = ["gcc", "-O2", "-shared", "-fPIC", "-o", str(so), str(HERE / "closed_loop_ref.c"), "-lm"]
    subprocess.run(cmd, check=True)
    lib = ctypes.CDLL(str(so))
    lib.closed_loop.restype = None
    return lib


def _p(a, t):
    return a.ctypes.data_as(t)


def run_c(lib, ir, cfg: loop.LoopConfig, sig: loop.Signals, record: bool):
    f = emulate.flatten(ir)
    if (emulate.N_COLS, emulate.K_ZENO, emulate.KIND_RESET) != (14, 13, 1):
        raise RuntimeError("resetfx.emulate op table layout changed; update closed_loop_ref.c")
    regs = emulate.initial_registers(ir)
    res = np.zeros(2 * f.ops.shape[0], dtype=np.int64)
    z = loop._split_zoh(cfg.plant, cfg.period_s, cfg.split_s(ir.latency_cycles))
    n = sig.ref_counts.shape[0]
    tr_dac = np.zeros(n, dtype=np.int64) if record else None
    tr_cnt = np.zeros(n, dtype=np.int64) if record else None
    summ = np.zeros(2)
    arrs = [np.ascontiguousarray(a) for a in (f.ops, f.coef, f.src, f.align, f.step_start)]
    phi1, phi2 = np.ascontiguousarray(z.phi1), np.ascontiguousarray(z.phi2)
    gam1, gam2, c = np.ascontiguousarray(z.gam1), np.ascontiguousarray(z.gam2), np.ascontiguousarray(z.c)
    ref = np.ascontiguousarray(sig.ref_counts, dtype=np.int64)
    noise = np.ascontiguousarray(sig.noise_m)
    dist = np.ascontiguousarray(sig.dist_in)
    t0 = time.perf_counter()
    lib.closed_loop(_p(regs, I64P), _p(res, I64P), _p(arrs[0], I64P), _p(arrs[1], I64P), _p(arrs[2], I64P),
                    _p(arrs[3], I64P), _p(arrs[4], I64P), ctypes.c_int64(f.step_start.shape[0] - 1),
                    ctypes.c_int64(f.raw_input), ctypes.c_int64(f.output), ctypes.c_int64(z.order),
                    _p(phi1, F64P), _p(gam1, F64P), _p(phi2, F64P), _p(gam2, F64P), _p(c, F64P), ctypes.c_double(z.d),
                    ctypes.c_double(cfg.plant.input_per_code(cfg.dac_lsb_v)),
                    ctypes.c_double(cfg.plant.output_to_counts(cfg.encoder_resolution_m)),
                    ctypes.c_double(1.0 / cfg.encoder_resolution_m),
                    ctypes.c_int64(1 if cfg.encoder_rounding == "round" else 0),
                    _p(ref, I64P), _p(noise, F64P), _p(dist, F64P), ctypes.c_int64(n), ctypes.c_int64(sig.k_ss),
                    _p(tr_dac, I64P) if record else None, _p(tr_cnt, I64P) if record else None, _p(summ, F64P))
    wall = time.perf_counter() - t0
    return wall, summ, tr_dac, tr_cnt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2_000_000, help="samples of the single-simulation runs")
    ap.add_argument("--quick", action="store_true", help="skip the full paper sweep")
    a = ap.parse_args(argv)
    setup = experiments.PaperSetup()
    cfg = setup.cfg
    ir = setup.ir(1)
    n = a.samples
    sc = Scenario(amplitude_m=10e-6, freq_hz=10.0, noise_level=0.01, noise_model="uniform", disturbance_level=0.1,
                  seed=0, duration_s=n / cfg.rate_hz, t_ss_s=0.5)
    sig = loop.make_signals(sc, cfg)
    # warm up (compile or load the numba cache)
    loop.run_batch([Job(ir, sc)], cfg, parallel=False, signals=[sig])
    loop.run_batch([Job(ir, sc)] * 2, cfg, parallel=True, signals=[sig] * 2)

    # 1. numba, one simulation
    best = []
    for _ in range(3):
        br = loop.run_batch([Job(ir, sc)], cfg, parallel=False, signals=[sig])
        best.append(br.wall_s)
    nb_ns = min(best) / n * 1e9
    rec = loop.run_batch([Job(ir, sc)], cfg, parallel=False, signals=[sig], record=True)

    # 2. gcc -O2 reference, bit for bit
    with tempfile.TemporaryDirectory() as td:
        lib = build_c(Path(td))
        c_walls = [run_c(lib, ir, cfg, sig, False)[0] for _ in range(3)]
        _, csumm, cdac, ccnt = run_c(lib, ir, cfg, sig, True)
    c_ns = min(c_walls) / n * 1e9
    tr = rec.traces[0]
    bit_exact = bool(np.array_equal(tr.dac, cdac) and np.array_equal(tr.counts, ccnt)
                     and csumm[0] == rec.summary[0, 0] and csumm[1] == rec.summary[0, 1])

    # 3. many simulations, both cores
    n_par = 16
    m = max(n // 8, 100_000)
    sc_p = [Scenario(amplitude_m=10e-6, freq_hz=10.0, noise_level=0.01, disturbance_level=0.1, seed=s,
                     duration_s=m / cfg.rate_hz, t_ss_s=0.5) for s in range(n_par)]
    sigs = [loop.make_signals(s, cfg) for s in sc_p]
    jobs = [Job(setup.ir(1 + i % 4), s) for i, s in enumerate(sc_p)]
    loop.run_batch(jobs, cfg, parallel=True, signals=sigs)
    brp = loop.run_batch(jobs, cfg, parallel=True, signals=sigs)
    brs = loop.run_batch(jobs, cfg, parallel=False, signals=sigs)
    par_ns = brp.wall_s / brp.samples * 1e9
    ser_ns = brs.wall_s / brs.samples * 1e9
    same = bool(np.array_equal(brp.summary, brs.summary))

    print(f"closed loop, PI+CgLp No.1, {n} samples (one simulation, one thread):")
    print(f"  numba kernel      {nb_ns:8.1f} ns/sample  {1e9 / nb_ns / 1e6:7.2f} M samples/s")
    print(f"  gcc -O2 C         {c_ns:8.1f} ns/sample  {1e9 / c_ns / 1e6:7.2f} M samples/s")
    print(f"  ratio numba / C   {nb_ns / c_ns:8.2f} x     bit-exact: {'yes' if bit_exact else 'NO'}")
    print(f"{n_par} simulations x {m} samples (4 sequences):")
    print(f"  serial            {ser_ns:8.1f} ns/sample")
    print(f"  parallel (prange) {par_ns:8.1f} ns/sample  speed-up {ser_ns / par_ns:.2f}x on "
          f"{loop.numba.config.NUMBA_NUM_THREADS} threads; identical: {'yes' if same else 'NO'}")
    if not a.quick:
        with tempfile.TemporaryDirectory() as td:
            t0 = time.perf_counter()
            sw = experiments.sensitivity_sweep(td, setup, quiet=True, plot=False)
            t_sweep = time.perf_counter() - t0
            t0 = time.perf_counter()
            tabs = reproduce.run_tables(setup, reproduce.ReproSettings(), quiet=True)
            t_tab = time.perf_counter() - t0
        print(f"paper sweep: 4 seq x 3 noise x {sw.freqs_hz.size} freq = {len(sw.rows)} simulations, "
              f"{sw.samples / 1e6:.1f} M samples: {t_sweep:.2f} s wall (kernel {sw.wall_s:.2f} s)")
        print(f"tables 1/2/3experiment, 5 seeds: {tabs.samples / 1e6:.1f} M samples: {t_tab:.2f} s wall "
              f"(kernel {tabs.wall_s:.2f} s)")
        print(f"sweep + tables: {t_sweep + t_tab:.2f} s (target < 10 s)")
    return 0 if bit_exact and same else 1


if __name__ == "__main__":
    sys.exit(main())
