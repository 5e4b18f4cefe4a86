"""Tests of resetfx.experiments.reproduce: the paper's tables reproduced on the fixed-point loop (fast settings).

The truth here is the paper itself (its numbers are kept verbatim in resetfx.experiments.reproduce): the DAC
ranking of Table V, every DAC cell within a factor 2, and the qualitative claims the
simulation does reproduce.  Claims it does not reproduce are listed in the report (and in the
final report of the issue), not asserted either way.
"""
from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from resetfx.experiments import reproduce as rp
from resetfx.reports import experiment_files
from resetfx.reports.paper_report import write_reproduction


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    calls = []
    res = rp.reproduce(fast=True, quiet=True, on_result=lambda part, r: calls.append((part, r)),
                       before_ideal=lambda: calls.append(("before_ideal", None)),
                       before_steps=lambda: calls.append(("before_steps", None)))
    # the study writes nothing; the report and experiment files are written from its result
    return SimpleNamespace(tables=res.tables, claims=res.claims, report_path=write_reproduction(out, res),
                           calls=calls, res=res)


def test_each_part_is_handed_over_when_done_and_is_the_result_s(result):
    # the figure worker draws what on_result hands over: it must be the very objects written later
    assert [c[0] for c in result.calls] == ["sensitivity_hardware", "sweep_hardware", "before_ideal",
                                            "sensitivity_ideal", "sweep_ideal", "before_steps", "steps"]
    got = dict(result.calls)
    assert got["sweep_hardware"] is result.res.sweep_hardware and got["sweep_ideal"] is result.res.sweep_ideal
    assert got["sensitivity_hardware"] is result.res.sweep_hardware[0]
    assert got["sensitivity_ideal"] is result.res.sweep_ideal[0]
    assert got["steps"] is result.res.steps


#: In a fresh numba cache: compile the generic kernel as reproduce's other process does, or (in a
#: second process) run the step responses and list the loop kernels numba compiled for them.
_GENERIC = """
import sys
from numba.core import event
from resetfx.experiments import closed_loop, reproduce
from resetfx.experiments.paper import setup_from_spec
from resetfx.flow.spec import default_spec
seen = []
class Seen(event.Listener):
    def on_start(self, e): pass
    def on_end(self, e): seen.append(e.data["dispatcher"].py_func.__qualname__)
setup = setup_from_spec(default_spec())
setup.prepare([(s, False) for s in (1, 2, 3, 4)])
if sys.argv[1] == "ahead":
    reproduce.generic_kernel(setup.cfg)
else:
    event.register("numba:compile", Seen())
    closed_loop.step_responses(setup, quiet=True)
print(" ".join(sorted(set(seen))))
"""


def test_generic_kernel_is_the_one_the_step_responses_load(tmp_path):
    # the step responses of a first run (no specialised kernels yet) run in the generic kernel; the
    # kernel generic_kernel compiled in another process must be what they load, not compile again
    import os
    import subprocess
    import sys
    # (with numba's batched kernel: with the C one the step responses run in it, not in the generic kernel)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"), RESETFX_KERNEL_CACHE=str(tmp_path / "kernels"),
               RESETFX_BATCH_BACKEND="numba")

    def run(what):
        return subprocess.run([sys.executable, "-c", _GENERIC, what], env=env, check=True, capture_output=True,
                              text=True).stdout.split()
    cold = tmp_path / "numba"
    run("ahead")
    assert any(cold.rglob("*_run_job*.nbi")), "generic_kernel compiled nothing into the cache"
    compiled = run("steps")
    assert "_run_job" not in compiled and "_sim_one" not in compiled, compiled


def test_paper_numbers_are_verbatim():
    assert rp.PAPER_REFERENCE_AMPLITUDE_01UM == {1: 100, 5: 120, 10: 120, 15: 150, 20: 200}
    assert rp.PAPER_NOISE_LEVEL_PCT == {1: 1.0, 5: 0.83, 10: 0.83, 15: 0.67, 20: 0.5}
    assert rp.PAPER_TABLE1_ERROR_01UM[1] == (15, 73, 14, 15) and rp.PAPER_TABLE1_ERROR_01UM[20] == (55, 97, 86, 55)
    assert rp.PAPER_TABLE2_DAC[1] == (486, 26173, 3103, 1222) and rp.PAPER_TABLE2_DAC[20] == (1677, 27541, 22038, 1471)
    assert rp.PAPER_TABLE3_ERROR_01UM[("without", 0.03)] == (49, 20, 32)
    # the noise levels of Table III are 100 nm of each amplitude
    for f, a in rp.PAPER_REFERENCE_AMPLITUDE_01UM.items():
        assert a * 1e-7 * rp.PAPER_NOISE_LEVEL_PCT[f] / 100 == pytest.approx(rp.PAPER_EXPERIMENT_NOISE_M, rel=0.01)


