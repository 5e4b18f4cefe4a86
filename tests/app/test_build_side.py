"""The build's stages in child processes (:mod:`resetfx.app.build_side`): the files come back as the
very bytes the output folder would have written, and a stage whose child fails runs in the parent.

* :class:`Recorded` keeps what ``write_text``, ``write_files``, a subfolder and a rendered figure
  would write, byte for byte (checked against a real :class:`OutputDir`);
* a stage handed to a real forked child returns its result and files, written by the parent
  through its own folder (so they are in the folder's record);
* a child that raises, and no child at all, give the same files: the parent runs the stage.
"""
from __future__ import annotations

import os

import pytest

from resetfx.app import build_side
from resetfx.reports.figure_worker import FigureWorker
from resetfx.reports.outputs import OutputDir


def _stage(out, text, fail_in_child=False):
    """A small stage: a text file, a subfolder's files and a figure."""
    if fail_in_child and os.environ.get("_RESETFX_TEST_PARENT") != str(os.getpid()):
        raise RuntimeError("the child fails on purpose")
    out.write_text("a.txt", text)
    out.sub("sub").write_files({"b.csv": "x,y\n1,2\n", "c.md": "# héllo\n"})
    from resetfx.reports.plots import pyplot
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(2, 1.5))
    ax.plot([0, 1, 2], [1, 0, 1])
    fig.set_dpi(out.PNG_DPI)
    fig.canvas.draw()
    out.save_rendered(fig, "sub/fig.png")
    plt.close(fig)
    return {"text": text, "pid": os.getpid()}


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and not p.name.startswith(".")}  # the folder marker is bookkeeping


def test_recorded_keeps_the_bytes_the_folder_would_write(tmp_path):
    rec = build_side.Recorded()
    _stage(rec, "one")
    real = OutputDir(tmp_path / "real")
    _stage(real, "one")
    assert rec.files == _files(tmp_path / "real")
    assert sorted(rec.files) == ["a.txt", "sub/b.csv", "sub/c.md", "sub/fig.png"]
    assert build_side.Recorded().finish() == [] and build_side.Recorded().path is None


def test_a_stage_runs_in_the_child_and_its_files_are_written_by_the_parent(tmp_path, monkeypatch):
    monkeypatch.setenv("_RESETFX_TEST_PARENT", str(os.getpid()))
    worker = FigureWorker()
    try:
        if not worker.active:
            pytest.skip("no fork here: the parent runs every stage (tested below)")
        out = OutputDir(tmp_path / "child")
        got = build_side.finish(build_side.start(worker, _stage, "two"), out.sub("s"))
        assert got["text"] == "two" and got["pid"] != os.getpid()          # it ran in the child
        # a child that fails: the parent runs the stage itself, with the same files
        out2 = OutputDir(tmp_path / "failed")
        again = build_side.finish(build_side.start(worker, _stage, "two", True), out2.sub("s"))
        assert again["pid"] == os.getpid()
    finally:
        worker.close()
    # no worker: the stage runs here when finished
    out3 = OutputDir(tmp_path / "none")
    alone = build_side.finish(build_side.start(None, _stage, "two"), out3.sub("s"))
    assert alone["pid"] == os.getpid()
    assert _files(tmp_path / "child") == _files(tmp_path / "failed") == _files(tmp_path / "none")
    # the parent wrote them through its folder: they are in its record of writes
    from resetfx.reports.outputs import MARKER
    recorded = {line.split()[-1] for line in (tmp_path / "child" / MARKER).read_text().splitlines()}
    assert {f"s/{k}" for k in ("a.txt", "sub/b.csv", "sub/c.md", "sub/fig.png")} <= recorded
