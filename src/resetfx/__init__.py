"""resetfx: reset controllers to verified fixed-point firmware.

The pipeline, one way (docs/architecture.md): spec (:mod:`resetfx.flow`) -> continuous blocks and plant
(:mod:`resetfx.model`) -> discrete blocks (:mod:`resetfx.model.discretise`) -> range analysis and the
quantised IR, the single source of truth (:mod:`resetfx.fixedpoint`) -> {emulator
(:mod:`resetfx.emulation`), C and Verilog (:mod:`resetfx.codegen`), proofs with real tools
(:mod:`resetfx.verification`), studies (:mod:`resetfx.experiments`), reports (:mod:`resetfx.reports`)}.
The integer arithmetic is defined once, in :mod:`resetfx.fixedpoint.arithmetic`.

The names below are the Python API (``docs/api.md``), loaded on first use (PEP 562), so ``import
resetfx`` stays cheap and importing one package does not import them all::

    import resetfx
    design = resetfx.design("my.toml")            # or a dict, or plant=/controller= keywords
    files = resetfx.generate(design, "out")       # C, Verilog, ir.json, manifest.json
    assert resetfx.verify(design, verilog=False).ok

Plants and controller blocks may be python-control or scipy.signal systems, or numpy arrays
(:mod:`resetfx.model.lti_objects`).  This module only re-exports; the glue is
:mod:`resetfx.flow.api` and :mod:`resetfx.reports.api_files`.
"""
from __future__ import annotations

import importlib

from resetfx.core.version import VERSION as __version__

#: public name -> the module that defines it (every one below the app layer)
_EXPORTS = {
    # the API's own functions: spec -> design -> files, verification, closed loop, float vs fixed
    "spec": "resetfx.flow.api", "plant": "resetfx.flow.api", "design": "resetfx.flow.api",
    "build_ir": "resetfx.flow.api", "analyse": "resetfx.flow.api", "verify": "resetfx.flow.api",
    "simulate": "resetfx.flow.api", "compare": "resetfx.flow.api", "generate": "resetfx.reports.api_files",
    # python-control / scipy.signal / numpy systems -> spec numbers
    "tf_coefficients": "resetfx.model.lti_objects", "ss_matrices": "resetfx.model.lti_objects",
    # spec -> design -> files, stage by stage
    "Spec": "resetfx.flow.spec", "load_spec": "resetfx.flow.spec", "parse_spec": "resetfx.flow.spec",
    "default_spec": "resetfx.flow.spec", "PlantSpec": "resetfx.model.plant",
    "Design": "resetfx.flow.pipeline", "design_from_spec": "resetfx.flow.pipeline",
    "generated_files": "resetfx.flow.generate",
    "LoopConfig": "resetfx.emulation.config", "loop_config_from_spec": "resetfx.flow.loop_setup",
    "run_batch": "resetfx.emulation.batch",
    # the continuous model and its analysis
    "StateSpace": "resetfx.model.statespace", "Controller": "resetfx.model.controller",
    "PiCgLpDesign": "resetfx.model.paper", "discretise": "resetfx.model.discretise",
    "describing_function": "resetfx.analysis.hosidf", "hosidf": "resetfx.analysis.hosidf",
    "crossover_hz": "resetfx.analysis.margins", "phase_margin_deg": "resetfx.analysis.margins",
    "analysis_table": "resetfx.analysis.margins",
    # the quantised IR and its consumers
    "ControllerIR": "resetfx.fixedpoint.ir", "load_ir": "resetfx.flow.api",
    "WordLengthPolicy": "resetfx.fixedpoint.quantise",
    "run_controller": "resetfx.emulation.emulate",
    "render_c": "resetfx.codegen.c_lang", "render_verilog": "resetfx.codegen.verilog_lang",
    "verify_design": "resetfx.verification.plan",
    # errors
    "ResetfxError": "resetfx.core.errors", "SpecError": "resetfx.core.errors",
}

__all__ = ["__version__", *sorted(_EXPORTS)]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'resetfx' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value     # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
