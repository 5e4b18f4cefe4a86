"""Bundle specs (resetfx.flow.spec_bundle), the bundle as data (resetfx.fixedpoint.bundle) and its files
(resetfx.flow.bundle): members are the spec with one variation each, designed as single specs are;
members with different input/output formats are refused; the generated folder holds every member's
code exactly as a single design renders it, and is byte-reproducible."""
from __future__ import annotations

import json

import pytest

from resetfx.app import cli
from resetfx.codegen.c_lang import render_c
from resetfx.codegen.verilog_lang import render_verilog
from resetfx.codegen.vhdl_lang import render_vhdl
from resetfx.core.errors import SpecError
from resetfx.fixedpoint.bundle import ControllerBundle
from resetfx.flow.bundle import bundle_files, design_bundle
from resetfx.flow.pipeline import design_from_spec
from resetfx.flow.spec import parse_spec

FAST = {"fixed_point": {"policy": "default"}}


def test_members_are_the_spec_with_one_variation_each():
    spec = parse_spec({"name": "pb", "controller": {"bundle": [1, "Lag-Reset-Lead", {"sequence": 4, "shaping": True}],
                                                     "wf_hz": 200.0}, **FAST})
    b = spec.bundle
    assert b.name == "pb" and b.inactive == "hold"
    assert [m.name for m in b.members] == ["pb_m0", "pb_m1", "pb_m2"]
    assert b.labels == ("Lead-Reset-Lag", "Lag-Reset-Lead", "Lead-Lag-Reset + shaping")
    assert [m.shaping for m in b.members] == [False, False, True]
    # the spec itself is the first member (what analyse / compare use)
    assert spec.name == "pb_m0" and spec.sequence == ("lead", "reset", "lag")
    # each member is exactly the single spec of that sequence (same Kp, same wf_hz), only renamed
    single = parse_spec({"name": "pb_m2", "controller": {"sequence": 4, "shaping": True, "wf_hz": 200.0}, **FAST})
    assert b.members[2] == single
    assert design_from_spec(b.members[2]).ir == design_from_spec(single).ir


def test_bundle_refuses_members_with_different_dac_formats():
    a = design_from_spec(parse_spec({"name": "x_m0", "controller": {"sequence": 1}, **FAST})).ir
    c = design_from_spec(parse_spec({"name": "x_m1", "controller": {"sequence": 2}, "actuator": {"dac_bits": 12},
                                     **FAST})).ir
    with pytest.raises(SpecError, match=r"controller\.bundle\[1\]: member B writes its DAC code as Q11\.0, member A as "
                                        r"Q15\.0 \(allowed: members with one DAC format\)"):
        ControllerBundle("x", (a, c), ("x_m0", "x_m1"), ("A", "B"))
    with pytest.raises(SpecError, match="controller.bundle_inactive"):
        ControllerBundle("x", (a, a), ("x_m0", "x_m1"), ("A", "B"), "freeze")
    with pytest.raises(SpecError, match="must all differ"):
        ControllerBundle("x", (a, a), ("x_m0", "x"), ("A", "B"))


def test_digest_names_members_order_and_policy():
    spec = parse_spec({"name": "pb", "controller": {"bundle": [1, 2]}, **FAST})
    b = design_bundle(spec).bundle
    flipped = ControllerBundle(b.name, b.members[::-1], b.member_names, b.labels[::-1])
    reset = ControllerBundle(b.name, b.members, b.member_names, b.labels, "reset")
    assert len({b.digest(), flipped.digest(), reset.digest()}) == 3
    assert b.digest() == design_bundle(spec).bundle.digest()
    assert b.select_bits == 1 and b.effective_member(1) == 1
    with pytest.raises(SpecError, match="select: 2 does not fit the 1-bit select input"):
        b.effective_member(2)


def test_files_hold_each_member_as_a_single_design_renders_it():
    b = design_bundle(parse_spec({"name": "pb", "controller": {"bundle": [2, 3], "bundle_inactive": "reset"}, **FAST})).bundle
    files = bundle_files(b)
    for ir, m in zip(b.members, b.member_names):
        for name, text in {**render_c(ir, m), **render_verilog(ir, m)}.items():
            assert files[name] == text
    man = json.loads(files["manifest.json"])
    assert man["kind"] == "bundle" and man["bundle_digest"] == b.digest() and man["inactive"] == "reset"
    assert [m["ir_digest"] for m in man["members"]] == [ir.digest() for ir in b.members]
    assert set(man["files"]) == set(files) - {"manifest.json"}
    assert "pb_m0_step(&s->m0" in files["pb.c"] and "pb_m1_init(&s->m1)" in files["pb.c"]
    assert "pb_m1 u_m1 (" in files["pb.v"] and "rst_m0 = rst | (last" in files["pb.v"]
    # the VHDL: each member's entities as a single design renders them, and the wrapper
    for ir, m in zip(b.members, b.member_names):
        assert files[f"{m}.vhd"] == render_vhdl(ir, m)[f"{m}.vhd"]
    assert "u_m1 : entity work.pb_m1_core(rtl)" in files["pb.vhd"] and "entity pb is" in files["pb.vhd"]
    assert not any(k.endswith(".vhd") for k in bundle_files(b, vhdl=False))


def test_generate_cli_is_byte_reproducible(tmp_path, capsys):
    spec = tmp_path / "b.toml"
    spec.write_text('name = "pb"\n[controller]\nbundle = [1, 4]\n[fixed_point]\npolicy = "default"\n')
    folders = []
    for k in range(2):
        out = tmp_path / f"out{k}"
        assert cli.main(["generate", str(spec), "-o", str(out), "-q"]) == 0
        folders.append({p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")})
    assert folders[0] == folders[1]
    assert {"pb.c", "pb.h", "pb.v", "pb_m0.v", "pb_m1.c", "manifest.json"} <= set(folders[0])
    assert b"/tmp" not in folders[0]["pb.v"] and b"/tmp" not in folders[0]["manifest.json"]
