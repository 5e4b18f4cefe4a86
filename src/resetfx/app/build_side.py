"""The stages of ``resetfx build`` that run in child processes, beside the verification.

Owns which stages go to the other core and how their files come back.  The DF/HOSIDF analysis, the
float-vs-fixed comparison and the closed-loop experiments are Python (matplotlib, the emulator, the
loop kernels) and depend on nothing the verification computes, so :func:`start` hands each to the
build's child processes (:class:`resetfx.reports.figure_worker.FigureWorker`: one per core, forked
before the command starts any thread) while the parent generates the code and verifies it.
The child writes into :class:`Recorded`, a stand-in for the output folder that keeps each file's bytes (the same encoding as
:class:`~resetfx.reports.outputs.OutputDir`'s: text as UTF-8, figures through ``save_rendered``); the
parent writes those bytes through its own folder (:func:`finish`), so every file is still written, and
recorded for the next run's clean-up, by the parent.  When there is no child, or it failed in any way,
:func:`finish` runs the stage in the parent as before: the child can only make a build faster.
"""
from __future__ import annotations

from dataclasses import dataclass

from resetfx.reports.outputs import OutputDir

__all__ = ["Recorded", "Pending", "analysis_stage", "compare_stage", "experiments_stage", "start", "finish"]


class Recorded(OutputDir):
    """An :class:`~resetfx.reports.outputs.OutputDir` that keeps the bytes of each file (relative
    name -> bytes, in the order written) instead of writing them: no folder, no lock, no record
    (the parent's folder does all three when it writes the bytes).  Every writer of the real folder
    (text, files, ``savefig``, ``save_rendered``) ends in :meth:`write_bytes`, so the bytes are the
    ones the real folder would write."""

    def __init__(self, files: dict | None = None, prefix: str = ""):      # noqa: D107 - no folder opened
        self.files: dict[str, bytes] = {} if files is None else files
        self._prefix = prefix
        self.path = None          # nothing is on disk: a caller that needs a path fails loudly
        self.force = True
        self.written = []

    def write_bytes(self, name: str, data: bytes) -> None:
        """Keep ``data`` as ``name``."""
        self.files[self._prefix + name] = bytes(data)

    def write_text(self, name: str, text: str) -> None:
        """Keep ``text`` (UTF-8, as the real folder writes it) as ``name``."""
        self.write_bytes(name, text.encode("utf-8"))

    def sub(self, name: str) -> "Recorded":
        """A subfolder: its files are kept in the same record, under ``name/``."""
        return Recorded(self.files, f"{self._prefix}{name}/")

    def finish(self) -> list:
        """Nothing to finish: nothing was written."""
        return []


def analysis_stage(out, spec):
    """The DF/HOSIDF analysis into ``out`` (:func:`resetfx.reports.analysis_report.analyse`)."""
    from resetfx.reports.analysis_report import analyse
    return analyse(spec, out)


def compare_stage(out, spec, design):
    """Float vs fixed point into ``out`` (:func:`resetfx.reports.compare_report.run_compare`)."""
    from resetfx.reports.compare_report import run_compare
    return run_compare(spec, out, quiet=True, design=design)


def experiments_stage(out, spec, design, folder: str):
    """The closed-loop experiments into ``out`` (:func:`resetfx.app.build_experiments.closed_loop_blocks`,
    with the setup made here from the spec and the design)."""
    from resetfx.app.build_experiments import closed_loop_blocks
    from resetfx.experiments.paper import setup_from_spec
    return closed_loop_blocks(spec, design, out, folder, setup_from_spec(spec, design))


def _recorded(stage, args):
    """In the child: ``stage(<recorded folder>, *args)``; returns (its result, the files by name)."""
    rec = Recorded()
    return stage(rec, *args), rec.files


@dataclass(frozen=True)
class Pending:
    """A stage handed to the child: what to run here instead if the child does not deliver."""

    stage: object
    args: tuple
    wait: object


def start(worker, stage, *args) -> Pending:
    """Hand ``stage(<folder>, *args)`` to ``worker``'s child (nothing is handed over without one).

    Parameters
    ----------
    worker : FigureWorker or None
        The build's child processes.
    stage : callable
        One of the ``*_stage`` functions of this module.
    *args
        Its arguments after the folder (picklable).

    Returns
    -------
    Pending
    """
    wait = worker.call(_recorded, stage, args) if worker is not None and worker.active else None
    return Pending(stage, args, wait)


def finish(pending: Pending, out: OutputDir):
    """The stage's result, its files written into ``out``: the child's, or the stage run here
    when there was no child or it failed in any way.

    Returns
    -------
    object
        What the stage returns.
    """
    got = pending.wait() if pending.wait is not None else None
    if got is None:
        return pending.stage(out, *pending.args)
    res, files = got
    for name, data in files.items():
        out.write_bytes(name, data)
    return res
