"""A motion controller for a free mass with a resonance, built in Python from python-control objects.

The design of ``examples/free_mass_notch.toml``, written with the Python API (``docs/api.md``) instead
of a spec file:

* the plant, a 2 kg Lorentz-actuated free mass with a lightly damped 1.2 kHz mode, volts -> metres,
  with a 5 us amplifier delay, as a python-control ``TransferFunction``: the rigid body 1/(m s^2)
  plus the mode 0.125/(s^2 + 2 z w s + w^2), summed by python-control;
* the controller, a ``custom`` chain PI -> lead -> FORE (a CgLp) -> notch -> second-order low-pass,
  the PI gain ``"auto"``: tuned for the describing-function crossover at ``wc_hz = 100``.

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
import sys
import tempfile
import time
from pathlib import Path

import control

import resetfx
from resetfx.core.errors import ToolError
from resetfx.toolchain.tools import verilator_command

# -- the plant -----------------------------------------------------------------------------------
MASS_KG = 2.0
MODE_HZ = 1200.0          # the structural mode
MODE_DAMPING = 0.02
MODE_GAIN = 0.125         # residue of the mode, m/V s^2
INPUT_DELAY_S = 5e-6      # amplifier delay, modelled exactly in the loop emulator

# -- the controller ------------------------------------------------------------------------------
WC_HZ = 100.0             # DF crossover the PI gain is tuned for
NOTCH_DEPTH_DB, NOTCH_POLE_DAMPING = 30.0, 0.3
LOWPASS_HZ, LOWPASS_DAMPING = 3500.0, 0.5

#: |e| (encoder counts) at or below which the step counts as settled: the encoder's own quantisation
SETTLED_COUNTS = 2


def plant_tf() -> control.TransferFunction:
    """P(s) = 1/(m s^2) + r/(s^2 + 2 z w s + w^2), metres per volt: python-control sums the two."""
    w = 2 * math.pi * MODE_HZ
    return control.tf([1.0], [MASS_KG, 0.0, 0.0]) + control.tf([MODE_GAIN], [1.0, 2 * MODE_DAMPING * w, w * w])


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
        from resetfx.model.notch import notch_dampings
        zz, zp = notch_dampings(MODE_HZ, depth_db=NOTCH_DEPTH_DB, pole_damping=NOTCH_POLE_DAMPING)
        notch = notch_tf(MODE_HZ, zz, zp)
        lp2 = lowpass2_tf(LOWPASS_HZ, LOWPASS_DAMPING)
    else:
        notch = {"kind": "notch", "freq_hz": MODE_HZ, "depth_db": NOTCH_DEPTH_DB, "pole_damping": NOTCH_POLE_DAMPING}
        lp2 = {"kind": "lowpass2", "freq_hz": LOWPASS_HZ, "damping": LOWPASS_DAMPING}
    return {
        "type": "custom",
        "sequence": ["pi", "lead", "reset", "notch", "lp2"],
        "wc_hz": WC_HZ,
        "blocks": {
            "pi": {"kind": "pi", "kp": "auto", "wi_hz": 10.0},
            "lead": {"kind": "lead", "wd_hz": 10.0, "wt_hz": 1000.0},
            "reset": {"kind": "fore", "wr_hz": 200.0, "gamma": 0.0},
            "notch": notch,
            "lp2": lp2,
        },
    }


def spec_tables(control_blocks: bool = False) -> dict:
    """The keyword arguments of :func:`resetfx.spec` / :func:`resetfx.design` for this design."""
    plant = resetfx.plant(plant_tf(), input_unit="V", output_unit="m", input_delay_s=INPUT_DELAY_S)
    return {"plant": plant, "controller": controller(control_blocks), "name": "free_mass_notch"}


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

    try:
        verilator_command()            # resetfx's own rule: RESETFX_VERILATOR, PATH, the verilator wheel
        verilator = True
    except ToolError:
        verilator = False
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
