"""``ThreeDofArm-v0``: the perturbed 3-DOF arm of Tran et al. (2020) as a Gymnasium env."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from astsmc_gym.core import OBS_BOUND, OBS_SIZE, ArmBatch, check_action
from astsmc_gym.params import DT, ENVELOPE_DEG, N_JOINTS, U_MAX
from astsmc_gym.scenarios import Scenario, draw_episode, resolve_scenario
from astsmc_gym.schema import MAX_NOISE_RATE

__all__ = ["ThreeDofArmEnv", "episode_scenario", "parse_noise"]

_ROW0 = np.zeros(1, dtype=np.intp)


def parse_noise(obs_noise: float | tuple[float, float]) -> tuple[float, float]:
    """``obs_noise`` as (angle std [deg], rate std [deg/s]); a number applies to both."""
    try:
        arr = np.asarray(obs_noise, dtype=float).ravel()
    except (TypeError, ValueError):
        arr = np.full(3, np.nan)
    if arr.size == 1:
        arr = np.repeat(arr, 2)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)) or np.any(arr < 0) or isinstance(obs_noise, bool | str):
        raise ValueError(
            f"obs_noise: expected a non-negative std or (angle std [deg], rate std [deg/s]), got {obs_noise!r}"
        )
    if arr[0] > ENVELOPE_DEG or arr[1] > MAX_NOISE_RATE:
        raise ValueError(
            f"obs_noise: expected stds of at most {ENVELOPE_DEG} deg and {MAX_NOISE_RATE:g} deg/s, got {obs_noise!r}"
        )
    return float(arr[0]), float(arr[1])


def check_settings(dt: float, u_max: float) -> tuple[float, float]:
    """Validate the control period [s] and the saturation [V]."""
    for name, v in (("dt", dt), ("u_max", u_max)):
        if isinstance(v, bool) or not (isinstance(v, int | float | np.floating) and np.isfinite(v) and v > 0):
            raise ValueError(f"{name}: expected a positive number, got {v!r}")
    if dt > 1.0:
        raise ValueError(f"dt: expected a control period of at most 1 s, got {dt!r}")
    return float(dt), float(u_max)


def episode_scenario(base: Scenario, options: Mapping[str, Any] | None) -> Scenario:
    """The scenario for one episode: ``base`` with ``reset(options=...)`` applied.

    ``options`` may hold ``"scenario"`` (a preset name, a file path, a mapping or a
    :class:`Scenario`) to replace the base, and any scenario field to override it.
    Gymnasium's own ``"reset_mask"`` (vector envs) is ignored here.
    """
    if not options:
        return base
    if not isinstance(options, Mapping):
        raise ValueError(f"options: expected a mapping, got {options!r}")
    changes = {k: v for k, v in options.items() if k not in ("scenario", "reset_mask")}
    if "scenario" in options:
        base = resolve_scenario(options["scenario"])
    unknown = sorted(set(map(str, changes)) - set(Scenario.field_names()))
    if unknown:
        raise ValueError(
            f"reset options: unknown key(s) {unknown}; valid keys are {['scenario', *Scenario.field_names()]}"
        )
    return base.override(**changes) if changes else base


class ThreeDofArmEnv(gym.Env[np.ndarray, np.ndarray]):
    """Three decoupled joints driven in volts, tracking a reference, with a perturbed plant.

    ## Description
    Eq. (1) of Tran et al. (2020), per joint i, in degrees, seconds and volts:
    ``theta_dd_i = a_i u_i + b_i theta_d_i + c_i theta_i + f_i(t)``. Each episode draws b_i,
    the perturbation f_i and the reference from the scenario (see
    :mod:`astsmc_gym.scenarios`), from the env's ``np_random``. The voltage is held over each
    control period ``dt`` and the plant is integrated exactly in its linear part
    (:mod:`astsmc_gym.plant`).

    ## Action Space
    ``Box(-u_max, u_max, (3,), float32)``: the voltage per joint [V]. Values beyond the limits
    are saturated (the actuator's limit, not an error); the applied voltage is
    ``info["u"]``. A NaN or infinite action, or one of another shape, raises ``ValueError``.

    ## Observation Space
    ``Box(-3.4e38, 3.4e38, (15,), float32)`` (float32's finite range: the angles are not
    bounded by the space, the 720 deg envelope ends the episode):

    | Num   | Observation                         | Unit     |
    |-------|-------------------------------------|----------|
    | 0-2   | reference angle theta_ref_i         | deg      |
    | 3-5   | reference rate theta_ref_d_i        | deg/s    |
    | 6-8   | reference acceleration theta_ref_dd_i | deg/s^2 |
    | 9-11  | joint angle theta_i                 | deg      |
    | 12-14 | joint rate theta_d_i                | deg/s    |

    With ``obs_noise`` the angle and rate entries carry Gaussian measurement noise; the
    reference entries are exact.

    ## Rewards
    ``r = -mean_i (e_i / 10 deg)^2`` with ``e = theta_ref - theta`` from the true state after the
    step: 0 is perfect tracking, and a lower RMS error means a higher return. Scoring does not
    use the reward: it uses the shared RMS metric on the true state.

    ## Starting State
    At rest (theta_d = 0) at theta_0 drawn by the scenario; the reference at t = 0.

    ## Episode End
    * Termination, with ``info["failure"] = True``, when |theta_i| > 720 deg or the state is not
      finite (no NaN ever reaches an observation).
    * Truncation after the scenario's ``duration`` (10 s for every preset: 10 000 periods at
      1 kHz), and by the registered time limit of 10 000 periods, whichever comes first (with
      another ``dt``, pass ``max_episode_steps`` to ``gymnasium.make`` to match).

    ## Info
    ``time`` [s] of the observation; ``error`` theta_ref - theta [deg] (true state); ``u`` the
    applied voltage over the period just simulated [V]; ``f`` the perturbation f_i at that
    period's start [deg/s^2]; ``b`` the episode's true b_i [1/s]; ``failure``; at reset,
    ``params``: the episode's true parameters (privileged information, for oracles and
    asymmetric critics: a dict of per-joint arrays, :meth:`astsmc_gym.scenarios.Episode.params`)
    and ``reference_kind``, the kind of the episode's reference (``"steps"``, ``"min-jerk"``,
    ``"sine"`` or ``"sines"``; under a mixture, the one the episode drew).
    With an input delay or an actuator lag, ``u`` is the saturated command of the period and
    ``u_applied`` the voltage that reached the motor.

    ## Arguments
    * ``scenario``: preset name (``"randomized"`` default, ``"paper-nominal"``,
      ``"paper-perturbed"``, ``"ood"``), a YAML/JSON path, a mapping or a ``Scenario``.
    * ``dt``: control period [s], default 1e-3.
    * ``u_max``: actuator saturation [V], default 10.
    * ``obs_noise``: measurement noise std, a number or (angle [deg], rate [deg/s]); default 0.
    * ``render_mode``: ``"rgb_array"`` or ``"human"``.

    ``reset(options=...)`` accepts ``"scenario"`` and any scenario field, for that episode.

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}  # noqa: RUF012

    def __init__(
        self,
        scenario: str | Path | Scenario | Mapping[str, Any] = "randomized",
        dt: float = DT,
        u_max: float = U_MAX,
        obs_noise: float | tuple[float, float] = 0.0,
        render_mode: str | None = None,
    ) -> None:
        self.scenario = resolve_scenario(scenario)
        self.dt, self.u_max = check_settings(dt, u_max)
        self.obs_noise = parse_noise(obs_noise)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: {render_mode!r} is not one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.action_space, self.observation_space = self._spaces()
        self._batch = self._make_batch(1)
        self._b = np.zeros(N_JOINTS)
        self._params: dict[str, np.ndarray] = {}  #: the episode's true parameters (privileged)
        self._renderer: Any = None
        self._ready = False  #: an episode is loaded (a reset succeeded since the last failed one)

    def _spaces(self) -> tuple[spaces.Box, spaces.Box]:
        """Action and observation space of one episode (a derived env may change them)."""
        return (
            spaces.Box(-self.u_max, self.u_max, (N_JOINTS,), np.float32),
            spaces.Box(-OBS_BOUND, OBS_BOUND, (OBS_SIZE,), np.float32),
        )

    def _make_batch(self, n: int) -> ArmBatch:
        """The batch that simulates the episodes (a derived env may run another)."""
        return ArmBatch(n, self.dt, self.u_max, self.obs_noise)

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options`` may override the scenario for this episode."""
        super().reset(seed=seed)
        self._ready = False
        scenario = episode_scenario(self.scenario, options)
        episode, noise_seed = draw_episode(scenario, self.np_random, self.dt)
        obs, f = self._batch.load(_ROW0, [episode], [noise_seed], [round(scenario.duration / self.dt)])
        self._b = episode.plant.b[0].copy()
        self._b.setflags(write=False)
        self._params = episode.params()
        for v in self._params.values():
            v.setflags(write=False)
        err = self._batch.error(_ROW0)[0]
        info = {"time": 0.0, "error": err, "u": np.zeros(N_JOINTS), "f": f[0], "b": self._b.copy(), "failure": False}
        info["params"] = {k: v.copy() for k, v in self._params.items()}
        info["reference_kind"] = episode.reference.kind
        if self.render_mode == "human":
            self.render()
        self._ready = True
        return obs[0], info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` [V] for one control period.

        Raises:
            ValueError: before any reset, or after a reset that failed (bad options), and for
                an action that is not a finite array of the action space's shape (``(3,)``).
        """
        if not self._ready:
            raise ValueError("step: no episode is loaded; call reset() first (the last reset failed or none was made)")
        a = check_action(action, self.action_space.shape)
        res = self._batch.step(a[None, :])
        failed = bool(res.failed[0])
        info = {
            "time": float(res.time[0]),
            "error": res.error[0],
            "u": res.u[0],
            "f": res.f[0],
            "b": self._b.copy(),
            "failure": failed,
        }
        if res.extra:
            info.update({k: v[0] for k, v in res.extra.items()})
        if self.render_mode == "human":
            self.render()
        return res.obs[0], float(res.reward[0]), failed, bool(res.truncated[0]), info

    @property
    def state(self) -> np.ndarray:
        """True state (theta [deg], theta_d [deg/s]) as a copy, shape ``(2, 3)``."""
        return self._batch.true_state()[0]

    def render(self) -> np.ndarray | None:
        """Draw the arm (and the reference as a ghost); see :mod:`astsmc_gym.rendering`."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from astsmc_gym.rendering import ArmRenderer

        if self._renderer is None:
            self._renderer = ArmRenderer(self.render_mode, fps=self.metadata["render_fps"])
        b = self._batch
        t = (b.now - int(b.origin[0])) * self.dt
        return self._renderer.render(theta=b.theta[0], theta_ref=b.ref_buf[0, 0:3], time=t)

    def close(self) -> None:
        """Close the render window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
