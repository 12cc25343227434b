"""``benchmarks/bench_tune.py``: its paired verdict, the ``Stop`` that the benches on Ray share
(Ctrl-C or SIGTERM ends a run with a line, the summary over the finished units and status
130), a stopped run that keeps its finished rounds for ``pool_bench_tune.py``, and bad
options in one line.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "bench_tune.py"


@pytest.fixture(scope="module")
def bench(load_bench) -> ModuleType:
    return load_bench("bench_tune")


def _round(overhead: float) -> dict[str, float]:
    """One 2-worker round whose overhead against one process / 2 is ``overhead``."""
    serial = 200.0
    return {
        "sweep": serial / 2 * (1 + overhead),
        "serial": serial,
        "plain": 100.0,
        "trial_time": 190.0,
        "plain_trial_time": 190.0,
        "machine": 0.01,
        "wait": 1.0,
        "first_start": 2.0,
        "steal_serial": 0.0,
        "steal_ray": 0.0,
        "steal_plain": 0.0,
    }


@pytest.mark.parametrize(
    ("overheads", "want"),
    [((0.02, 0.03, 0.04), "PASS"), ((0.20, 0.21, 0.22), "FAIL"), ((0.0, 0.1, 0.2), "UNDECIDED")],
)
def test_the_paired_summary_returns_its_printed_verdict(bench, capsys, overheads, want):
    got = bench.paired_summary({2: [_round(x) for x in overheads]})
    assert got == want  # the verdict itself: main's --check compares it with "PASS"
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.startswith(f"{want}: overhead at 2 workers {sum(overheads) / 3:+.1%}")


def test_stop_counts_units_and_a_full_run_exits_0(bench, capsys):
    with bench.Stop("round", 2) as stop:
        stop.done()
        stop.done()
    assert (stop.finished, stop.status) == (2, 0) and capsys.readouterr().out == ""


def test_stop_ends_a_run_on_ctrl_c_or_sigterm_with_a_line_and_130(bench, capsys):
    old = signal.getsignal(signal.SIGTERM)
    with bench.Stop("block", 3) as stop:
        stop.done()
        raise KeyboardInterrupt
    assert stop.status == 130
    assert capsys.readouterr().out == (
        "stopped (Ctrl-C or SIGTERM) in block 2 of 3; the summary is over the 1 finished block(s)\n"
    )
    with bench.Stop("round", 2) as stop:
        os.kill(os.getpid(), signal.SIGTERM)  # raises Terminated here, inside the block
        stop.done()  # never reached
    assert (stop.finished, stop.status) == (0, 130)
    assert "in round 1 of 2; the summary is over the 0 finished round(s)" in capsys.readouterr().out
    assert signal.getsignal(signal.SIGTERM) == old  # the previous handler is back


def test_stop_lets_other_errors_through(bench):
    with pytest.raises(ValueError, match="boom"), bench.Stop("round", 1):
        raise ValueError("boom")


@pytest.mark.parametrize("bad", [["--repeats", "0"], ["--trials", "0"], ["--episodes", "0"]])
def test_bad_options_are_one_line_before_any_work(bad):
    p = subprocess.run([sys.executable, str(BENCH), *bad], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.splitlines()[-1].startswith("bench_tune.py: error: --trials, --repeats and --episodes >= 1")


@pytest.mark.slow
def test_a_run_stopped_after_its_first_round_summarises_it_and_the_pool_reads_it(
    stopped_after_line, short_tmpdir, tmp_path, load_bench
):
    pytest.importorskip("ray")
    argv = [sys.executable, str(BENCH), "--trials", "2", "--repeats", "3", "--workers", "2", "--episodes", "2"]
    status, out, stderr = stopped_after_line(argv, "  round 1, W=2:")  # SIGTERM in round 2
    assert status == 130, stderr[-2000:]
    assert "stopped (Ctrl-C or SIGTERM) in round 2 of 3; the summary is over the 1 finished round(s)" in out
    assert "min over 1 round(s) of each time:" in out and "overhead" in out.split("min over 1 round(s)")[1]
    log = tmp_path / "run.log"
    log.write_text(out)
    rounds = load_bench("pool_bench_tune").read_rounds(log)
    assert len(rounds) == 1
    assert not list(short_tmpdir.glob("bench-tune-*"))  # the run's temporary folder went with it
