r"""Reference trajectories theta_ref(t) with analytic derivatives, batched over episodes.

Three kinds, all of one piecewise form per joint (so a batch may mix them):

* ``"steps"``: a sequence of targets q_j [deg], each held for a duration [s]; the rate and
  acceleration are zero (the jump is not differentiated).
* ``"min-jerk"``: the same sequence, but each move from q_{j-1} to q_j is the minimum-jerk
  polynomial over ``move_time`` T [s], with tau = (t - t_j) / T in [0, 1]:

  .. math:: \theta_{ref} = q_{j-1} + (q_j - q_{j-1})(10\tau^3 - 15\tau^4 + 6\tau^5)

  the first move starts from the initial angle theta_0.
* ``"sine"``: theta_ref = offset + amplitude sin(2 pi f t + phase) [deg], with its exact
  rate [deg/s] and acceleration [deg/s^2].
* ``"sines"``: a sum of ``components`` such sinusoids, offset + sum_c A_c sin(2 pi f_c t +
  phi_c), each component's amplitude, frequency and phase drawn from the same distributions.

A scenario's reference may also be a mixture, ``{any_of: [spec, spec, ...]}``
(:class:`ReferenceMix`): each episode draws one of the specs with equal odds, then its
reference from it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numba
import numpy as np

from astsmc_gym.params import ENVELOPE_DEG, N_JOINTS
from astsmc_gym.params_dist import Param
from astsmc_gym.schema import REFERENCE, check, plain

MAX_COMPONENTS = 8  #: most sinusoids a ``"sines"`` reference sums

__all__ = ["MAX_COMPONENTS", "REFERENCE_KINDS", "ReferenceBatch", "ReferenceMix", "ReferenceRow", "ReferenceSpec"]

REFERENCE_KINDS = ("steps", "min-jerk", "sine", "sines")
_NEVER = 2**62  # a period index no episode reaches


def _p(value: Any) -> Param:
    return Param.parse(value)


@dataclass(frozen=True)
class ReferenceSpec:
    """How an episode's reference is drawn. Plain data; see :meth:`from_data` for files.

    Attributes:
        kind: ``"steps"``, ``"min-jerk"`` or ``"sine"``.
        target: targets of the steps/moves [deg].
        hold: time each target is held, move included [s].
        move_time: duration of each minimum-jerk move [s] (``"min-jerk"`` only).
        offset: centre of the sinusoid [deg] (``"sine"`` only).
        amplitude: amplitude of the sinusoid [deg].
        frequency: frequency of the sinusoid [Hz].
        phase: phase of the sinusoid at t = 0 [rad].
        components: number of sinusoids summed (``"sines"`` only).

    """

    kind: str = "steps"
    target: Param = field(default_factory=lambda: _p({"low": -30.0, "high": 30.0}))
    hold: Param = field(default_factory=lambda: _p({"low": 1.0, "high": 3.0}))
    move_time: float = 0.5
    offset: Param = field(default_factory=lambda: _p(0.0))
    amplitude: Param = field(default_factory=lambda: _p(20.0))
    frequency: Param = field(default_factory=lambda: _p(0.5))
    phase: Param = field(default_factory=lambda: _p(0.0))
    components: int = 2

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name in ("kind", "move_time", "components"):
                continue
            object.__setattr__(self, f.name, Param.parse(getattr(self, f.name), f"reference.{f.name}"))
        if self.kind not in REFERENCE_KINDS:
            raise ValueError(f"reference.kind: {self.kind!r} is not one of {list(REFERENCE_KINDS)}")
        try:
            mt = float(self.move_time)
        except (TypeError, ValueError):
            raise ValueError(f"reference.move_time: expected seconds, got {self.move_time!r}") from None
        object.__setattr__(self, "move_time", mt)
        if not (math.isfinite(mt) and mt > 0):
            raise ValueError(f"reference.move_time: expected a positive number of seconds, got {mt!r}")
        self.hold.check("reference.hold [s]", min_value=0.0, strict=True)
        if self.kind == "min-jerk" and np.any(self.hold.low < mt):
            raise ValueError(
                f"reference.move_time: {mt} s is longer than the shortest hold "
                f"{float(self.hold.low.min())} s; a move must end before the next begins"
            )
        for name in ("target", "offset"):
            getattr(self, name).check(f"reference.{name} [deg]", min_value=-ENVELOPE_DEG, max_value=ENVELOPE_DEG)
        self.amplitude.check("reference.amplitude [deg]", min_value=0.0, max_value=ENVELOPE_DEG)
        c = self.components
        if isinstance(c, bool) or not isinstance(c, int | np.integer) or not 1 <= c <= MAX_COMPONENTS:
            raise ValueError(f"reference.components: expected an integer in [1, {MAX_COMPONENTS}], got {c!r}")
        self.frequency.check("reference.frequency [Hz]", min_value=0.0, max_value=1e3)

    @classmethod
    def from_data(
        cls, data: Mapping[str, Any] | ReferenceSpec | ReferenceMix, base: ReferenceSpec | ReferenceMix | None = None
    ) -> ReferenceSpec | ReferenceMix:
        """Build from a mapping (fields as keys), starting from ``base`` (default: the defaults).

        ``{any_of: [mapping, ...]}`` builds a :class:`ReferenceMix` (each from the defaults);
        fields given over a mixture ``base`` change every spec of the mixture.
        """
        if isinstance(data, ReferenceSpec | ReferenceMix):
            return data
        # the written forms, strictly (astsmc_gym.schema)
        check(REFERENCE, {"reference": data}, "scenario", field_first=True)
        data = plain(data)
        if "any_of" in data:
            return ReferenceMix(tuple(cls.from_data(s) for s in data["any_of"]))
        if isinstance(base, ReferenceMix):
            return ReferenceMix(tuple(cls.from_data(data, s) for s in base.specs))
        return replace(base or cls(), **data)

    def to_data(self) -> dict[str, Any]:
        """JSON/YAML-serialisable form."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_data() if isinstance(v, Param) else v
        return out

    def sample(self, rng: np.random.Generator, duration: float, dt: float) -> ReferenceRow:
        """Draw one episode's reference covering ``duration`` seconds at period ``dt``.

        Draw order: steps/min-jerk: targets, then holds; sine: offset, amplitude, frequency,
        phase; sines: offset, then amplitude, frequency and phase of each component in turn.
        """
        if self.kind in ("sine", "sines"):
            offset = self.offset.sample(rng)
            parts = [
                (self.amplitude.sample(rng), 2.0 * np.pi * self.frequency.sample(rng), self.phase.sample(rng))
                for _ in range(1 if self.kind == "sine" else self.components)
            ]
            return ReferenceRow(
                starts=np.zeros((N_JOINTS, 1), dtype=np.int64),
                targets=offset[:, None],
                move_steps=0.0,
                dt=dt,
                amplitude=np.stack([a for a, _, _ in parts], axis=1),
                omega=np.stack([w for _, w, _ in parts], axis=1),
                phase=np.stack([ph for _, _, ph in parts], axis=1),
                kind=self.kind,
            )
        if self.kind == "min-jerk" and self.move_time < dt:
            raise ValueError(
                f"reference.move_time: {self.move_time} s is shorter than one control period ({dt} s); "
                "use kind 'steps' for a jump"
            )
        shortest = max(round(float(self.hold.low.min()) / dt), 1)  # periods, as holds are rounded
        count = math.ceil(round(duration / dt) / shortest) + 1
        targets = self.target.sample(rng, size=count)  # (count, 3)
        holds = np.maximum(np.rint(self.hold.sample(rng, size=count) / dt), 1).astype(np.int64)
        starts = np.zeros_like(holds)
        starts[1:] = np.cumsum(holds[:-1], axis=0)
        zeros = np.zeros((N_JOINTS, 1))
        return ReferenceRow(
            starts=starts.T.copy(),
            targets=targets.T.copy(),
            move_steps=(self.move_time / dt) if self.kind == "min-jerk" else 0.0,
            dt=dt,
            amplitude=zeros,
            omega=zeros.copy(),
            phase=zeros.copy(),
            kind=self.kind,
        )


