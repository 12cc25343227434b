"""The leaderboard: every policy on every test suite, ranked by the shared RMS metric.

Run: ``astsmc-leaderboard [--policies P ...] [--suites S ...] [--episodes N] [--reference P]
[--out DIR]`` (or ``python -m astsmc_eval.leaderboard``). With no arguments: every built-in
policy (and the shipped residual model, when there is one) on every shipped suite. All episodes
of a suite run at once on the native vector env, with the suite's env settings (``dt``,
``u_max``, ``obs_noise``). Writes ``DIR/leaderboard.md``, ``DIR/leaderboard.csv`` (one flat line per row),
``DIR/leaderboard.json`` (a list of rows, per-episode values included), ``DIR/episodes.csv``
(one line per episode and row) and ``DIR/leaderboard.png`` (a bar chart with the 95 %
intervals) as one set: made in a temporary folder beside ``DIR`` and swapped in
(:func:`astsmc_eval.io.write_folder_atomic`), so that a reader sees the old set or the new
one, and an interrupted run (Ctrl-C, SIGTERM) or a full disk leaves the old set and no
temporary file. Only then ``--root-md`` writes ``LEADERBOARD.md`` and ``--readme`` the README's
headline table (each file atomically). Every output path, suite and policy spec is checked
before anything is evaluated: the suites' seeds must be test seeds
(:func:`astsmc_gym.suites.check_test_seeds`), their names distinct, the policies distinct
(their labels, :func:`astsmc_eval.policies.policy_labels`, are made unique). Text from the
user's files and arguments (suite names, labels, budget reasons, the command) is escaped in
the Markdown.

Each row: ``policy``, ``suite``, ``episodes``, ``rms_mean_deg`` (mean over episodes of the mean
over joints of the per-joint RMS), ``rms_ci95_deg`` (half-width, Student t; null for one
episode), ``rms_per_joint_deg``, ``rms_cvar10_deg`` (mean of the worst 10 % of episodes),
``failure_rate``, ``tv_u`` (total variation of u per second [V/s], mean over joints and
episodes), ``effort_rms_v``, ``iae_deg_s``, ``overshoot_pct`` and ``settling_time_s`` (over the
episodes whose reference is steps, those of a mixed suite included; null without one),
``wall_time_s``, ``env_steps``; the suite's env settings ``dt_s``, ``u_max_v``,
``obs_noise`` ([angle deg, rate deg/s]); the per-episode values ``seeds``, ``episode_rms_deg``,
``episode_tv_u`` [V/s] (mean over joints) and ``episode_reference`` (the kind of each
episode's reference: ``steps``, ``min-jerk``, ``sine`` or ``sines``); ``tv_budget`` [V/s] and ``budget_reason`` (the
suite's, null and "" without one) and ``within_budget`` (``tv_u <= tv_budget``; null without a
budget). Ranking (:func:`rank`) adds ``rank``, ``tied_with_above``, ``reference`` (the label of
the reference policy, or null), ``paired_vs_reference`` and ``gap_closed``.

Ranking, per suite: the rows within the suite's TV(u) budget (all rows when it has none) by
mean RMS, then the rows over it by mean RMS. A row whose paired 95 % interval against the row
ranked directly above it (in the same group) contains 0 is tied with it and shares its rank
(:func:`ties`); on a one-episode suite only an identical RMS ties. ``paired_vs_reference`` is
:func:`astsmc_gym.metrics.paired` of the reference's per-episode RMS against the row's (d =
row - reference, negative: better), null for the reference itself and on one-episode suites;
``gap_closed`` is (RMS_astsmc - RMS) / (RMS_astsmc - RMS_oracle) when the suite has both an
``astsmc`` and an ``oracle`` row (0: ASTSMC, 1: the oracle), else null.
"""

from __future__ import annotations

import csv
import enum
import io
import math
import os
import re
import shlex
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from astsmc_baselines.tuned_gains import TUNED_ROWS, shipped_gains
from astsmc_eval.cli import Parser, positive_int
from astsmc_eval.cli import run as cli_run
from astsmc_eval.io import (
    Terminated,
    check_block,
    check_swap_dir,
    check_writable,
    replace_block,
    sigterm_raises,
    write_atomic,
    write_folder_atomic,
    write_json_atomic,
    write_with,
)
from astsmc_eval.models import RL_EXTRA_HINT, rl_available, set_torch_threads
from astsmc_eval.policies import BUILTIN, make_policy, needs_rl, policy_label, policy_labels, shipped_models
from astsmc_gym import metrics
from astsmc_gym.evaluation import by_kind, rollout
from astsmc_gym.params import DT
from astsmc_gym.suites import SUITES, Suite, check_test_seeds, get_suite

__all__ = [
    "AUTO",
    "DEFAULT_REFERENCE",
    "HEADLINE_END",
    "HEADLINE_START",
    "OUTPUT_FILES",
    "default_policies",
    "episodes_csv",
    "evaluate",
    "gap_closed",
    "headline_block",
    "load_suites",
    "main",
    "paired_vs",
    "rank",
    "resolve_reference",
    "tied",
    "ties",
    "to_csv",
    "to_markdown",
    "write_outputs",
]

