"""Pool the paired rounds of several ``bench_tune.py`` runs, read from their printed output.

Each run of ``python benchmarks/bench_tune.py --repeats R --workers 2`` prints one line per
round with the round's times [s]: the Ray sweep (``sweep X s``), the same trials in one process
(``same trials in one process Y s``) and in two plain processes (``in 2 plain processes Z s``),
and the trials' own time in Ray's workers and in the plain processes. This script takes the
2-worker rounds of every log given, in order, and prints each round's overheads and their mean
with a 95 % Student t interval over all the rounds, with the bench's own verdict rule (``bench_tune.verdict``: PASS
when the whole interval of the overhead against one process / 2 lies below the 10 % goal, FAIL
when it lies above, UNDECIDED otherwise). Runs of the same command on the same machine are
samples of the same quantity; pooling them narrows the interval that one run's five rounds
leave wide when the machine's speed drifts between its phases (docs/speed.md).

Run: ``python benchmarks/pool_bench_tune.py LOG [LOG ...]`` (the dated logs are in
``docs/speed/``).
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
from pathlib import Path

import numpy as np
from bench_tune import GOAL, verdict

from astsmc_gym.metrics import ci95

ROUND = re.compile(
    r"^\s*round (?P<round>\d+), W=2: ray\.init [\d.]+ s, sweep (?P<sweep>[\d.]+) s, .*?"
    r"same trials in one process (?P<serial>[\d.]+) s .*?in 2 plain processes (?P<plain>[\d.]+) s; "
    r"the trials' own time (?P<own_ray>[\d.]+) s in Ray's workers, (?P<own_plain>[\d.]+) s in the plain processes"
)


def read_rounds(path: Path) -> list[dict[str, float]]:
    """The 2-worker rounds of one ``bench_tune.py`` log: each round's times [s].

    Raises:
        ValueError: the file cannot be read, or has no 2-worker round line, or a line that
            starts like a round line does not parse (one line, naming the file and line).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read it as a bench_tune.py log ({e})") from None
    rounds = []
    for n, line in enumerate(text.splitlines(), 1):
        if not re.match(r"^\s*round \d+, W=2:", line):
            continue
        m = ROUND.match(line)
        if m is None:
            raise ValueError(f"{path}:{n}: a round line of W=2 without its times: {line[:80]!r}...")
        rounds.append({k: float(v) for k, v in m.groupdict().items()})
    if not rounds:
        raise ValueError(f"{path}: no 'round N, W=2:' line (expected the output of bench_tune.py --workers 2)")
    return rounds


def summary(name: str, values: list[float]) -> tuple[float, float, str]:
    """``(mean, 95 % half-width, printed line)`` of per-round fractions."""
    mean, half, med = statistics.fmean(values), ci95(np.asarray(values)), statistics.median(values)
    return mean, half, f"{name}: {mean:+.1%} +- {half:.1%} (median {med:+.1%}) over {len(values)} rounds"


def main(argv: list[str] | None = None) -> int:
    """Print the pooled rounds; the exit status is 0 whatever the verdict (2 on bad input)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("logs", nargs="+", type=Path, help="outputs of bench_tune.py --workers 2")
    args = p.parse_args(argv)
    try:
        runs = [(log, read_rounds(log)) for log in args.logs]
    except ValueError as e:
        print(f"pool_bench_tune: {e}", file=sys.stderr)
        return 2
    over, plain, own = [], [], []
    for log, rounds in runs:
        cells = []
        for r in rounds:
            over.append(r["sweep"] / (r["serial"] / 2) - 1)
            plain.append(r["sweep"] / r["plain"] - 1)
            own.append(r["own_ray"] / r["own_plain"] - 1)
            cells.append(f"{over[-1]:+.1%}")
        print(f"{log}: {len(rounds)} rounds, overhead against one process / 2: {' '.join(cells)}")
    mean, half, line = summary("overhead at 2 workers against one process / 2 (the goal's)", over)
    print(line)
    print(summary("Ray against 2 plain processes", plain)[2])
    print(summary("the trials' own time, Ray's workers against the plain processes", own)[2])
    interval = f"{mean - half:+.1%} .. {mean + half:+.1%}"
    print(f"{verdict(mean, half)}: the pooled interval {interval} against the goal < {GOAL:.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
