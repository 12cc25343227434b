"""The batch of episodes that both the scalar and the vector env drive.

:class:`ArmBatch` holds ``n`` episodes in lockstep: their plants (drawn from a
:class:`~astsmc_gym.scenarios.Scenario`), states, references, and the observation buffer. The
physics is :func:`astsmc_gym.plant.advance`; this module only does the bookkeeping around it
(references, reward, failure, observation), in the same compiled call a period. The scalar
env is an ``ArmBatch`` of one, so the two envs cannot drift apart.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from astsmc_gym import plant
from astsmc_gym._jit import njit_noalias
from astsmc_gym.params import ENVELOPE_DEG, N_JOINTS
from astsmc_gym.plant import Discretization, PlantParams
from astsmc_gym.references import ReferenceBatch
from astsmc_gym.scenarios import MAX_DELAY, Episode

__all__ = ["OBS_BOUND", "OBS_LABELS", "OBS_SIZE", "REWARD_SCALE_DEG", "ArmBatch", "StepResult", "check_action"]

OBS_SIZE = 15
#: declared bound of every observation entry: float32's largest finite value (the angles are
#: not bounded by the space; the 720 deg envelope ends the episode, and a failed state is
#: clamped to half this bound so that the observation stays finite and inside the space)
OBS_BOUND = float(np.finfo(np.float32).max)
#: observation layout: name and unit of each entry
OBS_LABELS = tuple(
    f"{name}_{j + 1} [{unit}]"
    for name, unit in (
        ("theta_ref", "deg"),
        ("theta_ref_d", "deg/s"),
        ("theta_ref_dd", "deg/s^2"),
        ("theta", "deg"),
        ("theta_d", "deg/s"),
    )
    for j in range(N_JOINTS)
)
REWARD_SCALE_DEG = 10.0  #: reward = -mean_i (e_i / 10 deg)^2


def check_action(action: object, shape: tuple[int, ...]) -> np.ndarray:
    """Validate an action [V]: a finite array of ``shape``. Returns it as float32 or float64.

    Raises:
        ValueError: naming the bad value when the shape is wrong or an entry is NaN or infinite.

    """
    try:
        a = np.asarray(action)
    except (TypeError, ValueError):  # ragged nested lists
        raise ValueError(f"action must be an array of volts of shape {shape}, got {action!r}") from None
    if a.dtype.kind not in "iuf":  # strings, bools and objects are not volts, even when they convert
        raise ValueError(
            f"action must be an array of volts of shape {shape} (numbers), got dtype {a.dtype}: {action!r}"
        )
    if a.dtype != np.float32 and a.dtype != np.float64:
        try:
            a = a.astype(np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be an array of volts of shape {shape}, got {action!r}") from None
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape} (volts per joint), got shape {a.shape}: {action!r}")
    if not _all_finite(a.ravel()):
        raise ValueError(f"action must be finite (volts per joint), got {action!r}")
    return a


@njit_noalias()
def _all_finite(x: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Whether every entry is finite: x - x is 0 for finite x and NaN for inf or NaN, and the
    branch-free OR over the entries vectorises (a third of numpy's isfinite().all() time).
    """
    bad = False
    for i in range(x.shape[0]):
        bad |= (x[i] - x[i]) != 0.0
    return not bad


class StepResult(NamedTuple):
    """What one period returns, arrays over the batch.

    Attributes:
        obs: observations, ``(n, 15)`` float32 (layout :data:`OBS_LABELS`).
        reward: ``-mean_i (e_i / 10 deg)^2``, ``(n,)``.
        failed: state left the envelope (|theta| > 720 deg or non-finite), ``(n,)``.
        truncated: the episode reached its length (and did not fail), ``(n,)``.
        time: time of the observation since the episode's start [s], ``(n,)``.
        error: tracking error theta_ref - theta from the true state [deg], ``(n, 3)``.
        u: applied (saturated) voltage over the period [V], ``(n, 3)``.
        f: perturbation f_i at the period's start [deg/s^2], ``(n, 3)``.

    """

    obs: np.ndarray
    reward: np.ndarray
    failed: np.ndarray
    truncated: np.ndarray
    time: np.ndarray
    error: np.ndarray
    u: np.ndarray
    f: np.ndarray
    extra: dict[str, np.ndarray] | None = None


