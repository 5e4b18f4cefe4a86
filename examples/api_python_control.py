"""A motion controller for a free mass with a resonance, built in Python from python-control objects.

The design of ``examples/free_mass_notch.toml``, written with the Python API (``docs/api.md``) instead
of a spec file:

* the plant, a 2 kg Lorentz-actuated free mass with a lightly damped 1.2 kHz mode, volts -> metres,
  with a 5 us amplifier delay, as a python-control ``TransferFunction``
  P(s) = 1 / (m s^2 (s^2/w^2 + 2 z s/w + 1));
* the controller, a ``custom`` chain lead -> FORE (the paper's CgLp, sequence 1) -> PI -> notch ->
  second-order low-pass, the PI gain ``"auto"``: tuned for the describing-function crossover at
  ``wc_hz = 100``.

Which blocks are python-control objects.  The API takes both: a python-control ``TransferFunction``
block becomes a ``kind = "tf"`` block, or a block is one of resetfx's own kinds (a dict, as the spec's
``[controller.blocks.NAME]`` table).  The design below uses resetfx's ``notch`` and ``lowpass2`` kinds,
because the IR records each block's kind as its role and so the IR digest is then the spec file's, bit
for bit.  The same notch and low-pass written as python-control transfer functions (:func:`notch_tf`,
:func:`lowpass2_tf`, with the coefficients the kinds compute) are realised identically — same state
space, same quantised arithmetic — and their IR differs only in those two role labels (``custom``
instead of ``notch``/``lowpass``); the script checks the realisation, ``tests/api/test_example_script.py``
the IR.  The lead, the reset element and the PI with its ``"auto"`` gain have no python-control
equivalent, so they are always the spec's block tables.

Then: the quantised IR (its digest is printed; it names every coefficient, shift and format), the C
and Verilog written into an output folder, the bit-exact verification (gcc; Verilator when it is
installed; small sample counts), and one closed-loop step printing max |e| after settling.

Run::

    python examples/api_python_control.py [OUT_DIR]      # default: a temporary folder

Needs python-control (``pip install resetfx[control]``).  Exit status 0 when the verification is
bit-exact, the step settles and the control.tf blocks are realised as the kinds are.
"""
from __future__ import annotations

import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import control

import resetfx

# -- the plant -----------------------------------------------------------------------------------
MASS_KG = 2.0
MODE_HZ = 1200.0          # the structural mode
MODE_DAMPING = 0.02
INPUT_DELAY_S = 5e-6      # amplifier delay, modelled exactly in the loop emulator

# -- the controller ------------------------------------------------------------------------------
WC_HZ = 100.0             # DF crossover the PI gain is tuned for
NOTCH_ZERO_DAMPING, NOTCH_POLE_DAMPING = 0.017, 0.17       # -20 dB at MODE_HZ
LOWPASS_HZ, LOWPASS_DAMPING = 3000.0, 0.7

#: |e| (encoder counts) at or below which the step counts as settled: the encoder's own quantisation
SETTLED_COUNTS = 2


def plant_tf() -> control.TransferFunction:
    """P(s) = 1 / (m s^2 (s^2/w^2 + 2 z s/w + 1)), metres per volt."""
    w = 2 * math.pi * MODE_HZ
    return control.tf([1.0], [MASS_KG / w**2, 2 * MODE_DAMPING * MASS_KG / w, MASS_KG, 0.0, 0.0])


def notch_tf(freq_hz: float, zeta_z: float, zeta_p: float) -> control.TransferFunction:
    """(s^2 + 2 zeta_z w s + w^2) / (s^2 + 2 zeta_p w s + w^2), unity gain at DC and high frequency."""
    w = 2 * math.pi * freq_hz
    return control.tf([1.0, 2.0 * zeta_z * w, w * w], [1.0, 2.0 * zeta_p * w, w * w])


def lowpass2_tf(freq_hz: float, zeta: float) -> control.TransferFunction:
    """w^2 / (s^2 + 2 zeta w s + w^2), unity DC gain."""
    w = 2 * math.pi * freq_hz
    return control.tf([w * w], [1.0, 2 * zeta * w, w * w])


