"""``benchmarks/bench_sweep_start.py``: its two variants are what it says they are. The sweep as
``astsmc-tune`` runs it writes no TensorBoardX event files and imports no torch in the driver;
with Tune's automatic loggers on, it does both (the cost the bench measures)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "bench_sweep_start.py"
LINE = re.compile(
    r"^round (\d), (default|tensorboardx): driver CPU [\d.]+ s, first trial at [\d.]+ s, sweep [\d.]+ s; "
    r"torch in the driver (True|False) \(before the sweep (True|False)\); event files (True|False)$"
)


@pytest.mark.slow
def test_the_default_sweep_skips_tensorboardx_and_the_other_variant_does_not():
    pytest.importorskip("ray")
    pytest.importorskip("tensorboardX")
    done = subprocess.run(
        [sys.executable, str(BENCH), "--rounds", "1", "--trials", "2", "--episodes", "2"],
        capture_output=True,
        text=True,
        check=False,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    rows = [m.groups() for m in map(LINE.match, done.stdout.splitlines()) if m]
    # one round, the default first (each round starts two local Rays: the slow set's time)
    assert [(r, v) for r, v, *_ in rows] == [("1", "default"), ("1", "tensorboardx")]
    for _, variant, torch_after, torch_before, events in rows:
        assert torch_before == "False"  # a fresh process each
        expected = "True" if variant == "tensorboardx" else "False"
        assert torch_after == events == expected, (variant, done.stdout)
    assert "over 1 round(s)" in done.stdout and "driver CPU: " in done.stdout
    assert "(one round: no interval)" in done.stdout


def test_bad_options_are_one_line():
    done = subprocess.run(
        [sys.executable, str(BENCH), "--rounds", "0"], capture_output=True, text=True, check=False, timeout=120
    )
    assert done.returncode == 2 and ">= 1 expected, got 0, 4, 5" in done.stderr, done.stderr


@pytest.mark.slow
def test_sigterm_stops_the_running_child_its_ray_and_its_folder(stopped_at_first_trial, all_gone):
    pytest.importorskip("ray")
    pytest.importorskip("tensorboardX")
    argv = [sys.executable, str(BENCH), "--rounds", "2", "--trials", "4", "--episodes", "5"]
    status, stdout, stderr, procs, tmpdir = stopped_at_first_trial(argv)  # in the first child's sweep
    assert status == 130, stderr[-2000:]
    assert "stopped (Ctrl-C or SIGTERM) in round 1 of 2" in stdout, stdout
    assert "round(s), TensorBoardX" not in stdout  # no round finished: no differences to print
    all_gone(procs)  # the child, its Ray's processes
    assert not list(tmpdir.glob("bench-sweep-start-*")), list(tmpdir.iterdir())
