"""resetfx: reset controllers to verified fixed-point firmware.

Pipeline (one way): spec -> :mod:`model` (continuous blocks) -> :mod:`discretise` (discrete blocks)
-> :mod:`quantise` (range analysis, word lengths) -> :mod:`ir` (the quantised IR, single source of
truth) -> {:mod:`emulate`, :mod:`codegen` (C, Verilog), reports}.  Integer arithmetic is defined in
:mod:`fixedpoint` only.
"""
__version__ = "0.1.0"
