"""What the paper's controller does under each fault of resetfx.emulation.faults: the numbers of docs/faults.md.

Run:  PYTHONPATH=src python benchmarks/fault_effects.py [--sequence 1]

The paper's PI+CgLp (default policy, 16-bit DAC, 100 nm encoder, 20 kHz loop) on the default
compactRIO loop:

* encoder glitches: a 10 um step held, no noise or disturbance (a 1-count effect would drown in the
  100 nm noise), one lost (-1) or extra (+1) count at t = 1 s;
* stuck DAC and saturated actuator: the 10 um, 1 Hz sine of the paper's tables, no noise, the fault
  from t = 1.25 s (the reference's crest; it falls through zero at 1.5 s).

For every case the controller's own states come from replaying the error counts it saw through
the emulator (``emulate.run_controller``), which is also what the generated C reproduces.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from resetfx.emulation import emulate  # noqa: E402
from resetfx.emulation.batch import simulate  # noqa: E402
from resetfx.emulation.config import Scenario  # noqa: E402
from resetfx.experiments import paper as experiments  # noqa: E402
from resetfx.emulation.faults import ActuatorSaturation, EncoderGlitch, Faults, StuckDac  # noqa: E402

FS = 20_000


def run(setup, sequence, faults=None, **kw):
    ir = setup.ir(sequence)
    sc = Scenario(**kw, faults=faults)
    r = simulate(ir, setup.cfg, sc, record=True)
    ct = emulate.run_controller(ir, r.trace.error_counts, record_states=True)
    if not np.array_equal(ct.dac, r.trace.dac_command):
        raise RuntimeError("controller replay differs from the loop")
    return ir, r, ct


def recovery_s(e, clean_e, start):
    """Seconds after ``start`` until |e| stays within the clean run's max |e| (same window)."""
    lim = np.max(np.abs(clean_e[start:]))
    bad = np.nonzero(np.abs(e[start:]) > lim)[0]
    return (bad[-1] + 1) / FS if bad.size else 0.0


