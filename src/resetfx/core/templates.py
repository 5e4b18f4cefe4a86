"""The Jinja template environment every renderer shares (C, Verilog, the emulator's kernel, benches).

Owns where templates live (``resetfx/templates`` inside the package, found with
``importlib.resources`` through Jinja's :class:`~jinja2.PackageLoader`, the same in a source checkout,
an editable install and a wheel) and the rendering rules: ``StrictUndefined`` (a missing context key
is an error, never an empty string), trailing newlines kept, no autoescaping (the output is code).
Python never assembles code by string concatenation; it hands templates precomputed data.
"""
from __future__ import annotations

from functools import lru_cache

import jinja2

__all__ = ["environment", "render"]


@lru_cache(maxsize=None)
def environment() -> jinja2.Environment:
    """The one Jinja environment (cached): templates from the ``resetfx.templates`` package folder."""
    return jinja2.Environment(
        loader=jinja2.PackageLoader("resetfx", "templates"),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )


def render(template: str, context: dict) -> str:
    """Render ``template`` (a path below ``resetfx/templates``, e.g. ``"c/controller.c.j2"``) with ``context``.

    Parameters
    ----------
    template : str
        Template path relative to the templates folder.
    context : dict
        Plain data (names, literals, lists); every key the template uses must be present.

    Returns
    -------
    str
        The rendered text.
    """
    return environment().get_template(template).render(**context)
