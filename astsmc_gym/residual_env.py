"""``ThreeDofArmResidual-v0``: the agent adds a residual voltage to ASTSMC's command.

See :mod:`astsmc_gym.residual` for the observation (33 entries), the reward and the
decision period. ``gymnasium.make("ThreeDofArmResidual-v0")`` gives the scalar env
(1000 decisions of 10 ms per 10 s episode; episodes end at the scenario's duration, so 2000
decisions of 5 ms with ``decision_period=5``), ``gymnasium.make_vec`` the native vector env.
Both take the base env's arguments (``scenario``, ``dt``, ``u_max``, ``obs_noise``) and:

* ``decision_period``: control periods per decision (default 10);
* ``residual_limit``: volts of a full-scale action (default 3 V, see docs/residual-rl.md);
* ``base``: True runs ASTSMC inside; False switches it off (pure RL, ``residual_limit``
  then defaults to ``u_max``);
* ``rate_penalty``: weight of the penalty on the action's change per decision (default 0);
* ``base_kappa``: the adaptation gain kappa of the ASTSMC inside (default None: Table 1's 2;
  see docs/residual-rl.md for why a residual needs a slower adaptation);
* ``residual_power``: exponent p >= 1 of the residual r = residual_limit sign(a) |a|^p
  (default 1: linear);
* ``observer``: True adds the error's leaky integral and a disturbance estimate to the
  observation (39 entries instead of 33; default False);
* ``error_l1_weight``: weight w >= 0 of the reward's L1 term -w mean |e| / 10 deg (default 0);
* ``adaptation_range``: R >= 1; R > 1 adds the adaptation channel b (the action is then
  ``(6,)``: the voltage a, then b), which multiplies the base's adaptation gain by R^min(b, 0) for the
  decision (default 1: no channel; needs ``base``);
* ``command_rate_penalty``: weight w_u >= 0 of the penalty on the whole applied command's change,
  w_u mean_i sum_k |u_i[k] - u_i[k-1]| / residual_limit per decision (default 0; TV(u)'s share
  that the residual's own rate penalty does not see);
* ``error_leak_s``: time constant T_I [s] of the ``observer``'s leaky integral of the error,
  in (0, 1e6] (default 1; needs ``observer``);
* ``gain_range``: G in [1, 1000]; G > 1 adds the gain channel g after the others, which
  multiplies the base's slope n and super-twisting gains mu, eta by G^g for the decision
  (default 1: no channel; needs ``base``);
* ``base_factory``: builds the controller underneath (:class:`~astsmc_gym.residual.BaseController`),
  called with ``(dt, base_kappa)``. This package holds no controller: the registered
  ``ThreeDofArmResidual-v0`` injects the paper's ASTSMC through its entry point in
  :mod:`astsmc_baselines.residual`; the classes here need the argument.

Action: ``Box(-1, 1, (3 channels,), float32)``: the voltage a, then b with the adaptation
channel, then g with the gain channel; beyond the bounds it is clipped. A zero action
reproduces ASTSMC exactly.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

from astsmc_gym.env import ThreeDofArmEnv
from astsmc_gym.params import DT, N_JOINTS, U_MAX
from astsmc_gym.residual import (
    DECISION_PERIOD,
    ERROR_LEAK_S,
    FEATURE_CLIP,
    OBSERVER_OBS_SIZE,
    RESIDUAL_OBS_SIZE,
    BaseFactory,
    ResidualBatch,
    action_channels,
    default_residual_limit,
    make_base,
)
from astsmc_gym.scenarios import Scenario
from astsmc_gym.vector_env import ThreeDofArmVectorEnv

__all__ = ["ResidualSettings", "ThreeDofArmResidualEnv", "ThreeDofArmResidualVectorEnv", "residual_settings"]


class ResidualSettings(NamedTuple):
    """What a residual env adds to the base env's arguments, checked (module docstring)."""

    decision_period: int  #: control periods per decision
    residual_limit: float  #: volts of a full-scale action [V]
    base: bool  #: ASTSMC runs inside
    rate_penalty: float  #: weight of the penalty on |r - r_prev| / residual_limit
    base_kappa: float | None  #: the inside ASTSMC's adaptation gain (None: Table 1's)
    residual_power: float = 1.0  #: exponent of the map from action to residual
    observer: bool = False  #: the observation has the error's integral and the disturbance estimate
    error_l1_weight: float = 0.0  #: weight of the reward's L1 term on the error
    adaptation_range: float = 1.0  #: R of the adaptation channel, kappa R^min(b, 0) (1: no channel)
    command_rate_penalty: float = 0.0  #: weight of the penalty on sum_k |u[k] - u[k-1]| / residual_limit
    error_leak_s: float = ERROR_LEAK_S  #: time constant of the observer's leaky integral of the error [s]
    gain_range: float = 1.0  #: G of the gain channel, (n, mu, eta) G^g (1: no channel)

    @property
    def obs_size(self) -> int:
        """Entries of the agent's observation: 33, or 39 with the observer."""
        return OBSERVER_OBS_SIZE if self.observer else RESIDUAL_OBS_SIZE

    @property
    def action_size(self) -> int:
        """Entries of the action: 3 per channel (the voltage, the adaptation's, the gains')."""
        return N_JOINTS * action_channels(self.adaptation_range, self.gain_range)


