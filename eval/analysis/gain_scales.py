"""Table 1's ASTSMC with fixed gain factors: the rival a learned gain schedule must beat.

The residual env's gain channel (``gain_range``, :mod:`astsmc_gym.residual`) multiplies the
ASTSMC's slope n and super-twisting gains mu, eta by G^g at each decision; a constant g is the
ASTSMC built with the scaled gains (bit for bit, tested). This tool scores those fixed
controllers, each gain factor s in ``--scales`` (n, mu, eta -> s n, s mu, s eta) with each
adaptation factor k in ``--kappa-scales`` (kappa -> k kappa; what the adaptation channel's
b <= 0 gives), on the first ``--episodes`` episodes of a validation suite, with its sensing and
actuation as the leaderboard scores them: mean RMS [deg] and TV(u) [V/s], and whether TV(u) is
within the suite's budget.

Run: ``astsmc-analysis gain-scales [--suite realistic-validation] [--episodes 16]
[--scales 1 2 4 8] [--kappa-scales 1 0.01]``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from astsmc_baselines.smc import ASTSMC, ASTSMC_GAINS
from astsmc_eval.cli import Parser, bounded_float, positive_int, run
from astsmc_eval.tune import evaluate, load_suites
from astsmc_gym.suites import Suite

__all__ = ["budget_mark", "main", "scaled_astsmc", "score", "score_policy"]

PROG = "astsmc-analysis gain-scales"


def scaled_astsmc(scale: float, kappa_scale: float, dt: float) -> ASTSMC:
    """Table 1's ASTSMC with n, mu, eta times ``scale`` and kappa times ``kappa_scale``."""
    g = {k: np.asarray(v, dtype=np.float64) * np.ones(3) for k, v in ASTSMC_GAINS.items()}
    return ASTSMC(n=g["n"] * scale, mu=g["mu"] * scale, eta=g["eta"] * scale, kappa=g["kappa"] * kappa_scale, dt=dt)


def score(suite: Suite, scale: float, kappa_scale: float) -> tuple[float, float]:
    """(mean RMS [deg], mean TV(u) [V/s]) of :func:`scaled_astsmc` on ``suite``."""
    return score_policy(suite, lambda s: scaled_astsmc(scale, kappa_scale, s.dt))


def score_policy(suite: Suite, policy: Callable[[Suite], Any]) -> tuple[float, float]:
    """(mean RMS [deg], mean TV(u) [V/s]) of ``policy(suite)`` on ``suite``, as
    :func:`astsmc_eval.tune.evaluate` scores it.
    """
    result = evaluate(policy, [suite])
    return result["rms_deg"][suite.name], result["tv_u"][suite.name]


def budget_mark(suite: Suite, tv_u: float) -> str:
    """The tables' "within budget" column for a mean TV(u) of ``tv_u`` [V/s]: yes, no or n/a."""
    return {None: "n/a", True: "yes", False: "no"}[suite.within_budget(tv_u)]


FACTOR = bounded_float(1e-3, 1e3)  #: a gain factor, from 1/1000 to 1000 times Table 1's


def parser() -> Parser:
    """The tool's command line."""
    p = Parser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--suite", default="realistic-validation", help="a validation suite (default realistic-validation)")
    p.add_argument("--episodes", type=positive_int, default=16, help="the suite's first N episodes (default 16)")
    p.add_argument("--scales", type=FACTOR, nargs="+", default=[1.0, 2.0, 4.0, 8.0], help="factors on n, mu, eta")
    p.add_argument("--kappa-scales", type=FACTOR, nargs="+", default=[1.0, 0.01], help="factors on kappa")
    return p


def body(args: Any) -> int:
    """Print one line per pair of factors."""
    (suite,) = load_suites([args.suite], args.episodes)
    print(
        f"Table 1's ASTSMC, gains scaled, on {suite.name} ({suite.episodes} episodes, "
        f"TV(u) budget {suite.tv_budget} V/s)"
    )
    print(f"{'n, mu, eta x':>13} {'kappa x':>8} {'RMS [deg]':>10} {'TV(u) [V/s]':>12}  within budget")
    for scale in args.scales:
        for kappa_scale in args.kappa_scales:
            rms, tv = score(suite, scale, kappa_scale)
            print(f"{scale:13g} {kappa_scale:8g} {rms:10.3f} {tv:12.1f}  {budget_mark(suite, tv)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``astsmc-analysis gain-scales``; returns the exit status (:mod:`astsmc_eval.cli`)."""
    return run(PROG, parser(), body, argv)


if __name__ == "__main__":
    raise SystemExit(main())
