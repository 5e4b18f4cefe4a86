"""Placed-and-routed timing of a controller module: Yosys ``synth_ecp5`` and nextpnr-ecp5.

Owns :func:`place_and_route` and :class:`TimingReport`: the Verilog is synthesised for a Lattice
ECP5 (``synth_ecp5``, a JSON netlist), placed and routed by nextpnr-ecp5 for one named part with a
clock constraint on ``clk`` and a fixed placer seed, and the achieved Fmax of ``clk`` and the
resources are read from nextpnr's ``--report`` JSON.  Unlike the ``synth_xilinx`` cell count of
:mod:`resetfx.toolchain.yosys`, this is a timing analysis of the routed design: the multipliers'
own delay and the routing are included.

Choices, and why
----------------
* **The part**, :data:`DEFAULT_PART`: LFE5U-45F, package CABGA256, speed grade 6.  The paper's designs
  need 34 to about 60 18x18 multipliers (a 26-bit coefficient times a 36-bit state takes several);
  the LFE5U-25F has 28 MULT18X18D, the 45F has 72.  Speed grade 6 is the slowest ECP5 grade: a
  design that meets the clock there meets it on every grade.  CABGA256 is the smallest package the
  45F comes in with IO for the module's ports.
* **The IO**: ``--lpf-allow-unconstrained``, not ``--out-of-context``.  Inside the larger FPGA design
  the module's ports connect to registers, so what limits the clock is the register-to-register
  paths of ``clk``; nextpnr reports the paths to and from unplaced IO as a separate ``<async>``
  domain, which the Fmax of ``clk`` does not include.  The pins are placed wherever nextpnr likes.
  ``--out-of-context`` would also keep the clock off the global clock network (no global
  promotion, "experimental"), which makes the clock skew of the register paths unrealistic.
* **Reproducible**: ``--seed`` (default :data:`DEFAULT_SEED`) and one thread: the same Verilog and
  the same flow give the same placement and the same figure.  Results are cached in the HDL work
  folder by a hash of the flow and the sources (a run takes minutes); each run works in a
  temporary folder of its own, and only its logs and reports move into the cache folder.

Which tools run is :func:`resetfx.toolchain.tools.yosys_command` and
:func:`resetfx.toolchain.tools.nextpnr_ecp5_command`.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import time
from dataclasses import asdict, dataclass, field

from resetfx.codegen.verilog_lang import render_verilog
from resetfx.core.errors import SpecError, ToolError
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.model.hardware import FPGA_CLOCK_HZ
from resetfx.toolchain import report_cache
from resetfx.toolchain import run as toolrun
from resetfx.toolchain.hdl_work import module_of, work_folder, write_sources
from resetfx.toolchain.tools import nextpnr_ecp5_command, yosys_command

__all__ = ["EcpPart", "DEFAULT_PART", "DEFAULT_SEED", "IO_FLOW", "MAC_REMEDY", "TimingReport", "place_and_route",
           "timing_remedy"]

#: nextpnr-ecp5's device options, by device name.
_DEVICES = {"LFE5U-12F": "--12k", "LFE5U-25F": "--25k", "LFE5U-45F": "--45k", "LFE5U-85F": "--85k"}
#: Package names nextpnr-ecp5 takes, and their short form in Lattice's ordering code.
_PACKAGES = {"CABGA256": "BG256", "CABGA381": "BG381", "CABGA554": "BG554", "CABGA756": "BG756",
             "CSFBGA285": "MG285", "TQFP144": "TG144"}

#: The placer seed of every figure resetfx reports.
DEFAULT_SEED = 1

#: How the module's IO is treated (copied into every report).
IO_FLOW = ("--lpf-allow-unconstrained: pins unplaced by constraint; the Fmax is that of the register-to-register "
           "paths of clk (IO paths are nextpnr's separate <async> domain)")


@dataclass(frozen=True)
class EcpPart:
    """A Lattice ECP5 part: device, package and speed grade (``LFE5U-45F-6BG256``)."""

    device: str = "LFE5U-45F"
    package: str = "CABGA256"
    speed: int = 6

    def __post_init__(self):
        if self.device not in _DEVICES:
            raise SpecError("part.device", f"{self.device!r} is not an ECP5 device nextpnr knows", ", ".join(_DEVICES))
        if self.package not in _PACKAGES:
            raise SpecError("part.package", f"{self.package!r} is not an ECP5 package", ", ".join(_PACKAGES))
        if self.speed not in (6, 7, 8):
            raise SpecError("part.speed", f"speed grade {self.speed!r}", "6, 7 or 8")

    @property
    def name(self) -> str:
        """Lattice's ordering name, e.g. ``LFE5U-45F-6BG256``."""
        return f"{self.device}-{self.speed}{_PACKAGES[self.package]}"

    def arguments(self) -> tuple[str, ...]:
        """nextpnr-ecp5's device, package and speed options."""
        return (_DEVICES[self.device], "--package", self.package, "--speed", str(self.speed))


