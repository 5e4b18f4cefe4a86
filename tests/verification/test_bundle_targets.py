"""The generated C bundle and Verilog bundle against run_bundle, bit for bit (resetfx.verification.bundle_target).

Independent truth: the bundle emulator (itself held to compositions of run_controller in
tests/emulation/test_bundle_emulator.py).  A 3-member bundle (select width 2, so the value 3 is
past the last member; members of 7, 7 and 8 cycles) is driven by the verification plan's select
schedules (long stays, a switch at every sample, every few samples, random values) and compared on
the DAC code and every member's persisting registers at every sample; the Verilog also on every
sample's latency (its member's) and the protocol (strobes and select changes while busy ignored,
outputs and registers holding between samples).  Deliberately broken renders (the C bundle and the
Verilog wrapper without the reset of the switched-out member) must fail with a first mismatch in a
member's registers.  Tool tests are marked ``tools``; set RESETFX_HDL_CACHE to keep builds.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

from resetfx.codegen.c_bundle import render_c_bundle
from resetfx.codegen.verilog_bundle import render_verilog_bundle
from resetfx.fixedpoint.bundle import ControllerBundle
from resetfx.flow.bundle import design_bundle
from resetfx.flow.spec import parse_spec
from resetfx.toolchain import verilator
from resetfx.verification.bundle_plan import bundle_vectors
from resetfx.verification.bundle_target import verify_bundle_c, verify_bundle_verilog

N = 12_000


@pytest.fixture(scope="module")
def hdl_workdir(tmp_path_factory):
    env = os.environ.get("RESETFX_HDL_CACHE")
    return env if env else str(tmp_path_factory.mktemp("hdl"))


@pytest.fixture(scope="module")
def vectors(bundles):
    e, s = bundle_vectors(bundles["hold"], N, seed=1)
    assert set(np.unique(s)) == {0, 1, 2, 3}
    return e, s


def _check_ok(r, n):
    assert r.ok, r.describe()
    assert r.n_samples == n and r.n_mismatched_samples == 0 and r.first_mismatch is None
    assert r.n_switches > n // 5 and min(r.per_member) > n // 10 and r.n_resets > 0


def _broken(r):
    assert not r.ok and r.n_mismatched_samples > 0, r.describe()
    fm = r.first_mismatch
    assert fm is not None and any("." in f for f in fm.fields), fm       # a member's register differs
    assert fm.notes and fm.notes[0].startswith("select ")
    assert "first mismatch at sample" in r.describe()


@pytest.mark.tools
@pytest.mark.parametrize("policy", ["hold", "reset"])
def test_c_bundle_bit_exact(bundles, vectors, policy, tmp_path):
    e, s = vectors
    _check_ok(verify_bundle_c(bundles[policy], e, s, tmp_path), e.size)


@pytest.mark.tools
def test_c_bundle_sanitizers(bundles, tmp_path):
    e, s = bundle_vectors(bundles["reset"], 3000, seed=2)
    _check_ok(verify_bundle_c(bundles["reset"], e, s, tmp_path, sanitize=True), e.size)


@pytest.mark.tools
def test_c_bundle_without_reset_is_caught(bundles, vectors, tmp_path):
    b = bundles["reset"]
    src = render_c_bundle(b)["tbb.c"]
    broken = src.replace("tbb_m0_init(&s->m0);\n            break;", "break;")
    assert broken != src
    e, s = vectors
    _broken(verify_bundle_c(b, e, s, tmp_path, sources={"tbb.c": broken}))


@pytest.mark.tools
@pytest.mark.parametrize("policy", ["hold", "reset"])
def test_verilog_bundle_lint_clean(bundles, policy, hdl_workdir):
    assert verilator.lint_verilog(render_verilog_bundle(bundles[policy]), hdl_workdir, top="tbb") == []


@pytest.mark.tools
def test_verilog_bundle_bit_exact_with_per_sample_latency(bundles, vectors, hdl_workdir):
    e, s = vectors
    r = verify_bundle_verilog(bundles["reset"], e, s, hdl_workdir)
    _check_ok(r, e.size)
    assert r.latency_ok and r.protocol_errors == 0


@pytest.mark.tools
def test_verilog_bundle_without_reset_is_caught(bundles, hdl_workdir):
    full = bundles["reset"]        # two members: a smaller build, the same wrapper logic
    b = ControllerBundle(full.name, full.members[:2], full.member_names[:2], full.labels[:2], "reset")
    src = render_verilog_bundle(b)["tbb.v"]
    broken = src.replace("wire rst_m1 = rst | (last & (sel_out == 1'd1) & (sel_last != 1'd1));", "wire rst_m1 = rst;")
    assert broken != src
    e, s = bundle_vectors(b, 3000, seed=3)
    r = verify_bundle_verilog(b, e, s, hdl_workdir, sources={"tbb.v": broken})
    _broken(r)
    assert any(f.startswith("tbb_m1.") for f in r.first_mismatch.fields)


@pytest.mark.tools
def test_yosys_resources_of_a_bundle_against_its_members(hdl_workdir):
    """Two small members (a low-pass and a FORE, in both orders): the bundle costs its members plus a
    little control, and no extra DSP."""
    from resetfx.flow.bundle import bundle_resources
    blocks = {"lp": {"kind": "lowpass", "wf_hz": 300.0}, "r": {"kind": "fore", "wr_hz": 50.0},
              "g": {"kind": "gain", "k": 20.0}}
    spec = parse_spec({"name": "ysb", "controller": {"type": "custom", "blocks": blocks,
                                                      "bundle": [["g", "lp", "r"], ["g", "r", "lp"]]},
                       "fixed_point": {"policy": "compact"}})
    res = bundle_resources(design_bundle(spec).bundle, hdl_workdir)
    whole, total = res["bundle"], res["members_sum"]
    assert [m["module"] for m in res["members"]] == ["ysb_m0", "ysb_m1"] and whole["module"] == "ysb"
    assert total["lut"] > 0 and whole["dsp"] == total["dsp"]
    assert 0.9 * total["lut"] <= whole["lut"] <= total["lut"] + 60, res
    assert total["ff"] <= whole["ff"] <= total["ff"] + 10, res
