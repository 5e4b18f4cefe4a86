"""``resetfx build``: spec -> verified firmware and a self-contained report, in one command.

Owns the order of the main job and the report's sections: analysis (DF/HOSIDF), fixed-point
formats (range analysis + error budget), generated C and Verilog, bit-exact verification, float vs
fixed comparison, closed-loop experiments (:mod:`resetfx.app.build_experiments`), and (on request)
the paper's tables.  The report is one :class:`~resetfx.reports.document.Document`, written as
Markdown (images beside it) and as a single HTML file with the images embedded, and a manifest
lists every file.  The exit status says whether verification passed.
"""
from __future__ import annotations

import concurrent.futures
import time
from dataclasses import dataclass
from pathlib import Path

from resetfx.core.progress import Progress
from resetfx.core.version import VERSION as __version__
from resetfx.flow.spec import Spec
from resetfx.reports.data_files import write_json
from resetfx.reports.document import Document, Image, Section, Table, to_html, to_markdown
from resetfx.reports.outputs import OutputDir

__all__ = ["SECTION_TITLES", "BUILD_DIR", "BuildResult", "build", "closed_loop_trace", "manifest_files"]

SECTION_TITLES = ("Design and DF/HOSIDF analysis", "Fixed-point formats", "Generated code", "Bit-exact verification",
                  "Float vs fixed point", "Closed-loop experiments", "Paper reproduction")

#: The verification work folder (the compiled C harnesses and their I/O) inside ``verify/``; the
#: Verilator and GHDL builds are kept in the shared HDL cache (``$RESETFX_HDL_CACHE``), for every
#: output folder.
BUILD_DIR = "build"


@dataclass(frozen=True)
class BuildResult:
    """Whether verification passed, where the build went, the console summary and the report's sections."""

    ok: bool
    out: Path
    summary: str
    sections: tuple[Section, ...]


#: The build's manifest, at the top of the folder.
MANIFEST = "manifest.json"


def manifest_files(root: Path) -> list[str]:
    """The report's files below ``root``, relative and sorted: everything but resetfx's own
    bookkeeping (markers, temporary files of an atomic write), the verification work folder
    ``verify/build`` and the manifest itself (:data:`MANIFEST`).  Paths are tested relative to ``root``, so an output folder that is itself
    called ``build`` (or lies below one) still lists its files."""
    from resetfx.reports.outputs import MARKER
    from resetfx.toolchain.run import TMP_MARKER
    files = []
    for p in root.rglob("*"):
        rel = p.relative_to(root)
        if rel.parts[:2] == ("verify", BUILD_DIR) or not p.is_file() or p.is_symlink():
            continue
        name = rel.parts[-1]
        if name in (MARKER, TMP_MARKER) or (name.startswith(".") and name.endswith(".tmp")):
            continue
        if rel.as_posix() == MANIFEST:
            continue               # the list is written into it: a rerun would list it, a first run not
        files.append(rel.as_posix())
    return sorted(files)


def closed_loop_trace(spec, design, n: int = 40_000):
    """Error counts the controller sees in a closed-loop run (many resets): vectors for verify.

    Parameters
    ----------
    spec : Spec
        The spec (its loop hardware).
    design : resetfx.flow.pipeline.Design
        The built design.
    n : int
        Samples.

    Returns
    -------
    numpy.ndarray
        int64 error counts.
    """
    # imported directly, never behind an ImportError fallback: losing the closed-loop vectors
    # silently would weaken every verification without a word
    from resetfx.flow.loop_setup import closed_loop_error_trace
    return closed_loop_error_trace(spec, design.ir, n)


def _in(folder: str, images) -> list[Image]:
    """Images of a stage's folder, with paths relative to the report."""
    return [Image(f"{folder}/{i.path}", i.caption) for i in images]


def _tool_versions() -> dict:
    from resetfx.app.about import versions
    return versions()


