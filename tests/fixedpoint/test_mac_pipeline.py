"""The pipelined multiply-accumulate (``[hardware] mac_stages = 2``, resetfx.fixedpoint.mac_pipeline).

Independent truth: the unpipelined IR of the same design, run by the emulator (itself checked against
the compiled C and Verilator elsewhere).  Pipelining changes the schedule only, so on the same inputs
the DAC codes and every persisting register must be identical, the latency one cycle longer per
multiplying step, every register's proven bound unchanged and each product register's bound
exactly ``|c| * bound(x)``.  The IR's rules for product registers refuse hand-made IRs that break
them (through ir_load, as an untrusted file), and a deliberately wrong product is caught.
"""
from __future__ import annotations

import json
from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from resetfx.core.errors import FormatError, SpecError
from resetfx.emulation.emulate import run_controller
from resetfx.fixedpoint import ir as irmod, ir_load, quantise
from resetfx.fixedpoint.facts import facts
from resetfx.fixedpoint.ir import Node, Step
from resetfx.fixedpoint.mac_pipeline import is_multiplier, pipeline_macs
from resetfx.fixedpoint.range_proof import prove_bounds
from resetfx.model import discretise
from resetfx.model.paper import PiCgLpDesign
from resetfx.verification import inputs
from resetfx.verification.range_check import attack

ROOT = Path(__file__).resolve().parents[2] / "generated"
PAPER = sorted(p.name for p in ROOT.iterdir() if (p / "ir.json").is_file())


def multiplying_steps(ir) -> int:
    return sum(any(isinstance(op, Node) and any(is_multiplier(t.coef) for t in op.terms) for op in s.ops)
               for s in ir.steps)


@pytest.fixture(scope="module")
def pairs(paper_mac_pairs):
    """name -> (plain, pipelined) IR of each committed design (tests/conftest.py: the shaping designs
    are committed pipelined, the others plain)."""
    return paper_mac_pairs


@pytest.mark.parametrize("name", PAPER)
def test_pipelined_paper_design_is_bit_exact_with_the_plain_one(pairs, name):
    plain, piped = pairs[name]
    assert piped.latency_cycles == plain.latency_cycles + multiplying_steps(plain) > plain.latency_cycles
    assert [r.name for r in piped.state_registers] == [r.name for r in plain.state_registers]
    e = inputs.standard_set(plain, 30_000, seed=3)
    a, b = run_controller(plain, e, record_states=True), run_controller(piped, e, record_states=True)
    assert a.states is not None and np.array_equal(a.dac, b.dac) and np.array_equal(a.states, b.states)
    assert len(np.unique(a.dac)) > 100          # the vectors exercise the datapath


@pytest.mark.parametrize("name", PAPER)
def test_bounds_are_unchanged_and_products_are_exact(pairs, name):
    plain, piped = pairs[name]
    pa, pb = prove_bounds(plain), prove_bounds(piped)
    assert all(pb[k] == pa[k] for k in pa)
    assert [r.bound for r in piped.registers[:len(plain.registers)]] == [r.bound for r in plain.registers]
    products = [r for r in piped.registers if r.role == "product"]
    assert products and not any(r.role == "product" for r in plain.registers)
    for nd in piped.nodes:
        if nd.dst in {r.name for r in products}:
            t = nd.terms[0]
            assert Fraction(pb[nd.dst]) >= abs(t.coef) * Fraction(pb[t.src]) > Fraction(pb[nd.dst]) * (1 - 2 ** -52)
            # the format holds the exact product of any source value, with one bit to spare at most
            assert piped.source_max_abs(nd.dst) == abs(t.coef) * piped.reg(t.src).fmt.max_abs
            assert piped.reg(nd.dst).fmt.max_abs >= piped.source_max_abs(nd.dst) > piped.reg(nd.dst).fmt.max_abs // 2
    # every sum node keeps the accumulator width of the node it came from
    plain_acc = [(n.dst, n.acc_bits) for n in plain.nodes]
    piped_acc = [(n.dst, n.acc_bits) for n in piped.nodes if piped.reg(n.dst).role != "product"]
    assert piped_acc == plain_acc
    assert [f.acc_bits for f in facts(piped).nodes if piped.reg(f.dst).role != "product"] == [a for _, a in plain_acc]


def test_products_hold_their_bounds_under_attack(pairs):
    plain, piped = pairs["picglp_seq1_shaping"]
    checks = {c.name: c for c in attack(piped, 5_000)}
    products = [r.name for r in piped.registers if r.role == "product"]
    assert all(checks[p].holds for p in products), [checks[p] for p in products if not checks[p].holds]
    assert max(checks[p].tightness for p in products) > 0.5     # the attack drives them near their bound


def test_spec_option_builds_the_pipelined_ir():
    dc = discretise.discretise(PiCgLpDesign(kp=43.48).controller(4, shaping=True), 20000)
    pol = quantise.POLICIES["compact"]
    plain = quantise.build_ir(dc, pol)
    piped = quantise.build_ir(dc, replace(pol, mac_stages=2))
    # the same IR as pipelining the plain one, but for the policy's label in the meta
    assert replace(piped, meta=()) == replace(quantise.pipelined(plain, 2), meta=())
    assert dict(piped.meta)["mac_stages"] == "2" and dict(piped.meta)["policy"].endswith("-mac2")
    assert quantise.pipelined(plain, 1) is plain
    with pytest.raises(SpecError, match="pipelined already"):
        pipeline_macs(piped, 2)
    with pytest.raises(SpecError, match="hardware.mac_stages"):
        replace(pol, mac_stages=3)


