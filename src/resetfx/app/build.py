"""``resetfx build``: spec -> verified firmware and a self-contained report, in one command.

Owns the order of the main job and the report's sections: analysis (DF/HOSIDF), fixed-point
formats (range analysis + error budget), generated C and Verilog, bit-exact verification, float vs
fixed comparison, closed-loop experiments, and (on request) the paper's tables.  The report comes
as Markdown (images beside it) and as a single HTML file with the images embedded.  The exit status
says whether verification passed.
"""
from __future__ import annotations

import base64
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from resetfx.core.version import VERSION as __version__
from resetfx.core.templates import render
from resetfx.reports.outputs import OutputDir
from resetfx.core.progress import Progress
from resetfx.flow.spec import Spec

SECTION_TITLES = ("Design and DF/HOSIDF analysis", "Fixed-point formats", "Generated code", "Bit-exact verification",
                  "Float vs fixed point", "Closed-loop experiments", "Paper reproduction")


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclass
class Image:
    path: str          # relative to the report
    caption: str
    data: str = ""     # base64, filled for the HTML


@dataclass
class Section:
    title: str
    paragraphs: list[str] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    images: list[Image] = field(default_factory=list)


@dataclass
class BuildResult:
    ok: bool
    out: Path
    summary: str
    sections: list[Section]


def _md_table(md: str) -> Table:
    lines = [l.strip() for l in md.strip().splitlines() if l.strip()]
    cells = [[c.strip() for c in l.strip("|").split("|")] for l in lines]
    return Table(cells[0], [r for r in cells[2:]])


#: The verification work folder (compiled harnesses, Verilator cache) inside ``verify/``.
BUILD_DIR = "build"