#: The part of every figure resetfx reports (see the module docstring for why).
DEFAULT_PART = EcpPart()


@dataclass(frozen=True)
class TimingReport:
    """The placed-and-routed result of one module.

    ``fmax_mhz`` is nextpnr's achieved maximum frequency of ``clk`` after routing (register to
    register, IO excluded: :data:`IO_FLOW`); ``cells`` are the cell counts of the ``synth_ecp5``
    netlist (LUT4, TRELLIS_FF, MULT18X18D, CCU2C, ...), ``utilisation`` nextpnr's ``used/available``
    per resource after packing.  The critical path is the slowest register-to-register path of
    ``clk``: its total, logic and routing delays and the cells it starts and ends at."""

    module: str
    part: str
    clock_mhz: float                # the constraint
    fmax_mhz: float
    seed: int
    cells: dict[str, int] = field(hash=False)
    utilisation: dict[str, list[int]] = field(hash=False)
    critical_path_ns: float
    critical_logic_ns: float
    critical_routing_ns: float
    critical_from: str
    critical_to: str
    io_flow: str
    seconds: float
    workdir: str
    cached: bool = False

    @property
    def meets(self) -> bool:
        """True when the achieved Fmax reaches the clock constraint."""
        return self.fmax_mhz >= self.clock_mhz

    def verdict(self) -> str:
        """``"meets 40 MHz (Fmax 44.1 MHz)"`` or ``"misses 40 MHz (Fmax 31.2 MHz)"``."""
        return f"{'meets' if self.meets else 'misses'} {self.clock_mhz:g} MHz (Fmax {self.fmax_mhz:.1f} MHz)"

    def resources(self) -> str:
        """The main resources on one line: LUT4, flip-flops, multipliers, carry cells."""
        c = self.cells
        return (f"{c.get('LUT4', 0)} LUT4, {c.get('TRELLIS_FF', 0)} TRELLIS_FF, {c.get('MULT18X18D', 0)} MULT18X18D, "
                f"{c.get('CCU2C', 0)} CCU2C")

    def describe(self) -> str:
        """One line: the verdict, the part, the resources and the critical path."""
        return (f"nextpnr-ecp5 {self.part} (seed {self.seed}): {self.module} {self.verdict()}; {self.resources()}; "
                f"critical path {self.critical_path_ns:.2f} ns ({self.critical_logic_ns:.2f} logic, "
                f"{self.critical_routing_ns:.2f} routing) {self.critical_from} -> {self.critical_to}; "
                f"{'cached' if self.cached else f'{self.seconds:.0f} s'}")

    def to_dict(self) -> dict:
        """The figures without what varies from run to run (time, work folder, cache hit)."""
        return {k: v for k, v in asdict(self).items() if k not in ("seconds", "workdir", "cached")}


#: The remedy for a datapath with one-cycle multiply-accumulates that misses the clock (the report's
#: and the manifest's words): the critical path of such a design is a product, its adders, the
#: rounding and the fit in one cycle, and ``mac_stages = 2`` cuts it after the product.
MAC_REMEDY = ("set [hardware] mac_stages = 2 to pipeline the multiply-accumulate (one more clock cycle per "
              "multiplying step, the same numbers bit for bit)")
