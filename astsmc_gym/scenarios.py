"""Scenarios: how each episode's plant, perturbation, start and reference are drawn.

A :class:`Scenario` is plain data. Build one in code, load one from YAML/JSON with
:func:`load_scenario`, take a preset by name from :data:`PRESETS`, and override any field
per episode with ``env.reset(options={...})``. Every per-joint field is a
:class:`~astsmc_gym.params_dist.Param` (a fixed value, a uniform range or a mixture of ranges).

Presets (units: b [1/s], A and F [deg/s^2], nu [Hz], angles [deg], times [s]):

============== ===================================================================================
name           what is drawn per episode
============== ===================================================================================
paper-nominal  b = nominal (-16, -140, -143), f = 0; a 10 deg step on all joints at t = 0 from rest
paper-perturbed b = perturbed (-50, -200, -253), f = 0.15 b theta_d; the same step
randomized     b ~ U[1.2 b_pert, 0.8 b_nom]; rho ~ U[-0.15, 0.15]; A ~ U[0, 0.1 a];
               nu ~ U[0.5, 5]; phi ~ U[0, 2 pi); F ~ U[0, 0.05 a]; theta_0 ~ U[-5, 5];
               steps to targets ~ U[-30, 30], each held ~ U[1, 3]
ood            |b| ~ U[1.2, 1.6] |b_pert| or U[0.5, 0.8] |b_nom| (equal odds, per joint);
               nu ~ U[5, 15]; A ~ U[0, 0.2 a]; targets ~ U[-45, 45]; the rest as randomized
tracking       the randomized plant and perturbation, theta_0 = 0, and a smooth reference within
               the actuator's reach (equal odds): min-jerk moves of 2 s to targets ~ U[-20, 20],
               each held ~ U[2.5, 4], or per joint a sum of two sines, each of amplitude
               ~ U[2.5, 7.5] and frequency ~ U[0.1, 0.4], from 0 (peak rates below 38 deg/s:
               joint 1 at its most damped b (1 + rho) = -69 1/s needs 7.4 V for them)
realistic      tracking's plant, with steps to ~ U[-20, 20] held ~ U[1, 3] as a third reference
               kind, and a real arm's sensing and actuation: input gain a ~ U[0.8, 1.2] a_paper,
               angle noise ~ U[0, 0.02] deg on an encoder of 0.01 deg, rate noise ~ U[0, 2]
               deg/s, a delay of 0, 1 or 2 periods and an actuator lag ~ U[0.5, 3] ms
============== ===================================================================================
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from astsmc_gym.datafiles import read_data_file
from astsmc_gym.params import B_NOMINAL, B_PERTURBED, ENVELOPE_DEG, A, C
from astsmc_gym.params_dist import Param
from astsmc_gym.plant import PlantParams
from astsmc_gym.references import ReferenceMix, ReferenceRow, ReferenceSpec
from astsmc_gym.schema import MAX_DURATION, MAX_NOISE_RATE, ScenarioData, check, check_periods, plain

__all__ = [
    "MAX_DELAY",
    "PRESETS",
    "Episode",
    "Scenario",
    "Sensing",
    "draw_episode",
    "get_scenario",
    "load_scenario",
    "resolve_scenario",
]

_PARAM_FIELDS = (
    "a",
    "b",
    "c",
    "rho",
    "vibration_amp",
    "vibration_freq",
    "vibration_phase",
    "friction",
    "theta0",
)
#: sensing and actuation fields, drawn from their own stream (see :meth:`Scenario.sample_sensing`)
_SENSING_FIELDS = ("noise_angle", "noise_rate", "quantization", "delay", "lag")
MAX_DELAY = 20  #: largest input delay a scenario may draw [control periods]


@dataclass(frozen=True)
class Sensing:
    """One episode's sensing and actuation, arrays of shape ``(3,)`` (all zero: ideal).

    Attributes:
        noise_angle: std of the Gaussian noise on the measured angle [deg].
        noise_rate: std of the Gaussian noise on the measured rate [deg/s].
        quantization: encoder step of the measured angle [deg] (0: none); the measured angle
            is ``q * round((theta + noise) / q)``.
        delay: input delay [control periods], integers: the voltage applied in period k is the
            command of period k - d (zero volts before the episode's start).
        lag: time constant T of the actuator's first-order lag [ms] (0: none): the applied
            voltage is ``v[k] = alpha v[k-1] + (1 - alpha) u[k - d]``, ``alpha = exp(-dt / T)``,
            held over the period, v = 0 at the start.

    """

    noise_angle: np.ndarray
    noise_rate: np.ndarray
    quantization: np.ndarray
    delay: np.ndarray
    lag: np.ndarray

    @classmethod
    def ideal(cls) -> Sensing:
        """No noise, no quantisation, no delay, no lag."""
        z = np.zeros(3)
        return cls(z, z, z, np.zeros(3, dtype=np.int64), z)

    @property
    def is_ideal(self) -> bool:
        """Whether every entry is zero."""
        return not any(np.any(getattr(self, f.name)) for f in fields(self))


@dataclass(frozen=True)
class Episode:
    """One episode's draw.

    Attributes:
        plant: the plant and perturbation, arrays of shape ``(1, 3)``.
        theta0: initial angles [deg], shape ``(3,)``; the arm starts at rest.
        reference: the reference trajectory.

    """

    plant: PlantParams
    theta0: np.ndarray
    reference: ReferenceRow
    sensing: Sensing = field(default_factory=Sensing.ideal)

    def params(self) -> dict[str, np.ndarray]:
        """The episode's true parameters, per joint ``(3,)`` (privileged information: what an
        oracle or an asymmetric critic may use; ordinary policies never see it): the plant's
        ``a, b, c, rho, vibration_amp, vibration_freq, vibration_phase, friction,
        friction_width`` and the sensing's ``noise_angle, noise_rate, quantization, delay,
        lag`` (units as in :class:`Scenario`).
        """
        out = {f.name: np.asarray(getattr(self.plant, f.name))[0].copy() for f in fields(self.plant)}
        out.update({f.name: np.asarray(getattr(self.sensing, f.name)).copy() for f in fields(self.sensing)})
        return out


@dataclass(frozen=True)
class Scenario:
    """A distribution over episodes. Per-joint fields accept anything :meth:`Param.parse` does.

    Attributes:
        name: label used in logs and tables.
        a: input gain a_i [deg/s^2/V] (> 0).
        b: true velocity coefficient b_i [1/s] (< 0).
        c: position coefficient c_i [1/s^2].
        rho: viscous mismatch, f gets rho_i b_i theta_d_i [-] (> -1).
        vibration_amp: A_i of the vibration A_i sin(2 pi nu_i t + phi_i) [deg/s^2] (>= 0).
        vibration_freq: nu_i [Hz] (>= 0).
        vibration_phase: phi_i [rad].
        friction: F_i of the smoothed Coulomb friction -F_i tanh(theta_d / v_F) [deg/s^2] (>= 0).
        friction_width: v_F [deg/s] (> 0).
        theta0: initial angle [deg]; the arm starts at rest.
        reference: how the reference is drawn (:class:`ReferenceSpec`, a mixture
            :class:`~astsmc_gym.references.ReferenceMix`, or a mapping).
        duration: episode length the reference is drawn for [s] (the time limit itself is
            the env's ``max_episode_steps``).
        noise_angle: std of the measurement noise on the angle [deg] (>= 0), added to the
            env's ``obs_noise`` (the two stds combine as sqrt(s1^2 + s2^2)).
        noise_rate: std of the measurement noise on the rate [deg/s] (>= 0), likewise.
        quantization: encoder step of the measured angle [deg] (>= 0; 0: none).
        delay: input delay [control periods], per joint: the integer part of the draw, so
            ``{low: 0, high: 3}`` gives 0, 1 or 2 with equal odds (0 <= delay < MAX_DELAY + 1).
        lag: time constant of the actuator's first-order lag [ms] (>= 0; 0: none).

    The plant, start and reference are drawn from the env's generator; the sensing and
    actuation fields from a stream of their own (:meth:`sample_sensing`), so adding them to a
    scenario leaves every other draw, and the measurement noise's sequence, unchanged. The
    metric always uses the true state.
    """

    name: str = "custom"
    a: Param = field(default_factory=lambda: Param.fixed(A))
    b: Param = field(default_factory=lambda: Param.fixed(B_NOMINAL))
    c: Param = field(default_factory=lambda: Param.fixed(C))
    rho: Param = field(default_factory=lambda: Param.fixed(0.0))
    vibration_amp: Param = field(default_factory=lambda: Param.fixed(0.0))
    vibration_freq: Param = field(default_factory=lambda: Param.fixed(0.0))
    vibration_phase: Param = field(default_factory=lambda: Param.fixed(0.0))
    friction: Param = field(default_factory=lambda: Param.fixed(0.0))
    friction_width: float = 1.0
    theta0: Param = field(default_factory=lambda: Param.fixed(0.0))
    reference: ReferenceSpec | ReferenceMix = field(default_factory=ReferenceSpec)
    duration: float = 10.0
    noise_angle: Param = field(default_factory=lambda: Param.fixed(0.0))
    noise_rate: Param = field(default_factory=lambda: Param.fixed(0.0))
    quantization: Param = field(default_factory=lambda: Param.fixed(0.0))
    delay: Param = field(default_factory=lambda: Param.fixed(0.0))
    lag: Param = field(default_factory=lambda: Param.fixed(0.0))

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ValueError(f"name: expected a string, got {self.name!r}")
        for name in (*_PARAM_FIELDS, *_SENSING_FIELDS):
            object.__setattr__(self, name, Param.parse(getattr(self, name), name))
        object.__setattr__(self, "reference", ReferenceSpec.from_data(self.reference))
        for name in ("friction_width", "duration"):
            v = getattr(self, name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"{name}: expected a positive number, got {v!r}") from None
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a positive number, got {v!r}")
            object.__setattr__(self, name, v)
        if self.duration > MAX_DURATION:
            raise ValueError(f"duration: {self.duration} s is longer than the limit of {MAX_DURATION} s per episode")
        # upper ends: far beyond any arm (the paper's a is at most 10 310, |b| at most 253), and
        # low enough that the plant's arithmetic stays finite (1e308 overflowed to inf)
        self.a.check("a [deg/s^2/V]", min_value=0.0, max_value=1e6, strict=True)
        self.b.check("b [1/s]", min_value=-1e5, max_value=0.0, strict=True)
        self.c.check("c [1/s^2]", min_value=-1e6, max_value=1e6)
        self.rho.check("rho", min_value=-1.0, max_value=100.0, strict=True)
        self.vibration_amp.check("vibration_amp [deg/s^2]", min_value=0.0, max_value=1e7)
        self.vibration_freq.check("vibration_freq [Hz]", min_value=0.0, max_value=1e4)
        self.friction.check("friction [deg/s^2]", min_value=0.0, max_value=1e7)
        self.theta0.check("theta0 [deg]", min_value=-ENVELOPE_DEG, max_value=ENVELOPE_DEG)
        self.noise_angle.check("noise_angle [deg]", min_value=0.0, max_value=ENVELOPE_DEG)
        self.noise_rate.check("noise_rate [deg/s]", min_value=0.0, max_value=MAX_NOISE_RATE)
        self.quantization.check("quantization [deg]", min_value=0.0, max_value=ENVELOPE_DEG)
        self.delay.check("delay [periods]", min_value=0.0, max_value=MAX_DELAY + 1.0, strict=False)
        if np.any(self.delay.high >= MAX_DELAY + 1) or np.any(
            (self.delay.low == self.delay.high) & (self.delay.low != np.floor(self.delay.low))
        ):
            raise ValueError(
                f"delay [periods]: expected whole periods in [0, {MAX_DELAY}] (or a range {{low, high}} below "
                f"{MAX_DELAY + 1}), got {self.delay.describe()}"
            )
        self.lag.check("lag [ms]", min_value=0.0, max_value=1e4)

    @classmethod
    def field_names(cls) -> list[str]:
        """Every field a file or ``reset(options=...)`` may set."""
        return [f.name for f in fields(cls)]

    @classmethod
    def from_data(cls, data: Mapping[str, Any], base: Scenario | None = None) -> Scenario:
        """Build from a mapping of fields, starting from ``base`` (default: the defaults).

        ``base`` may also be named in the mapping as ``{"base": "randomized", ...}``.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"scenario: expected a mapping of fields, got {type(data).__name__}")
        check(ScenarioData, data, "scenario", field_first=True)  # the written forms, strictly (astsmc_gym.schema)
        data = plain(data)
        if "base" in data:
            base = get_scenario(data.pop("base"))
        base = base or cls()
        if "reference" in data:
            data["reference"] = ReferenceSpec.from_data(data["reference"], base.reference)
        return replace(base, **data)

    def override(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (validated like :meth:`from_data`)."""
        return Scenario.from_data(changes, base=self)

    def to_data(self) -> dict[str, Any]:
        """JSON/YAML-serialisable form; ``Scenario.from_data(s.to_data()) == s``."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_data() if isinstance(v, Param | ReferenceSpec | ReferenceMix) else v
        return out

    def sample(self, rng: np.random.Generator, dt: float) -> Episode:
        """Draw one episode.

        Draw order (fixed, part of the benchmark's definition): a, b, c, rho, vibration_amp,
        vibration_freq, vibration_phase, friction, theta0, then the reference.
        """
        v = {name: getattr(self, name).sample(rng)[None, :] for name in _PARAM_FIELDS}
        theta0 = v.pop("theta0")[0]
        plant = PlantParams(**v, friction_width=np.full((1, 3), self.friction_width))
        return Episode(plant=plant, theta0=theta0, reference=self.reference.sample(rng, self.duration, dt))

    def sample_sensing(self, noise_seed: int) -> Sensing:
        """Draw the episode's sensing and actuation from their own stream, seeded by the
        episode's noise seed; draw order noise_angle, noise_rate, quantization, delay, lag.
        """
        if not any(np.any(getattr(self, n).high) for n in _SENSING_FIELDS):  # all fixed at 0: ideal
            return Sensing.ideal()
        rng = np.random.default_rng([_SENSING_STREAM, noise_seed])
        v = {name: getattr(self, name).sample(rng) for name in _SENSING_FIELDS}
        v["delay"] = np.floor(v["delay"]).astype(np.int64)
        return Sensing(**v)


_SENSING_STREAM = 1  #: first word of the sensing stream's seed (the noise itself uses the bare seed)


def draw_episode(scenario: Scenario, rng: np.random.Generator, dt: float) -> tuple[Episode, int]:
    """One episode of ``scenario`` from the env's generator ``rng``: the episode (with its
    sensing) and the seed of its measurement noise, in the fixed draw order (plant, start,
    reference, then the noise seed). Both envs draw through here.
    """
    check_periods(scenario.duration, dt)  # before the reference is drawn: it allocates per period
    episode = scenario.sample(rng, dt)
    noise_seed = int(rng.integers(2**63))
    return replace(episode, sensing=scenario.sample_sensing(noise_seed)), noise_seed


def _randomized() -> Scenario:
    return Scenario(
        name="randomized",
        b={"low": 1.2 * B_PERTURBED, "high": 0.8 * B_NOMINAL},
        rho={"low": -0.15, "high": 0.15},
        vibration_amp={"low": 0.0, "high": 0.1 * A},
        vibration_freq={"low": 0.5, "high": 5.0},
        vibration_phase={"low": 0.0, "high": 2.0 * np.pi},
        friction={"low": 0.0, "high": 0.05 * A},
        theta0={"low": -5.0, "high": 5.0},
        reference=ReferenceSpec(kind="steps", target={"low": -30.0, "high": 30.0}, hold={"low": 1.0, "high": 3.0}),
    )


def _paper(name: str, b: np.ndarray, rho: float) -> Scenario:
    return Scenario(
        name=name,
        b=b,
        rho=rho,
        reference=ReferenceSpec(kind="steps", target=10.0, hold=10.0),
    )


PRESETS: dict[str, Scenario] = {
    "paper-nominal": _paper("paper-nominal", B_NOMINAL, 0.0),
    "paper-perturbed": _paper("paper-perturbed", B_PERTURBED, 0.15),
    "randomized": _randomized(),
    "ood": _randomized().override(
        name="ood",
        b={
            "any_of": [
                {"low": 1.6 * B_PERTURBED, "high": 1.2 * B_PERTURBED},
                {"low": 0.8 * B_NOMINAL, "high": 0.5 * B_NOMINAL},
            ]
        },
        vibration_freq={"low": 5.0, "high": 15.0},
        vibration_amp={"low": 0.0, "high": 0.2 * A},
        reference={"target": {"low": -45.0, "high": 45.0}},
    ),
}


_MIN_JERK = {
    "kind": "min-jerk",
    "target": {"low": -20.0, "high": 20.0},
    "hold": {"low": 2.5, "high": 4.0},
    "move_time": 2.0,
}
_SINES = {
    "kind": "sines",
    "components": 2,
    "offset": 0.0,
    "amplitude": {"low": 2.5, "high": 7.5},
    "frequency": {"low": 0.1, "high": 0.4},
    "phase": 0.0,
}
_STEPS = {"kind": "steps", "target": {"low": -20.0, "high": 20.0}, "hold": {"low": 1.0, "high": 3.0}}
PRESETS["tracking"] = PRESETS["randomized"].override(
    name="tracking", theta0=0.0, reference={"any_of": [_MIN_JERK, _SINES]}
)
PRESETS["realistic"] = PRESETS["tracking"].override(
    name="realistic",
    reference={"any_of": [_MIN_JERK, _SINES, _STEPS]},
    a={"low": 0.8 * A, "high": 1.2 * A},
    noise_angle={"low": 0.0, "high": 0.02},
    quantization=0.01,
    noise_rate={"low": 0.0, "high": 2.0},
    delay={"low": 0.0, "high": 3.0},
    lag={"low": 0.5, "high": 3.0},
)


def get_scenario(name: str) -> Scenario:
    """A preset by name; an unknown name raises ``ValueError`` listing the presets."""
    if isinstance(name, str) and name in PRESETS:
        return PRESETS[name]
    raise ValueError(f"unknown scenario {name!r}; valid scenarios are {sorted(PRESETS)} (or a YAML/JSON path)")


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario from a ``.yaml``/``.yml``/``.json`` file (fields as keys, optional ``base``)."""
    p = Path(path)
    data = read_data_file(p, "scenario")
    if not isinstance(data, Mapping):
        raise ValueError(f"scenario file {str(p)!r}: expected a mapping of scenario fields, got {type(data).__name__}")
    if "name" not in data:
        data = {**data, "name": p.stem}
    return Scenario.from_data(data)


def resolve_scenario(spec: str | Path | Scenario | Mapping[str, Any]) -> Scenario:
    """A scenario from a preset name, a file path, a mapping of fields or a :class:`Scenario`."""
    if isinstance(spec, Scenario):
        return spec
    if isinstance(spec, Mapping):
        return Scenario.from_data(spec)
    if isinstance(spec, str) and spec in PRESETS:
        return PRESETS[spec]
    if isinstance(spec, str | Path) and Path(spec).suffix.lower() in (".yaml", ".yml", ".json"):
        return load_scenario(spec)
    return get_scenario(spec)  # raises with the list of valid names
