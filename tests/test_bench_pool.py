"""``benchmarks/pool_bench_tune.py``: the rounds it reads from a bench_tune log are the printed
ones, its pooled figures follow from them, and a log that is not one fails in one line."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "docs" / "speed" / "bench_tune-2026-12-24-0143.log"


def test_rounds_are_the_printed_ones_and_pool_to_their_mean(capsys, load_bench):
    pool = load_bench("pool_bench_tune")
    lines = [line for line in LOG.read_text().splitlines() if line.lstrip().startswith("round ")]
    rounds = pool.read_rounds(LOG)
    assert len(rounds) == len(lines) == 5
    for line, r in zip(lines, rounds, strict=True):
        assert f"sweep {r['sweep']:.1f} s" in line and f"one process {r['serial']:.1f} s" in line
    assert pool.main([str(LOG), str(LOG)]) == 0
    out = capsys.readouterr().out
    mean = statistics.fmean(r["sweep"] / (r["serial"] / 2) - 1 for r in rounds)
    assert f"(the goal's): {mean:+.1%}" in out and "over 10 rounds" in out
    assert math.isfinite(mean)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("load average at start 1.0\n", "no 'round N, W=2:' line"),
        ("  round 1, W=2: ray.init 3.0 s, sweep nan s\n", r":1: a round line of W=2 without its times"),
        (b"\xff\xfe round", "cannot read it"),
    ],
)
def test_a_log_that_is_not_one_fails_in_one_line(text, message, tmp_path, capsys, load_bench):
    bad = tmp_path / "bad.log"
    bad.write_bytes(text if isinstance(text, bytes) else text.encode())
    assert load_bench("pool_bench_tune").main([str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and message in err and str(bad) in err
