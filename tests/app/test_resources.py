"""In-range values must not exhaust the machine (issue 10, part 3).

Every size derived from input is checked against a budget of :mod:`resetfx.core.budget` before it is
allocated.  The CLI cases run in a subprocess under an address-space limit (``RLIMIT_AS``) and a
timeout: before the budgets, these inputs grew to tens of GB or ran for minutes, so under the limit
they ended in a MemoryError (exit 3) or the timeout, never in the one-line exit-2 refusal asserted
here.  A normal run under the same limit passes, so the limit is not what refuses them.
"""
from __future__ import annotations

import json
import math
import os
import re
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from resetfx.core import budget
from resetfx.verification import fuzz_check, fuzz_design, inputs, reproducer
from resetfx.emulation import batch, config
from resetfx.core.errors import SpecError

SRC = Path(__file__).resolve().parents[2] / "src"
#: numba/LLVM reserve 1-2 GB of address space at start; a default generate runs under 1.5 GB.
AS_LIMIT = 3 << 30
#: "refused within N seconds": a refusal happens while the spec loads, long before this.
TIMEOUT_S = 60


def _limited():
    resource.setrlimit(resource.RLIMIT_AS, (AS_LIMIT, AS_LIMIT))


def run_limited(args, cwd, timeout=TIMEOUT_S):
    env = dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "resetfx", *args], cwd=cwd, env=env, capture_output=True, text=True,
                       timeout=timeout, preexec_fn=_limited)
    return r, time.monotonic() - t0


def _spec(tmp_path, text):
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return str(p)


