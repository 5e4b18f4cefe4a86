"""The main job: `resetfx build` on the default and on every example, as a user runs it."""
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from resetfx.app.build import SECTION_TITLES

ROOT = Path(__file__).resolve().parents[2]
# free_mass_notch has its own test below (the same report checks, and the issue-12 points)
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("*.toml")
                  if p.stem != "free_mass_notch" and not p.stem.endswith("_measured"))  # measured tables are not specs
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src")}


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


def run_build(args, cwd):
    return subprocess.run([sys.executable, "-m", "resetfx", "build", *args], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=900)


def check_report(out: Path):
    md = (out / "report.md").read_text()
    for title in SECTION_TITLES:
        assert title in md, title
    html = (out / "report.html").read_text()
    for title in SECTION_TITLES:
        assert title in html
    v = json.loads((out / "verify" / "verify.json").read_text())
    assert v["ok"] is True
    # the portable testbench under Icarus is a row of its own (on by default; --no-icarus skips it)
    assert "Verilog (Icarus)" in {row["target"] for row in v["results"]}
    for row in v["results"]:
        # every family ran from power-up in its own simulation
        assert row["families"] and sum(f["n_samples"] for f in row["families"]) == row["n_samples"]
    # the linear region dominates the compared samples (a short row, Icarus's, is mostly edge cases)
    assert sum(r["n_unsaturated"] for r in v["results"]) >= 0.5 * sum(r["n_samples"] for r in v["results"])
    man = json.loads((out / "manifest.json").read_text())
    assert man["verified"] is True and len(man["ir_digest"]) == 16
    assert any(f.endswith(".c") for f in man["files"]) and any(f.endswith(".v") for f in man["files"])
    return html


def _build_example(spec, folder: Path):
    # no VHDL row here: GHDL runs a few hundred samples/s (its row: tests/verification/test_vhdl_target.py)
    args = ([] if spec is None else [str(spec)]) + ["-o", "out", "--samples-c", "200000", "--samples-verilog", "20000",
                                                    "--no-vhdl", "-q"]
    return run_build(args, folder)


@pytest.fixture(scope="module")
def default_build(tmp_path_factory):
    """The default build, once: its checks below and the browser's page (a build costs minutes)."""
    folder = tmp_path_factory.mktemp("default_build")
    return _build_example(None, folder), folder


@pytest.mark.tools
@pytest.mark.parametrize("spec", [None] + EXAMPLES, ids=["default"] + [p.stem for p in EXAMPLES])
def test_build_succeeds_and_report_is_complete(spec, tmp_path, request):
    if spec is None:
        r, tmp_path = request.getfixturevalue("default_build")
    else:
        r = _build_example(spec, tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "PASSED" in r.stdout and "Traceback" not in r.stderr
    check_report(tmp_path / "out")
    targets = {row["target"] for row in json.loads((tmp_path / "out" / "verify" / "verify.json").read_text())["results"]}
    assert "VHDL (GHDL)" not in targets
    files = json.loads((tmp_path / "out" / "manifest.json").read_text())["files"]
    # bundles are C and Verilog only (no VHDL bundle wrapper yet); run-time gains have a VHDL write port
    spec_text = "" if spec is None else spec.read_text()
    c_and_verilog_only = re.search(r"^bundle *=", spec_text, re.M) is not None
    assert any(f.endswith(".vhd") for f in files) is not c_and_verilog_only
    assert any(f.endswith("_ipin.vhd") for f in files) is not c_and_verilog_only


@pytest.mark.tools
def test_report_html_opens_in_headless_chromium_with_images(default_build, tmp_path):
    chromium = _chromium()
    if chromium is None:
        pytest.skip("Chromium not installed (apt-get install chromium; .ci/run installs it)")
    r, folder = default_build
    assert r.returncode == 0, r.stderr
    html = folder / "out" / "report.html"
    n_img = len(re.findall(r"<img ", html.read_text()))
    assert n_img >= 4
    dom = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                          "--disable-background-networking", "--disable-component-update", "--disable-sync",
                          f"--user-data-dir={tmp_path / 'chrome'}", "--virtual-time-budget=10000", "--dump-dom",
                          "--window-size=1280,900", html.as_uri()], capture_output=True, text=True, timeout=180)
    m = re.search(r'data-images-loaded="(\d+)/(\d+)"', dom.stdout)
    assert m, dom.stderr[-2000:]
    assert m.group(1) == m.group(2) == str(n_img)
    # at 1280 px no table is wider than the page (measured by the page: scrollWidth <= clientWidth)
    n_tables = int(re.search(r'data-tables="(\d+)"', dom.stdout).group(1))
    assert n_tables >= 5
    assert re.search(r'data-tables-too-wide="([^"]*)"', dom.stdout).group(1) == "none"
    # the summary comes first: the first table of the page is the at-a-glance one, with the verdict
    first_table = dom.stdout[dom.stdout.index("<table>"):dom.stdout.index("</table>")]
    assert "at a glance" in first_table and "PASSED" in first_table


@pytest.mark.tools
def test_free_mass_notch_builds_range_proven_and_its_step_settles(tmp_path):
    """Issue 12's 'done when': a free mass with a resonance, PI + lead + FORE + notch + low-pass:
    C and Verilog bit-exact, every register range-proven (no bound exceeded under attack, every
    register but the clamped integrator with a finite proven bound), and a step that settles."""
    r = run_build([str(ROOT / "examples" / "free_mass_notch.toml"), "-o", "out", "--samples-c", "100000",
                   "--samples-verilog", "20000", "--no-vhdl", "-q"], tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    out = tmp_path / "out"
    check_report(out)
    v = json.loads((out / "verify" / "verify.json").read_text())
    assert {x["target"] for x in v["results"]} >= {"C (gcc -O2)", "Verilog (Verilator)"}
    names = {c["register"] for c in v["range_checks"]}
    assert {"notch_x0", "notch_x1", "lp2_x0", "lp2_x1", "reset_x0"} <= names
    assert all(c["holds"] and c["bound_lsb"] > 0 for c in v["range_checks"])
    step = json.loads((out / "experiments" / "own_step.json").read_text())
    fixed = next(s for s in step if s["controller"].startswith("fixed"))
    assert fixed["settling_time_2pct_s"] < 0.15 and abs(fixed["tail_mean_error_pct"]) < 2.0
