"""The file-writing function of the Python API: generated C, Verilog and manifest into a folder.

Owns :func:`generate`, the API's counterpart of ``resetfx generate``: the files are
:func:`resetfx.flow.generate.generated_files` (a pure function of the IR), written, when a folder is
given, through :class:`~resetfx.reports.outputs.OutputDir` with the CLI's rules (atomic writes, a
marked folder, never over a user's files without ``force``).
"""
from __future__ import annotations

from resetfx.fixedpoint.ir import ControllerIR
from resetfx.flow.api import as_design
from resetfx.flow.generate import generated_files
from resetfx.flow.pipeline import check_name_free
from resetfx.core.identifiers import check_identifier
from resetfx.reports.outputs import OutputDir

__all__ = ["generate"]


def generate(source, out_dir=None, *, name: str | None = None, verilog: bool = True, synth: bool = False,
             force: bool = False) -> dict[str, str]:
    """The generated C, Verilog, IR and manifest of a design, written into ``out_dir`` when given.

    Parameters
    ----------
    source : Design, ControllerIR, Spec, str, Path or dict
        The design (anything :func:`resetfx.flow.api.design` takes), or its quantised IR.
    out_dir : str or Path, optional
        The folder to write (created; a non-empty folder resetfx did not write is refused unless
        ``force``).  None: only return the files.
    name : str, optional
        C prefix and Verilog module name (default: the spec's name, or the IR's).
    verilog : bool
        Include the Verilog module.
    synth : bool
        Also synthesise with Yosys into ``synth.json`` (slow).
    force : bool
        Write into a non-empty folder that resetfx did not mark.

    Returns
    -------
    dict of str to str
        File name -> content (the same bytes ``resetfx generate`` writes).

    Raises
    ------
    SpecError
        A bad design or name; :class:`~resetfx.core.errors.OutputDirError` for a bad folder.
    """
    if isinstance(source, ControllerIR):
        ir, default = source, source.name
    else:
        d = as_design(source)
        ir, default = d.ir, d.spec.name
    if name is not None:
        check_name_free(check_identifier(name, "name"), ir, "name")
    files = generated_files(ir, name or default, verilog=verilog, synth=synth)
    if out_dir is not None:
        out = OutputDir(out_dir, force)
        out.write_files(files)
        out.finish()
    return files
