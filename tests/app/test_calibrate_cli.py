"""``resetfx calibrate`` end to end on a small MEASURED file (two experiments, one unknown, one seed):
the files of docs/commands/calibrate.md, a calibrated spec that resetfx reads back with the
controller gain pinned, the IR digests of the firmware that ran, and one-line errors with exit
status 2 for bad input (in-process, ``cli.main``: each subprocess cost ~3 CPU-s of start-up; the
end-to-end run is the real subprocess, no traceback)."""
import json

import pytest

from resetfx.app import cli
from resetfx.experiments.calibrate_model import load_calibration
from resetfx.flow.spec import load_spec
from tests.app.conftest import run_resetfx

SMALL = """
[calibrate]
fit = { plant_gain = [0.5, 1.5] }
seeds = [0]
[[table]]
name = "V"
statistic = "max_dac"
sequences = [1, 3]
rows = [ { freq_hz = 20, amplitude_um = 20, noise_nm = 100, values = [1677, 22038] } ]
"""


def test_calibrate_end_to_end(tmp_path):
    m = tmp_path / "m.toml"
    m.write_text(SMALL)
    out = tmp_path / "cal"
    r = run_resetfx("calibrate", "builtin:paper", str(m), "-o", str(out), "--rounds", "1")
    assert r.returncode == 0, r.stderr
    assert "plant_gain = " in r.stdout and "within x1.5: V " in r.stdout
    for name in ("report.md", "calibration.toml", "calibrated_spec.toml", "cells.csv", "cells.json", "ratios.png"):
        assert (out / name).is_file(), name
    data = json.loads((out / "cells.json").read_text())
    g = data["fit"]["plant_gain"]["value"]
    # Table V at 20 Hz is 0.6x as printed: the fitted plant is weaker (more control input needed)
    assert 0.5 <= g < 0.9 and all(c["ratio"] > c["nominal_ratio"] for c in data["cells"])
    spec = load_spec(out / "calibrated_spec.toml")
    assert spec.plant.num[0] == pytest.approx(g) and spec.design.kp == pytest.approx(43.48, rel=1e-3)
    point, _ = load_calibration(out / "calibration.toml")
    assert point.get("plant_gain") == pytest.approx(g)
    # the firmware generate writes ran: sequence 1's committed IR (generated/picglp_seq1)
    assert data["setup"]["ir_digests"] == {"1": "46f60cbdf08a6028", "3": "a4945027ab9eb46c"}


def _main(capsys, *args):
    """(exit status, stderr) of ``resetfx ARGS`` run in-process."""
    capsys.readouterr()
    try:
        rc = cli.main(list(args))
    except SystemExit as exc:          # argparse's own usage errors
        rc = exc.code
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("extra, text", [
    (["--fit", "plant_gain=1.2,1.5"], "--fit.plant_gain: [1.2, 1.5] excludes the nominal value 1"),
    (["--fit", "wobble=0,1"], "--fit.wobble: unknown parameter"),
    (["--holdout-hz", "7"], "--holdout-hz: 7 Hz is not a frequency of the measured cells"),
])
def test_bad_options_are_one_line_exit_2(tmp_path, capsys, extra, text):
    m = tmp_path / "m.toml"
    m.write_text(SMALL)
    rc, err = _main(capsys, "calibrate", "builtin:paper", str(m), "-o", str(tmp_path / "o"), *extra)
    assert rc == 2 and text in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def test_bad_measured_file_is_one_line_exit_2(tmp_path, capsys):
    m = tmp_path / "m.toml"
    m.write_text(SMALL.replace("1677", "0"))
    rc, err = _main(capsys, "calibrate", "builtin:paper", str(m), "-o", str(tmp_path / "o"))
    assert rc == 2 and "table[0].rows[0].values[0].value" in err, err
    assert len(err.strip().splitlines()) == 1


def test_reproduce_refuses_a_bad_calibration_file_before_running(tmp_path, capsys):
    bad = tmp_path / "c.toml"
    bad.write_text("[calibration]\nplant_gian = 0.7\n")
    rc, err = _main(capsys, "reproduce", "--calibrated", str(bad), "-o", str(tmp_path / "o"))
    assert rc == 2 and "calibration.plant_gian: unknown parameter" in err, err
    assert not (tmp_path / "o").exists()
