"""The native vector env as a stable-baselines3 ``VecEnv``.

SB3 resets a finished sub-env within the same step and returns the episode's last
observation in ``info["terminal_observation"]``; gymnasium's native vector env resets on the
next step. :class:`NativeVecEnv` bridges the two with a masked reset, so SB3 trains on the
numpy batch directly (no per-sub-env Python objects). Wrap it in SB3's ``VecMonitor`` for
episode statistics.

:class:`PerJointVecEnv` does the same for a per-joint policy (:mod:`astsmc_gym.per_joint`):
each episode of the residual env is three sub-envs, one per joint, with joint i's 14 entries,
one action and joint i's share of the reward.

With ``privileged=True`` either appends the episodes' privileged features
(:mod:`astsmc_gym.privileged`: true parameters and time, 14 entries per joint, or those of
``privileged_names``) after the
observation, for an asymmetric critic (:mod:`astsmc_train.asymmetric`): an episode's 3 x 14
after its 33 (or 39) entries, a joint's 14 after its own 14 (or 16). ``actor_entries`` is the
number of leading entries the policy may read; the rest are the critic's alone.

Both keep an :class:`EpisodeRecord` of what determines the env's state: for each episode
row, the state of its generator just before its current episode was drawn, and the actions of
the steps since the oldest of those episodes began (at most one episode's worth).
:meth:`NativeVecEnv.replay` puts a freshly built env in the same state by drawing those
episodes again and stepping them with those actions: a checkpoint saves this record (data
only) instead of the env's internals, so a resumed run continues its episodes bit for bit, and
whatever the record holds, the env is only ever in a state its own reset and step produce.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from astsmc_gym.params import N_JOINTS
from astsmc_gym.per_joint import joint_action_space, joint_observation_space, merge_joint_actions, split_joints
from astsmc_gym.privileged import check_privileged_names, privileged_features

__all__ = ["EpisodeRecord", "NativeVecEnv", "PerJointVecEnv"]


class EpisodeRecord(NamedTuple):
    """What determines a :class:`NativeVecEnv`'s state after its last step (``n`` episode
    rows of the native env, ``L`` steps).
    """

    actions: np.ndarray  #: ``(L, n, 3)`` float32: the native env's actions of the last L steps, oldest first
    starts: np.ndarray  #: ``(n,)`` int64 in [0, L]: the step of ``actions`` before which each row's episode began
    rngs: list[dict[str, Any]]  #: each row's generator state just before that episode was drawn (PCG64)


class NativeVecEnv(VecEnv):
    """SB3's ``VecEnv`` interface over a gymnasium native ``VectorEnv`` (ours)."""

    def __init__(self, venv: Any, privileged: bool = False, privileged_names: Sequence[str] | None = None) -> None:
        self.venv = venv
        self.privileged = bool(privileged)
        self.privileged_names = check_privileged_names(privileged_names)
        obs_space = venv.single_observation_space
        self.actor_entries = int(obs_space.shape[0])
        space = self._with_privileged(obs_space, N_JOINTS)
        super().__init__(venv.num_envs, space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._init_record()

    def _init_record(self) -> None:
        """An empty :class:`EpisodeRecord` (before the first reset)."""
        n = self.venv.num_envs
        self._log: list[np.ndarray] = []  # the actions of steps _log_start, _log_start + 1, ...
        self._log_start = 0
        self._steps = 0  # steps since the first reset
        self._starts = np.zeros(n, dtype=np.int64)  # the step before which each row's episode began
        self._rngs_before: list[dict[str, Any]] = []  # each row's generator state before that episode

    def _venv_seeds(self) -> list[int] | None:
        """The seeds :meth:`seed` gave, one per episode of the native env (None: none given)."""
        return self._seeds[: self.venv.num_envs] if any(s is not None for s in self._seeds) else None

    def _view(self, obs: np.ndarray) -> np.ndarray:
        """The sub-envs' observations from the episodes' ``(n, ...)``, with the privileged
        features of the episodes the env holds now when ``privileged``.
        """
        view = self._split(obs)
        if not self.privileged:
            return view
        features = privileged_features(self.venv.episode_params, self.venv.episode_time, self.privileged_names)
        return np.concatenate([view, self._split_features(features)], axis=1)

    # how the native env's episodes map to SB3's sub-envs (one to one here)
    def _split(self, obs: np.ndarray) -> np.ndarray:
        """The sub-envs' observations from the episodes' ``(n, ...)``."""
        return obs

    def _split_features(self, features: np.ndarray) -> np.ndarray:
        """The sub-envs' privileged features from the episodes' ``(n, 3, P)``."""
        return features.reshape(len(features), -1)

    def _with_privileged(self, space: spaces.Box, joints: int) -> spaces.Box:
        """``space`` with ``joints`` x the privileged entries more (bounded as the
        observation's) when ``privileged``; else ``space``.
        """
        if not self.privileged:
            return space
        size = space.shape[0] + joints * len(self.privileged_names)
        return spaces.Box(float(space.low.min()), float(space.high.max()), (size,), np.float32)

    def _per_sub_env(self, flags: np.ndarray) -> np.ndarray:
        """A per-episode array as one entry per sub-env."""
        return flags

    def _rewards(self, reward: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The sub-envs' rewards from the native step's reward and info."""
        return reward

    def reset(self) -> np.ndarray:
        """Reset every sub-env (with the seeds given to :meth:`seed`, if any)."""
        seeds = self._venv_seeds()
        before = self.venv.rng_states()
        for i, s in enumerate(seeds or []):
            if s is not None:  # the generator the seed gives, as the native env makes it
                before[i] = seeding.np_random(int(s))[0].bit_generator.state
        obs, _ = self.venv.reset(seed=seeds)
        self._reset_seeds()
        self._init_record()
        self._rngs_before = before
        return self._view(obs)

    def step_async(self, actions: np.ndarray) -> None:
        """Remember the actions for :meth:`step_wait`, one row per episode of the native env."""
        self._actions = np.array(actions, dtype=np.float32).reshape(self.venv.num_envs, -1)  # a copy: it is logged

    def step_wait(self) -> VecEnvStepReturn:
        """Step all sub-envs; finished ones are reset at once (SB3's convention)."""
        obs, reward, term, trunc, info = self.venv.step(self._actions)
        self._log.append(self._actions)
        self._steps += 1
        ended = term | trunc  # per episode of the native env
        done, t, tr = self._per_sub_env(ended), self._per_sub_env(term), self._per_sub_env(trunc)
        infos: list[dict[str, Any]] = [
            {"TimeLimit.truncated": bool(tr[i] and not t[i]), "failure": bool(t[i])} for i in range(self.num_envs)
        ]
        view = self._view(obs)
        if done.any():
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = view[i].copy()
            rows = np.flatnonzero(ended)
            before = self.venv.rng_states(rows)
            fresh, _ = self.venv.reset(options={"reset_mask": ended})
            view = view.copy()
            view[done] = self._view(fresh)[done]
            self._restarted(rows, before)
        return view, self._rewards(reward, info).astype(np.float32), done, infos

    def _restarted(self, rows: np.ndarray, before: list[dict[str, Any]]) -> None:
        """Record that ``rows`` began episodes after the last step, drawn from ``before``;
        forget the actions no current episode needs.
        """
        for r, state in zip(rows, before, strict=True):
            self._rngs_before[r] = state
        self._starts[rows] = self._steps
        first = int(self._starts.min())
        if first > self._log_start:
            del self._log[: first - self._log_start]
            self._log_start = first

    # ------------------------------------------------------------------ the episode record
    def record(self) -> EpisodeRecord:
        """What determines the env's state now (see the module docstring); copies.

        Raises:
            RuntimeError: before the first reset.
        """
        if not self._rngs_before:
            raise RuntimeError("no episode record before the first reset")
        shape = (0, self.venv.num_envs, *self.venv.single_action_space.shape)
        actions = np.stack(self._log) if self._log else np.zeros(shape, dtype=np.float32)
        return EpisodeRecord(actions, self._starts - self._log_start, [dict(s) for s in self._rngs_before])

    def max_record_steps(self) -> int:
        """The most steps an :class:`EpisodeRecord` of this env holds: one episode's decisions."""
        venv = self.venv
        periods = round(venv.scenario.duration / venv.dt)
        settings = getattr(venv, "residual_settings", None)
        per = settings.decision_period if settings is not None else 1
        steps = -(-periods // per)
        return steps if venv.max_episode_steps is None else min(steps, int(venv.max_episode_steps))

    def replay(self, record: EpisodeRecord) -> tuple[np.ndarray, bool]:
        """Put the env in the state ``record`` describes: every row's episode drawn again from
        its generator state and stepped with the recorded actions, the rows that began later
        reset at their step (what a row did before its episode began does not matter). The
        record must have passed its checks (shapes, dtypes, finite actions, valid states).

        Returns:
            The sub-envs' observations (what SB3's ``_last_obs`` was) and whether every episode
            ran as recorded: False when one ended before the record says it began its
            successor (it is reset, as in training; the state is then a valid one that
            continues the record's episodes, but not the recorded run's).
        """
        actions, starts, rngs = record
        n = self.venv.num_envs
        self.venv.set_rng_states(range(n), rngs)
        obs, _ = self.venv.reset()
        as_recorded = True
        for t, a in enumerate(actions):
            obs, _, term, trunc, _ = self.venv.step(a)
            ended = term | trunc
            if (ended & (starts <= t)).any():  # a recorded episode ended before its time
                as_recorded = False
            due = np.flatnonzero(starts == t + 1)
            self.venv.set_rng_states(due, [rngs[r] for r in due])
            mask = ended.copy()
            mask[due] = True
            if mask.any():
                fresh, _ = self.venv.reset(options={"reset_mask": mask})
                obs = obs.copy()
                obs[mask] = fresh[mask]
        self._reset_seeds()
        self._init_record()
        self._log = list(actions)
        self._steps = len(actions)
        self._starts = np.array(starts, dtype=np.int64)
        self._rngs_before = [dict(s) for s in rngs]
        return self._view(obs), as_recorded

    def close(self) -> None:
        """Close the underlying env."""
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The underlying env's attribute, once per sub-env asked for."""
        return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the underlying env (shared by all sub-envs)."""
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of the underlying env once, for every sub-env asked for."""
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """The sub-envs are rows of one numpy batch, never wrapped."""
        return [False] * len(self._get_indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        """No images: the training env does not render."""
        return [None] * self.num_envs


class PerJointVecEnv(NativeVecEnv):
    """SB3's ``VecEnv`` over a native residual vector env of ``n`` episodes, as ``3 n``
    per-joint sub-envs: sub-env ``3 r + i`` is joint i of episode r (observation, action and
    reward as in :mod:`astsmc_gym.per_joint`). The three joints of an episode end together.

    ``joint_weights`` (w_1, w_2, w_3) scale each joint's error term,
    -w_i mean_k (e_i[k] / 10 deg)^2 and the env's L1 term with it (the rate penalty is not
    scaled); None is (1, 1, 1).
    The leaderboard's metric is the mean over joints of RMS_i, whose change for a change of
    joint i's mean square is 1 / (2 RMS_i): weights proportional to 1 / RMS_i at the operating
    point make the sum of the joints' rewards the metric's first-order change.
    """

    def __init__(
        self,
        venv: Any,
        joint_weights: Any = None,
        privileged: bool = False,
        privileged_names: Sequence[str] | None = None,
    ) -> None:
        if joint_weights is None:
            self._weights = None
        else:
            w = np.asarray(joint_weights, dtype=np.float64)
            if w.shape != (N_JOINTS,) or not (np.all(np.isfinite(w)) and np.all(w > 0)):
                raise ValueError(f"joint_weights: expected 3 positive numbers, got {joint_weights!r}")
            self._weights = w
        self.venv = venv
        self.privileged = bool(privileged)
        self.privileged_names = check_privileged_names(privileged_names)
        venv.report(joint_rewards=True)
        size = venv.single_observation_space.shape[0]
        self._channels = venv.single_action_space.shape[0] // N_JOINTS
        joint_space = joint_observation_space(size)
        self.actor_entries = int(joint_space.shape[0])
        VecEnv.__init__(
            self,
            N_JOINTS * venv.num_envs,
            self._with_privileged(joint_space, 1),
            joint_action_space(self._channels),
        )
        self._actions = None

    def step_async(self, actions: np.ndarray) -> None:
        """Remember the per-joint actions ``(3 n, channels)`` as the native env's ``(n, 3 channels)``."""
        self._actions = merge_joint_actions(np.array(actions, dtype=np.float32), self._channels)

    def _split(self, obs: np.ndarray) -> np.ndarray:
        """Joint i of episode r is sub-env ``3 r + i``."""
        return split_joints(obs)

    def _split_features(self, features: np.ndarray) -> np.ndarray:
        """Joint i's features of episode r for sub-env ``3 r + i``."""
        return features.reshape(-1, features.shape[-1])

    def _per_sub_env(self, flags: np.ndarray) -> np.ndarray:
        """The three joints of an episode end together."""
        return np.repeat(flags, N_JOINTS)

    def _rewards(self, reward: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Each joint's share of the reward, its error term weighted by ``joint_weights``."""
        joint = info["joint_reward"]
        if self._weights is not None:
            joint = joint + (self._weights - 1.0) * info["joint_error_reward"]
        return np.asarray(joint).reshape(-1)
