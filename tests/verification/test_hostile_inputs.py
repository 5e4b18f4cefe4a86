"""A data file must never run code: hostile fuzz reproducers and IR text.

* ``resetfx fuzz --replay FILE`` on reproducers mutated from a valid one (comment terminators,
  newlines with ``$system`` / ``initial`` / ``#include``, backticks, backslashes, trigraphs, NUL,
  path traversal in names, very long strings, missing keys, wrong types, ``ir = [1, 2, 3]``, a
  folder or a FIFO as FILE, inputs outside int32, huge ``n_samples``, absurd sizes and nesting):
  exit 2, exactly one stderr line naming the field, no traceback, and nothing created (the working
  folder, the ``-o`` folder and the temporary folder stay empty, no ``outside`` folder appears).
  Most cases run through ``cli.main`` in-process (a subprocess costs seconds on the shared
  machine); a representative subset runs the real ``python -m resetfx`` in a subprocess.
* The per-language comment escaping (C, Verilog, Python) on a hand-built IR that bypasses the
  loader: hostile text in every free-text field leaves the code itself unchanged (C and Verilog
  with comments stripped, the Python AST), and the C still compiles with ``-trigraphs -Werror``.
"""
from __future__ import annotations

import ast
import copy
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import resetfx
from resetfx.fixedpoint import ir_load
from resetfx.app import cli
from resetfx.verification import fuzz_check, fuzz_design, fuzz_load, reproducer
from resetfx.fixedpoint import ir as irmod
from resetfx.codegen import c_lang, verilog_lang
from resetfx.emulation import kernel_source as python_lang
from resetfx.core.errors import SpecError

HAVE_GCC = shutil.which("gcc") is not None
needs_gcc = pytest.mark.skipif(not HAVE_GCC, reason="gcc not installed")
SRC = str(Path(resetfx.__file__).resolve().parents[2])

N_SAMPLES = 500


def _design() -> fuzz_design.FuzzDesign:
    return fuzz_design.FuzzDesign("fzh", (fuzz_design.BlockSpec("lead", "b0_lead", (("wd_hz", 300.0), ("wt_hz", 3000.0))),
                                          fuzz_design.BlockSpec("fore", "b1_fore", (("wr_hz", 500.0), ("gamma", 0.5)))),
                                  input_kind="mixed", input_seed=3)


@pytest.fixture(scope="module")
def base() -> dict:
    """A valid reproducer as ``resetfx fuzz`` writes it (the IR, its input, the design)."""
    d = _design()
    ir = d.build_ir()
    vec = d.inputs(N_SAMPLES)
    res = fuzz_check.FuzzResult(d, "mismatch", n_samples=N_SAMPLES, ir=ir, vector=vec,
                          failures={"c": "MISMATCH at sample 3"})
    return json.loads(json.dumps(reproducer.reproducer(res, seed=5, index=0)))


def _paths(tmp_path: Path):
    cwd, tmpdir, src = tmp_path / "cwd", tmp_path / "tmp" / "a" / "b" / "c", tmp_path / "in"
    for p in (cwd, tmpdir, src):
        p.mkdir(parents=True)
    return cwd, tmpdir, src


def _nothing_created(tmp_path: Path, cwd: Path, tmpdir: Path):
    assert sorted(os.listdir(cwd)) == [], "the replay created files in the working folder"
    assert sorted(os.listdir(tmpdir)) == [], "the replay left a temporary folder (it built something)"
    assert not [p for p in tmp_path.rglob("*") if "outside" in p.name], "a folder escaped the build folder"
    assert not list(tmp_path.rglob("*.c")) and not list(tmp_path.rglob("*.v")), "code was generated"


def _check_refusal(rc: int, err: str, field: str):
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}: {err!r}"
    assert lines[0].startswith("resetfx: error: "), lines[0]
    assert field in lines[0], f"{field!r} not named in {lines[0]!r}"
    assert "Traceback" not in err


def _replay_in_process(path: Path, tmp_path, cwd, tmpdir, monkeypatch, capsys):
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("TMPDIR", str(tmpdir))
    monkeypatch.setattr(tempfile, "tempdir", str(tmpdir))
    capsys.readouterr()
    rc = cli.main(["fuzz", "--replay", str(path), "-o", "out"])
    return rc, capsys.readouterr().err


def _replay_subprocess(path: Path, cwd: Path, tmpdir: Path):
    env = dict(os.environ, PYTHONPATH=SRC, TMPDIR=str(tmpdir))
    p = subprocess.run([sys.executable, "-m", "resetfx", "fuzz", "--replay", str(path), "-o", "out"], cwd=cwd,
                       env=env, capture_output=True, text=True, timeout=300)
    return p.returncode, p.stderr


