"""Fixtures the bundle tests share: the C/Verilog bundle tests and the VHDL bundle test run the same
three-member bundle (sequences 1, 2 and 4 with the shaping filter), with held and with reset states."""
import pytest

from resetfx.fixedpoint.bundle import ControllerBundle
from resetfx.flow.bundle import design_bundle
from resetfx.flow.spec import parse_spec


@pytest.fixture(scope="module")
def bundles():
    spec = parse_spec({"name": "tbb", "controller": {"bundle": [1, 2, {"sequence": 4, "shaping": True}]},
                       "fixed_point": {"policy": "default"}})
    hold = design_bundle(spec).bundle
    reset = ControllerBundle(hold.name, hold.members, hold.member_names, hold.labels, "reset")
    assert hold.latencies == (7, 7, 8) and hold.select_bits == 2
    return {"hold": hold, "reset": reset}


#: The line of the 3-member bundle's VHDL wrapper that resets member 1 when it is switched out
#: (``reset`` policy), and what the broken wrapper of the tests has instead.
VHDL_RESET_M1 = ("  rst_m1    <= '1' when rst = '1' or (last = '1' and sel_out = to_unsigned(1, 2) and "
                 "sel_last /= to_unsigned(1, 2)) else '0';")
VHDL_NO_RESET_M1 = "  rst_m1    <= rst;"
