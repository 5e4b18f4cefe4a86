"""VHDL of a controller bundle: the render context of ``templates/vhdl/bundle.vhd.j2`` and of its testbench.

Owns the VHDL twin of :mod:`resetfx.codegen.verilog_bundle`: the members of a
:class:`resetfx.fixedpoint.bundle.ControllerBundle` rendered as today
(:func:`resetfx.codegen.vhdl_lang.render_vhdl`, entities ``<member>`` and ``<member>_core``), and one
file ``<bundle>.vhd`` with two entities: ``<bundle>_core`` instantiates every member's core, strobes
only the selected one, multiplexes ``dac_code`` and ``valid`` from the member that computed the last
sample and, with ``inactive = "reset"``, holds the member switched out in reset for one clock edge at
the end of the first sample of the member switched in; its extra ports carry every member's
persisting registers (``m<i>_probe_<j>``) for the testbench, as the single controller's core does
(GHDL 2.0 cannot simulate VHDL-2008 external names).  ``<bundle>`` is a port map of it with the
Verilog wrapper's ports, but for the select input: ``select`` is a reserved word of VHDL, so the
port is ``sel``.  The semantics are :mod:`resetfx.fixedpoint.bundle`'s and the cycle-level timing is
the Verilog wrapper's (``docs/bundle.md``); this module decides widths and spells literals (through
:mod:`resetfx.codegen.vhdl_lang`), the templates hold the shape.
"""
from __future__ import annotations

from resetfx.codegen.vhdl_lang import (INPUT_PORT_BITS, check_identifier, comment_text, core_entity, literal,
                                       provenance, render_vhdl, vhdl_context)
from resetfx.core.errors import SpecError
from resetfx.core.templates import render
from resetfx.core.version import VERSION
from resetfx.fixedpoint.bundle import ControllerBundle

__all__ = ["WRAPPER_NETS", "SELECT_PORT", "vhdl_bundle_context", "render_vhdl_bundle", "tb_bundle_context"]

#: The select input's VHDL name (``select`` is reserved in VHDL).
SELECT_PORT = "sel"
#: Ports and signals of the wrapper (VHDL ignores case: compared in lower case); the bundle and its
#: members may not be named like one of them.
WRAPPER_NETS = frozenset({"clk", "rst", "strobe", SELECT_PORT, "error_counts", "dac_code", "valid", "sel_eff",
                          "sel_run", "sel_out", "sel_last", "count", "lat_sel", "busy", "start", "last", "core",
                          "u", "rtl", "sim"})


def _unsigned(value: int, width: int) -> str:
    return literal(value, width, signed=False)


def _chain(sel: str, width: int, values: list[str]) -> str:
    """``v0 when sel = 0 else v1 when sel = 1 else ... v_last``: a multiplexer as one conditional
    signal assignment (VHDL-93)."""
    parts = [f"{v} when {sel} = {_unsigned(i, width)} else" for i, v in enumerate(values[:-1])]
    return " ".join([*parts, values[-1]])


