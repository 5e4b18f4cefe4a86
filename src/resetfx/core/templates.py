"""The Jinja template environment every renderer shares (C, Verilog, the emulator's kernel, benches).

Owns where templates live (``resetfx/templates`` inside the package, found with
``importlib.resources`` through Jinja's :class:`~jinja2.PackageLoader`, the same in a source checkout,
an editable install and a wheel) and the rendering rules: ``StrictUndefined`` (a missing context key
is an error, never an empty string), trailing newlines kept, no autoescaping (the output is code).
Python never assembles code by string concatenation; it hands templates precomputed data.

Jinja compiles a template to Python before its first render (the batched kernel's template took
~0.1 s a process, every run); the compiled code is kept on disk in Jinja's
:class:`~jinja2.FileSystemBytecodeCache` (``$RESETFX_CACHE_DIR/templates``, else the per-user cache
folder of :mod:`resetfx.core.cache_dirs`), which Jinja keys by the template's name and checks against
a checksum of its source, so an edited template is compiled anew.  No writable folder: no cache.
"""
from __future__ import annotations

from functools import lru_cache

import jinja2

from resetfx.core.cache_dirs import cache_folder

__all__ = ["environment", "render"]


@lru_cache(maxsize=None)
def environment() -> jinja2.Environment:
    """The one Jinja environment (cached): templates from the ``resetfx.templates`` package folder,
    their compiled code cached in :func:`resetfx.core.cache_dirs.cache_folder` ``("templates")``."""
    where = cache_folder("templates")
    return jinja2.Environment(
        bytecode_cache=jinja2.FileSystemBytecodeCache(str(where)) if where is not None else None,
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
