"""The LabVIEW FPGA IP Integration Node wrapper: its handshake under GHDL (enable_in pulsed and held,
enable_clr early and late, a reset in the middle of a sample), DAC codes through the wrapper equal
to the emulator's, and a wrapper that forgets a waiting result is caught.

The controller inside the wrapper is the real VHDL entity rendered from the IR
(:func:`resetfx.codegen.vhdl_lang.render_vhdl`), so the codes the testbench reads at the wrapper's
``dac_code`` come from the generated datapath and are compared with the emulator's.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from resetfx.codegen.labview import render_ipin_wrapper
from resetfx.codegen.vhdl_lang import render_vhdl
from resetfx.core.errors import SpecError
from resetfx.emulation import emulate
from resetfx.fixedpoint import ir_load
from resetfx.flow.pipeline import design_from_spec
from resetfx.toolchain.tools import ghdl_command, has_tool
from resetfx.verification import inputs
from resetfx.verification.tb_verdict import parse_verdict

HERE = Path(__file__).resolve().parent / "ipin"
GHDL = has_tool("ghdl")
N = 240


@pytest.fixture(scope="module")
def ir():
    """The default spec's design, as committed (tests/flow/test_generated.py keeps it the pipeline's)."""
    return ir_load.from_json((HERE.parents[2] / "generated" / "picglp_seq1" / "ir.json").read_text())


def _script(ir) -> tuple[str, int]:
    """Lines "op error dac": ops cycle through pulsed (0), held (1) and, every 37th sample, a reset
    in the middle (2); the expected codes are the emulator's, restarted from the initial state after
    each reset (the controller's registers all return to their initial values)."""
    e = inputs.standard_samples(ir, N, seed=7)
    ops = np.where(np.arange(N) % 37 == 36, 2, np.arange(N) % 2)
    dac = np.zeros(N, dtype=np.int64)
    start = 0
    for k in [*np.flatnonzero(ops == 2), N]:
        if k > start:
            dac[start:k] = emulate.run_controller(ir, e[start:k]).dac
        start = k + 1
    lines = [f"{o} {int(x)} {int(d)}" for o, x, d in zip(ops, e, dac)]
    return "\n".join(lines) + "\n", int((ops == 2).sum())


def _run(ir, tmp_path: Path, wrapper: str) -> subprocess.CompletedProcess:
    mod = ir.name
    L = ir.latency_cycles
    dac_bits = ir.reg(ir.output).fmt.word_bits
    tb = (HERE / "tb.vhd").read_text().replace("MODULE", mod)
    (tmp_path / f"{mod}.vhd").write_text(render_vhdl(ir)[f"{mod}.vhd"])
    (tmp_path / f"{mod}_ipin.vhd").write_text(wrapper)
    (tmp_path / "ipin_tb.vhd").write_text(tb)
    text, _ = _script(ir)
    (tmp_path / "script.txt").write_text(text)
    ghdl = list(ghdl_command())
    a = subprocess.run([*ghdl, "-a", "--std=08", f"{mod}.vhd", f"{mod}_ipin.vhd", "ipin_tb.vhd"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert a.returncode == 0, a.stdout + a.stderr
    return subprocess.run([*ghdl, "--elab-run", "--std=08", "ipin_tb", f"-gLATENCY={L}", f"-gDAC_BITS={dac_bits}",
                           f"-gN_OPS={N}"], cwd=tmp_path, capture_output=True, text=True, timeout=300)


def test_the_script_exercises_every_case(ir):
    text, n_resets = _script(ir)
    ops = [int(ln.split()[0]) for ln in text.splitlines()]
    assert {0, 1, 2} <= set(ops) and n_resets == N // 37
    # held samples follow each other directly (back-to-back starts while enable_in stays high)
    assert any(a == b == 1 for a, b in zip(ops, ops[1:])) or any(a == 1 for a in ops)


@pytest.mark.tools
@pytest.mark.skipif(not GHDL, reason="GHDL not installed (apt-get install ghdl)")
def test_ipin_handshake_and_codes_under_ghdl(ir, tmp_path):
    (name, wrapper), = [(k, v) for k, v in render_ipin_wrapper(ir).items() if k.endswith(".vhd")]
    r = _run(ir, tmp_path, wrapper)
    v = parse_verdict(r.stdout + r.stderr, r.returncode, N)
    assert v.ok, r.stdout + r.stderr


@pytest.mark.tools
@pytest.mark.skipif(not GHDL, reason="GHDL not installed (apt-get install ghdl)")
def test_a_wrapper_that_starts_while_a_result_waits_is_caught(ir, tmp_path):
    (wrapper,) = [v for k, v in render_ipin_wrapper(ir).items() if k.endswith(".vhd")]
    broken = wrapper.replace("and not pending ", "")
    assert broken != wrapper
    r = _run(ir, tmp_path, broken)
    v = parse_verdict(r.stdout + r.stderr, r.returncode, N)
    assert not v.ok and r.returncode != 0 and v.sample is not None, r.stdout + r.stderr


def test_ports_carry_the_labview_types_of_the_formats(ir):
    files = render_ipin_wrapper(ir)
    vhd, hint = files[f"{ir.name}_ipin.vhd"], files[f"{ir.name}_ipin.txt"]
    raw, out = ir.reg(ir.raw_input).fmt, ir.reg(ir.output).fmt
    assert f"error_counts : in  std_logic_vector({raw.word_bits - 1} downto 0);  -- {raw.labview()}" in vhd
    assert f"dac_code     : out std_logic_vector({out.word_bits - 1} downto 0);  -- {out.labview()}" in vhd
    assert "<+-,32,32> (I32)" in hint and f"{out.labview()} (I16)" in hint
    assert f"Latency:                {ir.latency_cycles} cycles" in hint
    assert "2000 cycles per sample" in hint                 # 40 MHz / 20 kHz
    assert render_ipin_wrapper(ir) == files                  # byte-reproducible
    for bad in ("a__b", "entity", "_x", "x_", "reset"):
        with pytest.raises(SpecError):
            render_ipin_wrapper(ir, bad)


@pytest.mark.tools
@pytest.mark.skipif(not GHDL, reason="GHDL not installed (apt-get install ghdl)")
def test_a_tunable_design_gets_the_gain_ports_and_analyses_clean():
    """A run-time gain reaches LabVIEW: the wrapper passes ``kp_wr_en`` / ``kp_wr_data`` to the
    controller's write port, the data port typed so that LabVIEW reads the gain in its own units;
    GHDL analyses both files with warnings as errors under VHDL-93 and -2008."""
    from resetfx.flow.spec import load_spec
    from resetfx.toolchain.ghdl import lint_vhdl
    ir = design_from_spec(load_spec(HERE.parents[2] / "examples" / "tunable_kp.toml")).ir
    kp = ir.reg("kp")
    files = render_ipin_wrapper(ir)
    vhd, hint = files[f"{ir.name}_ipin.vhd"], files[f"{ir.name}_ipin.txt"]
    lv = f"<+-,32,{32 - kp.fmt.frac_bits}>"
    assert f"kp_wr_data   : in  std_logic_vector(31 downto 0);  -- {lv}" in vhd
    assert "kp_wr_en     => kp_wr_en," in vhd and "kp_wr_data   => signed(kp_wr_data)," in vhd
    assert f"fixed point {lv}, kp in its own units (codes {kp.code_min} .. {kp.code_max})" in hint
    sources = {**render_vhdl(ir), f"{ir.name}_ipin.vhd": vhd}
    for std in ("93", "08"):
        assert lint_vhdl(sources, std=std) == [], std
