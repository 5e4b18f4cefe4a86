"""Determinism: the same inputs and seed give the same bits and the same generated files, across
runs, across hash seeds and across one-core and two-core execution (NUMBA_NUM_THREADS=1 vs 2).

The fingerprint (``python tests/flow/test_determinism.py --emit``) covers: random fuzz designs and their
input vectors, the quantised IR (JSON hash), the rendered C and Verilog (bytes), the emulator's
DAC codes, states and overflow counts (numba kernel), the closed-loop batch simulation (numba
``prange`` over jobs: its summary statistics and traces), and the CLI's output files.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"
if str(SRC) not in sys.path:
    sys.path.insert(0, str(SRC))

HAVE_GCC = shutil.which("gcc") is not None


def _h(data) -> str:
    if isinstance(data, np.ndarray):
        data = np.ascontiguousarray(data).tobytes() + str(data.dtype).encode() + str(data.shape).encode()
    elif isinstance(data, str):
        data = data.encode()
    return hashlib.sha256(data).hexdigest()[:20]


def _irs():
    from resetfx.model import discretise
    from resetfx.model.paper import PiCgLpDesign
    from resetfx.verification import fuzz_design
    from resetfx.fixedpoint import quantise
    out = {}
    design = PiCgLpDesign(kp=43.48, gamma=-0.3)
    for seq in (1, 2, 3, 4):
        dc = discretise.discretise(design.controller(seq, shaping=seq % 2 == 0), 20_000)
        out[f"paper_seq{seq}"] = quantise.build_ir(dc, quantise.POLICIES["compact"])
    n = 0
    i = 0
    while n < 6:
        d = fuzz_design.random_design(np.random.default_rng([2024, i]), name=f"fz{i}", narrow_prob=0.0)
        i += 1
        try:
            out[d.name] = d.build_ir()
        except Exception:
            continue
        n += 1
    return out


def fingerprint() -> dict:
    """Hashes of everything the determinism tests compare (run in a subprocess per configuration)."""
    from resetfx.emulation import batch, config, emulate, float_controller
    from resetfx.verification import fuzz_design, inputs
    from resetfx.fixedpoint import ir as irmod
    from resetfx.codegen import c_lang
    fp: dict = {}
    fp["designs"] = _h(json.dumps([fuzz_design.random_design(np.random.default_rng([99, i]), name=f"fz{i}").to_dict()
                                   for i in range(50)], sort_keys=True))
    fp["inputs"] = {k: _h(inputs.make_input(k, 30_000, 14, 5)) for k in inputs.INPUT_KINDS}
    try:
        from resetfx.codegen import verilog_lang
    except ImportError:
        verilog_lang = None
    irs = _irs()
    for name, ir in irs.items():
        entry = {"ir_json": _h(irmod.to_json(ir)), "digest": ir.digest(), "text": _h(irmod.to_text(ir))}
        entry["c"] = {k: _h(v) for k, v in sorted(c_lang.render_c(ir).items())}
        if verilog_lang is not None:
            entry["verilog"] = {k: _h(v) for k, v in sorted(verilog_lang.render_verilog(ir).items())}
        e = inputs.standard_set(ir, 60_000, seed=3)
        tr = emulate.run_controller(ir, e, record_states=True)
        entry["emulator"] = [_h(tr.dac), _h(tr.states), _h(tr.resets), json.dumps(tr.overflow_events, sort_keys=True)]
        fp[name] = entry
    # closed loop: many jobs over the numba thread pool (prange) vs serially
    ctrls = [irs["paper_seq1"], irs["paper_seq2"], float_controller.FloatLoopController(_irs_dc())]
    jobs = [batch.Job(c, config.Scenario(freq_hz=f, noise_level=0.01, disturbance_level=0.1, seed=s, settle_min_s=0.1,
                                      measure_min_s=0.1))
            for c in ctrls for f, s in ((5.0, 1), (40.0, 2))]
    par = batch.run_batch(jobs, record=True, parallel=True)
    ser = batch.run_batch(jobs, record=True, parallel=False)
    fp["loop_parallel"] = [_h(par.summary)] + [_h(t.dac) + _h(t.position_m) for t in par.traces]
    fp["loop_serial"] = [_h(ser.summary)] + [_h(t.dac) + _h(t.position_m) for t in ser.traces]
    return fp


def _irs_dc():
    from resetfx.model import discretise
    from resetfx.model.paper import PiCgLpDesign
    return discretise.discretise(PiCgLpDesign(kp=43.48).controller(1), 20_000)


def _run_fingerprint(threads: int, hashseed: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(SRC), "NUMBA_NUM_THREADS": str(threads), "PYTHONHASHSEED": str(hashseed)}
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--emit"], capture_output=True, text=True,
                          env=env, cwd=str(ROOT), timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def fingerprints():
    return {"1core": _run_fingerprint(1, 0), "2core": _run_fingerprint(2, 12345)}


def test_same_bits_on_one_and_two_cores_and_any_hash_seed(fingerprints):
    a, b = fingerprints["1core"], fingerprints["2core"]
    assert a.keys() == b.keys()
    for k in a:
        assert a[k] == b[k], f"{k} differs between NUMBA_NUM_THREADS=1/PYTHONHASHSEED=0 and 2/12345"


def test_parallel_closed_loop_equals_serial(fingerprints):
    for fp in fingerprints.values():
        assert fp["loop_parallel"] == fp["loop_serial"]


def test_in_process_run_matches_the_subprocesses(fingerprints):
    fp = fingerprint()
    assert fp == fingerprints["1core"]


def test_repeated_builds_give_identical_ir_and_code():
    from resetfx.verification import fuzz_design
    from resetfx.fixedpoint import ir as irmod, ir_load
    from resetfx.codegen import c_lang
    for i in range(5):
        d1 = fuzz_design.random_design(np.random.default_rng([31, i]), name="fzd", narrow_prob=0.0)
        d2 = fuzz_design.random_design(np.random.default_rng([31, i]), name="fzd", narrow_prob=0.0)
        try:
            a = d1.build_ir()
        except Exception:
            continue
        b = d2.build_ir()
        assert irmod.to_json(a) == irmod.to_json(b)
        assert c_lang.render_c(a) == c_lang.render_c(b)
        # and after a JSON round trip
        assert c_lang.render_c(ir_load.from_json(irmod.to_json(a))) == c_lang.render_c(a)


@pytest.mark.tools
@pytest.mark.skipif(not HAVE_GCC, reason="gcc not installed")
def test_fuzz_run_is_a_function_of_its_seed(tmp_path):
    from resetfx.app.fuzz_cli import FolderSink
    from resetfx.verification import fuzz, fuzz_design
    a = fuzz.run_fuzz(None, 3, FolderSink(tmp_path / "a"), max_designs=4, n_samples=2_000)
    b = fuzz.run_fuzz(None, 3, FolderSink(tmp_path / "b"), max_designs=4, n_samples=2_000)
    strip = lambda s: {k: v for k, v in s.to_dict().items() if k not in ("seconds", "designs_per_s")}
    assert strip(a) == strip(b)
    c = fuzz.run_fuzz(None, 4, FolderSink(tmp_path / "c"), max_designs=4, n_samples=2_000)
    assert (fuzz_design.random_design(np.random.default_rng([3, 0]))
            != fuzz_design.random_design(np.random.default_rng([4, 0])))
    assert c.designs == 4


def _cli_files(out: Path, argv: list[str], threads: int) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(SRC), "NUMBA_NUM_THREADS": str(threads), "PYTHONHASHSEED": str(threads)}
    proc = subprocess.run([sys.executable, "-m", "resetfx.app.cli", *argv, "-o", str(out), "-q"], capture_output=True,
                          text=True, env=env, cwd=str(ROOT), timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return {p.relative_to(out).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(out.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("command", ["analyse", "compare", "generate"])
def test_cli_output_files_are_byte_identical_on_one_and_two_cores(command, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text('name = "det_ctrl"\n[controller]\nsequence = 2\nshaping = true\ngamma = -0.2\n'
                    '[fixed_point]\nsignal_bits = 24\nstate_bits = 28\ncoef_bits = 18\n', encoding="utf-8")
    a = _cli_files(tmp_path / "one", [command, str(spec)], 1)
    b = _cli_files(tmp_path / "two", [command, str(spec)], 2)
    assert len(a) >= 3
    assert a == b


if __name__ == "__main__":  # pragma: no cover - the subprocess side of the tests above
    if "--emit" in sys.argv:
        print(json.dumps(fingerprint(), sort_keys=True))
