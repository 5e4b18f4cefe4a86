"""The stages of ``resetfx build`` that run in the second process, beside the verification.

Owns which stages go to the other core and how their files come back.  The DF/HOSIDF analysis and the
float-vs-fixed comparison are pure Python (matplotlib, the emulator) and depend on nothing the
verification computes, so :func:`start` hands them to the build's child process
(:class:`resetfx.reports.figure_worker.FigureWorker`, forked before the command starts any thread)
while the parent generates the code and verifies it.  The child writes into :class:`Recorded`, a
stand-in for the output folder that keeps each file's bytes (the same encoding as
:class:`~resetfx.reports.outputs.OutputDir`'s: text as UTF-8, figures through ``save_rendered``); the
parent writes those bytes through its own folder (:func:`replay`), so every file is still written, and
recorded for the next run's clean-up, by the parent.  When there is no child, or it failed in any way,
:func:`finish` runs the stages in the parent as before: the child can only make a build faster.
"""
from __future__ import annotations

from dataclasses import dataclass

from resetfx.reports.outputs import OutputDir

__all__ = ["Recorded", "SideResult", "side_stages", "start", "finish"]


class Recorded:
    """The part of an :class:`~resetfx.reports.outputs.OutputDir` the analysis and comparison use,
    keeping the bytes of each file (name -> bytes, in the order written) instead of writing them."""

    PNG_DPI = OutputDir.PNG_DPI
    save_rendered = OutputDir.save_rendered      # the same PNG encoding as the real folder's

    def __init__(self):
        self.files: dict[str, bytes] = {}

    def write_bytes(self, name: str, data: bytes) -> None:
        """Keep ``data`` as ``name``."""
        self.files[name] = bytes(data)

    def write_text(self, name: str, text: str) -> None:
        """Keep ``text`` (UTF-8, as the real folder writes it) as ``name``."""
        self.files[name] = text.encode("utf-8")

    def write_files(self, files: dict[str, str]) -> dict[str, str]:
        """Keep every ``name -> text`` of ``files``; returns ``files``."""
        for name, text in files.items():
            self.write_text(name, text)
        return files


@dataclass(frozen=True)
class SideResult:
    """What the child computed: the analysis and comparison results and their files by folder."""

    analysis: object
    compare: object
    files: dict


def side_stages(spec, design) -> SideResult:
    """In the child: the analysis and the comparison of ``design``, into :class:`Recorded` folders.

    Parameters
    ----------
    spec : Spec
        The design spec.
    design : resetfx.flow.pipeline.Design
        The built design.

    Returns
    -------
    SideResult
    """
    from resetfx.reports.analysis_report import analyse
    from resetfx.reports.compare_report import run_compare
    a, c = Recorded(), Recorded()
    an = analyse(spec, a)
    cmp = run_compare(spec, c, quiet=True, design=design)
    return SideResult(an, cmp, {"analysis": a.files, "compare": c.files})


def start(worker, spec, design):
    """Hand :func:`side_stages` to ``worker``'s child; returns the waiter (None without a child)."""
    if worker is None or not worker.active:
        return None
    return worker.call(side_stages, spec, design)


def finish(waiter, spec, design, out: OutputDir):
    """The analysis and comparison results, their files written into ``out`` (``analysis/``,
    ``compare/``): the child's, or computed here when there was no child or it failed.

    Returns
    -------
    tuple
        (AnalysisReport, CompareReport)
    """
    got = waiter() if waiter is not None else None
    if isinstance(got, SideResult):
        for folder, files in got.files.items():
            sub = out.sub(folder)
            for name, data in files.items():
                sub.write_bytes(name, data)
        return got.analysis, got.compare
    from resetfx.reports.analysis_report import analyse
    from resetfx.reports.compare_report import run_compare
    return analyse(spec, out.sub("analysis")), run_compare(spec, out.sub("compare"), quiet=True, design=design)
