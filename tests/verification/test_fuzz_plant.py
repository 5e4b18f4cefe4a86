"""Fuzz plants (issue 12): integrating, resonant and delayed plants in the fuzzer's closed loop.

The compiled loop kernel against the plain-Python loop of resetfx.emulation.reference_loop, bit for
bit; the plain-Python loop itself against an independent truth (a double integrator's exact response
to the DAC codes it was given); the JSON form of a fuzz plant and its refusals.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from resetfx.core.errors import SpecError
from resetfx.emulation import batch, signals
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.emulation.reference_loop import reference_closed_loop
from resetfx.fixedpoint.quantise import POLICIES, build_ir
from resetfx.model import blocks
from resetfx.model.controller import Controller
from resetfx.model.discretise import discretise
from resetfx.model.plant import PlantSpec
from resetfx.verification import fuzz_design
from resetfx.verification.fuzz_check import check_designs
from resetfx.verification.fuzz_load import design_from_dict
from resetfx.verification.fuzz_plant import PLANT_KINDS, closed_loop_check, random_plant


def _ir():
    ctrl = Controller("fm", (blocks.gain(20.0, name="k"), blocks.lead(30.0, 600.0, name="lead"),
                             blocks.fore(150.0, 0.0, name="r")))
    return build_ir(discretise(ctrl, 20_000.0), POLICIES["default"])


def test_every_plant_kind_is_drawn_and_builds():
    src = fuzz_design.RngSource(np.random.default_rng(4))
    kinds = set()
    for _ in range(60):
        d = random_plant(src)
        kinds.add(d.kind)
        p = d.build(20_000.0)
        assert p.order >= 1
        if d.kind in ("integrator", "free_mass", "damped_mass", "mass_mode"):
            assert p.integrators >= 1
    assert kinds == set(PLANT_KINDS)


@pytest.mark.parametrize("kind", PLANT_KINDS)
def test_compiled_loop_equals_the_plain_python_loop(kind):
    src = fuzz_design.RngSource(np.random.default_rng(11))
    d = random_plant(src)
    while d.kind != kind:
        d = random_plant(src)
    chk = closed_loop_check(_ir(), d, n=2000, n_python=400)
    assert chk.ok, chk.text
    assert chk.n_compared == 400 and chk.errors.shape == (2000,)


def test_plain_python_loop_matches_a_double_integrator_exactly():
    """The loop's counts are floor(y / res) of the double integrator driven by the DAC codes it wrote:
    y(kT) from the exact piecewise-constant solution (codes applied at the DAC tick), summed in
    rationals-free closed form."""
    ir = _ir()
    m = 1e-4
    cfg = LoopConfig(plant=PlantSpec(num=(1.0,), den=(m, 0.0, 0.0)))
    sc = Scenario(amplitude_m=5e-6, freq_hz=20.0, seed=1, duration_s=0.02, t_ss_s=0.0)
    sig = signals.make_signals(sc, cfg)
    cnt, dac = reference_closed_loop(ir, cfg, sig, 200)
    T = cfg.period_s
    L = cfg.split_s(ir.latency_cycles)
    # position and velocity of 1/(m s^2) (counts per code) under the codes: u_prev on [0, L), u on [L, T)
    pos, vel, u_prev = 0.0, 0.0, 0.0
    for k in range(200):
        assert cnt[k] == math.floor(pos), (k, cnt[k], pos)
        u = float(dac[k])
        for tau, uu in ((L, u_prev), (T - L, u)):
            pos += vel * tau + uu / m * tau * tau / 2
            vel += uu / m * tau
        u_prev = u


def test_a_different_plant_is_detected():
    """The comparison can fail: the kernel with an input delay against the Python loop without it."""
    ir = _ir()
    sc = Scenario(amplitude_m=10e-6, freq_hz=20.0, noise_level=0.01, seed=2, duration_s=0.05, t_ss_s=0.0)
    cfg_d = LoopConfig(plant=PlantSpec(input_delay_s=1.5 / 20_000))
    tr = batch.simulate(ir, cfg_d, sc, record=True, fast=False).trace
    cnt, dac = reference_closed_loop(ir, LoopConfig(), signals.make_signals(sc, LoopConfig()))
    assert not np.array_equal(tr.dac[:len(dac)], dac)


def test_fuzz_designs_with_plants_round_trip_and_check():
    ds = [fuzz_design.random_design(np.random.default_rng(300 + s), name=f"fp{s}", plant_prob=1.0) for s in range(4)]
    for d in ds:
        assert d.plant is not None and design_from_dict(d.to_dict()) == d
    res = check_designs(ds, 2000, targets=("c",))
    for r in res:
        assert r.ok, r.describe()
        if r.status == "equal":
            assert r.samples_compared["closed loop"] > 0


@pytest.mark.parametrize("bad, field", [
    ({"kind": "rocket", "params": []}, "design.plant.kind"),
    ({"kind": "free_mass", "params": [["delay_periods", "0x0.0p+0"]]}, "design.plant.params"),
    ({"kind": "free_mass", "params": [["m", "-0x1.0p+0"], ["delay_periods", "0x0.0p+0"]]}, "design.plant.params[0][1]"),
    ({"kind": "paper", "params": [["delay_periods", "0x1.0p+10"]]}, "design.plant.params[0][1]"),
])
def test_bad_fuzz_plant_json_is_refused_naming_the_field(bad, field):
    d = fuzz_design.random_design(np.random.default_rng(1), name="fz", plant_prob=1.0).to_dict()
    d["plant"] = bad
    with pytest.raises(SpecError) as exc:
        design_from_dict(d, "design")
    assert exc.value.field.startswith(field), str(exc.value)
