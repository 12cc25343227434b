r"""The paper's super-twisting controllers, STSMC (eqs. 2-8) and ASTSMC (eqs. 21-33).

Per joint, with e = theta_ref - theta [deg] and e_d = theta_ref_d - theta_d [deg/s]
(docs/paper-notes.md states these as they are implemented):

.. math::

    s = \dot e + \lambda e, \qquad
    u = \frac{1}{a}\left(\ddot\theta_{ref} - \hat b\,\dot\theta - c\,\theta + \lambda \dot e
        + k |s|^{1/2}\operatorname{sign}(s) + z\right), \qquad
    \dot z = h \operatorname{sign}(s), \qquad \dot{\hat b} = -\kappa\,\dot\theta\, s

* STSMC: lambda = m, gains k, h; b_hat = the nominal b, fixed (kappa = 0).
* ASTSMC: lambda = n, gains mu (as k), eta (as h), kappa; b_hat starts at the nominal b.

Eq. 8's "- v, v = -h sign(s)" is read as the integrator z = -v (the super-twisting
algorithm); eq. 26's 1/alpha_i is 1/a_i. With this u the sliding variable obeys
ds/dt = (b_hat - b) theta_d - k |s|^{1/2} sign(s) - z - f, so k, h act in the units of ds/dt.

Discretisation of z (and b_hat) at the control period tau:

* ``"euler"`` (default; what a fixed-step Simulink run of the paper does):
  z_{k+1} = z_k + tau h sign(s_k), b_hat_{k+1} = b_hat_k - tau kappa theta_d,k s_k.
* ``"implicit"``: the implicit super-twisting discretisation of Brogliato, Polyakov and
  Efimov (IEEE TAC 2020). With p = s_k - tau z_k, the next sliding value s+ and the selection
  sigma of sign(s+) solve s+ + (tau k |s+|^{1/2} + tau^2 h) sigma = p: if |p| <= tau^2 h then
  s+ = 0 and sigma = p / (tau^2 h), else sigma = sign(p) and |s+|^{1/2} = x with
  x^2 + tau k x + tau^2 h = |p|. The command uses k |s+|^{1/2} sigma + z_{k+1},
  z_{k+1} = z_k + tau h sigma. It reaches s = 0 exactly and removes the discretisation
  chattering of the explicit form at coarse periods; b_hat stays explicit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from astsmc_gym.params import B_NOMINAL, DT, A, C
from astsmc_gym.policy import BatchedPolicy, Observation, check_gain

__all__ = ["ASTSMC", "DISCRETIZATIONS", "KAPPA_RAD", "STSMC", "SuperTwistingSMC"]

DISCRETIZATIONS = ("euler", "implicit")

#: the paper's Table 1
STSMC_GAINS = {"m": 1.5, "k": (15.0, 150.0, 350.0), "h": (15.0, 100.0, 100.0)}
ASTSMC_GAINS = {"n": 2.0, "mu": (25.0, 150.0, 350.0), "eta": (25.0, 100.0, 100.0), "kappa": 2.0}
#: Table 1's kappa = 2 with theta_d and s in rad/s, expressed for them in deg/s:
#: 2 (pi/180)^2 = 6.0923e-4 [1/deg^2], rounded to 6.09e-4 as the shipped residual was trained.
#: The adaptation is then 3283 times slower than Table 1's in degree units (the base a
#: residual composes with; see astsmc_eval.analysis.residual_probe).
KAPPA_RAD = 6.09e-4


class SuperTwistingSMC(BatchedPolicy):
    """Super-twisting sliding-mode control with an optional adaptive estimate of b.

    Args:
        slope: surface slope lambda of s = e_d + lambda e [1/s], per joint.
        k: gain of the |s|^{1/2} sign(s) term [(deg/s)^{1/2}/s].
        h: gain of the integral term, dz/dt = h sign(s) [deg/s^3].
        kappa: adaptation gain of db_hat/dt = -kappa theta_d s [1/deg^2] (0: no adaptation).
        b0: b_hat at each episode's start [1/s] (the nominal b by default).
        discretization: ``"euler"`` or ``"implicit"`` (see the module docstring).
        dt, a, c: control period [s] and the plant's a, c the controller assumes.

    State (per episode and joint): ``(z [deg/s^2], b_hat [1/s])``. After each call
    :attr:`last` holds ``s`` [deg/s], ``z``, ``b_hat`` (the values the command used) and
    ``u`` (the unsaturated command [V]).

    """

    name = "super-twisting"

    def __init__(
        self,
        slope: Any,
        k: Any,
        h: Any,
        kappa: Any = 0.0,
        b0: Any = B_NOMINAL,
        discretization: str = "euler",
        dt: float = DT,
        a: Any = A,
        c: Any = C,
        *,
        names: tuple[str, str, str, str] = ("slope", "k", "h", "kappa"),
    ) -> None:
        super().__init__(dt=dt, a=a, c=c)
        self.slope = check_gain(names[0], slope)
        self.k = check_gain(names[1], k)
        self.h = check_gain(names[2], h)
        self.kappa = check_gain(names[3], kappa, allow_zero=True)
        b0_arr = np.asarray(b0, dtype=np.float64) * np.ones(3)
        if b0_arr.shape != (3,) or not np.all(np.isfinite(b0_arr)):
            raise ValueError(f"b0: expected a number or 3 finite numbers [1/s], got {b0!r}")
        self.b0 = b0_arr
        if discretization not in DISCRETIZATIONS:
            raise ValueError(f"discretization: {discretization!r} is not one of {list(DISCRETIZATIONS)}")
        self.discretization = discretization

    def initial_state(self, n: int) -> tuple[np.ndarray, ...]:
        """Z = 0 and b_hat = b0 for ``n`` fresh episodes."""
        return np.zeros((n, 3)), np.tile(self.b0, (n, 1))

    def sliding_variable(self, obs: Observation) -> np.ndarray:
        """S = e_d + lambda e [deg/s], shape ``(n, 3)``."""
        return (obs.theta_ref_d - obs.theta_d) + self.slope * (obs.theta_ref - obs.theta)

    def control(
        self,
        obs: Observation,
        state: tuple[np.ndarray, ...],
        kappa_scale: np.ndarray | None = None,
        gain_scale: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """One period of the control law; returns the unsaturated voltage [V] and next state.

        ``kappa_scale`` ``(n, 3)`` (a learned residual's adaptation channel,
        :mod:`astsmc_gym.residual`) multiplies kappa in this period's adaptation step,
        db_hat = -tau (kappa kappa_scale) theta_d s. ``gain_scale`` ``(n, 3)`` (its gain
        channel) multiplies the surface's slope and both super-twisting gains in this period,
        (slope, k, h) -> g (slope, k, h): the law of a controller built with those gains. A
        scale of exactly 1 gives the same bits as None.
        """
        z, b_hat = state
        slope, k, h = (
            (self.slope, self.k, self.h)
            if gain_scale is None
            else (self.slope * gain_scale, self.k * gain_scale, self.h * gain_scale)
        )
        e_d = obs.theta_ref_d - obs.theta_d
        s = e_d + slope * (obs.theta_ref - obs.theta)
        tau = self.dt
        if self.discretization == "euler":
            sgn = np.sign(s)
            sta = k * np.sqrt(np.abs(s)) * sgn + z
            z_next = z + tau * h * sgn
        else:
            p = s - tau * z
            dead = tau * tau * h
            inside = np.abs(p) <= dead
            sigma = np.where(inside, p / dead, np.sign(p))
            excess = np.maximum(np.abs(p) - dead, 0.0)
            tk = tau * k
            root = 0.5 * (-tk + np.sqrt(tk * tk + 4.0 * excess))  # |s+|^{1/2}
            z_next = z + tau * h * sigma
            sta = k * root * sigma + z_next
        model = obs.theta_ref_dd - b_hat * obs.theta_d - self.c * obs.theta + slope * e_d
        u = (model + sta) / self.a
        kappa = self.kappa if kappa_scale is None else self.kappa * kappa_scale
        b_next = b_hat - tau * kappa * obs.theta_d * s
        self.last = {"s": s, "z": z, "b_hat": b_hat, "u": u}
        return u, (z_next, b_next)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(slope={self.slope.tolist()}, k={self.k.tolist()}, h={self.h.tolist()}, "
            f"kappa={self.kappa.tolist()}, discretization={self.discretization!r}, dt={self.dt})"
        )


class STSMC(SuperTwistingSMC):
    """The paper's STSMC (eqs. 2-8) with Table 1's gains by default: m = 1.5,
    k = (15, 150, 350), h = (15, 100, 100); the nominal b, not adapted.
    """

    name = "stsmc"

    def __init__(
        self,
        m: Any = STSMC_GAINS["m"],
        k: Any = STSMC_GAINS["k"],
        h: Any = STSMC_GAINS["h"],
        b_nominal: Any = B_NOMINAL,
        discretization: str = "euler",
        dt: float = DT,
        a: Any = A,
        c: Any = C,
    ) -> None:
        super().__init__(m, k, h, 0.0, b_nominal, discretization, dt, a, c, names=("m", "k", "h", "kappa"))


class ASTSMC(SuperTwistingSMC):
    """The paper's ASTSMC (eqs. 21-33) with Table 1's gains by default: n = 2,
    mu = (25, 150, 350), eta = (25, 100, 100), kappa = 2; b_hat starts at the nominal b.

    ``ASTSMC(n=1.5)`` is the equal-slope ablation: the STSMC's surface slope, so that the
    adaptation's gain is separated from the steeper surface's.
    """

    name = "astsmc"

    def __init__(
        self,
        n: Any = ASTSMC_GAINS["n"],
        mu: Any = ASTSMC_GAINS["mu"],
        eta: Any = ASTSMC_GAINS["eta"],
        kappa: Any = ASTSMC_GAINS["kappa"],
        b0: Any = B_NOMINAL,
        discretization: str = "euler",
        dt: float = DT,
        a: Any = A,
        c: Any = C,
    ) -> None:
        super().__init__(n, mu, eta, kappa, b0, discretization, dt, a, c, names=("n", "mu", "eta", "kappa"))
