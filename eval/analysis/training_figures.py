"""Figures of a training run: the learning curve and ASTSMC against ASTSMC + residual.

Run: ``astsmc-analysis training-figures RUN_DIR [--out DIR] [--suite SUITE ...] [--seed
SEED]`` (RUN_DIR: a run of ``astsmc-train``, an ensemble's folder (``--seeds``), or a shipped
model's folder, e.g. ``eval/shipped/residual-sac``). Writes ``learning_curve.png`` (validation
RMS [deg] against agent decisions, from the run's ``validation.json``, one curve per member of
an ensemble and the ensemble's own validation RMS, with the levels of ASTSMC (Table 1), of the
base the residual was trained on when its adaptation gain differs, and of PID (the
conservative design and ``pid-tuned``) on the same validation episodes, the run's
``eval_suite``, drawn) and, for each test suite of ``--suite`` (default ``randomized-test``
and ``realistic-test``), ``tracking_residual-SUITE.png`` (the three joints [deg] on one episode
of the suite: Table 1's ASTSMC alone, the run's base alone when its adaptation gain is not
Table 1's, and the base with the run's best agent, or the ensemble). Every rollout has its
suite's sensing.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from astsmc_baselines.smc import ASTSMC
from astsmc_eval import cli
from astsmc_eval.cli import Parser, bounded_int
from astsmc_eval.ensemble import manifest_path, read_manifest
from astsmc_eval.io import check_out_dir, write_with
from astsmc_eval.policies import load_residual_agent, make_policy
from astsmc_eval.tune import load_suites
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.params import N_JOINTS
from astsmc_gym.per_joint import JointSharedAgent
from astsmc_gym.residual import ResidualAgentPolicy
from astsmc_gym.suites import FIRST_TEST_SEED, VALIDATION_SUITE, VALIDATION_TWINS, Suite, get_suite

__all__ = ["learning_curve", "main", "tracking_comparison"]


def model_file(run: Path) -> Path:
    """The agent of a run folder (``best_model.zip``), of a shipped model (``model.zip``), or
    of an ensemble (its ``ensemble.yml``).
    """
    manifest = manifest_path(run)
    if manifest is not None:
        return manifest
    for name in ("best_model.zip", "model.zip"):
        if (run / name).is_file():
            return run / name
    raise ValueError(f"{str(run)!r}: no best_model.zip (a run of astsmc-train) or model.zip (a shipped model)")


def _other_base(policy: ResidualAgentPolicy) -> str | None:
    """The name of the agent's base when its adaptation gain kappa [1/deg^2] is not Table 1's
    (its own line on the figures); None when the base is Table 1's ASTSMC or there is none.
    """
    if policy.controller is None or np.array_equal(policy.controller.kappa, ASTSMC().kappa):
        return None
    return f"ASTSMC, kappa {float(policy.controller.kappa[0]):.3g} 1/deg^2"


def _levels(policy: ResidualAgentPolicy, episodes: Suite) -> list[tuple[str, float, str]]:
    """(label, validation RMS [deg], colour) of the reference controllers of a run's agent."""
    refs: list[tuple[str, Any, str]] = [("ASTSMC (Table 1)", ASTSMC(), "tab:blue")]
    base = _other_base(policy)
    if base is not None:
        refs.append((f"base alone ({base})", policy.controller, "tab:cyan"))
    twin = {p.stem: test for test, p in VALIDATION_TWINS.items()}.get(episodes.name)
    refs.append(("PID (conservative)", make_policy("pid-conservative"), "tab:green"))
    refs.append(("pid-tuned", make_policy("pid-tuned", suite=twin), "tab:olive"))
    return [(label, _rms(p, episodes), colour) for label, p, colour in refs]


def _rms(policy: Any, episodes: Suite) -> float:
    """The shared metric of ``policy`` on ``episodes``, with their suite's sensing [deg]."""
    r = rollout(policy, episodes.scenario, episodes.seeds, **episodes.env_settings)
    return float(metrics.rms_score(r.error).mean())


def member_runs(run: Path) -> list[Path]:
    """The runs behind ``run``: the members' folders of an ensemble, else ``[run]``."""
    manifest = manifest_path(run)
    return [p.parent for p in read_manifest(manifest)] if manifest is not None else [run]


def validation_episodes(run: Path) -> Suite:
    """The validation episodes the run scored its checkpoints on (its ``eval_episodes``, 16 by
    default), so that the reference levels are drawn on the same episodes as the curve.
    """
    config = member_runs(run)[0] / "config.yml"
    cfg = (yaml.safe_load(config.read_text()) or {}) if config.is_file() else {}
    (suite,) = load_suites([str(cfg.get("eval_suite", VALIDATION_SUITE.stem))], int(cfg.get("eval_episodes", 16)))
    return suite


