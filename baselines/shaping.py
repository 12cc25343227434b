r"""A controller tracking a shaped reference: the reference's jumps handed over smoothly.

A step in the reference makes Table 1's ASTSMC's tracking error e jump; once the arm is on the
surface s = e_d + n e = 0 the error then decays as exp(-n t), with n = 2 1/s a time constant
of 0.5 s. A reference prefilter is the classical remedy: the base controller tracks

.. math::

    r' = r - \delta, \qquad \dot r' = \dot r - \dot\delta, \qquad \ddot r' = \ddot r - \ddot\delta,
    \qquad \ddot\delta = -\omega^2 \delta - 2 \omega \dot\delta,

per joint, where delta [deg] holds the part of the reference's jumps not yet handed to the
base: at each control period delta grows by the reference's increment that its rate does not
explain, r[k] - r[k-1] - tau (r_d[k] + r_d[k-1]) / 2 (a step's height; O(tau^3) on a smooth
reference), and
decays critically damped at the bandwidth omega [rad/s]. An episode starts with delta = r - theta
and delta_d = r_d - theta_d, so the shaped reference starts where the arm is. On a smooth
reference that starts at the arm the base sees the reference itself, up to that O(tau^3) leak.

This is the rival of a learned reference shaper (:mod:`astsmc_eval.analysis.reference_shaping`
scores it): a fast omega moves the arm fast, and on Table 1's adaptation (db_hat/dt =
-kappa theta_d s) a fast arm is what makes the command chatter (docs/residual-rl.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from astsmc_baselines.smc import SuperTwistingSMC
from astsmc_gym.policy import BatchedPolicy, Observation, check_gain

__all__ = ["ReferenceShaping"]


class ReferenceShaping(BatchedPolicy):
    """``base`` tracking the shaped reference of the module docstring.

    Args:
        base: the super-twisting controller that tracks the shaped reference (its dt, a, c are
            this policy's).
        omega: the prefilter's bandwidth [rad/s], a number or one per joint, > 0.

    State (per episode and joint): the base's state, then ``(r_prev [deg], r_d_prev [deg/s],
    delta [deg], delta_d [deg/s])``, the last period's reference and rate (NaN before an
    episode's first period) and the prefilter's. :attr:`last` holds
    the base's internals and ``delta``.
    """

    name = "reference-shaping"

    def __init__(self, base: SuperTwistingSMC, omega: Any) -> None:
        super().__init__(base.dt, base.a, base.c)
        self.base = base
        self.omega = check_gain("omega", omega)
        if np.any(self.omega * self.dt >= 1.0):
            raise ValueError(f"omega: expected below 1 / dt = {1.0 / self.dt:g} rad/s, got {self.omega.tolist()}")
        self._n_base = len(base.initial_state(1))

    def initial_state(self, n: int) -> tuple[np.ndarray, ...]:
        """The base's fresh state, r_prev = r_d_prev = NaN (no period yet), delta = delta_d = 0."""
        nan, zero = np.full((n, 3), np.nan), np.zeros((n, 3))
        return (*self.base.initial_state(n), nan, nan.copy(), zero, zero.copy())

    def control(self, obs: Observation, state: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """One period: delta takes the reference's jump, the base acts on r - delta, delta decays."""
        base_state, (r_prev, r_d_prev, delta, delta_d) = state[: self._n_base], state[self._n_base :]
        first = np.isnan(r_prev)
        tau, w = self.dt, self.omega
        jump = np.where(first, 0.0, obs.theta_ref - r_prev - 0.5 * tau * (obs.theta_ref_d + r_d_prev))
        delta = np.where(first, obs.theta_ref - obs.theta, delta + jump)
        delta_d = np.where(first, obs.theta_ref_d - obs.theta_d, delta_d)
        delta_dd = -w * w * delta - 2.0 * w * delta_d
        shaped = Observation(
            obs.theta_ref - delta, obs.theta_ref_d - delta_d, obs.theta_ref_dd - delta_dd, obs.theta, obs.theta_d
        )
        u, base_next = self.base.control(shaped, base_state)
        self.last = {**self.base.last, "delta": delta}
        delta_d_next = delta_d + tau * delta_dd  # semi-implicit Euler (omega tau < 1: stable, accurate)
        nxt = (obs.theta_ref.copy(), obs.theta_ref_d.copy(), delta + tau * delta_d_next, delta_d_next)
        return u, (*base_next, *nxt)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(base={self.base!r}, omega={self.omega.tolist()})"
