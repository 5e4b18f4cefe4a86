"""The figure worker (reports/figure_worker): a figure drawn by the child process is the PNG (bytes)
and drawn record the parent draws itself, and the parent really did not draw it (its own drawing
is broken on purpose while it takes the child's); a child that fails leaves the figure to the
parent; RESETFX_FIGURE_WORKER=0 means no child."""
import os
import time
from types import SimpleNamespace

import numpy as np
import pytest

from resetfx.reports import figure_worker, plots
from resetfx.reports.outputs import OutputDir


def _steps():
    t = np.arange(400) / 2000.0
    traces = {s: SimpleNamespace(t_s=t, position_m=10e-6 * (1 - np.exp(-t * (20 + 5 * s)))) for s in (1, 2, 3, 4)}
    return SimpleNamespace(traces=traces, amplitude_m=10e-6, duration_s=0.2)


class _Sweep:
    """The part of a SweepResult plot_pseudo_sensitivity reads."""

    def __init__(self):
        self.noise_levels, self.sequences, self.shaping = (0.01, 0.03), (1, 4), False
        self.freqs_hz = np.geomspace(1, 200, 9)
        self.df_sensitivity = self.freqs_hz / (self.freqs_hz + 50.0)

    def value(self, key, s, lvl):
        return self.df_sensitivity * (1 + s * lvl) * (1e3 if key == "max_abs_dac_code" else 1.0)


class _OnlyHere(SimpleNamespace):
    """A result that cannot be unpickled in another process: the child fails on it."""

    def __getstate__(self):
        return {"pid": os.getpid(), "d": dict(self.__dict__)}

    def __setstate__(self, state):
        if state["pid"] != os.getpid():
            raise RuntimeError("not in the child")
        self.__dict__.update(state["d"])


def _png(folder, name):
    return (folder / name).read_bytes()


@pytest.fixture
def worker_on(monkeypatch):
    monkeypatch.delenv(figure_worker.ENV, raising=False)


@pytest.mark.parametrize("fn, res, name", [(plots.plot_steps, _steps(), "steps.png"),
                                           (plots.plot_pseudo_sensitivity, _Sweep(), "sweep.png")])
def test_the_child_draws_the_bytes_the_parent_draws(tmp_path, monkeypatch, worker_on, fn, res, name):
    alone = fn(res, OutputDir(tmp_path / "alone"), name)
    with figure_worker.figure_worker() as w:
        assert w.active
        figure_worker.prefetch(fn, res, name)
        (fut, _), = w._pending.values()
        fut.result(timeout=120)
        # the parent cannot draw now: what it writes is the child's
        monkeypatch.setattr(plots, "_save", lambda *a, **k: pytest.fail("the parent drew the figure"))
        got = fn(res, OutputDir(tmp_path / "child"), name)
    assert _png(tmp_path / "child", name) == _png(tmp_path / "alone", name)
    assert repr(got) == repr(alone)


def test_a_failing_child_leaves_the_figure_to_the_parent(tmp_path, worker_on):
    res = _OnlyHere(**vars(_steps()))
    alone = plots.plot_steps(res, OutputDir(tmp_path / "alone"))
    with figure_worker.figure_worker() as w:
        figure_worker.prefetch(plots.plot_steps, res, "steps.png")
        (fut, _), = w._pending.values()
        assert isinstance(fut.exception(timeout=120), Exception)       # the child failed on it
        got = plots.plot_steps(res, OutputDir(tmp_path / "fallback"))
        assert not w._pending
    assert _png(tmp_path / "fallback", "steps.png") == _png(tmp_path / "alone", "steps.png")
    assert repr(got) == repr(alone)


def test_a_figure_the_child_has_not_started_is_drawn_here(tmp_path, monkeypatch, worker_on):
    res = _steps()
    alone = plots.plot_steps(res, OutputDir(tmp_path / "alone"))
    drew = []
    real = plots._save
    monkeypatch.setattr(plots, "_save", lambda *a, **k: drew.append(1) or real(*a, **k))
    with figure_worker.figure_worker() as w:
        # every child busy, and the pool's call queue (children + 1 items) full
        busy = [w.call(time.sleep, 1) for _ in range(2 * figure_worker.WORKERS + 2)]
        figure_worker.prefetch(plots.plot_steps, res, "steps.png")
        got = plots.plot_steps(res, OutputDir(tmp_path / "here"))
        assert drew == [1] and not w._pending                  # not waited for: drawn here
        assert all(b is not None for b in busy)
    assert _png(tmp_path / "here", "steps.png") == _png(tmp_path / "alone", "steps.png")
    assert repr(got) == repr(alone)


def test_a_block_left_while_the_child_works_ends_the_child(worker_on):
    t0 = time.perf_counter()
    with figure_worker.figure_worker() as w:
        for _ in range(figure_worker.WORKERS):
            w.call(time.sleep, 60)
        procs = list(w._pool._processes.values())
    assert len(procs) == figure_worker.WORKERS
    assert time.perf_counter() - t0 < 30 and not any(p.is_alive() for p in procs)


def test_off_means_no_child(tmp_path, monkeypatch):
    monkeypatch.setenv(figure_worker.ENV, "0")
    with figure_worker.figure_worker() as w:
        assert not w.active
        figure_worker.prefetch(plots.plot_steps, _steps(), "steps.png")
        assert not w._pending
        plots.plot_steps(_steps(), OutputDir(tmp_path / "x"))
    assert (tmp_path / "x" / "steps.png").exists()
