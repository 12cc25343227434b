r"""``astsmc-tune residual``: the residual agent's training settings, tuned like the classical
gains: the same sampler, trials, suites, objective and TV(u) budgets (:mod:`astsmc_eval.tune`).

``astsmc-tune`` is this module's :func:`main`: the classical methods of
:data:`astsmc_eval.tune.METHODS` and ``residual``. A residual trial trains SAC on
``ThreeDofArmResidual-v0`` from ``train/hyperparams/sac.yml`` with the trial's settings, on top
of **Table 1's ASTSMC** (kappa = 2 1/deg^2: ``base_kappa: null``), for
``--trial-timesteps`` T SB3 timesteps (default 600 000: 200 000 decisions of the per-joint
policy, 1 M env-steps at the default decision period), with one torch and one BLAS thread.
Every ``--rung-timesteps`` R (default 150 000) it puts the current agent on the sweep's suites
through :class:`~astsmc_gym.residual.ResidualAgentPolicy`, exactly as the leaderboard does,
and reports the objective J of :mod:`astsmc_eval.tune`; ASHA (``ray.tune.schedulers.ASHAScheduler``,
grace period 1 rung, reduction factor 2, at most T / R rungs) stops the trials in the worse
half at each rung, so most trials cost R timesteps and a few T. A stopped trial's value is its
last report.

Tuned (the shipped search space ``astsmc_eval/search_spaces/residual.yml``):

* ``learning_rate``: SAC's initial learning rate (decayed linearly to 0 over the budget, as
  ``lin_X`` in sac.yml);
* ``residual_limit`` [V]: the residual's full scale;
* ``rate_penalty``: the reward's weight on |r_k - r_{k-1}| / residual_limit;
* ``decision_period`` [periods of dt = 1 ms]: control periods per decision;
* ``error_l1_weight``: the reward's weight on the L1 error term.

The first trial is sac.yml's own settings. Outputs: those of every sweep, and ``best.yml``: a
config for ``astsmc-train --config best.yml`` (sac.yml's full budget, the best trial's
settings, Table 1's base).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import yaml

from astsmc_eval import tune as classical
from astsmc_eval.cli import positive_int
from astsmc_eval.io import write_atomic
from astsmc_eval.ray_cluster import one_thread
from astsmc_eval.search_space import Param, SearchSpace
from astsmc_gym.suites import Suite

__all__ = ["METHODS", "RESIDUAL", "main", "trial_params", "tuned_config"]

TUNED = ("learning_rate", "residual_limit", "rate_penalty", "decision_period", "error_l1_weight")
TRIAL_TIMESTEPS = 600_000  #: a full trial [SB3 timesteps]
RUNG_TIMESTEPS = 150_000  #: between reports [SB3 timesteps]


def _sac_defaults() -> dict[str, Any]:
    from astsmc_train.cli import load_hyperparams

    return load_hyperparams("sac")


def _learning_rate(params: Mapping[str, Any]) -> float:
    lr = params["learning_rate"]
    return float(lr.removeprefix("lin_")) if isinstance(lr, str) else float(lr)


def _start() -> tuple[dict[str, Any], ...]:
    """sac.yml's own settings: the first trial."""
    p = _sac_defaults()
    env = p["env_kwargs"]
    return (
        {
            "learning_rate": _learning_rate(p),
            "residual_limit": float(env["residual_limit"]),
            "rate_penalty": float(env["rate_penalty"]),
            "decision_period": int(env["decision_period"]),
            "error_l1_weight": float(env["error_l1_weight"]),
        },
    )


def tuned_config(values: Mapping[str, Any]) -> dict[str, Any]:
    """The tuned settings ``values`` as the keys of a config: ``learning_rate`` (as ``lin_X``)
    and ``env_kwargs`` (sac.yml's, with the tuned ones and Table 1's ASTSMC, ``base_kappa:
    null``), what a trial trains with and what ``best.yml`` holds.
    """
    env = {**_sac_defaults()["env_kwargs"], "base_kappa": None}
    env.update({k: values[k] for k in TUNED if k != "learning_rate"})
    env["decision_period"] = int(env["decision_period"])
    return {"learning_rate": f"lin_{float(values['learning_rate'])!r}", "env_kwargs": env}


def trial_params(values: Mapping[str, Any], timesteps: int, rung: int) -> dict[str, Any]:
    """A trial's hyperparameters: sac.yml with ``values`` (the tuned settings), Table 1's
    ASTSMC as the base, ``timesteps`` SB3 timesteps, validated every ``rung`` (no checkpoints).
    """
    from astsmc_train.cli import check_params

    p = _sac_defaults()
    p.update(
        tuned_config(values),
        n_timesteps=int(timesteps),
        eval_freq=int(rung),
        checkpoint_freq=int(timesteps) + 1,
    )
    return check_params(p, "sac", "residual trial")


