"""``--json`` on every subcommand: stdout is one strict JSON document, the content of the JSON file
the command wrote (or the summary it defines when it writes none), and nothing else.

The subcommands are enumerated from the parser itself, so a new one without a row below fails
here.  Each runs in-process (``cli.main``) on its cheapest real input; ``compare`` is the shared
session run of tests/app/conftest.py, checked in tests/app/test_cli.py (the file that pays for it)."""
import argparse
import json
import math
import re

import pytest

from resetfx.app import cli

STUDY = """[study]
name = "tiny"
[scenario]
amplitude_m = 10e-6
noise_level = 0.001
[grid]
"spec.controller.sequence" = [1]
"scenario.freq_hz" = [10.0]
"scenario.seed" = [0]
[outputs]
fields = ["s_pseudo", "max_abs_dac"]
formats = ["csv"]
"""
# a fixed policy (no word-length search) and no closed-loop experiments: the cheapest real build
# one unknown, one seed, one measured row (tests/app/test_calibrate_cli.py's SMALL, one cell)
MEASURED = """[calibrate]
fit = { plant_gain = [0.5, 1.5] }
seeds = [0]
[[table]]
name = "V"
statistic = "max_dac"
sequences = [1]
rows = [ { freq_hz = 20, amplitude_um = 20, noise_nm = 100, values = [1677] } ]
"""
NO_EXPERIMENTS = ("[fixed_point]\npolicy = \"default\"\n"
                  "[experiments]\nstep_response = false\nfloat_vs_fixed = false\nverilog = false\n")

# name -> (arguments after the name, with {out} and {tmp} to fill; the JSON files whose content
# stdout is; keyed: stdout is {stem: content})
CASES = {
    "analyse": (["-o", "{out}"], ["analysis.json"], False),
    "compare": None,                      # test_cli.test_compare_json_on_stdout_is_compare_json
    "init": (["{tmp}/s.toml"], [], False),
    "generate": (["-o", "{out}", "--no-vhdl"], ["manifest.json"], False),
    "verify": (["-o", "{out}", "--samples-c", "1000", "--no-verilog", "--no-icarus", "--no-vhdl"],
               ["verify.json"], False),
    "build": (["{tmp}/noexp.toml", "-o", "{out}", "--samples-c", "1000", "--no-icarus", "--no-vhdl"],
              ["manifest.json"], False),
    "optimise-sequence": (["-o", "{out}", "--harmonics", "3"], ["ranking.json"], True),
    "reproduce": (["-o", "{out}", "--fast", "--no-sweeps"], ["tables.json"], False),
    "sweep": (["-o", "{out}", "--freqs", "2"], ["sweep.json"], True),
    "step": (["-o", "{out}"], ["steps.json"], False),
    "float-vs-fixed": (["-o", "{out}", "--freqs", "100"], ["float_vs_fixed.json"], False),
    "study": (["{tmp}/tiny.toml", "-o", "{out}"], ["study.json"], False),
    "fuzz": (["-o", "{out}", "--designs", "1", "--samples", "200"], ["fuzz_summary.json"], False),
    "calibrate": (["builtin:paper", "{tmp}/measured.toml", "-o", "{out}", "--rounds", "1", "--no-holdout"],
                  ["cells.json"], False),
}


def _subcommands():
    ap = cli.build_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"{name} in the JSON output (not strict JSON)")
    return json.loads(text, parse_constant=refuse)


def expected_summary(out, files, keyed):
    docs = {f.rsplit(".", 1)[0]: strict_json((out / f).read_text()) for f in files}
    return docs if keyed or len(files) != 1 else next(iter(docs.values()))


def test_every_subcommand_has_a_row_and_the_option():
    names = _subcommands()
    assert set(names) == set(CASES), f"rows missing or stale: {set(names) ^ set(CASES)}"
    for name, p in names.items():
        assert any("--json" in a.option_strings and a.help for a in p._actions), name


@pytest.mark.parametrize("name", sorted(n for n, c in CASES.items() if c is not None))
def test_json_on_stdout_is_the_written_summary(name, tmp_path, capfd):
    args, files, keyed = CASES[name]
    (tmp_path / "noexp.toml").write_text(NO_EXPERIMENTS)
    (tmp_path / "tiny.toml").write_text(STUDY)
    (tmp_path / "measured.toml").write_text(MEASURED)
    out = tmp_path / "out"
    argv = [name, *(a.format(out=out, tmp=tmp_path) for a in args), "--json"]
    rc = cli.main(argv)
    cap = capfd.readouterr()
    assert rc == 0, cap.err[-3000:]
    doc = strict_json(cap.out)             # the whole of stdout is one document: nothing else was printed
    if name == "init":
        assert doc == {"spec": str(tmp_path / "s.toml"), "bytes": len((tmp_path / "s.toml").read_bytes())}
        return
    assert doc == expected_summary(out, files, keyed)
    assert "ETA" not in cap.err and "\r" not in cap.err        # no bar off a terminal
    if name == "optimise-sequence":
        # the console says what J is and where |L_3| is read (issue 16)
        assert "J is the mean" in cap.err and re.search(r"\|L_3\\?\| at [\d.]+ Hz \(band centre\)", cap.err)


def test_messages_go_to_stderr_and_a_breach_is_caught(tmp_path, capfd):
    # without -q the command's messages still appear, on stderr
    assert cli.main(["init", str(tmp_path / "a.toml"), "--json"]) == 0
    cap = capfd.readouterr()
    assert "wrote starter spec" in cap.err and "wrote starter spec" not in cap.out
    # the checks above can fail: a stray line on stdout, or a NaN, is refused by them
    with pytest.raises(json.JSONDecodeError):
        strict_json("wrote x\n" + cap.out)
    with pytest.raises(AssertionError):
        strict_json(json.dumps({"x": math.inf}))
    from resetfx.app.summary import dumps_strict
    with pytest.raises(ValueError):
        dumps_strict({"settling_time_2pct_s": math.inf})


def test_steps_json_writes_null_for_a_run_that_never_settled(tmp_path):
    from resetfx.reports.data_files import write_json
    from resetfx.reports.outputs import OutputDir
    p = write_json(OutputDir(tmp_path / "o"), "steps.json", {"rows": [{"settling_time_2pct_s": math.inf,
                                                                       "x": float("nan"), "y": 1.5}]})
    assert strict_json(p.read_text()) == {"rows": [{"settling_time_2pct_s": None, "x": None, "y": 1.5}]}
