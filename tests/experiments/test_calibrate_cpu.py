"""A calibration's figures do not depend on the CPU: the surrogate's regression and minimiser run on
OpenBLAS/LAPACK, whose kernels (chosen per CPU) differ in the last bits, and the loop model is a step
function of the unknowns, so a last-bit difference in a round's result could move every later
evaluation.  A two-unknown fit of a small MEASURED file (the emulator's own cells at a known point,
short runs) runs under the BLAS kernels of other CPUs and without numpy's AVX-512 loops; its
fitted values, uncertainties and cells must be identical."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

_FIT = r"""
import json
from resetfx.experiments.calibrate import calibrate
from resetfx.experiments.paper import setup_from_spec
from resetfx.flow.spec import default_spec
from tests.experiments.test_calibrate import SHORT, _tiny
setup = setup_from_spec(default_spec())
m = _tiny(setup, {"plant_gain": 0.8, "noise_scale": 1.0})
cal = calibrate(setup, m, fit=(("plant_gain", (0.5, 1.5)), ("actuator_tau_ms", (0.0, 0.5))), holdout_hz=(),
                seeds=(0,), settings=SHORT, quiet=True, rounds=2)
f = cal.fit
print(json.dumps({"values": f.values, "stderr": f.stderr, "valley": f.valley, "cost": f.cost,
                  "cells": [c.calibrated for c in cal.cells]}))
"""

CONFIGS = {
    "Prescott": {"OPENBLAS_CORETYPE": "Prescott"},
    "SkylakeX": {"OPENBLAS_CORETYPE": "SkylakeX"},
    "numpy-no-avx512": {"OPENBLAS_CORETYPE": "Haswell",
                        "NPY_DISABLE_CPU_FEATURES": "AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL"},
}


def _run(changes: dict) -> dict:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), str(ROOT)]), "NUMBA_NUM_THREADS": "1",
           **changes}
    proc = subprocess.run([sys.executable, "-c", _FIT], capture_output=True, text=True, env=env, cwd=str(ROOT),
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_fit_gives_the_same_figures_under_every_blas_kernel():
    with ThreadPoolExecutor(max_workers=2) as pool:
        got = dict(zip(CONFIGS, pool.map(_run, CONFIGS.values())))
    ref = got["Prescott"]
    # it is a fit, not a constant: the model moved off the nominal point towards the cells (gain and
    # lag trade off on these eight cells, so the values themselves are loose)
    assert ref["values"] != [1.0, 0.0] and ref["cost"] < 0.05
    for label, res in got.items():
        assert res == ref, f"calibration differs under {label}"
