"""The policy contract of ``ThreeDofArm-v0``: the observation's parts, gain checks, batched
state, and stable-baselines3's calling convention. The fixed baselines
(:mod:`astsmc_baselines`) and the residual agent's policy build on it.

A policy is called like an SB3 model::

    action, state = policy.predict(observation, state=None, episode_start=None, deterministic=True)

``observation`` is one observation ``(15,)`` or a batch ``(n, 15)`` of ``ThreeDofArm-v0``;
``action`` is the voltage [V] of the same leading shape. The controller's memory (integrators,
adaptive estimates) is ``state``: a tuple of arrays of shape ``(n, 3)``. Passing back the state
that the previous call returned (as SB3's ``evaluate_policy`` does) and passing ``None`` (the
policy then uses the state it keeps itself) are equivalent. Rows whose ``episode_start`` is
True start from the initial state, so one object drives ``n`` episodes at once and resets each
at its own episode boundary.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from astsmc_gym.params import DT, N_JOINTS, A, C

__all__ = ["BatchedPolicy", "Observation", "check_gain", "split_observation"]


class Observation(NamedTuple):
    """The parts of a batch of observations, float64 arrays of shape ``(n, 3)``."""

    theta_ref: np.ndarray  #: reference angle [deg]
    theta_ref_d: np.ndarray  #: reference rate [deg/s]
    theta_ref_dd: np.ndarray  #: reference acceleration [deg/s^2]
    theta: np.ndarray  #: joint angle [deg]
    theta_d: np.ndarray  #: joint rate [deg/s]


def split_observation(obs: np.ndarray) -> Observation:
    """Split ``(n, 15)`` observations into their parts (layout of ``ThreeDofArm-v0``)."""
    o = np.asarray(obs, dtype=np.float64)
    return Observation(o[:, 0:3], o[:, 3:6], o[:, 6:9], o[:, 9:12], o[:, 12:15])


def check_gain(name: str, value: Any, *, allow_zero: bool = False) -> np.ndarray:
    """A gain as a per-joint array of shape (3,): a number or three numbers, finite and
    positive (or non-negative with ``allow_zero``).

    Raises:
        ValueError: naming the gain, when the value has another shape, is not a number, is
            NaN or infinite, or is negative (or zero, unless allowed).

    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"gain {name}: expected a number or {N_JOINTS} numbers, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(N_JOINTS, float(arr))
    if arr.shape != (N_JOINTS,):
        raise ValueError(f"gain {name}: expected a number or {N_JOINTS} numbers (one per joint), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"gain {name}: must be finite, got {arr.tolist()}")
    if np.any(arr < 0) or (not allow_zero and np.any(arr == 0)):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"gain {name}: must be {bound} on every joint, got {arr.tolist()}")
    return arr


class BatchedPolicy:
    """Base of the fixed policies: state bookkeeping and the SB3 ``predict`` convention.

    Subclasses define :meth:`initial_state` (a tuple of ``(n, 3)`` arrays for ``n`` fresh
    episodes) and :meth:`control` (one control period: observation parts and state in,
    unsaturated voltage [V] and next state out). The env saturates the voltage.

    Args:
        dt: control period [s]; must equal the env's ``dt``.
        a: input gain a_i the controller assumes [deg/s^2/V] (the paper's by default).
        c: position coefficient c_i the controller assumes [1/s^2].

    """

    name = "policy"

    def __init__(self, dt: float = DT, a: Any = A, c: Any = C) -> None:
        if not (isinstance(dt, int | float | np.floating) and np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: expected a positive control period in seconds, got {dt!r}")
        self.dt = float(dt)
        self.a = check_gain("a", a)
        self.c = np.asarray(c, dtype=np.float64) * np.ones(N_JOINTS)
        if self.c.shape != (N_JOINTS,) or not np.all(np.isfinite(self.c)):
            raise ValueError(f"c: expected a number or {N_JOINTS} finite numbers, got {c!r}")
        self._state: tuple[np.ndarray, ...] | None = None
        self.last: dict[str, np.ndarray] = {}

    # -------------------------------------------------------------- to override
    def initial_state(self, n: int) -> tuple[np.ndarray, ...]:
        """The controller's memory for ``n`` fresh episodes."""
        return ()

    def control(self, obs: Observation, state: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """One period: ``(u [V], next state)``. Also fill :attr:`last` with internals."""
        raise NotImplementedError

    # -------------------------------------------------------------- API
    def reset(self) -> None:
        """Forget the kept state (the next call starts every episode afresh)."""
        self._state = None

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """Voltage [V] for ``observation`` ``(15,)`` or ``(n, 15)``; see the module docstring.

        ``deterministic`` is accepted for SB3 compatibility; fixed policies are deterministic.
        """
        obs = np.asarray(observation)
        single = obs.ndim == 1
        if single:
            obs = obs[None, :]
        if obs.ndim != 2 or obs.shape[1] != 15:
            raise ValueError(f"observation: expected shape (15,) or (n, 15), got {np.shape(observation)}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("observation: must be finite")
        n = obs.shape[0]
        if state is None:
            state = self._state
        if state is None or (len(state) and state[0].shape[0] != n):
            state = self.initial_state(n)
        else:
            state = tuple(np.array(s, dtype=np.float64, copy=True) for s in state)
            if episode_start is not None:
                start = np.asarray(episode_start, dtype=bool).reshape(-1)
                if start.shape != (n,):
                    raise ValueError(f"episode_start: expected {n} flags, got shape {np.shape(episode_start)}")
                if start.any():
                    fresh = self.initial_state(int(start.sum()))
                    for s, f in zip(state, fresh, strict=True):
                        s[start] = f
        u, new_state = self.control(split_observation(obs), state)
        self._state = new_state
        action = u.astype(np.float32)
        return (action[0] if single else action), new_state

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dt={self.dt})"
