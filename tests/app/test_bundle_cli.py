"""``resetfx verify`` of a bundle spec, as a user runs it: the C bundle against the bundle emulator,
every family from power-up with its own select schedule, and a report with one row per target."""
from __future__ import annotations

import json

import pytest

from resetfx.app import cli


@pytest.mark.tools
def test_verify_bundle_spec_c_only(tmp_path, capsys):
    spec = tmp_path / "b.toml"
    spec.write_text('name = "vb"\n[controller]\nbundle = [1, {sequence = 4, shaping = true}, 3]\n'
                    'bundle_inactive = "reset"\n[fixed_point]\npolicy = "default"\n')
    out = tmp_path / "out"
    rc = cli.main(["verify", str(spec), "-o", str(out), "-q", "--no-verilog", "--no-icarus", "--no-vhdl", "--samples-c", "4000"])
    assert rc == 0, capsys.readouterr().err
    v = json.loads((out / "verify.json").read_text())
    assert v["ok"] is True and len(v["ir_digest"]) == 16
    assert [r["target"] for r in v["results"]] == ["C bundle (gcc -O2)", "C bundle (UBSan+ASan)"]
    for row in v["results"]:
        assert row["families"] and sum(f["n_samples"] for f in row["families"]) == row["n_samples"]
        assert row["n_resets"] > 0
    # every member's range proof was attacked, named by member
    names = {c["register"].split(".")[0] for c in v["range_checks"]}
    assert names == {"vb_m0", "vb_m1", "vb_m2"}
    assert "C bundle (gcc -O2)" in (out / "verify.md").read_text()
