"""Wall time of the default leaderboard against its target of 60 s on the project's machine.

The default leaderboard is every built-in policy (the fixed policies, the zero floor and the
shipped models) on the four shipped suites: 202 episodes each of 10 s at 1 kHz, about 18
million env-steps. Prints
the wall time, env-steps/s, and the ratio wall time / 60 s (target <= 1.0).

Run: ``python benchmarks/bench_leaderboard.py``.
"""

from __future__ import annotations

import argparse
import time

from astsmc_eval import leaderboard
from astsmc_gym.suites import SUITES

TARGET_S = 60.0


def main() -> None:
    """Run the default leaderboard once and print its speed."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policies", nargs="+", default=leaderboard.default_policies())
    args = p.parse_args()
    t0 = time.perf_counter()
    rows = leaderboard.run(args.policies, list(SUITES), show_progress=False)
    wall = time.perf_counter() - t0
    steps = sum(r["env_steps"] for r in rows)
    print(f"default leaderboard: {len(args.policies)} policies x {len(SUITES)} suites, {steps / 1e6:.1f} M env-steps")
    print(
        f"wall time {wall:.1f} s, {steps / wall / 1e6:.2f} M env-steps/s; ratio to the {TARGET_S:.0f} s target "
        f"{wall / TARGET_S:.2f} (target <= 1.0)"
    )


if __name__ == "__main__":
    main()