# (id, spec text or None, arguments after the spec, field, the limit the message must state)
CASES = [
    ("clock_rate_huge", "[loop]\nclock_hz = 1e10\nrate_hz = 2.5e9\n", ["generate"], "loop.rate_hz", str(budget.MAX_RATE_HZ)),
    ("rate_1e7", "[loop]\nclock_hz = 1e9\nrate_hz = 1e7\n", ["generate"], "loop.rate_hz", str(budget.MAX_RATE_HZ)),
    ("rate_just_over", "[loop]\nclock_hz = 4e7\nrate_hz = 4e5\n", ["build"], "loop.rate_hz", str(budget.MAX_RATE_HZ)),
    ("verify_samples_c_old_max", "[experiments]\nverify_samples_c = 1000000000\n", ["verify"],
     "experiments.verify_samples_c", str(budget.MAX_VERIFY_SAMPLES_C)),
    ("verify_samples_verilog_old_max", "[experiments]\nverify_samples_verilog = 100000000\n", ["verify"],
     "experiments.verify_samples_verilog", str(budget.MAX_VERIFY_SAMPLES_VERILOG)),
    ("samples_c_zero", None, ["verify", "--samples-c", "0"], "--samples-c", str(budget.MIN_VERIFY_SAMPLES)),
    ("samples_c_negative", None, ["verify", "--samples-c", "-5"], "--samples-c", str(budget.MIN_VERIFY_SAMPLES)),
    ("samples_c_huge", None, ["verify", "--samples-c", "1e13"], "--samples-c", str(budget.MAX_VERIFY_SAMPLES_C)),
    ("samples_c_not_a_number", None, ["verify", "--samples-c", "lots"], "--samples-c", str(budget.MAX_VERIFY_SAMPLES_C)),
    ("samples_verilog_zero", None, ["verify", "--samples-verilog", "0"], "--samples-verilog",
     str(budget.MIN_VERIFY_SAMPLES)),
    ("build_samples_c_huge", None, ["build", "--samples-c", "10000000000"], "--samples-c",
     str(budget.MAX_VERIFY_SAMPLES_C)),
    ("fuzz_samples_1e13", None, ["fuzz", "--samples", "1e13"], "fuzz --samples", str(budget.MAX_FUZZ_SAMPLES)),
    ("fuzz_samples_int", None, ["fuzz", "--samples", "10000000000000"], "fuzz --samples", str(budget.MAX_FUZZ_SAMPLES)),
    ("fuzz_samples_zero", None, ["fuzz", "--samples", "0"], "fuzz --samples", str(budget.MAX_FUZZ_SAMPLES)),
    ("fuzz_minutes_huge", None, ["fuzz", "--minutes", "1e9"], "fuzz --minutes", f"{budget.MAX_FUZZ_MINUTES:g}"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_over_budget_input_is_refused_in_one_line(tmp_path, case):
    _, spec_text, args, field, limit = case
    argv = [args[0]] + ([_spec(tmp_path, spec_text)] if spec_text else []) + ["-o", str(tmp_path / "out"), "-q"] + args[1:]
    r, secs = run_limited(argv, tmp_path)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"resetfx: error: {field}: "), lines[0]
    assert limit in lines[0], lines[0]
    # nothing was made: the check ran before the output folder and before any allocation
    assert not (tmp_path / "out").exists()
    assert secs < TIMEOUT_S


def test_replayed_reproducer_with_huge_n_samples_is_refused(tmp_path):
    # a complete reproducer as resetfx fuzz writes it, without an IR: a replay rebuilds the design
    # and would draw n_samples inputs; 10**13 must be refused before anything is allocated
    d = fuzz_design.random_design(np.random.default_rng([0, 0]), name="fz0")
    res = fuzz_check.FuzzResult(d, "mismatch", n_samples=500, failures={"c": "MISMATCH at sample 3"})
    doc = json.loads(json.dumps(reproducer.reproducer(res, seed=5, index=0)))
    doc.update(ir=None, input=None, n_samples=10 ** 13)
    rep = tmp_path / "fail.json"
    rep.write_text(json.dumps(doc))
    r, _ = run_limited(["fuzz", "--replay", str(rep)], tmp_path)
    assert r.returncode == 2, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
    assert re.fullmatch(rf"resetfx: error: n_samples: .* {budget.MAX_FUZZ_SAMPLES}\)\n", r.stderr), r.stderr


def test_a_normal_run_passes_under_the_same_limit(tmp_path):
    # the control: the limit leaves room for numba/LLVM, so the refusals above are the budgets'
    r, _ = run_limited(["generate", "-o", str(tmp_path / "out"), "-q", "--no-verilog"], tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / "out" / "manifest.json").is_file()


def test_the_largest_loop_rate_generates_within_the_limit(tmp_path):
    # the documented maximum rate must still run: its word-length search signals are capped
    spec = _spec(tmp_path, f"[loop]\nclock_hz = 1e8\nrate_hz = {budget.MAX_RATE_HZ:g}\n")
    r, _ = run_limited(["generate", spec, "-o", str(tmp_path / "out"), "-q", "--no-verilog"], tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    man = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert man["fs_hz"] == budget.MAX_RATE_HZ


@pytest.mark.parametrize("delay_s", [0.7, 4.0])    # inside the imports (C extensions), inside the run
def test_sigint_during_verify_exits_130_promptly(tmp_path, delay_s):
    env = dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-m", "resetfx", "verify", "-o", str(tmp_path / "out"), "-q"], cwd=tmp_path,
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(delay_s)   # inside imports, the word-length search or gcc: each must give way
        assert p.poll() is None, "verify finished before the signal; the test needs a longer run"
        p.send_signal(signal.SIGINT)
        # Python runs its signal handler between bytecodes: a numba compile in progress (C code; the
        # suite's first run of a clean checkout compiles cold) finishes before the interrupt lands
        _, err = p.communicate(timeout=180)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, err[-2000:]
    assert err.strip().splitlines()[-1] == "resetfx: interrupted", err[-2000:]
    assert "Traceback" not in err


_SWALLOWS = r"""
import argparse, sys, time
from resetfx.app import cli

def swallowing(args):
    try:
        print("running", file=sys.stderr, flush=True)   # inside: the signal may come before the sleep
        time.sleep(60)
    except KeyboardInterrupt:
        pass                # a library's broad fallback (except ImportError / BaseException) ate it
    time.sleep(60)          # ... and the run would go on for minutes
    return 0

class Parser:
    def parse_args(self, argv):
        return argparse.Namespace(command="swallow", func=swallowing, json=False, quiet=True)

cli.build_parser = Parser
cli.run()
"""


def _interrupted(script: str, timeout: float) -> tuple[int, str, float]:
    """Run ``script`` (a command under ``cli.run``), send SIGINT once it prints "running"; its
    status, stderr and the seconds from the signal to its end (killed after ``timeout``)."""
    env = dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        assert p.stderr.readline().strip() == "running"
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=timeout)
        waited = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode, err, waited


def test_sigint_swallowed_by_a_library_still_ends_the_run():
    # the interrupt is raised again until main handles it: a swallowed first KeyboardInterrupt
    # does not let the run go on
    rc, err, waited = _interrupted(_SWALLOWS, 30)
    assert rc == 130, err[-2000:]
    assert err.strip().splitlines()[-1] == "resetfx: interrupted"
    assert waited < 15        # the repeat (2 s), not the command's 60 s sleep


_UNRAISABLE = r"""
import argparse, sys, time
from resetfx.app import cli

class RaisesWhenCollected:
    def __init__(self, exc):
        self.exc = exc
    def __del__(self):
        raise self.exc      # what a callback from C does with an interrupt: Python cannot propagate it

def interrupted_in_a_callback(args):
    try:
        print("running", file=sys.stderr, flush=True)   # inside: the signal may come before the sleep
        time.sleep(60)
    except KeyboardInterrupt:
        RaisesWhenCollected(KeyboardInterrupt())         # the interrupt lands in a callback
        RaisesWhenCollected(ValueError("a real error"))  # any other error is still reported
    time.sleep(60)
    return 0

class Parser:
    def parse_args(self, argv):
        return argparse.Namespace(command="cb", func=interrupted_in_a_callback, json=False, quiet=True)

cli.build_parser = Parser
cli.run()
"""


def test_an_interrupt_inside_a_callback_prints_no_traceback():
    # llvmlite calls back into Python while numba compiles; an interrupt landing there was printed
    # as "Exception ignored in ...: Traceback ... KeyboardInterrupt" before "resetfx: interrupted"
    rc, err, _ = _interrupted(_UNRAISABLE, 60)
    assert rc == 130, err[-2000:]
    assert err.strip().splitlines()[-1] == "resetfx: interrupted"
    assert "KeyboardInterrupt" not in err, err
    assert "ValueError: a real error" in err, err       # not every unraisable error is dropped


# ---------------------------------------------------------------------------------------------
# The budget functions themselves
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("value", [0, -1, 10 ** 13, 1.5, math.nan, math.inf, True, "12", None])
def test_check_count_refuses(value):
    with pytest.raises(SpecError) as ei:
        budget.check_count("f", value, 100, 1)
    assert ei.value.field == "f" and ei.value.allowed == "1 .. 100"


@pytest.mark.parametrize("value,expected", [(1, 1), (100, 100), (1e2, 100), (np.int64(7), 7)])
def test_check_count_accepts(value, expected):
    n = budget.check_count("f", value, 100, 1)
    assert n == expected and type(n) is int


def test_budget_signals_unchanged_at_the_default_rate():
    # the committed generated/ firmware depends on these signals: the old rule was one second of
    # a 5 Hz sine at fs, random of half that length, then fixed steps
    fs = 20_000.0
    got = inputs.budget_signals(fs)
    rng = np.random.default_rng(0)
    n = int(fs)
    t = np.arange(n) / fs
    sine = np.round(50 * np.sin(2 * np.pi * 5.0 * t) + rng.normal(0, 1.0, n)).astype(np.int64)
    small = rng.integers(-20, 21, size=n // 2).astype(np.int64)
    np.testing.assert_array_equal(got["sine_5hz_noisy"], sine)
    np.testing.assert_array_equal(got["random_small"], small)
    assert len(got["steps"]) == 6000


def test_budget_signals_capped_above_the_budget():
    fs = budget.MAX_RATE_HZ
    f_sine, n = budget.budget_signal_plan(fs)
    assert n == budget.MAX_BUDGET_SIGNAL_SAMPLES
    # still the stated number of periods: the sine is raised, not cut
    assert n * f_sine / fs == pytest.approx(budget.BUDGET_SIGNAL_PERIODS)
    sig = inputs.budget_signals(fs)
    assert len(sig["sine_5hz_noisy"]) == n and len(sig["random_small"]) == n // 2
    # what is left after the raised sine is the unit noise alone: the sine kept its shape
    s = sig["sine_5hz_noisy"] - np.round(50 * np.sin(2 * np.pi * f_sine * np.arange(n) / fs))
    assert np.max(np.abs(s)) < 10


def test_loop_run_longer_than_the_budget_is_refused_before_allocation():
    sc = config.Scenario(freq_hz=1e-6)           # 3 periods of settling = 3e6 s
    with pytest.raises(SpecError) as ei:
        sc.n_samples(20_000.0)
    assert ei.value.field == "scenario.duration_s"
    assert str(budget.MAX_LOOP_SAMPLES) in str(ei.value)
    assert config.Scenario(freq_hz=10.0).n_samples(20_000.0) == 16_000   # 0.5 s settling + 0.3 s


def test_loop_batch_over_the_memory_budget_is_refused(monkeypatch):
    from resetfx.experiments.paper import PaperSetup
    setup = PaperSetup()
    ir = setup.ir(1)
    jobs = [batch.Job(ir, config.Scenario(reference="zero", duration_s=0.5, t_ss_s=0.0, seed=s)) for s in range(4)]
    need = budget.loop_batch_bytes(sum(j.scenario.n_samples(setup.cfg.rate_hz) for j in jobs), False)
    monkeypatch.setattr(budget, "MEMORY_BUDGET_BYTES", need - 1)
    with pytest.raises(SpecError) as ei:
        batch.run_batch(jobs, setup.cfg)
    assert ei.value.field == "loop.rate_hz" and "memory budget" in str(ei.value)
    # run_jobs splits such a batch into chunks that fit, with the same results
    from resetfx.experiments.paper import run_jobs
    chunked = run_jobs(jobs, setup.cfg, quiet=True, parallel=False)
    monkeypatch.setattr(budget, "MEMORY_BUDGET_BYTES", 1 << 30)
    whole = batch.run_batch(jobs, setup.cfg, parallel=False)
    np.testing.assert_array_equal(chunked.summary, whole.summary)


def test_verification_memory_estimate_refuses_large_designs():
    # within the sample cap, but a design with many states would need more than the memory budget
    n = budget.MAX_VERIFY_SAMPLES_C
    with pytest.raises(SpecError) as ei:
        budget.check_verify("experiments.verify_samples_c", n, n, 40)
    assert "memory budget" in str(ei.value)
    assert budget.check_verify("experiments.verify_samples_c", 1_000_000, n, 7) == 1_000_000


def test_fuzz_inputs_are_bounded():
    with pytest.raises(SpecError) as ei:
        inputs.make_input("mixed", budget.MAX_FUZZ_SAMPLES + 1, 14, 0)
    assert ei.value.field == "fuzz.samples"
    assert inputs.make_input("mixed", 1000, 14, 0).shape == (1000,)