def _reuse_blocks(vrep) -> list[str]:
    """The sentence naming the rows that were reused rather than run (none: nothing)."""
    reused = [r for r in vrep.results if r.reused]
    if not reused:
        return []
    return ["Not run again in this build (a row with the same key passed before, and the key covers the "
            "sources the tool compiles, the testbench, every input vector, the emulator's expected outputs "
            "computed in this build, and the tool's path, version and flags; `resetfx build --reverify` runs "
            "them): " + "; ".join(f"{r.target}: {r.reuse_note}" for r in reused) + "."]


def _formats_section(spec: Spec, design) -> Section:
    ir = design.ir
    how = (f"chosen as the cheapest uniform word length meeting the error budget of "
           f"{spec.fixed_point.error_budget_counts:g} DAC counts" if spec.fixed_point.auto else "from the spec")
    blocks = [f"Policy {design.policy.label()} ({how}); discretisation {ir.method} at {ir.fs_hz:g} Hz; "
              f"datapath latency {ir.latency_cycles} clock cycles "
              f"({ir.latency_cycles / spec.loop.clock_hz * 1e9:.0f} ns at {spec.loop.clock_hz / 1e6:g} MHz).",
              Table(["register", "role", "Q format", "LabVIEW", "proven bound", "can saturate"],
                    [[r.name, r.role, r.fmt.q(), r.fmt.labview(), f"{r.bound:.9g}" if r.bound else "",
                      "yes" if r.can_saturate else ""] for r in ir.registers], "every register of the datapath")]
    if design.sweep:
        blocks.append(Table(["word bits", "max dev (counts)", "RMS dev (counts)", "differing resets"],
                            [[str(r.word_bits), f"{r.max_dev_counts:.3g}", f"{r.rms_dev_counts:.3g}",
                              str(r.reset_instants_differing)] for r in design.sweep],
                            "word-length search against the budget"))
    return Section(SECTION_TITLES[1], blocks)


#: The copy of the spec in the build folder (what the build was made from, byte for byte).
SPEC_COPY = "spec.toml"


def _copy_spec(spec: Spec, out: OutputDir) -> str:
    """Copy the spec file into the build folder as :data:`SPEC_COPY` and return its SHA-256; the
    embedded default is the empty spec (every field at its default), written as such."""
    import hashlib
    src = Path(spec.source) if spec.source and not spec.source.startswith("<") else None
    if src is not None and src.is_file():
        data = src.read_bytes()
    else:
        data = (f"# {spec.source}: the empty spec, every field at its default (docs/spec.md)\n").encode()
    out.write_bytes(SPEC_COPY, data)
    return hashlib.sha256(data).hexdigest()


def _reused_summary(vrep) -> str:
    n = sum(bool(r.reused) for r in vrep.results)
    return f"; {n} of {len(vrep.results)} rows reused: identical sources, vectors and tool" if n else ""


def summary_table(spec: Spec, design, vrep, figures: dict, compare_verdict: str, spec_sha: str,
                  tools: dict) -> Table:
    """The build at a glance, the first thing the report shows: the design, what was proven (the
    bit-exact targets with their sample counts, the registers whose proven bound held under attack,
    the latency), the figures of merit, and what the build is traceable to.

    Returns
    -------
    Table
        Two columns, item and value.
    """
    ir = design.ir
    rows = [["design", f"{spec.name}: {spec.controller.sequence_name}"],
            ["verification", "PASSED" if vrep.ok else "FAILED"]]
    for r in vrep.results:
        rows.append([f"bit-exact: {r.target}", f"{'yes' if r.ok else 'NO'}, {r.n_samples:,} samples "
                     f"({r.n_unsaturated:,} with the DAC inside its range) in {len(r.families)} families"
                     + (f"; {r.reuse_note}" if r.reused else "")])
    held = sum(c.holds for c in vrep.range_checks)
    rows.append(["overflow-free registers", f"{held} of {len(vrep.range_checks)} reach at most their proven bound "
                 "under attack"])
    lat = {r.latency_measured for r in vrep.results if r.latency_measured is not None}
    rows.append(["latency", f"{ir.latency_cycles} clock cycles (IR)" +
                 (f", measured {', '.join(map(str, sorted(lat)))}" if lat else "")])
    if figures.get("crossover_hz") is not None:
        rows.append(["DF crossover, phase margin", f"{figures['crossover_hz']:.2f} Hz, "
                     f"{figures.get('phase_margin_deg', float('nan')):.1f} deg"])
    l3 = figures.get("l3_at_wc") or {}
    if l3:
        rows.append([f"|L_3| at wc = {figures.get('wc_hz', 0):g} Hz", ", ".join(f"No.{k[3:]} {v:.3g}" for k, v in l3.items())])
    rows.append(["float vs fixed", compare_verdict])
    rows.append(["traceability", f"resetfx {__version__}, IR digest {ir.digest()}, spec {SPEC_COPY} "
                 f"sha256 {spec_sha[:16]}; tools: " + "; ".join(f"{k} {v}" for k, v in tools.items() if k != "resetfx")])
    return Table(["at a glance", ""], rows, "summary", align="ll")