#: the README's generated headline table sits between these markers (``--readme``)
HEADLINE_START, HEADLINE_END = "<!-- leaderboard:start -->", "<!-- leaderboard:end -->"
#: the reference of the paired comparisons when none is named and it is among the policies
DEFAULT_REFERENCE = "astsmc"
#: the labels ``gap_closed`` measures between: 0 at the first, 1 at the second
GAP_FROM, GAP_TO = "astsmc", "oracle"
OVER_BUDGET = "over budget"  #: the mark of a row over its suite's TV(u) budget
#: the files of ``--out`` (leaderboard.png only with matplotlib); the folder may hold nothing else
OUTPUT_FILES = ("leaderboard.md", "leaderboard.json", "leaderboard.csv", "episodes.csv", "leaderboard.png")
#: the status of a run ended by SIGTERM (128 + 15, as a shell reports it); Ctrl-C gives 130
EXIT_TERMINATED = 128 + signal.SIGTERM


class _Auto(enum.Enum):
    AUTO = "auto"


#: ``run(reference=AUTO)``: :data:`DEFAULT_REFERENCE` when it is among the policies, else none
AUTO = _Auto.AUTO

COLUMNS = (
    "policy",
    "suite",
    "episodes",
    "rms_mean_deg",
    "rms_ci95_deg",
    "rms_per_joint_deg",
    "rms_cvar10_deg",
    "failure_rate",
    "tv_u",
    "effort_rms_v",
    "iae_deg_s",
    "overshoot_pct",
    "settling_time_s",
    "wall_time_s",
    "env_steps",
    "dt_s",
    "u_max_v",
    "obs_noise",
    "tv_budget",
    "budget_reason",
    "within_budget",
    "rank",
    "tied_with_above",
    "reference",
    "paired_vs_reference",
    "gap_closed",
)
#: the per-episode lists: in leaderboard.json and episodes.csv, not in leaderboard.csv
EPISODE_KEYS = ("seeds", "episode_rms_deg", "episode_tv_u", "episode_reference")


def _nan_to_none(x: float) -> float | None:
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else float(x)


def _nanmean_or_none(x: np.ndarray | None) -> float | None:
    """Mean of the finite entries, or None when there are none (e.g. no step references)."""
    return None if x is None or not np.isfinite(x).any() else float(np.nanmean(x))


def evaluate(policy_spec: str, suite: Suite, progress: Any = None, label: str | None = None) -> dict[str, Any]:
    """One leaderboard row: ``policy_spec`` on every episode of ``suite``, all at once, with
    the suite's env settings (the policy is built for the suite's ``dt``), labelled ``label``
    (default: :func:`astsmc_eval.policies.policy_label`). Not yet ranked: :func:`rank` adds the
    keys that compare rows.
    """
    env = suite.env_settings
    dt = env["dt"]
    policy = make_policy(policy_spec, dt=dt, suite=suite.name)
    if hasattr(policy, "reset"):
        policy.reset()
    t0 = time.perf_counter()
    r = rollout(policy, suite.scenario, suite.seeds, record=True, progress=progress, **env)
    wall = time.perf_counter() - t0
    per_episode = metrics.rms_score(r.error)
    tv = metrics.tv_rate(r.u, dt)  # (E, 3)
    steps = np.asarray(r.kinds) == "steps"  # the step episodes, a mixed suite's too
    overshoot, settle = metrics.step_response(r.theta[steps], r.theta_ref[steps], dt) if steps.any() else (None, None)
    tv_u = float(tv.mean())
    return {
        "policy": policy_label(policy_spec) if label is None else label,
        "suite": suite.name,
        "episodes": suite.episodes,
        "rms_mean_deg": float(per_episode.mean()),
        "rms_ci95_deg": _nan_to_none(metrics.ci95(per_episode)),
        "rms_per_joint_deg": [float(x) for x in metrics.rms(r.error).mean(axis=0)],
        "rms_cvar10_deg": metrics.cvar(per_episode, 0.1),
        "failure_rate": float(r.failed.mean()),
        "tv_u": tv_u,
        "effort_rms_v": float(metrics.effort_rms(r.u).mean()),
        "iae_deg_s": float(metrics.iae(r.error, dt).mean()),
        "overshoot_pct": _nanmean_or_none(overshoot),
        "settling_time_s": _nanmean_or_none(settle),
        "wall_time_s": wall,
        "env_steps": int(r.error.shape[1] * suite.episodes),
        "dt_s": float(dt),
        "u_max_v": float(env["u_max"]),
        "obs_noise": [float(x) for x in env["obs_noise"]],
        "tv_budget": suite.tv_budget,
        "budget_reason": suite.budget_reason,
        "within_budget": suite.within_budget(tv_u),
        "seeds": [int(s) for s in r.seeds],
        "episode_rms_deg": [float(x) for x in per_episode],
        "episode_tv_u": [float(x) for x in tv.mean(axis=1)],
        "episode_reference": list(r.kinds),
    }


def _episode_rms(row: dict[str, Any]) -> np.ndarray:
    return np.asarray(row["episode_rms_deg"], dtype=np.float64)