def test_table2_ranking_per_row(result):
    D = result.tables.dac
    for f in rp.TABLE_FREQS_HZ:
        n1, n2, n3, n4 = D[f]
        assert n2 > n3 > max(n1, n4), f"{f} Hz: {D[f]}"
    for f in (1, 5, 10):
        assert D[f][3] > D[f][0], f"{f} Hz: No.4 {D[f][3]} vs No.1 {D[f][0]}"


def test_every_dac_cell_within_factor_two(result):
    for f in rp.TABLE_FREQS_HZ:
        for sim, paper in zip(result.tables.dac[f], rp.PAPER_TABLE2_DAC[f]):
            assert 0.5 <= sim / paper <= 2.0, f"{f} Hz: {sim:.0f} vs {paper}"


def test_error_cells_within_factor_two_and_a_half(result):
    for f in rp.TABLE_FREQS_HZ:
        for sim, paper in zip(result.tables.error_01um[f], rp.PAPER_TABLE1_ERROR_01UM[f]):
            assert 1 / 2.5 <= sim / paper <= 2.5, f"{f} Hz: {sim:.1f} vs {paper}"
    for key, cells in rp.PAPER_TABLE3_ERROR_01UM.items():
        for sim, paper in zip(result.tables.table3[key], cells):
            assert 1 / 2.5 <= sim / paper <= 2.5, f"{key}: {sim:.1f} vs {paper}"


REPRODUCED = [
    "T2-rank", "T2-4gt1", "T2-factor2", "T2-1min", "T1-1Hz", "T1-1eq4", "T1-2worst", "T3-noise", "T3-shaping",
    "S-noise[hardware]", "S-noise[ideal]", "S-DF[hardware]", "S-DF[ideal]", "S-shaping[hardware]",
    "S-shaping[ideal]", "S-1best-low[ideal]", "ST-sserr", "ST-overshoot", "ST-rise",
]


@pytest.mark.parametrize("claim_id", REPRODUCED)
def test_claims_that_the_simulation_reproduces(result, claim_id):
    claims = {c.id: c for c in result.claims}
    assert claim_id in claims
    assert claims[claim_id].holds, f"{claim_id}: {claims[claim_id].evidence}"


def test_report_lists_tables_claims_and_ratios(result):
    text = result.report_path.read_text()
    assert "Table IV" in text and "Table V" in text and "Table VI" in text
    assert "486 (" in text and "26173 (" in text                 # paper numbers beside the simulated ones
    for c in result.claims:
        assert f"| {c.id} |" in text
    data = json.loads((result.report_path.parent / "tables.json").read_text())
    assert data["metrics"]["table2"]["cells_within_2x"] == 20
    out = result.report_path.parent
    for f in ("sweep_hardware/sweep.csv", "sweep_hardware/sweep.png", "sweep_ideal/sweep.json",
              "sweep_hardware/sweep_shaping_compare.png", "steps/steps.png"):
        assert (out / f).stat().st_size > 0


def test_units_study_prefers_dac_code_to_counts(tmp_path):
    """Against Table V, reading P(s) as DAC code -> encoder counts beats volts -> metres
    (DAC codes ~1000x too small) and volts -> counts (saturated DAC)."""
    settings = rp.ReproSettings(seeds=(0,), settle_periods=2, settle_min_s=0.5, measure_periods=2, measure_min_s=0.5)
    kps = rp.kp_candidates()
    kp_tuned = [k for k in kps if k.startswith("Kp for 100 Hz")][0]
    study = rp.units_study(settings, quiet=True, kp_readings={kp_tuned: kps[kp_tuned]},
                           readings=(("dac_code", "counts"), ("V", "m"), ("V", "counts")))
    experiment_files.write_units_study(tmp_path, study)
    rows = list(study.rows)
    best = rows[0]
    assert (best["input_unit"], best["output_unit"]) == ("dac_code", "counts")
    assert best["dac_cells_within_2x"] == 20
    vm = [r for r in rows if (r["input_unit"], r["output_unit"]) == ("V", "m")]
    assert all(r["dac_geo_mean_ratio"] < 0.01 for r in vm)
    assert (tmp_path / "units_study.md").read_text().count("\n") == len(rows) + 2
