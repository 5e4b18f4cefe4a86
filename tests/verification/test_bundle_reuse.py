"""Reuse of a bundle's verified rows (verification/bundle_reuse, bundle_plan.verify_bundle(reuse=True)).

* a bundle verified twice: the second run reports every row (C -O2, UBSan+ASan, Verilator, Icarus, GHDL)
  as passed without running a tool (each tool's runner replaced by one that raises), with the
  first run's counts, each row naming its key;
* the key changes with one select value, one expected output, the inactive policy, a member's
  order, the tool and the target;
* ``reuse=False`` (``resetfx verify``, ``build --reverify``) runs every row.
"""
from __future__ import annotations

import dataclasses

import pytest

from resetfx.codegen.vhdl_bundle import render_vhdl_bundle
from resetfx.fixedpoint.bundle import ControllerBundle
from resetfx.toolchain.tools import has_tool
from resetfx.verification import bundle_plan, bundle_target, bundle_vhdl_target, icarus_target
from resetfx.verification import bundle_reuse as breuse
from tests.verification.conftest import VHDL_NO_RESET_M1, VHDL_RESET_M1

N = 2000


def _raise(*a, **k):
    raise AssertionError("a tool ran although its row was reused")


def _counts(rep):
    return [(r.target, r.ok, r.n_samples, r.n_resets, r.n_dac_saturations, [dataclasses.astuple(f) for f in r.families])
            for r in rep.results]


@pytest.mark.skipif(not all(has_tool(t) for t in ("cc", "verilator", "iverilog", "ghdl")),
                    reason="needs gcc, Verilator, Icarus and GHDL")
def test_a_verified_bundle_is_reused_row_by_row_without_running_a_tool(bundles, tmp_path, monkeypatch):
    b = bundles["hold"]
    kw = dict(n_c=N, n_verilog=N, verilog=True, icarus=True, vhdl=True, n_vhdl=N, reuse=True,
              reuse_cache=tmp_path / "cache", workdir=tmp_path / "work", hdl_workdir=tmp_path / "hdl")
    first = bundle_plan.verify_bundle(b, **kw)
    assert first.ok and not any(r.reused for r in first.results)
    assert [r.target for r in first.results] == ["C bundle (gcc -O2)", "C bundle (UBSan+ASan)",
                                                "Verilog bundle (Verilator)", "Verilog (Icarus)", "VHDL bundle (GHDL)"]
    assert len(list((tmp_path / "cache" / "verified").iterdir())) == 5
    vh = first.results[-1]
    assert vh.n_samples == sum(f.n_samples for f in vh.families) and len(vh.families) >= 5
    for mod, name in ((bundle_target, "verify_bundle_c_runs"), (bundle_target, "verify_bundle_verilog_runs"),
                      (icarus_target, "verify_icarus"), (bundle_vhdl_target, "verify_bundle_vhdl")):
        monkeypatch.setattr(mod, name, _raise)
    second = bundle_plan.verify_bundle(b, **kw)
    assert second.ok and all(len(r.reused) == 64 for r in second.results)
    assert _counts(second) == _counts(first)
    assert second.range_checks == first.range_checks
    with pytest.raises(AssertionError, match="a tool ran"):           # without reuse every row runs
        bundle_plan.verify_bundle(b, **{**kw, "reuse": False})


def test_the_bundle_key_covers_select_outputs_policy_members_tool_and_target(bundles):
    b = bundles["hold"]
    fams = dict(list(bundle_plan.bundle_families(b, N, 0).items())[:2])
    traces, runs = breuse.bundle_runs(b, fams)
    tool = ("cc", "/usr/bin/gcc", "gcc 12", "-O2")
    key = breuse.bundle_row_key("C bundle (gcc -O2)", b, fams, traces, tool)
    assert key == breuse.bundle_row_key("C bundle (gcc -O2)", b, dict(fams), breuse.bundle_runs(b, fams)[0], tool)
    name = next(iter(fams))
    e, sel = fams[name]
    sel2 = sel.copy()
    sel2[100] = (sel2[100] + 1) % b.n_members
    other = {**fams, name: (e, sel2)}
    assert breuse.bundle_row_key("C bundle (gcc -O2)", b, other, breuse.bundle_runs(b, other)[0], tool) != key
    wrong = [dataclasses.replace(traces[0], dac=traces[0].dac + 1), *traces[1:]]     # an emulator that changed
    assert breuse.bundle_row_key("C bundle (gcc -O2)", b, fams, wrong, tool) != key
    reset = bundles["reset"]
    assert breuse.bundle_row_key("C bundle (gcc -O2)", reset, fams, breuse.bundle_runs(reset, fams)[0], tool) != key
    swapped = ControllerBundle(b.name, b.members[::-1], b.member_names, b.labels, b.inactive)
    assert breuse.bundle_text(swapped) != breuse.bundle_text(b)
    assert breuse.bundle_row_key("C bundle (gcc -O2)", b, fams, traces, tool[:-1] + ("-O3",)) != key
    assert breuse.bundle_row_key("C bundle (UBSan+ASan)", b, fams, traces, tool) != key
    assert [r.n_samples for r in runs] == [len(v[0]) for v in fams.values()]
    assert sum(r.n_resets for r in runs) > 0


@pytest.mark.skipif(not has_tool("ghdl"), reason="needs GHDL")
def test_the_vhdl_row_fails_on_a_wrapper_without_the_reset(bundles, tmp_path, monkeypatch):
    # the row is the target's verdict: a VHDL wrapper that never resets the switched-out member 1
    # fails it, with the first mismatch in that member's registers or the DAC code
    b = bundles["reset"]
    src = render_vhdl_bundle(b)["tbb.vhd"]
    assert src.count(VHDL_RESET_M1) == 1
    real = bundle_vhdl_target.verify_bundle_vhdl
    monkeypatch.setattr(bundle_vhdl_target, "verify_bundle_vhdl", lambda bundle, e, s, workdir=None: real(
        bundle, e, s, workdir, sources={"tbb.vhd": src.replace(VHDL_RESET_M1, VHDL_NO_RESET_M1)}))
    rep = bundle_plan.verify_bundle(b, n_c=N, n_verilog=N, verilog=False, icarus=False, vhdl=True, n_vhdl=N,
                                    workdir=tmp_path / "work", hdl_workdir=tmp_path / "hdl")
    vh = rep.results[-1]
    assert vh.target == "VHDL bundle (GHDL)" and not vh.ok and not rep.ok
    assert [r.ok for r in rep.results[:-1]] == [True, True]          # the C rows
    assert "tbb_m1." in vh.detail or "dac_code" in vh.detail, vh.detail