@dataclass(frozen=True)
class ReferenceMix:
    """A mixture of reference specs: each episode draws one with equal odds (one uniform),
    then its reference from that spec.
    """

    specs: tuple[ReferenceSpec, ...]

    def __post_init__(self) -> None:
        if not self.specs or not all(isinstance(s, ReferenceSpec) for s in self.specs):
            raise ValueError(f"reference.any_of: expected one or more references, got {self.specs!r}")

    @property
    def kind(self) -> str:
        """``"mixed"`` (the kinds of the specs vary by episode)."""
        return "mixed"

    def to_data(self) -> dict[str, Any]:
        """JSON/YAML-serialisable form, ``{"any_of": [...]}``."""
        return {"any_of": [s.to_data() for s in self.specs]}

    def sample(self, rng: np.random.Generator, duration: float, dt: float) -> ReferenceRow:
        """Pick a spec (one uniform), then draw from it."""
        k = len(self.specs)
        return self.specs[min(int(rng.random() * k), k - 1)].sample(rng, duration, dt)


@dataclass(frozen=True)
class ReferenceRow:
    """One episode's drawn reference.

    Attributes:
        starts: step index at which each segment starts, shape ``(3, S)``; ``starts[:, 0] = 0``.
        targets: target of each segment [deg], shape ``(3, S)``.
        move_steps: duration of each move in control periods (0: steps).
        dt: control period [s].
        amplitude, omega, phase: the sinusoids [deg], [rad/s], [rad], shape ``(3, C)`` (one
            column per component; ``(3,)`` is read as one component).
        kind: the kind of the spec it was drawn from (``"steps"``, ``"min-jerk"``, ``"sine"``
            or ``"sines"``; for a mixture, the spec this episode drew). It does not change the
            trajectory: analyses split a suite's episodes by it.

    """

    starts: np.ndarray
    targets: np.ndarray
    move_steps: float
    dt: float
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray
    kind: str

    def __post_init__(self) -> None:
        if self.kind not in REFERENCE_KINDS:
            raise ValueError(f"reference kind: {self.kind!r} is not one of {list(REFERENCE_KINDS)}")
        for name in ("amplitude", "omega", "phase"):
            v = np.asarray(getattr(self, name), dtype=np.float64)
            object.__setattr__(self, name, np.ascontiguousarray(v.reshape(N_JOINTS, -1)))

    def evaluate(self, t: np.ndarray, theta0: np.ndarray) -> np.ndarray:
        """Reference at times ``t`` [s] (shape ``(K,)``, rounded to periods): array
        ``(K, 3, 3)`` of (theta_ref [deg], theta_ref_d [deg/s], theta_ref_dd [deg/s^2]) per
        joint, computed by the same per-point code as :class:`ReferenceBatch`.
        """
        k = np.rint(np.asarray(t, dtype=float) / self.dt).astype(np.int64)
        return _series(
            k,
            self.starts,
            self.targets,
            np.asarray(theta0, dtype=float),
            float(self.move_steps),
            self.amplitude,
            self.omega,
            self.phase,
            self.dt,
        )


