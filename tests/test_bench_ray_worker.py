"""``benchmarks/bench_ray_worker.py``: bad options are one line, and a SIGTERM while the sweep
runs stops the bench with status 130, its Ray, its plain process and its temporary folder gone."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "bench_ray_worker.py"


@pytest.mark.parametrize("argv", [["--rounds", "0"], ["--trials", "2"]])
def test_bad_options_are_one_line(argv):
    done = subprocess.run([sys.executable, str(BENCH), *argv], capture_output=True, text=True, check=False, timeout=120)
    last = done.stderr.splitlines()[-1]
    assert done.returncode == 2 and "--trials >= 3 (the first is left out) and --rounds >= 1 expected, got" in last, (
        done.stderr
    )


@pytest.mark.slow
def test_sigterm_in_the_first_round_stops_the_bench_and_leaves_nothing(stopped_at_first_trial, all_gone):
    pytest.importorskip("ray")
    argv = [sys.executable, str(BENCH), "--rounds", "2", "--trials", "8", "--episodes", "2"]
    status, stdout, stderr, procs, tmpdir = stopped_at_first_trial(argv)
    assert status == 130, stderr[-2000:]
    assert "stopped (Ctrl-C or SIGTERM) in round 1 of 2" in stdout, stdout
    assert "pooled over" not in stdout and "round 1:" not in stdout  # no round finished: nothing to pool
    all_gone(procs)  # Ray's processes and the plain process
    assert not list(tmpdir.glob("bench-ray-worker-*")), list(tmpdir.iterdir())