def vhdl_bundle_context(bundle: ControllerBundle) -> dict:
    """The render context of the bundle's VHDL file (plain data, deterministic).

    Parameters
    ----------
    bundle : ControllerBundle
        The bundle.

    Returns
    -------
    dict
        Names, widths, literals, multiplexers and the member list ``templates/vhdl/bundle.vhd.j2`` uses.

    Raises
    ------
    SpecError
        A bundle or member name that is no VHDL identifier or clashes with a net of the wrapper.
    """
    name = check_identifier(bundle.name, "name")
    taken = {n.lower() for n in WRAPPER_NETS}
    for n in (name, core_entity(name), *bundle.member_names):
        if n.lower() in taken:
            raise SpecError("name", f"{n!r} clashes with a net of the VHDL bundle wrapper", "another identifier")
    S, n = bundle.select_bits, bundle.n_members
    lats = bundle.latencies
    C = max(1, (max(lats) - 1).bit_length())
    first = bundle.members[0]
    out = first.reg(first.output).fmt
    otype = "signed" if out.signed else "unsigned"
    members = []
    for i, (ir, m, lab) in enumerate(zip(bundle.members, bundle.member_names, bundle.labels)):
        ctx = vhdl_context(ir, m)       # checks the member's names; its probes are the core's extra ports
        members.append({"index": i, "module": ctx["module"], "core": ctx["core"], "label": comment_text(lab),
                        "ir_digest": ir.digest(), "latency": ir.latency_cycles, "sel_lit": _unsigned(i, S),
                        "strobe": f"strobe_m{i}", "rst": f"rst_m{i}", "dac": f"dac_m{i}", "valid": f"valid_m{i}",
                        "probes": [{**p, "bundle_port": f"m{i}_{p['port']}"} for p in ctx["probes"]]})
    return {
        "module": name, "core": core_entity(name), "resetfx_version": VERSION,
        "provenance": provenance(f"{name}.vhd", "the member IRs"), "bundle_digest": bundle.digest(),
        "inactive": bundle.inactive, "reset_policy": bundle.inactive == "reset", "n": n, "select_port": SELECT_PORT,
        "select_bits": S, "select_msb": S - 1, "select_max": (1 << S) - 1,
        # a select value no member has names the last member (only when n < 2**S)
        "clamp": n < (1 << S), "last_lit": _unsigned(n - 1, S),
        "count_msb": C - 1, "count_zero": _unsigned(0, C), "count_one": _unsigned(1, C), "sel_zero": _unsigned(0, S),
        "lat_mux": _chain("sel_eff", S, [_unsigned(L - 1, C) for L in lats]),
        "dac_mux": _chain("sel_out", S, [f"dac_m{i}" for i in range(n)]),
        "valid_mux": _chain("sel_out", S, [f"valid_m{i}" for i in range(n)]),
        "input_msb": INPUT_PORT_BITS - 1, "fs_hz": f"{first.fs_hz:g}",
        "out": {"msb": out.word_bits - 1, "type": otype, "q": out.q(), "labview": out.labview()},
        "members": members,
    }


def render_vhdl_bundle(bundle: ControllerBundle) -> dict[str, str]:
    """Every VHDL file of the bundle: each member's file and the wrapper's.

    Parameters
    ----------
    bundle : ControllerBundle
        The bundle (members without run-time gains: a bundle refuses them).

    Returns
    -------
    dict of str to str
        ``{"<member>.vhd": ..., "<bundle>.vhd": ...}``, byte-reproducible from the member IRs.
    """
    files: dict[str, str] = {}
    for ir, m in zip(bundle.members, bundle.member_names):
        files.update(render_vhdl(ir, m))
    ctx = vhdl_bundle_context(bundle)
    files[f"{ctx['module']}.vhd"] = render("vhdl/bundle.vhd.j2", ctx)
    return files


def tb_bundle_context(bundle: ControllerBundle, columns, tb: str) -> dict:
    """The render context of the bundle's GHDL testbench (``templates/vhdl/tb_bundle.vhd.j2``).

    Parameters
    ----------
    bundle : ControllerBundle
        The bundle.
    columns : sequence
        The vector line's fields (objects with ``name``, ``width``, ``signed``, ``digit_offset``,
        ``digits``): ``select``, ``error_counts``, ``latency``, ``dac_code``, then every member's
        persisting registers as ``<member>.<register>``, in member and ``state_registers`` order.
    tb : str
        The testbench entity's name.

    Returns
    -------
    dict
        Plain data for the template.

    Raises
    ------
    SpecError
        Columns that are not the bundle's layout, or a bad testbench name.
    """
    ctx = vhdl_bundle_context(bundle)
    check_identifier(tb, "tb")
    cols = [{"name": c.name, "width": c.width, "signed": c.signed, "first": c.digit_offset + 1, "digits": c.digits}
            for c in columns]
    want = ["select", "error_counts", "latency", "dac_code"] + [
        f"{m}.{r.name}" for m, ir in zip(bundle.member_names, bundle.members) for r in ir.state_registers]
    if [c["name"] for c in cols] != want:
        raise SpecError("columns", f"{[c['name'] for c in cols]} are not the bundle's vector columns", ", ".join(want))
    probes = [p for m in ctx["members"] for p in m["probes"]]
    return {**ctx, "tb": tb, "line_digits": sum(c["digits"] for c in cols), "sel": cols[0], "stim": cols[1],
            "lat": cols[2], "dac": cols[3],
            "probes": [{**p, "column": c} for p, c in zip(probes, cols[4:])],
            "timeout": 4 * max(bundle.latencies) + 64}
