"""Probe what a residual can do on top of ASTSMC, with a hand-written (not learned) agent.

The agent is bang-off: a = sign(e + lead * e_d) while that predicted error exceeds ``off``
deg, else 0 (per joint; e, e_d read from the agent's observation). It runs through
:class:`~astsmc_gym.residual.ResidualAgentPolicy` on validation episodes, on ASTSMC as
specified and on ASTSMC with its adaptation switched off (kappa = 0), and prints the RMS
[deg] and TV(u) [V/s] with the shared metric.

Run: ``python -m eval.residual_probe [--episodes 8] [--limit 3] [--off 3] [--lead 0.05]``.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.residual import ResidualAgentPolicy
from astsmc_gym.suites import VALIDATION_SUITE, load_suite
from baselines.smc import ASTSMC

__all__ = ["BangOff", "main"]


class BangOff:
    """a = sign(e + lead e_d) where |e + lead e_d| > off [deg], else 0."""

    def __init__(self, off: float, lead: float) -> None:
        self.off, self.lead = off, lead

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True) -> Any:
        """Action from the residual env's observation (e at 0-2 in 10 deg, e_d at 3-5 in 100 deg/s)."""
        predicted = obs[:, 0:3] * 10.0 + obs[:, 3:6] * 100.0 * self.lead
        return np.where(np.abs(predicted) > self.off, np.sign(predicted), 0.0).astype(np.float32), None


def main(argv: list[str] | None = None) -> None:
    """Print the probe's table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--limit", type=float, default=3.0, help="residual limit [V]")
    p.add_argument("--off", type=float, default=3.0, help="error below which the residual is off [deg]")
    p.add_argument("--lead", type=float, default=0.05, help="prediction horizon of the error [s]")
    args = p.parse_args(argv)
    suite = load_suite(VALIDATION_SUITE).head(args.episodes)

    def score(policy: Any) -> tuple[float, float]:
        r = rollout(policy, suite.scenario, suite.seeds)
        return float(metrics.rms_score(r.error).mean()), float(metrics.tv_rate(r.u, r.dt).mean())

    rows = []
    for kappa in (2.0, 0.0):
        residual = ResidualAgentPolicy(BangOff(args.off, args.lead), residual_limit=args.limit)
        residual.controller = ASTSMC(kappa=kappa)
        rows.append((f"ASTSMC (kappa {kappa:g})", *score(ASTSMC(kappa=kappa))))
        rows.append((f"ASTSMC (kappa {kappa:g}) + bang-off residual", *score(residual)))
    print(
        f"{suite.episodes} validation episodes; residual limit {args.limit} V, off {args.off} deg, lead {args.lead} s"
    )
    for name, rms, tv in rows:
        print(f"  {name:<42} RMS {rms:7.3f} deg   TV(u) {tv:8.1f} V/s")


if __name__ == "__main__":
    main()
