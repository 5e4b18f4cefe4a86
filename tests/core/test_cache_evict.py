"""Eviction of unused cache entries (core/cache_evict and the caches that use it).

* the rule: an entry whose newest path is older than the age goes, whole (a folder and files);
  one recent path keeps it; nothing that is not an entry is touched;
* once a day: a second sweep within the interval looks at nothing, one a day later does;
* ``RESETFX_CACHE_MAX_AGE_DAYS``: ``0`` keeps everything, a bad value is one line and exit 2 from
  the CLI and, deep in a run, no eviction;
* the HDL work folder: a sealed build reused (``is_sealed``) is marked used and survives, an
  unused one and an old verified record go; temporary folders are not entries;
* the kernel cache's entries group a module with its markers and numba's files.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from resetfx.core import cache_evict
from resetfx.core.errors import SpecError
from resetfx.emulation import kernel_cache
from resetfx.toolchain import build_cache, hdl_work

SRC = Path(__file__).resolve().parents[2] / "src"
DAY = 86400.0


def _age(path: Path, days: float, now: float) -> None:
    t = now - days * DAY
    os.utime(path, (t, t))


def _entries_of(names):
    def entries(folder):
        return [cache_evict.Entry(n, tuple(folder / p for p in paths)) for n, paths in names.items()]
    return entries


@pytest.fixture(autouse=True)
def default_age(monkeypatch):
    monkeypatch.delenv(cache_evict.MAX_AGE_ENV, raising=False)


def test_an_entry_unused_for_longer_than_the_age_goes_whole(tmp_path):
    now = time.time()
    (tmp_path / "old_dir").mkdir()
    (tmp_path / "old_dir" / "model.so").write_bytes(b"x")
    (tmp_path / "old.json").write_text("{}")
    (tmp_path / "mixed_a").write_text("a")
    (tmp_path / "mixed_b").write_text("b")
    (tmp_path / "bystander").write_text("not an entry")
    for p in ("old_dir/model.so", "old_dir", "old.json", "mixed_a", "bystander"):
        _age(tmp_path / p, 40, now)
    _age(tmp_path / "mixed_b", 29, now)       # one path used within the month keeps the entry
    entries = _entries_of({"dir": ("old_dir", "old_dir/model.so"), "file": ("old.json",),
                           "mixed": ("mixed_a", "mixed_b"), "gone": ("never_there",)})
    res = cache_evict.sweep(tmp_path, entries, now=now)
    assert res.swept and res.removed == ("dir", "file") and res.kept == 1
    assert not (tmp_path / "old_dir").exists() and not (tmp_path / "old.json").exists()
    assert (tmp_path / "mixed_a").exists() and (tmp_path / "mixed_b").exists()
    assert (tmp_path / "bystander").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".evicted-")]


def test_a_folder_is_swept_at_most_once_a_day(tmp_path):
    now = time.time()
    (tmp_path / "a").write_text("a")
    entries = _entries_of({"a": ("a",)})
    assert cache_evict.sweep(tmp_path, entries, now=now).swept
    _age(tmp_path / "a", 40, now)
    assert not cache_evict.sweep(tmp_path, entries, now=now + 3600).swept       # an hour later
    assert (tmp_path / "a").exists()
    res = cache_evict.sweep(tmp_path, entries, now=now + 1.5 * DAY)            # the next day
    assert res.swept and res.removed == ("a",)


def test_a_process_sweeps_a_folder_once(tmp_path):
    (tmp_path / "a").write_text("a")
    entries = _entries_of({"a": ("a",)})
    assert cache_evict.sweep_once(tmp_path, entries).swept
    (tmp_path / cache_evict.STAMP).unlink()         # even with the day's stamp gone
    assert not cache_evict.sweep_once(tmp_path, entries).swept
    assert cache_evict.sweep(tmp_path, entries).swept


@pytest.mark.parametrize("value, removed", [("0", ()), ("45", ()), ("35", ("a",)), ("", ("a",))])
def test_the_age_comes_from_the_environment(tmp_path, monkeypatch, value, removed):
    now = time.time()
    (tmp_path / "a").write_text("a")
    _age(tmp_path / "a", 40, now)
    monkeypatch.setenv(cache_evict.MAX_AGE_ENV, value)
    res = cache_evict.sweep(tmp_path, _entries_of({"a": ("a",)}), now=now)
    assert res.removed == removed and (tmp_path / "a").exists() == (not removed)


@pytest.mark.parametrize("value", ["abc", "-1", "nan", "inf", "1e9"])
def test_a_bad_age_is_refused_and_evicts_nothing(tmp_path, monkeypatch, value):
    now = time.time()
    (tmp_path / "a").write_text("a")
    _age(tmp_path / "a", 400, now)
    monkeypatch.setenv(cache_evict.MAX_AGE_ENV, value)
    with pytest.raises(SpecError, match=cache_evict.MAX_AGE_ENV):
        cache_evict.max_age_days()
    assert not cache_evict.sweep(tmp_path, _entries_of({"a": ("a",)}), now=now).swept
    assert (tmp_path / "a").exists()


def test_the_cli_names_a_bad_age_in_one_line(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(SRC), **{cache_evict.MAX_AGE_ENV: "a month"})
    r = subprocess.run([sys.executable, "-m", "resetfx", "analyse", "-o", str(tmp_path / "out")], env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"resetfx: error: {cache_evict.MAX_AGE_ENV}: 'a month' is not an age in days "
        f"(allowed: a number from 0 (keep every entry) to 36500)"]
    assert not (tmp_path / "out").exists()


def _sealed_build(folder: Path, key: str) -> Path:
    folder.mkdir()
    (folder / "Vmodel").write_bytes(b"\x7fELF model")
    build_cache.seal(folder, key, ["Vmodel"])
    return folder


def test_the_hdl_cache_keeps_a_reused_build_and_removes_what_nobody_used(tmp_path):
    now = time.time()
    used = _sealed_build(tmp_path / "used_1234", "k1")
    unused = _sealed_build(tmp_path / "unused_5678", "k2")
    (tmp_path / "verified").mkdir()
    old_record = tmp_path / "verified" / ("a" * 64 + ".json")
    new_record = tmp_path / "verified" / ("b" * 64 + ".json")
    old_record.write_text("{}")
    new_record.write_text("{}")
    running = tmp_path / "run-abc"            # a run's temporary folder: not an entry
    running.mkdir()
    for p in (used / "Vmodel", used / build_cache.SEAL, used, unused / "Vmodel", unused / build_cache.SEAL, unused,
              old_record, running):
        _age(p, 40, now)
    names = [e.name for e in hdl_work.entries(tmp_path)]
    assert names == ["unused_5678", "used_1234", f"verified/{old_record.name}", f"verified/{new_record.name}"]
    assert build_cache.is_sealed(used, "k1")          # a reuse: marks the entry used
    res = cache_evict.sweep(tmp_path, hdl_work.entries, now=now)
    assert res.removed == ("unused_5678", f"verified/{old_record.name}") and res.kept == 2
    assert build_cache.is_sealed(used, "k1") and not unused.exists()
    assert new_record.exists() and not old_record.exists() and running.exists()


def test_the_hdl_work_folder_sweeps_on_a_process_first_use(tmp_path):
    old = _sealed_build(tmp_path / "old_9abc", "k")
    for p in (old / "Vmodel", old / build_cache.SEAL, old):
        _age(p, 40, time.time())
    script = f"from resetfx.toolchain import hdl_work; hdl_work.work_folder({str(tmp_path)!r})"
    r = subprocess.run([sys.executable, "-c", script], env=dict(os.environ, PYTHONPATH=str(SRC)),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert not old.exists() and (tmp_path / cache_evict.STAMP).exists()


def test_a_kernel_entry_is_its_module_markers_and_numbas_files(tmp_path):
    key = "resetfx_kernel_0123456789abcdef0123"
    files = [f"{key}.py", f"{key}.run.ok", f"{key}.used", f"__pycache__/{key}.run-87.py311.nbi",
             f"__pycache__/{key}.run-87.py311.1.nbc", f"__pycache__/{key}.cpython-311.pyc"]
    (tmp_path / "__pycache__").mkdir()
    for f in files:
        (tmp_path / f).write_text("x")
    (tmp_path / f".{key}.123.456.tmp").write_text("x")        # a write in progress: not an entry
    (tmp_path / "unrelated.txt").write_text("x")
    obj = _sealed_build((tmp_path / kernel_cache.CBATCH).mkdir() or tmp_path / kernel_cache.CBATCH / "abc123", "k")
    got = kernel_cache.entries(tmp_path)
    assert [e.name for e in got] == [key, f"{kernel_cache.CBATCH}/abc123"]
    assert sorted(str(p.relative_to(tmp_path)) for p in got[0].paths) == sorted(files)
    assert got[1].paths == (obj, obj / build_cache.SEAL)

