"""A learned residual on top of ASTSMC: the agent's observation, the batch that runs ASTSMC
inside every control period, and the policy that puts a trained agent on the base env.

The agent decides every ``decision_period`` control periods (default 10, i.e. 10 ms at 1 kHz);
its action a in [-1, 1]^3 adds r = ``residual_limit * sign(a) |a|^residual_power`` volts to
ASTSMC's command before the actuator saturates (power 1, the default: ``a * residual_limit``;
power 2 keeps the full range and gives small actions a finer resolution). With ``base=False``
the controller is switched off and the agent's voltage is the whole command
(the pure-RL comparison).

With ``adaptation_range`` R > 1 the action has a second channel, b in [-1, 1]^3 (the action is
then ``(6,)``: a, then b): for the decision it multiplies the base's adaptation gain by
R^min(b, 0), db_hat/dt = -(kappa R^min(b, 0)) theta_d s, so the agent can slow the adaptation
(b < 0) while its voltage moves the arm; b >= 0 keeps Table 1's. A zero action still
reproduces the base bit for bit (R^0 = 1 exactly).

Why: with Table 1's kappa = 2, the adaptation and a voltage that speeds the arm form an
oscillator of angular frequency |theta_d| sqrt(kappa) that chatters (docs/residual-rl.md); with
the channel the agent can work with the adaptation instead of fighting it, and the base is still
Table 1's ASTSMC. The channel never speeds the adaptation: SAC's entropy term pushes an action
off its bounds, and an adaptation R times faster than Table 1's chattered the arm off its
envelope in the first training run of a two-sided channel (docs/residual-rl.md).

With ``gain_range`` G > 1 the action has a gain channel g in [-1, 1]^3 after the others (the
action is ``(3 channels,)``, :func:`action_channels`): for the decision it multiplies the base's
surface slope n and super-twisting gains mu, eta by G^g (two-sided, 1 / G to G), the law of an
ASTSMC built with those gains (gain scheduling; a constant g is a retuned ASTSMC, bit for bit).
Why: Table 1's slope n = 2 1/s makes the error decay as exp(-2 t) once on the surface, the
ASTSMC's largest loss after a reference step (docs/residual-rl.md); the channel lets the agent
raise the gains in a transient and lower them where the noise dominates. g = 0 is Table 1's law
bit for bit (G^0 = 1 exactly).

Agent observation (33 entries, float32, each scaled to order one and clipped to [-10, 10]):

=====  ==========================================  ==============  ==========
Num    entry (per joint i = 1..3)                  unit            divided by
=====  ==========================================  ==============  ==========
0-2    tracking error e = theta_ref - theta        deg             10
3-5    error rate e_d = theta_ref_d - theta_d      deg/s           100
6-8    reference theta_ref                         deg             45
9-11   reference rate theta_ref_d                  deg/s           100
12-14  reference acceleration theta_ref_dd         deg/s^2         1000
15-17  joint rate theta_d                          deg/s           100
18-20  ASTSMC's sliding variable s = e_d + n e     deg/s           100
21-23  ASTSMC's integral term z                    deg/s^2         1000
24-26  ASTSMC's estimate b_hat                     1/s             300
27-29  ASTSMC's last command u (unsaturated)       V               10
30-32  the agent's previous action                 -               1
33-35  leaky integral of e (``observer`` only)      deg s           5
36-38  disturbance estimate d_hat / a (``observer``) V              1
=====  ==========================================  ==============  ==========

With ``observer=True`` the agent also gets what a memoryless policy cannot compute from one
observation (39 entries in all):

* the error's leaky integral I[k] = lambda I[k-1] + dt e[k-1], lambda = exp(-dt / T_I) with
  T_I = ``error_leak_s`` (default 1 s; a long one, 1000 s say, is the plain integral of a
  10 s episode, the state of a PID's I term), over
  the observations the controller acted on: integral action, so the agent can remove a steady
  offset itself (e from the observation, noise included);
* a disturbance observer over the last decision's window of m periods,
  d_hat = (theta_d[k] - theta_d[k-m]) / (m dt) - mean_window(a u + b_nom theta_d + c theta),
  the acceleration the nominal model (the paper's a, c and nominal b) does not explain:
  (b - b_nom) theta_d + f, averaged over the window. It is given in volts, d_hat / a_i, the
  command that would cancel it; zero at an episode's first decision. u is the command sent
  (ASTSMC's and the residual, before saturation), so a saturated actuator shows up in it.

Reward per decision: the base env's reward summed over its periods and divided by their
number, -mean_{k,i} (e_i[k] / 10 deg)^2 (the shared RMS metric's square, up to scale), minus
``rate_penalty * mean_i |r_i - r_prev,i| / residual_limit``: the residual's share of the
total variation of u that the leaderboard reports as chattering (an absolute value, so small
back-and-forth moves cost as much per volt as large ones). ``error_l1_weight`` w > 0 (default
0) adds -w mean_{k,i} |e_i[k]| / 10 deg to the error term: shaping, since with the square
alone a 1 deg offset costs 1 % of a 10 deg error, too little to learn from beside the
transients (both terms vanish only at zero error). ``command_rate_penalty`` w_u > 0 (default 0)
also subtracts w_u mean_i sum_k |u_i[k] - u_i[k-1]| / ``residual_limit``, the change of the
whole applied command over the decision's periods: the base's own moves (and what the
adaptation channel does to them) as well as the residual's step, the quantity whose time
average is the leaderboard's TV(u). An episode's first period has no predecessor and counts
nothing, as in the metric. A failure adds the error's penalty held for
the rest of the episode, as the metric counts it, so failing never pays. With
``ResidualBatch.joint_rewards`` set, ``extra["joint_reward"]`` (n, 3) holds each joint's share,
-mean_k (e_i[k] / 10 deg)^2 - ``rate_penalty`` |r_i - r_prev,i| / ``residual_limit`` (minus
joint i's command term), whose
mean over the joints is the reward (what a per-joint policy learns from, :mod:`astsmc_gym.per_joint`), and
``extra["joint_error_reward"]`` its error term alone (with the L1 term).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

import numpy as np

from astsmc_gym.core import REWARD_SCALE_DEG, ArmBatch, StepResult
from astsmc_gym.params import B_NOMINAL, N_JOINTS, U_MAX, A, C
from astsmc_gym.policy import BatchedPolicy, Observation, split_observation

__all__ = [
    "DECISION_PERIOD",
    "ERROR_LEAK_S",
    "OBSERVER_OBS_SIZE",
    "RESIDUAL_LIMIT",
    "RESIDUAL_OBS_SIZE",
    "REWARD_TERMS",
    "BaseController",
    "BaseFactory",
    "ObserverMemory",
    "ResidualAgentPolicy",
    "ResidualBatch",
    "Scales",
    "action_channels",
    "adaptation_scale",
    "base_command",
    "channel_names",
    "default_residual_limit",
    "gain_scale",
    "make_base",
    "observer_features",
    "observer_period",
    "observer_restart",
    "residual_features",
    "shape_action",
    "split_action",
]

DECISION_PERIOD = 10  #: control periods per agent decision
RESIDUAL_LIMIT = 3.0  #: volts of a full-scale residual action [V]
RESIDUAL_OBS_SIZE = 33
OBSERVER_OBS_SIZE = 39  #: with ``observer=True``: the error's integral and the disturbance estimate
FEATURE_CLIP = 10.0
ERROR_LEAK_S = 1.0  #: time constant of the error's leaky integral [s]
#: the reward's terms, ``extra["reward_" + name]`` with ``ResidualBatch.reward_terms``
REWARD_TERMS = ("error", "l1", "rate", "command")
_SCALES = np.repeat([10.0, 100.0, 45.0, 100.0, 1000.0, 100.0, 100.0, 1000.0, 300.0, 10.0, 1.0], N_JOINTS)
_OBSERVER_SCALES = np.repeat([5.0, 1.0], N_JOINTS)  # deg s, V


def default_residual_limit(base: bool, u_max: float = U_MAX) -> float:
    """Volts of a full-scale action when none is given: :data:`RESIDUAL_LIMIT` on top of
    ASTSMC, the whole actuator range ``u_max`` [V] without it.
    """
    return RESIDUAL_LIMIT if base else float(u_max)


def shape_action(a: np.ndarray, power: float) -> np.ndarray:
    """The residual in units of ``residual_limit``: sign(a) |a|^power (a itself for power 1)."""
    return a if power == 1.0 else np.sign(a) * np.abs(a) ** power


class BaseController(Protocol):
    """What the residual machinery uses of the controller underneath (the paper's ASTSMC when
    the env comes from ``gymnasium.make("ThreeDofArmResidual-v0")``): the state is
    ``(z [deg/s^2], b_hat [1/s])``, two arrays ``(n, 3)``, and ``slope`` the surface slope
    [1/s] of s = e_d + slope e, shape ``(3,)``; entries 18-26 of the agent's observation are
    s, z and b_hat.
    """

    slope: np.ndarray

    def initial_state(self, n: int) -> tuple[np.ndarray, ...]:
        """(z, b_hat) for ``n`` fresh episodes."""
        ...

    def control(
        self,
        obs: Observation,
        state: tuple[np.ndarray, ...],
        kappa_scale: np.ndarray | None = None,
        gain_scale: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """One control period: the unsaturated command [V] ``(n, 3)`` and the next state;
        ``kappa_scale`` ``(n, 3)`` multiplies the adaptation gain for the period and
        ``gain_scale`` ``(n, 3)`` the surface's slope and the super-twisting gains (None or
        exactly 1: the controller's own law, bit for bit).
        """
        ...


#: builds the controller underneath from the control period [s] and an adaptation gain
#: (None: the controller's own default); see :class:`BaseController`
BaseFactory = Callable[[float, "float | None"], BaseController]


def make_base(base_factory: BaseFactory | None, dt: float, kappa: float | None) -> BaseController:
    """The controller underneath, from the injected factory.

    Raises:
        ValueError: when no factory is given (``astsmc_gym`` ships no controller; the
            registered ``ThreeDofArmResidual-v0`` injects the paper's ASTSMC).
    """
    if base_factory is None:
        raise ValueError(
            "base_factory: expected a callable (dt, kappa) -> controller, got None; "
            'gymnasium.make("ThreeDofArmResidual-v0") supplies the paper\'s ASTSMC (astsmc_baselines.residual)'
        )
    return base_factory(dt, kappa)


def channel_names(adaptation_range: float, gain_range: float = 1.0) -> tuple[str, ...]:
    """The action's channels in order: ``"voltage"`` (a), then ``"adaptation"`` (b) when
    ``adaptation_range`` R > 1, then ``"gain"`` (g) when ``gain_range`` G > 1; channel c of
    joint i is entry 3 c + i of the action (:func:`split_action`).
    """
    return ("voltage",) + ("adaptation",) * (adaptation_range > 1.0) + ("gain",) * (gain_range > 1.0)


def action_channels(adaptation_range: float, gain_range: float = 1.0) -> int:
    """Channels of the action (1 to 3, :func:`channel_names`); it has ``3 * channels`` entries."""
    return len(channel_names(adaptation_range, gain_range))


def gain_scale(g: np.ndarray, gain_range: float) -> np.ndarray:
    """G^g, the factor on the base's slope n and super-twisting gains mu, eta, from the gain
    channel g in [-1, 1], ``(n, 3)``: from 1 / G at g = -1 through exactly 1 at g = 0 to G at 1.
    """
    return np.power(float(gain_range), np.asarray(g, dtype=np.float64))


class Scales(NamedTuple):
    """An action ``(n, 3 channels)`` split into its channels (None: the channel is off)."""

    a: np.ndarray  #: the voltage channel, ``(n, 3)``
    kappa: np.ndarray | None  #: R^min(b, 0) on the adaptation gain, ``(n, 3)``
    gains: np.ndarray | None  #: G^g on the slope and the super-twisting gains, ``(n, 3)``


def split_action(action: np.ndarray, adaptation_range: float, gain_range: float) -> Scales:
    """The channels of a clipped action ``(n, 3 channels)`` (:func:`action_channels`)."""
    a = action[:, :N_JOINTS]
    rest = action[:, N_JOINTS:]
    kappa = gains = None
    if adaptation_range > 1.0:
        kappa, rest = adaptation_scale(rest[:, :N_JOINTS], adaptation_range), rest[:, N_JOINTS:]
    if gain_range > 1.0:
        gains = gain_scale(rest[:, :N_JOINTS], gain_range)
    return Scales(a, kappa, gains)


def adaptation_scale(b: np.ndarray, adaptation_range: float) -> np.ndarray:
    """R^min(b, 0), the factor on the base's adaptation gain, from the adaptation channel b in
    [-1, 1], ``(n, 3)``: from 1 / R at b = -1 to exactly 1 for b >= 0.
    """
    return np.power(float(adaptation_range), np.minimum(np.asarray(b, dtype=np.float64), 0.0))


def base_command(
    controller: BaseController | None,
    obs: Observation,
    state: tuple[np.ndarray, ...],
    kappa_scale: np.ndarray | None = None,
    gain_scale: np.ndarray | None = None,
) -> tuple[np.ndarray, Any]:
    """ASTSMC's command for one period [V], rounded to float32 as a policy of the base env
    sends it, and its next state; zeros (and the state unchanged) without a controller.

    Calls the control law directly: the residual batch and :class:`ResidualAgentPolicy` run it
    every control period, where ``predict``'s input checks and state copies are not needed.
    """
    if controller is None:
        return np.zeros_like(obs.theta), state
    if gain_scale is not None:
        u, next_state = controller.control(obs, state, kappa_scale, gain_scale)
    elif kappa_scale is not None:
        u, next_state = controller.control(obs, state, kappa_scale)
    else:  # a base without the channels need not take the arguments
        u, next_state = controller.control(obs, state)
    return u.astype(np.float32).astype(np.float64), next_state


def residual_features(
    obs: np.ndarray, z: np.ndarray, b_hat: np.ndarray, u_prev: np.ndarray, a_prev: np.ndarray, slope: np.ndarray
) -> np.ndarray:
    """The agent's observation (table in the module docstring) from the base env's observation
    ``(n, 15)`` and ASTSMC's state, last command and the previous action, each ``(n, 3)``.
    """
    o = split_observation(obs)
    e, e_d = o.theta_ref - o.theta, o.theta_ref_d - o.theta_d
    parts = [e, e_d, o.theta_ref, o.theta_ref_d, o.theta_ref_dd, o.theta_d, e_d + slope * e, z, b_hat, u_prev, a_prev]
    raw = np.concatenate(parts, axis=1)
    return np.clip(raw / _SCALES, -FEATURE_CLIP, FEATURE_CLIP).astype(np.float32)


class ObserverMemory(NamedTuple):
    """What the ``observer`` entries remember between observations, arrays ``(n, 3)``
    (``periods``: ``(n, 1)``); see the module docstring.
    """

    integral: np.ndarray  #: leaky integral of the error [deg s]
    model_sum: np.ndarray  #: sum over the window of a u + b_nom theta_d + c theta [deg/s^2]
    rate0: np.ndarray  #: theta_d at the window's start [deg/s]
    periods: np.ndarray  #: periods in the window

    @classmethod
    def zeros(cls, n: int) -> ObserverMemory:
        """A fresh memory for ``n`` episodes."""
        return cls(np.zeros((n, N_JOINTS)), np.zeros((n, N_JOINTS)), np.zeros((n, N_JOINTS)), np.zeros((n, 1)))

    def rows(self, rows: np.ndarray | slice) -> ObserverMemory:
        """The memory of ``rows`` (copies for an index array)."""
        return ObserverMemory(*(x[rows] for x in self))

    def assign(self, rows: np.ndarray | slice, other: ObserverMemory) -> None:
        """Write ``other`` into ``rows``, in place."""
        for mine, theirs in zip(self, other, strict=True):
            mine[rows] = theirs


def observer_period(
    mem: ObserverMemory, obs: Observation, command: np.ndarray, dt: float, leak_s: float = ERROR_LEAK_S
) -> ObserverMemory:
    """The memory after one control period that started at ``obs`` under ``command`` [V], the
    integral's leak time constant ``leak_s`` [s].
    """
    e = obs.theta_ref - obs.theta
    leak = np.exp(-dt / leak_s)
    model = A * command + B_NOMINAL * obs.theta_d + C * obs.theta
    return ObserverMemory(leak * mem.integral + dt * e, mem.model_sum + model, mem.rate0, mem.periods + 1.0)


def observer_restart(mem: ObserverMemory, obs: Observation, fresh: bool = False) -> ObserverMemory:
    """The memory with a new window starting at ``obs`` (a decision); ``fresh`` also clears
    the integral (an episode's start).
    """
    integral = np.zeros_like(mem.integral) if fresh else mem.integral
    return ObserverMemory(integral, np.zeros_like(mem.model_sum), obs.theta_d.copy(), np.zeros_like(mem.periods))


def observer_features(mem: ObserverMemory, obs: Observation, dt: float) -> np.ndarray:
    """The ``observer`` entries 33-38 (scaled and clipped as the others, float32) at ``obs``,
    the end of the window in ``mem``.
    """
    m = np.maximum(mem.periods, 1.0)
    d_hat = np.where(mem.periods > 0, (obs.theta_d - mem.rate0) / (m * dt) - mem.model_sum / m, 0.0)
    raw = np.concatenate((mem.integral, d_hat / A), axis=1)
    return np.clip(raw / _OBSERVER_SCALES, -FEATURE_CLIP, FEATURE_CLIP).astype(np.float32)


class ResidualBatch:
    """``n`` episodes of the arm with ASTSMC inside and an agent deciding every
    ``decision_period`` periods; the same interface as :class:`~astsmc_gym.core.ArmBatch`.

    Args:
        n, dt, u_max, obs_noise: as for :class:`ArmBatch`.
        decision_period: control periods per decision.
        residual_limit: volts of a full-scale action [V].
        base: run ASTSMC (Table 1's gains) inside; False switches it off.
        rate_penalty: weight of the penalty on the action's change per decision.
        base_kappa: adaptation gain of the ASTSMC inside (None: Table 1's).
        residual_power: exponent of the map from action to residual (module docstring).
        observer: add the error's integral and the disturbance estimate (entries 33-38).
        error_l1_weight: weight w of the reward's optional L1 term (module docstring).
        adaptation_range: R of the adaptation channel (module docstring); 1: no channel.
        command_rate_penalty: weight of the penalty on the whole command's change (module docstring).
        error_leak_s: time constant [s] of the ``observer``'s leaky integral of the error.
        gain_range: G of the gain channel (module docstring); 1: no channel.
        base_factory: builds the controller underneath (:class:`BaseController`), called
            with ``(dt, base_kappa)``; required even with ``base=False``, whose features
            still use its slope and initial state.
    """

    def __init__(
        self,
        n: int,
        dt: float,
        u_max: float,
        obs_noise: tuple[float, float],
        decision_period: int = DECISION_PERIOD,
        residual_limit: float = RESIDUAL_LIMIT,
        base: bool = True,
        rate_penalty: float = 0.0,
        base_kappa: float | None = None,
        residual_power: float = 1.0,
        observer: bool = False,
        error_l1_weight: float = 0.0,
        adaptation_range: float = 1.0,
        command_rate_penalty: float = 0.0,
        error_leak_s: float = ERROR_LEAK_S,
        gain_range: float = 1.0,
        base_factory: BaseFactory | None = None,
    ) -> None:
        self.arm = ArmBatch(n, dt, u_max, obs_noise)
        self.leak_s = float(error_leak_s)
        self.command_rate_penalty = float(command_rate_penalty)
        self._u_sent = np.zeros((n, N_JOINTS))  # the last applied command [V]
        self._sent_any = np.zeros(n, dtype=bool)  # whether the episode has applied one
        self.adaptation_range, self.gain_range = float(adaptation_range), float(gain_range)
        self.channels = action_channels(self.adaptation_range, self.gain_range)
        self.error_l1_weight = float(error_l1_weight)
        self._mem = ObserverMemory.zeros(n) if observer else None
        self.power = float(residual_power)
        self.n, self.dt, self.u_max = n, self.arm.dt, self.arm.u_max
        self.period, self.limit_v, self.rate_penalty = decision_period, residual_limit, rate_penalty
        self._base = make_base(base_factory, dt, base_kappa)  # its slope and initial state serve even when off
        self.controller = self._base if base else None
        self._slope = self._base.slope
        self._obs = np.zeros((n, 15), dtype=np.float32)
        self._state = self._base.initial_state(n)
        self._u_prev = np.zeros((n, N_JOINTS))
        self._a_prev = np.zeros((n, N_JOINTS))
        #: also put each joint's share of the reward in ``extra["joint_reward"]`` (n, 3)
        self.joint_rewards = False
        #: also put the reward's terms in ``extra``: ``reward_error``, ``reward_l1``,
        #: ``reward_rate`` and ``reward_command``, arrays (n,) that add up to the reward
        self.reward_terms = False

    # the parts of ArmBatch's interface the envs use
    @property
    def theta(self) -> np.ndarray:
        """Joint angles [deg], ``(n, 3)``."""
        return self.arm.theta

    @property
    def ref_buf(self) -> np.ndarray:
        """Reference (angle, rate, acceleration), ``(n, 9)``."""
        return self.arm.ref_buf

    @property
    def now(self) -> int:
        """Global control-period counter."""
        return self.arm.now

    @property
    def origin(self) -> np.ndarray:
        """Global period of each episode's start."""
        return self.arm.origin

    def error(self, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Tracking error from the true state [deg]."""
        return self.arm.error(rows)

    def true_state(self) -> np.ndarray:
        """(theta [deg], theta_d [deg/s]) per episode, ``(n, 2, 3)``."""
        return self.arm.true_state()

    def steps_done(self) -> np.ndarray:
        """Control periods elapsed in each episode."""
        return self.arm.steps_done()

    def features(self, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """The agent's observation of ``rows``."""
        z, b_hat = self._state
        feats = residual_features(
            self._obs[rows], z[rows], b_hat[rows], self._u_prev[rows], self._a_prev[rows], self._slope
        )
        if self._mem is None:
            return feats
        extra = observer_features(self._mem.rows(rows), split_observation(self._obs[rows]), self.dt)
        return np.concatenate((feats, extra), axis=1)

    def load(self, rows: np.ndarray, episodes: list[Any], noise_seeds: list[int], limits: list[int]) -> Any:
        """Start episodes (see :meth:`ArmBatch.load`); returns (agent observation, f) of ``rows``."""
        if any(lim % self.period for lim in limits):
            raise ValueError(f"decision_period: {self.period} periods must divide the episode's {limits[0]} periods")
        obs, f = self.arm.load(rows, episodes, noise_seeds, limits)
        self._obs[rows] = obs
        fresh_z, fresh_b = self._base.initial_state(len(rows))
        self._state[0][rows], self._state[1][rows] = fresh_z, fresh_b
        self._u_prev[rows] = 0.0
        self._a_prev[rows] = 0.0
        self._u_sent[rows] = 0.0
        self._sent_any[rows] = False
        if self._mem is not None:
            self._mem.assign(rows, observer_restart(self._mem.rows(rows), split_observation(obs), fresh=True))
        return self.features(rows), f

    def step(self, action: np.ndarray) -> StepResult:
        """One decision: ``decision_period`` control periods with the residual held.

        ``action`` is the agent's, ``(n, 3 channels)`` (:func:`action_channels`), finite;
        values beyond [-1, 1] are clipped.
        """
        both = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        a, scale, gains = split_action(both, self.adaptation_range, self.gain_range)
        shaped = shape_action(a, self.power)
        residual = shaped * self.limit_v
        n, p = self.n, self.period
        reward = np.zeros(n)
        alive = np.ones(n, dtype=bool)
        failed = np.zeros(n, dtype=bool)
        error_trace = np.empty((n, p, N_JOINTS))
        u_trace = np.empty((n, p, N_JOINTS))
        obs, state, u_base, mem = self._obs, self._state, self._u_prev, self._mem
        joint = np.zeros((n, N_JOINTS)) if self.joint_rewards else None
        l1 = self.error_l1_weight
        l1_sum = np.zeros(n) if self.reward_terms else None  # the L1 term's share of ``reward``
        # sum_k |u[k] - u[k-1]| over the decision's live periods [V], only when the reward charges it
        moved = np.zeros((n, N_JOINTS)) if self.command_rate_penalty else None
        u_last = self._u_sent  # the command applied before this period
        res = None
        for k in range(p):
            error_trace[:, k] = self.arm.error()
            parts = split_observation(obs)
            u_base, state = base_command(self.controller, parts, state, scale, gains)
            command = u_base + residual
            if mem is not None:
                mem = observer_period(mem, parts, command, self.dt, self.leak_s)
            # the command as a policy of the base env sends it: float32 (so the two agree bit for bit)
            res = self.arm.step(command.astype(np.float32))
            u_trace[:, k] = res.u
            if moved is not None:  # an episode's first period has no predecessor
                counted = alive & self._sent_any if k == 0 else alive
                moved += np.where(counted[:, None], np.abs(res.u - u_last), 0.0)
                u_last = res.u
            obs = res.obs
            step_reward = res.reward
            if l1:
                l1_term = -l1 * np.abs(res.error) / REWARD_SCALE_DEG  # (n, 3), joint i's share
                step_reward = step_reward + l1_term.mean(axis=1)
            reward += np.where(alive, step_reward, 0.0)
            if l1_sum is not None and l1:
                l1_sum += np.where(alive, l1_term.mean(axis=1), 0.0)
            if joint is not None:
                per = -((res.error / REWARD_SCALE_DEG) ** 2)  # joint i's term of res.reward, times 3
                if l1:
                    per = per + l1_term
                joint += np.where(alive[:, None], per, 0.0)
            newly = res.failed & alive
            if newly.any():  # the error's penalty held for the rest of the episode, as the metric holds it
                remaining = (self.arm.limit - self.arm.steps_done()).clip(0)
                reward += np.where(newly, step_reward * remaining, 0.0)
                if l1_sum is not None and l1:
                    l1_sum += np.where(newly, l1_term.mean(axis=1) * remaining, 0.0)
                if joint is not None:
                    joint += np.where(newly[:, None], per * remaining[:, None], 0.0)
                failed |= newly
                alive &= ~newly
        self._obs, self._state, self._u_prev, self._mem = obs, state, u_base, mem
        self._u_sent = u_trace[:, -1].copy()
        self._sent_any[:] = True
        change = np.abs(shaped - shape_action(self._a_prev, self.power))
        self._a_prev = a
        rate = self.rate_penalty * np.mean(change, axis=1)
        joint_penalty = self.rate_penalty * change
        terms = None
        if l1_sum is not None:  # before ``reward`` becomes the decision's
            command_term = np.zeros(n) if moved is None else self.command_rate_penalty * np.mean(moved, axis=1)
            values = ((reward - l1_sum) / p, l1_sum / p, -rate, -command_term / self.limit_v)
            terms = dict(zip(REWARD_TERMS, values, strict=True))
        if moved is not None:
            joint_penalty = joint_penalty + self.command_rate_penalty * moved / self.limit_v
            reward = reward / p - np.mean(joint_penalty, axis=1)
        else:  # the expression of the runs before the command term, bit for bit
            reward = reward / p - rate
        extra = {"u_base": u_base.copy(), "residual": residual, "error_trace": error_trace, "u_trace": u_trace}
        if terms is not None:
            extra.update({f"reward_{k}": v for k, v in terms.items()})
        if scale is not None:
            extra["kappa_scale"] = scale
        if gains is not None:
            extra["gain_scale"] = gains
        if joint is not None:
            extra["joint_error_reward"] = joint / p
            extra["joint_reward"] = joint / p - joint_penalty
        feats = self.features()
        if mem is not None:  # the next decision's window starts here
            self._mem = observer_restart(mem, split_observation(obs))
        return StepResult(feats, reward, failed, res.truncated & ~failed, res.time, res.error, res.u, res.f, extra)


class ResidualAgentPolicy(BatchedPolicy):
    """A trained residual agent as a policy of the base env ``ThreeDofArm-v0``.

    It runs the same ASTSMC, builds the agent's observation with :func:`residual_features`
    every ``decision_period`` periods of each episode, holds the agent's action in between,
    and adds the residual ``residual_limit * sign(a) |a|^residual_power`` volts (and, with
    ``adaptation_range`` > 1, scales the base's adaptation gain by R^min(b, 0)): on the base env it
    acts exactly as the agent did in ``ThreeDofArmResidual-v0``. ``agent`` is anything
    with SB3's ``predict`` (a trained model); ``base_factory`` builds the controller underneath,
    as for :class:`ResidualBatch`.
    """

    name = "residual"

    def __init__(
        self,
        agent: Any,
        decision_period: int = DECISION_PERIOD,
        residual_limit: float = RESIDUAL_LIMIT,
        base: bool = True,
        dt: float = 1e-3,
        base_kappa: float | None = None,
        residual_power: float = 1.0,
        observer: bool = False,
        adaptation_range: float = 1.0,
        error_leak_s: float = ERROR_LEAK_S,
        gain_range: float = 1.0,
        base_factory: BaseFactory | None = None,
    ) -> None:
        super().__init__(dt=dt)
        self.leak_s = float(error_leak_s)
        self.adaptation_range, self.gain_range = float(adaptation_range), float(gain_range)
        self.channels = action_channels(self.adaptation_range, self.gain_range)
        self.agent, self.period, self.limit_v = agent, int(decision_period), float(residual_limit)
        self.power, self.observer = float(residual_power), bool(observer)
        self._base = make_base(base_factory, dt, base_kappa)
        self.controller = self._base if base else None
        self._slope = self._base.slope

    @classmethod
    def from_settings(cls, agent: Any, settings: Any, dt: float, base_factory: BaseFactory) -> ResidualAgentPolicy:
        """The policy of an agent trained on a residual env with ``settings`` (its
        :class:`~astsmc_gym.residual_env.ResidualSettings`) over the controller ``base_factory``
        builds.
        """
        return cls(agent, dt=dt, base_factory=base_factory, **cls.settings_kwargs(settings))

    @staticmethod
    def settings_kwargs(settings: Any) -> dict[str, Any]:
        """The arguments of :class:`ResidualAgentPolicy` that a residual env's ``settings`` fix (all but the agent,
        ``dt`` and ``base_factory``).
        """
        return {
            "decision_period": settings.decision_period,
            "residual_limit": settings.residual_limit,
            "base": settings.base,
            "base_kappa": settings.base_kappa,
            "residual_power": settings.residual_power,
            "observer": settings.observer,
            "adaptation_range": settings.adaptation_range,
            "error_leak_s": settings.error_leak_s,
            "gain_range": settings.gain_range,
        }

    def initial_state(self, n: int) -> tuple[np.ndarray, ...]:
        """ASTSMC's (z, b_hat), the last command, the held action ``(n, 3 channels)`` and the
        period counter, then the :class:`ObserverMemory` with ``observer``.
        """
        z, b_hat = self._base.initial_state(n)
        held = np.zeros((n, N_JOINTS * self.channels))
        own = (z, b_hat, np.zeros((n, N_JOINTS)), held, np.zeros((n, N_JOINTS)))
        return own + (tuple(ObserverMemory.zeros(n)) if self.observer else ())

    def control(self, obs: Any, state: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """One control period (see the class docstring)."""
        z, b_hat, u_prev, a_held, count = state[:5]
        mem = ObserverMemory(*state[5:]) if self.observer else None
        raw = np.concatenate(obs, axis=1)  # back to the (n, 15) layout
        decide = count[:, 0] % self.period == 0
        a_held = a_held.copy()
        if decide.any():
            feats = residual_features(
                raw[decide], z[decide], b_hat[decide], u_prev[decide], a_held[decide, :N_JOINTS], self._slope
            )
            if mem is not None:
                seen = Observation(*(x[decide] for x in obs))
                feats = np.concatenate((feats, observer_features(mem.rows(decide), seen, self.dt)), axis=1)
                mem = ObserverMemory(*(x.copy() for x in mem))
                mem.assign(decide, observer_restart(mem.rows(decide), seen))
            a, _ = self.agent.predict(feats, deterministic=True)
            a_held[decide] = np.clip(np.asarray(a, dtype=np.float64).reshape(-1, N_JOINTS * self.channels), -1.0, 1.0)
        a, scale, gains = split_action(a_held, self.adaptation_range, self.gain_range)
        u_base, (z, b_hat) = base_command(self.controller, obs, (z, b_hat), scale, gains)
        residual = shape_action(a, self.power) * self.limit_v
        u = u_base + residual
        self.last = {"u": u, "u_base": u_base, "residual": residual}
        own = (z, b_hat, u_base, a_held, count + 1)
        return u, own + (tuple(observer_period(mem, obs, u, self.dt, self.leak_s)) if mem is not None else ())
