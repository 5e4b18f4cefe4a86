"""resetfx: reset controllers to verified fixed-point firmware.

The pipeline, one way (docs/architecture.md): spec (:mod:`resetfx.flow`) -> continuous blocks and plant
(:mod:`resetfx.model`) -> discrete blocks (:mod:`resetfx.model.discretise`) -> range analysis and the
quantised IR, the single source of truth (:mod:`resetfx.fixedpoint`) -> {emulator
(:mod:`resetfx.emulation`), C and Verilog (:mod:`resetfx.codegen`), proofs with real tools
(:mod:`resetfx.verification`), studies (:mod:`resetfx.experiments`), reports (:mod:`resetfx.reports`)}.
The integer arithmetic is defined once, in :mod:`resetfx.fixedpoint.arithmetic`.
"""
from resetfx.core.version import VERSION as __version__

__all__ = ["__version__"]
