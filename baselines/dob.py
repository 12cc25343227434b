r"""A disturbance-observer servo on the nominal model: the classical rival that knows only the
paper's a, b_nom and c.

Per joint, the design model is theta_dd = a u + b_nom theta_d + c theta + d, where d lumps
everything the nominal model does not explain (the true b's mismatch, the vibration, the
friction). A reduced-order observer estimates d from the measured rate; the servo inverts the
nominal model with the estimate and feeds the reference forward (deg, s, V):

.. math::

    \hat\omega_{k+1} = \hat\omega_k + \tau\,(a u_k + b_{nom}\omega_k + c\,\theta_k + \hat d_k
        + l_1(\omega_k - \hat\omega_k)), \qquad
    \hat d_{k+1} = \hat d_k + \tau\, l_2(\omega_k - \hat\omega_k)

    u_k = \operatorname{sat}_{u_{max}}\Big(\frac{\ddot\theta_{ref} + k_d(\dot\theta_{ref} - \omega_k)
        + k_p(\theta_{ref} - \theta_k) - b_{nom}\omega_k - c\,\theta_k - \hat d_k}{a}\Big)

with l_1 = 2 w_o, l_2 = w_o^2 (the observer's error poles at -w_o, double) and k_p = w_c^2,
k_d = 2 w_c (the servo's poles at -w_c, double); tau is the control period, omega and theta
the measured rate and angle, u_k the saturated command (what the observer is told the motor
got: it does not know of a delay or a lag). The estimate d_hat is the integral action; the
saturation needs no anti-windup (d_hat estimates a physical quantity, and the observer is told
the saturated voltage).

Default bandwidths w_c = (20, 20, 60) rad/s and w_o = (60, 60, 180) rad/s were chosen by hand
on ``tracking-validation`` and ``realistic-validation`` (faster observers chatter under the
realistic suite's noise); ``astsmc-tune`` can tune them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from astsmc_gym.params import B_NOMINAL, DT, N_JOINTS, U_MAX, A, C
from astsmc_gym.policy import BatchedPolicy, Observation, check_gain

__all__ = ["DOB_BANDWIDTHS", "DOBServo"]

#: default (servo w_c, observer w_o) bandwidths [rad/s] per joint
DOB_BANDWIDTHS = {"wc": np.array([30.0, 30.0, 90.0]), "wo": np.array([90.0, 90.0, 270.0])}


class DOBServo(BatchedPolicy):
    """The disturbance-observer servo (module docstring).

    Args:
        wc: servo bandwidth w_c [rad/s] per joint.
        wo: observer bandwidth w_o [rad/s] per joint.
        u_max: the controller's output limit [V].
        b_nom: the design model's velocity coefficient [1/s] (the paper's nominal b).
        dt, a, c: control period [s], the design model's input gain [deg/s^2/V] and position
            coefficient [1/s^2].

    State (per episode and joint): omega_hat [deg/s] and d_hat [deg/s^2], both started from
    the first measurement (omega_hat = omega, d_hat = 0). :attr:`last` holds ``d_hat`` and
    ``u``.
    """

    name = "dob"

    def __init__(
        self,
        wc: Any = DOB_BANDWIDTHS["wc"],
        wo: Any = DOB_BANDWIDTHS["wo"],
        u_max: Any = U_MAX,
        b_nom: Any = B_NOMINAL,
        dt: float = DT,
        a: Any = A,
        c: Any = C,
    ) -> None:
        super().__init__(dt=dt, a=a, c=c)
        self.wc, self.wo = check_gain("wc", wc), check_gain("wo", wo)
        self.u_max = check_gain("u_max", u_max)
        self.b_nom = -check_gain("b_nom (as -b)", -np.asarray(b_nom, dtype=np.float64))
        self.kp, self.kd = self.wc**2, 2.0 * self.wc
        self.l1, self.l2 = 2.0 * self.wo, self.wo**2

    def initial_state(self, n: int) -> tuple[np.ndarray, ...]:
        """omega_hat unset (NaN: taken from the first measurement) and d_hat = 0."""
        return np.full((n, N_JOINTS), np.nan), np.zeros((n, N_JOINTS))

    def control(self, obs: Observation, state: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """One period: the saturated command [V] and the observer's next state."""
        w_hat, d_hat = state
        w, th = obs.theta_d, obs.theta
        w_hat = np.where(np.isnan(w_hat), w, w_hat)
        nominal = self.b_nom * w + self.c * th
        v = obs.theta_ref_dd + self.kd * (obs.theta_ref_d - w) + self.kp * (obs.theta_ref - th)
        u = np.clip((v - nominal - d_hat) / self.a, -self.u_max, self.u_max)
        innovation = w - w_hat
        w_next = w_hat + self.dt * (self.a * u + nominal + d_hat + self.l1 * innovation)
        d_next = d_hat + self.dt * self.l2 * innovation
        self.last = {"d_hat": d_hat, "u": u}
        return u, (w_next, d_next)