@numba.njit(cache=True, inline="always")
def _point(
    k: int,
    m: int,
    starts: np.ndarray,
    targets: np.ndarray,
    theta0: float,
    move: float,
    amp: np.ndarray,
    omega: np.ndarray,
    phase: np.ndarray,
    dt: float,
) -> tuple[int, float, float, float]:  # pragma: no cover - compiled
    """Segment index, angle [deg], rate [deg/s] and acceleration [deg/s^2] at period ``k``,
    searching forward from segment ``m``. With ``move`` > 0 periods each segment starts with a
    minimum-jerk move from the previous target (theta0 before the first); else a step.
    """
    s = starts.shape[0]
    while m + 1 < s and starts[m + 1] <= k:
        m += 1
    q = targets[m]
    if move > 0.0:
        q_prev = targets[m - 1] if m > 0 else theta0
        tau = max((k - starts[m]) / move, 0.0)
        if tau >= 1.0:  # the move is over: hold the target exactly
            pos, vel, acc = q, 0.0, 0.0
        else:
            T = move * dt
            dq = q - q_prev
            tau2 = tau * tau
            pos = q_prev + dq * (tau2 * tau * (10.0 - 15.0 * tau + 6.0 * tau2))
            vel = dq * (30.0 * tau2 * (1.0 - tau) ** 2 / T)
            acc = dq * (60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (T * T))
    else:
        pos, vel, acc = q, 0.0, 0.0
    for c in range(amp.shape[0]):  # the sinusoids, in order (zero amplitudes add nothing)
        if amp[c] != 0.0:
            ph = omega[c] * (k * dt) + phase[c]
            sn = np.sin(ph)
            pos += amp[c] * sn
            vel += amp[c] * omega[c] * np.cos(ph)
            acc -= amp[c] * omega[c] * omega[c] * sn
    return m, pos, vel, acc