def _residual_trial(
    config: dict[str, Any],
    *,
    space: SearchSpace,
    suites: list[Suite],
    reference: Any,
    margin: float,
    timesteps: int,
    rung: int,
) -> None:
    """One residual trial (in a Ray worker): train, and report J every ``rung`` timesteps."""
    import torch
    from ray import tune
    from stable_baselines3.common.callbacks import BaseCallback

    from astsmc_eval.policies import agent_policy
    from astsmc_train.cli import build

    one_thread()
    torch.set_num_threads(1)
    params = trial_params(space.values(config), timesteps, rung)
    out = Path(tune.get_context().get_trial_dir()) / "run"
    built = build(argparse.Namespace(algo="sac", seed=0, threads=1), params, out)

    def objective(model: Any) -> dict[str, Any]:
        result = classical.evaluate(lambda s: agent_policy(model, built.residual, s.dt, built.per_joint), suites)
        steps = {"train:timesteps": float(model.num_timesteps), "train:budget": float(timesteps)}
        return {**classical.report(result, suites, reference, margin), **steps}

    class Report(BaseCallback):  # type: ignore[misc]
        """Report J to Tune every ``rung`` timesteps (ASHA decides there)."""

        def __init__(self) -> None:
            super().__init__()
            self.next = rung

        def _on_step(self) -> bool:
            if self.model.num_timesteps >= self.next:
                self.next += rung
                tune.report(objective(self.model))
            return True

    built.model.learn(timesteps, callback=Report(), progress_bar=False)
    if built.model.num_timesteps % rung:  # the budget is not a whole number of rungs: report its end
        tune.report(objective(built.model))


def residual_trainable(
    method: classical.Method, space: SearchSpace, suites: list[Suite], reference: Any, margin: float, args: Any
) -> Callable[[dict[str, Any]], None]:
    """The Tune trainable of residual trials (``args``: ``trial_timesteps``, ``rung_timesteps``)."""
    from ray import tune

    return tune.with_parameters(
        _residual_trial,
        space=space,
        suites=suites,
        reference=reference,
        margin=margin,
        timesteps=int(args.trial_timesteps),
        rung=int(args.rung_timesteps),
    )


def asha(args: Any) -> Any:
    """ASHA over rungs of ``rung_timesteps``: grace 1 rung, reduction factor 2."""
    from ray.tune.schedulers import ASHAScheduler

    rungs = max(1, -(-int(args.trial_timesteps) // int(args.rung_timesteps)))
    return ASHAScheduler(
        time_attr="training_iteration",
        metric="objective",
        mode="min",
        max_t=rungs,
        grace_period=1,
        reduction_factor=2,
    )


def write_best_config(best: Mapping[str, Any], out: Path) -> list[Path]:
    """``best.yml``: sac.yml's full budget with the best trial's settings and Table 1's base,
    a config for ``astsmc-train --config``.
    """
    config = tuned_config(best)
    head = (
        f"# the best trial ({best['trial']} of {best['trials']}) of: {best['command']}\n"
        f"# objective {best['objective_value']:.6g} ({best['objective']}); train it with\n"
        f"#   astsmc-train --algo sac --config {out / 'best.yml'} --seed 0 --out runs/residual-tuned\n"
    )
    path = out / "best.yml"
    write_atomic(path, head + yaml.safe_dump(config, sort_keys=True))
    return [path]


RESIDUAL = classical.Method(
    name="residual",
    params=(
        Param("learning_rate", "1", per_joint=False),
        Param("residual_limit", "V", per_joint=False, maximum=1e3),
        Param("rate_penalty", "1", per_joint=False, strict=False),
        Param("decision_period", "periods", per_joint=False, integer=True, maximum=1000),
        Param("error_l1_weight", "1", per_joint=False, strict=False),
    ),
    default=_start,
    trainable=residual_trainable,
    scheduler=asha,
    outputs=write_best_config,
    unit_cost="episodes per report",
    options={
        "--trial-timesteps": {
            "type": positive_int,
            "default": TRIAL_TIMESTEPS,
            "help": f"residual: SB3 timesteps of a full trial (default {TRIAL_TIMESTEPS})",
        },
        "--rung-timesteps": {
            "type": positive_int,
            "default": RUNG_TIMESTEPS,
            "help": f"residual: SB3 timesteps between reports, ASHA's rung (default {RUNG_TIMESTEPS})",
        },
    },
)

#: every method astsmc-tune tunes
METHODS: dict[str, classical.Method] = {**classical.METHODS, "residual": RESIDUAL}


def main(argv: list[str] | None = None) -> int:
    """``astsmc-tune``: the classical methods and ``residual``."""
    return classical.main(argv, METHODS)


if __name__ == "__main__":
    sys.exit(main())
