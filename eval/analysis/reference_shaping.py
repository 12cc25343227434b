"""Table 1's ASTSMC tracking a prefiltered reference: the rival a learned reference shaper must beat.

A residual "on the reference the ASTSMC tracks" (issue 17's reference shaping) hands the base a
reference of its choosing. The fixed form of that idea is a prefilter
(:class:`astsmc_baselines.shaping.ReferenceShaping`): the reference's jumps reach the ASTSMC
through a critically damped second-order filter of bandwidth omega [rad/s], so that a step no
longer leaves the error to decay at the surface's slow exp(-n t). This tool scores it for each
bandwidth in ``--omegas``, each gain factor in ``--scales`` (n, mu, eta -> s n, s mu, s eta, as
``astsmc-analysis gain-scales``) and each adaptation factor in ``--kappa-scales`` (kappa -> k
kappa), and the ASTSMC alone ("none"), on the first ``--episodes`` episodes of a validation suite
with its sensing and actuation as the leaderboard scores them: mean RMS [deg] and TV(u) [V/s],
and whether TV(u) is within the suite's budget.

Run: ``astsmc-analysis reference-shaping [--suite realistic-validation] [--episodes 16]
[--omegas 5 10 20 40] [--scales 1] [--kappa-scales 1]``.
"""

from __future__ import annotations

from typing import Any

from astsmc_baselines.shaping import ReferenceShaping
from astsmc_eval.analysis.gain_scales import FACTOR, budget_mark, scaled_astsmc, score_policy
from astsmc_eval.cli import Parser, bounded_float, positive_int, run
from astsmc_eval.tune import load_suites
from astsmc_gym.suites import Suite

__all__ = ["main", "score"]

PROG = "astsmc-analysis reference-shaping"
OMEGA = bounded_float(0.1, 500.0)  #: a prefilter bandwidth [rad/s]: 0.1 to half the 1 ms period's limit


def score(suite: Suite, omega: float | None, scale: float, kappa_scale: float) -> tuple[float, float]:
    """(mean RMS [deg], mean TV(u) [V/s]) on ``suite`` of Table 1's ASTSMC (n, mu, eta times
    ``scale``, kappa times ``kappa_scale``) behind a prefilter of bandwidth ``omega`` [rad/s]
    (None: no prefilter).
    """

    def policy(s: Suite) -> Any:
        base = scaled_astsmc(scale, kappa_scale, s.dt)
        return base if omega is None else ReferenceShaping(base, omega)

    return score_policy(suite, policy)


def parser() -> Parser:
    """The tool's command line."""
    p = Parser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--suite", default="realistic-validation", help="a validation suite (default realistic-validation)")
    p.add_argument("--episodes", type=positive_int, default=16, help="the suite's first N episodes (default 16)")
    p.add_argument("--omegas", type=OMEGA, nargs="+", default=[5.0, 10.0, 20.0, 40.0], help="bandwidths [rad/s]")
    p.add_argument("--scales", type=FACTOR, nargs="+", default=[1.0], help="factors on n, mu, eta (default 1)")
    p.add_argument("--kappa-scales", type=FACTOR, nargs="+", default=[1.0], help="factors on kappa (default 1)")
    return p


def body(args: Any) -> int:
    """Print one line per bandwidth and adaptation factor, after the base alone."""
    (suite,) = load_suites([args.suite], args.episodes)
    print(
        f"Table 1's ASTSMC behind a reference prefilter, on {suite.name} ({suite.episodes} episodes, "
        f"TV(u) budget {suite.tv_budget} V/s)"
    )
    print(
        f"{'omega [rad/s]':>13} {'n, mu, eta x':>13} {'kappa x':>8} {'RMS [deg]':>10} {'TV(u) [V/s]':>12}"
        "  within budget"
    )
    for scale in args.scales:
        for kappa_scale in args.kappa_scales:
            for omega in [None, *args.omegas]:
                rms, tv = score(suite, omega, scale, kappa_scale)
                name = "none" if omega is None else f"{omega:g}"
                print(f"{name:>13} {scale:13g} {kappa_scale:8g} {rms:10.3f} {tv:12.1f}  {budget_mark(suite, tv)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``astsmc-analysis reference-shaping``; returns the exit status (:mod:`astsmc_eval.cli`)."""
    return run(PROG, parser(), body, argv)


if __name__ == "__main__":
    raise SystemExit(main())
