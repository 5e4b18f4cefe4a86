"""The design cache (experiments/design_cache): a hit gives the design the search gives, to the bit
(checked against an uncached search); a changed spec, source digest or version misses (the search
runs again, counted); a corrupt, tampered, unreadable or foreign entry is ignored and rewritten; the
folder follows RESETFX_CACHE_DIR and RESETFX_DESIGN_CACHE=0 turns the cache off."""
import json
from dataclasses import replace

import pytest

from resetfx.experiments import design_cache, firmware
from resetfx.flow import pipeline
from resetfx.flow.spec import default_spec


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(design_cache.CACHE_ENV, str(tmp_path))
    monkeypatch.delenv(design_cache.DISABLE_ENV, raising=False)
    return tmp_path / "designs"


@pytest.fixture
def searches(monkeypatch):
    """Counts the word-length searches the pipeline runs (the real search, spied on)."""
    count = []
    real = pipeline.choose_policy

    def spy(*a, **k):
        count.append(1)
        return real(*a, **k)
    monkeypatch.setattr(pipeline, "choose_policy", spy)
    return count


SPEC = firmware.spec_in_sequence(default_spec(), 1, False)


@pytest.fixture(scope="module")
def truth():
    """The uncached design (the search run by the pipeline itself)."""
    return pipeline.design_from_spec(SPEC)


def _same(a, b):
    assert a.ir == b.ir and a.ir.digest() == b.ir.digest()
    assert a.policy == b.policy and a.sweep == b.sweep and a.spec == b.spec and a.dc == b.dc


def test_a_hit_is_the_searched_design_to_the_bit(cache, searches, truth):
    design_cache.cached_design(SPEC)                # the entry a search leaves (intact) is a hit below
    first = design_cache.cached_design(SPEC)
    assert len(searches) == 1 and len(list(cache.glob("*.json"))) == 1   # no second search
    _same(first, truth)
    assert len(truth.sweep) > 1                    # a real search: more than one word length tried


def test_a_changed_spec_source_or_version_misses(cache, searches, monkeypatch, truth):
    design_cache.cached_design(SPEC)
    assert len(searches) == 1
    looser = replace(SPEC, fixed_point=replace(SPEC.fixed_point, error_budget_counts=50.0))
    d = design_cache.cached_design(looser)
    assert len(searches) == 2 and d.policy.signal_bits < truth.policy.signal_bits
    monkeypatch.setattr(design_cache, "_SOURCE_DIGEST", ["another source tree"])
    design_cache.cached_design(SPEC)
    assert len(searches) == 3
    monkeypatch.setattr(design_cache, "VERSION", "99.0")
    design_cache.cached_design(SPEC)
    assert len(searches) == 4 and len(list(cache.glob("*.json"))) == 4


def _entry(cache):
    (path,) = cache.glob("*.json")
    return path, json.loads(path.read_text())


def _rewrite(path, doc, checksum=True):
    if checksum:
        doc["sha256"] = design_cache._checksum(doc["payload"])
    path.write_text(json.dumps(doc))


@pytest.mark.parametrize("damage", ["garbage", "truncated", "checksum", "word_bits", "rows", "key", "folder", "huge"])
def test_a_bad_entry_is_ignored_and_rebuilt(cache, searches, truth, damage):
    key = design_cache.entry_key(SPEC)
    cache.mkdir(parents=True)
    design_cache._write_entry(cache / f"{key}.json", key, truth)      # the entry a search leaves
    path, doc = _entry(cache)
    good = path.read_text()
    if damage == "garbage":
        path.write_bytes(b"\x00\xff not json")
    elif damage == "truncated":
        path.write_text(good[: len(good) // 2])
    elif damage == "checksum":                     # a flipped number, the checksum left as it was
        doc["payload"]["rows"][0]["max_dev_counts"] += 1.0
        _rewrite(path, doc, checksum=False)
    elif damage == "word_bits":                    # consistent checksum, but not what the search chose
        doc["payload"]["word_bits"] = 24
        _rewrite(path, doc)
    elif damage == "rows":                         # rows the search never makes (a word length skipped)
        del doc["payload"]["rows"][1]
        _rewrite(path, doc)
    elif damage == "key":                          # another search's entry under this name
        doc["payload"]["key"] = "0" * 64
        _rewrite(path, doc)
    elif damage == "folder":                       # unreadable: a folder where the file should be
        path.unlink()
        path.mkdir()
    elif damage == "huge":
        path.write_text(" " * (design_cache.MAX_ENTRY_BYTES + 10) + good)
    d = design_cache.cached_design(SPEC)
    assert len(searches) == 1                      # ignored: searched again
    _same(d, truth)
    if damage != "folder":
        assert path.read_text() == good            # and rewritten as the search left it
        design_cache.cached_design(SPEC)
        assert len(searches) == 1


def test_an_entry_must_be_a_search_that_stops_at_its_word_length(tmp_path):
    # the rule a search follows (the first word length within the budget): an entry whose rows
    # break it is refused even with a valid checksum
    good = [design_cache.SweepRow(16, 96, 3.0, 1.0, 0), design_cache.SweepRow(18, 108, 0.5, 0.1, 0)]
    payload = {"format": design_cache.FORMAT, "key": "k", "word_bits": 18,
               "rows": [r.__dict__ for r in good]}
    p = tmp_path / "e.json"
    p.write_text(json.dumps({"payload": payload, "sha256": design_cache._checksum(payload)}))
    assert design_cache._read_entry(p, "k", 1.0) == (18, tuple(good))
    assert design_cache._read_entry(p, "k", 0.1) is None        # the last row is not within budget
    assert design_cache._read_entry(p, "k", 5.0) is None        # an earlier row already was
    assert design_cache._read_entry(p, "other", 1.0) is None


def test_the_folder_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(design_cache.CACHE_ENV, str(tmp_path / "c"))
    monkeypatch.delenv(design_cache.DISABLE_ENV, raising=False)
    assert design_cache.cache_dir() == tmp_path / "c" / "designs"
    monkeypatch.setenv(design_cache.DISABLE_ENV, "0")
    assert design_cache.cache_dir() is None


def test_without_a_cache_the_pipeline_runs(monkeypatch, searches, truth):
    monkeypatch.setenv(design_cache.DISABLE_ENV, "off")
    _same(design_cache.cached_design(SPEC), truth)
    _same(design_cache.cached_design(SPEC), truth)
    assert len(searches) == 2
