"""A bundle spec through the pipeline: one design per member, the bundle, and its generated files.

Owns :func:`design_bundle` (each member of a :class:`resetfx.flow.spec_bundle.BundleSpec` designed
exactly as ``resetfx generate`` designs a single spec, then gathered into a
:class:`resetfx.fixedpoint.bundle.ControllerBundle`, which refuses members with different input or
output formats) and :func:`bundle_files`: the files of a bundle's generated-code folder (every
member's C and Verilog as today under its own name, the C bundle that dispatches to them, the
Verilog wrapper that instantiates them, each member's IR, and the manifest with the bundle digest,
the members and, when synthesised, the Yosys figures of the bundle beside the sum of its members').
Everything written is a pure function of the member IRs (and of Yosys when asked).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

from resetfx.codegen.c_bundle import render_c_bundle
from resetfx.codegen.c_lang import render_c
from resetfx.core.errors import SpecError
from resetfx.fixedpoint import ir as irmod
from resetfx.fixedpoint.bundle import ControllerBundle
from resetfx.flow.pipeline import Design, design_from_spec
from resetfx.flow.spec import Spec

__all__ = ["BundleDesign", "design_bundle", "bundle_files", "bundle_resources", "RESOURCE_KEYS"]

#: The Yosys figures compared between the bundle and the sum of its members.
RESOURCE_KEYS = ("lut", "ff", "dsp", "carry", "bram")


@dataclass(frozen=True)
class BundleDesign:
    """A bundle spec carried through the pipeline.

    Attributes
    ----------
    spec : Spec
        The spec (its ``bundle`` holds the members).
    designs : tuple of Design
        One per member, in select order.
    bundle : ControllerBundle
        The member IRs as one bundle.
    """

    spec: Spec
    designs: tuple[Design, ...]
    bundle: ControllerBundle


def design_bundle(spec: Spec, progress=None) -> BundleDesign:
    """Design every member of a bundle spec and gather the IRs into a bundle.

    Parameters
    ----------
    spec : Spec
        A spec with ``spec.bundle`` (``[controller] bundle``).
    progress : Progress, optional
        Told after each member.

    Returns
    -------
    BundleDesign
        The member designs and the bundle.

    Raises
    ------
    SpecError
        Not a bundle spec, a member cannot be designed (the field is named), or the members do not
        share the input and output formats.
    """
    if spec.bundle is None:
        raise SpecError("controller.bundle", "this spec is not a bundle", "a spec with [controller] bundle = [...]")
    designs = []
    for i, member in enumerate(spec.bundle.members):
        try:
            designs.append(design_from_spec(member))
        except SpecError as exc:
            raise SpecError(f"controller.bundle[{i}]", f"member {spec.bundle.labels[i]}: {exc}") from None
        if progress:
            progress.step(f"member {i} designed")
    b = spec.bundle
    bundle = ControllerBundle(b.name, tuple(d.ir for d in designs), tuple(m.name for m in b.members), b.labels,
                              b.inactive)
    return BundleDesign(spec, tuple(designs), bundle)


def bundle_resources(bundle: ControllerBundle, workdir=None) -> dict:
    """Yosys ``synth_xilinx`` of the bundle and of each member alone, and the members' sum.

    Parameters
    ----------
    bundle : ControllerBundle
        The bundle.
    workdir : str or Path, optional
        The HDL work folder.

    Returns
    -------
    dict
        ``{"bundle": {...}, "members": [{...}, ...], "members_sum": {...}, "overhead": {...}}``
        (``overhead`` = bundle minus the sum, per resource).
    """
    from resetfx.codegen.verilog_bundle import render_verilog_bundle
    from resetfx.flow.generate import _synth_dict as synth_dict
    from resetfx.toolchain.yosys import synthesise, synthesise_sources
    members = [synth_dict(synthesise(ir, workdir, module=m)) for ir, m in zip(bundle.members, bundle.member_names)]
    whole = synth_dict(synthesise_sources(render_verilog_bundle(bundle), bundle.name, bundle.digest(), workdir))
    total = {k: sum(int(m[k]) for m in members) for k in RESOURCE_KEYS}
    return {"bundle": whole, "members": members, "members_sum": total,
            "overhead": {k: int(whole[k]) - total[k] for k in RESOURCE_KEYS}}


def bundle_files(bundle: ControllerBundle, verilog: bool = True, resources: dict | None = None,
                 vhdl: bool = True) -> dict[str, str]:
    """Every file of a bundle's generated-code folder, name -> text.

    Parameters
    ----------
    bundle : ControllerBundle
        The bundle.
    verilog : bool
        Include the Verilog modules and wrapper.
    resources : dict, optional
        :func:`bundle_resources`, put into the manifest and ``synth.json``.
    vhdl : bool
        Include the VHDL entities and wrapper (:func:`resetfx.codegen.vhdl_bundle.render_vhdl_bundle`).

    Returns
    -------
    dict of str to str
        ``<member>.c/.h/.v/.vhd`` and ``<member>.ir.json`` per member, ``<bundle>.c/.h/.v/.vhd``,
        ``manifest.json`` (and ``synth.json``); byte-reproducible from the member IRs.
    """
    files: dict[str, str] = {}
    for ir, m in zip(bundle.members, bundle.member_names):
        files.update(render_c(ir, m))
        files[f"{m}.ir.json"] = irmod.to_json(ir) + "\n"
        files[f"{m}.ir.txt"] = irmod.to_text(ir)
    files.update(render_c_bundle(bundle))
    if verilog:
        from resetfx.codegen.verilog_bundle import render_verilog_bundle
        files.update(render_verilog_bundle(bundle))
    if vhdl:
        from resetfx.codegen.vhdl_bundle import render_vhdl_bundle
        files.update(render_vhdl_bundle(bundle))
    if resources is not None:
        files["synth.json"] = json.dumps(resources, indent=1, sort_keys=True) + "\n"
    files["manifest.json"] = _manifest(bundle, files, resources)
    return files


def _manifest(bundle: ControllerBundle, files: dict[str, str], resources: dict | None) -> str:
    doc = {
        "resetfx_manifest": 1,
        "kind": "bundle",
        "name": bundle.name,
        "bundle_digest": bundle.digest(),
        "select_bits": bundle.select_bits,
        "inactive": bundle.inactive,
        "fs_hz": bundle.members[0].fs_hz,
        "members": [{"select": i, "name": m, "label": lab, "ir_digest": ir.digest(),
                     "latency_cycles": ir.latency_cycles, "meta": dict(ir.meta),
                     "state_registers": [r.name for r in ir.state_registers]}
                    for i, (ir, m, lab) in enumerate(zip(bundle.members, bundle.member_names, bundle.labels))],
        "files": {k: hashlib.sha256(v.encode()).hexdigest() for k, v in sorted(files.items()) if k != "manifest.json"},
        # LUT/FF/DSP48E1 of the bundle and of its members alone (Yosys synth_xilinx; None unless --synth)
        "resources": None if resources is None else {
            "bundle": {k: resources["bundle"].get(k) for k in RESOURCE_KEYS},
            "members_sum": resources["members_sum"], "overhead": resources["overhead"],
            "members": [{k: m.get(k) for k in RESOURCE_KEYS} for m in resources["members"]]},
    }
    return json.dumps(doc, indent=1, sort_keys=True, allow_nan=False) + "\n"