def _write(src: Path, rep) -> Path:
    path = src / "rep.json"
    path.write_text(json.dumps(rep), encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------
# Mutations: (id, function mutating the reproducer dict, field the message must name)
# ---------------------------------------------------------------------------------------------

def _set(path, value):
    def f(rep):
        obj = rep
        for k in path[:-1]:
            obj = obj[k]
        obj[path[-1]] = value
    return f


def _delete(path):
    def f(rep):
        obj = rep
        for k in path[:-1]:
            obj = obj[k]
        del obj[path[-1]]
    return f


C_BREAKOUT = '*/ int pwned(void) { return system("touch pwned"); } /*'
V_BREAKOUT = 'x\ninitial $system("touch pwned");\n//'
MUTATIONS = [
    ("step_label_comment_end", _set(["ir", "steps", 1, "label"], C_BREAKOUT), "ir.steps[1].label"),
    ("op_label_newline_include", _set(["ir", "steps", 0, "ops", 0, "label"], "a\n#include <stdlib.h>\n"),
     "ir.steps[0].ops[0].label"),
    ("op_label_verilog_system", _set(["ir", "steps", 2, "ops", 0, "label"], V_BREAKOUT), "ir.steps[2].ops[0].label"),
    ("meta_value_comment_end", lambda r: r["ir"]["meta"].__setitem__(0, ["method", C_BREAKOUT]), "ir.meta[0][1]"),
    ("meta_key_newline", lambda r: r["ir"]["meta"].__setitem__(0, ["k\ninitial $system(1);", "v"]), "ir.meta[0][0]"),
    ("meta_not_pair", lambda r: r["ir"]["meta"].__setitem__(0, ["a", "b", "c"]), "ir.meta[0]"),
    ("block_input_system", _set(["ir", "blocks", 0, "input"], V_BREAKOUT), "ir.blocks[0].input"),
    ("block_states_comment_end", _set(["ir", "blocks", 0, "states"], ["*/"]), "ir.blocks[0].states[0]"),
    ("block_role_backtick", _set(["ir", "blocks", 0, "role"], "`define pwned 1"), "ir.blocks[0].role"),
    ("block_flag_dollar", _set(["ir", "blocks", 1, "flag"], "$system"), "ir.blocks[1].flag"),
    ("block_name_traversal", _set(["ir", "blocks", 0, "name"], "../../outside"), "ir.blocks[0].name"),
    ("method_system", _set(["ir", "method"], "tustin */ system(1); /*"), "ir.method"),
    ("label_backslash", _set(["ir", "steps", 0, "label"], "splice \\"), "ir.steps[0].label"),
    ("label_trigraph", _set(["ir", "steps", 0, "label"], "what??/"), "ir.steps[0].label"),
    ("label_nul", _set(["ir", "steps", 0, "label"], "in\u0000put"), "ir.steps[0].label"),
    ("label_bidi", _set(["ir", "steps", 0, "label"], "in\u202eput"), "ir.steps[0].label"),
    ("label_very_long", _set(["ir", "steps", 0, "label"], "a" * 100_000), "ir.steps[0].label"),
    ("ir_name_traversal", _set(["ir", "name"], "../../../../outside"), "ir.name"),
    ("ir_name_nul", _set(["ir", "name"], "fzh\u0000x"), "ir.name"),
    ("ir_name_newline", _set(["ir", "name"], "fzh\n"), "ir.name"),
    ("ir_name_very_long", _set(["ir", "name"], "a" * 5000), "ir.name"),
    ("ir_name_reserved", _set(["ir", "name"], "module"), "ir.name"),
    ("register_name_traversal", _set(["ir", "registers", 1, "name"], "e/../../outside"), "ir.registers[1].name"),
    ("register_block_comment_end", _set(["ir", "registers", 2, "block"], "*/"), "ir.registers[2].block"),
    ("register_duplicate", lambda r: r["ir"]["registers"].__setitem__(2, copy.deepcopy(r["ir"]["registers"][1])),
     "ir.registers[2].name"),
    ("term_src_unknown", _set(["ir", "steps", 0, "ops", 0, "terms", 0, "src"], "nosuch"),
     "ir.steps[0].ops[0].terms[0].src"),
    ("design_name_traversal", lambda r: (r.__setitem__("ir", None), r["design"].__setitem__("name", "../../outside")),
     "design.name"),
    ("design_block_name_code", _set(["design", "blocks", 0, "name"], 'x"); system("id'), "design.blocks[0].name"),
    ("design_block_kind", _set(["design", "blocks", 0, "kind"], "__import__('os')"), "design.blocks[0].kind"),
    ("design_param_missing", _set(["design", "blocks", 0, "params"], [["wd_hz", "0x1p8"]]), "design.blocks[0].params"),
    ("design_input_bits_huge", _set(["design", "input_bits"], 10_000), "design.input_bits"),
    ("missing_register_fmt", _delete(["ir", "registers", 0, "fmt"]), "ir.registers[0].fmt"),
    ("missing_ir_steps", _delete(["ir", "steps"]), "ir.steps"),
    ("missing_input", _delete(["input"]), "input"),
    ("unknown_top_key", _set(["extra"], 1), "reproducer.extra"),
    ("wrong_type_init", _set(["ir", "registers", 0, "init"], "0"), "ir.registers[0].init"),
    ("wrong_type_bool_as_int", _set(["ir", "registers", 0, "init"], True), "ir.registers[0].init"),
    ("wrong_type_registers", _set(["ir", "registers"], {"a": 1}), "ir.registers"),
    ("wrong_type_terms", _set(["ir", "steps", 0, "ops", 0, "terms"], "1*e"), "ir.steps[0].ops[0].terms"),
    ("wrong_type_op", _set(["ir", "steps", 0, "ops", 0], 7), "ir.steps[0].ops[0]"),
    ("ir_is_array", _set(["ir"], [1, 2, 3]), "ir"),
    ("ir_version_bool", _set(["ir", "version"], True), "ir.version"),
    ("fs_hz_inf", _set(["ir", "fs_hz"], "inf"), "ir.fs_hz"),
    ("fs_hz_negative", _set(["ir", "fs_hz"], (-20000.0).hex()), "ir.fs_hz"),
    ("word_bits_huge", _set(["ir", "registers", 2, "fmt", "word_bits"], 100_000), "ir.registers[2].fmt.word_bits"),
    ("shift_huge", _set(["ir", "steps", 0, "ops", 0, "shift"], 1000), "ir.steps[0].ops[0].shift"),
    ("align_negative", _set(["ir", "steps", 0, "ops", 0, "terms", 0, "align"], -3), "ir.steps[0].ops[0].terms[0].align"),
    ("coef_outside_format", _set(["ir", "steps", 0, "ops", 0, "terms", 0, "coef"], 1 << 70),
     "ir.steps[0].ops[0].terms[0].coef"),
    ("too_many_registers", lambda r: r["ir"]["registers"].extend([r["ir"]["registers"][1]] * 5000), "ir.registers"),
    ("raw_input_narrow", _set(["ir", "registers", 0, "fmt", "word_bits"], 16), "ir.raw_input"),
    ("input_above_int32", _set(["input", 5], 2**31), "input[5]"),
    ("input_below_int32", _set(["input", 7], -(2**31) - 1), "input[7]"),
    ("input_huge_int", _set(["input", 2], 10**30), "input[2]"),
    ("input_float", _set(["input", 3], 1.5), "input[3]"),
    ("input_bool", _set(["input", 4], True), "input[4]"),
    ("input_too_long", _set(["input"], [0] * (fuzz_load.MAX_SAMPLES + 1)), "input"),
    ("n_samples_huge", lambda r: (r.__setitem__("ir", None), r.__setitem__("n_samples", 10**12)), "n_samples"),
    ("n_samples_negative", _set(["n_samples"], -1), "n_samples"),
    ("targets_code", _set(["targets"], ["c; rm -rf ~"]), "targets[0]"),
    ("version_wrong", _set(["version"], 99), "version"),
]


@pytest.mark.parametrize("mutate,field", [m[1:] for m in MUTATIONS], ids=[m[0] for m in MUTATIONS])
def test_hostile_reproducer_is_refused_in_process(base, tmp_path, monkeypatch, capsys, mutate, field):
    cwd, tmpdir, src = _paths(tmp_path)
    rep = copy.deepcopy(base)
    mutate(rep)
    rc, err = _replay_in_process(_write(src, rep), tmp_path, cwd, tmpdir, monkeypatch, capsys)
    _check_refusal(rc, err, field)
    _nothing_created(tmp_path, cwd, tmpdir)


SUBPROCESS_CASES = ("step_label_comment_end", "op_label_verilog_system", "ir_name_traversal", "label_nul",
                    "ir_is_array", "input_above_int32", "n_samples_huge", "design_name_traversal")


@pytest.mark.parametrize("case", SUBPROCESS_CASES)
def test_hostile_reproducer_is_refused_by_the_command(base, tmp_path, case):
    (mutate, field), = [m[1:] for m in MUTATIONS if m[0] == case]
    cwd, tmpdir, src = _paths(tmp_path)
    rep = copy.deepcopy(base)
    mutate(rep)
    rc, err = _replay_subprocess(_write(src, rep), cwd, tmpdir)
    _check_refusal(rc, err, field)
    _nothing_created(tmp_path, cwd, tmpdir)


def _raw_file(src: Path, data: bytes) -> Path:
    path = src / "rep.json"
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("make,message", [
    (lambda src: src, "is a folder"),
    (lambda src: _raw_file(src, b"[" * 200_000 + b"]" * 200_000), "too deeply"),
    (lambda src: _raw_file(src, b'{"format": "resetfx-fuzz-reproducer", "ir": "\xff\xfe"}'), "not UTF-8"),
    (lambda src: _raw_file(src, b'{"format": "resetfx-fuzz-reproducer", "version": 1,'), "not JSON"),
    (lambda src: _raw_file(src, b'[1, 2, 3]'), "not a resetfx fuzz reproducer"),
], ids=["folder", "deep_nesting", "not_utf8", "truncated", "top_level_array"])
def test_unreadable_reproducer_file_is_refused(tmp_path, monkeypatch, capsys, make, message):
    cwd, tmpdir, src = _paths(tmp_path)
    rc, err = _replay_in_process(make(src), tmp_path, cwd, tmpdir, monkeypatch, capsys)
    _check_refusal(rc, err, "fuzz.replay")
    assert message in err
    _nothing_created(tmp_path, cwd, tmpdir)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_fifo_as_reproducer_is_refused_without_reading_it(tmp_path):
    # reading a FIFO nobody writes would block for ever: it must be refused from its file type
    cwd, tmpdir, src = _paths(tmp_path)
    fifo = src / "rep.json"
    os.mkfifo(fifo)
    rc, err = _replay_subprocess(fifo, cwd, tmpdir)   # "refused within 300 s" (subprocess timeout)
    _check_refusal(rc, err, "fuzz.replay")
    assert "not a regular file" in err


def test_valid_reproducer_loads_unchanged(base, tmp_path):
    # the control for every refusal above: the unmutated file is accepted, IR and input intact
    path = _write(tmp_path, base)
    d = fuzz_load.load_reproducer(path)
    ir = _design().build_ir()
    assert d["ir"] == ir and d["ir"].digest() == base["ir_digest"]
    assert np.array_equal(d["input"], _design().inputs(N_SAMPLES))
    assert d["design"] == _design()


@needs_gcc
@pytest.mark.tools
def test_valid_reproducer_replays_and_cleans_up(base, tmp_path, monkeypatch, capsys):
    # the "nothing created" check is meaningful: a real replay compiles in the temporary folder
    # and removes it again, and the run itself passes
    cwd, tmpdir, src = _paths(tmp_path)
    rc, err = _replay_in_process(_write(src, base), tmp_path, cwd, tmpdir, monkeypatch, capsys)
    assert rc == 0, err
    _nothing_created(tmp_path, cwd, tmpdir)


def test_ir_from_dict_never_raises_python_errors(base):
    # every truncation of every record is a SpecError naming a path, never KeyError/TypeError
    ir = base["ir"]
    cases = [("registers", 0), ("blocks", 1), ("steps", 0)]
    n = 0
    for key, i in cases:
        rec = ir[key][i]
        for k in list(rec):
            bad = copy.deepcopy(ir)
            del bad[key][i][k]
            with pytest.raises(SpecError, match=re.escape(f"ir.{key}[{i}].{k}")):
                ir_load.from_dict(bad)
            for wrong in (None, [], {}, 1.5, "x" * 300):
                bad = copy.deepcopy(ir)
                bad[key][i][k] = wrong
                try:
                    ir_load.from_dict(bad)
                except SpecError as exc:
                    assert f"ir.{key}[{i}]" in str(exc)
                    n += 1
    assert n > 40


# ---------------------------------------------------------------------------------------------
# Defence in depth: the back-ends escape comment text of an IR that never went through the loader
# ---------------------------------------------------------------------------------------------

HOSTILE_TEXTS = [
    C_BREAKOUT,
    "x\n#include <stdlib.h>\nint y = system(\"id\");",
    V_BREAKOUT,
    "end\r\nendmodule\r\nmodule pwned;",
    "splice \\",
    "*\\",
    "/ start",
    "end *",
    "trigraph ??/",
    "???/",
    "nul \u0000 here",
    "`define pwned",
    "sep\u2028 int z;",
    "bidi \u202e reversed",
    '""" + __import__("os").system("id") + """',
]


def _with_text(ir: irmod.ControllerIR, texts) -> irmod.ControllerIR:
    """``ir`` with every free-text field (labels, meta, method, block info strings, register
    blocks) replaced by an entry of ``texts`` (cycled); names and arithmetic unchanged."""
    it = iter(lambda k=[0]: (k.__setitem__(0, k[0] + 1), texts[k[0] % len(texts)])[1], None)
    steps = tuple(replace(s, label=next(it), ops=tuple(replace(op, label=next(it)) for op in s.ops)) for s in ir.steps)
    # a reset block's flag is a register the emulator reads (not documentation): kept
    blocks = tuple(replace(b, role=next(it), input=next(it), output=next(it), trigger=next(it),
                           flag=b.flag if b.is_reset else next(it),
                           states=tuple(next(it) for _ in b.states),
                           shaping_states=tuple(next(it) for _ in b.shaping_states)) for b in ir.blocks)
    regs = tuple(replace(r, block=next(it)) for r in ir.registers)
    meta = tuple((next(it), next(it)) for _ in ir.meta)
    return replace(ir, steps=steps, blocks=blocks, registers=regs, meta=meta, method=next(it))


@pytest.fixture(scope="module")
def irs():
    ir = _design().build_ir()
    return ir, _with_text(ir, HOSTILE_TEXTS), _with_text(ir, ["benign text"])


def _strip_c_comments(code: str) -> str:
    return re.sub(r"/\*.*?\*/", "/**/", code, flags=re.S)


def test_c_comments_contain_hostile_text(irs, tmp_path):
    ir, hostile, benign = irs
    h, b = c_lang.render_c(hostile), c_lang.render_c(benign)
    for name in h:
        # the IR digest differs (the text is part of the IR); everything else outside comments is equal
        assert (_strip_c_comments(h[name]).replace(hostile.digest(), "D")
                == _strip_c_comments(b[name]).replace(benign.digest(), "D")), f"text escaped a comment in {name}"
        assert "\u0000" not in h[name] and "\u2028" not in h[name] and "??" not in h[name]
        assert "\\" not in h[name].replace("\\n", "")
    # the text really is there (escaped), so the comparison above is not vacuous
    assert "system(" in h[f"{ir.name}.h"] and "system(" not in b[f"{ir.name}.h"]
    if HAVE_GCC:
        for name, text in h.items():
            (tmp_path / name).write_text(text)
        p = subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-trigraphs",
                            "-fsyntax-only", str(tmp_path / f"{ir.name}.c")], capture_output=True, text=True,
                           cwd=tmp_path)
        assert p.returncode == 0, p.stderr


