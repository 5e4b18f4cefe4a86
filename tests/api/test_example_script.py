"""``examples/api_python_control.py`` runs (design from python-control objects, generate, verify with
gcc, one closed-loop step) and builds the design of the spec file, bit for bit.

The spec file is ``examples/free_mass_notch.toml``.  The script's
design uses resetfx's own ``notch`` and ``lowpass2`` kinds for those two blocks, so its IR digest equals
the spec file's.  With the same blocks given as python-control transfer functions (``kind = "tf"``) the
digests cannot be equal: the IR records each block's kind as its role (``custom`` instead of
``notch``/``lowpass``), and the digest hashes the whole IR.  For that variant the test compares what
can be compared: the whole IR with those two role labels set aside (registers, formats, bounds,
coefficients, shifts, steps) is equal.
"""
from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from resetfx.fixedpoint.ir import to_json
from resetfx.flow.pipeline import design_from_spec
from resetfx.flow.spec import load_spec

import control  # noqa: E402,F401  the example uses python-control: the test extra installs it; missing is a failure

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "examples" / "api_python_control.py"
TOML = ROOT / "examples" / "free_mass_notch.toml"


@pytest.fixture(scope="module")
def spec_design():
    return design_from_spec(load_spec(TOML))


def _example_module():
    spec = importlib.util.spec_from_file_location("api_python_control", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)         # the script's main() is guarded by __name__ == "__main__"
    return mod


@pytest.mark.tools
def test_the_example_runs_and_prints_the_spec_files_digest(tmp_path, spec_design):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, str(SCRIPT), str(out)], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    digest = re.search(r"^IR digest: ([0-9a-f]{16})$", r.stdout, flags=re.M)
    assert digest, r.stdout
    assert digest.group(1) == spec_design.ir.digest()
    assert "settled: yes" in r.stdout and "verification: bit-exact" in r.stdout
    c_file = out / "firmware" / "free_mass_notch.c"
    assert c_file.is_file() and (out / "firmware" / "free_mass_notch.v").is_file()
    manifest = json.loads((out / "firmware" / "manifest.json").read_text())
    assert manifest["ir_digest"] == spec_design.ir.digest()


def _without_block_roles(ir) -> dict:
    d = json.loads(to_json(ir))
    for b in d["blocks"]:
        b.pop("role")
    return d


def test_control_tf_blocks_give_the_same_ir_but_for_the_role_labels(spec_design):
    d = _example_module().build_design(control_blocks=True)
    roles = {b["name"]: b["role"] for b in json.loads(to_json(d.ir))["blocks"]}
    assert (roles["notch"], roles["lp2"]) == ("custom", "custom")
    assert d.ir.digest() != spec_design.ir.digest()
    assert _without_block_roles(d.ir) == _without_block_roles(spec_design.ir)