def _check_same_episodes(a: dict[str, Any], b: dict[str, Any]) -> None:
    if "seeds" in a and "seeds" in b and list(a["seeds"]) != list(b["seeds"]):
        raise ValueError(
            f"suite {a['suite']!r}: {a['policy']!r} and {b['policy']!r} ran on different seeds; "
            "a paired comparison needs the same episodes"
        )


def tied(above: dict[str, Any], row: dict[str, Any]) -> bool:
    """Whether ``row`` is tied with ``above`` (ranked directly above it): the 95 % interval of
    their paired per-episode RMS difference (:func:`astsmc_gym.metrics.paired`) contains 0;
    with one episode (no interval), whether the two RMS values are identical.
    """
    _check_same_episodes(above, row)
    d = metrics.paired(_episode_rms(above), _episode_rms(row))
    if d.n < 2 or math.isnan(d.ci95):
        return d.mean == 0.0
    return abs(d.mean) <= d.ci95


def ties(ranked: Sequence[dict[str, Any]]) -> list[tuple[int, bool]]:
    """``(rank, tied_with_above)`` of each row of one suite's ranked list.

    A row is compared (:func:`tied`) only with the row directly above it in its own group
    (within the TV(u) budget, or over it: the first row over the budget is never tied). A tied
    row shares the rank of the row above; any other row's rank is its position (1-based), so
    ranks read 1, =1, 3, ...
    """
    out: list[tuple[int, bool]] = []
    for i, row in enumerate(ranked):
        above = ranked[i - 1] if i else None
        same_group = above is not None and (above.get("within_budget") is False) == (row.get("within_budget") is False)
        is_tied = bool(same_group and tied(above, row))
        out.append((out[-1][0] if is_tied else i + 1, is_tied))
    return out


def paired_vs(reference: dict[str, Any], row: dict[str, Any]) -> dict[str, Any] | None:
    """The paired RMS comparison of ``row`` against the ``reference`` row on the same episodes,
    ``metrics.paired(reference, row)`` (d = row - reference [deg], negative: the row is better):
    ``{"reference", "mean_deg", "ci95_deg", "wins", "n"}``; None for the reference itself and
    for one episode.
    """
    if row is reference or row["policy"] == reference["policy"] or len(row["episode_rms_deg"]) < 2:
        return None
    _check_same_episodes(reference, row)
    d = metrics.paired(_episode_rms(reference), _episode_rms(row))
    return {
        "reference": reference["policy"],
        "mean_deg": d.mean,
        "ci95_deg": _nan_to_none(d.ci95),
        "wins": d.wins,
        "n": d.n,
    }


def gap_closed(rms: float, rms_from: float | None, rms_to: float | None) -> float | None:
    """The fraction of the gap from ``rms_from`` (ASTSMC's RMS) to ``rms_to`` (the oracle's)
    that a row of RMS ``rms`` closes: 0 at ASTSMC, 1 at the oracle; None when either is
    missing or they are equal.
    """
    if rms_from is None or rms_to is None or rms_from == rms_to:
        return None
    return float((rms_from - rms) / (rms_from - rms_to))


def rank(rows: list[dict[str, Any]], reference: str | None = None) -> list[dict[str, Any]]:
    """Rows grouped by suite (in first-seen order) and ranked within each: the rows within the
    suite's TV(u) budget by mean RMS, then the rows over it by mean RMS (a stable sort: equal
    RMS keeps the run's order). Returns copies with ``rank`` and ``tied_with_above``
    (:func:`ties`), ``reference`` and ``paired_vs_reference`` (:func:`paired_vs`, against the
    row labelled ``reference`` in the same suite) and ``gap_closed`` (:func:`gap_closed`).
    """
    out = []
    for suite in dict.fromkeys(r["suite"] for r in rows):
        group = sorted(
            (dict(r) for r in rows if r["suite"] == suite),
            key=lambda r: (r.get("within_budget") is False, r["rms_mean_deg"]),
        )
        by_label = {}
        for r in group:
            by_label.setdefault(r["policy"], r)
        ref = by_label.get(reference) if reference is not None else None
        rms_from, rms_to = (by_label[k]["rms_mean_deg"] if k in by_label else None for k in (GAP_FROM, GAP_TO))
        for r, (place, is_tied) in zip(group, ties(group), strict=True):
            r["rank"], r["tied_with_above"] = place, is_tied
            r["reference"] = None if ref is None else ref["policy"]
            r["paired_vs_reference"] = None if ref is None else paired_vs(ref, r)
            r["gap_closed"] = gap_closed(r["rms_mean_deg"], rms_from, rms_to)
        out += group
    return out


#: Markdown's inline punctuation, escaped with a backslash; <, > and & become entities
_MD_SPECIAL = re.compile(r"[\\`*_~\[\]|<>&]")
_HTML = {"<": "&lt;", ">": "&gt;", "&": "&amp;"}
#: line breaks and other control characters: a table row or a paragraph must stay one line
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def _md(text: Any) -> str:
    """``text`` (a suite name, a label, a reason: from a user's file or argument) as literal
    Markdown on one line: control characters and line breaks become spaces, ``|`` and the
    other inline punctuation are backslash-escaped and ``<``, ``>``, ``&`` become entities, so
    it can neither break a table nor open a link, code span or HTML tag.
    """
    return _MD_SPECIAL.sub(lambda m: _HTML.get(m[0], "\\" + m[0]), _CONTROL.sub(" ", str(text)))


