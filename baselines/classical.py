r"""Classical reference policies beside the paper's controllers: a saturated PID, a conventional
boundary-layer sliding-mode controller, and the zero-voltage floor.

All three are :class:`~astsmc_gym.policy.BatchedPolicy` subclasses, batched over ``(n, 3)``
(episodes by joints), in the units of the env: deg, s, V. Per joint, e = theta_ref - theta
[deg] and e_d = theta_ref_d - theta_d [deg/s].

The PID's default gains come from :func:`pid_gains` (pole placement on the nominal plant) at
the bandwidths :data:`PID_BANDWIDTH`, which :func:`pid_bandwidth` chose; the procedure is in
:class:`PID`'s docstring and reruns as ``PID.from_bandwidth(PID_BANDWIDTH)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from astsmc_gym.params import B_NOMINAL, B_PERTURBED, DT, N_JOINTS, U_MAX, A, C
from astsmc_gym.policy import BatchedPolicy, Observation, check_gain

__all__ = [
    "PID",
    "PID_BANDWIDTH",
    "PID_GAINS",
    "SMC_GAINS",
    "BoundaryLayerSMC",
    "ZeroPolicy",
    "pid_bandwidth",
    "pid_gains",
]


# ---------------------------------------------------------------------------- PID design
def pid_gains(bandwidth: Any, a: Any = A, b: Any = B_NOMINAL) -> dict[str, np.ndarray]:
    r"""PID gains placing the closed-loop poles of the nominal plant theta_dd = a u + b theta_d.

    With u = Kp e + Ki I - Kd theta_d (I = integral of e) the characteristic polynomial is
    s^3 + (|b| + a Kd) s^2 + a Kp s + a Ki. It is matched to (s + w)^2 (s + p3) with

    * p3 = w (a triple pole, Kd = (3 w - |b|) / a) when 3 w >= |b|;
    * otherwise Kd = 0 and p3 = |b| - 2 w > w: the plant's own damping already exceeds what
      a triple pole needs, and Kd >= 0 cannot remove it, so the third pole is the faster one.

    Then Kp = (w^2 + 2 w p3) / a and Ki = w^2 p3 / a.

    Args:
        bandwidth: w [rad/s], per joint.
        a: input gain of the design model [deg/s^2/V].
        b: velocity coefficient of the design model [1/s] (<= 0).

    Returns:
        ``{"kp": [V/deg], "ki": [V/(deg s)], "kd": [V s/deg]}``, arrays of shape (3,).

    """
    w = check_gain("bandwidth", bandwidth)
    a = check_gain("a", a)
    nb = -np.asarray(b, dtype=np.float64) * np.ones(N_JOINTS)
    if nb.shape != (N_JOINTS,) or not np.all(np.isfinite(nb)) or np.any(nb < 0):
        raise ValueError(f"b: expected a number or {N_JOINTS} finite numbers <= 0 [1/s], got {b!r}")
    p3 = np.maximum(w, nb - 2.0 * w)
    return {
        "kp": (w * w + 2.0 * w * p3) / a,
        "ki": w * w * p3 / a,
        "kd": np.maximum(2.0 * w + p3 - nb, 0.0) / a,
    }


def pid_bandwidth(step: float, u_peak: Any, a: Any = A, b: Any = B_NOMINAL) -> np.ndarray:
    r"""The largest bandwidth w [rad/s] per joint for which :func:`pid_gains` asks
    Kp * step <= u_peak at the instant of a step of ``step`` [deg] (the arm at rest, I = 0).

    a Kp(w) = 2 |b| w - 3 w^2 (for w < |b|/3) or 3 w^2 (for w >= |b|/3) grows with w, so
    the bound is the root of a Kp(w) = a u_peak / step in the branch it falls in.
    """
    a = check_gain("a", a)
    u = check_gain("u_peak", u_peak)
    nb = -np.asarray(b, dtype=np.float64) * np.ones(N_JOINTS)
    k = a * u / float(step)  # a Kp at the bound [1/s^2]
    triple = k >= nb * nb / 3.0
    return np.where(triple, np.sqrt(k / 3.0), (nb - np.sqrt(np.maximum(nb * nb - 3.0 * k, 0.0))) / 3.0)


#: default PID bandwidths [rad/s]: pid_bandwidth(10 deg, 0.9 u_max) = (10.25, 8.34, 55.6), rounded down
PID_BANDWIDTH = np.array([10.0, 8.0, 55.0])
#: default PID gains, pid_gains(PID_BANDWIDTH) on the nominal plant
PID_GAINS = pid_gains(PID_BANDWIDTH)


class PID(BatchedPolicy):
    r"""Per-joint PID in volts, derivative on measurement, saturated, with anti-windup.

    Equations (per joint; e [deg], I [deg s], theta_d [deg/s], u [V]):

    .. math::

        v = K_p e + K_i I - K_d \dot\theta, \qquad u = \operatorname{sat}_{u_{max}}(v), \qquad
        \dot I = e \text{ unless } (u \ne v \text{ and } \operatorname{sign} e = \operatorname{sign} v)

    * The D term acts on the measured rate only (-theta_d), not on the error's derivative and
      not on theta_ref_d: no derivative kick at a step and no feedforward of the reference.
    * The output is saturated at ``u_max`` inside the controller; u is what it sends.
    * Anti-windup by conditional integration (clamping): the integrator holds while the output
      is saturated and the error pushes further into the saturation. Integrated with explicit
      Euler at the control period tau: I_{k+1} = I_k + tau e_k (or I_k when clamped); u_k uses
      I_k. ``anti_windup=False`` integrates always (a plain saturated PID). Clamping was chosen
      over back-calculation with tracking gain Kt = 1/Ti because it has no gain of its own:
      on the 60 deg step of paper-nominal (``rollout``, 1 kHz) the overshoot per joint is
      (3.9, 1.6, 2.3) deg with clamping, (11.6, 6.6, 9.2) deg with back-calculation
      dI/dt = e + (u - v)/Kp (Kt = 1/Ti), and (30.8, 30.1, 37.2) deg without anti-windup.

    State: ``(I,)`` [deg s] per episode and joint, zero at each episode's start. After each
    call :attr:`last` holds ``e``, ``I`` (the value used), ``u_unsat`` (v) and ``u`` (the
    saturated output, what is sent) [V].

    Default gains and how they were chosen (reproducible: ``PID.from_bandwidth(PID_BANDWIDTH)``
    equals ``PID()``):

    1. Design model: the nominal plant theta_dd = a u + b_nom theta_d with the paper's a and
       b_nom, c (at most 0.01 1/s^2) neglected. Pole placement (:func:`pid_gains`): double
       pole at -w and a third at -max(w, |b_nom| - 2w).
    2. Bandwidth: the largest w per joint for which the initial command of a 10 deg step (the
       paper's), Kp * 10 deg, is 0.9 u_max = 9 V (:func:`pid_bandwidth`), leaving 10 % for
       the integral's rise and the perturbation: w = (10.25, 8.34, 55.6) rad/s, rounded down
       to w = (10, 8, 55) rad/s. Joint 3 is faster because its a is 30 times joint 1's, so
       the same voltage buys a wider band; w tau <= 0.055 keeps the 1 kHz discretisation
       negligible. Joint 2's third pole is at -124 rad/s (Kd = 0), joints 1 and 3 have triple
       poles.
    3. Result: Kp = (0.8571, 0.8671, 0.8802) V/deg, Ki = (2.857, 3.360, 16.14) V/(deg s),
       Kd = (0.04000, 0, 0.002134) V s/deg.
    4. Check (``rollout`` on the env, seed 0): on paper-nominal the 10 deg step never
       saturates (peak |u| = 8.57 / 8.71 / 8.80 V), RMS = (0.869, 0.627, 0.377) deg; the
       closed-loop zero at -Ki/Kp (PI on the error, D on the measurement) gives an overshoot
       of (2.50, 1.54, 2.61) deg; the last second's |e| is below 1e-6 deg. On paper-perturbed
       (b = 1.15 b_pert) RMS = (1.153, 0.773, 0.455) deg, still unsaturated, no offset.

    With ``feedforward=True`` the law adds the nominal model's voltage for the reference and
    puts the D term on the error:

    .. math::

        v = K_p e + K_i I + K_d \dot e + \frac{\ddot\theta_{ref} - b_{nom}\dot\theta_{ref}
            - c\,\theta_{ref}}{a}

    (on a step reference theta_ref_d = theta_ref_dd = 0 between jumps, so only the c term
    differs from the plain law there). This is the classical servo a tuned PID is compared as
    (``pid-tuned``, gains from :mod:`astsmc_baselines.tuned_gains`).

    Args:
        kp: proportional gain [V/deg] (> 0).
        ki: integral gain [V/(deg s)] (>= 0).
        kd: derivative gain on -theta_d [V s/deg] (>= 0).
        u_max: the controller's output limit [V] (> 0), per joint or one number.
        anti_windup: clamp the integrator while saturated (see above).
        feedforward: add the nominal model's reference voltage, D on the error (see above).
        b_ff: the velocity coefficient of the feed-forward's model [1/s] (the nominal b).
        dt, a, c: control period [s] and the plant constants the base class keeps (the PID
            uses a only through its design, not in the control law).

    """

    name = "pid"

    def __init__(
        self,
        kp: Any = PID_GAINS["kp"],
        ki: Any = PID_GAINS["ki"],
        kd: Any = PID_GAINS["kd"],
        u_max: Any = U_MAX,
        anti_windup: bool = True,
        dt: float = DT,
        a: Any = A,
        c: Any = C,
        feedforward: bool = False,
        b_ff: Any = B_NOMINAL,
    ) -> None:
        super().__init__(dt=dt, a=a, c=c)
        if not isinstance(feedforward, bool | np.bool_):
            raise ValueError(f"feedforward: expected True or False, got {feedforward!r}")
        self.feedforward = bool(feedforward)
        self.b_ff = -check_gain("b_ff (as -b)", -np.asarray(b_ff, dtype=np.float64))
        self.kp = check_gain("kp", kp)
        self.ki = check_gain("ki", ki, allow_zero=True)
        self.kd = check_gain("kd", kd, allow_zero=True)
        self.u_max = check_gain("u_max", u_max)
        if not isinstance(anti_windup, bool | np.bool_):
            raise ValueError(f"anti_windup: expected True or False, got {anti_windup!r}")
        self.anti_windup = bool(anti_windup)

    @classmethod
    def from_bandwidth(cls, bandwidth: Any, a: Any = A, b: Any = B_NOMINAL, **kwargs: Any) -> PID:
        """A PID with :func:`pid_gains` at ``bandwidth`` [rad/s] on the model (a, b)."""
        return cls(**pid_gains(bandwidth, a, b), a=a, **kwargs)

    def initial_state(self, n: int) -> tuple[np.ndarray, ...]:
        """I = 0 [deg s] for ``n`` fresh episodes."""
        return (np.zeros((n, N_JOINTS)),)

    def control(self, obs: Observation, state: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """One period: the saturated voltage [V] and the next integrator."""
        (integral,) = state
        e = obs.theta_ref - obs.theta
        if self.feedforward:
            ff = (obs.theta_ref_dd - self.b_ff * obs.theta_ref_d - self.c * obs.theta_ref) / self.a
            v = self.kp * e + self.ki * integral + self.kd * (obs.theta_ref_d - obs.theta_d) + ff
        else:
            v = self.kp * e + self.ki * integral - self.kd * obs.theta_d
        u = np.clip(v, -self.u_max, self.u_max)
        if self.anti_windup:
            clamp = (u != v) & (np.sign(e) == np.sign(v))
            integral_next = np.where(clamp, integral, integral + self.dt * e)
        else:
            integral_next = integral + self.dt * e
        self.last = {"e": e, "I": integral, "u_unsat": v, "u": u}
        return u, (integral_next,)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(kp={self.kp.tolist()}, ki={self.ki.tolist()}, kd={self.kd.tolist()}, "
            f"u_max={self.u_max.tolist()}, anti_windup={self.anti_windup}, feedforward={self.feedforward}, "
            f"dt={self.dt})"
        )


# ---------------------------------------------------------------------------- SMC
#: the STSMC's k (Table 1) [deg/s^2]: the boundary-layer SMC's reaching margin eta
_ETA = np.array([15.0, 150.0, 350.0])
#: worst velocity-coefficient mismatch of the paper's cases |b_nom - (1 + rho) b_pert| [1/s], rho = 0.15
_DB = np.abs(B_NOMINAL - 1.15 * B_PERTURBED)
#: default gains of the boundary-layer SMC (see its docstring): K = eta + |db| lam 10 deg
SMC_GAINS = {"lam": 1.5, "K": _ETA + _DB * 1.5 * 10.0, "phi": 0.5}


class BoundaryLayerSMC(BatchedPolicy):
    r"""Conventional first-order sliding-mode control with a boundary layer, the design whose
    chattering the paper's introduction contrasts with super-twisting.

    Equations (per joint):

    .. math::

        s = \dot e + \lambda e \;[\mathrm{deg/s}], \qquad
        u = \frac{1}{a}\left(\ddot\theta_{ref} - b_{nom}\dot\theta - c\,\theta + \lambda\dot e
            + K \operatorname{sat}(s/\phi)\right) \;[\mathrm{V}]

    with sat(x) = clip(x, -1, 1), lambda [1/s], K [deg/s^2], phi [deg/s]. The closed loop is
    ds/dt = -K sat(s/phi) + (b_nom - b) theta_d - f: outside the layer s moves towards it at
    least at rate K - |(b_nom - b) theta_d + f|; inside it is a proportional loop of gain
    K/phi [1/s]. Stateless.

    Default gains and how they were chosen (the formula is :data:`SMC_GAINS`):

    * lambda = 1.5 1/s: the STSMC's surface (the paper's m), so the two differ only in the
      switching term.
    * K = eta + |b_nom - (1 + rho) b_pert| * lambda * 10 deg = (637.5, 1500, 2569.25) deg/s^2
      (K/a = 1.82, 0.64, 0.25 V): the textbook reaching condition K > |(b_nom - b) theta_d| +
      eta for the paper's perturbed plant (b = 1.15 b_pert, f = 0.15 b theta_d lumped into
      b) at the largest rate on the surface of a 10 deg step, |theta_d| = lambda * 10 deg =
      15 deg/s, with the margin eta = the STSMC's k = (15, 150, 350) (its k |s|^{1/2} at
      |s| = 1 deg/s). The STSMC's own k alone (K = eta) is too weak for a first-order SMC,
      which has no integral to absorb the mismatch: on paper-perturbed joint 1 then stalls
      at s ~ 9 deg/s, never reaching the layer (RMS 8.3 deg), and 29 of 100 randomized
      episodes (seeds 0-99) leave the envelope.
    * phi = 0.5 deg/s: a thin layer, 1/30 of the s = 15 deg/s of the 10 deg step, so the law
      is close to the discontinuous one. In discrete time (tau = 1 ms) the loop inside the
      layer has the factor 1 - tau K / phi = (-0.28, -2.0, -4.1) per period: below -1 on
      joints 2 and 3, which therefore chatter period by period across the layer (u switching
      by 1.19 and 0.47 V every period on paper-nominal, nearly the full 2 K/a = 1.27 and
      0.50 V), while joint 1 settles. That discretisation chattering is the behaviour the
      baseline stands for; phi >= tau K / 2 = (0.32, 0.75, 1.28) deg/s on every joint removes
      it (phi = 2 deg/s: TV(u) of 0.3, 0.2, 0.06 V/s on paper-nominal, against 0.4, 1187,
      465 V/s at phi = 0.5).
    * Check (``rollout``, seed 0): RMS = (1.86, 1.83, 1.81) deg on paper-nominal and
      (1.91, 1.89, 1.97) deg on paper-perturbed, where TV(u) = (0.30, 1102, 437) V/s against
      the ASTSMC's (1.55, 4.04, 4.02) V/s; every joint enters the layer.

    After each call :attr:`last` holds ``s`` [deg/s] and ``u`` (the unsaturated command [V]).

    Args:
        lam: surface slope lambda [1/s] (> 0).
        K: switching gain [deg/s^2] (> 0).
        phi: boundary-layer half-width [deg/s] (> 0).
        b_nominal: the b the model term cancels [1/s].
        dt, a, c: control period [s] and the plant's a, c the controller assumes.

    """

    name = "smc"

    def __init__(
        self,
        lam: Any = SMC_GAINS["lam"],
        K: Any = SMC_GAINS["K"],
        phi: Any = SMC_GAINS["phi"],
        b_nominal: Any = B_NOMINAL,
        dt: float = DT,
        a: Any = A,
        c: Any = C,
    ) -> None:
        super().__init__(dt=dt, a=a, c=c)
        self.lam = check_gain("lam", lam)
        self.K = check_gain("K", K)
        self.phi = check_gain("phi", phi)
        b_arr = np.asarray(b_nominal, dtype=np.float64) * np.ones(N_JOINTS)
        if b_arr.shape != (N_JOINTS,) or not np.all(np.isfinite(b_arr)):
            raise ValueError(f"b_nominal: expected a number or {N_JOINTS} finite numbers [1/s], got {b_nominal!r}")
        self.b_nominal = b_arr

    def control(self, obs: Observation, state: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """One period of the control law: the unsaturated voltage [V]; no state."""
        e_d = obs.theta_ref_d - obs.theta_d
        s = e_d + self.lam * (obs.theta_ref - obs.theta)
        model = obs.theta_ref_dd - self.b_nominal * obs.theta_d - self.c * obs.theta + self.lam * e_d
        u = (model + self.K * np.clip(s / self.phi, -1.0, 1.0)) / self.a
        self.last = {"s": s, "u": u}
        return u, ()

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(lam={self.lam.tolist()}, K={self.K.tolist()}, phi={self.phi.tolist()}, "
            f"dt={self.dt})"
        )


# ---------------------------------------------------------------------------- floor
class ZeroPolicy(BatchedPolicy):
    r"""The floor: u = 0 V on every joint, whatever the observation. Stateless.

    From rest at theta = 0 with f = 0 (paper-nominal) the arm does not move, so the error is
    the reference itself and the RMS is the step size (10 deg). No gains. :attr:`last` holds
    ``u`` (zeros).
    """

    name = "zero"

    def control(self, obs: Observation, state: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """Zero voltage [V] for every episode and joint."""
        u = np.zeros_like(obs.theta)
        self.last = {"u": u}
        return u, ()
