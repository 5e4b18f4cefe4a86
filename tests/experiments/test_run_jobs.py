"""paper.run_jobs makes each distinct scenario's signals once and shares them between the jobs that
run it (the sequences of a table): the summaries are bit-identical to run_batch making every job's
signals itself, and the signals are made once per scenario (counted); with traces, every job keeps
its own arrays."""
import numpy as np

from resetfx.emulation import batch, signals
from resetfx.emulation.batch import Job
from resetfx.emulation.config import Scenario
from resetfx.experiments import paper


def _jobs(setup):
    scen = [Scenario(amplitude_m=10e-6, freq_hz=f, noise_level=0.01, disturbance_level=0.1, seed=sd,
                     duration_s=0.05, t_ss_s=0.02) for f in (5.0, 20.0) for sd in (0, 1)]
    return [Job(setup.ir(s), sc, tag=(s,)) for sc in scen for s in (1, 2, 4)], len(scen)


def test_shared_signals_give_the_same_bits_made_once_per_scenario(monkeypatch):
    setup = paper.PaperSetup()
    jobs, n_scen = _jobs(setup)
    truth = batch.run_batch(jobs, setup.cfg)                 # every job's signals made by run_batch
    made = []
    real = signals.make_signals
    monkeypatch.setattr(signals, "make_signals", lambda *a, **k: made.append(1) or real(*a, **k))
    got = paper.run_jobs(jobs, setup.cfg, quiet=True)
    assert len(made) == n_scen < len(jobs)
    np.testing.assert_array_equal(got.summary, truth.summary)
    assert np.any(got.summary != 0)


def test_with_traces_each_job_has_its_own_arrays():
    setup = paper.PaperSetup()
    jobs, _ = _jobs(setup)
    br = paper.run_jobs(jobs[:2], setup.cfg, quiet=True, record=True)   # one scenario, two sequences
    a, b = br.traces
    assert a.noise_m is not b.noise_m and np.array_equal(a.noise_m, b.noise_m)