def manifest_files(root: Path) -> list[str]:
    """The report's files below ``root``, relative and sorted: everything but resetfx's own
    bookkeeping (markers, temporary files of an atomic write) and the verification work folder
    ``verify/build``.  Paths are tested relative to ``root``, so an output folder that is itself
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
        files.append(rel.as_posix())
    return sorted(files)


def build(spec: Spec, out: OutputDir, quiet: bool = False, verify_verilog: bool | None = None,
          n_c: int | None = None, n_verilog: int | None = None, design=None) -> BuildResult:
    from resetfx.flow.generate import generated_files
    from resetfx.flow.pipeline import design_from_spec
    from resetfx.reports.analysis_report import analyse
    from resetfx.reports.compare_report import run_compare
    from resetfx.verification.plan import verify_design

    t0 = time.monotonic()
    verilog = spec.experiments.verilog if verify_verilog is None else verify_verilog
    n_phases = 6 + int(spec.experiments.reproduce) + int(spec.experiments.step_response or spec.experiments.float_vs_fixed)
    prog = Progress("build", n_phases, quiet)
    sections: list[Section] = []

    # 1. analysis
    an_dir = out.sub("analysis")
    an_text = analyse(spec, an_dir)
    s = Section(SECTION_TITLES[0], [f"Spec: {spec.source}. Controller {spec.controller.sequence_name}; plant "
                                    f"P(s) = {list(spec.plant.num)} / {list(spec.plant.den)} with input in {spec.plant.input_unit} "
                                    f"and output in {spec.plant.output_unit} (units gain to counts -> DAC codes: {spec.units_gain:.6g})."])
    s.paragraphs += [l.strip() for l in an_text.splitlines()[1:]]
    s.images += [Image("analysis/df_bode.png", "DF Bode plot of the controller and the open loop")]
    if (an_dir.path / "l3_sequences.png").exists():
        s.images.append(Image("analysis/l3_sequences.png", "|L_3| of the four sequences"))
    sections.append(s)
    prog.step("analysis")

    # 2. formats
    design = design if design is not None else design_from_spec(spec)
    ir = design.ir
    prog.step("formats chosen")
    s = Section(SECTION_TITLES[1])
    how = (f"chosen as the cheapest uniform word length meeting the error budget of "
           f"{spec.fixed_point.error_budget_counts:g} DAC counts" if spec.fixed_point.auto else "from the spec")
    s.paragraphs.append(f"Policy {design.policy.label()} ({how}); discretisation {ir.method} at {ir.fs_hz:g} Hz; "
                        f"datapath latency {ir.latency_cycles} clock cycles "
                        f"({ir.latency_cycles / spec.loop.clock_hz * 1e9:.0f} ns at {spec.loop.clock_hz / 1e6:g} MHz).")
    s.tables.append(Table(["register", "role", "Q format", "LabVIEW", "proven bound", "can saturate"],
                          [[r.name, r.role, r.fmt.q(), r.fmt.labview(), f"{r.bound:.6g}" if r.bound else "",
                            "yes" if r.can_saturate else ""] for r in ir.registers], "every register of the datapath"))
    if design.sweep:
        s.tables.append(Table(["word bits", "max dev (counts)", "RMS dev (counts)", "differing resets"],
                              [[str(r.word_bits), f"{r.max_dev_counts:.3g}", f"{r.rms_dev_counts:.3g}", str(r.reset_instants_differing)]
                               for r in design.sweep], "word-length search against the budget"))
    sections.append(s)

    # 3. code
    code_dir = out.sub("code")
    files = code_dir.write_files(generated_files(ir, spec.name, verilog=True, synth=False))
    s = Section(SECTION_TITLES[2], [f"IR digest {ir.digest()}. Files: " + ", ".join(f"code/{f}" for f in sorted(files)) + ".",
                                    "C: C99, integer only, state struct with init/reset/step. Verilog: Verilog-2001, "
                                    f"one IR step per clock cycle, DAC code valid {ir.latency_cycles} cycles after the strobe."])
    sections.append(s)
    prog.step("code generated")

    # 4. verification
    from resetfx.app.commands import _closed_loop_trace
    vdir = out.sub("verify")      # before the tools write verify/build: the folder is resetfx's
    vrep = verify_design(ir, n_c or spec.experiments.verify_samples_c, n_verilog or spec.experiments.verify_samples_verilog,
                         verilog, closed_loop=_closed_loop_trace(spec, design), workdir=vdir.path / BUILD_DIR)
    vdir.write_text("verify.json", json.dumps(vrep.to_dict(), indent=1, sort_keys=True) + "\n")
    s = Section(SECTION_TITLES[3], [f"Verification {'PASSED' if vrep.ok else 'FAILED'}: every output sample and every "
                                    "persisting register compared bit for bit."])
    s.tables.append(_md_table(vrep.table()))
    for r in vrep.results:
        if r.detail:
            s.paragraphs.append(r.detail)
    sections.append(s)
    prog.step("verified")

    # 5. float vs fixed
    cdir = out.sub("compare")
    ctext = run_compare(spec, cdir, quiet=True, design=design)
    s = Section(SECTION_TITLES[4], [ctext.splitlines()[0]])
    s.tables.append(_md_table("\n".join(ctext.splitlines()[1:])))
    s.images += [Image("compare/block_responses.png", "float vs quantised blocks"),
                 Image("compare/wordlength_sweep.png", "word length vs deviation from float")]
    if (cdir.path / "fixed_point_hosidf.png").exists():
        s.images.append(Image("compare/fixed_point_hosidf.png", "HOSIDF of the bit-true controller vs the continuous design"))
    sections.append(s)
    prog.step("float vs fixed")

    # 6. closed loop
    s = Section(SECTION_TITLES[5])
    if spec.experiments.step_response or spec.experiments.float_vs_fixed:
        try:
            from resetfx.app.build_experiments import closed_loop_section
            closed_loop_section(spec, design, out.sub("experiments"), s)
        except ImportError as exc:  # pragma: no cover
            s.paragraphs.append(f"closed-loop experiments unavailable: {exc}")
        prog.step("closed loop")
    else:
        s.paragraphs.append("not requested (experiments.step_response / float_vs_fixed = false)")
    sections.append(s)

    # 7. reproduce
    s = Section(SECTION_TITLES[6])
    if spec.experiments.reproduce:
        from resetfx.app.build_experiments import reproduce_section
        reproduce_section(spec, out.sub("reproduce"), s)
        prog.step("paper tables")
    else:
        s.paragraphs.append("not requested (set experiments.reproduce = true, or run `resetfx reproduce -o DIR`)")
    sections.append(s)

    # report
    subtitle = (f"resetfx {__version__}; design {spec.name} ({spec.controller.sequence_name}); verification "
                f"{'PASSED' if vrep.ok else 'FAILED'}; built in {time.monotonic() - t0:.0f} s")
    ctx = {"title": spec.name, "subtitle": subtitle, "sections": sections}
    out.write_text("report.md", render("report/report.md.j2", ctx))
    for sec in sections:
        for img in sec.images:
            p = out.path / img.path
            img.data = base64.b64encode(p.read_bytes()).decode() if p.exists() else ""
    out.write_text("report.html", render("report/report.html.j2", ctx))
    manifest = {"resetfx": __version__, "design": spec.name, "ir_digest": ir.digest(), "verified": vrep.ok,
                "latency_cycles": ir.latency_cycles, "policy": design.policy.label(),
                "files": manifest_files(out.path)}
    out.write_text("manifest.json", json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    prog.step("report")
    prog.done()
    summary_rows = [("design", f"{spec.name} ({spec.controller.sequence_name})"), ("policy", design.policy.label()),
                    ("latency", f"{ir.latency_cycles} cycles"), ("IR digest", ir.digest()),
                    ("verification", "PASSED (bit-exact)" if vrep.ok else "FAILED"),
                    ("report", str(out.path / "report.html")), ("code", str(out.path / "code"))]
    w = max(len(k) for k, _ in summary_rows)
    summary = "\n".join(f"{k:<{w}}  {v}" for k, v in summary_rows)
    return BuildResult(vrep.ok, out.path, summary, sections)
