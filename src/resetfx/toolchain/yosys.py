"""Running Yosys: the synthesis estimate of a controller module (``synth_xilinx``).

Owns :func:`synthesise` (the Yosys script, reading its statistics and its longest-path result)
and :class:`SynthReport`.  Results are cached in the HDL work folder by a hash of the script and
the sources (``report.json`` there is a cache entry, tool scratch space, read back by
:mod:`resetfx.toolchain.report_cache`; the figures a user reads
are written by the caller, e.g. ``synth.json`` of a generated-code folder).  Which Yosys runs is
:func:`resetfx.toolchain.tools.yosys_command`.
"""
from __future__ import annotations

import hashlib
import json
import re
import time
from dataclasses import asdict, dataclass, field

from resetfx.codegen.verilog_lang import render_verilog
from resetfx.core.errors import SpecError, ToolError
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.toolchain import report_cache
from resetfx.toolchain import run as toolrun
from resetfx.toolchain.hdl_work import module_of, work_folder, write_sources
from resetfx.toolchain.tools import yosys_command

__all__ = ["SynthReport", "LTP_METHOD", "synthesise", "synthesise_sources"]

#: How ``longest_path_cells`` is measured (copied into every report).
LTP_METHOD = ("yosys 'ltp -noff' on the mapped netlist, paths cut at FD* flip-flops and DSP48E1 cells: "
              "the longest LUT/CARRY4 chain between registers and DSP ports, in cells (DSP48E1 delay not included)")


@dataclass(frozen=True)
class SynthReport:
    """Yosys ``synth_xilinx`` result.

    ``longest_path_cells`` is from ``ltp -noff`` on the mapped netlist with paths cut at the FD*
    flip-flops and at DSP48E1 cells (which can contain packed registers, so a cell-level search
    through them finds false loops): the longest chain of LUT/CARRY4 cells between registers and
    DSP ports.  It is a logic-depth proxy, not a timing analysis: Yosys' ``sta`` has no timing arcs
    for CARRY4/FDRE and would under-report, and the DSP48E1 delay itself is not counted."""

    module: str
    family: str
    lut: int
    ff: int
    dsp: int
    carry: int
    bram: int
    cells_by_type: dict[str, int] = field(hash=False)
    longest_path_cells: int
    longest_path_method: str
    path_loops: int             # 'Detected loop' warnings of ltp (0 = the path length is meaningful)
    seconds: float
    workdir: str
    cached: bool = False

    def describe(self) -> str:
        """One line: the resource counts, the longest path and where the figures came from."""
        return (f"Yosys synth_xilinx -family {self.family}: {self.module}: {self.lut} LUT, {self.ff} FF, "
                f"{self.dsp} DSP48E1, {self.carry} CARRY4, {self.bram} BRAM; longest combinational path "
                f"{self.longest_path_cells} cells ({self.longest_path_method}"
                f"{f'; {self.path_loops} loop warnings' if self.path_loops else ''}); "
                f"{'cached' if self.cached else f'{self.seconds:.1f} s'}")


def _count(cells: dict[str, int], pattern: str) -> int:
    return int(sum(v for k, v in cells.items() if re.fullmatch(pattern, k)))


def synthesise(ir: ControllerIR, workdir=None, *, module: str | None = None, sources: dict[str, str] | None = None,
               family: str = "xc7") -> SynthReport:
    """Synthesise the rendered controller with Yosys ``synth_xilinx -family <family>``.

    Parameters
    ----------
    ir : ControllerIR
        The controller (its digest names the cache folder).
    workdir : str or Path, optional
        The HDL work folder (:func:`resetfx.toolchain.hdl_work.work_folder`).
    module : str, optional
        Module name of the render (default: the IR's name).
    sources : dict of str to str, optional
        Synthesise these ``{"<module>.v": text}`` instead of the render.
    family : str
        The ``synth_xilinx`` family.

    Returns
    -------
    SynthReport
        ``cached`` when an identical run's report was found.

    Raises
    ------
    SpecError
        ``family`` is not a family name.
    ToolMissingError, ToolError
        No Yosys, Yosys failed, or its statistics cannot be read.
    """
    sources = dict(sources) if sources is not None else render_verilog(ir, module)
    return synthesise_sources(sources, module_of(sources), ir.digest(), workdir, family=family)


