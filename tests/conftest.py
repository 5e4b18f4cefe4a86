"""Shared test configuration.

Tests that need external tools (gcc, Verilator, Yosys, Chromium) are marked ``tools``.  Where the
tools are missing they skip locally; under ``RESETFX_REQUIRE_TOOLS=1`` (set by ``.ci/run``) *every*
skip is turned into a failure (whatever its marker), so CI cannot pass by silently skipping a proof.
"""
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))  # source checkout without install


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if os.environ.get("RESETFX_REQUIRE_TOOLS") == "1" and rep.skipped:
        rep.outcome = "failed"
        rep.longrepr = f"test skipped under RESETFX_REQUIRE_TOOLS=1 (CI must have every tool): {rep.longrepr}"


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    # a module-level skip (pytest.importorskip, pytest.skip(allow_module_level=True)) happens at
    # collection, not in a test's phases: under RESETFX_REQUIRE_TOOLS=1 it is a failure too
    outcome = yield
    rep = outcome.get_result()
    if os.environ.get("RESETFX_REQUIRE_TOOLS") == "1" and rep.skipped:
        rep.outcome = "failed"
        rep.longrepr = f"module skipped under RESETFX_REQUIRE_TOOLS=1 (CI must have every tool): {rep.longrepr}"