def build(spec: Spec, out: OutputDir, quiet: bool = False, verify_verilog: bool | None = None,
          n_c: int | None = None, n_verilog: int | None = None, design=None, icarus: bool = True,
          timing: bool = False, verify_vhdl: bool = False, n_vhdl: int | None = None,
          reverify: bool = False) -> BuildResult:
    """The main job: analyse, choose formats, generate, verify, compare, experiments, report.

    Parameters
    ----------
    spec : Spec
        The design spec.
    out : OutputDir
        The build folder.
    quiet : bool
        No progress output.
    verify_verilog : bool, optional
        Verify the Verilog too (default: the spec's ``experiments.verilog``).
    n_c, n_verilog : int, optional
        Verification samples (default: the spec's).
    design : resetfx.flow.pipeline.Design, optional
        The built design (built from ``spec`` when not given).
    icarus : bool
        Also run the portable testbench under Icarus Verilog (the "Verilog (Icarus)" row).
    timing : bool
        Place and route the Verilog on an ECP5 (and synthesise it with synth_xilinx): the report says
        whether it meets the loop clock; ``code/synth.json`` and the code manifest carry the figures.
    verify_vhdl : bool
        Verify the VHDL under GHDL too (the CLI turns it on when GHDL is found).
    n_vhdl : int, optional
        Random samples of the VHDL row (default: the plan's).
    reverify : bool
        Run every verification row's tool even when a row with identical sources, vectors and tool
        passed before (by default such a row is reused and says so: :mod:`resetfx.verification.reuse`).

    Returns
    -------
    BuildResult
    """
    from resetfx.flow.pipeline import design_from_spec
    from resetfx.reports.figure_worker import figure_worker

    t0 = time.monotonic()
    design = design if design is not None else design_from_spec(spec)
    # the second process, forked before anything here starts a thread: the analysis and the
    # float-vs-fixed comparison run there while this one generates and verifies (app/build_side)
    with figure_worker() as worker:
        return _build(spec, out, quiet, verify_verilog, n_c, n_verilog, design, icarus, timing, verify_vhdl,
                      n_vhdl, reverify, worker, t0)


