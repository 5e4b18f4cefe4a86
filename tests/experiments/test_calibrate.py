"""Calibration against independent truths: a fit recovers a plant gain that generated the "measured"
cells (the emulator at a known value), the same inputs give the same bits, and the paper's pinned
calibration reproduces its tables as docs/reproduce.md states (the as-printed model does not: the
check can fail)."""
import math
from dataclasses import replace

import numpy as np
import pytest

from resetfx.core.errors import SpecError
from resetfx.experiments.calibrate import calibrate
from resetfx.experiments.calibrate_model import (PAPER_CALIBRATION, PAPER_HOLDOUT, Evaluator, ModelPoint,
                                                 parse_calibration)
from resetfx.experiments.measured import load_measured, parse_measured_text
from resetfx.experiments.paper import setup_from_spec
from resetfx.flow.spec import default_spec
from resetfx.experiments.paper_tables import ReproSettings
from tests.experiments.test_measured import EXAMPLE

#: Short runs: the known-answer problem needs no long windows, only a deterministic model.
SHORT = ReproSettings(settle_periods=2.0, settle_min_s=0.1, measure_periods=2.0, measure_min_s=0.1)

TINY = """
[[table]]
name = "E"
statistic = "max_abs_e_um"
sequences = [1, 3]
rows = [ {{ freq_hz = 10, amplitude_um = 12, noise_nm = 0, values = [{e10}] }},
         {{ freq_hz = 20, amplitude_um = 20, noise_nm = 0, values = [{e20}] }} ]
[[table]]
name = "U"
statistic = "max_dac"
sequences = [1, 3]
rows = [ {{ freq_hz = 10, amplitude_um = 12, noise_nm = 0, values = [{u10}] }},
         {{ freq_hz = 20, amplitude_um = 20, noise_nm = 0, values = [{u20}] }} ]
"""


@pytest.fixture(scope="module")
def setup():
    """The setup ``resetfx calibrate builtin:paper`` and ``resetfx reproduce`` run (the spec's design)."""
    return setup_from_spec(default_spec())


def _tiny(setup, values: dict):
    """A MEASURED file whose cells are the emulator's own at ``values`` (seed 0, short runs)."""
    shape = parse_measured_text(TINY.format(e10="1, 1", e20="1, 1", u10="1, 1", u20="1, 1"))
    ev = Evaluator(setup, shape, (0,), SHORT)(ModelPoint.of(values)).cells()
    cell = {(shape.experiments[c.experiment].freq_hz, shape.experiments[c.experiment].sequence, c.statistic):
            ev[c.experiment, c.stat_index] for c in shape.cells}

    def row(f, stat):
        return ", ".join(repr(float(cell[(f, s, stat)])) for s in (1, 3))
    return parse_measured_text(TINY.format(e10=row(10.0, "max_abs_e_um"), e20=row(20.0, "max_abs_e_um"),
                                           u10=row(10.0, "max_dac"), u20=row(20.0, "max_dac")))


def test_a_fit_recovers_the_gain_that_made_the_data(setup):
    measured = _tiny(setup, {"plant_gain": 0.8})
    cal = calibrate(setup, measured, fit=(("plant_gain", (0.5, 1.5)),), holdout_hz=(20.0,), seeds=(0,),
                    settings=SHORT, quiet=True)
    # within 5 %: one seed's maxima are a rough function of the gain (a few % of jitter between
    # neighbouring gains, hence no measurement noise in this file: with it, the jitter is ~10 %)
    assert cal.fit.values[0] == pytest.approx(0.8, rel=0.05)
    assert all(abs(math.log(c.ratio)) < 0.08 for c in cal.cells)
    # the nominal model is measurably off (the check could fail), the hold-out fit predicts 20 Hz
    assert max(abs(math.log(c.nominal_ratio)) for c in cal.cells) > 0.1
    # (the hold-out fit sees four cells of one seed: a rougher objective, a looser answer)
    assert cal.holdout.values[0] == pytest.approx(0.8, rel=0.1)
    assert all(abs(math.log(c.holdout_ratio)) < 0.15 for c in cal.cells if c.held_out)


def test_same_inputs_same_bits(setup):
    measured = _tiny(setup, {})
    p = ModelPoint.of({"plant_gain": 0.9, "noise_scale": 1.3, "actuator_tau_ms": 0.2})
    a = Evaluator(setup, measured, (0, 1), SHORT)(p).per_seed
    b = Evaluator(setup, measured, (0, 1), SHORT)(p).per_seed
    assert np.array_equal(a, b)
    assert not np.array_equal(a, Evaluator(setup, measured, (0, 1), SHORT)(ModelPoint.of({})).per_seed)


def _within(ev, measured, keep=lambda c: True):
    cells = ev.cells()
    out = {}
    for c in measured.cells:
        if keep(c):
            r = cells[c.experiment, c.stat_index] / c.value
            n = out.setdefault(c.table, [0, 0])
            n[0] += abs(math.log(r)) <= math.log(1.5)
            n[1] += 1
    return out


#: docs/reproduce.md: cells within x1.5 at the pinned calibration (fit seeds): all 49.
PINNED_WITHIN = {"IV": [20, 20], "V": [20, 20], "VI": [9, 9]}