def _md_code(text: str) -> str:
    """``text`` as one Markdown code span, shown literally: control characters written as
    escapes (a line break as backslash-n), fenced by more backticks than any run of them inside.
    """
    flat = _CONTROL.sub(lambda m: m[0].encode("unicode_escape").decode("ascii"), text)
    fence = "`" * (max((len(r) for r in re.findall(r"`+", flat)), default=0) + 1)
    pad = " " if flat.startswith("`") or flat.endswith("`") else ""
    return f"{fence}{pad}{flat}{pad}{fence}"


def _fmt(x: Any, digits: int = 3) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def _rank_cell(r: dict[str, Any], i: int) -> str:
    place = r.get("rank", i)
    return f"={place}" if r.get("tied_with_above") else str(place)


def _paired_cell(r: dict[str, Any]) -> str:
    d = r.get("paired_vs_reference")
    if d is None:
        return "reference" if r["policy"] == r.get("reference") else "n/a"
    ci = "" if d["ci95_deg"] is None else f" ± {d['ci95_deg']:.3f}"
    return f"{d['mean_deg']:+.3f}{ci} ({d['wins']}/{d['n']})"


def _over(r: dict[str, Any]) -> bool:
    return r.get("within_budget") is False


def to_markdown(rows: list[dict[str, Any]], command: str) -> str:
    """The ranked tables, one per suite, headed by the command that made them."""
    reference = next((_md(r["reference"]) for r in rows if r.get("reference")), None)
    out = [
        "# Leaderboard",
        "",
        f"Generated by {_md_code(command)}. RMS of the tracking error from the true state [deg]: mean over",
        "episodes of the mean over joints, with its 95 % confidence interval; CVaR10 is the mean of",
        "the worst 10 % of episodes; TV(u) the total variation of the voltage per second [V/s]; effort",
        "the RMS voltage [V]; overshoot [%] and 2 % settling time [s] are averaged over the steps",
        "of the episodes whose reference is steps (n/a on a suite without them).",
        "",
    ]
    if any(r.get("tv_budget") is not None for r in rows):
        out += [
            "A suite with a TV(u) budget ranks the rows within it first, then the rows over it (marked",
            f'"{OVER_BUDGET}"), each by RMS.',
        ]
    out += [
        'A rank written "=2" is a tie with the row ranked directly above (in the same budget group):',
        "the 95 % interval of their paired per-episode RMS difference (paired Student t on the same",
        "episodes) contains 0; on a one-episode suite only an identical RMS ties.",
    ]
    if reference is not None:
        out += [
            f"The column vs {reference} is d = RMS(policy) - RMS({reference}) [deg] on the same episodes",
            "(negative: better than the reference), mean ± 95 % interval of a paired Student t on the",
            "per-episode RMS, and (wins/n) the episodes where the policy is better; suites of several",
            "episodes only.",
        ]
    if any(r.get("gap_closed") is not None for r in rows):
        out += [
            f"Gap closed is (RMS({GAP_FROM}) - RMS) / (RMS({GAP_FROM}) - RMS({GAP_TO})): 0 is {GAP_FROM}, "
            f"1 the {GAP_TO}.",
        ]
    out.append("")
    for suite in dict.fromkeys(r["suite"] for r in rows):
        group = [r for r in rows if r["suite"] == suite]
        first = group[0]
        n = first["episodes"]
        budget = first.get("tv_budget")
        show_paired = any(r.get("paired_vs_reference") is not None for r in group)
        show_gap = any(r.get("gap_closed") is not None for r in group)
        extra = ([f"vs {reference} [deg]"] if show_paired else []) + (["gap closed"] if show_gap else [])
        title = f"## {_md(suite)} ({n} episode{'s' if n != 1 else ''}"
        out += [title + ("" if budget is None else f", TV(u) budget {budget:g} V/s") + ")", ""]
        if budget is not None:
            reason = first.get("budget_reason") or ""
            why = f"Why {budget:g} V/s: {_md(reason.rstrip('.'))}."
            out += [why if reason else f"TV(u) budget: {budget:g} V/s.", ""]
        out += [
            "| rank | policy | RMS [deg] | joint 1 | joint 2 | joint 3 | CVaR10 [deg] | failures | TV(u) [V/s] "
            "| effort [V] | overshoot [%] | settling [s] |" + "".join(f" {c} |" for c in extra),
            "|---|---|---|---|---|---|---|---|---|---|---|---|" + "---|" * len(extra),
        ]
        for i, r in enumerate(group, 1):
            ci = f" ± {r['rms_ci95_deg']:.3f}" if r["rms_ci95_deg"] is not None else ""
            j = r["rms_per_joint_deg"]
            tv = f"{r['tv_u']:.2f}" + (f" ({OVER_BUDGET})" if _over(r) else "")
            cells = ([_paired_cell(r)] if show_paired else []) + ([_fmt(r.get("gap_closed"), 2)] if show_gap else [])
            out.append(
                f"| {_rank_cell(r, i)} | {_md(r['policy'])} | {r['rms_mean_deg']:.3f}{ci} | {j[0]:.3f} | {j[1]:.3f} "
                f"| {j[2]:.3f} | {r['rms_cvar10_deg']:.3f} | {r['failure_rate']:.0%} | {tv} | {r['effort_rms_v']:.3f} "
                f"| {_fmt(r['overshoot_pct'], 1)} | {_fmt(r['settling_time_s'], 2)} |"
                + "".join(f" {c} |" for c in cells)
            )
        out.append("")
        out += _by_reference(group)
    return "\n".join(out)


