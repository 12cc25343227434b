r"""The oracle: a controller that knows each episode's true plant, the floor estimate of a suite.

It is given the episode's true parameters (``info["params"]`` of the env, through
:meth:`OracleServo.set_episode_params`): a, b, c, rho, the vibration A, nu, phi, the friction
F, v_F, the input delay d and the actuator lag T. It does **not** know the future reference,
and it sees the same noisy, quantised, delayed measurements as every other policy. Three parts,
per joint:

1. **An exact-model observer.** The oracle runs the env's own plant model
   (:func:`astsmc_gym.plant.step`, the same exact discretisation) on its estimate x_hat =
   (theta_hat, omega_hat), driven by the voltage that reaches the motor (it replays its own
   commands through the known delay line and lag), and corrects it toward each measurement
   y: x_hat <- x_hat + L (y - x_hat), with L = (``observer_gain``, ``observer_gain``) per
   period (L = 1 without noise or quantisation). With the true model the prediction has no
   error of its own, so a small L averages the measurement noise away.
2. **A predictor through the delay.** The command sent now reaches the motor d periods later;
   the oracle simulates its estimate d periods ahead under the commands already in flight,
   and extrapolates the reference to then from its rate and acceleration (r + tau r_d +
   tau^2 r_dd / 2, tau = d dt): the only knowledge of the future it uses.
3. **A near-time-optimal servo with an exact zero-order-hold inverse.** At the predicted state,
   with e = r - theta and the braking curve
   g(e) = sign(e) min(lambda |e|, sqrt(2 gamma a u_max |e|)) (a fraction gamma of the full
   deceleration), the velocity wanted at the next sample is omega* = r_d + dt r_dd + g(e).
   Over one period with the voltage v held, the true plant gives
   omega+ = phi omega + (phi - 1) / b_eff (a v + c theta + A sin(2 pi nu t_mid + phi_v)
   - F tanh(omega / v_F)), phi = exp(b_eff dt), b_eff = b (1 + rho): solved for v so that
   omega+ = omega + beta (omega* - omega) (beta = 1, deadbeat, with ideal sensing; beta =
   ``velocity_gain`` with noise, which the gain would otherwise turn into chattering), then the
   lag is inverted (u = (v - alpha v_prev) / (1 - alpha),
   alpha = exp(-dt / T)) and u saturated at u_max.

Defaults (``lam`` = 0.25 / dt, ``gamma`` = 1, ``observer_gain`` = 0.01, ``velocity_gain`` =
0.3) were chosen on the validation twins: a faster observer or a deadbeat velocity loop turns
the realistic suite's measurement noise into a TV(u) far over its budget at no gain in RMS;
braking with the full a u_max (the viscous damping adds to it while the arm slows) keeps the
step suites' moves at least as fast as the tuned PID's, where gamma = 0.8 was a few 1e-4 deg
slower than it on ``randomized-test``.
``tests/test_oracle_dob.py`` checks, on three validation suites, that the oracle is within
budget and at or below every classical row that is. It is the floor estimate the
leaderboard's ``gap_closed`` is measured against, not a controller one could build without
the episode's parameters.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from astsmc_gym import plant
from astsmc_gym.params import DT, N_JOINTS, U_MAX
from astsmc_gym.plant import Discretization, PlantParams
from astsmc_gym.policy import BatchedPolicy, Observation

__all__ = ["OracleServo"]

_PLANT_FIELDS = tuple(f.name for f in fields(PlantParams))


class OracleServo(BatchedPolicy):
    """The oracle (module docstring). Call :meth:`set_episode_params` with each episode's
    ``info["params"]`` before its first ``predict``; the leaderboard's rollout does.

    Args:
        lam: slope of the braking curve's linear part [1/s] (default 0.25 / dt).
        gamma: fraction of the full deceleration a u_max the braking curve uses.
        observer_gain: the observer's correction per period, in (0, 1], for an episode with
            noisy or quantised sensing (1 without: the measurement is the state).
        velocity_gain: the fraction of the velocity error the servo removes per period, in
            (0, 1], with noisy sensing (1, deadbeat, without): noise sets how fast it may be.
        u_max: the actuator's saturation [V].
        dt: control period [s].

    State (per episode and joint): theta_hat [deg], omega_hat [deg/s], the lag's output v [V],
    the period count, then the delay line of the last max(1, largest delay of the batch)
    saturated commands [V].
    """

    name = "oracle"
    privileged = True  #: asks for the episode's true parameters

    def __init__(
        self,
        lam: float | None = None,
        gamma: float = 1.0,
        observer_gain: float = 0.01,
        velocity_gain: float = 0.3,
        u_max: float = U_MAX,
        dt: float = DT,
    ) -> None:
        super().__init__(dt=dt)
        self.velocity_gain = float(velocity_gain)
        self.lam = 0.25 / self.dt if lam is None else float(lam)
        self.gamma, self.obs_gain, self.u_max = float(gamma), float(observer_gain), float(u_max)
        ok = 0 < self.gamma <= 1 and 0 < self.obs_gain <= 1 and 0 < self.velocity_gain <= 1
        if not (ok and self.lam > 0 and self.u_max > 0):
            raise ValueError(
                f"oracle: expected lam > 0, gamma, observer_gain and velocity_gain in (0, 1], u_max > 0; got "
                f"lam={self.lam}, gamma={self.gamma}, observer_gain={self.obs_gain}, "
                f"velocity_gain={self.velocity_gain}, u_max={self.u_max}"
            )
        self._params: dict[str, np.ndarray] | None = None
        self._disc: Discretization | None = None

    def set_episode_params(self, rows: np.ndarray, params: dict[str, np.ndarray]) -> None:
        """Take the true parameters of the episodes in ``rows`` (each entry ``(n_all, 3)``,
        as the vector env's ``info["params"]``), for the episodes about to start there.
        """
        missing = sorted({*_PLANT_FIELDS, "delay", "lag"} - set(params))
        if missing:
            raise ValueError(f"oracle: the episode parameters lack {missing}")
        rows = np.asarray(rows, dtype=np.intp)
        n = int(np.asarray(params["a"]).shape[0])
        if self._params is None or self._params["a"].shape[0] != n:
            self._params = {k: np.zeros((n, N_JOINTS)) for k in (*_PLANT_FIELDS, "delay", "lag")}
            self._params["friction_width"][:] = 1.0
            self._params["a"][:] = 1.0
            self._params["b"][:] = -1.0
            self._noisy = np.zeros((n, N_JOINTS), dtype=bool)
        for k in self._params:
            self._params[k][rows] = np.asarray(params[k], dtype=np.float64)[rows]
        p = PlantParams(**{k: self._params[k] for k in _PLANT_FIELDS})
        self._plant = p
        self._disc = Discretization.from_params(p, self.dt)
        self._delay = self._params["delay"].astype(np.int64)
        self._line = max(1, int(self._delay.max(initial=0)))  # commands the delay line keeps
        sensing = [params[k] for k in ("noise_angle", "noise_rate", "quantization") if k in params]
        noisy = np.any([np.asarray(x, dtype=np.float64) for x in sensing], axis=0) if sensing else False
        self._noisy[rows] = np.asarray(noisy)[rows] if np.ndim(noisy) else noisy
        self._obs_gain = np.where(self._noisy, self.obs_gain, 1.0)
        self._vel_gain = np.where(self._noisy, self.velocity_gain, 1.0)
        lag_s = self._params["lag"] * 1e-3
        self._alpha = np.where(lag_s > 0, np.exp(-self.dt / np.where(lag_s > 0, lag_s, 1.0)), 0.0)
        b_eff = p.b * (1.0 + p.rho)
        self._phi = np.exp(b_eff * self.dt)
        self._gain = (self._phi - 1.0) / b_eff  # [s]: omega+ = phi omega + gain * acceleration

    def initial_state(self, n: int) -> tuple[np.ndarray, ...]:
        """An unset estimate (taken from the first measurement), zero lag and delay line."""
        z = np.zeros((n, N_JOINTS))
        return (np.full((n, N_JOINTS), np.nan), z, z, z, *(z for _ in range(getattr(self, "_line", 1))))

    def _simulate(self, th: np.ndarray, om: np.ndarray, k: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        """One period of the true plant from (theta, omega) at period k under v [V]."""
        p = self._plant
        phase = 2.0 * np.pi * p.vibration_freq * (k * self.dt) + p.vibration_phase
        state = np.ascontiguousarray(np.stack((th, om, np.sin(phase), np.cos(phase))))
        plant.step(state, v, self.u_max, self._disc)
        return state[0], state[1]

    def control(self, obs: Observation, state: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """One period: observe, predict through the delay, invert the plant (module docstring)."""
        if self._disc is None or self._plant.n != obs.theta.shape[0]:
            raise ValueError("oracle: call set_episode_params(rows, info['params']) before predict")
        th, om, v, k, *line = state
        fresh = np.isnan(th)
        th = np.where(fresh, obs.theta, th)  # the first measurement starts the estimate
        om = np.where(fresh, obs.theta_d, om)
        gain = self._obs_gain  # 1 for noise-free sensing: the measurement is the state
        th = th + gain * (obs.theta - th)
        om = om + gain * (obs.theta_d - om)
        d = self._delay
        sent = np.stack([np.zeros_like(th), *line])  # sent[m]: the command of m periods ago (m >= 1)
        # predict to the period where this command takes effect, under the commands in flight
        th_p, om_p, v_p, k_p = th, om, v, k
        for j in range(int(d.max(initial=0))):
            ahead = j < d
            flight = np.take_along_axis(sent, np.clip(d - j, 0, len(line))[None], axis=0)[0]
            v_next = self._alpha * v_p + (1.0 - self._alpha) * flight
            th_n, om_n = self._simulate(th_p, om_p, k_p, v_next)
            th_p, om_p = np.where(ahead, th_n, th_p), np.where(ahead, om_n, om_p)
            v_p, k_p = np.where(ahead, v_next, v_p), np.where(ahead, k_p + 1, k_p)
        tau = d * self.dt
        r = obs.theta_ref + tau * obs.theta_ref_d + 0.5 * tau * tau * obs.theta_ref_dd
        r_d = obs.theta_ref_d + tau * obs.theta_ref_dd
        p = self._plant
        e = r - th_p
        brake = np.sqrt(2.0 * self.gamma * p.a * self.u_max * np.abs(e))
        g = np.sign(e) * np.minimum(self.lam * np.abs(e), brake)
        target = r_d + self.dt * obs.theta_ref_dd + g
        t_mid = (k_p + 0.5) * self.dt
        vib = p.vibration_amp * np.sin(2.0 * np.pi * p.vibration_freq * t_mid + p.vibration_phase)
        fric = p.friction * np.tanh(om_p / p.friction_width)
        om_goal = om_p + self._vel_gain * (target - om_p)  # the velocity loop's step toward the target
        accel = (om_goal - self._phi * om_p) / self._gain
        v_star = (accel - p.c * th_p - vib + fric) / p.a
        u = np.clip((v_star - self._alpha * v_p) / (1.0 - self._alpha), -self.u_max, self.u_max)
        # the voltage that reaches the motor this period, and the estimate at the next measurement
        sent[0] = u
        delayed = np.take_along_axis(sent, np.clip(d, 0, len(line))[None], axis=0)[0]
        v_now = self._alpha * v + (1.0 - self._alpha) * delayed
        th_next, om_next = self._simulate(th, om, k, v_now)
        self.last = {"u": u, "theta_hat": th, "omega_hat": om}
        return u, (th_next, om_next, v_now, k + 1, *sent[: len(line)])
