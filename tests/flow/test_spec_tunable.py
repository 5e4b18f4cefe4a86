"""Tunable gains from a spec: ``tunable = ["kp"]`` / ``["<block>.<key>"]`` with their intervals.

Truths: the example spec's declared interval (the register's codes are its ends at the nominal
gain's resolution), the generated C (the setter and its constants) and, for a custom controller's
gain block, the float64 controller with that gain changed.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from resetfx.codegen.c_lang import render_c
from resetfx.emulation.emulate import run_controller
from resetfx.flow.pipeline import design_from_spec
from resetfx.flow.spec import load_spec, parse_spec
from resetfx.model.discretise import FloatController

ROOT = Path(__file__).resolve().parents[2]

CUSTOM = {
    "name": "tuned_custom",
    "controller": {
        "type": "custom", "sequence": ["p", "g", "r"], "tunable": ["g.k"],
        "blocks": {"p": {"kind": "pi", "kp": 20.0, "wi_hz": 10.0},
                   "g": {"kind": "gain", "k": 2.0, "k_range": [0.5, 4.0]},
                   "r": {"kind": "fore", "wr_hz": 15.0, "gamma": 0.0}}},
    "fixed_point": {"policy": "default"},
}


def test_example_spec_declares_kp_and_its_interval():
    d = design_from_spec(load_spec(ROOT / "examples" / "tunable_kp.toml"))
    g = d.spec.tunable
    assert g.name == "kp" and (g.lo, g.hi) == (10.0, 100.0) and g.nominal == d.spec.design.kp
    r = d.ir.reg("kp")
    f = 2 ** r.fmt.frac_bits
    assert (r.code_min, r.code_max, r.init) == (round(10.0 * f), round(100.0 * f), round(g.nominal * f))
    h = render_c(d.ir)["picglp_tunable.h"]
    assert "int picglp_tunable_set_kp(picglp_tunable_state *s, int32_t code);" in h
    assert f"#define PICGLP_TUNABLE_KP_CODE_MAX (INT32_C({r.code_max}))" in h


def test_custom_gain_block_is_tunable_and_follows_the_float_controller():
    d = design_from_spec(parse_spec(CUSTOM))
    assert d.spec.tunable.name == "g_k" and d.spec.tunable.nominal == 2.0
    r = d.ir.reg("g_k")
    assert "tuned_custom_set_g_k" in render_c(d.ir)["tuned_custom.h"]
    # k = 4 (the upper end) at run time against the float controller built with k = 4
    four = design_from_spec(parse_spec({**CUSTOM, "controller": {**CUSTOM["controller"], "tunable": [], "blocks": {
        **CUSTOM["controller"]["blocks"], "g": {"kind": "gain", "k": 4.0}}}}))
    k = np.arange(4000)
    # (a sine that never lands on 0: an exactly-zero trigger resets the float and the fixed-point
    # controller differently, whatever the gain)
    e = np.round(200 * np.sin(2 * np.pi * k / 317 + 0.3)).astype(np.int64)
    fc = FloatController(four.dc)
    yf = np.array([fc.step(float(x))[0] for x in e])
    tr = run_controller(d.ir, e, gain_writes={0: r.code_max})
    ok = np.abs(yf) < 30000
    assert ok.mean() > 0.9 and np.max(np.abs(tr.dac[ok] - yf[ok])) <= 2.0
    assert np.max(np.abs(run_controller(d.ir, e).dac[ok] - yf[ok])) > 100     # the write really changed k
    # the same controller without a tunable gain has no coefficient register and an IR of version 2
    plain = design_from_spec(parse_spec({**CUSTOM, "controller": {**CUSTOM["controller"], "tunable": [], "blocks": {
        **CUSTOM["controller"]["blocks"], "g": {"kind": "gain", "k": 2.0}}}}))
    assert plain.ir.version == 2 and not plain.ir.coef_registers
    assert (run_controller(plain.ir, e).resets == tr.resets).all()
