"""The timing of a design's Verilog, as a person reads it: placed-and-routed Fmax and the synthesis estimate.

Owns the words and the table of the build report's timing paragraph: whether the datapath meets the
loop clock on a Lattice ECP5 after place and route (:mod:`resetfx.toolchain.nextpnr`), its resources,
its critical path, and beside it the ``synth_xilinx`` cell-count estimate
(:mod:`resetfx.toolchain.yosys`), which counts LUT and CARRY4 cells and ignores the DSP delay.
"""
from __future__ import annotations

from resetfx.fixedpoint.ir import ControllerIR
from resetfx.reports.document import Table
from resetfx.toolchain.nextpnr import timing_remedy

__all__ = ["timing_blocks"]


def timing_blocks(ir: ControllerIR, timing, synth=None) -> list:
    """The report's paragraph and table of the timing of ``ir``'s Verilog.

    Parameters
    ----------
    ir : ControllerIR
        The design (its latency and multiply-accumulate stages are named).
    timing : resetfx.toolchain.nextpnr.TimingReport
        The placed-and-routed result.
    synth : resetfx.toolchain.yosys.SynthReport, optional
        The ``synth_xilinx`` estimate, shown beside it.

    Returns
    -------
    list
        A sentence (the verdict in words) and a :class:`~resetfx.reports.document.Table`.
    """
    stages = dict(ir.meta).get("mac_stages", "1")
    remedy = timing_remedy(ir, timing)
    c = timing.cells
    words = (f"Timing after place and route (Yosys synth_ecp5 + nextpnr-ecp5, {timing.part}, placer seed "
             f"{timing.seed}, {timing.clock_mhz:g} MHz constraint on clk): the datapath **{timing.verdict()}**, "
             f"with {ir.latency_cycles} clock cycles per sample and {stages} cycle(s) per multiply-accumulate"
             f"{f' ({remedy})' if remedy else ''}. "
             f"Critical path {timing.critical_path_ns:.2f} ns ({timing.critical_logic_ns:.2f} ns logic, "
             f"{timing.critical_routing_ns:.2f} ns routing). IO: {timing.io_flow}.")
    rows = [["nextpnr-ecp5 " + timing.part, f"{timing.fmax_mhz:.1f}", str(c.get("LUT4", 0)),
             str(c.get("TRELLIS_FF", 0)), f"{c.get('MULT18X18D', 0)} MULT18X18D", f"{c.get('CCU2C', 0)} CCU2C"]]
    if synth is not None:
        rows.append([f"Yosys synth_xilinx -family {synth.family} (estimate)",
                     f"longest path {synth.longest_path_cells} cells", str(synth.lut), str(synth.ff),
                     f"{synth.dsp} DSP48E1", f"{synth.carry} CARRY4"])
    return [words, Table(["flow", "Fmax (MHz)", "LUT", "FF", "multipliers", "carry"], rows,
                         "timing and resources of the generated Verilog", "lrrrrr")]
