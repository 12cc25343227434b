"""Paired comparison of policies on the same episodes: is a difference real, or a tie.

Every policy runs the same seeded episodes of one suite; for each policy after the first, the
per-episode difference of the shared metric (RMS over the joints [deg], and TV(u) [V/s]) to
the first is summarised by its mean, its 95 % interval (Student t on the paired differences,
:func:`astsmc_gym.metrics.paired`) and the number of episodes where it is better. An interval
that contains 0 means the two are statistically tied on these episodes.

Run: ``astsmc-analysis paired pid residual-sac sac-pure astsmc --suite randomized-test``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from astsmc_eval.cli import Parser, positive_int, run
from astsmc_eval.policies import make_policy, policy_label
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.suites import get_suite

__all__ = ["compare", "main"]

PROG = "astsmc-analysis paired"


def compare(specs: list[str], suite: str, episodes: int | None = None) -> list[dict[str, Any]]:
    """Each policy of ``specs`` after the first against the first, on ``suite`` (its first
    ``episodes``): one dict per policy with the paired RMS difference [deg] and TV(u)
    difference [V/s] (:class:`~astsmc_gym.metrics.Paired`), and both policies' means.
    """
    if len(specs) < 2:
        raise ValueError(f"policies: expected a reference and at least one other, got {specs}")
    s = get_suite(suite)
    if episodes is not None:
        s = s.head(min(episodes, s.episodes))
    env = s.env_settings  # as the leaderboard scores them: the suite's dt, u_max and sensing
    policies = [make_policy(p, dt=env["dt"], suite=s.name) for p in specs]  # fail on a bad spec before any run
    scores = []
    for policy in policies:
        r = rollout(policy, s.scenario, s.seeds, **env)
        scores.append((metrics.rms_score(r.error), metrics.tv_rate(r.u, r.dt).mean(axis=1)))
    (rms0, tv0), rows = scores[0], []
    for spec, (rms, tv) in zip(specs[1:], scores[1:], strict=True):
        rows.append(
            {
                "policy": policy_label(spec),
                "reference": policy_label(specs[0]),
                "suite": s.name,
                "rms_deg": float(np.mean(rms)),
                "reference_rms_deg": float(np.mean(rms0)),
                "rms": metrics.paired(rms0, rms),
                "tv": metrics.paired(tv0, tv),
            }
        )
    return rows


def parser() -> Parser:
    """The tool's command line."""
    p = Parser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument(
        "policies", nargs="+", help="the reference policy, then the others (specs as for astsmc-leaderboard)"
    )
    p.add_argument("--suite", default="randomized-test", help="suite name or file (default: randomized-test)")
    p.add_argument("--episodes", type=positive_int, help="the suite's first N episodes (default: all)")
    return p


def body(args: Any) -> int:
    """Print one line per policy."""
    rows = compare(args.policies, args.suite, args.episodes)
    first = rows[0]
    print(
        f"paired against {first['reference']} on {first['suite']} ({first['rms'].n} episodes); d = policy - reference"
    )
    print(f"  {first['reference']:<24} RMS {first['reference_rms_deg']:.3f} deg")
    for r in rows:
        d, tv = r["rms"], r["tv"]
        print(
            f"  {r['policy']:<24} RMS {r['rms_deg']:.3f} deg, d = {d.mean:+.3f} ± {d.ci95:.3f} deg, "
            f"better in {d.wins} of {d.n}; TV(u) d = {tv.mean:+.2f} ± {tv.ci95:.2f} V/s"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    """``astsmc-analysis paired``; returns the exit status (:mod:`astsmc_eval.cli`)."""
    return run(PROG, parser(), body, argv)


if __name__ == "__main__":
    raise SystemExit(main())
