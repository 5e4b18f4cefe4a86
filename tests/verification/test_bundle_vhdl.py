"""The VHDL bundle wrapper under GHDL against run_bundle, bit for bit (resetfx.verification.bundle_vhdl_target).

Independent truth: the bundle emulator (itself held to compositions of run_controller in
tests/emulation/test_bundle_emulator.py, and equal to the C and Verilog bundles in
test_bundle_targets.py).  The 3-member bundle of test_bundle_targets.py (select width 2, so the
value 3 is past the last member; members of 7, 7 and 8 cycles) is driven by the verification plan's
select schedules (long stays, a switch at every sample, every few samples, random values) under both
policies and compared at every sample on the latency (its member's), the DAC code and every
member's persisting registers, with strobes and select changes while busy that must be ignored.
The wrapper analyses with every GHDL warning as an error under VHDL-93 and -2008.  A wrapper that
forgets to reset the switched-out member is caught in that member's registers.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

from resetfx.codegen.vhdl_bundle import render_vhdl_bundle
from resetfx.core.errors import SpecError
from resetfx.fixedpoint.bundle import ControllerBundle
from resetfx.toolchain.tools import has_tool
from resetfx.verification.bundle_plan import bundle_families, select_schedule
from tests.verification.conftest import VHDL_NO_RESET_M1, VHDL_RESET_M1

pytestmark = [pytest.mark.tools,
              pytest.mark.skipif(not has_tool("ghdl"), reason="GHDL not installed (apt-get install ghdl)")]

#: Samples taken from each sized family of the plan (and about 1 000 from the edge cases: limits,
#: full-scale steps and sign flips, beyond-range raw inputs), each with its select schedule: GHDL
#: runs a few hundred samples per CPU second, and the C and Verilog bundles run the full families.
PER_FAMILY = 300


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    env = os.environ.get("RESETFX_HDL_CACHE")
    return env if env else str(tmp_path_factory.mktemp("ghdl"))


@pytest.fixture(scope="module")
def vectors(bundles):
    fams = bundle_families(bundles["hold"], 1000, 1)
    edge, _ = fams.pop("edge cases")
    picks = np.r_[2000:2100, 4000:4100, 4300:5800:3, 6800:7050]
    e = np.concatenate([edge[picks], *(fe[:PER_FAMILY] for fe, _ in fams.values())])
    # the plan's select schedule over the whole run: long stays, a switch at every sample, short
    # runs, random values (3 included, past the last member)
    s = select_schedule(bundles["hold"], e.size, 11)
    assert set(np.unique(s)) == {0, 1, 2, 3}
    return e, s


def test_wrapper_analyses_clean_under_93_and_08(bundles, workdir):
    from resetfx.toolchain.ghdl import lint_vhdl
    for b in bundles.values():
        files = render_vhdl_bundle(b)
        assert set(files) == {"tbb_m0.vhd", "tbb_m1.vhd", "tbb_m2.vhd", "tbb.vhd"}
        assert render_vhdl_bundle(b) == files                      # byte-reproducible
        assert "entity tbb is" in files["tbb.vhd"] and "entity tbb_core is" in files["tbb.vhd"]
        for std in ("93", "08"):
            assert lint_vhdl(files, workdir, std=std) == [], (b.inactive, std)


@pytest.mark.parametrize("policy", ["hold", "reset"])
def test_vhdl_bundle_bit_exact_across_switches(bundles, vectors, policy, workdir):
    from resetfx.verification.bundle_vhdl_target import verify_bundle_vhdl
    e, s = vectors
    r = verify_bundle_vhdl(bundles[policy], e, s, workdir)
    assert r.ok, r.describe()
    assert r.target == "VHDL" and r.n_samples == e.size and r.latency_ok and r.first_mismatch is None
    assert r.n_switches > e.size // 5 and min(r.per_member) > e.size // 10 and r.n_resets > 0


def test_vhdl_bundle_without_reset_is_caught(bundles, vectors, workdir):
    from resetfx.verification.bundle_vhdl_target import verify_bundle_vhdl
    b = bundles["reset"]
    src = render_vhdl_bundle(b)["tbb.vhd"]
    assert src.count(VHDL_RESET_M1) == 1
    broken = src.replace(VHDL_RESET_M1, VHDL_NO_RESET_M1)
    e, s = vectors
    r = verify_bundle_vhdl(b, e, s, workdir, sources={"tbb.vhd": broken})
    assert not r.ok and r.first_mismatch is not None, r.describe()
    fm = r.first_mismatch
    assert fm.fields[0].startswith("tbb_m1.") or fm.fields[0] == "dac_code", fm
    assert fm.notes[0].startswith("select ") and fm.got[fm.fields[0]] != fm.expected[fm.fields[0]]


def test_names_that_clash_with_the_wrapper_are_refused(bundles):
    b = bundles["hold"]
    for bad in ("sel_out", "COUNT", "core"):
        with pytest.raises(SpecError, match="clashes"):
            render_vhdl_bundle(ControllerBundle(bad, b.members, b.member_names, b.labels, "hold"))