#: upper ends of the residual's settings: far beyond any useful value, and low enough that the
#: arithmetic stays finite (a base_kappa of 1e308 made the command infinite)
_MAX_SETTING = {
    "residual_limit": 1e3,
    "rate_penalty": 1e6,
    "error_l1_weight": 1e6,
    "base_kappa": 1e3,
    "command_rate_penalty": 1e6,
}
MAX_LEAK_S = 1e6  #: the longest leak of the observer's integral [s]: 1e5 episodes of 10 s
MAX_ADAPTATION_RANGE = 1e12  #: R beyond which kappa / R is below 1e-12 of kappa: off in all but name
MAX_GAIN_RANGE = 1e3  #: G of the gain channel: gains from 1e-3 to 1e3 times Table 1's


def _is_real(v: Any) -> bool:
    """Whether ``v`` is a finite real number (not a bool; an int of any size)."""
    if isinstance(v, bool | np.bool_) or not isinstance(v, int | float | np.integer | np.floating):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:  # an int beyond float's range
        return False


def residual_settings(
    decision_period: Any = DECISION_PERIOD,
    residual_limit: Any = None,
    base: Any = True,
    rate_penalty: Any = 0.0,
    u_max: float = U_MAX,
    base_kappa: Any = None,
    residual_power: Any = 1.0,
    observer: Any = False,
    error_l1_weight: Any = 0.0,
    adaptation_range: Any = 1.0,
    command_rate_penalty: Any = 0.0,
    error_leak_s: Any = ERROR_LEAK_S,
    gain_range: Any = 1.0,
) -> ResidualSettings:
    """The residual env's own arguments (module docstring), checked.

    Raises:
        ValueError: naming the argument and what is valid.
    """
    if not (isinstance(decision_period, int | np.integer) and decision_period >= 1):
        raise ValueError(f"decision_period: expected a positive number of control periods, got {decision_period!r}")
    for name, flag in (("base", base), ("observer", observer)):
        if not isinstance(flag, bool):
            raise ValueError(f"{name}: expected True or False, got {flag!r}")
    limit = default_residual_limit(base, u_max) if residual_limit is None else residual_limit
    checked = [
        ("residual_limit", limit),
        ("rate_penalty", rate_penalty),
        ("error_l1_weight", error_l1_weight),
        ("command_rate_penalty", command_rate_penalty),
    ]
    if base_kappa is not None:
        checked.append(("base_kappa", base_kappa))
    for name, v in checked:
        if not (_is_real(v) and 0 <= float(v) <= _MAX_SETTING[name]):
            raise ValueError(f"{name}: expected a number in [0, {_MAX_SETTING[name]:g}], got {v!r}")
    if not (_is_real(residual_power) and 1 <= float(residual_power) <= 10):
        raise ValueError(f"residual_power: expected a number in [1, 10] (1: linear), got {residual_power!r}")
    if not (_is_real(adaptation_range) and 1 <= float(adaptation_range) <= MAX_ADAPTATION_RANGE):
        raise ValueError(
            f"adaptation_range: expected a number in [1, {MAX_ADAPTATION_RANGE:g}] (1: no adaptation channel), "
            f"got {adaptation_range!r}"
        )
    if float(adaptation_range) > 1 and not base:
        raise ValueError(
            f"adaptation_range: {adaptation_range!r} scales the base's adaptation, but base is False (no base runs)"
        )
    if not (_is_real(gain_range) and 1 <= float(gain_range) <= MAX_GAIN_RANGE):
        raise ValueError(
            f"gain_range: expected a number in [1, {MAX_GAIN_RANGE:g}] (1: no gain channel), got {gain_range!r}"
        )
    if float(gain_range) > 1 and not base:
        raise ValueError(f"gain_range: {gain_range!r} scales the base's gains, but base is False (no base runs)")
    if not (_is_real(error_leak_s) and 0 < float(error_leak_s) <= MAX_LEAK_S):
        raise ValueError(f"error_leak_s: expected a time constant in (0, {MAX_LEAK_S:g}] s, got {error_leak_s!r}")
    if float(error_leak_s) != ERROR_LEAK_S and not observer:
        raise ValueError(f"error_leak_s: {error_leak_s!r} s sets the observer's integral, but observer is False")
    kappa = None if base_kappa is None else float(base_kappa)
    return ResidualSettings(
        int(decision_period),
        float(limit),
        base,
        float(rate_penalty),
        kappa,
        float(residual_power),
        observer,
        float(error_l1_weight),
        float(adaptation_range),
        float(command_rate_penalty),
        float(error_leak_s),
        float(gain_range),
    )