#: What is left when a datapath with pipelined multiply-accumulates still misses the clock.
PIPELINED_REMEDY = ("the multiply-accumulate is pipelined already (mac_stages = 2): a faster speed grade or a "
                    "slower clock")


def timing_remedy(ir: ControllerIR, report: TimingReport) -> str | None:
    """What to change so that ``ir``'s datapath meets the clock ``report`` missed.

    Parameters
    ----------
    ir : ControllerIR
        The design that was placed and routed (its ``mac_stages`` meta says whether its
        multiply-accumulates are pipelined).
    report : TimingReport
        Its placed-and-routed result.

    Returns
    -------
    str or None
        None when the design meets the clock; :data:`MAC_REMEDY` for a design with one-cycle
        multiply-accumulates, :data:`PIPELINED_REMEDY` otherwise.
    """
    if report.meets:
        return None
    return MAC_REMEDY if dict(ir.meta).get("mac_stages", "1") == "1" else PIPELINED_REMEDY


def _clock_key(fmax: dict) -> str:
    """The report's name of the ``clk`` net (nextpnr calls it e.g. ``$glbnet$clk$TRELLIS_IO_IN``)."""
    keys = [k for k in fmax if re.search(r"(^|\$)clk(\$|$)", k)]
    if len(keys) != 1:
        raise ToolError(f"nextpnr report: expected one clock named clk, found {sorted(fmax)}")
    return keys[0]


def _critical_path(report: dict, clock: str) -> tuple[float, float, float, str, str]:
    """Total, logic and routing delay (ns) and end cells of the clock's register-to-register path."""
    edge = f"posedge {clock}"
    for cp in report.get("critical_paths", []):
        if cp.get("from") == edge and cp.get("to") == edge:
            steps = cp.get("path", [])
            total = math.fsum(float(s.get("delay", 0.0)) for s in steps)
            routing = math.fsum(float(s.get("delay", 0.0)) for s in steps if s.get("type") == "routing")
            first, last = (steps[0], steps[-1]) if steps else ({}, {})
            return (round(total, 3), round(total - routing, 3), round(routing, 3),
                    str(first.get("from", {}).get("cell", "")), str(last.get("to", {}).get("cell", "")))
    return 0.0, 0.0, 0.0, "", ""


