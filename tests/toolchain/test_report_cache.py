"""The FPGA tools' cached results (toolchain/report_cache) are read as untrusted data: a kept
Yosys or nextpnr report is accepted only with exactly its dataclass's fields, each of the declared
type; the work folder is where the entry was found, never a path from the file.  Each damage below
is a miss (None), which makes the tool run again."""
from __future__ import annotations

import json
from dataclasses import asdict

import pytest

from resetfx.toolchain import report_cache
from resetfx.toolchain.nextpnr import TimingReport
from resetfx.toolchain.yosys import SynthReport

SYNTH = SynthReport(module="picglp_seq1", family="xc7", lut=812, ff=301, dsp=9, carry=120, bram=0,
                    cells_by_type={"LUT6": 400, "FDRE": 301}, longest_path_cells=31,
                    longest_path_method="ltp -noff", path_loops=0, seconds=3.25, workdir="/somewhere")
TIMING = TimingReport(module="picglp_seq1", part="LFE5U-25F", clock_mhz=40.0, fmax_mhz=44.12, seed=1,
                      cells={"LUT4": 1500, "MULT18X18D": 12}, utilisation={"TRELLIS_SLICE": [900, 12144]},
                      critical_path_ns=22.6, critical_logic_ns=10.1, critical_routing_ns=12.5,
                      critical_from="u0.acc_reg[3]", critical_to="u0.dac_q[15]", io_flow="registered", seconds=71.0,
                      workdir="/somewhere")


def _entry(tmp_path, rep, **change):
    data = {k: v for k, v in asdict(rep).items() if k != "cached"}
    data.update(change)
    for k in [k for k, v in change.items() if v is _DROP]:
        del data[k]
    path = tmp_path / "report.json"
    report_cache.write(path, data)
    return path


class _Drop:
    """The field is left out of the entry."""

    def __repr__(self):
        return "<left out>"


_DROP = _Drop()


@pytest.mark.parametrize("rep", [SYNTH, TIMING], ids=["yosys", "nextpnr"])
def test_a_written_report_reads_back_as_the_same_figures_in_this_folder(tmp_path, rep):
    path = _entry(tmp_path, rep, workdir="/etc")           # a folder named in the file is not used
    got = report_cache.read(path, type(rep), tmp_path)
    assert got.cached and got.workdir == str(tmp_path)
    assert {k: v for k, v in asdict(got).items() if k not in ("cached", "workdir")} == \
        {k: v for k, v in asdict(rep).items() if k not in ("cached", "workdir")}
    assert report_cache.read(_entry(tmp_path, rep, workdir=_DROP), type(rep), tmp_path) == got


@pytest.mark.parametrize("change", [
    {"lut": "812"}, {"lut": True}, {"lut": 812.0}, {"lut": None}, {"dsp": [9]},
    {"seconds": float("nan")}, {"seconds": float("inf")}, {"seconds": "3.25"},
    {"module": "a\nb"}, {"module": "x" * 513}, {"module": 7},
    {"cells_by_type": {"LUT6": "400"}}, {"cells_by_type": {"LUT6": 4.0}}, {"cells_by_type": [["LUT6", 400]]},
    {"cells_by_type": {"LUT\x1b[2J": 1}},
    {"lut": _DROP}, {"extra": 1}, {"cached": False},
], ids=lambda c: repr(c)[:40])
def test_a_damaged_yosys_report_is_a_miss(tmp_path, change):
    assert report_cache.read(_entry(tmp_path, SYNTH, **change), SynthReport, tmp_path) is None


@pytest.mark.parametrize("change", [{"utilisation": {"TRELLIS_SLICE": [900, "12144"]}},
                                    {"utilisation": {"TRELLIS_SLICE": 900}}, {"fmax_mhz": float("-inf")},
                                    {"critical_to": "\u2028"}, {"seed": False}])
def test_a_damaged_nextpnr_report_is_a_miss(tmp_path, change):
    assert report_cache.read(_entry(tmp_path, TIMING, **change), TimingReport, tmp_path) is None


@pytest.mark.parametrize("text", ["", "not json", "[1, 2]", "null", '"report"'])
def test_a_file_that_is_no_report_is_a_miss(tmp_path, text):
    (tmp_path / "report.json").write_text(text)
    assert report_cache.read(tmp_path / "report.json", SynthReport, tmp_path) is None


def test_an_oversized_entry_is_not_read_whole(tmp_path):
    path = _entry(tmp_path, SYNTH, cells_by_type={f"C{i}": i for i in range(8000)})
    assert path.stat().st_size > report_cache.MAX_BYTES
    assert report_cache.read(path, SynthReport, tmp_path) is None
    assert report_cache.read(tmp_path / "absent.json", SynthReport, tmp_path) is None


def test_the_entry_is_written_whole(tmp_path):
    path = _entry(tmp_path, SYNTH)
    assert json.loads(path.read_text())["lut"] == 812
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]        # no temporary file left
