"""A native numpy vector env of ``ThreeDofArm-v0`` (what ``gymnasium.make_vec`` returns)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from astsmc_gym.core import OBS_BOUND, OBS_SIZE, ArmBatch, check_action
from astsmc_gym.env import check_settings, episode_scenario, parse_noise
from astsmc_gym.params import DT, N_JOINTS, U_MAX
from astsmc_gym.scenarios import Scenario, draw_episode, resolve_scenario
from astsmc_gym.schema import MAX_NUM_ENVS

__all__ = ["ThreeDofArmVectorEnv"]


class ThreeDofArmVectorEnv(VectorEnv):
    """``num_envs`` episodes of ``ThreeDofArm-v0`` stepped together in numpy.

    Sub-env ``i`` reseeded with seed ``s`` follows exactly the trajectory of a scalar
    ``ThreeDofArm-v0`` reset with seed ``s`` under the same actions (one batched dynamics
    function serves both). ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (as
    gymnasium's ``SyncVectorEnv`` does); a list gives one seed per sub-env.

    Autoreset follows gymnasium 1.x's ``NEXT_STEP`` mode: the step after a sub-env ends
    returns its first observation of the new episode, with reward 0 and both flags False.
    Episodes are truncated after the scenario's ``duration`` or ``max_episode_steps``
    periods, whichever comes first.

    ``info`` holds arrays over the sub-envs (each with gymnasium's ``_key`` mask): ``time`` [s],
    ``error`` [deg], ``u`` [V], ``f`` [deg/s^2], ``b`` [1/s], ``failure``, and ``u_applied`` [V]
    with a delay or a lag; at a reset, and in a step where sub-envs started new episodes,
    ``params``: the true parameters (privileged) of every sub-env, a dict of ``(num_envs, 3)``
    arrays, its mask the sub-envs that started (see the scalar env), and ``reference_kind``, a
    ``(num_envs,)`` array of each sub-env's reference kind, with the same mask. Arguments are those of
    :class:`~astsmc_gym.env.ThreeDofArmEnv` plus ``num_envs`` and ``max_episode_steps``.
    ``reset(options=...)`` accepts the scalar env's options (they apply to the sub-envs being
    reset, for that episode) and gymnasium's ``reset_mask``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50, "autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | Path | Scenario | Mapping[str, Any] = "randomized",
        dt: float = DT,
        u_max: float = U_MAX,
        obs_noise: float | tuple[float, float] = 0.0,
        max_episode_steps: int | None = 10_000,
        render_mode: str | None = None,
    ) -> None:
        if not (isinstance(num_envs, int | np.integer) and not isinstance(num_envs, bool) and num_envs >= 1):
            raise ValueError(f"num_envs: expected a positive integer, got {num_envs!r}")
        if num_envs > MAX_NUM_ENVS:
            raise ValueError(f"num_envs: {num_envs} episodes is more than the limit of {MAX_NUM_ENVS} per vector env")
        if max_episode_steps is not None and not (
            isinstance(max_episode_steps, int | np.integer) and max_episode_steps >= 1
        ):
            raise ValueError(f"max_episode_steps: expected a positive integer or None, got {max_episode_steps!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: {render_mode!r} is not one of {self.metadata['render_modes']}")
        self.num_envs = int(num_envs)
        self.scenario = resolve_scenario(scenario)
        self.dt, self.u_max = check_settings(dt, u_max)
        self.obs_noise = parse_noise(obs_noise)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.single_action_space, self.single_observation_space = self._spaces()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._batch = self._make_batch(self.num_envs)
        self._rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._b = np.zeros((self.num_envs, N_JOINTS))
        self._params: dict[str, np.ndarray] = {}  #: each sub-env's true parameters (privileged)
        self._kinds: tuple[str, ...] = ("",) * self.num_envs  #: each sub-env's reference kind
        self._prev_done = np.zeros(self.num_envs, dtype=bool)
        self._time = np.zeros(self.num_envs)  #: time into each sub-env's episode [s]
        self._mask = np.ones(self.num_envs, dtype=bool)
        self._started = False
        self._last_obs = np.zeros((self.num_envs, *self.single_observation_space.shape), dtype=np.float32)
        self._renderer: Any = None

    @property
    def episode_params(self) -> dict[str, np.ndarray]:
        """Every sub-env's true parameters now, a dict of read-only ``(num_envs, 3)`` arrays
        (privileged: for oracles and asymmetric critics; what ``info["params"]`` hands out).
        """
        return self._params

    @property
    def reference_kinds(self) -> tuple[str, ...]:
        """The kind of each sub-env's current reference (``"steps"``, ``"min-jerk"``,
        ``"sine"`` or ``"sines"``; under a mixture, the spec its episode drew), ``num_envs``
        entries; ``""`` before the first reset. Not privileged: the reference is observed.
        """
        return self._kinds

    @property
    def episode_time(self) -> np.ndarray:
        """Time into each sub-env's episode [s], ``(num_envs,)`` (a copy)."""
        return np.array(self._time, dtype=np.float64)

    def _spaces(self) -> tuple[spaces.Box, spaces.Box]:
        """Action and observation space of one sub-env (a derived env may change them)."""
        return (
            spaces.Box(-self.u_max, self.u_max, (N_JOINTS,), np.float32),
            spaces.Box(-OBS_BOUND, OBS_BOUND, (OBS_SIZE,), np.float32),
        )

    def _max_periods(self) -> int | None:
        """``max_episode_steps`` in control periods (a derived env's steps may be longer)."""
        return self.max_episode_steps

    def _make_batch(self, n: int) -> ArmBatch:
        """The batch that simulates the sub-envs (a derived env may run another)."""
        return ArmBatch(n, self.dt, self.u_max, self.obs_noise)

    # ------------------------------------------------------------------ seeding and resets
    def _seed(self, seed: int | Sequence[int | None] | None) -> None:
        if seed is None:
            return
        if isinstance(seed, int | np.integer):
            seeds: Sequence[int | None] = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: expected an int or a list of {self.num_envs} seeds, got {len(seeds)} seeds")
        for i, s in enumerate(seeds):
            if s is not None:
                self._rngs[i] = seeding.np_random(int(s))[0]

    def rng_states(self, rows: Sequence[int] | np.ndarray | None = None) -> list[dict[str, Any]]:
        """The generator states of sub-envs ``rows`` (all by default): each a copy of its
        ``bit_generator.state`` (a PCG64 state, plain ints), from which its next episode is drawn.
        """
        rows = range(self.num_envs) if rows is None else rows
        return [self._rngs[int(r)].bit_generator.state for r in rows]

    def set_rng_states(self, rows: Sequence[int] | np.ndarray, states: Sequence[Mapping[str, Any]]) -> None:
        """Set the generators of sub-envs ``rows`` to ``states`` (as :meth:`rng_states` gives
        them): their next resets draw what those generators would have drawn.

        Raises:
            ValueError: for a state that is not a PCG64 state (numpy's own check).
        """
        for r, state in zip(rows, states, strict=True):
            rng = np.random.Generator(np.random.PCG64())
            try:
                rng.bit_generator.state = dict(state)
            except (TypeError, ValueError, KeyError) as e:
                raise ValueError(f"rng state of sub-env {int(r)}: {e}") from None
            self._rngs[int(r)] = rng

    def _reset_rows(self, rows: np.ndarray, options: Mapping[str, Any] | None) -> tuple[np.ndarray, np.ndarray]:
        scenario = episode_scenario(self.scenario, options)
        episodes, noise_seeds = [], []
        for r in rows:
            episode, noise_seed = draw_episode(scenario, self._rngs[r], self.dt)
            episodes.append(episode)
            noise_seeds.append(noise_seed)
        steps = round(scenario.duration / self.dt)
        cap = self._max_periods()
        limit = steps if cap is None else min(steps, cap)
        obs, f = self._batch.load(rows, episodes, noise_seeds, [limit] * len(rows))
        b = self._b.copy()  # a new read-only array: infos handed out earlier never change
        b[rows] = np.concatenate([e.plant.b for e in episodes])
        b.setflags(write=False)
        self._b = b
        params = {k: v.copy() for k, v in self._params.items()}  # new arrays, as for b
        for r, e in zip(rows, episodes, strict=True):
            for k, v in e.params().items():
                params.setdefault(k, np.zeros((self.num_envs, N_JOINTS), dtype=v.dtype))[r] = v
        for v in params.values():
            v.setflags(write=False)
        self._params = params
        kinds = list(self._kinds)
        for r, e in zip(rows, episodes, strict=True):
            kinds[r] = e.reference.kind
        self._kinds = tuple(kinds)
        return obs, f

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all sub-envs, or those in ``options["reset_mask"]``."""
        self._seed(seed)
        if options is not None and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"reset_mask: expected a bool array of shape ({self.num_envs},), got {mask!r}")
            if not self._started and not mask.all():
                raise ValueError("reset_mask: the first reset must reset every sub-env")
        else:
            mask = np.ones(self.num_envs, dtype=bool)
        rows = np.flatnonzero(mask)
        obs_rows, f_rows = self._reset_rows(rows, options)
        self._time = self._batch.steps_done() * self.dt
        self._started = True
        self._prev_done[rows] = False
        obs = self._last_obs.copy()
        obs[rows] = obs_rows
        self._last_obs = obs
        f = np.zeros((self.num_envs, N_JOINTS))
        f[rows] = f_rows
        info = self._info(
            self._batch.error(), np.zeros((self.num_envs, N_JOINTS)), f, np.zeros(self.num_envs, dtype=bool)
        )
        info["params"], info["_params"] = self._params, mask.copy()
        info["reference_kind"], info["_reference_kind"] = np.array(self._kinds), mask.copy()
        return obs, info

    # ------------------------------------------------------------------ stepping
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Apply ``actions`` [V], shape ``(num_envs, 3)``, for one control period."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = check_action(actions, (self.num_envs, *self.single_action_space.shape))
        res = self._batch.step(a)
        obs, reward, terminated, truncated = res.obs, res.reward, res.failed, res.truncated
        self._time = res.time
        error, u, f = res.error, res.u, res.f
        extra = res.extra or {}
        if self._prev_done.any():
            rows = np.flatnonzero(self._prev_done)
            for v in extra.values():  # the discarded step of a row that is starting over
                v[rows] = 0.0
            obs_rows, f_rows = self._reset_rows(rows, None)
            obs[rows] = obs_rows
            self._time[rows] = 0.0
            reward[rows] = 0.0
            terminated[rows] = False
            truncated[rows] = False
            error[rows] = self._batch.error(rows)
            u[rows] = 0.0
            f[rows] = f_rows
        started = self._prev_done.copy()
        self._prev_done = terminated | truncated
        self._last_obs = obs
        info = self._info(error, u, f, terminated)
        if started.any():  # the true parameters and reference kinds of the episodes that started now
            info["params"], info["_params"] = self._params, started
            info["reference_kind"], info["_reference_kind"] = np.array(self._kinds), started
        for k, v in extra.items():
            info[k], info[f"_{k}"] = v, self._mask
        return obs, reward, terminated, truncated, info

    def _info(self, error: np.ndarray, u: np.ndarray, f: np.ndarray, failure: np.ndarray) -> dict[str, Any]:
        m = self._mask
        return {
            "time": self._time,
            "_time": m,
            "error": error,
            "_error": m,
            "u": u,
            "_u": m,
            "f": f,
            "_f": m,
            "b": self._b,
            "_b": m,
            "failure": failure,
            "_failure": m,
        }

    @property
    def state(self) -> np.ndarray:
        """True states (theta [deg], theta_d [deg/s]) as a copy, shape ``(num_envs, 2, 3)``."""
        return self._batch.true_state()

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One ``rgb_array`` frame per sub-env (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        from astsmc_gym.rendering import ArmRenderer

        if self._renderer is None:
            self._renderer = ArmRenderer("rgb_array", fps=self.metadata["render_fps"])
        b, t = self._batch, self._batch.steps_done() * self.dt
        return tuple(
            self._renderer.render(theta=b.theta[i], theta_ref=b.ref_buf[i, 0:3], time=float(t[i]))
            for i in range(self.num_envs)
        )

    def close_extras(self, **kwargs: Any) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
