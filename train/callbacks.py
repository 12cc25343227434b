"""Training callbacks: validation with the shared RMS metric, and env-steps/s.

:class:`ValidationCallback` puts the current agent on the base env through
:class:`~astsmc_gym.residual.ResidualAgentPolicy` (exactly as the leaderboard will), scores it
on the validation suite (seeds disjoint from every test suite) with the shared metric, logs
``eval/rms_deg`` to TensorBoard, appends the learning curve to ``validation.json`` and keeps
the best model as ``best_model.zip`` (the lowest RMS; with ``within_budget``, any point whose
TV(u) is within the suite's budget ranks before every point over it, as on the leaderboard).
Its state is in that file, so a resumed run goes on
(``astsmc_train.checkpoints`` rewinds the file to the checkpoint a run resumes from, checked
by :func:`check_validation_state`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from astsmc_eval.io import write_json_atomic, write_with
from astsmc_eval.policies import agent_policy
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.residual_env import ResidualSettings
from astsmc_gym.suites import Suite, check_training_seeds
from astsmc_train.asymmetric import evaluated_model
from astsmc_train.files import MAX_VALIDATION_BYTES, describe, read_json

__all__ = ["MAX_VALIDATIONS", "SpeedCallback", "ValidationCallback", "check_validation_state"]

#: the most validations of one run: its ``validation.json`` (about 190 bytes a point) then
#: stays far below :data:`~astsmc_train.files.MAX_VALIDATION_BYTES`, the limit it is read back with
MAX_VALIDATIONS = 10_000

#: the entries of a point of the validation curve: timesteps (SB3's, an int) and numbers
POINT_KEYS = ("timesteps", "rms_deg", "tv_u", "failure_rate", "wall_time_s")


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def check_validation_state(state: Any, where: str) -> dict[str, Any]:
    """``state`` (the content of ``validation.json``: ``{"curve": [point, ...], "best": point
    or None}``), checked: each point a mapping of :data:`POINT_KEYS` (``timesteps`` a
    non-negative int, nondecreasing along the curve; the others numbers: RMS [deg], TV of u
    [V/s], failure rate [0-1], wall time [s]) and ``best`` one of the curve's points.

    Raises:
        ValueError: one line naming ``where`` and the first bad entry.
    """
    if not (isinstance(state, dict) and set(state) == {"curve", "best"} and isinstance(state["curve"], list)):
        raise ValueError(f"{where}: expected a mapping of 'curve' (a list) and 'best', got {str(state)[:80]!r}")
    last = -1
    for i, point in enumerate(state["curve"]):
        if not (isinstance(point, dict) and set(point) == set(POINT_KEYS)):
            raise ValueError(f"{where}: curve[{i}]: expected a mapping of {list(POINT_KEYS)}, got {str(point)[:80]!r}")
        steps = point["timesteps"]
        if not (isinstance(steps, int) and not isinstance(steps, bool) and steps >= max(last, 0)):
            raise ValueError(f"{where}: curve[{i}].timesteps: expected an int >= {max(last, 0)}, got {steps!r}")
        bad = [k for k in POINT_KEYS[1:] if not _is_number(point[k])]
        if bad:
            raise ValueError(f"{where}: curve[{i}].{bad[0]}: expected a number, got {point[bad[0]]!r}")
        last = steps
    best = state["best"]
    points = {json.dumps(p, sort_keys=True) for p in state["curve"]}  # as text: NaN equals NaN
    if best is None and points:
        raise ValueError(f"{where}: best: null, but the curve has {len(state['curve'])} points")
    if best is not None and json.dumps(best, sort_keys=True) not in points:
        raise ValueError(f"{where}: best: expected one of the curve's points or null, got {str(best)[:80]!r}")
    return state


class ValidationCallback(BaseCallback):
    """Score the agent every ``eval_freq`` agent steps on ``suite``; keep the best.

    Args:
        suite: the validation suite (its seeds are checked against the test range).
        out: the run's folder.
        eval_freq: agent steps (summed over sub-envs) between validations.
        residual: the training env's :class:`~astsmc_gym.residual_env.ResidualSettings`.
        dt: control period [s].
        per_joint: the agent is a per-joint policy (:mod:`astsmc_gym.per_joint`).
        within_budget: keep as the best the lowest RMS among the points within the suite's TV(u)
            budget [V/s] while there is one (the lowest over it before); False, or a suite
            without a budget: the lowest RMS.
    """

    def __init__(
        self,
        suite: Suite,
        out: Path,
        eval_freq: int,
        residual: ResidualSettings,
        dt: float,
        per_joint: bool = False,
        within_budget: bool = False,
    ) -> None:
        super().__init__()
        self.budget = suite.tv_budget if within_budget else None
        check_training_seeds(suite.seeds, "validation seeds")
        self.suite, self.out, self.eval_freq, self.residual, self.dt = suite, Path(out), int(eval_freq), residual, dt
        self.per_joint = per_joint
        path = self.out / "validation.json"
        self.state: dict[str, Any] = {"curve": [], "best": None}
        if describe(path) is not None:  # a regular file of at most MAX_VALIDATION_BYTES
            self.state = check_validation_state(read_json(path, MAX_VALIDATION_BYTES, repr(str(path))), str(path))
        self._next = 0
        self._t0 = time.perf_counter()

    def _on_training_start(self) -> None:
        done = [p["timesteps"] for p in self.state["curve"]]
        self._next = (max(done) + self.eval_freq) if done else self.model.num_timesteps

    def _on_step(self) -> bool:
        if self.model.num_timesteps >= self._next:
            self.validate()
            self._next = self.model.num_timesteps + self.eval_freq
        return True

    def _on_training_end(self) -> None:
        done = [p["timesteps"] for p in self.state["curve"]]
        if not done or max(done) < self.model.num_timesteps:
            self.validate()

    def validate(self) -> float:
        """Score the current agent, log it, and save it if it is the best so far."""
        model = evaluated_model(self.model)  # an asymmetric model's actor alone, as the run hands it out
        policy = agent_policy(model, self.residual, self.dt, self.per_joint)
        r = rollout(policy, self.suite.scenario, self.suite.seeds, **{**self.suite.env_settings, "dt": self.dt})
        score = float(metrics.rms_score(r.error).mean())
        point = {
            "timesteps": int(self.model.num_timesteps),
            "rms_deg": score,
            "tv_u": float(metrics.tv_rate(r.u, self.dt).mean()),
            "failure_rate": float(r.failed.mean()),
            "wall_time_s": time.perf_counter() - self._t0,
        }
        self.state["curve"].append(point)
        self.logger.record("eval/rms_deg", score)
        self.logger.record("eval/tv_u", point["tv_u"])
        if self.better(point, self.state["best"]):
            write_with(self.out / "best_model.zip", lambda tmp: model.save(tmp))
            self.state["best"] = point
        write_json_atomic(self.out / "validation.json", self.state)
        return score

    def better(self, point: dict[str, Any], best: dict[str, Any] | None) -> bool:
        """Whether ``point`` replaces ``best`` (class docstring): within the budget beats over
        it (a NaN TV(u) counts as over), then the lower RMS [deg].
        """
        if best is None:
            return True
        if self.budget is not None:
            ok, best_ok = point["tv_u"] <= self.budget, best["tv_u"] <= self.budget
            if ok != best_ok:
                return ok
        return point["rms_deg"] < best["rms_deg"]


class SpeedCallback(BaseCallback):
    """Log ``time/env_steps_per_s``: control periods simulated per second of training.
    ``periods_per_step`` is the control periods per SB3 timestep: the decision period, divided
    by 3 for a per-joint agent (three timesteps per decision).
    """

    def __init__(self, periods_per_step: float) -> None:
        super().__init__()
        self.period = periods_per_step
        self._t = time.perf_counter()
        self._n = 0

    def _on_step(self) -> bool:
        if self.n_calls % 200 == 0:
            now = time.perf_counter()
            steps = (self.model.num_timesteps - self._n) * self.period
            rate = steps / max(now - self._t, 1e-9)
            self.logger.record("time/env_steps_per_s", float(np.round(rate)))
            self._t, self._n = now, self.model.num_timesteps
        return True