def place_and_route(ir: ControllerIR, workdir=None, *, module: str | None = None,
                    sources: dict[str, str] | None = None, part: EcpPart = DEFAULT_PART,
                    clock_hz: float = FPGA_CLOCK_HZ, seed: int = DEFAULT_SEED) -> TimingReport:
    """Synthesise the rendered controller for ECP5 and place and route it with nextpnr-ecp5.

    Parameters
    ----------
    ir : ControllerIR
        The controller (its digest names the cache folder).
    workdir : str or Path, optional
        The HDL work folder (:func:`resetfx.toolchain.hdl_work.work_folder`).
    module : str, optional
        Module name of the render (default: the IR's name).
    sources : dict of str to str, optional
        Place and route these ``{"<module>.v": text}`` instead of the render.
    part : EcpPart
        The ECP5 part (default :data:`DEFAULT_PART`).
    clock_hz : float
        The constraint on ``clk`` (default: the FPGA's 40 MHz, :data:`resetfx.model.hardware.FPGA_CLOCK_HZ`).
    seed : int
        The placer seed.

    Returns
    -------
    TimingReport
        ``cached`` when an identical run's report was found.

    Raises
    ------
    SpecError
        The clock or the seed is out of range.
    ToolMissingError, ToolError
        No Yosys or nextpnr-ecp5, a tool failed, or its report cannot be read.
    """
    if not (isinstance(clock_hz, (int, float)) and 1e3 <= clock_hz <= 1e9):
        raise SpecError("clock_hz", f"{clock_hz!r} Hz", "1e3 .. 1e9 Hz")
    if not (isinstance(seed, int) and not isinstance(seed, bool) and 0 <= seed < 2 ** 31):
        raise SpecError("seed", f"{seed!r}", "an integer 0 .. 2^31 - 1")
    sources = dict(sources) if sources is not None else render_verilog(ir, module)
    top = module_of(sources)
    wd = work_folder(workdir)
    clock_mhz = clock_hz / 1e6
    script = "\n".join([
        f"read_verilog {top}.v",
        f"synth_ecp5 -top {top} -json netlist.json",
        "tee -q -o stat.json stat -json",
    ]) + "\n"
    pnr = [*part.arguments(), "--json", "netlist.json", "--top", top, "--freq", f"{clock_mhz:.6g}",
           "--seed", str(seed), "--threads", "1", "--lpf-allow-unconstrained", "--timing-allow-fail",
           "--report", "pnr.json", "-q", "-l", "nextpnr.log"]
    h = hashlib.sha256()
    for part_text in [script, "\0".join(pnr)] + [f"{k}\0{sources[k]}" for k in sorted(sources)]:
        h.update(part_text.encode() + b"\0")
    d = wd / f"pnr_{ir.digest()}_{h.hexdigest()[:12]}"
    report_file = d / "report.json"
    hit = report_cache.read(report_file, TimingReport, d)
    if hit is not None:
        return hit          # else none, or not exactly a report (damaged, another version): run again
    # the run happens in a folder of its own and only its results move into the cache folder: two
    # runs of the same design at once (minutes each) must not write into each other's files
    with toolrun.temp_dir(wd, ".build-pnr-") as tmp:
        write_sources(tmp, {**sources, "synth_ecp5.ys": script})
        t0 = time.perf_counter()
        toolrun.run_checked([*yosys_command(), "-q", "-l", "yosys.log", "-s", "synth_ecp5.ys"], tmp, "Yosys synth_ecp5")
        proc = toolrun.run_checked([*nextpnr_ecp5_command(), *pnr], tmp, "nextpnr-ecp5", timeout=3600.0)
        seconds = time.perf_counter() - t0
        d.mkdir(parents=True, exist_ok=True)
        for name in [*sources, "synth_ecp5.ys", "yosys.log", "stat.json", "nextpnr.log", "pnr.json"]:
            if (tmp / name).is_file():
                os.replace(tmp / name, d / name)
    return _read_run(d, top, part, clock_mhz, seed, seconds, proc.stderr, report_file)


def _read_run(d, top: str, part: EcpPart, clock_mhz: float, seed: int, seconds: float, stderr: str,
              report_file) -> TimingReport:
    """The report of a finished run in cache folder ``d``, written to its cache entry."""
    try:
        text = (d / "stat.json").read_text()
        stat = json.loads(text[text.index("{"):])
        mods = stat.get("modules", {})
        key = next((k for k in mods if k.lstrip("\\") == top), None)
        cells = (mods[key] if key else stat["design"]).get("num_cells_by_type", {})
        report = json.loads((d / "pnr.json").read_text())
        clock = _clock_key(report["fmax"])
        fmax = float(report["fmax"][clock]["achieved"])
        util = {str(k): [int(v["used"]), int(v["available"])] for k, v in sorted(report["utilization"].items())
                if int(v["used"])}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ToolError(f"cannot read the nextpnr report in {d}: {exc}\n{stderr[-2000:]}") from exc
    if not (math.isfinite(fmax) and fmax > 0):
        raise ToolError(f"nextpnr report in {d}: Fmax {fmax!r} of {clock} is not a frequency")
    total, logic, routing, src, dst = _critical_path(report, clock)
    rep = TimingReport(
        module=top, part=part.name, clock_mhz=clock_mhz, fmax_mhz=round(fmax, 2), seed=seed,
        cells=dict(sorted((k.lstrip("\\"), int(v)) for k, v in cells.items())), utilisation=util,
        critical_path_ns=total, critical_logic_ns=logic, critical_routing_ns=routing, critical_from=src,
        critical_to=dst, io_flow=IO_FLOW, seconds=round(seconds, 2), workdir=str(d))
    report_cache.write(report_file, {k: v for k, v in asdict(rep).items() if k != "cached"})
    return rep
