"""Code generation: render the quantised IR into C and Verilog through Jinja templates.

Owns the template environment (``StrictUndefined``; templates found in the installed package's
``resetfx/templates`` or, in a source checkout, the repository's top-level ``templates/``) and the
language-neutral part of the render context.  Per-language spelling (types, literals, shifts) lives
in one module per language: :mod:`resetfx.codegen.c_lang`, :mod:`resetfx.codegen.verilog_lang`.
Python never assembles code by string concatenation; it hands templates precomputed data.
"""
from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path

import jinja2

from ..errors import ToolError


def templates_dir() -> Path:
    """Installed wheel: resetfx/templates; source checkout / editable install: <repo>/templates."""
    pkg = Path(str(resources.files("resetfx"))) / "templates"
    if pkg.is_dir():
        return pkg
    repo = Path(__file__).resolve().parents[3] / "templates"
    if repo.is_dir():
        return repo
    raise ToolError(f"resetfx templates not found (looked in {pkg} and {repo}); reinstall resetfx")


@lru_cache(maxsize=None)
def environment() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(templates_dir())),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )


def render(template: str, context: dict) -> str:
    return environment().get_template(template).render(**context)
