"""The native vector env as a stable-baselines3 ``VecEnv``.

SB3 resets a finished sub-env within the same step and returns the episode's last
observation in ``info["terminal_observation"]``; gymnasium's native vector env resets on the
next step. :class:`NativeVecEnv` bridges the two with a masked reset, so SB3 trains on the
numpy batch directly (no per-sub-env Python objects). Wrap it in SB3's ``VecMonitor`` for
episode statistics.

:class:`PerJointVecEnv` does the same for a per-joint policy (:mod:`astsmc_gym.per_joint`):
each episode of the residual env is three sub-envs, one per joint, with joint i's 14 entries,
one action and joint i's share of the reward.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from astsmc_gym.params import N_JOINTS
from astsmc_gym.per_joint import joint_action_space, joint_observation_space, split_joints

__all__ = ["NativeVecEnv", "PerJointVecEnv"]


class NativeVecEnv(VecEnv):
    """SB3's ``VecEnv`` interface over a gymnasium native ``VectorEnv`` (ours)."""

    def __init__(self, venv: Any) -> None:
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def _venv_seeds(self) -> list[int] | None:
        """The seeds :meth:`seed` gave, one per episode of the native env (None: none given)."""
        return self._seeds[: self.venv.num_envs] if any(s is not None for s in self._seeds) else None

    def reset(self) -> np.ndarray:
        """Reset every sub-env (with the seeds given to :meth:`seed`, if any)."""
        obs, _ = self.venv.reset(seed=self._venv_seeds())
        self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Remember the actions for :meth:`step_wait`."""
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)

    def step_wait(self) -> VecEnvStepReturn:
        """Step all sub-envs; finished ones are reset at once (SB3's convention)."""
        obs, reward, term, trunc, _ = self.venv.step(self._actions)
        done = term | trunc
        infos: list[dict[str, Any]] = [
            {"TimeLimit.truncated": bool(trunc[i] and not term[i]), "failure": bool(term[i])}
            for i in range(self.num_envs)
        ]
        if done.any():
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = obs[i].copy()
            fresh, _ = self.venv.reset(options={"reset_mask": done})
            obs = obs.copy()
            obs[done] = fresh[done]
        return obs, reward.astype(np.float32), done, infos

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
    -w_i mean_k (e_i[k] / 10 deg)^2 (the rate penalty is not scaled); None is (1, 1, 1).
    The leaderboard's metric is the mean over joints of RMS_i, whose change for a change of
    joint i's mean square is 1 / (2 RMS_i): weights proportional to 1 / RMS_i at the operating
    point make the sum of the joints' rewards the metric's first-order change.
    """

    def __init__(self, venv: Any, joint_weights: Any = None) -> None:
        if joint_weights is None:
            self._weights = None
        else:
            w = np.asarray(joint_weights, dtype=np.float64)
            if w.shape != (N_JOINTS,) or not (np.all(np.isfinite(w)) and np.all(w > 0)):
                raise ValueError(f"joint_weights: expected 3 positive numbers, got {joint_weights!r}")
            self._weights = w
        self.venv = venv
        self._batch = venv._batch
        self._batch.joint_rewards = True
        VecEnv.__init__(self, N_JOINTS * venv.num_envs, joint_observation_space(), joint_action_space())
        self._actions = None

    def reset(self) -> np.ndarray:
        """Reset every episode (with the seeds given to :meth:`seed`, if any)."""
        obs, _ = self.venv.reset(seed=self._venv_seeds())
        self._reset_seeds()
        return split_joints(obs)

    def step_async(self, actions: np.ndarray) -> None:
        """Gather the per-joint actions into the episodes' (n, 3)."""
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.venv.num_envs, N_JOINTS)

    def step_wait(self) -> VecEnvStepReturn:
        """Step all episodes; each joint gets its share of the reward; finished episodes are
        reset at once (SB3's convention).
        """
        obs, _, term, trunc, info = self.venv.step(self._actions)
        joint = info["joint_reward"]
        if self._weights is not None:
            joint = joint + (self._weights - 1.0) * info["joint_error_reward"]
        reward = np.asarray(joint, dtype=np.float32).reshape(-1)
        ended = term | trunc  # per episode; its three joints end together
        done = np.repeat(ended, N_JOINTS)
        t, tr = np.repeat(term, N_JOINTS), np.repeat(trunc, N_JOINTS)
        infos: list[dict[str, Any]] = [
            {"TimeLimit.truncated": bool(tr[i] and not t[i]), "failure": bool(t[i])} for i in range(self.num_envs)
        ]
        split = split_joints(obs)
        if done.any():
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = split[i].copy()
            fresh, _ = self.venv.reset(options={"reset_mask": ended})
            split[done] = split_joints(fresh)[done]
        return split, reward, done, infos
