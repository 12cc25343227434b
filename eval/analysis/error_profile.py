"""Where each policy's mean-square error comes from: the transient after a reference step, or
the offset left after it.

For each policy, on the validation suite by default (disjoint from the leaderboard's test
suites, so looking does not tune on the test), prints per joint the integral of the squared
error per episode [deg^2 s] split by the time since the reference last jumped
(:func:`astsmc_gym.metrics.squared_error_since_jump`), and the RMS [deg] it sums to.

Run: ``astsmc-analysis error-profile pid residual-sac [--suite randomized-validation] [--episodes 16]``.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from astsmc_eval.cli import Parser, positive_int, run
from astsmc_eval.policies import make_policy
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.suites import VALIDATION_SUITE, get_suite

__all__ = ["EDGES_S", "main", "profile"]

EDGES_S = np.array([0.0, 0.02, 0.05, 0.1, 0.3, 1.0])  #: bin edges of the time since a jump [s]


def profile(spec: str, suite: str, episodes: int) -> tuple[np.ndarray, np.ndarray]:
    """(mean over episodes of the binned integral ``(3, bins)`` [deg^2 s], RMS per joint [deg])."""
    s = get_suite(suite).head(episodes)
    env = s.env_settings  # as the leaderboard scores them
    r = rollout(make_policy(spec, dt=env["dt"], suite=s.name), s.scenario, s.seeds, record=True, **env)
    binned = metrics.squared_error_since_jump(r.error, r.theta_ref, r.dt, EDGES_S)
    return binned.mean(axis=0), metrics.rms(r.error).mean(axis=0)


PROG = "astsmc-analysis error-profile"


def parser() -> Parser:
    """The tool's command line."""
    p = Parser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("policies", nargs="+", help="policy specs, as for astsmc-leaderboard")
    p.add_argument("--suite", default=str(VALIDATION_SUITE), help="suite name or file (default: validation)")
    p.add_argument("--episodes", type=positive_int, default=16, help="the suite's first N episodes (default 16)")
    return p


def body(args: Any) -> int:
    """Print the table for each policy."""
    labels = [f"{a:g}-{b:g} s" for a, b in itertools.pairwise(EDGES_S)] + [f">= {EDGES_S[-1]:g} s"]
    print(f"integral of e^2 per episode [deg^2 s] by time since the reference's last jump; {args.episodes} episodes")
    print(f"{'policy':<16} {'joint':>5} " + " ".join(f"{h:>11}" for h in labels) + f" {'RMS [deg]':>10}")
    for spec in args.policies:
        binned, joint_rms = profile(spec, args.suite, args.episodes)
        for j in range(3):
            cells = " ".join(f"{v:11.2f}" for v in binned[j])
            print(f"{spec:<16} {j + 1:>5} {cells} {joint_rms[j]:10.3f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``astsmc-analysis error-profile``; returns the exit status (:mod:`astsmc_eval.cli`)."""
    return run(PROG, parser(), body, argv)


if __name__ == "__main__":
    raise SystemExit(main())
