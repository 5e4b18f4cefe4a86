"""The generated VHDL under GHDL against the emulator, bit for bit, through the portable testbench.

One GHDL analysis and one simulation per design for the whole module (the ``runs`` fixture): the
six paper designs, every example spec, fuzzed designs, the hand-written exotic IR of the Verilog
tests (every rounding and fit branch, unsigned registers, a gated node, the raw input read late, a
left shift), a one-step IR (latency 1), and three deliberately broken renders (a coefficient off by
one, valid one cycle early, valid never).  GHDL 2.0 (mcode) simulates about 200-300 samples per CPU
second here, so that run holds about 19 000 samples (1 200 per paper design, 1 000 per other design);
``resetfx verify``'s VHDL row runs every vector family (19 000 samples) of a small design, and
benchmarks/bench_ghdl.py every family of a paper design, 100 000 samples, and prints the speed.
"""
from __future__ import annotations

import importlib.util
import os
import re
from pathlib import Path

import numpy as np
import pytest

from resetfx.codegen import vhdl_lang
from resetfx.core.errors import FormatError, SpecError
from resetfx.emulation import emulate
from resetfx.fixedpoint import ir_load
from resetfx.flow.pipeline import design_from_spec
from resetfx.flow.spec import load_spec
from resetfx.toolchain.tools import has_tool
from resetfx.verification import inputs as vec
from resetfx.verification import vectors
from resetfx.verification.fuzz_design import random_design
from resetfx.verification.vhdl_target import render_vhdl_testbench, verify_vhdl_many

pytestmark = [pytest.mark.tools,
              pytest.mark.skipif(not has_tool("ghdl"), reason="GHDL not installed (apt-get install ghdl)")]

ROOT = Path(__file__).resolve().parents[2]
#: Samples per paper design and per other design in the module's one GHDL run (``_mixed``: 950 edge
#: picks, the rest random small and full range): every design sees limits, sign flips, beyond-range
#: raw inputs, resets and saturation.  The sized families (sines, ramps and steps, zero triggers)
#: run in the ``resetfx verify`` test below, and 1e5 samples of every family per paper design in
#: benchmarks/bench_ghdl.py.
PAPER_SAMPLES, OTHER_SAMPLES = 1_200, 1_000
#: Samples for which each delivered entity runs beside its core (a port map of it).
ENTITY_SAMPLES = 100


