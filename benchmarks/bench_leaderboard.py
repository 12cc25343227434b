"""Wall time of the default leaderboard against its target of 60 s on an idle 2-core machine.

The default leaderboard is every built-in policy (the fixed policies, the oracle, the zero
floor) and the shipped models on the six shipped suites: 402 episodes each of 10 s at 1 kHz,
about 56 million env-steps. It runs as ``astsmc-leaderboard`` does, with ``--jobs`` processes
(default: one per core, one torch and one BLAS thread each). Prints the wall time, env-steps/s,
the ratio wall time / 60 s (target <= 1.0) and, measured in the same run, the time of one
process (``--serial``) for the ratio of the two.

Run: ``python benchmarks/bench_leaderboard.py [--jobs N] [--serial]``.
"""

from __future__ import annotations

import argparse
import os
import time

from astsmc_eval import leaderboard
from astsmc_gym.suites import SUITES

TARGET_S = 60.0


def timed(policies: list[str], jobs: int) -> tuple[float, int]:
    """(wall time [s], env-steps) of the default suites with ``jobs`` processes."""
    t0 = time.perf_counter()
    rows = leaderboard.run(policies, list(SUITES), show_progress=False, jobs=jobs)
    return time.perf_counter() - t0, sum(r["env_steps"] for r in rows)


def main() -> None:
    """Run the default leaderboard and print its speed."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policies", nargs="+", default=leaderboard.default_policies())
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--serial", action="store_true", help="also time one process, for the ratio")
    args = p.parse_args()
    wall, steps = timed(args.policies, args.jobs)
    print(
        f"default leaderboard: {len(args.policies)} policies x {len(SUITES)} suites, {steps / 1e6:.1f} M env-steps, "
        f"{args.jobs} process(es)"
    )
    print(
        f"wall time {wall:.1f} s, {steps / wall / 1e6:.2f} M env-steps/s; ratio to the {TARGET_S:.0f} s target "
        f"{wall / TARGET_S:.2f} (target <= 1.0)"
    )
    if args.serial:
        one, _ = timed(args.policies, 1)
        print(f"one process: {one:.1f} s; speed-up of {args.jobs} processes {one / wall:.2f}x")


if __name__ == "__main__":
    main()
