"""optimise-sequence: the paper's conclusion (lead before, lag after the reset element) comes out."""
import subprocess
import sys
from pathlib import Path

from resetfx.model.blocks import fore, lead, lowpass, pi
from resetfx.model.paper import PiCgLpDesign, paper_plant_ss
from resetfx.experiments.orderings import distinct_orderings, rank_orderings

SRC = str(Path(__file__).resolve().parents[2] / "src")


def test_four_distinct_orderings_are_the_papers_table_t1():
    parts = PiCgLpDesign(kp=43.48).parts()
    scores = rank_orderings(parts, paper_plant_ss())
    assert sorted(s.paper_number for s in scores) == [1, 2, 3, 4]
    assert scores[0].paper_number == 1      # Lead-Reset-Lag is best
    assert scores[-1].paper_number == 2     # Lag-Reset-Lead is worst
    assert scores[0].order == ("lead", "reset", "lag")


def test_orderings_of_three_linear_parts():
    parts = {"lead": lead(25, 600), "lag": pi(43.48, 10), "lp": lowpass(2000), "reset": fore(15.43)}
    orders = distinct_orderings(parts)
    assert len(orders) == 8 and len(set(orders)) == 8
    best = rank_orderings(parts, paper_plant_ss())[0]
    assert best.order.index("lead") < best.order.index("reset") < best.order.index("lag")


def test_cli_writes_ranking(tmp_path):
    r = subprocess.run([sys.executable, "-m", "resetfx", "optimise-sequence", "-o", str(tmp_path / "o")],
                       capture_output=True, text=True, env={"PYTHONPATH": SRC, "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert "best: Lead-Reset-Lag" in r.stdout
    assert (tmp_path / "o" / "orderings_l3.png").stat().st_size > 1000