def synthesise_sources(sources: dict[str, str], top: str, label: str, workdir=None, *,
                       family: str = "xc7") -> SynthReport:
    """Synthesise the Verilog ``sources`` (every ``.v`` file, e.g. a bundle and its members) with
    ``top`` as the top module; :func:`synthesise` is this for one controller module.

    Parameters
    ----------
    sources : dict of str to str
        ``{"<module>.v": text, ...}``.
    top : str
        The top module (one of the sources' modules).
    label : str
        Start of the cache folder's name (an IR or bundle digest).
    workdir : str or Path, optional
        The HDL work folder.
    family : str
        The ``synth_xilinx`` family.

    Returns
    -------
    SynthReport
        The figures of ``top`` (flattened: its submodules included).

    Raises
    ------
    SpecError
        ``family``, ``top`` or ``label`` is malformed, or ``top`` has no source file.
    ToolMissingError, ToolError
        No Yosys, Yosys failed, or its statistics cannot be read.
    """
    if not re.fullmatch(r"[a-z0-9]+", family or ""):
        raise SpecError("family", f"{family!r} is not a Yosys synth_xilinx family", "xc7, xcup, xcu, ...")
    if not re.fullmatch(r"[A-Za-z0-9_]+", label or ""):
        raise SpecError("label", f"{label!r} is not a cache label", "letters, digits and _")
    vfiles = sorted(k for k in sources if k.endswith(".v"))
    if f"{top}.v" not in vfiles:
        raise SpecError("top", f"no source file {top}.v among {vfiles}", "a module of the sources")
    for k in vfiles:
        module_of({k: sources[k]})      # every file name is a Verilog identifier + .v
    wd = work_folder(workdir)
    script = "\n".join([
        f"read_verilog {' '.join(vfiles)}",
        # several modules (a bundle and its members) are flattened into the top, as FPGA tools do by
        # default, so that the statistics of the top are those of the whole design
        f"synth_xilinx{' -flatten' if len(vfiles) > 1 else ''} -family {family} -top {top}",
        "tee -q -o stat.json stat -json",
        # DSP48E1 cells may hold packed pipeline/state registers (AREG/BREG/MREG/PREG), which a
        # cell-level path search would treat as combinational (false loops): cut paths at them
        # like at the FD* flip-flops.
        "tee -q -o ltp.txt ltp -noff t:FD* t:DSP48E1 %u %n",
    ]) + "\n"
    h = hashlib.sha256()
    for part in [script] + [f"{k}\0{sources[k]}" for k in sorted(sources)]:
        h.update(part.encode() + b"\0")
    d = wd / f"synth_{label}_{h.hexdigest()[:12]}"
    report_file = d / "report.json"
    hit = report_cache.read(report_file, SynthReport, d)
    if hit is not None:
        return hit          # else none, or not exactly a report (damaged, another version): synthesise
    d.mkdir(parents=True, exist_ok=True)
    write_sources(d, {**sources, "synth.ys": script})
    t0 = time.perf_counter()
    proc = toolrun.run_checked([*yosys_command(), "-q", "-l", "yosys.log", "-s", "synth.ys"], d, "Yosys synth_xilinx")
    seconds = time.perf_counter() - t0
    try:
        text = (d / "stat.json").read_text()
        stat = json.loads(text[text.index("{"):])
        mods = stat.get("modules", {})
        key = next((k for k in mods if k.lstrip("\\") == top), None)
        cells = (mods[key] if key else stat["design"]).get("num_cells_by_type", {})
    except (OSError, ValueError, KeyError, StopIteration) as exc:
        raise ToolError(f"cannot read the Yosys statistics in {d / 'stat.json'}: {exc}\n{proc.stderr[-2000:]}") from exc
    cells = {k.lstrip("\\"): int(v) for k, v in cells.items()}
    ltp_text = (d / "ltp.txt").read_text()
    m = re.search(r"Longest topological path in \S+ \(length=(\d+)\)", ltp_text)
    if not m:
        raise ToolError(f"cannot find the ltp result in {d / 'ltp.txt'}")
    report = SynthReport(
        module=top, family=family,
        lut=_count(cells, r"LUT[1-6](_2)?"), ff=_count(cells, r"FD[A-Z]*"), dsp=_count(cells, r"DSP48.*"),
        carry=_count(cells, r"CARRY.*"), bram=_count(cells, r"RAMB.*"),
        cells_by_type=dict(sorted(cells.items())), longest_path_cells=int(m.group(1)),
        longest_path_method=LTP_METHOD, path_loops=ltp_text.count("Detected loop"), seconds=round(seconds, 2),
        workdir=str(d))
    report_cache.write(report_file, {k: v for k, v in asdict(report).items() if k != "cached"})
    return report