@pytest.mark.parametrize("text,expected", [
    ("*/", "* /"), ("/*", " / * "), ("*\\", "* /"), ("a??/", "a? ?/"), ("???", "? ? ?"),
    ("a\nb", "a b"), ("a\u0000b", "a b"), ("lead: state update 0", "lead: state update 0"),
])
def test_c_comment_text(text, expected):
    assert c_lang.comment_text(text) == expected


def _strip_v_comments(code: str) -> str:
    return "\n".join(line.split("//", 1)[0] for line in code.split("\n"))


def test_verilog_comments_contain_hostile_text(irs):
    ir, hostile, benign = irs
    (name, h), = verilog_lang.render_verilog(hostile).items()
    (_, b), = verilog_lang.render_verilog(benign).items()
    assert _strip_v_comments(h).replace(hostile.digest(), "D") == _strip_v_comments(b).replace(benign.digest(), "D")
    assert h.count("\n") == b.count("\n"), "hostile text added lines"
    assert "$system" in h and "`" not in h and "\\" not in h and "\r" not in h and "\u0000" not in h
    assert verilog_lang.comment_text("a  b: x <- gamma x") == "a  b: x <- gamma x"   # layout kept


def test_python_kernel_comments_contain_hostile_text(irs):
    ir, hostile, benign = irs
    named = replace(hostile, name='fzh""" + __import__("os").system("id") + """\\')
    h = python_lang.render_kernel(named).replace(named.digest(), "D")
    b = python_lang.render_kernel(benign).replace(benign.digest(), "D")
    th, tb = ast.parse(h), ast.parse(b)   # parses at all: no NUL, no broken docstring
    assert isinstance(th.body[0], ast.Expr) and "system" in th.body[0].value.value
    assert ast.dump(ast.Module(th.body[1:], [])) == ast.dump(ast.Module(tb.body[1:], []))
    assert h.count("\n") == b.count("\n")
