"""``resetfx generate --testbench``: the files exactly as the CLI writes them, copied to another folder,
run under Icarus with the command lines of their README and pass; a corrupted vector line fails with
that sample's number and a non-zero exit; a broken module fails; the files are byte-reproducible."""
from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from resetfx.toolchain.tools import has_tool, iverilog_command, vvp_command
from resetfx.verification import vectors
from resetfx.verification.tb_verdict import parse_verdict

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
ICARUS = has_tool("iverilog") and has_tool("vvp")
N = 2000
NAME = "picglp_seq1"          # the default spec's name


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> Path:
    """The folder ``resetfx generate --testbench`` wrote (default spec)."""
    out = tmp_path_factory.mktemp("gen") / "out"
    r = subprocess.run([sys.executable, "-m", "resetfx", "generate", "--testbench", "--testbench-samples", str(N),
                        "-o", str(out), "-q"], env=ENV, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def default_ir():
    """The default spec's design, as committed (tests/flow/test_generated.py keeps it the pipeline's)."""
    from resetfx.fixedpoint import ir_load
    return ir_load.from_json((ROOT / "generated" / NAME / "ir.json").read_text())


def _readme_commands(folder: Path) -> list[list[str]]:
    """The Icarus command lines of README_testbench.txt, with the programs resetfx finds."""
    text = (folder / "README_testbench.txt").read_text()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip().startswith(("iverilog ", "vvp "))]
    assert len(lines) == 2, lines
    cmds = [shlex.split(ln) for ln in lines]
    cmds[0][:1] = list(iverilog_command())
    cmds[1][:1] = list(vvp_command())
    return cmds


def _run_readme(folder: Path):
    proc = None
    for cmd in _readme_commands(folder):
        proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, timeout=600)
        if cmd[0] == iverilog_command()[0]:
            assert proc.returncode == 0, proc.stderr
            assert "warning" not in (proc.stdout + proc.stderr).lower(), proc.stderr
    return proc


def test_generate_writes_the_testbench_files_and_lists_them(written):
    names = {p.name for p in written.iterdir()}
    # the VHDL brings its testbench and, beside it, the LabVIEW IPIN wrapper and its configuration hint
    vhdl = {f"{NAME}.vhd", f"{NAME}_tb.vhd", f"{NAME}_ipin.vhd", f"{NAME}_ipin.txt"}
    assert {f"{NAME}.v", f"{NAME}_tb.v", f"{NAME}_vectors.hex", "README_testbench.txt", *vhdl} <= names
    man = (written / "manifest.json").read_text()
    assert all(f'"{n}"' in man for n in (f"{NAME}_tb.v", f"{NAME}_vectors.hex", *vhdl))
    body = [ln for ln in (written / f"{NAME}_vectors.hex").read_text().splitlines() if not ln.startswith("//")]
    assert len(body) == N


def test_the_files_are_byte_reproducible(written, default_ir):
    """The CLI's files equal an in-process render: a pure function of the spec and the count."""
    from resetfx.flow.generate import generated_files
    files = generated_files(default_ir, NAME, testbench=N)
    for name, text in files.items():
        assert (written / name).read_text() == text, name


@pytest.mark.tools
@pytest.mark.skipif(not ICARUS, reason="Icarus Verilog not installed (apt-get install iverilog)")
def test_written_files_pass_then_a_corrupted_line_and_a_broken_module_fail(written, default_ir, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(written, copy)
    ok = _run_readme(copy)
    v = parse_verdict(ok.stdout, ok.returncode, N)
    assert v.ok and ok.returncode == 0 and v.line == f"PASS {N} samples", ok.stdout + ok.stderr
    # the bench's parameters: fewer samples, through resetfx's own runner
    from resetfx.toolchain.icarus import run_testbench
    few = run_testbench(copy, [f"{NAME}.v", f"{NAME}_tb.v"], f"{NAME}_tb", params={"N_SAMPLES": 100})
    assert parse_verdict(few.stdout, few.returncode, 100).ok, few.stdout + few.stderr
    missing = run_testbench(copy, [f"{NAME}.v", f"{NAME}_tb.v"], f"{NAME}_tb",
                            params={"VECTOR_FILE": "absent.hex", "N_SAMPLES": 10})
    v = parse_verdict(missing.stdout, missing.returncode, 10)
    assert (v.sample, v.field) == (0, "vector line") and missing.returncode == 1

    # one sample's expected DAC code off by one: FAIL on exactly that sample, non-zero exit
    hexfile = copy / f"{NAME}_vectors.hex"
    lines = hexfile.read_text().splitlines()
    head = sum(1 for ln in lines if ln.startswith("//"))
    cols = vectors.vector_columns(default_ir)
    dac = next(c for c in cols if c.name == "dac_code")
    k = 1234
    line = lines[head + k]
    want = vectors.parse_vector_line(line, cols)["dac_code"]
    field = line[dac.digit_offset:dac.digit_offset + dac.digits]
    bad = format((int(field, 16) + 1) % (1 << dac.width), f"0{dac.digits}x")
    lines[head + k] = line[:dac.digit_offset] + bad + line[dac.digit_offset + dac.digits:]
    hexfile.write_text("\n".join(lines) + "\n")
    r = _run_readme(copy)
    v = parse_verdict(r.stdout, r.returncode, N)
    assert r.returncode != 0 and not v.ok
    assert (v.sample, v.field, v.got) == (k, "dac_code", str(want)), r.stdout
    assert v.expected == str(vectors.parse_vector_line(lines[head + k], cols)["dac_code"])

    # the original vectors and a module with one wrong constant: caught
    shutil.copy(written / f"{NAME}_vectors.hex", hexfile)
    src = (copy / f"{NAME}.v").read_text()
    m = re.search(r"= lead_x0 \* (-?)(\d+)'sd(\d+);", src) or re.search(r"\* (-?)(\d+)'sd(\d+);", src)
    broken = src[:m.start(3)] + str(int(m.group(3)) + 7) + src[m.end(3):]
    (copy / f"{NAME}.v").write_text(broken)
    r = _run_readme(copy)
    v = parse_verdict(r.stdout, r.returncode, N)
    assert r.returncode != 0 and not v.ok and v.sample is not None, r.stdout
