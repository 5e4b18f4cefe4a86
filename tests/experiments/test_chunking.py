"""A study split into batches (experiments/chunking, paper.run_jobs): whole IRs per batch where they
fit, every batch within its room, every run in exactly one batch, and the same bits as one batch.

The paper's tables (145 runs of 7 IRs) need two batches under the memory budget: each IR's runs
stay together (dealt across both, the Table VI IRs' five runs each drained on 2-3 of 8 lanes)."""
import numpy as np
import pytest

from resetfx.core import budget
from resetfx.emulation import batch
from resetfx.emulation.batch import Job
from resetfx.emulation.config import Scenario
from resetfx.experiments import paper, paper_tables
from resetfx.experiments.chunking import chunk_jobs


def _check_partition(parts, n):
    got = np.sort(np.concatenate(parts))
    np.testing.assert_array_equal(got, np.arange(n))
    assert all(p.size for p in parts)


def test_the_papers_tables_keep_each_ir_in_one_batch():
    setup = paper.PaperSetup()
    jobs = paper_tables.table_jobs(setup)
    lens = [j.scenario.n_samples(setup.cfg.rate_hz) for j in jobs]
    room = int(budget.MEMORY_BUDGET_BYTES / 2) // budget.loop_batch_bytes(1, False)
    assert sum(lens) > room                               # one batch would not fit: two are needed
    parts = chunk_jobs([j.controller for j in jobs], lens, 2, room)
    assert len(parts) == 2
    _check_partition(parts, len(jobs))
    for p in parts:
        assert sum(lens[i] for i in p) <= room
    where = {}
    for k, p in enumerate(parts):
        for i in p:
            where.setdefault(id(jobs[i].controller), set()).add(k)
    assert len(where) == 7 and all(len(v) == 1 for v in where.values())


def test_an_ir_larger_than_a_batch_is_dealt_run_by_run():
    a, b = object(), object()
    ctrls = [a] * 6 + [b] * 2
    lens = [50, 40, 40, 30, 20, 10, 25, 25]          # a: 190 samples, b: 50; room 100
    parts = chunk_jobs(ctrls, lens, 2, 100)
    _check_partition(parts, len(ctrls))
    assert all(sum(lens[i] for i in p) <= 100 for p in parts)
    assert len([p for p in parts if {6, 7} <= set(p.tolist())]) == 1      # b fits whole: kept whole
    # a run longer than the room gets a batch of its own (run_batch then judges it)
    parts = chunk_jobs([a, a, a], [150, 30, 30], 1, 100)
    _check_partition(parts, 3)
    assert [p.tolist() for p in parts] == [[1, 2], [0]]


@pytest.mark.parametrize("seed", range(20))
def test_random_studies_are_partitioned_within_the_room(seed):
    rng = np.random.default_rng(seed)
    irs = [object() for _ in range(int(rng.integers(1, 8)))]
    n = int(rng.integers(1, 60))
    ctrls = [irs[int(rng.integers(0, len(irs)))] for _ in range(n)]
    lens = rng.integers(1, 1000, n).tolist()
    room = int(rng.integers(max(lens) // 2 + 1, 3 * sum(lens) // 2 + 2))
    parts = chunk_jobs(ctrls, lens, int(rng.integers(1, 4)), room)
    _check_partition(parts, n)
    for p in parts:
        assert sum(lens[i] for i in p) <= room or p.size == 1
    # an IR is split only when it does not fit into one batch's room
    for c in irs:
        holders = {k for k, p in enumerate(parts) for i in p if ctrls[i] is c}
        assert len(holders) <= 1 or sum(lens[i] for i in range(n) if ctrls[i] is c) > room


def test_a_chunked_study_gives_the_bits_of_one_batch(monkeypatch):
    setup = paper.PaperSetup()
    scen = [Scenario(amplitude_m=10e-6, freq_hz=f, noise_level=0.01, disturbance_level=0.1, seed=sd,
                     duration_s=0.05, t_ss_s=0.02) for f in (5.0, 20.0) for sd in (0, 1, 2)]
    jobs = [Job(setup.ir(s), sc) for sc in scen for s in (1, 2, 4)]
    whole = batch.run_batch(jobs, setup.cfg, parallel=False)
    total = sum(j.scenario.n_samples(setup.cfg.rate_hz) for j in jobs)
    # half the study per batch: each IR (a third) fits one, two do not: three batches of whole IRs
    monkeypatch.setattr(budget, "MEMORY_BUDGET_BYTES", budget.loop_batch_bytes(total, False))
    calls = []
    real = batch.run_batch
    monkeypatch.setattr(batch, "run_batch", lambda chunk, *a, **k: calls.append(chunk) or real(chunk, *a, **k))
    got = paper.run_jobs(jobs, setup.cfg, quiet=True, parallel=False)
    assert len(calls) == 3
    for chunk in calls:
        ids = {id(j.controller) for j in chunk}
        assert all(sum(1 for j in chunk if id(j.controller) == i) == 6 for i in ids)   # whole IRs
    np.testing.assert_array_equal(got.summary, whole.summary)
