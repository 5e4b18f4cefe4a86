"""The pipelined paper designs (``[hardware] mac_stages = 2``) in C and Verilog, bit for bit.

Independent truth: the emulator of the pipelined IR, and the compiled C of the *unpipelined* design.
The six committed paper designs, pipelined (the two shaping designs are committed pipelined,
``PAPER_MAC_STAGES``; tests/conftest.py pairs each design with its plain IR): their generated C (gcc,
all six) and Verilog (Verilator, one build for three of them) must equal the emulator on every output
sample and persisting register, the Verilog's measured strobe-to-valid latency must be the pipelined
IR's (longer than the plain one), and the pipelined C must give the same DAC codes and states as the
plain C on the same inputs (the pipelining changes timing only).  A pipelined C with one product
coefficient changed is caught.
"""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from resetfx.codegen import c_lang
from resetfx.verification import inputs
from resetfx.verification.c_target import build_c, verify_build, verify_c
from resetfx.verification.hdl_target import verify_verilog_many

ROOT = Path(__file__).resolve().parents[2] / "generated"
PAPER = sorted(p.name for p in ROOT.iterdir() if (p / "ir.json").is_file())
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


@pytest.fixture(scope="module")
def designs(paper_mac_pairs):
    """name -> (plain, pipelined) IR of each committed design (tests/conftest.py)."""
    assert sorted(paper_mac_pairs) == PAPER
    return paper_mac_pairs


@needs_gcc
@pytest.mark.tools
def test_pipelined_c_equals_the_emulator_and_the_plain_c(designs, tmp_path):
    for name, (plain, piped) in designs.items():
        e = inputs.standard_set(plain, 100_000, seed=7)
        b_plain, b_piped = build_c(plain, tmp_path / f"{name}_plain"), build_c(piped, tmp_path / f"{name}_piped")
        res = verify_build(b_piped, e)
        assert res.ok and res.n_resets > 0, res.describe()
        dac_a, st_a = b_plain.run(e, tag="a")
        dac_b, st_b = b_piped.run(e, tag="b")
        assert np.array_equal(dac_a, dac_b) and np.array_equal(st_a, st_b), name
        assert len(np.unique(dac_a)) > 100


@needs_gcc
@pytest.mark.tools
def test_a_wrong_product_in_the_pipelined_c_is_caught(designs, tmp_path):
    _, piped = designs["picglp_seq1"]
    nd = next(n for n in piped.nodes if piped.reg(n.dst).role == "product")
    files = c_lang.render_c(piped)
    src = next(k for k in files if k.endswith(".c"))
    lit = re.escape(c_lang.int64_literal(nd.terms[0].coef))
    text, n = re.subn(lit, c_lang.int64_literal(nd.terms[0].coef + 1), files[src], count=1)
    assert n == 1
    res = verify_c(piped, inputs.standard_set(piped, 20_000, seed=2), tmp_path, sources={**files, src: text})
    assert not res.ok and res.first_mismatch is not None


@pytest.mark.tools
def test_pipelined_verilog_is_bit_exact_with_the_longer_latency(designs, tmp_path_factory):
    import os
    workdir = os.environ.get("RESETFX_HDL_CACHE") or str(tmp_path_factory.mktemp("hdl"))
    # three of the six in one build (the build's time grows with the modules): the largest two and seq1
    chosen = {n: designs[n] for n in ("picglp_seq1", "picglp_seq1_shaping", "picglp_seq4_shaping")}
    cases = [(piped, inputs.standard_set(piped, 20_000, seed=5)) for _, piped in chosen.values()]
    results = verify_verilog_many(cases, workdir)
    for (name, (plain, piped)), r in zip(chosen.items(), results):
        assert r.ok, r.describe()
        assert r.latency_constant and r.latency_cycles_measured == piped.latency_cycles > plain.latency_cycles, name
        assert r.n_resets > 0