def _build(spec, out, quiet, verify_verilog, n_c, n_verilog, design, icarus, timing, verify_vhdl, n_vhdl,
           reverify, worker, t0) -> BuildResult:
    """:func:`build`'s stages, with ``worker`` the child process of :mod:`resetfx.app.build_side`."""
    from resetfx.app import build_side
    from resetfx.app.build_experiments import reproduce_blocks
    from resetfx.experiments.paper import setup_from_spec
    from resetfx.flow.generate import generated_files
    from resetfx.reports.verify_report import family_table, range_table, write_verification
    from resetfx.toolchain.hdl_work import default_workdir
    from resetfx.verification.plan import verify_design

    ex = spec.experiments
    verilog = ex.verilog if verify_verilog is None else verify_verilog
    # one phase per stage below, named when it starts ("build 4/7 verifying (C, Verilator)...")
    prog = Progress("build", 6 + int(ex.reproduce) + int(ex.step_response or ex.float_vs_fixed), quiet)
    sections: list[Section] = []

    # 1. analysis, 5. float vs fixed and 6. the closed loop: handed to the child processes (longest
    # first) while 2-4 run here; without children each runs here when its turn comes
    experiments = bool(ex.step_response or ex.float_vs_fixed)
    side = {"analysis": build_side.start(worker, build_side.analysis_stage, spec)}
    if experiments:
        side["experiments"] = build_side.start(worker, build_side.experiments_stage, spec, design, "experiments")
    side["compare"] = build_side.start(worker, build_side.compare_stage, spec, design)
    beside = worker is not None and worker.active
    # the tools' version lines of the report (a --version run per native tool; the PyPI wheels'
    # from their metadata, app/about): asked in a thread now, read when the report is written
    versions = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="resetfx-versions")
    tools_future = versions.submit(_tool_versions)
    versions.shutdown(wait=False)
    prog.phase("analysing (DF/HOSIDF)" + (", comparing with float and running the closed loop in child processes"
                                          if beside else ""))
    an = build_side.finish(side["analysis"], out.sub("analysis")) if not beside else None

    # 2. formats
    prog.phase("choosing the formats")
    ir = design.ir
    sections.append(_formats_section(spec, design))

    # 3. code
    prog.phase("generating the code" + (" (and placing and routing it)" if timing else ""))
    files = out.sub("code").write_files(generated_files(ir, spec.name, verilog=True, synth=timing, timing=timing,
                                                        clock_hz=spec.loop.clock_hz))
    code_blocks = [
        f"IR digest {ir.digest()}. Files: " + ", ".join(f"code/{f}" for f in sorted(files)) + ".",
        "C: C99, integer only, state struct with init/reset/step. Verilog: Verilog-2001, "
        f"one IR step per clock cycle, DAC code valid {ir.latency_cycles} cycles after the strobe. "
        "VHDL: the same ports, schedule and latency (ieee.numeric_std, a VHDL-93-compatible subset)."]
    verdict = None
    if timing:
        # both runs were made (and cached) by generated_files: these calls read the cache
        from resetfx.reports.timing_report import timing_blocks
        from resetfx.toolchain.nextpnr import place_and_route
        from resetfx.toolchain.yosys import synthesise
        trep = place_and_route(ir, module=spec.name, clock_hz=spec.loop.clock_hz)
        verdict = trep.verdict()
        code_blocks += timing_blocks(ir, trep, synthesise(ir, module=spec.name))
    sections.append(Section(SECTION_TITLES[2], code_blocks))

    # 4. verification
    targets = ["C"] + (["Verilator"] if verilog else []) + (["Icarus"] if icarus and verilog else []) + (["GHDL"] if verify_vhdl else [])
    prog.phase(f"verifying ({', '.join(targets)})")
    vdir = out.sub("verify")      # before the tools write verify/build: the folder is resetfx's
    vrep = verify_design(ir, n_c or ex.verify_samples_c, n_verilog or ex.verify_samples_verilog, verilog,
                         closed_loop=closed_loop_trace(spec, design), workdir=vdir.path / BUILD_DIR, icarus=icarus and verilog,
                         vhdl=verify_vhdl, n_vhdl=n_vhdl, progress=prog, reuse=not reverify,
                         hdl_workdir=default_workdir())
    table = write_verification(vdir, None, vrep)
    sections.append(Section(SECTION_TITLES[3], [
        f"Verification {'PASSED' if vrep.ok else 'FAILED'}: every output sample and every persisting register "
        "compared bit for bit.", *(r.detail for r in vrep.results if r.detail), *_reuse_blocks(vrep), table,
        "Each vector family runs from the power-up state in its own simulation. \"DAC at a limit\" counts "
        "samples whose code is the DAC's minimum or maximum (there the compared bits are mostly the output "
        "clamp); the firmware's linear region is the rest, and the sized families (sines, ramps and steps, "
        "the trigger landed on exact zero) keep more than half of the samples there.",
        family_table(vrep),
        "Range proof under attack: every register against its proven bound (the `|value| <=` of the generated "
        "headers) on the worst-case input of its linear path, bang-bang and reset-maximising inputs "
        f"({'no register exceeded its bound' if all(c.holds for c in vrep.range_checks) else 'A BOUND WAS EXCEEDED'}).",
        range_table(vrep)]))

    # 5. float vs fixed (and 1., when a child ran it)
    prog.phase("comparing with float" if not beside else "collecting the analysis and the comparison")
    if an is None:
        an = build_side.finish(side["analysis"], out.sub("analysis"))
    cmp = build_side.finish(side["compare"], out.sub("compare"))
    sections.insert(0, Section(SECTION_TITLES[0], [
        f"Spec: {spec.source}. Controller {spec.controller.sequence_name}; plant "
        f"{spec.plant.describe()} with input in {spec.plant.input_unit} "
        f"and output in {spec.plant.output_unit} (units gain to counts -> DAC codes: {spec.units_gain:.6g}).",
        *an.lines, *_in("analysis", an.images)]))
    sections.append(Section(SECTION_TITLES[4], [cmp.verdict, cmp.deviation, *_in("compare", cmp.images)]))

    # 6. closed loop (each sequence's firmware search is kept on disk: the child's and 7.'s setups
    # read the same designs)
    if experiments:
        prog.phase("closed-loop experiments")
        blocks = build_side.finish(side["experiments"], out.sub("experiments"))
    else:
        blocks = ["not requested (experiments.step_response / float_vs_fixed = false)"]
    sections.append(Section(SECTION_TITLES[5], blocks))

    # 7. reproduce
    if ex.reproduce:
        prog.phase("the paper's tables")
        blocks = reproduce_blocks(spec, out.sub("reproduce"), "reproduce", setup=setup_from_spec(spec, design))
    else:
        blocks = ["not requested (set experiments.reproduce = true, or run `resetfx reproduce -o DIR`)"]
    sections.append(Section(SECTION_TITLES[6], blocks))

    # report: the summary first, then the sections
    prog.phase("writing the report")
    spec_sha = _copy_spec(spec, out)
    tools = tools_future.result()
    subtitle = (f"resetfx {__version__}; design {spec.name} ({spec.controller.sequence_name}); verification "
                f"{'PASSED' if vrep.ok else 'FAILED'}; built in {time.monotonic() - t0:.0f} s")
    intro = (subtitle, summary_table(spec, design, vrep, an.figures, cmp.verdict, spec_sha, tools))
    doc = Document(f"resetfx build report: {spec.name}", intro, tuple(sections), numbered=True)
    out.write_text("report.md", to_markdown(doc))
    out.write_text("report.html", to_html(doc, out.path))
    write_json(out, MANIFEST, {"resetfx": __version__, "design": spec.name, "ir_digest": ir.digest(),
                                      "spec_sha256": spec_sha, "spec_file": SPEC_COPY, "tools": tools,
                                      "verified": vrep.ok, "latency_cycles": ir.latency_cycles,
                                      "policy": design.policy.label(), "timing": verdict,
                                      "files": manifest_files(out.path)},
               sort_keys=True, newline=True, default=None)
    prog.done()
    summary_rows = [("design", f"{spec.name} ({spec.controller.sequence_name})"), ("policy", design.policy.label()),
                    ("latency", f"{ir.latency_cycles} cycles"), ("IR digest", ir.digest()),
                    *([("timing", verdict)] if verdict else []),
                    ("verification", ("PASSED (bit-exact)" if vrep.ok else "FAILED") + _reused_summary(vrep)),
                    ("report", str(out.path / "report.html")), ("code", str(out.path / "code"))]
    w = max(len(k) for k, _ in summary_rows)
    summary = "\n".join(f"{k:<{w}}  {v}" for k, v in summary_rows)
    return BuildResult(vrep.ok, out.path, summary, tuple(sections))