class ArmBatch:
    """``n`` episodes of the 3-DOF arm, advanced one control period at a time.

    Args:
        n: number of episodes.
        dt: control period [s].
        u_max: actuator saturation [V].
        obs_noise: standard deviations of the measurement noise added to the observed angle
            [deg] and rate [deg/s]; ``(0, 0)`` is noise-free.

    Each episode's sensing and actuation (:class:`~astsmc_gym.scenarios.Sensing`) adds its
    own noise (the stds combine with ``obs_noise`` as sqrt(s1^2 + s2^2)), quantises the
    measured angle, and delays and lags the command: the saturated command u[k] goes through
    a delay line of d periods and the lag v[k] = alpha v[k-1] + (1 - alpha) u[k - d], and v is
    held over the period. With every episode ideal none of this runs, and the bits are those
    of the plain batch.
    """

    def __init__(self, n: int, dt: float, u_max: float, obs_noise: tuple[float, float] = (0.0, 0.0)) -> None:
        self.n, self.dt, self.u_max = n, float(dt), float(u_max)
        self.noise = np.repeat(np.asarray(obs_noise, dtype=float), N_JOINTS)  # (6,)
        self._noise_std = np.tile(self.noise, (n, 1))  # per episode: angle and rate stds, (n, 6)
        self._noisy = bool(self.noise.any())
        self._quant = np.zeros((n, N_JOINTS))  # encoder step [deg] per episode and joint
        self._delay = np.zeros((n, N_JOINTS), dtype=np.int64)  # input delay [periods]
        self._alpha = np.zeros((n, N_JOINTS))  # the lag's exp(-dt / T)
        self._history = np.zeros((MAX_DELAY + 1, n, N_JOINTS))  # saturated commands, a ring by period
        self._applied = np.zeros((n, N_JOINTS))  # the lag's output [V]
        self._quantized = self._actuated = False
        #: theta [deg], theta_d [deg/s], sin and cos of the vibration's phase; (4, n, 3)
        self.state = np.zeros((4, n, N_JOINTS))
        self.state[3] = 1.0
        self.ref_buf = np.zeros((n, 9))  # theta_ref [deg], theta_ref_d [deg/s], theta_ref_dd [deg/s^2]
        self.now = 0  # global period counter
        # per episode: global period of its t = 0, and its length in periods (views of one array)
        self._meta = np.zeros((n, 2), dtype=np.int64)
        self.origin = self._meta[:, 0]
        self.ref = ReferenceBatch(n, self.dt)
        ones = np.ones((n, N_JOINTS))
        self.disc = Discretization.from_params(
            PlantParams(
                a=ones,
                b=-ones,
                c=0 * ones,
                rho=0 * ones,
                vibration_amp=0 * ones,
                vibration_freq=0 * ones,
                vibration_phase=0 * ones,
                friction=0 * ones,
                friction_width=ones,
            ),
            self.dt,
        )
        self._noise_rngs: list[np.random.Generator | None] = [None] * n
        # each noisy episode's next NOISE_BLOCK periods of standard normals, drawn at once from its
        # own generator (the same stream as six at a time), and the position in it
        self._noise_block = np.zeros((0, NOISE_BLOCK, 6))  # (n, NOISE_BLOCK, 6) once an episode is noisy
        self._noise_pos = np.zeros(n, dtype=np.intp)
        self._has_noise = np.zeros(n, dtype=bool)  # the episodes with a generator
        self._meta[:, 1] = np.iinfo(np.int64).max
        self._make_views()

    def _make_views(self) -> None:
        """Views into the batch's arrays: each episode's origin and length, and the flat rows
        the compiled period reads (rebuilt after unpickling, which does not keep views).
        """
        self.origin, self.limit = self._meta[:, 0], self._meta[:, 1]
        self._rows, self._k = plant.flat_views(self.state, self.disc)

    def __getstate__(self) -> dict[str, object]:
        return {k: v for k, v in self.__dict__.items() if k not in ("origin", "limit", "_rows", "_k")}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._make_views()

    @property
    def theta(self) -> np.ndarray:
        """Joint angles [deg], ``(n, 3)`` (a view)."""
        return self.state[0]

    @property
    def omega(self) -> np.ndarray:
        """Joint rates [deg/s], ``(n, 3)`` (a view)."""
        return self.state[1]

    # ------------------------------------------------------------------ episodes
    def load(
        self, rows: np.ndarray, episodes: list[Episode], noise_seeds: list[int], limits: list[int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Start ``episodes`` in ``rows`` at the current period, each to last ``limits``
        periods. Returns (obs, f) of those rows.
        """
        rows = np.asarray(rows, dtype=np.intp)
        self.limit[rows] = limits
        new = PlantParams.stack([e.plant for e in episodes])
        self.disc.assign(rows, Discretization.from_params(new, self.dt))
        theta0 = np.stack([e.theta0 for e in episodes])
        self.state[0, rows] = theta0
        self.state[1, rows] = 0.0
        self.state[2, rows] = np.sin(new.vibration_phase)
        self.state[3, rows] = np.cos(new.vibration_phase)
        self.origin[rows] = self.now
        self.ref.load(rows, [e.reference for e in episodes], theta0, self.now)
        self.ref.update(self.now, self.ref_buf)
        self._load_sensing(rows, episodes)
        for r, s in zip(rows, noise_seeds, strict=True):
            rng = np.random.default_rng(s) if self._noise_std[r].any() else None
            self._noise_rngs[r] = rng
            self._has_noise[r] = rng is not None
            if rng is not None:
                if not len(self._noise_block):
                    self._noise_block = np.zeros((self.n, NOISE_BLOCK, 6))
                self._noise_block[r] = rng.standard_normal((NOISE_BLOCK, 6))
                self._noise_pos[r] = 0
        f = plant.perturbation(new, 0.0, self.state[1, rows])
        obs = _assemble(self.ref_buf[rows], self.state[0, rows], self.state[1, rows])
        return self._add_noise(obs, rows), f

    def _load_sensing(self, rows: np.ndarray, episodes: list[Episode]) -> None:
        """Each new episode's noise stds, encoder step, delay and lag; a clean delay line."""
        for r, e in zip(rows, episodes, strict=True):
            s = e.sensing
            extra = np.concatenate((s.noise_angle, s.noise_rate))
            self._noise_std[r] = np.where(extra == 0.0, self.noise, np.hypot(self.noise, extra))
            self._quant[r] = s.quantization
            self._delay[r] = s.delay
            lag_s = s.lag * 1e-3
            self._alpha[r] = np.where(lag_s > 0.0, np.exp(-self.dt / np.where(lag_s > 0.0, lag_s, 1.0)), 0.0)
        self._history[:, rows] = 0.0
        self._applied[rows] = 0.0
        self._noisy = bool(self._noise_std.any())
        self._quantized = bool(self._quant.any())
        self._actuated = bool(self._delay.any() or self._alpha.any())

    def _actuate(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The saturated command [V] and the voltage that reaches the motor after the delay
        line and the lag, both ``(n, 3)`` float64 (see the class docstring).
        """
        u = np.clip(action.astype(np.float64), -self.u_max, self.u_max)
        size = self._history.shape[0]
        self._history[self.now % size] = u
        delayed = np.take_along_axis(self._history, ((self.now - self._delay) % size)[None], axis=0)[0]
        self._applied = self._alpha * self._applied + (1.0 - self._alpha) * delayed
        return u, self._applied

    def error(self, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Tracking error theta_ref - theta from the true state [deg], ``(len(rows), 3)``."""
        return self.ref_buf[rows, 0:3] - self.state[0, rows]

    def true_state(self) -> np.ndarray:
        """(theta [deg], theta_d [deg/s]) of every episode as a copy, ``(n, 2, 3)``."""
        return self.state[0:2].transpose(1, 0, 2).copy()

    def steps_done(self) -> np.ndarray:
        """Periods elapsed in each episode, ``(n,)``."""
        return self.now - self.origin

    # ------------------------------------------------------------------ stepping
    def step(self, action: np.ndarray) -> StepResult:
        """Advance every episode by one period under ``action`` [V], shape ``(n, 3)``, already
        validated by :func:`check_action`; values beyond +-u_max are saturated.
        """
        extra = None
        if self._actuated:
            command, applied = self._actuate(action)
            action = applied
        self.now += 1
        self.ref.update(self.now, self.ref_buf)  # the references at the period's end
        obs, out, flags, u, f = _period(
            *self._rows, action.reshape(-1), self._k, self.u_max, self.ref_buf, self.now, self._meta, self.dt
        )
        error, reward, time, failed, truncated = out[:, 0:3], out[:, 3], out[:, 4], flags[:, 0], flags[:, 1]
        if self._actuated:  # u is what the controller commanded; the motor got u_applied
            extra = {"u_applied": u}
            u = command
        if self._noisy or self._quantized:
            obs = self._add_noise(obs, np.arange(self.n))
        return StepResult(obs, reward, failed, truncated, time, error, u, f, extra)

    def _add_noise(self, obs: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The measured observation: noise on angle and rate, then the encoder's quantisation."""
        if self._noisy:
            noisy = self._has_noise[rows]
            at, r = np.flatnonzero(noisy), rows[noisy]
            if r.size:
                z = self._noise_block[r, self._noise_pos[r]]
                obs[at, 9:15] += (z * self._noise_std[r]).astype(np.float32)
                self._noise_pos[r] += 1
                for e in r[self._noise_pos[r] == NOISE_BLOCK]:  # a used-up block: the stream's next one
                    self._noise_block[e] = self._noise_rngs[e].standard_normal((NOISE_BLOCK, 6))
                    self._noise_pos[e] = 0
        if self._quantized:
            q = self._quant[rows]
            angle = obs[:, 9:12].astype(np.float64)
            obs[:, 9:12] = np.where(q > 0.0, q * np.round(angle / np.where(q > 0.0, q, 1.0)), angle)
        return obs


_REWARD_FACTOR = -1.0 / (N_JOINTS * REWARD_SCALE_DEG**2)
NOISE_BLOCK = 64  #: periods of measurement noise drawn at once per episode (same stream as one at a time)
_BIG = OBS_BOUND / 2


def _assemble(ref: np.ndarray, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Observation rows from their parts (float32, layout :data:`OBS_LABELS`)."""
    return np.concatenate((ref, theta, omega), axis=1, dtype=np.float32)


@njit_noalias()
def _period(
    s0: np.ndarray,
    s1: np.ndarray,
    s2: np.ndarray,
    s3: np.ndarray,
    action: np.ndarray,
    k: np.ndarray,
    u_max: float,
    ref: np.ndarray,
    now: int,
    meta: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """One period of the batch: :func:`plant.advance` over every element (a loop LLVM
    vectorises), then per episode the float32 observation, error (3), reward and time in
    ``out`` ``(n, 5)`` and failure and truncation in ``flags`` ``(n, 2)``; five allocations
    whatever n. Failed rows are clamped to finite values so that no NaN or inf reaches an
    observation. ``s0..s3``, ``action`` and ``k`` are flat (see :func:`plant.flat_views`),
    ``ref`` holds the references at the period's end, ``meta`` each episode's origin and
    length [periods]. Returns ``(obs, out, flags, u, f)``, u and f ``(n, 3)``.
    """
    n = ref.shape[0]
    u_out, f_out = plant.advance(s0, s1, s2, s3, action, k, u_max)
    obs = np.empty((n, 15), dtype=np.float32)
    out = np.empty((n, 5))
    flags = np.zeros((n, 2), dtype=np.bool_)
    for i in range(n):
        sq = 0.0
        failed = False
        for j in range(3):
            m = 3 * i + j
            e = ref[i, j] - s0[m]
            out[i, j] = e
            sq += e * e
            if not abs(s0[m]) <= ENVELOPE_DEG or not abs(s1[m]) < np.inf:
                failed = True
        out[i, 3] = sq * _REWARD_FACTOR
        if failed:
            for m in range(3 * i, 3 * i + 3):
                v = s0[m]
                s0[m] = 0.0 if v != v else min(max(v, -_BIG), _BIG)
                v = s1[m]
                s1[m] = 0.0 if v != v else min(max(v, -_BIG), _BIG)
        for c in range(9):
            obs[i, c] = ref[i, c]
        for j in range(3):
            obs[i, 9 + j] = s0[3 * i + j]
            obs[i, 12 + j] = s1[3 * i + j]
        steps = now - meta[i, 0]
        flags[i, 0] = failed
        flags[i, 1] = steps >= meta[i, 1] and not failed
        out[i, 4] = steps * dt
    return obs, out, flags, u_out.reshape((n, 3)), f_out.reshape((n, 3))