def _rows_out_of_order(ev, measured):
    """The rows whose model cells are not ordered as the measured ones (ties either way)."""
    cells = ev.cells()
    rows: dict = {}
    for c in measured.cells:
        rows.setdefault((c.table, c.row), []).append((c.value, cells[c.experiment, c.stat_index]))
    return {k for k, cs in rows.items() if any(a[0] < b[0] and not a[1] < b[1] for a in cs for b in cs)}


#: docs/calibration.md: the rankings that stay different; all but IV 5 Hz (No.1/No.4) within the model's
#: seed-to-seed spread.
PINNED_OUT_OF_ORDER = {("IV", "5 Hz"), ("IV", "10 Hz"), ("IV", "15 Hz"), ("IV", "20 Hz"), ("V", "15 Hz")}


def test_the_papers_pinned_calibration(setup):
    m = load_measured(EXAMPLE)
    ev = Evaluator(setup, m, m.seeds, ReproSettings())
    assert _within(ev(PAPER_CALIBRATION), m) == PINNED_WITHIN
    assert _rows_out_of_order(ev(PAPER_CALIBRATION), m) == PINNED_OUT_OF_ORDER
    # every inverted pair but IV 5 Hz's No.1/No.4 differs by no more than either cell's seed spread
    per = ev(PAPER_CALIBRATION).per_seed
    cell = {(c.table, c.row, m.experiments[c.experiment].sequence): (c.value, per[c.experiment, :, c.stat_index])
            for c in m.cells}
    for t, r in PINNED_OUT_OF_ORDER:
        row = {k[2]: v for k, v in cell.items() if k[:2] == (t, r)}
        pairs = [(a, b) for a in row for b in row if row[a][0] < row[b][0] and not row[a][1].mean() < row[b][1].mean()]
        near = all(abs(row[a][1].mean() - row[b][1].mean()) <= max(np.ptp(row[a][1]), np.ptp(row[b][1]))
                   for a, b in pairs)
        assert pairs and near == ((t, r) != ("IV", "5 Hz")), (t, r)
    held = {e for e in range(len(m.experiments)) if m.experiments[e].freq_hz in m.holdout_hz}
    assert all(v[0] == v[1] for v in _within(ev(PAPER_HOLDOUT), m, lambda c: c.experiment in held).values())


def test_as_printed_is_what_docs_say(setup):
    """The broken variant of the test above: the uncalibrated model misses cells."""
    m = load_measured(EXAMPLE)
    # only the cells of Table V at 15 and 20 Hz: cheap, and where the as-printed model is 0.6x
    sub = replace(m, cells=tuple(c for c in m.cells if c.table == "V"
                                 and m.experiments[c.experiment].freq_hz >= 15))
    got = _within(Evaluator(setup, sub, m.seeds, ReproSettings())(ModelPoint.of({})), sub)
    assert got["V"][0] < got["V"][1]


def test_a_calibration_file_reads_back():
    p, nm = parse_calibration({"calibration": {"plant_gain": 0.7, "noise_model": "gaussian"}})
    assert p.get("plant_gain") == 0.7 and p.get("noise_scale") == 1.0 and nm == "gaussian"
    for bad, field in (({"plant_gian": 1.0}, "calibration.plant_gian"), ({"plant_gain": -1.0}, "calibration.plant_gain"),
                       ({"noise_model": "pink"}, "calibration.noise_model")):
        with pytest.raises(Exception) as ei:
            parse_calibration({"calibration": bad})
        assert ei.value.field == field


def test_stiffness_moves_the_spring_term_and_a_free_mass_refuses_it(setup):
    cfg = setup.cfg
    varied = ModelPoint.of({"stiffness_scale": 0.5}).loop(cfg).plant
    assert varied.den[:2] == cfg.plant.den[:2] and varied.den[2] == 0.5 * cfg.plant.den[2]
    free = replace(setup, cfg=replace(cfg, plant=replace(cfg.plant, den=(1e-4, 0.005, 0.0))))
    shape = parse_measured_text(TINY.format(e10="1, 1", e20="1, 1", u10="1, 1", u20="1, 1"))
    with pytest.raises(SpecError) as ei:
        calibrate(free, shape, fit=(("stiffness_scale", (0.5, 2.0)),), holdout_hz=(), seeds=(0,), quiet=True)
    assert ei.value.field == "calibrate.fit.stiffness_scale"


def test_an_order_within_the_seed_spread_is_told_apart_from_a_real_one():
    from resetfx.experiments.calibrate import Calibration, CellResult

    def cell(row, seq, measured, model, spread):
        return CellResult("T", row, seq, "max_dac", 1.0, measured, model, model, False, float("nan"), spread)
    cells = (cell("a", 1, 10, 12, 3), cell("a", 2, 11, 11, 0),      # inverted by 1 <= spread 3: not resolved
             cell("b", 1, 10, 15, 1), cell("b", 2, 11, 11, 1),      # inverted by 4 > spread: real
             cell("c", 1, 10, 10, 0), cell("c", 2, 11, 12, 0))      # in order
    cal = Calibration("x", None, None, (), cells, (0, 1), "uniform", {}, 0.0, 0, 0)
    assert [r[2] for r in cal.rankings()] == [False, False, True]
    assert cal.within_spread() == [("T", "a")]
