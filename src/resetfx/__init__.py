"""resetfx: reset controllers to verified fixed-point firmware.

The pipeline, one way (docs/architecture.md): spec (:mod:`resetfx.flow`) -> continuous blocks and plant
(:mod:`resetfx.model`) -> discrete blocks (:mod:`resetfx.model.discretise`) -> range analysis and the
quantised IR, the single source of truth (:mod:`resetfx.fixedpoint`) -> {emulator
(:mod:`resetfx.emulation`), C and Verilog (:mod:`resetfx.codegen`), proofs with real tools
(:mod:`resetfx.verification`), studies (:mod:`resetfx.experiments`), reports (:mod:`resetfx.reports`)}.
The integer arithmetic is defined once, in :mod:`resetfx.fixedpoint.arithmetic`.

The names below are the Python API, loaded on first use (PEP 562), so ``import resetfx`` stays cheap
and importing one package does not import them all::

    import resetfx
    design = resetfx.design_from_spec(resetfx.load_spec("my.toml"))
    files = resetfx.render_c(design.ir)
"""
from __future__ import annotations

import importlib

from resetfx.core.version import VERSION as __version__

#: public name -> the module that defines it (every one below the app layer)
_EXPORTS = {
    # spec -> design -> files
    "Spec": "resetfx.flow.spec", "load_spec": "resetfx.flow.spec", "parse_spec": "resetfx.flow.spec",
    "default_spec": "resetfx.flow.spec",
    "Design": "resetfx.flow.pipeline", "design_from_spec": "resetfx.flow.pipeline",
    "generated_files": "resetfx.flow.generate",
    "compare": "resetfx.flow.compare",
    # the continuous model and its analysis
    "StateSpace": "resetfx.model.statespace", "Controller": "resetfx.model.controller",
    "PiCgLpDesign": "resetfx.model.paper", "discretise": "resetfx.model.discretise",
    "describing_function": "resetfx.analysis.hosidf", "hosidf": "resetfx.analysis.hosidf",
    "crossover_hz": "resetfx.analysis.margins", "phase_margin_deg": "resetfx.analysis.margins",
    # the quantised IR and its consumers
    "ControllerIR": "resetfx.fixedpoint.ir", "build_ir": "resetfx.fixedpoint.quantise",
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