def glitches(setup, seq):
    base = dict(reference="step", amplitude_m=10e-6, duration_s=3.0, t_ss_s=2.5)
    k0 = FS
    _, r0, _ = run(setup, seq, **base)
    t0 = r0.trace
    tail = slice(-FS // 2, None)
    off0 = np.mean(t0.position_m[tail] / 1e-7 - t0.ref_counts[tail])
    rows = []
    for counts in (-1, +1):
        _, r, _ = run(setup, seq, Faults(encoder_glitches=(EncoderGlitch(k0, counts),)), **base)
        t = r.trace
        off = np.mean(t.position_m[tail] / 1e-7 - t.ref_counts[tail])
        rows.append({
            "counts": counts,
            "count_jump": int(t.counts[k0] - t0.counts[k0]),
            "same_before": bool(np.array_equal(t.position_m[:k0 + 1], t0.position_m[:k0 + 1])),
            "position_shift_counts": off - off0,
            "mean_e_first_50ms": float(np.mean(t.error_counts[k0:k0 + FS // 20])),
            "mean_e_50ms_500ms": float(np.mean(t.error_counts[k0 + FS // 20:k0 + FS // 2])),
            "mean_e_tail": float(np.mean(t.error_counts[tail])),
            "mean_e_tail_clean": float(np.mean(t0.error_counts[tail])),
            "max_abs_e_after": int(np.max(np.abs(t.error_counts[k0:]))),
        })
    return off0, rows


def dac_faults(setup, seq):
    base = dict(amplitude_m=10e-6, freq_hz=1.0, duration_s=4.0, t_ss_s=3.0)
    ir, r0, c0 = run(setup, seq, **base)
    t0 = r0.trace
    integ = [r for r in ir.state_registers if r.can_saturate]
    iname = integ[0].name if integ else None
    ii = c0.state_names.index(iname) if iname else None
    lsb = ir.reg(iname).fmt.lsb if iname else 1.0
    clamp = ir.reg(iname).fmt.max_int * lsb if iname else float("nan")
    clean = {"max_abs_e": int(np.max(np.abs(t0.error_counts[FS:]))), "max_abs_dac": int(np.max(np.abs(t0.dac[FS:]))),
             "integrator_max": float(np.max(np.abs(c0.states[FS:, ii])) * lsb) if iname else float("nan")}
    a = int(1.25 * FS)
    rows = []
    cases = [("stuck", d, 0) for d in (0.05, 0.2, 1.0)] + [("saturated", d, s) for d, s in ((0.01, 1), (0.05, -1), (0.2, 1))]
    for kind, dur, sign in cases:
        b = a + int(dur * FS)
        f = Faults(stuck_dac=(StuckDac(a, b),)) if kind == "stuck" else Faults(saturation=(ActuatorSaturation(a, b, sign),))
        _, r, c = run(setup, seq, f, **base)
        t = r.trace
        row = {"kind": kind, "dur_s": dur, "sign": sign, "dac_out": sorted({int(v) for v in t.dac[a:b]})[:3],
               "cmd_min": int(t.dac_command[a:b].min()), "cmd_max": int(t.dac_command[a:b].max()),
               "max_abs_e_in": int(np.max(np.abs(t.error_counts[a:b]))),
               "max_abs_e_after": int(np.max(np.abs(t.error_counts[b:]))),
               "max_dev_um": float(np.max(np.abs(t.position_m[a:] - t.ref_counts[a:] * 1e-7)) * 1e6),
               "recovery_s": recovery_s(t.error_counts, t0.error_counts, b),
               "input_saturated": int(c.overflow_events.get("e", 0)),
               "dac_node_saturated": int(c.overflow_events.get(ir.output, 0)),
               "resets_in": int(t.resets[a:b].sum())}
        if iname:
            row.update(integrator_end=float(c.states[b - 1, ii] * lsb),
                       integrator_peak=float(np.max(np.abs(c.states[:, ii])) * lsb),
                       integrator_clamped=int(c.overflow_events.get(iname, 0)))
        rows.append(row)
    return iname, clamp, clean, rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequence", type=int, default=1)
    a = ap.parse_args(argv)
    setup = experiments.PaperSetup()
    off0, g = glitches(setup, a.sequence)
    print(f"sequence {a.sequence}; encoder glitch at t = 1 s (10 um step held, no noise); clean run: "
          f"mean(position - reference) = {off0:+.3f} counts over the last 0.5 s")
    print("| glitch | count jump at t=1 s | trajectory identical before | position shift (counts) | "
          "mean e, first 50 ms | mean e, 50-500 ms | mean e, last 0.5 s (clean) | max abs e after |")
    print("|---|---|---|---|---|---|---|---|")
    for r in g:
        print(f"| {r['counts']:+d} | {r['count_jump']:+d} | {'yes' if r['same_before'] else 'no'} | "
              f"{r['position_shift_counts']:+.3f} | {r['mean_e_first_50ms']:+.3f} | {r['mean_e_50ms_500ms']:+.3f} | "
              f"{r['mean_e_tail']:+.4f} ({r['mean_e_tail_clean']:+.4f}) | {r['max_abs_e_after']} |")
    iname, clamp, clean, rows = dac_faults(setup, a.sequence)
    print(f"\nDAC faults at t = 1.25 s of the 10 um 1 Hz sine; clean run (t >= 1 s): max |e| = {clean['max_abs_e']} "
          f"counts, max |DAC| = {clean['max_abs_dac']}, max |{iname}| = {clean['integrator_max']:.3f} "
          f"(anti-windup clamp {clamp:.3f})")
    print("| fault | duration | DAC output | commanded code range | max abs e during (counts) | "
          f"{iname} at end / peak | samples {iname} clamped | input node saturated | max abs e after | "
          "max deviation (um) | back within clean max abs e after |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        name = "stuck DAC" if r["kind"] == "stuck" else f"saturated {'+' if r['sign'] > 0 else '-'}FS"
        print(f"| {name} | {1e3 * r['dur_s']:g} ms | {', '.join(map(str, r['dac_out']))} | "
              f"[{r['cmd_min']}, {r['cmd_max']}] | {r['max_abs_e_in']} | {r['integrator_end']:+.2f} / "
              f"{r['integrator_peak']:.2f} | {r['integrator_clamped']} | {r['input_saturated']} | "
              f"{r['max_abs_e_after']} | {r['max_dev_um']:.1f} | {1e3 * r['recovery_s']:.0f} ms |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