def learning_curve(run: Path, policy: ResidualAgentPolicy, path: Path) -> None:
    """Validation RMS against the agent's decisions in ``run``, with the levels of the reference
    controllers of its agent ``policy`` (:func:`~astsmc_eval.policies.load_residual_agent`).
    """
    import matplotlib.pyplot as plt

    runs = member_runs(run)
    episodes = validation_episodes(run)
    per_joint = isinstance(policy.agent, JointSharedAgent)  # SB3 counts three timesteps per decision
    fig, ax = plt.subplots(figsize=(7, 4))
    n, end = 0, 0.0
    for k, member in enumerate(runs):
        curve = json.loads((member / "validation.json").read_text())["curve"]
        n += len(curve)
        steps = np.array([p["timesteps"] for p in curve]) / (N_JOINTS if per_joint else 1)
        rms = np.array([p["rms_deg"] for p in curve])
        end = max(end, float(steps[-1]))
        label = "ASTSMC + residual (validation)" if len(runs) == 1 else f"member {member.name} (validation)"
        ax.plot(steps, rms, "o-", ms=3 if len(runs) > 1 else 6, color=f"C{3 + k}", alpha=0.9, label=label)
    if len(runs) > 1:
        score = _rms(policy, episodes)
        label = f"ensemble of {len(runs)} (mean action): {score:.2f} deg"
        ax.plot([end], [score], "*", ms=14, color="black", label=label)
    for label, level, colour in _levels(policy, episodes):
        ax.axhline(level, color=colour, ls="--", label=f"{label}: {level:.2f} deg")
    ax.set_xlabel(f"agent decisions (of {policy.period * policy.dt * 1e3:g} ms, all joints)")
    ax.set_ylabel("RMS tracking error [deg]")
    ax.set_title(
        f"Learning curve, {run.name} ({n} validations on {episodes.episodes} {episodes.name} episodes)", fontsize=10
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def tracking_comparison(
    policy: ResidualAgentPolicy, path: Path, seed: int | None = None, suite_name: str = "randomized-test"
) -> None:
    """One episode of the test suite ``suite_name``: Table 1's ASTSMC alone against the agent
    (its base + the residual), and the agent's base alone when its adaptation gain is not
    Table 1's; the legend gives each line's RMS per joint [deg].
    """
    import matplotlib.pyplot as plt

    suite = get_suite(suite_name)
    seed = suite.seeds[0] if seed is None else seed
    lines = [("ASTSMC (Table 1)", ASTSMC(), "tab:blue")]
    base = _other_base(policy)
    if base is not None:
        lines.append((f"base alone ({base})", policy.controller, "tab:cyan"))
    lines.append((f"{base or 'ASTSMC'} + residual", policy, "tab:red"))
    runs = [(label, rollout(p, suite.scenario, [seed], record=True, **suite.env_settings), c) for label, p, c in lines]
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    first = runs[0][1]
    for j, ax in enumerate(axes):
        ax.plot(first.time, first.theta_ref[0, :, j], "k--", lw=1.0, label="reference")
        for label, r, colour in runs:
            ax.plot(r.time, r.theta[0, :, j], color=colour, lw=1.1, label=f"{label} (RMS {r.rms()[0, j]:.2f} deg)")
        ax.set_ylabel(f"theta_{j + 1} [deg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{suite.name}, seed {seed}")
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def tracking_file(suite: str) -> str:
    """The tracking figure's file name for ``suite``."""
    return f"tracking_residual-{suite}.png"


PROG = "astsmc-analysis training-figures"


def parser() -> Parser:
    """The tool's command line."""
    p = Parser(prog=PROG, description="Figures of a training run.")
    p.add_argument("run", help="the run's folder (written by astsmc-train), or a shipped model's")
    p.add_argument("--out", help="output folder (default: the run's folder)")
    p.add_argument(
        "--suite",
        nargs="+",
        default=["randomized-test", "realistic-test"],
        help="test suites of the tracking figures, one figure each (default: randomized-test realistic-test)",
    )
    p.add_argument(
        "--seed",
        type=bounded_int(FIRST_TEST_SEED, 2**62),  # the figure is titled with a test suite: a test seed
        help="the tracking figure's episode, a seed of --suite when it names one suite (default: each suite's first)",
    )
    return p


def body(args: Any) -> int:
    """Write the two figures."""
    import matplotlib

    matplotlib.use("Agg")
    run_dir = Path(args.run)
    if not run_dir.is_dir():
        raise ValueError(f"run {str(run_dir)!r}: no such folder (expected a run of astsmc-train or a shipped model)")
    check_out_dir(args.out or run_dir)
    run = run_dir
    out = Path(args.out) if args.out else run
    suites = [get_suite(name) for name in dict.fromkeys(args.suite)]
    for suite in suites:
        if suite.seeds[0] < FIRST_TEST_SEED:
            raise ValueError(f"--suite: {suite.name!r} is not a test suite (its seeds start at {suite.seeds[0]})")
    if args.seed is not None:
        if len(suites) != 1:
            raise ValueError(f"--seed: {args.seed} needs one --suite, got {len(suites)}: {[s.name for s in suites]}")
        if args.seed not in suites[0].seeds:
            first, last = suites[0].seeds[0], suites[0].seeds[-1]
            raise ValueError(f"--seed: {args.seed} is not a seed of {suites[0].name!r} ({first}-{last})")
    policy = load_residual_agent(model_file(run))
    learning_curve(run, policy, out / "learning_curve.png")
    written = [out / "learning_curve.png"]
    for suite in suites:
        written.append(out / tracking_file(suite.name))
        tracking_comparison(policy, written[-1], args.seed, suite.name)
    print(f"wrote {', '.join(str(w) for w in written)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``astsmc-analysis training-figures``; returns the exit status (:mod:`astsmc_eval.cli`)."""
    return cli.run(PROG, parser(), body, argv)


if __name__ == "__main__":
    raise SystemExit(main())
