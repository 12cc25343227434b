"""One residual policy shared by the three joints (parameter sharing across joints).

The plant is decoupled: joint i's acceleration depends on u_i, theta_i and theta_d_i only
(theta_dd_i = a_i u_i + b_i theta_d_i + c_i theta_i + f_i). A policy that maps all 33 entries
of the residual observation to three voltages can still couple them, and does: it learns to
move one joint when another's reference steps. A per-joint policy cannot. It sees joint i's
11 entries of the residual observation (:mod:`astsmc_gym.residual`'s table, rows i, 3 + i, ...,
30 + i) and a one-hot code of i, and returns joint i's action; the same weights serve the three
joints, so every decision gives it three transitions to learn from.

Per-joint observation (14 entries, float32, scaled as in the residual observation):

=====  ====================================================  ==========
Num    entry (joint i)                                       divided by
=====  ====================================================  ==========
0      tracking error e_i [deg]                              10
1      error rate e_d,i [deg/s]                              100
2      reference theta_ref,i [deg]                           45
3      reference rate [deg/s]                                100
4      reference acceleration [deg/s^2]                      1000
5      joint rate theta_d,i [deg/s]                          100
6      ASTSMC's s_i [deg/s]                                  100
7      ASTSMC's z_i [deg/s^2]                                1000
8      ASTSMC's b_hat,i [1/s]                                300
9      ASTSMC's last command u_i [V]                         10
10     the agent's previous action a_i                       1
11-13  one-hot code of the joint (1, 0, 0), (0, 1, 0), ...   1
=====  ====================================================  ==========

With the residual env's ``observer`` (39 entries), joint i's two extra entries (its error
integral and disturbance estimate, rows 33 + i and 36 + i) come after entry 10, and the code
is at 13-15 (16 entries).

With the residual env's adaptation channel (``adaptation_range`` > 1, actions ``(6,)``: the
voltages a, then the adaptation channel b), the per-joint policy returns two actions, (a_i,
b_i), and the arm's action is (a_1, a_2, a_3, b_1, b_2, b_3). The gain channel
(``gain_range`` > 1) adds g_i last in the same way: one action per channel and joint.

Its reward is joint i's share of the residual env's reward: -mean_k (e_i[k] / 10 deg)^2 minus
``rate_penalty * |r_i - r_prev,i| / residual_limit``; the mean of the three is the residual
env's reward.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from astsmc_gym.params import N_JOINTS
from astsmc_gym.residual import FEATURE_CLIP, OBSERVER_OBS_SIZE, RESIDUAL_OBS_SIZE

__all__ = [
    "JOINT_OBS_SIZE",
    "JointSharedAgent",
    "joint_action_space",
    "joint_observation_space",
    "merge_joint_actions",
    "split_joints",
]

PER_JOINT_FEATURES = RESIDUAL_OBS_SIZE // N_JOINTS  #: 11 entries of each joint
JOINT_OBS_SIZE = PER_JOINT_FEATURES + N_JOINTS  #: those and the joint's one-hot code
_ONE_HOT = np.eye(N_JOINTS, dtype=np.float32)


def joint_observation_space(residual_obs_size: int = RESIDUAL_OBS_SIZE) -> spaces.Box:
    """The per-joint policy's observation space for a residual observation of
    ``residual_obs_size`` entries: ``Box(-10, 10, (14,))`` (16 with the observer's 39).
    """
    return spaces.Box(-FEATURE_CLIP, FEATURE_CLIP, (residual_obs_size // N_JOINTS + N_JOINTS,), np.float32)


def joint_action_space(channels: int = 1) -> spaces.Box:
    """The per-joint policy's action space, ``Box(-1, 1, (channels,))``: joint i's voltage
    action a_i, then (with the adaptation channel) its b_i.
    """
    return spaces.Box(-1.0, 1.0, (channels,), np.float32)


def split_joints(features: np.ndarray) -> np.ndarray:
    """Residual observations ``(m, 33)`` as per-joint observations ``(3 m, 14)`` (``(m, 39)``
    as ``(3 m, 16)``): row ``3 r + i`` is joint i of observation r (the table in the module
    docstring).
    """
    f = np.asarray(features, dtype=np.float32)
    if f.ndim != 2 or f.shape[1] not in (RESIDUAL_OBS_SIZE, OBSERVER_OBS_SIZE):
        raise ValueError(
            f"features: expected shape (m, {RESIDUAL_OBS_SIZE}) or (m, {OBSERVER_OBS_SIZE}) (observer), got {f.shape}"
        )
    m, per = f.shape[0], f.shape[1] // N_JOINTS
    per_joint = f.reshape(m, per, N_JOINTS).transpose(0, 2, 1)  # (m, 3, 11 or 13)
    codes = np.broadcast_to(_ONE_HOT, (m, N_JOINTS, N_JOINTS))
    return np.concatenate((per_joint, codes), axis=2).reshape(m * N_JOINTS, per + N_JOINTS)


def merge_joint_actions(actions: np.ndarray, channels: int = 1) -> np.ndarray:
    """Per-joint actions ``(3 m, channels)`` (or ``(3 m,)`` for one channel) back as actions of
    the arm ``(m, 3 channels)``: channel c of joint i goes to entry 3 c + i.
    """
    a = np.asarray(actions)
    if a.size % (N_JOINTS * channels):
        raise ValueError(f"actions: expected 3 m per-joint actions ({channels} entries each), got {a.size} entries")
    return a.reshape(-1, N_JOINTS, channels).transpose(0, 2, 1).reshape(-1, N_JOINTS * channels)


class JointSharedAgent:
    """A per-joint agent (anything with SB3's ``predict``, trained on 14 entries, or 16 with
    the observer, and ``channels`` actions) as an agent of the residual env: ``predict`` takes
    residual observations ``(m, 33)`` or ``(33,)`` (39 with the observer) and returns the three
    joints' actions ``(m, 3 channels)`` or ``(3 channels,)``.
    """

    def __init__(self, agent: Any, channels: int = 1) -> None:
        self.agent, self.channels = agent, int(channels)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, None]:
        """The three joints' actions from one call of the per-joint agent (SB3's signature)."""
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        a, _ = self.agent.predict(split_joints(obs.reshape(-1, obs.shape[-1])), deterministic=deterministic)
        merged = merge_joint_actions(a, self.channels)
        return (merged[0] if single else merged), None