def _settings_of(arguments: Mapping[str, Any]) -> ResidualSettings:
    """:func:`residual_settings` from a constructor's arguments (its ``locals()``)."""
    names = inspect.signature(residual_settings).parameters
    return residual_settings(**{k: v for k, v in arguments.items() if k in names})


class _ResidualMixin:
    """What both residual envs add to the base envs: spaces and the batch."""

    dt: float
    u_max: float
    obs_noise: tuple[float, float]
    residual_settings: ResidualSettings
    base_factory: BaseFactory

    def _set_base(self, base_factory: BaseFactory | None) -> None:
        make_base(base_factory, 1e-3, None)  # fails here, before the base env is built, without a factory
        self.base_factory = base_factory  # type: ignore[assignment]

    def _spaces(self) -> tuple[spaces.Box, spaces.Box]:
        return (
            spaces.Box(-1.0, 1.0, (self.residual_settings.action_size,), np.float32),
            spaces.Box(-FEATURE_CLIP, FEATURE_CLIP, (self.residual_settings.obs_size,), np.float32),
        )

    def _make_batch(self, n: int) -> ResidualBatch:
        settings = self.residual_settings._asdict()
        return ResidualBatch(n, self.dt, self.u_max, self.obs_noise, base_factory=self.base_factory, **settings)

    def report(self, *, joint_rewards: bool = False, reward_terms: bool = False) -> None:
        """Choose what ``info`` carries besides the reward from the next step on: with
        ``joint_rewards``, ``info["joint_reward"]`` and ``info["joint_error_reward"]`` (shape
        ``(3,)``, ``(num_envs, 3)`` on the vector env: each joint's share, whose mean over the
        joints is the reward); with ``reward_terms``, ``info["reward_error"]``, ``["reward_l1"]``,
        ``["reward_rate"]`` and ``["reward_command"]`` (a number, ``(num_envs,)`` on the vector
        env, summing to the reward; the names are :data:`~astsmc_gym.residual.REWARD_TERMS`).
        Both off by default: the hot path skips them. The reward and the motion are the same
        either way.
        """
        self._batch.joint_rewards = bool(joint_rewards)
        self._batch.reward_terms = bool(reward_terms)


class ThreeDofArmResidualEnv(_ResidualMixin, ThreeDofArmEnv):
    """The residual env, one episode (see the module docstring)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}  # noqa: RUF012

    def __init__(
        self,
        scenario: str | Path | Scenario | Mapping[str, Any] = "randomized",
        dt: float = DT,
        u_max: float = U_MAX,
        obs_noise: float | tuple[float, float] = 0.0,
        render_mode: str | None = None,
        decision_period: int = DECISION_PERIOD,
        residual_limit: float | None = None,
        base: bool = True,
        rate_penalty: float = 0.0,
        base_kappa: float | None = None,
        residual_power: float = 1.0,
        observer: bool = False,
        error_l1_weight: float = 0.0,
        adaptation_range: float = 1.0,
        command_rate_penalty: float = 0.0,
        error_leak_s: float = ERROR_LEAK_S,
        gain_range: float = 1.0,
        base_factory: BaseFactory | None = None,
    ) -> None:
        self.residual_settings = _settings_of(locals())
        self._set_base(base_factory)
        super().__init__(scenario=scenario, dt=dt, u_max=u_max, obs_noise=obs_noise, render_mode=render_mode)


class ThreeDofArmResidualVectorEnv(_ResidualMixin, ThreeDofArmVectorEnv):
    """The residual env, ``num_envs`` episodes in numpy (see the module docstring);
    ``max_episode_steps`` counts decisions.
    """

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | Path | Scenario | Mapping[str, Any] = "randomized",
        dt: float = DT,
        u_max: float = U_MAX,
        obs_noise: float | tuple[float, float] = 0.0,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        decision_period: int = DECISION_PERIOD,
        residual_limit: float | None = None,
        base: bool = True,
        rate_penalty: float = 0.0,
        base_kappa: float | None = None,
        residual_power: float = 1.0,
        observer: bool = False,
        error_l1_weight: float = 0.0,
        adaptation_range: float = 1.0,
        command_rate_penalty: float = 0.0,
        error_leak_s: float = ERROR_LEAK_S,
        gain_range: float = 1.0,
        base_factory: BaseFactory | None = None,
    ) -> None:
        self.residual_settings = _settings_of(locals())
        self._set_base(base_factory)
        super().__init__(
            num_envs=num_envs,
            scenario=scenario,
            dt=dt,
            u_max=u_max,
            obs_noise=obs_noise,
            max_episode_steps=max_episode_steps,
            render_mode=render_mode,
        )

    def _max_periods(self) -> int | None:
        return (
            None if self.max_episode_steps is None else self.max_episode_steps * self.residual_settings.decision_period
        )
