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

    # how the native env's episodes map to SB3's sub-envs (one to one here)
    def _view(self, obs: np.ndarray) -> np.ndarray:
        """The sub-envs' observations from the episodes' ``(n, ...)``."""
        return obs

    def _per_sub_env(self, flags: np.ndarray) -> np.ndarray:
        """A per-episode array as one entry per sub-env."""
        return flags

    def _rewards(self, reward: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The sub-envs' rewards from the native step's reward and info."""
        return reward

    def reset(self) -> np.ndarray:
        """Reset every sub-env (with the seeds given to :meth:`seed`, if any)."""
        obs, _ = self.venv.reset(seed=self._venv_seeds())
        self._reset_seeds()
        return self._view(obs)

    def step_async(self, actions: np.ndarray) -> None:
        """Remember the actions for :meth:`step_wait`, one row per episode of the native env."""
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.venv.num_envs, -1)

    def step_wait(self) -> VecEnvStepReturn:
        """Step all sub-envs; finished ones are reset at once (SB3's convention)."""
        obs, reward, term, trunc, info = self.venv.step(self._actions)
        ended = term | trunc  # per episode of the native env
        done, t, tr = self._per_sub_env(ended), self._per_sub_env(term), self._per_sub_env(trunc)
        infos: list[dict[str, Any]] = [
            {"TimeLimit.truncated": bool(tr[i] and not t[i]), "failure": bool(t[i])} for i in range(self.num_envs)
        ]
        view = self._view(obs)
        if done.any():
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = view[i].copy()
            fresh, _ = self.venv.reset(options={"reset_mask": ended})
            view = view.copy()
            view[done] = self._view(fresh)[done]
        return view, self._rewards(reward, info).astype(np.float32), done, infos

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

    def __init__(self, venv: Any, joint_weights: Any = None) -> None:
        if joint_weights is None:
            self._weights = None
        else:
            w = np.asarray(joint_weights, dtype=np.float64)
            if w.shape != (N_JOINTS,) or not (np.all(np.isfinite(w)) and np.all(w > 0)):
                raise ValueError(f"joint_weights: expected 3 positive numbers, got {joint_weights!r}")
            self._weights = w
        self.venv = venv
        venv._batch.joint_rewards = True
        size = venv.single_observation_space.shape[0]
        VecEnv.__init__(self, N_JOINTS * venv.num_envs, joint_observation_space(size), joint_action_space())
        self._actions = None

    def _view(self, obs: np.ndarray) -> np.ndarray:
        """Joint i of episode r is sub-env ``3 r + i``."""
        return split_joints(obs)

    def _per_sub_env(self, flags: np.ndarray) -> np.ndarray:
        """The three joints of an episode end together."""
        return np.repeat(flags, N_JOINTS)

    def _rewards(self, reward: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Each joint's share of the reward, its error term weighted by ``joint_weights``."""
        joint = info["joint_reward"]
        if self._weights is not None:
            joint = joint + (self._weights - 1.0) * info["joint_error_reward"]
        return np.asarray(joint).reshape(-1)