def test_pipelined_ir_round_trips_through_ir_json(pairs):
    _, piped = pairs["picglp_seq4_shaping"]
    again = ir_load.from_json(irmod.to_json(piped))
    assert again == piped and irmod.to_text(again) == irmod.to_text(piped)
    assert "product" in irmod.to_text(piped)


def _broken(piped, edit) -> dict:
    d = json.loads(irmod.to_json(piped))
    edit(d)
    return d


def _product_step(d) -> int:
    return next(i for i, s in enumerate(d["steps"]) if s["label"].endswith(": products"))


@pytest.mark.parametrize("what, edit, message", [
    ("read in the step that writes it",
     lambda d: d["steps"][_product_step(d)]["ops"].extend(d["steps"].pop(_product_step(d) + 1)["ops"]),
     "not after step"),
    ("two terms", lambda d: d["steps"][_product_step(d)]["ops"][0]["terms"].append(
        dict(d["steps"][_product_step(d)]["ops"][0]["terms"][0], src="e")), "one ungated term"),
    ("a shift", lambda d: d["steps"][_product_step(d)]["ops"][0].update(shift=1), "one ungated term"),
    ("too narrow", lambda d: next(r for r in d["registers"] if r["role"] == "product")["fmt"].update(word_bits=20),
     "hold the exact"),
    ("written twice", lambda d: d["steps"].insert(0, json.loads(json.dumps(d["steps"][_product_step(d)]))),
     "exactly one node"),
    ("source changed before the read", lambda d: d["steps"].insert(
        _product_step(d) + 1, {"label": "x", "ops": [dict(d["steps"][0]["ops"][0], dst=d["steps"][_product_step(d)]["ops"][0]["terms"][0]["src"])]}),
     "changes in step"),
])
def test_ir_files_breaking_the_product_rules_are_refused(pairs, what, edit, message):
    _, piped = pairs["picglp_seq1"]
    with pytest.raises(SpecError, match=message):
        ir_load.from_dict(_broken(piped, edit))


def test_unknown_role_is_refused(pairs):
    _, piped = pairs["picglp_seq1"]
    d = _broken(piped, lambda d: next(r for r in d["registers"] if r["role"] == "product").update(role="products"))
    with pytest.raises(SpecError, match=r"registers\[\d+\]\.role"):
        ir_load.from_dict(d)


def test_a_wrong_product_is_caught(pairs):
    """The check can fail: one product coefficient off by one changes the DAC codes."""
    plain, piped = pairs["picglp_seq2"]
    si = next(i for i, s in enumerate(piped.steps) if s.label.endswith(": products"))
    nd = piped.steps[si].ops[0]
    bad_op = replace(nd, terms=(replace(nd.terms[0], coef=nd.terms[0].coef + 1),))
    steps = list(piped.steps)
    steps[si] = Step((bad_op,) + piped.steps[si].ops[1:], piped.steps[si].label)
    bad = replace(piped, steps=tuple(steps))
    e = inputs.standard_set(plain, 5_000, seed=1)
    assert not np.array_equal(run_controller(plain, e, record_states=True).states, run_controller(bad, e, record_states=True).states)


def test_validation_refuses_a_product_read_too_early(pairs):
    _, piped = pairs["picglp_seq3"]
    si = next(i for i, s in enumerate(piped.steps) if s.label.endswith(": products"))
    steps = list(piped.steps)
    steps[si], steps[si + 1] = steps[si + 1], steps[si]
    with pytest.raises(FormatError, match="not after step"):
        replace(piped, steps=tuple(steps))


@pytest.mark.parametrize("name", ["picglp_seq1_shaping", "picglp_seq4_shaping"])
def test_the_cycle_accurate_loop_follows_the_pipelined_schedule(pairs, name):
    """In the closed loop the DAC is written at tick ``latency_cycles`` of each period: the pipelined
    design (12 ticks) runs exactly as the plain one (8 ticks) with its DAC write moved to tick 12 (the
    numbers are the same, only the write is later), still far inside the 2000-tick period; at its own
    tick the plain design's loop differs (the independent truth sees the schedule)."""
    from resetfx.emulation.batch import simulate
    from resetfx.emulation.config import LoopConfig, Scenario
    plain, piped = pairs[name]
    cfg = LoopConfig()
    assert plain.latency_cycles < piped.latency_cycles < cfg.ticks_per_period
    sc = Scenario(amplitude_m=100 * cfg.encoder_resolution_m, freq_hz=10.0, noise_level=0.01, disturbance_level=0.1,
                  seed=3, duration_s=0.1, t_ss_s=0.0)
    a = simulate(piped, cfg, sc, record=True).trace
    b = simulate(plain, replace(cfg, latency_ticks=piped.latency_cycles), sc, record=True).trace
    c = simulate(plain, cfg, sc, record=True).trace
    assert np.array_equal(a.dac, b.dac) and np.array_equal(a.error_counts, b.error_counts)
    assert a.resets.sum() > 0 and len(np.unique(a.dac)) > 100
    assert not np.array_equal(a.dac, c.dac)
