"""Paired comparison of policies on the same episodes: is a difference real, or a tie.

Every policy runs the same seeded episodes of one suite; for each policy after the first, the
per-episode difference of the shared metric (RMS over the joints [deg], and TV(u) [V/s]) to
the first is summarised by its mean, its 95 % interval (Student t on the paired differences,
:func:`astsmc_gym.metrics.paired`) and the number of episodes where it is better. An interval
that contains 0 means the two are statistically tied on these episodes.

With ``--by-reference`` the same comparison follows for the episodes of each reference kind
(``steps``, ``min-jerk``, ``sines``, ... : under a mixed scenario such as ``realistic``, the
spec each episode drew), each headed by its number of episodes and its share of the reference
policy's summed RMS: a kind whose episodes have a large RMS decides the suite's mean.

Run: ``astsmc-analysis paired pid residual-sac sac-pure astsmc --suite randomized-test``, or
``astsmc-analysis paired oracle dob-tuned pid-tuned --suite realistic-test --by-reference``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from astsmc_eval.cli import Parser, positive_int, run
from astsmc_eval.policies import make_policy, policy_label
from astsmc_gym import metrics
from astsmc_gym.evaluation import by_kind, rollout
from astsmc_gym.suites import get_suite

__all__ = ["compare", "main"]

PROG = "astsmc-analysis paired"


def compare(
    specs: list[str], suite: str, episodes: int | None = None, by_reference: bool = False
) -> list[dict[str, Any]]:
    """Each policy of ``specs`` after the first against the first, on ``suite`` (its first
    ``episodes``): one dict per policy with the paired RMS difference [deg] and TV(u)
    difference [V/s] (:class:`~astsmc_gym.metrics.Paired`), both policies' means, and
    ``reference_kind`` ``"all"``. With ``by_reference``, then the same for each reference kind
    in the order the suite's episodes first show it, its ``reference_kind`` that kind, and for
    every dict ``episodes`` (how many) and ``share``: the fraction of the reference policy's
    summed per-episode RMS that those episodes hold.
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
    groups = {"all": np.ones(len(r.kinds), dtype=bool)} | (by_kind(r.kinds) if by_reference else {})
    rms0, tv0 = scores[0]
    rows = []
    for kind, m in groups.items():
        for spec, (rms, tv) in zip(specs[1:], scores[1:], strict=True):
            rows.append(
                {
                    "policy": policy_label(spec),
                    "reference": policy_label(specs[0]),
                    "suite": s.name,
                    "reference_kind": kind,
                    "episodes": int(m.sum()),
                    "share": float(rms0[m].sum() / rms0.sum()) if rms0.sum() > 0 else float("nan"),
                    "rms_deg": float(np.mean(rms[m])),
                    "reference_rms_deg": float(np.mean(rms0[m])),
                    "rms": metrics.paired(rms0[m], rms[m]),
                    "tv": metrics.paired(tv0[m], tv[m]),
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
    p.add_argument(
        "--by-reference",
        action="store_true",
        help="also compare on the episodes of each reference kind (steps, min-jerk, sines, ...)",
    )
    return p


def body(args: Any) -> int:
    """Print one line per policy, for the whole suite, then (``--by-reference``) per kind."""
    rows = compare(args.policies, args.suite, args.episodes, args.by_reference)
    for kind in dict.fromkeys(r["reference_kind"] for r in rows):
        group = [r for r in rows if r["reference_kind"] == kind]
        first = group[0]
        if kind == "all":
            print(
                f"paired against {first['reference']} on {first['suite']} ({first['rms'].n} episodes); "
                "d = policy - reference"
            )
        else:
            print(
                f"reference kind {kind}: {first['episodes']} episodes, "
                f"{100 * first['share']:.1f} % of {first['reference']}'s summed RMS"
            )
        print(f"  {first['reference']:<24} RMS {first['reference_rms_deg']:.4f} deg")
        for r in group:
            d, tv = r["rms"], r["tv"]
            print(
                f"  {r['policy']:<24} RMS {r['rms_deg']:.4f} deg, d = {d.mean:+.4f} ± {d.ci95:.4f} deg, "
                f"better in {d.wins} of {d.n}; TV(u) d = {tv.mean:+.2f} ± {tv.ci95:.2f} V/s"
            )
    return 0


def main(argv: list[str] | None = None) -> int:
    """``astsmc-analysis paired``; returns the exit status (:mod:`astsmc_eval.cli`)."""
    return run(PROG, parser(), body, argv)


if __name__ == "__main__":
    raise SystemExit(main())