@numba.njit(cache=True)
def _series(
    ks: np.ndarray,
    starts: np.ndarray,
    targets: np.ndarray,
    theta0: np.ndarray,
    move: float,
    amp: np.ndarray,
    omega: np.ndarray,
    phase: np.ndarray,
    dt: float,
) -> np.ndarray:  # pragma: no cover - compiled
    out = np.empty((ks.shape[0], 3, 3))
    for j in range(3):
        for t in range(ks.shape[0]):
            _, p, v, a = _point(ks[t], 0, starts[j], targets[j], theta0[j], move, amp[j], omega[j], phase[j], dt)
            out[t, 0, j] = p
            out[t, 1, j] = v
            out[t, 2, j] = a
    return out


@numba.njit(cache=True, nogil=True)
def _update(
    now: int,
    every: bool,
    origin: np.ndarray,
    starts: np.ndarray,
    targets: np.ndarray,
    idx: np.ndarray,
    theta0: np.ndarray,
    move: np.ndarray,
    amp: np.ndarray,
    omega: np.ndarray,
    phase: np.ndarray,
    dt: float,
    out: np.ndarray,
    next_switch: np.ndarray,
    episode_next: np.ndarray,
) -> int:  # pragma: no cover - compiled
    """Write the reference at global period ``now`` into ``out`` for the (episode, joint)
    pairs that are due (``next_switch <= now``, or all with ``every``) and set their next
    switch [global period], and ``episode_next`` (the earliest of each episode's three).
    Returns the earliest next switch of the batch: one pass over the episodes.
    """
    s = starts.shape[2]
    earliest = _NEVER
    for i in range(origin.shape[0]):
        if not every and episode_next[i] > now:
            earliest = min(earliest, episode_next[i])
            continue
        for j in range(3):
            if every or next_switch[i, j] <= now:
                m, p, v, a = _point(
                    now - origin[i],
                    idx[i, j],
                    starts[i, j],
                    targets[i, j],
                    theta0[i, j],
                    move[i, j],
                    amp[i, j],
                    omega[i, j],
                    phase[i, j],
                    dt,
                )
                idx[i, j] = m
                if m + 1 < s and starts[i, j, m + 1] < _NEVER:
                    next_switch[i, j] = origin[i] + starts[i, j, m + 1]
                else:
                    next_switch[i, j] = _NEVER
                out[i, j] = p
                out[i, 3 + j] = v
                out[i, 6 + j] = a
        episode_next[i] = min(next_switch[i, 0], min(next_switch[i, 1], next_switch[i, 2]))
        earliest = min(earliest, episode_next[i])
    return earliest