def _by_reference(group: list[dict[str, Any]]) -> list[str]:
    """A suite's second table when its episodes' references are of several kinds (a mixed
    scenario such as ``realistic``): each row's mean RMS [deg] over the episodes of each kind,
    the rows in the suite's order; nothing for a suite of one kind (or rows without
    ``episode_reference``).
    """
    kinds = by_kind(group[0].get("episode_reference") or [])
    if len(kinds) < 2:
        return []
    out = [
        "RMS [deg] by the kind of each episode's reference: the mean over the episodes of that kind",
        "(their number in brackets); `astsmc-analysis paired --by-reference` gives the paired intervals.",
        "",
        "| rank | policy | " + " | ".join(f"{_md(k)} ({int(m.sum())}) [deg]" for k, m in kinds.items()) + " |",
        "|---|---|" + "---|" * len(kinds),
    ]
    for i, r in enumerate(group, 1):
        rms, mine = np.asarray(r["episode_rms_deg"]), by_kind(r["episode_reference"])
        # the board's 3 decimals: a regenerated board matches the committed one to 1 in the last digit
        cells = " | ".join(f"{rms[mine[k]].mean():.3f}" for k in kinds)
        out.append(f"| {_rank_cell(r, i)} | {_md(r['policy'])} | {cells} |")
    return [*out, ""]


def _headline_cell(r: dict[str, Any] | None) -> str:
    if r is None:
        return ""
    ci = r["rms_ci95_deg"]
    gap = r.get("gap_closed")
    return (
        ("=" if r.get("tied_with_above") else "")
        + f"{r['rms_mean_deg']:.3f}"
        + ("" if ci is None else f" ± {ci:.3f}")
        + ("" if gap is None else f" (gap {gap:.2f})")
        + (f" ({OVER_BUDGET})" if _over(r) else "")
    )


def headline_block(rows: list[dict[str, Any]]) -> str:
    """The README's headline table, between :data:`HEADLINE_START` and :data:`HEADLINE_END`:
    the mean RMS [deg] of each policy (rows) on each suite (columns, the suites of most
    episodes first), with its 95 % interval where a suite has several episodes, the gap closed
    where there is one, "=" before a value tied with the policy ranked directly above it on that
    suite, and a mark when over the suite's TV(u) budget; the policies in the order of the
    first column's ranking. A legend of the marks used follows the table.
    """
    episodes = {r["suite"]: r["episodes"] for r in rows}
    suites = sorted(episodes, key=lambda s: -episodes[s])  # stable: ties keep the run's order
    cell = {(r["policy"], r["suite"]): r for r in rows}
    order = list(dict.fromkeys([r["policy"] for r in rows if r["suite"] == suites[0]] + [r["policy"] for r in rows]))
    lines = [
        HEADLINE_START,
        "| policy | " + " | ".join(f"{_md(s)} [deg]" for s in suites) + " |",
        "|---|" + "---|" * len(suites),
    ]
    for p in order:
        lines.append(f"| {_md(p)} | " + " | ".join(_headline_cell(cell.get((p, s))) for s in suites) + " |")
    legend = []
    if any(r.get("tied_with_above") for r in rows):
        legend.append(
            '"=": tied with the policy ranked directly above it on that suite (their paired 95 % interval contains 0)'
        )
    if any(r.get("gap_closed") is not None for r in rows):
        legend.append(f"gap: the fraction of the gap from {GAP_FROM} (0) to the {GAP_TO} (1) closed")
    if any(_over(r) for r in rows):
        legend.append(f"{OVER_BUDGET}: over the suite's TV(u) budget, ranked after the policies within it")
    tuned = [p for p in order if p in TUNED_ROWS]
    if tuned:
        trials = sorted({int(shipped_gains(p)["trials"]) for p in tuned})
        legend.append(
            f"{', '.join(tuned)}: tuned by astsmc-tune with equal budgets, {'/'.join(map(str, trials))} trials per "
            "test suite on its validation twin (docs/tuning.md)"
        )
    if legend:
        lines += ["", "; ".join(legend) + "."]
    return "\n".join([*lines, HEADLINE_END])


def _csv_columns() -> list[str]:
    cols = [c for c in COLUMNS if c not in ("rms_per_joint_deg", "obs_noise", "paired_vs_reference")]
    cols[cols.index("rms_cvar10_deg") : cols.index("rms_cvar10_deg")] = [f"rms_joint{j}_deg" for j in (1, 2, 3)]
    cols[cols.index("tv_budget") : cols.index("tv_budget")] = ["obs_noise_angle_deg", "obs_noise_rate_deg_s"]
    i = cols.index("reference") + 1
    cols[i:i] = [f"vs_reference_{k}" for k in ("mean_deg", "ci95_deg", "wins", "n")]
    return cols


