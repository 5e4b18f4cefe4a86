"""The spec's new block kinds (issue 12): ``notch``, ``lowpass2``, ``ss`` and ``tf`` with complex poles.

Each table is parsed by :func:`resetfx.flow.spec.parse_spec` and must give the block the model's
factory gives for the same numbers (the refusals are rows of tests/app/test_bad_input_table.py).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from resetfx.flow.spec import parse_spec
from resetfx.model import blocks
from resetfx.model import block_factories


def one_block(table: dict):
    spec = parse_spec({"controller": {"type": "custom", "sequence": ["b", "r"],
                                      "blocks": {"b": table, "r": {"kind": "fore", "wr_hz": 50.0}}}})
    return spec.controller.blocks[0]


@pytest.mark.parametrize("keys", [
    {"depth_db": 25.0, "width_hz": 60.0},
    {"depth_db": 25.0, "pole_damping": 0.2},
    {"zero_damping": 0.01, "width_hz": 60.0},
    {"zero_damping": 0.0, "pole_damping": 0.2},
])
def test_notch_table_is_the_model_notch(keys):
    blk = one_block({"kind": "notch", "freq_hz": 700, **keys})
    want = blocks.notch(700.0, keys.get("zero_damping"), keys.get("pole_damping"), depth_db=keys.get("depth_db"),
                        width_hz=keys.get("width_hz"), name="b")
    assert blk == want
    assert blk.role == "notch" and set(dict(blk.params)) == {"freq_hz", "zero_damping", "pole_damping"}


def test_lowpass2_table_is_the_model_lowpass2():
    blk = one_block({"kind": "lowpass2", "freq_hz": 1200, "damping": 0.35})
    assert blk == blocks.lowpass2(1200.0, 0.35, name="b")
    assert abs(blk.freq_response([1e-3])[0]) == pytest.approx(1.0)


def test_tf_table_with_complex_poles_and_zeros():
    w = 2 * math.pi * 400
    num, den = [1.0, 0.05 * w, w * w], [1.0, 0.6 * w, w * w]
    blk = one_block({"kind": "tf", "num": num, "den": den})
    s = 2j * math.pi * np.array([100.0, 400.0, 2000.0])
    assert np.allclose(blk.freq_response(s.imag), np.polyval(num, s) / np.polyval(den, s), rtol=1e-9)
    assert np.all(np.abs(blk.ss.poles().imag) > 0)


@pytest.mark.parametrize("vectors", [
    {"B": [0.0, 1.0], "C": [1e6, 0.0]},
    {"B": [[0.0], [1.0]], "C": [[1e6, 0.0]], "D": 0.0},
])
def test_ss_table_is_the_model_linear_ss(vectors):
    A = [[0.0, 1.0], [-1e6, -300.0]]
    blk = one_block({"kind": "ss", "A": A, **vectors})
    assert not blk.is_reset
    assert blk == blocks.linear_ss(A, [0.0, 1.0], [1e6, 0.0], 0.0, name="b")
    assert np.all(np.abs(blk.ss.poles().imag) > 0)


def test_ss_table_of_order_8_is_accepted():
    n = blocks.MAX_LINEAR_ORDER
    A = [[(-1000.0 * (i + 1) if i == j else 0.0) for j in range(n)] for i in range(n)]
    blk = one_block({"kind": "ss", "A": A, "B": [1.0] * n, "C": [1.0] * n, "D": 1.0})
    assert blk.ss.order == n


def test_every_block_kind_has_a_table_and_every_new_kind_a_factory():
    from resetfx.flow.spec_controller import BLOCK_KINDS
    for kind in ("notch", "lowpass2", "tf", "ss"):
        assert kind in BLOCK_KINDS and kind in block_factories.BLOCK_FACTORIES


def test_analyse_reports_the_tuned_gain_of_a_custom_controller(tmp_path, capsys):
    from resetfx.app import cli
    spec = tmp_path / "auto.toml"
    spec.write_text('[controller]\ntype = "custom"\nsequence = ["g", "ld", "r", "i", "lp"]\nwc_hz = 100\n'
                    '[controller.blocks.g]\nkind = "gain"\nk = "auto"\n'
                    '[controller.blocks.ld]\nkind = "lead"\nwd_hz = 40\nwt_hz = 600\n'
                    '[controller.blocks.r]\nkind = "fore"\nwr_hz = 25\n'
                    '[controller.blocks.i]\nkind = "pi"\nkp = 1.0\nwi_hz = 10\n'
                    '[controller.blocks.lp]\nkind = "lowpass2"\nfreq_hz = 2000\ndamping = 0.7\n', encoding="utf-8")
    capsys.readouterr()
    assert cli.main(["analyse", str(spec), "-o", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "DF crossover      100.00 Hz" in out
    assert "gain g.k" in out and "tuned for the DF crossover at wc" in out
