"""The one first-mismatch record (:mod:`resetfx.verification.mismatch`): what it finds, its text, and
the one DAC-saturation count.  Pure data: no tool runs."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from resetfx.verification import mismatch as mm


def _tables():
    names = ("dac", "x", "y")
    expected = np.array([[1, 2, 3]] * 12, dtype=np.int64)
    got = expected.copy()
    got[10, 1] = 7
    got[11, 0] = 0
    inputs = np.arange(100, 112)
    return names, expected, got, inputs


def test_first_mismatch_finds_the_first_sample_and_what_differs():
    names, expected, got, inputs = _tables()
    n_bad, m = mm.first_mismatch("C", names, expected, got, inputs)
    assert n_bad == 2
    assert (m.target, m.sample, m.input, m.fields) == ("C", 10, 110, ("x",))
    assert m.expected == {"dac": 1, "x": 2, "y": 3} and m.got == {"dac": 1, "x": 7, "y": 3}
    assert m.history == tuple(range(102, 110)) and len(m.history) == mm.HISTORY
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.sample = 0


def test_equal_tables_give_no_record_and_missing_rows_count():
    names, expected, _, inputs = _tables()
    assert mm.first_mismatch("C", names, expected, expected.copy(), inputs) == (0, None)
    n_bad, m = mm.first_mismatch("HDL", names, expected, expected[:9], inputs, missing="stopped")
    assert n_bad == 3 and m.sample == 9 and m.fields == ("stopped",) and m.got == {}


def test_text_names_sample_fields_history_and_marks_differences():
    names, expected, got, inputs = _tables()
    _, m = mm.first_mismatch("HDL", names, expected, got, inputs)
    m = dataclasses.replace(m, notes=("protocol: valid high again before the next strobe",))
    text = mm.format_mismatch(m, indent="  ")
    lines = text.splitlines()
    assert lines[0] == "  first mismatch at sample 10 (input 110); differs: x"
    assert "previous inputs: [102, 103, 104, 105, 106, 107, 108, 109]" in lines[1]
    assert "protocol: valid high again" in text and "HDL" in text
    marked = [ln.split()[0] for ln in lines if ln.endswith("<--")]
    assert marked == ["x"]
    missing = mm.format_mismatch(mm.first_mismatch("C", names, expected, expected[:11], inputs, missing="stopped")[1])
    assert "differs: stopped" in missing and all(ln.endswith(" -") for ln in missing.splitlines()[3:])
    assert m.to_dict()["fields"] == ["x"]
    _, two = mm.first_mismatch("kernel", names, expected, got, inputs, reference="interpreter")
    assert mm.format_mismatch(two).splitlines()[2].split() == ["value", "interpreter", "kernel"]


def test_dac_saturations_count_codes_at_either_limit():
    from resetfx.fixedpoint.arithmetic import QFormat
    from resetfx.fixedpoint.ir import Register

    class _IR:                                    # only what dac_saturations reads
        output = "dac"

        @staticmethod
        def reg(name):
            return Register("dac", QFormat(16, 0), "output")

    fmt = QFormat(16, 0)
    dac = np.array([fmt.min_int, 0, fmt.max_int, fmt.max_int - 1, fmt.max_int])
    assert mm.dac_saturations(_IR, dac) == 3
