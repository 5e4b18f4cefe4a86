"""``resetfx generate``, ``verify`` and ``build`` of a bundle spec (``[controller] bundle = [...]``).

Owns what the three commands do when the spec is a bundle of designs switched at run time
(``docs/bundle.md``): design every member, write the bundle's generated-code folder
(:func:`resetfx.flow.bundle.bundle_files`), verify the C and Verilog bundles against
:func:`resetfx.emulation.bundle.run_bundle` (:func:`resetfx.verification.bundle_plan.verify_bundle`),
and the build report: per member the DF/HOSIDF analysis, formats and float vs fixed comparison, then
the bundle's code, Yosys resources (the bundle beside the sum of its members) and verification.
:mod:`resetfx.app.commands` hands a bundle spec over to these functions.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from resetfx.app.build import (BUILD_DIR, SECTION_TITLES, SPEC_COPY, BuildResult, _copy_spec, _reuse_blocks,
                               _reused_summary, manifest_files)
from resetfx.app.common import say, vhdl_plan
from resetfx.app.summary import emit_summary, summary_of_files
from resetfx.core.errors import EXIT_FAIL, EXIT_OK, SpecError, ToolMissingError
from resetfx.core.progress import Progress
from resetfx.core.version import VERSION as __version__
from resetfx.flow.bundle import RESOURCE_KEYS, BundleDesign, bundle_files, bundle_resources, design_bundle
from resetfx.reports.data_files import write_json
from resetfx.reports.document import Document, Image, Section, Table, to_html, to_markdown
from resetfx.reports.outputs import OutputDir

__all__ = ["cmd_generate_bundle", "cmd_verify_bundle", "build_bundle", "bundle_closed_loop", "resource_table"]


def _no_name(args) -> None:
    if getattr(args, "name", None):
        raise SpecError("--name", "a bundle is named by the spec's name key (its members are <name>_m<i>)",
                        "no --name with a bundle spec")


def members_table(bd: BundleDesign) -> Table:
    """One row per member: select value, module / C prefix, what it is, policy, latency, IR digest."""
    b = bd.bundle
    return Table(["select", "member", "controller", "policy", "latency (cycles)", "IR digest"],
                 [[str(i), m, lab, d.policy.label(), str(d.ir.latency_cycles), d.ir.digest()]
                  for i, (m, lab, d) in enumerate(zip(b.member_names, b.labels, bd.designs))],
                 f"the members of {b.name} (select width {b.select_bits} bits, inactive members: {b.inactive})")


def resource_table(res: dict) -> Table:
    """Yosys figures of each member alone, their sum, the bundle, and the bundle's overhead."""
    rows = [[m["module"], *(str(m[k]) for k in RESOURCE_KEYS)] for m in res["members"]]
    rows.append(["sum of the members", *(str(res["members_sum"][k]) for k in RESOURCE_KEYS)])
    rows.append([f"bundle {res['bundle']['module']}", *(str(res["bundle"][k]) for k in RESOURCE_KEYS)])
    rows.append(["bundle - sum", *(f"{res['overhead'][k]:+d}" for k in RESOURCE_KEYS)])
    return Table(["module", "LUT", "FF", "DSP48E1", "CARRY4", "BRAM"], rows,
                 "Yosys synth_xilinx -family xc7: the bundle against its members synthesised alone", align="lrrrrr")


