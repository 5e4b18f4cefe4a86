"""The firmware's identity does not depend on the CPU that generated it.

numpy's OpenBLAS picks its kernel per CPU (``SkylakeX`` on AVX-512 Intel, ``Haswell`` on AMD and
older Intel, ``Prescott`` on old x86-64), and numpy's own SIMD loops are dispatched per CPU too; both
change float results in the last bits.  ``OPENBLAS_CORETYPE`` and ``NPY_DISABLE_CPU_FEATURES`` make
this machine compute what another machine computes, so the paper set (and the IRs of the examples
and of 8 fuzzed designs, half of them with complex poles) is generated here under each
of them (in subprocesses: both are read when numpy loads) and the IRs, digests and every generated
file must be identical, and equal to the committed ``generated/`` folder.  Time zone and locale are
varied on the way (nothing the firmware holds may depend on them either).

The same check failed before the exact path (:mod:`resetfx.model.exact`): range bounds of the shaping
designs differed in the last digits between ``Haswell`` and ``SkylakeX``.
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"

_EMIT = r"""
import hashlib, json, sys
from resetfx.flow.generate import paper_set_files
from resetfx.flow.pipeline import design_from_spec
from resetfx.flow.spec import parse_spec
from resetfx.flow.generate import PAPER_SET, paper_spec
out = {"files": {}, "digests": {}}
for folder, files in paper_set_files().items():
    for name, text in files.items():
        out["files"][f"{folder}/{name}"] = hashlib.sha256(text.encode()).hexdigest()
for seq, shaping in PAPER_SET:
    d = design_from_spec(paper_spec(seq, shaping))
    out["digests"][d.spec.name] = d.ir.digest()
# the examples (integrating plants, complex-pole blocks in 2x2 modal form, notch, auto gains) and
# fuzzed designs with complex poles: their realisation and range proof take other paths
from pathlib import Path
from resetfx.flow.spec import load_spec
for p in sorted(q for q in Path("examples").glob("*.toml") if not q.stem.endswith("_measured")):
    out["digests"]["example " + p.stem] = design_from_spec(load_spec(p)).ir.digest()
import numpy as np
from resetfx.verification import fuzz_design
for i in range(8):
    d = fuzz_design.random_design(np.random.default_rng(5000 + i), name=f"fz{i}", narrow_prob=0.0)
    try:
        out["digests"][f"fuzz {i}"] = d.build_ir().digest()
    except Exception as exc:
        out["digests"][f"fuzz {i}"] = type(exc).__name__
print(json.dumps(out, sort_keys=True))
"""

# (label, environment changes); None removes the variable
CONFIGS = {
    "unset": {"OPENBLAS_CORETYPE": None},
    "Prescott": {"OPENBLAS_CORETYPE": "Prescott", "TZ": "Pacific/Kiritimati"},
    "Haswell": {"OPENBLAS_CORETYPE": "Haswell", "LC_ALL": "C", "TZ": "America/St_Johns"},
    "SkylakeX": {"OPENBLAS_CORETYPE": "SkylakeX", "LANG": "de_DE.UTF-8"},
    # numpy's AVX-512 loops off: what numpy does on a CPU without AVX-512
    "numpy-no-avx512": {"OPENBLAS_CORETYPE": "Haswell",
                        "NPY_DISABLE_CPU_FEATURES": "AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL"},
}


def _emit(changes: dict) -> dict:
    env = {**os.environ, "PYTHONPATH": str(SRC), "NUMBA_NUM_THREADS": "1"}
    for k, v in changes.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    proc = subprocess.run([sys.executable, "-c", _EMIT], capture_output=True, text=True, env=env, cwd=str(ROOT),
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def results() -> dict:
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {label: pool.submit(_emit, changes) for label, changes in CONFIGS.items()}
        return {label: f.result() for label, f in futures.items()}


def test_ir_digests_identical_under_every_blas_kernel(results):
    ref = results["unset"]["digests"]
    assert len(ref) >= 6 + 5 + 8
    assert sum(1 for k, v in ref.items() if k.startswith("fuzz") and len(v) == 16) >= 6
    for label, res in results.items():
        assert res["digests"] == ref, f"IR digests differ under {label}"


def test_generated_files_identical_under_every_blas_kernel(results):
    ref = results["unset"]["files"]
    assert len(ref) >= 30
    for label, res in results.items():
        diff = sorted(k for k in ref if res["files"].get(k) != ref[k])
        assert not diff, f"generated files differ under {label}: {diff}"


def test_every_kernel_reproduces_the_committed_folder(results):
    """Each configuration renders exactly what generated/ holds (manifests hold Yosys figures that
    this flow does not run, so they are compared by tests/flow/test_generated.py instead)."""
    for key, digest in results["unset"]["files"].items():
        if key.endswith("manifest.json"):
            continue
        committed = (ROOT / "generated" / key).read_bytes()
        assert hashlib.sha256(committed).hexdigest() == digest, f"generated/{key} differs from a fresh render"
