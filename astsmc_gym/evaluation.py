"""Run a policy on many episodes at once and collect the traces the metrics need.

:func:`rollout` drives the native vector env with one batched policy for a fixed number of
control periods K (the scenario's duration / dt), all episodes side by side, and returns the
traces of :mod:`astsmc_gym.metrics`: the tracking error from the true state at the start of
every period, the applied voltage, and, on request, the angles, the reference and the
policy's internals (``policy.last``, e.g. s, z, b_hat of the sliding-mode controllers).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from astsmc_gym import metrics
from astsmc_gym.params import DT, U_MAX
from astsmc_gym.scenarios import Scenario, resolve_scenario
from astsmc_gym.schema import check_periods
from astsmc_gym.vector_env import ThreeDofArmVectorEnv

__all__ = ["Policy", "Rollout", "by_kind", "rollout"]


class Policy(Protocol):
    """Anything with stable-baselines3's ``predict``."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Action [V] for a batch of observations, and the policy's next state."""
        ...


@dataclass
class Rollout:
    """Traces of E episodes over K periods (arrays ``(E, K, 3)`` unless stated).

    Attributes:
        error: theta_ref - theta from the true state at each period's start [deg], held after
            a failure (see :func:`astsmc_gym.metrics.hold_after`).
        u: applied voltage over each period [V], held after a failure.
        failed: the episode was terminated (left the envelope), ``(E,)``.
        length: periods actually simulated before the end or the failure, ``(E,)``.
        dt: control period [s].
        seeds: the episodes' seeds.
        theta, theta_ref: angle and reference [deg] (with ``record=True``).
        b: each episode's true b_i [1/s], ``(E, 3)``.
        kinds: each episode's reference kind (``"steps"``, ``"min-jerk"``, ``"sine"`` or
            ``"sines"``), ``E`` entries.
        internals: ``policy.last`` entries per period (with ``record=True``).

    """

    error: np.ndarray
    u: np.ndarray
    failed: np.ndarray
    length: np.ndarray
    dt: float
    seeds: list[int]
    b: np.ndarray
    kinds: tuple[str, ...]
    theta: np.ndarray | None = None
    theta_ref: np.ndarray | None = None
    internals: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def time(self) -> np.ndarray:
        """Time of each period's start [s], ``(K,)``."""
        return np.arange(self.error.shape[1]) * self.dt

    def rms(self) -> np.ndarray:
        """RMS per episode and joint [deg], ``(E, 3)``."""
        return metrics.rms(self.error)


def by_kind(kinds: Sequence[str]) -> dict[str, np.ndarray]:
    """The episodes of each reference kind: kind -> boolean mask over ``kinds`` (shape
    ``(E,)``), the kinds in the order the episodes first show them (as :attr:`Rollout.kinds`
    and the leaderboard's ``episode_reference`` list them).
    """
    labels = np.asarray(list(kinds), dtype=str)
    return {k: labels == k for k in dict.fromkeys(labels.tolist())}


def rollout(
    policy: Policy,
    scenario: str | Scenario | Any,
    seeds: Sequence[int],
    *,
    dt: float = DT,
    u_max: float = U_MAX,
    obs_noise: float | tuple[float, float] = 0.0,
    record: bool = False,
    overrides: dict[str, Any] | None = None,
    progress: Any = None,
) -> Rollout:
    """Run ``policy`` on one episode per seed of ``scenario``, all at once.

    Args:
        policy: a batched policy (``predict`` as in stable-baselines3). A policy with
            ``privileged = True`` (an oracle) also gets each episode's true parameters,
            ``policy.set_episode_params(rows, info["params"])``, before its first action;
            no other policy sees them.
        scenario: preset name, path, mapping or :class:`Scenario`.
        seeds: one seed per episode (the episode's draw is the env's for that seed).
        dt: control period [s].
        u_max: actuator saturation [V].
        obs_noise: measurement noise std (angle [deg], rate [deg/s]); scoring uses the true state.
        record: also keep angles, reference and the policy's internals.
        overrides: scenario fields to override for every episode.
        progress: optional callable ``progress(done_periods, total_periods)``.

    """
    scen = resolve_scenario(scenario)
    if overrides:
        scen = scen.override(**overrides)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds: expected at least one seed")
    n = len(seeds)
    periods = check_periods(scen.duration, dt, n)  # before the (n, periods, 3) records are allocated
    env = ThreeDofArmVectorEnv(
        num_envs=n, scenario=scen, dt=dt, u_max=u_max, obs_noise=obs_noise, max_episode_steps=None
    )
    obs, info = env.reset(seed=seeds)
    if getattr(policy, "privileged", False):  # an oracle: it asks for the episodes' true parameters
        policy.set_episode_params(np.arange(n), info["params"])
    b = np.array(info["b"], dtype=np.float64)
    kinds = env.reference_kinds
    error = np.empty((n, periods, 3))
    u = np.empty((n, periods, 3))
    theta = np.empty((n, periods, 3)) if record else None
    theta_ref = np.empty((n, periods, 3)) if record else None
    internals: dict[str, np.ndarray] = {}
    length = np.full(n, periods, dtype=np.int64)  # error samples that belong to the episode
    failed = np.zeros(n, dtype=bool)
    state = None
    start = np.ones(n, dtype=bool)
    for k in range(periods):
        error[:, k] = info["error"]
        if record:
            theta_ref[:, k] = obs[:, 0:3]
            theta[:, k] = env.state[:, 0]
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(n, dtype=bool)
        if record:
            for key, val in getattr(policy, "last", {}).items():
                arr = np.asarray(val, dtype=np.float64)
                if arr.shape == (n, 3):
                    internals.setdefault(key, np.empty((n, periods, 3)))[:, k] = arr
        obs, _, term, _, info = env.step(np.asarray(action, dtype=np.float32).reshape(n, 3))
        u[:, k] = info["u"]
        newly = term & ~failed
        if newly.any():  # periods 0..k belong to the episode, and the failing state's error
            failed |= newly
            length[newly] = min(k + 2, periods)
            if k + 1 < periods:
                error[newly, k + 1] = info["error"][newly]
        if progress is not None:
            progress(k + 1, periods)
    env.close()
    if failed.any():
        error = metrics.hold_after(error, length)
        u = metrics.hold_after(u, np.where(failed, np.minimum(length - 1, periods), periods))
    return Rollout(
        error=error,
        u=u,
        failed=failed,
        length=length,
        dt=dt,
        seeds=seeds,
        b=b,
        kinds=kinds,
        theta=theta,
        theta_ref=theta_ref,
        internals=internals,
    )