def controller(control_blocks: bool = False) -> dict:
    """The ``[controller]`` table; ``control_blocks``: the notch and low-pass as python-control objects."""
    if control_blocks:
        notch = notch_tf(MODE_HZ, NOTCH_ZERO_DAMPING, NOTCH_POLE_DAMPING)
        lp2 = lowpass2_tf(LOWPASS_HZ, LOWPASS_DAMPING)
    else:
        notch = {"kind": "notch", "freq_hz": MODE_HZ, "zero_damping": NOTCH_ZERO_DAMPING,
                 "pole_damping": NOTCH_POLE_DAMPING}
        lp2 = {"kind": "lowpass2", "freq_hz": LOWPASS_HZ, "damping": LOWPASS_DAMPING}
    return {
        "type": "custom",
        "sequence": ["lead", "reset", "pi", "notch", "lp2"],
        "wc_hz": WC_HZ,
        "blocks": {
            "lead": {"kind": "lead", "wd_hz": 12.0, "wt_hz": 800.0},
            "reset": {"kind": "fore", "wr_hz": 15.43, "gamma": 0.0},
            "pi": {"kind": "pi", "kp": "auto", "wi_hz": 5.0},
            "notch": notch,
            "lp2": lp2,
        },
    }


def spec_tables(control_blocks: bool = False) -> dict:
    """The keyword arguments of :func:`resetfx.spec` / :func:`resetfx.design` for this design."""
    plant = resetfx.plant(plant_tf(), input_unit="V", output_unit="m", input_delay_s=INPUT_DELAY_S)
    return {"plant": plant, "controller": controller(control_blocks), "name": "free_mass_notch",
            "fixed_point": {"error_budget_counts": 2.0}}


def build_design(control_blocks: bool = False) -> resetfx.Design:
    """The design: a python-control plant; the blocks as :func:`controller` gives them."""
    return resetfx.design(**spec_tables(control_blocks))


def main(argv: list[str]) -> int:
    """Design, generate, verify and run one closed-loop step; 0 when all of it holds."""
    if len(argv) > 1:
        print("usage: api_python_control.py [OUT_DIR]", file=sys.stderr)
        return 2
    out = Path(argv[0]) if argv else Path(tempfile.mkdtemp(prefix="resetfx_api_"))
    t0 = time.perf_counter()

    design = build_design()
    a = resetfx.analyse(design)
    print(f"design {design.spec.name}: {design.policy.label()}, tuned {design.spec.tuned_gain} = {a['kp']:g}")
    print(f"DF crossover {a['crossover_hz']:.1f} Hz, phase margin {a['phase_margin_deg']:.1f} deg, "
          f"peak sensitivity {a['peak_df_sensitivity']:.2f}")
    print(f"IR digest: {design.ir.digest()}")
    with_tf = resetfx.spec(**spec_tables(control_blocks=True)).controller.blocks
    same = all(x.ss == y.ss for x, y in zip(design.spec.controller.blocks, with_tf))
    print(f"notch and low-pass as control.tf blocks: {'the same' if same else 'a DIFFERENT'} realisation "
          f"({', '.join(f'{b.name}: {b.role}' for b in with_tf if b.name in ('notch', 'lp2'))})")

    files = resetfx.generate(design, out / "firmware")
    print(f"generated {len(files)} files in {out / 'firmware'}: {', '.join(sorted(files))}")

    verilator = shutil.which("verilator") is not None
    report = resetfx.verify(design, n_c=2_000, n_verilog=1_000, verilog=verilator, workdir=out / "verify")
    for row in report.results:
        print(f"  verify {row.target:10s} {row.family:14s} {'bit-exact' if row.ok else row.detail}")
    if not verilator:
        print("  (verilator not found: Verilog not simulated)")

    run = resetfx.simulate(design, reference="step", amplitude_m=10e-6, duration_s=0.2, t_ss_s=0.15)
    s = run.summary
    max_e = int(s["max_abs_e_counts"])
    settled = max_e <= SETTLED_COUNTS and not s["diverged"] and not s["dac_saturated"]
    print(f"closed-loop step 10 um: max |e| = {max_e} counts after 0.15 s, {int(s['resets'])} resets, "
          f"max |DAC| = {int(s['max_abs_dac_all'])} codes, settled: {'yes' if settled else 'no'}")
    print(f"verification: {'bit-exact' if report.ok else 'MISMATCH'}; {time.perf_counter() - t0:.1f} s")
    return 0 if report.ok and settled and same else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
