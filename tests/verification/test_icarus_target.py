"""The "Verilog (Icarus)" target: the generated module and its portable testbench under Icarus Verilog
agree with the emulator's vectors, and the bench's verdict line catches a broken module (with the
sample and the field), a wrong latency, and is read even when the exit status says success."""
import dataclasses
import re
from pathlib import Path

import pytest

from resetfx.codegen.verilog_lang import render_verilog
from resetfx.codegen.verilog_tb import render_verilog_testbench
from resetfx.core.errors import FormatError, SpecError
from resetfx.emulation import emulate
from resetfx.fixedpoint import ir_load
from resetfx.toolchain.tools import has_tool
from resetfx.verification import inputs, vectors
from resetfx.verification.mismatch import dac_saturations
from resetfx.verification.tb_verdict import parse_verdict

ICARUS = has_tool("iverilog") and has_tool("vvp")
needs_icarus = pytest.mark.skipif(not ICARUS, reason="Icarus Verilog not installed (apt-get install iverilog)")
N = 3000


@pytest.fixture(scope="module")
def ir():
    """Sequence 2, as committed (tests/flow/test_generated.py keeps it the pipeline's)."""
    return ir_load.from_json((Path(__file__).resolve().parents[2] / "generated" / "picglp_seq2" / "ir.json").read_text())


@pytest.mark.tools
@needs_icarus
def test_generated_verilog_passes_under_icarus_lint_clean(ir, tmp_path):
    from resetfx.verification.icarus_target import verify_icarus
    e = inputs.standard_samples(ir, N, seed=4)
    r = verify_icarus(ir, e, workdir=tmp_path)
    assert r.ok, r.describe()
    assert r.verdict.line == f"PASS {N} samples" and r.verdict.returncode == 0
    assert r.latency_cycles_measured == ir.latency_cycles
    tr = emulate.run_controller(ir, e)
    assert r.n_resets == int(tr.resets.sum()) > 0
    assert r.n_dac_saturations == dac_saturations(ir, tr.dac) > 0
    assert r.warnings == ()                       # iverilog -Wall and vvp: not one warning
    assert not list(tmp_path.glob("run-*"))       # the run folder is gone


def _break_first_coefficient(src: str) -> str:
    """The module with one coefficient literal off by one (a wrong constant, as a bad render would be)."""
    m = re.search(r"\* (\d+)'sd(\d+);", src)
    assert m, "no positive coefficient literal found"
    return src[:m.start()] + f"* {m.group(1)}'sd{int(m.group(2)) + 1};" + src[m.end():]


@pytest.mark.tools
@needs_icarus
def test_a_broken_module_fails_with_sample_and_field(ir, tmp_path):
    from resetfx.verification.icarus_target import verify_icarus
    (name, src), = render_verilog(ir).items()
    e = inputs.standard_samples(ir, N, seed=4)
    r = verify_icarus(ir, e, workdir=tmp_path, sources={name: _break_first_coefficient(src)})
    assert not r.ok
    v = r.verdict
    assert v.returncode == 1                      # vvp's status after $fatal(1)
    assert v.sample is not None and v.field in {ir.output, "dac_code", *(x.name for x in ir.state_registers)}
    assert v.got != v.expected
    # the failing sample is the first one whose expected state differs from what the broken
    # coefficient computes: before it, the bench must have passed every sample
    assert 0 <= v.sample < N and f"FAIL sample {v.sample}: {v.field} = " in r.describe()


@pytest.mark.tools
@needs_icarus
def test_a_wrong_latency_is_reported_as_latency(ir, tmp_path):
    """A module one cycle slower (valid delayed by a register) fails on the latency of sample 0."""
    from resetfx.verification.icarus_target import verify_icarus
    (name, src), = render_verilog(ir).items()
    slow = src.replace("valid <= ", "valid_early <= ").replace(
        "\n);\n", "\n);\n    reg valid_early;\n    always @(posedge clk) valid <= valid_early;\n", 1)
    assert slow.count("valid_early <= ") >= 2
    r = verify_icarus(ir, inputs.standard_samples(ir, 50), workdir=tmp_path, sources={name: slow})
    assert not r.ok and r.verdict.sample == 0 and r.verdict.field == "latency", r.describe()
    assert r.latency_cycles_measured == ir.latency_cycles + 1


def test_verdict_needs_status_zero_a_pass_line_for_the_count_and_no_fail_line():
    assert parse_verdict("PASS 10 samples\n", 0, 10).ok
    # a FAIL line is a failure even when the simulator exited 0 (a bench built with RESETFX_TB_NO_FATAL)
    v = parse_verdict("FAIL sample 3: dac_code = -5, expected 7\n", 0, 10)
    assert not v.ok and (v.sample, v.field, v.got, v.expected) == (3, "dac_code", "-5", "7")
    assert not parse_verdict("PASS 9 samples\n", 0, 10).ok          # fewer samples than given
    assert not parse_verdict("PASS 10 samples\n", 1, 10).ok         # status says failure
    assert not parse_verdict("", 0, 10).ok                          # no verdict at all
    # GHDL's report prefix, and a field name with a space
    g = parse_verdict("tb.vhd:120:9:@1us:(report note): PASS 10 samples\n", 0, 10)
    assert g.ok
    w = parse_verdict("FAIL sample 0: vector line = missing, expected 41 hex digits in x.hex", 1, 10)
    assert (w.sample, w.field, w.got) == (0, "vector line", "missing")


def test_the_bench_refuses_vectors_of_another_design(ir):
    ok = vectors.vector_file(ir, [0, 1, -1])
    with pytest.raises(FormatError, match="IR"):
        render_verilog_testbench(ir, None, dataclasses.replace(ok, ir_digest="0" * 16))
    with pytest.raises(FormatError, match="latency"):
        render_verilog_testbench(ir, None, dataclasses.replace(ok, latency_cycles=ir.latency_cycles + 1))
    with pytest.raises(FormatError, match="columns"):
        render_verilog_testbench(ir, None, dataclasses.replace(ok, columns=ok.columns[:-1]))
    assert "picglp_seq2_tb.v" in render_verilog_testbench(ir, None, ok)
    for bad in ("../x.hex", 'a".hex', "a b.hex", ""):
        with pytest.raises(SpecError):
            render_verilog_testbench(ir, None, ok, file_name=bad)
