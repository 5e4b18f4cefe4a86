"""The tool lines of ``resetfx --version`` and of a build's manifest (app/about.py): a program that is
the console script of an installed Python distribution is named by the distribution's metadata and
never run; any other program is run and its first line reported.

The truth is the metadata and the programs written here: a fake distribution ``fakewasm 1.2.3``
installing the console script ``fake-wasm``, a script that leaves a marker file when it runs (so
"not run" is observed, not assumed), and a plain program of the same name elsewhere.
"""
import importlib

import pytest

from resetfx.app import about

SCRIPT = "#!/bin/sh\ntouch '{marker}'\necho 'Fake Tool 9.9 (it ran)'\n"


def _fake_distribution(root, marker):
    """``root/site`` holds ``fakewasm-1.2.3.dist-info`` declaring the console script ``fake-wasm``
    installed as ``root/bin/fake-wasm`` (RECORD paths are relative to the site folder, as pip writes them)."""
    site, bin_dir = root / "site", root / "bin"
    info = site / "fakewasm-1.2.3.dist-info"
    info.mkdir(parents=True)
    bin_dir.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fakewasm\nVersion: 1.2.3\n")
    (info / "entry_points.txt").write_text("[console_scripts]\nfake-wasm = fakewasm:main\n")
    (info / "RECORD").write_text("../bin/fake-wasm,,\nfakewasm-1.2.3.dist-info/METADATA,,\n")
    script = bin_dir / "fake-wasm"
    script.write_text(SCRIPT.format(marker=marker))
    script.chmod(0o755)
    return site, script


@pytest.fixture
def fake(tmp_path, monkeypatch):
    marker = tmp_path / "ran"
    site, script = _fake_distribution(tmp_path, marker)
    monkeypatch.syspath_prepend(str(site))
    importlib.invalidate_caches()
    return script, marker


def test_a_wheels_console_script_is_named_by_its_metadata_and_not_run(fake, monkeypatch):
    script, marker = fake
    assert about.wheel_of(str(script)) == "fakewasm 1.2.3"
    monkeypatch.setenv("RESETFX_YOSYS", str(script))
    line = about.versions()["Yosys"]
    assert line == f"fakewasm 1.2.3 (PyPI wheel; {script})"
    assert not marker.exists(), "the wheel's program was run for its version"


def test_a_symlink_to_the_wheels_script_is_the_same_program(fake, tmp_path):
    script, _ = fake
    link = tmp_path / "fake-wasm"
    link.symlink_to(script)
    assert about.wheel_of(str(link)) == "fakewasm 1.2.3"


def _asked(prog, marker, monkeypatch):
    """``prog`` (a script leaving ``marker``) is no wheel's program: versions() runs it for its line."""
    prog.write_text(SCRIPT.format(marker=marker))
    prog.chmod(0o755)
    assert about.wheel_of(str(prog)) is None
    monkeypatch.setenv("RESETFX_YOSYS", str(prog))
    assert about.versions()["Yosys"] == f"Fake Tool 9.9 (it ran) ({prog})"
    assert marker.exists()


def test_a_program_of_the_same_name_elsewhere_is_run(fake, tmp_path, monkeypatch):
    """Same name as the wheel's console script, another file: not the wheel's program, so asked."""
    _, marker = fake
    (tmp_path / "elsewhere").mkdir()
    _asked(tmp_path / "elsewhere" / "fake-wasm", marker, monkeypatch)


def test_a_program_of_no_distribution_is_run(tmp_path, monkeypatch):
    _asked(tmp_path / "plain-tool", tmp_path / "ran", monkeypatch)
