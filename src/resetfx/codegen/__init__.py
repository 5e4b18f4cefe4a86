"""Code generation: render the quantised IR into C and Verilog through Jinja templates.

One module per language owns its spelling (types, literals, shifts, comments, reserved words and
identifier check): :mod:`resetfx.codegen.c_lang`, :mod:`resetfx.codegen.verilog_lang`.  The
templates (``resetfx/templates/c``, ``resetfx/templates/verilog``) hold the code's shape; the shared
environment is :mod:`resetfx.core.templates`.
"""
