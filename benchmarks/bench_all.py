"""Every speed figure of issue 14 in one run, each section printed as soon as it is measured.

Run:  PYTHONPATH=src python benchmarks/bench_all.py [--quick] [--samples N] [--repeats R] [--skip-cli]

Prints, in this order (flushed after each line, so a slow section never hides a finished one):

0. the CPU model, its vector extensions, numba's vector width for the kernels
   (:mod:`resetfx.emulation.vector_width`), the thread count and the load average;
1. the single run (paper PI+CgLp No.1, one thread, ``--samples`` samples): the specialised numba
   loop a fault-free job runs in (``sim_fixed``) against gcc -O2 and gcc -O3 -march=native builds of
   the generated C closed loop (``templates/bench/closed_loop.c.j2``), best of ``--repeats``
   interleaved runs, CPU nanoseconds per sample (thread time: what a shared machine distorts
   least) and the ratio; checked bit for bit against the C;
2. the batched kernel on the paper's sweep mix (the jobs of the sensitivity sweep and of the
   tables, kernels compiled ahead): which back-end ran (C or numba, :mod:`resetfx.emulation.batch_backend`;
   ``RESETFX_BATCH_BACKEND`` picks one) and, for C, the compiler's CPU seconds for one IR's kernel
   built cold; aggregate M samples/s over all threads (kernel wall time, best of at least
   :data:`MIX_REPEATS` repetitions even with ``--quick``: one repetition is a fifth of a second, and
   the best of two ranged from 89 to 117 M/s on one quiet machine in one day), CPU
   ns per sample and per lane-sample (lanes as the kernel steps them: whole vectors), cores busy
   (kernel CPU / kernel wall), lanes busy, the ratio to the scalar limit of the machine (two
   gcc -O2 single-simulation runs at once, measured here) and the per-core equivalent; checked equal
   to the scalar kernels (skipped with ``--quick``: the scalar kernels take seconds);
3. unless ``--skip-cli``: ``resetfx reproduce`` warm and cold (cold: a fresh ``NUMBA_CACHE_DIR``
   and kernel cache in a temporary folder, so every kernel is compiled) and ``resetfx build`` of the
   default design warm (its verification rows reused: identical sources, vectors and tool), and
   once more with ``--reverify`` (every row's tool run, tool builds cached), as subprocesses, wall
   and CPU seconds, against the targets (< 5 s, < 15 s, < 15 s wall; the target is the warm build's);
   then the warm build of the paper's four-member bundle (``examples/bundle_paper.toml``, no target).

``--quick``: 200 000 samples, 2 repeats (the sweep mix: :data:`MIX_REPEATS`), no scalar-kernel
comparison, one warm run per command.
The machine may be shared: compare ratios measured in the same run, and read the load lines.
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

import numba  # noqa: E402

import bench_common as bb  # noqa: E402
import bench_loop as bl  # noqa: E402
from resetfx.emulation import batch_backend, batch_c, batch_kernel, kernel_args as ka, signals, vector_width  # noqa: E402
from resetfx.emulation.batch import Job, prepare_fast_kernels  # noqa: E402
from resetfx.emulation.config import Scenario  # noqa: E402
from resetfx.experiments import paper  # noqa: E402

TARGETS = {"reproduce warm": 5.0, "reproduce cold": 15.0, "build warm": 15.0}


#: Fewest repetitions of the sweep mix (each about 0.2 s of kernel time), best reported.
MIX_REPEATS = 5

def say(text: str = "") -> None:
    print(text, flush=True)


def single_run(setup, n: int, repeats: int, workdir: Path) -> dict:
    """CPU ns per sample of the numba single run (the loop run_batch picks for a fault-free job)
    and of gcc -O2 / -O3 -march=native builds of the generated C loop; bit-exactness."""
    cfg, ir = setup.cfg, setup.ir(1)
    sc = Scenario(amplitude_m=10e-6, freq_hz=10.0, noise_level=0.01, noise_model="uniform", disturbance_level=0.1,
                  seed=0, duration_s=n / cfg.rate_hz, t_ss_s=0.5)
    sig = signals.make_signals(sc, cfg)
    prepare_fast_kernels([ir], cfg, batched=False)
    ctrl = ka.controller_tables([ir], cfg)
    order = int(ctrl.phi1_all[0].shape[0])
    entry = batch_kernel.sim_entry(order, False, False)
    fn = batch_kernel.batch_kernel(ir, order, strict=True).module.sim_fixed
    jt = ka.job_tables([Job(ir, sc)], [sig], [0])
    hw = ka.loop_constants(cfg)
    out = ka.trace_tables(n, 1, False)

    def numba_run():
        fn(ka._registers(0, ctrl), ka._plant_view(0, ctrl), hw, ka._job_view(0, jt), ka._trace_view(0, jt, out))

    libs = {"O2": bl.build_generated(ir, workdir)}
    o3 = workdir / "o3"
    o3.mkdir()
    libs["O3n"] = bb.build_generated_flags(ir, o3, ["-O3", "-march=native"])
    numba_run()
    cpu = {k: [] for k in ("numba", "O2", "O3n")}
    for _ in range(repeats):
        for k in cpu:
            c0 = time.thread_time()
            if k == "numba":
                numba_run()
            else:
                bl.run_generated(libs[k], ir, cfg, sig, False)
            cpu[k].append(time.thread_time() - c0)
    gsumm = bl.run_generated(libs["O2"], ir, cfg, sig, False)[1]
    same = bool(np.array_equal(np.delete(out.summ[0], 5), np.delete(gsumm, 5)))   # the C counts no overflows
    ns = {k: min(v) / n * 1e9 for k, v in cpu.items()}
    limit = bb.scalar_limit(libs["O2"], ir, cfg, sig, n, max(2, repeats // 2))
    return {"ns": ns, "same": same, "entry": entry, "limit": limit}


def c_compile_cpu(ir, order: int) -> float:
    """CPU seconds the C compiler takes for the batched kernel (``block``) of ``ir``, built into a
    throw-away cache (the children's CPU time: the compiler runs as a child process)."""
    from resetfx.toolchain.tools import cc_command
    src = batch_c.render(ir, order)
    cc = tuple(cc_command())
    with tempfile.TemporaryDirectory() as td, bb.env_set("RESETFX_KERNEL_CACHE", td):
        t0 = os.times()
        batch_c.build(src, batch_c.entry_key(src, cc), cc)
        t1 = os.times()
    return (t1.children_user + t1.children_system) - (t0.children_user + t0.children_system)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer samples and repeats, no scalar-kernel comparison")
    ap.add_argument("--samples", type=int, default=None, help="samples of the single run (default 1e6, quick 2e5)")
    ap.add_argument("--repeats", type=int, default=None, help="interleaved repetitions, best reported (5, quick 2)")
    ap.add_argument("--skip-cli", action="store_true", help="skip resetfx reproduce / build")
    a = ap.parse_args(argv)
    n = a.samples or (200_000 if a.quick else 1_000_000)
    reps = a.repeats or (2 if a.quick else 5)
    say(f"CPU: {bb.cpu_model()} ({os.cpu_count()} logical CPUs; {bb.cpu_flags()}); kernels compiled for "
        f"{vector_width.vector_bits()}-bit vectors ({vector_width.vector_lanes()} int64 lanes); numba "
        f"{numba.__version__}, {numba.get_num_threads()} threads; load {bb.load()}")
    setup = paper.PaperSetup()
    cfg = setup.cfg
    ok = True
    with tempfile.TemporaryDirectory() as td:
        r = single_run(setup, n, reps, Path(td))
    ns = r["ns"]
    say(f"1. single run, {n} samples, one thread, best of {reps} (CPU ns per sample; load {bb.load()}):")
    say(f"   numba ({r['entry']}) {ns['numba']:6.1f}   gcc -O2 {ns['O2']:6.1f}   gcc -O3 -march=native {ns['O3n']:6.1f}")
    say(f"   ratio numba / gcc -O2 {ns['numba'] / ns['O2']:.2f} x (target <= 1.0), numba / gcc -O3 -march=native "
        f"{ns['numba'] / ns['O3n']:.2f} x; bit-exact with the C: {'yes' if r['same'] else 'NO'}")
    ok &= r["same"]
    studies = bb.sweep_mix(setup)
    irs = list({j.controller: None for jobs in studies for j in jobs})
    t0 = time.perf_counter()
    # numba's batched kernels, compiled ahead: what a long study runs (batch_backend.block_kernel)
    prepare_fast_kernels(irs, cfg, batched="numba", scalar=not a.quick)
    t_prep = time.perf_counter() - t0
    mix_reps = max(reps, MIX_REPEATS)
    bat = bb.run_mix(studies, cfg, True, mix_reps)
    agg = bat[1] / bat[2]
    per = bat[5] / max(1, bat[3]) * 1e9
    say(f"2. paper sweep mix: {sum(len(j) for j in studies)} jobs of {len(irs)} IRs, {bat[1] / 1e6:.1f} M samples, "
        f"{numba.get_num_threads()} threads, best of {mix_reps} (numba's kernels ready in {t_prep:.1f} s; "
        f"load {bb.load()}):")
    if batch_backend.backend() == "c":
        # the C kernels, forced: what a short or first run uses (half a second of compile per IR)
        with bb.env_set(batch_backend.BACKEND_ENV, "c"):
            cbat = bb.run_mix(studies, cfg, True, mix_reps)
        ok &= bool(np.array_equal(bat[0], cbat[0]))
        cost = c_compile_cpu(irs[0], int(ka.controller_tables([irs[0]], cfg).phi1_all[0].shape[0]))
        say(f"   C kernel ({batch_backend.describe()}; {cost:.2f} CPU-s to compile one IR's block, cold): "
            f"{cbat[1] / cbat[2] / 1e6:6.1f} M samples/s aggregate, CPU {cbat[5] / max(1, cbat[3]) * 1e9:.1f} ns per "
            f"sample; identical results to numba's: {'yes' if np.array_equal(bat[0], cbat[0]) else 'NO'}")
    say(f"   numba batched kernel {agg / 1e6:6.1f} M samples/s aggregate (kernel wall {bat[2]:.3f} s, CPU {bat[5]:.3f} s: "
        f"{bat[5] / max(bat[2], 1e-9):.2f} cores busy; "
        f"target 100: {'met' if agg >= 100e6 else 'NOT met'}); {bat[3] / bat[1] * 100:.0f} % of the samples batched, "
        f"lanes busy {bat[3] / max(1, bat[4]) * 100:.1f} %")
    say(f"   CPU {per:.1f} ns per sample ({bat[5] / max(1, bat[4]) * 1e9:.1f} per lane-sample): one core does "
        f"{1e3 / per:.0f} M samples/s, two {2e3 / per:.0f} M")
    say(f"   scalar limit (two gcc -O2 runs at once) {r['limit'] / 1e6:.1f} M samples/s: batched / limit "
        f"{agg / r['limit']:.2f} x wall; per core batched vs gcc -O2 single run {ns['O2'] / per:.2f} x (CPU)")
    if not a.quick:
        sca = bb.run_mix(studies, cfg, False, 1)
        same_mix = bool(np.array_equal(bat[0], sca[0]))
        ok &= same_mix
        say(f"   scalar kernels {sca[1] / sca[2] / 1e6:6.1f} M samples/s; identical results: {'yes' if same_mix else 'NO'}")
    if not a.skip_cli:
        # the commands run as a user's do: Python keeps the bytecode of the modules it compiles (a
        # shell with PYTHONDONTWRITEBYTECODE=1 made every run compile resetfx's source, 0.3 s, and
        # each generated kernel module anew: an editable install has no other bytecode)
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        with tempfile.TemporaryDirectory() as td:
            tdp = Path(td)
            # cold: every cache empty (numba's, the kernel sources, the design searches, the tool builds)
            cold_env = dict(env, RESETFX_KERNEL_CACHE=str(tdp / "kernels"), NUMBA_CACHE_DIR=str(tdp / "numba"),
                            RESETFX_CACHE_DIR=str(tdp / "cache"), RESETFX_HDL_CACHE=str(tdp / "hdl"))
            say(f"3. commands (wall / CPU seconds; load {bb.load()}):")
            times = {}
            times["reproduce cold"] = bb.cli(["reproduce", "-q", "-o", str(tdp / "r0")], cold_env, td)
            say(f"   resetfx reproduce cold {times['reproduce cold'][0]:6.1f} / {times['reproduce cold'][1]:6.1f}")
            warm = [bb.cli(["reproduce", "-q", "-o", str(tdp / f"r{i + 1}")], cold_env, td) for i in range(1 if a.quick else 2)]
            times["reproduce warm"] = min(warm, key=lambda t: t[1])
            say(f"   resetfx reproduce warm {times['reproduce warm'][0]:6.1f} / {times['reproduce warm'][1]:6.1f}")
            # warm: the same output folder again, as a user's rerun (the shared HDL cache holds the tool
            # builds and the records of the verified rows)
            bb.cli(["build", "-q", "-o", str(tdp / "b0")], cold_env, td)
            builds = [bb.cli(["build", "-q", "--force", "-o", str(tdp / "b0")], cold_env, td)
                      for _ in range(1 if a.quick else 2)]
            times["build warm"] = min(builds, key=lambda t: t[1])
            say(f"   resetfx build warm     {times['build warm'][0]:6.1f} / {times['build warm'][1]:6.1f}"
                "   (verification rows reused: identical sources, vectors and tool)")
            # the same, every verification row's tool run again (its builds cached): what a changed
            # design or resetfx costs on top of the emulator
            rever = bb.cli(["build", "-q", "--force", "--reverify", "-o", str(tdp / "b0")], cold_env, td)
            say(f"   resetfx build --reverify {rever[0]:4.1f} / {rever[1]:6.1f}   (every row's tool run, tool builds cached)")
            # the paper's four sequences in one bundle (no target; docs/bundle.md): warm as above
            bundle = str(HERE.parent / "examples" / "bundle_paper.toml")
            bb.cli(["build", bundle, "-q", "-o", str(tdp / "bb")], cold_env, td)
            bw = bb.cli(["build", bundle, "-q", "--force", "-o", str(tdp / "bb")], cold_env, td)
            say(f"   resetfx build, bundle  {bw[0]:6.1f} / {bw[1]:6.1f}   (examples/bundle_paper.toml, four members, "
                "warm, rows reused)")
            say("   targets (wall): " + ", ".join(f"{k} < {v:g} s {'met' if times[k][0] < v else 'NOT met'}"
                                             for k, v in TARGETS.items()))
    say(f"load after: {bb.load()}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
