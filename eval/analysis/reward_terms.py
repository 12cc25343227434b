"""What a residual agent's reward is made of: each term's mean per decision on a suite's episodes.

The reward of ``ThreeDofArmResidual-v0`` (:mod:`astsmc_gym.residual`) is the sum of an error
term -mean (e / 10 deg)^2, the optional L1 term, the residual's rate penalty and the whole
command's rate penalty, each weighted by the model's own ``env_kwargs``. This tool runs a
trained model (``astsmc-train``'s ``model.zip``, ``best_model.zip`` or a checkpoint) in its
residual env, with the settings it was trained with, on the first episodes of a suite
(validation by default), and prints the mean of each term over the decisions, its share of
the penalties' and error terms' total, and the reward. Use it to see whether the weights make
the agent trade what the metric counts (the error) for what it does not.

Beneath the terms it prints what the agent does on those decisions, per joint: the residual's
mean size mean |r_i| [V] and mean step mean |r_i[k] - r_i[k-1]| [V] between consecutive
decisions, and, with the adaptation channel, the median of the factor R^min(b_i, 0) on Table 1's
adaptation gain and the share of decisions at which it is above 0.1 (an adaptation within 10x
of Table 1's fast one, whose chattering the residual's rate penalty does not see); with the
gain channel, the median of the factor G^g_i on Table 1's n, mu and eta and its mean step
between consecutive decisions (a schedule that switches the gains moves the command).

Run: ``astsmc-analysis reward-terms runs/x/best_model.zip [--suite realistic-validation] [--episodes 16]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from astsmc_baselines.residual import astsmc_base
from astsmc_eval.cli import Parser, positive_int, run
from astsmc_eval.policies import joint_agent, load_residual_member
from astsmc_gym.params import N_JOINTS
from astsmc_gym.residual import REWARD_TERMS
from astsmc_gym.residual_env import ResidualSettings, ThreeDofArmResidualVectorEnv
from astsmc_gym.suites import get_suite

__all__ = ["FAST", "TERMS", "Actions", "Terms", "agent_terms", "main", "reward_terms"]

TERMS = REWARD_TERMS  #: the reward's terms, as the env names them
FAST = 0.1  #: an adaptation factor above this is "fast": within 10x of Table 1's


class Actions(NamedTuple):
    """What the agent did per joint, arrays ``(3,)``: the residual's mean size [V] and mean step
    between consecutive decisions of an episode [V]; with the adaptation channel, the median
    factor R^min(b, 0) on the base's adaptation gain and the share of decisions with it above
    :data:`FAST` (both None without the channel); with the gain channel, the median factor G^g
    on the base's gains and its mean step between consecutive decisions (None without it).
    """

    residual_v: np.ndarray
    step_v: np.ndarray
    factor_median: np.ndarray | None
    fast_share: np.ndarray | None
    gain_median: np.ndarray | None = None
    gain_step: np.ndarray | None = None


class Terms(NamedTuple):
    """Mean per decision over the episodes' decisions of each term (:data:`TERMS`) and of the
    reward, the decisions counted, and the weights the model was trained with.
    """

    means: dict[str, float]
    reward: float
    decisions: int
    weights: dict[str, float]
    actions: Actions


def reward_terms(model_path: str | Path, suite: str, episodes: int) -> Terms:
    """Run the model at ``model_path`` in its residual env on the first ``episodes`` of
    ``suite`` (its scenario and sensing) until every episode has ended.

    Raises:
        ValueError: for a model file or config that does not load (one line).
    """
    member, settings, per_joint = load_residual_member(Path(model_path))
    return agent_terms(joint_agent(member, settings, per_joint), settings, suite, episodes)


def agent_terms(agent: Any, settings: ResidualSettings, suite: str, episodes: int) -> Terms:
    """:func:`reward_terms` of an agent already loaded: ``agent.predict`` maps the residual env's
    observations ``(n, obs_size)`` to actions ``(n, action_size)`` of an env with ``settings``.
    """
    s = get_suite(suite).head(episodes)
    env = ThreeDofArmResidualVectorEnv(
        num_envs=s.episodes, scenario=s.scenario, base_factory=astsmc_base, **s.env_settings, **settings._asdict()
    )
    env.report(reward_terms=True)
    obs, _ = env.reset(seed=list(s.seeds))
    sums = dict.fromkeys(TERMS, 0.0)
    total, count = 0.0, 0
    live = np.ones(s.episodes, dtype=bool)
    size, steps, stepped, factors = np.zeros(N_JOINTS), np.zeros(N_JOINTS), 0, []
    gains, gain_steps = [], np.zeros(N_JOINTS)
    prev = prev_gain = None
    while live.any():
        action, _ = agent.predict(obs, deterministic=True)
        obs, reward, term, trunc, info = env.step(np.asarray(action, dtype=np.float32))
        r = info["residual"]  # the env's residual [V] and (with the channel) its factor on the adaptation gain
        size += np.abs(r[live]).sum(axis=0)
        if prev is not None:
            steps += np.abs(r - prev)[live].sum(axis=0)
            stepped += int(live.sum())
        if "kappa_scale" in info:
            factors.append(info["kappa_scale"][live])
        if "gain_scale" in info:
            gains.append(info["gain_scale"][live])
            if prev_gain is not None:
                gain_steps += np.abs(info["gain_scale"] - prev_gain)[live].sum(axis=0)
            prev_gain = info["gain_scale"]
        prev = r
        for k in TERMS:
            sums[k] += float(info[f"reward_{k}"][live].sum())
        total += float(reward[live].sum())
        count += int(live.sum())
        live &= ~(term | trunc)  # a row that ended is not counted again after its autoreset
    factor = np.concatenate(factors) if factors else None
    actions = Actions(
        size / count,
        steps / max(stepped, 1),
        None if factor is None else np.median(factor, axis=0),
        None if factor is None else (factor > FAST).mean(axis=0),
        np.median(np.concatenate(gains), axis=0) if gains else None,
        gain_steps / max(stepped, 1) if gains else None,
    )
    weights = {
        "error": 1.0,
        "l1": settings.error_l1_weight,
        "rate": settings.rate_penalty,
        "command": settings.command_rate_penalty,
    }
    return Terms({k: v / count for k, v in sums.items()}, total / count, count, weights, actions)


PROG = "astsmc-analysis reward-terms"


def parser() -> Parser:
    """The tool's command line."""
    p = Parser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("model", help="a residual model saved by astsmc-train (its config.yml beside it)")
    p.add_argument("--suite", default="realistic-validation", help="suite name or file (default realistic-validation)")
    p.add_argument("--episodes", type=positive_int, default=16, help="the suite's first N episodes (default 16)")
    return p