def bundle_closed_loop(bd: BundleDesign, n: int = 40_000) -> np.ndarray:
    """Closed-loop error counts for the verification: each member's own loop, ``n // members`` samples each.

    Parameters
    ----------
    bd : BundleDesign
        The designed bundle.
    n : int
        Samples in all.

    Returns
    -------
    numpy.ndarray
        int64 error counts.
    """
    from resetfx.flow.loop_setup import closed_loop_error_trace
    k = max(1000, n // len(bd.designs))
    return np.concatenate([closed_loop_error_trace(d.spec, d.ir, k) for d in bd.designs])


def cmd_generate_bundle(args, spec) -> int:
    """``resetfx generate`` of a bundle spec; returns the exit status."""
    _no_name(args)
    if getattr(args, "timing", False):
        raise SpecError("--timing", "place and route is not run for a bundle yet",
                        "--synth for the bundle's synth_xilinx resources beside its members'")
    if getattr(args, "testbench", False):
        raise SpecError("--testbench", "the portable testbench is not written for a bundle yet",
                        "no --testbench with a bundle spec (generate a member's spec for its testbench)")
    bd = design_bundle(spec)
    out = OutputDir(args.out, args.force)
    verilog = not args.no_verilog
    res = bundle_resources(bd.bundle) if args.synth and verilog else None
    files = out.write_files(bundle_files(bd.bundle, verilog=verilog, resources=res,
                                         vhdl=not getattr(args, "no_vhdl", False)))
    b = bd.bundle
    say(args, f"generated bundle {b.name} ({b.n_members} members: {', '.join(b.labels)}; select {b.select_bits} bits, "
              f"inactive {b.inactive}; bundle {b.digest()}): {len(files)} files"
        + ("" if res is None else "\n" + resource_table(res).markdown()), f"wrote {len(out.written)} files to {out.path}/")
    emit_summary(args, summary_of_files(out, "manifest.json"))
    return EXIT_OK


def cmd_verify_bundle(args, spec, n_c: int, n_v: int) -> int:
    """``resetfx verify`` of a bundle spec; status 1 when a target differs."""
    from resetfx.reports.verify_report import write_verification
    from resetfx.verification.bundle_plan import verify_bundle
    bd = design_bundle(spec)
    out = OutputDir(args.out, args.force)
    verilog = spec.experiments.verilog and not args.no_verilog
    icarus = verilog and not getattr(args, "no_icarus", False)    # --no-verilog: no Verilog simulator
    vhdl, n_h = vhdl_plan(args)
    prog = Progress("verify", 1, args.quiet)
    prog.phase("verifying")
    rep = verify_bundle(bd.bundle, n_c, n_v, verilog, closed_loop=bundle_closed_loop(bd),
                        workdir=out.path / BUILD_DIR, progress=prog, icarus=icarus, vhdl=vhdl, n_vhdl=n_h)
    prog.done()
    table = write_verification(out, bd.bundle.name, rep)
    say(args, table.markdown(), f"verification {'PASSED' if rep.ok else 'FAILED'}; wrote {out.path}/verify.md")
    emit_summary(args, summary_of_files(out, "verify.json"))
    if not rep.ok:
        for r in rep.results:
            if r.detail:
                print(r.detail, file=sys.stderr)
    return EXIT_OK if rep.ok else EXIT_FAIL


def build_bundle(spec, out: OutputDir, quiet: bool = False, verify_verilog: bool | None = None,
                 n_c: int | None = None, n_verilog: int | None = None, synth: bool = False,
                 icarus: bool = True, reverify: bool = False, verify_vhdl: bool = False,
                 n_vhdl: int | None = None) -> BuildResult:
    """``resetfx build`` of a bundle spec: members analysed and compared, code, resources, verification, report.

    Parameters
    ----------
    spec : Spec
        A bundle spec.
    out : OutputDir
        The build folder.
    quiet : bool
        No progress output.
    verify_verilog : bool, optional
        Verify the Verilog too (default: the spec's ``experiments.verilog``).
    n_c, n_verilog : int, optional
        Verification samples (default: the spec's).
    icarus : bool
        Also run each member's portable testbench under Icarus Verilog (a row of its own).
    synth : bool
        Synthesise the bundle and each member alone with Yosys synth_xilinx (``--timing``) (in the shared HDL cache, so a
        rebuild reuses them) and show the bundle beside the sum of its members.
    reverify : bool
        Run every verification row, even one whose sources, vectors, expected outputs and tool
        passed before (by default such a row is reused and says so:
        :mod:`resetfx.verification.bundle_reuse`).
    verify_vhdl : bool
        Also simulate the VHDL bundle under GHDL (``resetfx build`` turns it on when GHDL is found,
        unless ``--no-vhdl``).
    n_vhdl : int, optional
        ``n`` of the VHDL row's families (default: the plan's).

    Returns
    -------
    BuildResult
    """
    from resetfx.reports.figure_worker import figure_worker
    t0 = time.monotonic()
    bd = design_bundle(spec)
    # the second process, forked before anything here starts a thread: the members' analyses and
    # float-vs-fixed comparisons run there while this one generates and verifies (app/build_side)
    with figure_worker() as worker:
        return _build_bundle(spec, bd, out, quiet, verify_verilog, n_c, n_verilog, synth, icarus, reverify,
                             verify_vhdl, n_vhdl, worker, t0)


def _build_bundle(spec, bd: BundleDesign, out: OutputDir, quiet, verify_verilog, n_c, n_verilog, synth, icarus,
                  reverify, verify_vhdl, n_vhdl, worker, t0) -> BuildResult:
    """:func:`build_bundle`'s stages, with ``worker`` the child processes of :mod:`resetfx.app.build_side`."""
    from resetfx.app import build_side
    from resetfx.reports.verify_report import family_table, range_table, write_verification
    from resetfx.verification.bundle_plan import verify_bundle
    ex = spec.experiments
    verilog = ex.verilog if verify_verilog is None else verify_verilog
    b = bd.bundle
    prog = Progress("build", 2 * b.n_members + 3, quiet)      # the phases named below
    sections: list[Section] = []
    # every member's analysis, then every comparison, handed to the children at once (each runs
    # here, when its turn comes, without them)
    analyses = [build_side.start(worker, build_side.analysis_stage, d.spec) for d in bd.designs]
    compares = [build_side.start(worker, build_side.compare_stage, d.spec, d) for d in bd.designs]

    prog.phase("generating the code" + (" (and synthesising it)" if synth else ""))
    res, res_note = None, ("Resources: not estimated (`resetfx build --timing` runs Yosys synth_xilinx on the bundle "
                           "and on each member).")
    if synth:
        try:
            res = bundle_resources(b)
            res_note = ("The synth_xilinx estimate only: the ECP5 place and route of `--timing` is not run for a "
                        "bundle (each member's: `resetfx build --timing` on its spec).")
        except ToolMissingError as exc:
            res_note = f"Resources not estimated: {exc}"
    files = out.sub("code").write_files(bundle_files(b, verilog=True, resources=res))
    sections.append(Section(SECTION_TITLES[2], [
        f"Bundle digest {b.digest()}. Files: " + ", ".join(f"code/{f}" for f in sorted(files)) + ".",
        f"C: {b.name}_step(state, select, error) dispatches to the members' own step functions. Verilog: "
        f"{b.name}.v instantiates the members' modules, strobes only the selected one and multiplexes dac_code "
        "and valid; the latency of a sample is its member's.",
        *([resource_table(res)] if res is not None else []), *([res_note] if res_note else [])]))

    prog.phase("verifying (C" + (", Verilator" if verilog else "") + (", Icarus" if icarus and verilog else "")
               + (", GHDL" if verify_vhdl else "") + ")")
    from resetfx.toolchain.hdl_work import default_workdir
    vdir = out.sub("verify")
    vrep = verify_bundle(b, n_c or ex.verify_samples_c, n_verilog or ex.verify_samples_verilog, verilog,
                         closed_loop=bundle_closed_loop(bd), workdir=vdir.path / BUILD_DIR, icarus=icarus and verilog,
                         progress=prog, reuse=not reverify, hdl_workdir=default_workdir(), vhdl=verify_vhdl, n_vhdl=n_vhdl)
    table = write_verification(vdir, None, vrep)

    blocks: list = [f"Spec: {spec.source}. A bundle of {b.n_members} designs on plant {spec.plant.describe()}, "
                    f"one selected per sample by a {b.select_bits}-bit select input (docs/bundle.md)."]
    for m, lab, pending in zip(b.member_names, b.labels, analyses):
        prog.phase(f"analysing {m}")
        an = build_side.finish(pending, out.sub(f"analysis/{m}"))
        blocks += [f"**{m}: {lab}**", *an.lines,
                   *[Image(f"analysis/{m}/{i.path}", i.caption) for i in an.images]]
    sections[:0] = [Section(SECTION_TITLES[0], blocks),
                    Section(SECTION_TITLES[1], [members_table(bd), "Each member's registers and formats are in its "
                                                "generated header (code/<member>.h) and IR (code/<member>.ir.txt)."])]
    sections.append(Section(SECTION_TITLES[3], [
        f"Verification {'PASSED' if vrep.ok else 'FAILED'}: the DAC code and every member's persisting registers "
        "compared bit for bit with the bundle emulator at every sample, under select schedules that stay, switch "
        "every few samples and switch at every sample.", *(r.detail for r in vrep.results if r.detail),
        *_reuse_blocks(vrep), table,
        "Each vector family runs from the power-up state in its own simulation, with its own select schedule. "
        "The Icarus row runs each member's portable testbench (the member modules of the bundle, byte for byte); "
        "the wrapper itself is simulated by Verilator.",
        family_table(vrep),
        "Each member's range proof under attack (a bundle feeds a member an input sequence like any other, or "
        "restarts it from its initial values).", range_table(vrep)]))

    blocks = []
    for m, lab, pending in zip(b.member_names, b.labels, compares):
        prog.phase(f"comparing {m} with float")
        cmp = build_side.finish(pending, out.sub(f"compare/{m}"))
        blocks += [f"**{m}: {lab}**", cmp.verdict, cmp.deviation,
                   *[Image(f"compare/{m}/{i.path}", i.caption) for i in cmp.images]]
    sections.append(Section(SECTION_TITLES[4], blocks))
    sections.append(Section(SECTION_TITLES[5], ["Not run for a bundle: each member's closed loop is its own "
                                                "design's (`resetfx build` on a spec with that member's sequence)."]))
    sections.append(Section(SECTION_TITLES[6], ["not run for a bundle (run `resetfx reproduce -o DIR`)"]))

    prog.phase("writing the report")
    from resetfx.app.about import versions
    spec_sha = _copy_spec(spec, out)
    tools = versions()
    subtitle = (f"resetfx {__version__}; bundle {b.name} ({', '.join(b.labels)}); verification "
                f"{'PASSED' if vrep.ok else 'FAILED'}; built in {time.monotonic() - t0:.0f} s")
    doc = Document(f"resetfx build report: {b.name}", (subtitle,), tuple(sections), numbered=True)
    out.write_text("report.md", to_markdown(doc))
    out.write_text("report.html", to_html(doc, out.path))
    write_json(out, "manifest.json", {"resetfx": __version__, "design": b.name, "kind": "bundle",
                                      "ir_digest": b.digest(), "bundle_digest": b.digest(), "verified": vrep.ok,
                                      "spec_sha256": spec_sha, "spec_file": SPEC_COPY, "tools": tools,
                                      "latency_cycles": list(b.latencies), "select_bits": b.select_bits,
                                      "inactive": b.inactive, "members": list(b.member_names),
                                      "resources": None if res is None else {
                                          "bundle": {k: res["bundle"][k] for k in RESOURCE_KEYS},
                                          "members_sum": res["members_sum"], "overhead": res["overhead"]},
                                      "files": manifest_files(out.path)},
               sort_keys=True, newline=True, default=None)
    prog.done()
    rows = [("bundle", f"{b.name} ({b.n_members} members, select {b.select_bits} bits, inactive {b.inactive})"),
            ("members", ", ".join(f"{m} = {lab}" for m, lab in zip(b.member_names, b.labels))),
            ("latency", ", ".join(f"{L}" for L in b.latencies) + " cycles"), ("bundle digest", b.digest()),
            ("verification", ("PASSED (bit-exact)" if vrep.ok else "FAILED") + _reused_summary(vrep)),
            ("report", str(out.path / "report.html")), ("code", str(out.path / "code"))]
    w = max(len(k) for k, _ in rows)
    return BuildResult(vrep.ok, out.path, "\n".join(f"{k:<{w}}  {v}" for k, v in rows), tuple(sections))