def to_csv(rows: list[dict[str, Any]]) -> str:
    """The rows as flat CSV: per-joint RMS in three columns, the measurement noise in two, the
    paired comparison in four (``vs_reference_*``); no per-episode lists (see :func:`episodes_csv`).
    """
    buf = io.StringIO()
    cols = _csv_columns()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    for r in rows:
        flat = {k: v for k, v in r.items() if k not in EPISODE_KEYS}
        flat.update({f"rms_joint{j + 1}_deg": r["rms_per_joint_deg"][j] for j in range(3)})
        noise = r.get("obs_noise") or (None, None)
        flat.update(obs_noise_angle_deg=noise[0], obs_noise_rate_deg_s=noise[1])
        d = r.get("paired_vs_reference") or {}
        flat.update({f"vs_reference_{k}": d.get(k) for k in ("mean_deg", "ci95_deg", "wins", "n")})
        w.writerow({k: "" if flat.get(k) is None else flat[k] for k in cols})
    return buf.getvalue()


def episodes_csv(rows: list[dict[str, Any]]) -> str:
    """One CSV line per episode and row: ``suite, policy, seed, reference, rms_deg,
    tv_u_v_per_s`` (``reference``: the kind of the episode's reference, e.g. ``steps``).
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["suite", "policy", "seed", "reference", "rms_deg", "tv_u_v_per_s"])
    for r in rows:
        per = zip(r["seeds"], r["episode_reference"], r["episode_rms_deg"], r["episode_tv_u"], strict=True)
        for seed, kind, rms, tv in per:
            w.writerow([r["suite"], r["policy"], seed, kind, repr(float(rms)), repr(float(tv))])
    return buf.getvalue()


def _plain(text: str) -> str:
    """``text`` shown as it is by matplotlib: one line, ``$`` escaped (no mathtext)."""
    return _CONTROL.sub(" ", text).replace("$", r"\$")


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Bar chart of the mean RMS with its 95 % interval, one panel per suite."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    suites = list(dict.fromkeys(r["suite"] for r in rows))
    fig, axes = plt.subplots(1, len(suites), figsize=(4.2 * len(suites), 3.8), squeeze=False)
    for ax, suite in zip(axes[0], suites, strict=True):
        group = [r for r in rows if r["suite"] == suite]
        names = [_plain(r["policy"]) for r in group]
        means = [r["rms_mean_deg"] for r in group]
        err = [r["rms_ci95_deg"] or 0.0 for r in group]
        ax.barh(names[::-1], means[::-1], xerr=err[::-1], color="tab:blue", alpha=0.8, capsize=3)
        ax.set_title(f"{_plain(suite)} ({group[0]['episodes']} ep.)")
        ax.set_xlabel("RMS tracking error [deg]")
        ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def resolve_reference(policies: Sequence[str], reference: str | Literal[_Auto.AUTO] | None = AUTO) -> str | None:
    """The reference spec of the paired comparisons: ``reference`` itself, which must be among
    ``policies``; with :data:`AUTO`, :data:`DEFAULT_REFERENCE` when it is among them, else None.

    Raises:
        ValueError: when ``reference`` is not among ``policies``.
    """
    if reference is AUTO:
        return DEFAULT_REFERENCE if DEFAULT_REFERENCE in policies else None
    if reference is not None and reference not in policies:
        raise ValueError(f"--reference: {reference!r} is not among the policies {list(policies)}; name one of them")
    return reference


def load_suites(suites: Sequence[str]) -> list[Suite]:
    """The suites named or given as files, checked for the leaderboard: every seed a test seed
    (:func:`astsmc_gym.suites.check_test_seeds`) and no two suites of one name.

    Raises:
        ValueError: one line naming the suite and its source (the name or file given).
    """
    loaded: list[Suite] = []
    source: dict[str, str] = {}
    for given in suites:
        suite = get_suite(given)
        where = f"--suites {str(given)!r}"
        check_test_seeds(suite.seeds, f"{where}: suite {suite.name!r}")
        if suite.name in source:
            raise ValueError(
                f"--suites: two suites are named {suite.name!r}: {source[suite.name]!r} and {str(given)!r}; "
                "expected each suite once, under its own name"
            )
        source[suite.name] = str(given)
        loaded.append(suite)
    return loaded


def run(
    policies: Sequence[str],
    suites: Sequence[str],
    episodes: int | None = None,
    dt: float | None = None,
    show_progress: bool = True,
    reference: str | Literal[_Auto.AUTO] | None = AUTO,
    jobs: int = 1,
) -> list[dict[str, Any]]:
    """Evaluate every policy on every suite; returns the ranked rows (:func:`rank`).

    Everything is checked before the first evaluation: the policies are distinct and their
    labels made unique (:func:`astsmc_eval.policies.policy_labels`), the reference is one of
    them, the suites load and pass :func:`load_suites`, and every policy spec builds (in
    parallel runs the models' while the workers start).

    Args:
        policies: policy specs.
        suites: suite names or files.
        episodes: use only the first N episodes of each suite.
        dt: control period [s] for every suite instead of each suite's own.
        show_progress: a progress bar on stderr.
        reference: the policy spec the paired comparisons are against (one of ``policies``,
            None for none; :data:`AUTO`: see :func:`resolve_reference`).
        jobs: processes that evaluate (policy, suite) pairs side by side, each with one torch
            thread; the rows do not depend on it (each pair is one deterministic rollout).
    """
    labels = policy_labels(policies)
    ref = resolve_reference(policies, reference)  # fail early, before any run
    loaded = load_suites(suites)
    if episodes is not None:
        loaded = [s.head(min(episodes, s.episodes)) for s in loaded]
    if dt is not None:
        loaded = [replace(s, dt=dt) for s in loaded]

    def validate(specs: Sequence[str]) -> None:  # fail early on a bad policy spec too
        for p in specs:
            make_policy(p, dt=loaded[0].dt if loaded else DT)

    pairs = [(p, suite, labels[p]) for suite in loaded for p in policies]
    parallel = jobs > 1 and len(pairs) > 1
    models = [p for p in policies if needs_rl(p)]
    validate([p for p in policies if p not in models] if parallel else policies)  # the cheap ones first
    total = sum(round(s.scenario.duration / s.dt) * s.episodes for s in loaded) * len(policies)
    bar = None
    if show_progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="env-step", unit_scale=True, desc="leaderboard", file=sys.stderr)
    rows: list[dict[str, Any]] = []
    try:
        if parallel:
            rows = _evaluate_in_processes(pairs, jobs, bar, lambda: validate(models))
        else:
            for p, suite, label in pairs:
                if bar is not None:
                    bar.set_postfix_str(f"{label} on {suite.name}")
                n = suite.episodes

                def progress(k: int, periods: int, n: int = n) -> None:
                    if bar is not None and (k % 100 == 0 or k == periods):  # the last partial hundred too
                        bar.update((k - (k - 1) // 100 * 100) * n)

                rows.append(evaluate(p, suite, progress=progress, label=label))
    finally:
        if bar is not None:
            bar.close()
    return rank(rows, None if ref is None else labels[ref])


def _worker_init() -> None:
    """A leaderboard worker: one torch thread and one BLAS thread (the workers share the cores;
    oversubscribed, the ensembles' numpy actors ran 2.5x slower).
    """
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)  # for the life of the worker
    if rl_available():
        set_torch_threads(1)


def _evaluate_in_processes(
    pairs: list[tuple[str, Suite, str]], jobs: int, bar: Any, validate: Any
) -> list[dict[str, Any]]:
    """:func:`evaluate` of every (policy, suite, label) triple in ``jobs`` fresh processes;
    rows in the order of ``pairs``. The learned policies go first (they take longest), which
    balances the workers. ``validate()`` (the model specs' check) runs in this process while
    the workers start: loading the models here costs seconds the workers need not wait for; a
    bad spec cancels the pending pairs and raises. The other specs were checked before the
    workers. Interrupted (Ctrl-C, SIGTERM), the workers are ended at once.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    order = sorted(range(len(pairs)), key=lambda i: not needs_rl(pairs[i][0]))
    out: list[dict[str, Any] | None] = [None] * len(pairs)
    ctx = multiprocessing.get_context("spawn")  # no forked copy of a parent's torch or numba state
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init) as pool:
        futures = {pool.submit(evaluate, pairs[i][0], pairs[i][1], None, pairs[i][2]): i for i in order}
        try:
            try:
                validate()
            except ValueError:
                for f in futures:
                    f.cancel()
                raise
            for done in as_completed(futures):
                i = futures[done]
                out[i] = done.result()
                if bar is not None:
                    bar.update(out[i]["env_steps"])
                    bar.set_postfix_str(f"{out[i]['policy']} on {out[i]['suite']}")
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM (astsmc_eval.io.Terminated): do not wait for the pairs
            for f in futures:
                f.cancel()
            for worker in list((getattr(pool, "_processes", None) or {}).values()):
                worker.terminate()
            raise
    return [r for r in out if r is not None]


def _write_set(rows: list[dict[str, Any]], folder: Path, md: str) -> None:
    """The output files into ``folder`` (the fresh folder of :func:`write_outputs`)."""
    write_json_atomic(folder / "leaderboard.json", rows)
    write_atomic(folder / "leaderboard.csv", to_csv(rows))
    write_atomic(folder / "episodes.csv", episodes_csv(rows))
    try:
        plot(rows, folder / "leaderboard.png")
    except ImportError:
        print(
            'astsmc-leaderboard: no leaderboard.png: matplotlib is missing (pip install "astsmc-gym[plot]")',
            file=sys.stderr,
        )
    write_atomic(folder / "leaderboard.md", md + "\n")


def write_outputs(rows: list[dict[str, Any]], out: Path, command: str, root_md: Path | None = None) -> None:
    """The output files (:data:`OUTPUT_FILES`) as one set, swapped in for the folder ``out``
    (:func:`astsmc_eval.io.write_folder_atomic`: the old set stays whole if writing fails or
    is interrupted); then, only once the set is in place, ``root_md`` (atomically).
    """
    md = to_markdown(rows, command)
    write_folder_atomic(out, lambda folder: _write_set(rows, folder, md))
    if root_md is not None:
        write_atomic(root_md, md + "\n")


def default_policies() -> list[str]:
    """Every built-in policy, and the shipped models when the ``rl`` extra is installed."""
    return [*BUILTIN, *(shipped_models() if rl_available() else ())]


def parser() -> Parser:
    """The command line of ``astsmc-leaderboard``."""
    p = Parser(prog="astsmc-leaderboard", description="Rank policies on the seeded test suites by RMS tracking error.")
    p.add_argument(
        "--policies",
        nargs="+",
        help=f"built-in names {list(BUILTIN)}, shipped models {list(shipped_models())}, sb3:PATH.zip[:ALGO], "
        "residual:PATH.zip, residual:PATH/ensemble.yml or module:attribute (default: the built-in ones and, "
        "with the rl extra, the shipped ones)",
    )
    p.add_argument(
        "--suites", "--suite", nargs="+", default=list(SUITES), help=f"suite names {list(SUITES)} or YAML/JSON paths"
    )
    p.add_argument("--episodes", type=int, help="use only the first N episodes of each suite")
    p.add_argument(
        "--reference",
        metavar="POLICY",
        help="the policy every row is compared with, paired on the same episodes; one of --policies "
        f"(default: {DEFAULT_REFERENCE} when it is among them, else none)",
    )
    p.add_argument("--out", default="out/leaderboard", help="output folder (default: out/leaderboard)")
    p.add_argument("--root-md", help="also write this Markdown file (e.g. LEADERBOARD.md)")
    p.add_argument("--readme", help="also rewrite the headline table between the leaderboard markers of this file")
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=os.cpu_count() or 1,
        help="processes evaluating side by side, one torch thread each (default: one per core); the numbers "
        "do not depend on it",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _inside(path: Path, folder: Path) -> bool:
    real, top = Path(os.path.realpath(path)), Path(os.path.realpath(folder))
    return real == top or top in real.parents


def check_paths(out: str, root_md: str | None, readme: str | None) -> Path:
    """Check every output path before anything is evaluated: ``out`` can be replaced as a
    whole (:func:`astsmc_eval.io.check_swap_dir`: it holds nothing but :data:`OUTPUT_FILES`),
    ``root_md`` can be written, ``readme`` has its headline block; neither file lies inside
    ``out`` (the swap would remove it) nor are they one file. Returns ``out`` as a path.

    Raises:
        ValueError: one line naming the option, the path and what was expected.
    """
    folder = check_swap_dir(out, "--out", OUTPUT_FILES)
    files = {}
    if root_md:
        files["--root-md"] = check_writable(root_md, "--root-md", "a Markdown file", is_file=True)
    if readme:
        files["--readme"] = check_block(readme, HEADLINE_START, HEADLINE_END, "--readme")
    for flag, path in files.items():
        if _inside(path, folder):
            raise ValueError(f"{flag}: {str(path)!r} lies inside --out {out!r}; expected a file outside it")
    if len(files) == 2 and os.path.realpath(files["--root-md"]) == os.path.realpath(files["--readme"]):
        raise ValueError(f"--root-md and --readme are the same file {root_md!r}; expected two files")
    return folder


def _main(args: Any) -> int:
    given = sys.argv[1:] if args.argv is None else list(args.argv)
    command = " ".join(["astsmc-leaderboard", *([shlex.join(given)] if given else [])])
    t0 = time.perf_counter()
    if args.episodes is not None and args.episodes < 1:
        raise ValueError(f"--episodes: expected a positive number, got {args.episodes}")
    out = check_paths(args.out, args.root_md, args.readme)  # before the runs
    policies = args.policies
    if policies is None:
        policies = default_policies()
        if not rl_available():
            print(
                f"astsmc-leaderboard: the shipped models {list(shipped_models())} need the rl extra, not ranked: "
                f"{RL_EXTRA_HINT}",
                file=sys.stderr,
            )
    reference = resolve_reference(policies, AUTO if args.reference is None else args.reference)
    if rl_available() and any(needs_rl(p) for p in policies):  # one torch thread: the machine may be shared
        set_torch_threads(1)
    rows = run(
        policies, args.suites, args.episodes, show_progress=not args.no_progress, reference=reference, jobs=args.jobs
    )
    write_outputs(rows, out, command, Path(args.root_md) if args.root_md else None)
    if args.readme:  # only once the outputs are in place
        replace_block(args.readme, HEADLINE_START, HEADLINE_END, headline_block(rows))
    print(to_markdown(rows, command))
    wall = time.perf_counter() - t0
    steps = sum(r["env_steps"] for r in rows)
    print(
        f"wrote {out}/leaderboard.{{md,csv,json,png}} and {out}/episodes.csv; wall time {wall:.1f} s, "
        f"{steps / wall / 1e6:.2f} M env-steps/s"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """Command line; returns the exit status (the contract of :mod:`astsmc_eval.cli`; SIGTERM
    is handled as Ctrl-C is, files cleaned up, and returns :data:`EXIT_TERMINATED`).
    """

    def body(args: Any) -> int:
        args.argv = argv
        try:
            with sigterm_raises():
                return _main(args)
        except Terminated:
            print("astsmc-leaderboard: terminated", file=sys.stderr)
            return EXIT_TERMINATED

    return cli_run("astsmc-leaderboard", parser(), body, argv)


if __name__ == "__main__":
    raise SystemExit(main())