def _verilog_test_module():
    """The Verilog tests' hand-written IRs (one definition of them, loaded by path)."""
    spec = importlib.util.spec_from_file_location("_verilog_irs", ROOT / "tests" / "codegen" / "test_codegen_verilog.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _mixed(ir, n: int, seed: int) -> np.ndarray:
    """Part of the edge cases (limits, steps, sign flips, beyond-range raw inputs) and random small
    (resets) and full-range (saturation) inputs, ``n`` samples."""
    edge = vec.edge_cases(ir, seed)
    picks = np.concatenate([edge[2000:2100], edge[4000:4100], edge[4300:5800:3], edge[6800:7050]])
    rest = max(0, n - picks.size)
    return np.concatenate([picks, vec.random_small(ir, rest // 2 + 1, seed + 1),
                           vec.random_full_range(ir, rest - rest // 2, seed + 2)])[:n]


def _edited(ir, module: str, old: str, new: str) -> dict[str, str]:
    (name, text), = vhdl_lang.render_vhdl(ir, module).items()
    assert text.count(old) == 1, old
    return {name: text.replace(old, new)}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    env = os.environ.get("RESETFX_HDL_CACHE")
    return env if env else str(tmp_path_factory.mktemp("ghdl"))


@pytest.fixture(scope="module")
def irs():
    out = {}
    for folder in sorted(p for p in (ROOT / "generated").iterdir() if p.is_dir()):
        out[folder.name] = ir_load.from_json((folder / "ir.json").read_text())
    for path in sorted(p for p in (ROOT / "examples").glob("*.toml") if not p.stem.endswith("_measured")):
        spec = load_spec(path)
        if spec.bundle is not None:
            continue            # a bundle: tests/verification/test_bundle_vhdl.py
        out[f"example_{path.stem}"] = design_from_spec(spec).ir
    for seed in (3, 11, 12):
        try:        # the fuzzer refuses some draws (a refusal is counted by its own tests)
            out[f"fuzz_{seed}"] = random_design(seed, name=f"fz{seed}").build_ir()
        except (FormatError, SpecError):
            continue
    vt = _verilog_test_module()
    out["exotic"] = vt.exotic_ir()
    out["tiny"] = vt.tiny_ir()
    return out


@pytest.fixture(scope="module")
def runs(irs, workdir):
    """ONE GHDL analysis and one simulation per case, for the whole module."""
    keys, cases = [], []
    first = "picglp_seq1"
    for i, (key, ir) in enumerate(irs.items()):
        n = PAPER_SAMPLES if key.startswith("picglp") else OTHER_SAMPLES
        e = _verilog_test_module().raw_stimulus(n, i) if key in ("exotic", "tiny") else _mixed(ir, n, i)
        keys.append(key)
        # a run-time gain (examples/tunable_kp.toml) changes during the run, as resetfx verify does it
        cases.append((ir, e, None, vec.gain_write_schedule(ir, e.size, i) if ir.coef_registers else None))
    base = irs[first]
    L = base.latency_cycles
    e0 = _mixed(base, 600, 0)
    # a coefficient of step 1 off by one (the first term of the first node)
    ctx = vhdl_lang.vhdl_context(base, "seq1_broken")
    term = ctx["steps"][1]["ops"][0]["terms"][0]["expr"]
    coef = int(re.search(r"to_signed\((-?\d+), (\d+)\)", term).group(1))
    width = re.search(r"to_signed\((-?\d+), (\d+)\)", term).group(2)
    broken = _edited(base, "seq1_broken", f"to_signed({coef}, {width}) *", f"to_signed({coef + 1}, {width}) *")
    keys += ["broken", "early_valid", "no_valid"]
    cases += [(base, e0, broken),
              (base, e0, _edited(base, "seq1_early", f"valid <= stage({L - 1});", f"valid <= stage({L - 2});")),
              (base, e0[:50], _edited(base, "seq1_novalid", f"valid <= stage({L - 1});", "valid <= '0';"))]
    results = verify_vhdl_many(cases, workdir, entity_samples=ENTITY_SAMPLES)
    return dict(zip(keys, results)), dict(zip(keys, cases))


def test_paper_designs_bit_exact(runs, irs):
    res, cases = runs
    names = [k for k in irs if k.startswith("picglp")]
    assert len(names) == 6
    for k in names:
        r = res[k]
        assert r.ok, r.describe()
        assert r.verdict == f"PASS {r.n_samples} samples"
        assert r.latency_cycles_measured == irs[k].latency_cycles == r.latency_cycles_expected
        assert r.n_resets > 0 and r.n_dac_saturations > 0, k      # the inputs reach both regimes
    assert sum(res[k].n_samples for k in names) >= 6 * PAPER_SAMPLES


def test_examples_fuzz_exotic_and_one_step_bit_exact(runs, irs):
    res, _ = runs
    others = [k for k in irs if not k.startswith("picglp")]
    assert {"exotic", "tiny"} <= set(others) and any(k.startswith("example_") for k in others)
    assert any(k.startswith("fuzz_") for k in others)
    for k in others:
        assert res[k].ok, res[k].describe()
        assert res[k].latency_cycles_measured == irs[k].latency_cycles
    assert irs["tiny"].latency_cycles == 1


def test_broken_render_fails_with_the_sample_and_field(runs):
    res, cases = runs
    r = res["broken"]
    assert not r.ok and r.verdict.startswith("FAIL sample ")
    m = r.first_mismatch
    # the emulator of the IR with that coefficient changed is the independent truth of where it differs
    base, e, _ = cases["broken"]
    trace = emulate.run_controller(base, e, record_states=True)
    assert m is not None and m.target == "VHDL" and 0 <= m.sample < len(e) and m.input == int(e[m.sample])
    field = m.fields[0]
    assert field in ("dac_code", *trace.state_names)
    assert m.got[field] != m.expected[field]
    want = int(trace.dac[m.sample]) if field == "dac_code" else int(trace.states[m.sample, trace.state_names.index(field)])
    assert m.expected[field] == want
    assert "first mismatch at sample" in r.describe()


def test_latency_is_measured_and_checked(runs):
    res, cases = runs
    L = cases["early_valid"][0].latency_cycles
    r = res["early_valid"]
    assert not r.ok and r.first_mismatch.sample == 0 and r.first_mismatch.fields == ("latency",)
    assert r.latency_cycles_measured == L - 1
    n = res["no_valid"]
    assert not n.ok and n.latency_cycles_measured == -1 and "latency = timeout" in n.verdict


def test_testbench_render_is_byte_reproducible_and_parametrised(irs):
    ir = irs["picglp_seq1_shaping"]
    a = render_vhdl_testbench(ir, "picglp_seq1_shaping")
    assert a == render_vhdl_testbench(ir_load.from_json(__import__("resetfx").fixedpoint.ir.to_json(ir)),
                                      "picglp_seq1_shaping")
    (name, text), = a.items()
    assert name == "picglp_seq1_shaping_tb.vhd"
    assert 'vector_file    : string  := "picglp_seq1_shaping_vectors.hex"' in text
    assert f"constant latency     : positive := {ir.latency_cycles};" in text
    assert f"constant timeout     : positive := {4 * ir.latency_cycles + 64};" in text
    cols = vectors.vector_columns(ir)
    for c in cols[2:]:
        assert f'compare("{c.name}", {c.digit_offset + 1}, {c.digits},' in text


def test_fuzz_vhdl_target_and_its_reproducer(irs, tmp_path):
    import dataclasses
    import json
    from resetfx.verification.fuzz_check import VHDL_SAMPLES, check_irs
    from resetfx.verification.fuzz_load import load_reproducer
    from resetfx.verification.reproducer import reproducer_text
    ir = irs[next(k for k in irs if k.startswith("fuzz_"))]
    e = _mixed(ir, VHDL_SAMPLES + 500, 5)
    (res,) = check_irs([(ir, e)], targets=("c", "vhdl"), workdir=tmp_path / "fz")
    assert res.status == "equal", res.reason
    assert res.samples_compared["vhdl"] == VHDL_SAMPLES and res.samples_compared["c"] == e.size
    # a failing VHDL result is recorded with its target, and the file loads back (untrusted JSON)
    failed = dataclasses.replace(res, status="mismatch", reason="vhdl differs", failures={"vhdl": "FAIL sample 3"})
    path = tmp_path / "repro.json"
    path.write_text(reproducer_text(failed, 0, 0, ("c", "vhdl")))
    d = load_reproducer(path)
    assert d["targets"] == ("c", "vhdl") and d["failures"] == {"vhdl": "FAIL sample 3"}
    assert json.loads(path.read_text())["targets"] == ["c", "vhdl"]


def test_fuzz_cli_knows_vhdl(tmp_path):
    import subprocess
    import sys
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    p = subprocess.run([sys.executable, "-m", "resetfx", "fuzz", "--no-c", "-o", str(tmp_path / "o")], env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "--vhdl" in p.stderr
    h = subprocess.run([sys.executable, "-m", "resetfx", "fuzz", "--help"], env=env, capture_output=True, text=True,
                       timeout=300)
    assert "--vhdl" in h.stdout


#: A small custom design for the ``resetfx verify`` test: a low-pass and a Clegg integrator (two
#: multiplying nodes and a reset), on the embedded default plant.  The row's vector families are a
#: fixed 13 450 edge-case samples plus the sized ones, whatever ``--samples-vhdl`` says, so a small
#: datapath keeps the row's GHDL time down (the paper designs' VHDL runs in ``runs`` above).
SMALL_SPEC = """name = "vhdl_row"
[controller]
type = "custom"
sequence = ["lp", "ci"]
[controller.blocks.lp]
kind = "lowpass"
wf_hz = 2000.0
[controller.blocks.ci]
kind = "clegg"
ki = 200.0
gamma = 0.3
"""


def test_verify_cli_has_the_vhdl_row(tmp_path):
    """``resetfx verify`` runs the VHDL row when GHDL is found (as ``resetfx build`` does, through
    the same plan): every vector family from power-up, bit-exact, the latency measured."""
    import json
    import subprocess
    import sys
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    spec = tmp_path / "small.toml"
    spec.write_text(SMALL_SPEC)
    p = subprocess.run([sys.executable, "-m", "resetfx", "verify", str(spec), "-o", str(tmp_path / "out"),
                        "--samples-c", "1000", "--samples-verilog", "1000", "--samples-vhdl", "1000", "--no-verilog",
                        "--no-icarus", "-q"], env=env, capture_output=True, text=True, timeout=3000)
    assert p.returncode == 0, p.stdout + p.stderr
    doc = json.loads((tmp_path / "out" / "verify.json").read_text())
    rows = {r["target"]: r for r in doc["results"]}
    v = rows["VHDL (GHDL)"]
    assert v["ok"] and v["latency_measured"] == doc["latency_cycles"]
    assert len(v["families"]) >= 6 and sum(f["n_samples"] for f in v["families"]) == v["n_samples"]
    # the families of the plan, each from power-up: resets and DAC saturation both reached
    assert v["n_resets"] > 0 and v["n_dac_saturations"] > 0 and v["n_unsaturated"] > v["n_samples"] // 2
    q = subprocess.run([sys.executable, "-m", "resetfx", "verify", str(spec), "-o", str(tmp_path / "out2"),
                        "--samples-c", "1000", "--no-verilog", "--no-vhdl", "-q"], env=env, capture_output=True,
                       text=True, timeout=3000)
    assert q.returncode == 0, q.stderr
    # --no-vhdl: no GHDL row; --no-verilog: no Verilog simulator at all (Icarus neither)
    targets = {r["target"] for r in json.loads((tmp_path / "out2" / "verify.json").read_text())["results"]}
    assert not any("VHDL" in t or "Verilog" in t for t in targets), targets