def body(args: Any) -> int:
    """Print the table."""
    t = reward_terms(args.model, args.suite, args.episodes)
    scale = sum(abs(v) for v in t.means.values()) or 1.0
    print(f"reward terms of {args.model} on {args.suite} ({args.episodes} episodes, {t.decisions} decisions)")
    print(f"{'term':<8} {'weight':>8} {'mean per decision':>18} {'share':>7}")
    for k in TERMS:
        print(f"{k:<8} {t.weights[k]:>8g} {t.means[k]:>18.5f} {abs(t.means[k]) / scale:>7.1%}")
    print(f"{'reward':<8} {'':>8} {t.reward:>18.5f}")
    a = t.actions
    print(f"{'joint':<8} {'mean |r| [V]':>13} {'mean step [V]':>14}", end="")
    if a.factor_median is not None:
        print(f" {'median R^min(b,0)':>18} {f'share > {FAST:g}':>11}", end="")
    print(f" {'median G^g':>11} {'its step':>9}" if a.gain_median is not None else "")
    for i in range(N_JOINTS):
        print(f"{i + 1:<8} {a.residual_v[i]:>13.4f} {a.step_v[i]:>14.4f}", end="")
        if a.factor_median is not None and a.fast_share is not None:
            print(f" {a.factor_median[i]:>18.3g} {a.fast_share[i]:>11.1%}", end="")
        if a.gain_median is not None and a.gain_step is not None:
            print(f" {a.gain_median[i]:>11.3g} {a.gain_step[i]:>9.3g}", end="")
        print()
    return 0


def main(argv: list[str] | None = None) -> int:
    """``astsmc-analysis reward-terms``; returns the exit status (:mod:`astsmc_eval.cli`)."""
    return run(PROG, parser(), body, argv)
