"""``benchmarks/bench_ray_pair.py``: each block runs the four sides in its own order, the goal's
figure it prints is the product of Ray's own factor and the machine's, a run stopped by SIGTERM
still summarizes the blocks it finished and shuts its Ray down, and bad options are one line."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "bench_ray_pair.py"
BLOCK = re.compile(
    r"^block (\d) \((\w+) (\w+) (\w+) (\w+)\): ray ([\d.]+) s, plain ([\d.]+) s, serial ([\d.]+) s, "
    r"idle [\d.]+ s; "
    r"goal's figure ([+-][\d.]+)% = Ray against plain ([+-][\d.]+)% x plain against serial / 2 ([+-][\d.]+)%;"
)


@pytest.mark.slow
def test_blocks_rotate_their_order_the_goals_figure_is_the_product_of_its_factors_and_a_stop_keeps_them(
    stopped_after_line,
):
    pytest.importorskip("ray")
    # 3 blocks asked for; SIGTERM once the second block's line is out, as `kill` stops a long run
    argv = [sys.executable, str(BENCH), "--blocks", "3", "--trials", "2", "--episodes", "2"]
    status, stdout, stderr = stopped_after_line(argv, "block 2 ")
    assert status == 130, stderr[-2000:]
    assert "stopped (Ctrl-C or SIGTERM) in block 3 of 3; the summary is over the 2 finished block(s)" in stdout, stdout
    rows = [m.groups() for m in map(BLOCK.match, stdout.splitlines()) if m]
    # the first two of 8 orders: cyclic shifts of (ray, plain, serial, idle)
    assert [r[:5] for r in rows] == [("1", "ray", "plain", "serial", "idle"), ("2", "plain", "serial", "idle", "ray")]
    for *_, ray, plain, serial, goal, own, machine in rows:
        ray, plain, serial = float(ray), float(plain), float(serial)
        assert ray > 0 and plain > 0 and serial > 0
        # the printed walls' figure, to their rounding (0.005 s) and the percentage's (0.05 %)
        low, high = (ray - 0.005) / ((serial + 0.005) / 2) - 1, (ray + 0.005) / ((serial - 0.005) / 2) - 1
        assert low - 0.0005 <= float(goal) / 100 <= high + 0.0005, (goal, ray, serial)
        # (1 + goal) = (1 + Ray's own) (1 + the machine's), to the print's rounding
        assert 1 + float(goal) / 100 == pytest.approx((1 + float(own) / 100) * (1 + float(machine) / 100), abs=0.01)
    assert "over 2 blocks" in stdout
    assert re.search(r"^(PASS|FAIL|UNDECIDED): the goal's figure in 2-trial blocks", stdout, re.M), stdout


@pytest.mark.parametrize("argv", [["--blocks", "1"], ["--trials", "0"]])
def test_bad_options_are_one_line(argv):
    done = subprocess.run([sys.executable, str(BENCH), *argv], capture_output=True, text=True, check=False, timeout=120)
    assert done.returncode == 2 and "must be at least 2, got --trials" in done.stderr.splitlines()[-1], done.stderr


@pytest.mark.slow
def test_sigterm_while_a_side_runs_on_ray_stops_the_run_and_shuts_ray_down(stopped_at_first_trial, all_gone):
    pytest.importorskip("ray")
    argv = [sys.executable, str(BENCH), "--blocks", "3", "--trials", "8", "--episodes", "2"]
    status, stdout, stderr, ray_procs, _ = stopped_at_first_trial(argv)  # block 1 runs its Ray side first
    assert status == 130, stderr[-2000:]
    assert "stopped (Ctrl-C or SIGTERM) in block 1 of 3; the summary is over the 0 finished block(s)" in stdout, stdout
    all_gone(ray_procs)