class ReferenceBatch:
    """The references of ``n`` episodes, advanced one control period at a time.

    Between the switches of a steps-only batch an update costs one integer comparison; at a
    switch, one compiled pass that rewrites the due (episode, joint) pairs alone and finds the
    next switch (a large batch of step references switches somewhere nearly every period).
    With a min-jerk move or a sinusoid anywhere in the batch, every pair is due every period.
    """

    def __init__(self, n: int, dt: float) -> None:
        self.n, self.dt = n, dt
        self._starts = np.zeros((n, N_JOINTS, 1), dtype=np.int64)
        self._targets = np.zeros((n, N_JOINTS, 1))
        self._idx = np.zeros((n, N_JOINTS), dtype=np.int64)
        self._origin = np.zeros(n, dtype=np.int64)  # global period of each episode's k = 0
        self._theta0 = np.zeros((n, N_JOINTS))
        self._move = np.zeros((n, N_JOINTS))
        self._amp = np.zeros((n, N_JOINTS, 1))  # sinusoid components, padded with zero amplitudes
        self._omega = np.zeros((n, N_JOINTS, 1))
        self._phase = np.zeros((n, N_JOINTS, 1))
        self._next_switch = np.zeros((n, N_JOINTS), dtype=np.int64)  # global period
        self._episode_next = np.zeros(n, dtype=np.int64)  # each episode's earliest next switch
        self._next_event = 0
        self._continuous = False  # some episode has a min-jerk move or a sinusoid

    def load(self, rows: np.ndarray, refs: list[ReferenceRow], theta0: np.ndarray, now: int) -> None:
        """Start new episodes in ``rows`` at global period ``now`` (their k = 0)."""
        width = max(r.starts.shape[1] for r in refs)
        if width > self._starts.shape[2]:
            pad = width - self._starts.shape[2]
            self._starts = np.concatenate(
                [self._starts, np.full((self.n, N_JOINTS, pad), _NEVER, dtype=np.int64)], axis=2
            )
            self._targets = np.concatenate([self._targets, np.zeros((self.n, N_JOINTS, pad))], axis=2)
        comps = max(r.amplitude.shape[1] for r in refs)
        if comps > self._amp.shape[2]:
            pad = np.zeros((self.n, N_JOINTS, comps - self._amp.shape[2]))
            self._amp, self._omega, self._phase = (
                np.concatenate([x, pad], axis=2) for x in (self._amp, self._omega, self._phase)
            )
        self._starts[rows] = _NEVER
        self._amp[rows] = 0.0
        for row, r in zip(rows, refs, strict=True):
            s = r.starts.shape[1]
            self._starts[row, :, :s] = r.starts
            self._targets[row, :, :s] = r.targets
            self._targets[row, :, s:] = r.targets[:, -1:]
            self._move[row] = r.move_steps
            c = r.amplitude.shape[1]
            self._amp[row, :, :c] = r.amplitude
            self._omega[row, :, :c] = r.omega
            self._phase[row, :, :c] = r.phase
        self._theta0[rows] = theta0
        self._origin[rows] = now
        self._idx[rows] = 0
        self._next_switch[rows] = now  # due: the next update writes these rows
        self._episode_next[rows] = now
        self._continuous = bool(np.any(self._move > 0) or np.any(self._amp != 0))
        self._next_event = min(self._next_event, now)

    def update(self, now: int, out: np.ndarray) -> None:
        """Write the reference at global period ``now`` into ``out`` (shape ``(n, 9)``:
        theta_ref [deg], theta_ref_d [deg/s], theta_ref_dd [deg/s^2]).
        """
        if not self._continuous and now < self._next_event:
            return
        earliest = _update(
            now,
            self._continuous,
            self._origin,
            self._starts,
            self._targets,
            self._idx,
            self._theta0,
            self._move,
            self._amp,
            self._omega,
            self._phase,
            self.dt,
            out,
            self._next_switch,
            self._episode_next,
        )
        # every pair is due next period in a continuous batch: no need to look for the next switch
        self._next_event = now + 1 if self._continuous else int(earliest)
