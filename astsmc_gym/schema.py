"""The one validation layer for what users give as data, and the limits on what it may size.

Scenario and reference mappings (files, ``reset(options=...)``, ``Scenario.from_data``),
suite files and (in :mod:`astsmc_train.config`) training configs are checked here by pydantic
v2 models in **strict mode**: a string is not a number or a bool, a bool is not a number, an
unknown key is an error that lists the valid ones, and numbers must be finite. What the
models accept is exactly the written forms the docs give (``docs/environment.md``); the
physics' own ranges (b < 0, a > 0, ...) stay with the classes that hold them.

:func:`check` turns a rejection into one ``ValueError`` line, ``WHERE: FIELD.PATH: what was
expected, got VALUE`` (the first problem, and how many more there are).

Limits (every input that sizes an allocation is checked against one of these before anything
is allocated; the error names the value and the limit):

======================== ============== ===============================================
limit                    value          what it bounds
======================== ============== ===============================================
``MAX_FILE_BYTES``       1 MiB          a scenario, suite, config or search-space file
``MAX_DURATION``         1000 s         a scenario's ``duration``
``MAX_PERIODS``          1 000 000      an episode's control periods, duration / dt
``MAX_EPISODES``         10 000         the seeds of one suite
``MAX_ROLLOUT_PERIODS``  20 000 000     episodes x periods of one batched rollout (about
                                        1 GB of recorded error and command)
``MAX_NUM_ENVS``         10 000         episodes of one vector env
``MAX_RANGES``           16             ranges of one ``any_of`` mixture
``MAX_NOISE_RATE``       1e6 deg/s      the std of the rate's measurement noise
======================== ============== ===============================================
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, Literal, TypeVar

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    TypeAdapter,
    ValidationError,
    model_validator,
)

__all__ = [
    "MAX_DURATION",
    "MAX_EPISODES",
    "MAX_FILE_BYTES",
    "MAX_NOISE_RATE",
    "MAX_NUM_ENVS",
    "MAX_PERIODS",
    "MAX_RANGES",
    "MAX_ROLLOUT_PERIODS",
    "PARAM",
    "REFERENCE",
    "Name",
    "NonNegative",
    "Number",
    "ParamData",
    "Positive",
    "ReferenceData",
    "ReferenceMixData",
    "ScenarioData",
    "StrictModel",
    "SuiteData",
    "check",
    "check_periods",
    "plain",
]

MAX_FILE_BYTES = 1 << 20
MAX_DURATION = 1000.0
MAX_PERIODS = 1_000_000
MAX_EPISODES = 10_000
MAX_ROLLOUT_PERIODS = 20_000_000
MAX_NUM_ENVS = 10_000
MAX_RANGES = 16
MAX_NOISE_RATE = 1e6  #: largest std of the rate's measurement noise [deg/s]

#: union tags, left out of the field paths in error messages
_TAGS = {"number", "list", "range", "mixture", "spec", "mix", "text", "mapping", "span"}

Number = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


def _name(v: str) -> str:
    if not 1 <= len(v) <= 80 or not v.isprintable() or not v.strip():
        raise ValueError("expected a name of 1 to 80 printable characters")
    return v


#: a label: 1-80 printable characters, not all blank (names go into tables and file names)
Name = Annotated[str, AfterValidator(_name)]


def _three(v: list[float]) -> list[float]:
    if len(v) != 3:
        raise ValueError(f"expected a number or a list of 3 numbers (one per joint), not {len(v)}")
    return v


Triple = Annotated[list[Number], AfterValidator(_three)]


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


class StrictModel(BaseModel):
    """Strict types, no unknown keys (the error lists the valid ones), immutable."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if isinstance(data, Mapping):
            valid = list(cls.model_fields)
            unknown = sorted(str(k) for k in data if k not in valid)
            if unknown:
                raise ValueError(f"unknown key(s) {unknown}; valid keys are {valid}")
        return data


def _value_tag(v: Any) -> str | None:
    return "number" if _is_number(v) else "list" if isinstance(v, list) else None


_PARAM_FORMS = "a number, a list of 3 numbers, {low: L, high: H} or {any_of: [ranges]}"
Value = Annotated[
    Annotated[Number, Tag("number")] | Annotated[Triple, Tag("list")],
    Discriminator(
        _value_tag, custom_error_type="value_form", custom_error_message="expected a number or a list of 3 numbers"
    ),
]


class Range(StrictModel):
    """``{low: L, high: H}``: uniform per joint (L <= H checked by the parameter)."""

    low: Value
    high: Value


def _range_tag(v: Any) -> str | None:
    return "range" if isinstance(v, dict) else _value_tag(v)


RangeOrValue = Annotated[
    Annotated[Range, Tag("range")] | Annotated[Number, Tag("number")] | Annotated[Triple, Tag("list")],
    Discriminator(
        _range_tag,
        custom_error_type="range_form",
        custom_error_message="expected a number, a list of 3 numbers or {low: L, high: H}",
    ),
]


class Mixture(StrictModel):
    """``{any_of: [range, ...]}``: each joint picks one range with equal odds."""

    any_of: Annotated[list[RangeOrValue], Field(min_length=1, max_length=MAX_RANGES)]


def _param_tag(v: Any) -> str | None:
    if isinstance(v, dict):
        return "mixture" if "any_of" in v else "range"
    return _value_tag(v)


#: a per-joint parameter (:class:`~astsmc_gym.params_dist.Param`) as written
ParamData = Annotated[
    Annotated[Number, Tag("number")]
    | Annotated[Triple, Tag("list")]
    | Annotated[Range, Tag("range")]
    | Annotated[Mixture, Tag("mixture")],
    Discriminator(_param_tag, custom_error_type="param_form", custom_error_message=f"expected {_PARAM_FORMS}"),
]


class ReferenceData(StrictModel):
    """A reference spec as written (:class:`~astsmc_gym.references.ReferenceSpec`); fields
    left out keep the base's values.
    """

    kind: Literal["steps", "min-jerk", "sine", "sines"] | None = None
    target: ParamData | None = None
    hold: ParamData | None = None
    move_time: Positive | None = None
    offset: ParamData | None = None
    amplitude: ParamData | None = None
    frequency: ParamData | None = None
    phase: ParamData | None = None
    components: Annotated[int, Field(ge=1, le=8)] | None = None


class ReferenceMixData(StrictModel):
    """``{any_of: [reference, ...]}``: each episode draws one reference spec with equal odds."""

    any_of: Annotated[list[ReferenceData], Field(min_length=1, max_length=MAX_RANGES)]


def _reference_tag(v: Any) -> str | None:
    if not isinstance(v, dict):
        return None
    return "mix" if "any_of" in v else "spec"


ReferenceLike = Annotated[
    Annotated[ReferenceData, Tag("spec")] | Annotated[ReferenceMixData, Tag("mix")],
    Discriminator(
        _reference_tag,
        custom_error_type="reference_form",
        custom_error_message="expected a mapping of reference fields or {any_of: [reference, ...]}",
    ),
]


class ScenarioData(StrictModel):
    """A scenario as written (:class:`~astsmc_gym.scenarios.Scenario`), optionally over a
    preset named by ``base``; fields left out keep the base's values.
    """

    base: Name | None = None
    name: Name | None = None
    a: ParamData | None = None
    b: ParamData | None = None
    c: ParamData | None = None
    rho: ParamData | None = None
    vibration_amp: ParamData | None = None
    vibration_freq: ParamData | None = None
    vibration_phase: ParamData | None = None
    friction: ParamData | None = None
    friction_width: Positive | None = None
    theta0: ParamData | None = None
    reference: ReferenceLike | None = None
    duration: Annotated[float, Field(gt=0, le=MAX_DURATION, allow_inf_nan=False)] | None = None
    noise_angle: ParamData | None = None
    noise_rate: ParamData | None = None
    quantization: ParamData | None = None
    delay: ParamData | None = None
    lag: ParamData | None = None


class SeedRange(StrictModel):
    """``{start: S, count: N}``: the seeds S, S + 1, ..., S + N - 1."""

    start: Annotated[int, Field(ge=0, le=2**62)]
    count: Annotated[int, Field(ge=1, le=MAX_EPISODES)]


SeedList = Annotated[list[Annotated[int, Field(ge=0, le=2**62)]], Field(min_length=1, max_length=MAX_EPISODES)]


class Budget(StrictModel):
    """``{max: V/s, reason: text}``: the suite's TV(u) budget and why it is what it is."""

    max: Positive
    reason: Annotated[str, Field(min_length=1, max_length=500, pattern=r"\S")]


def _seeds_tag(v: Any) -> str | None:
    return "span" if isinstance(v, dict) else "list" if isinstance(v, list) else None


def _text_tag(v: Any) -> str | None:
    return "text" if isinstance(v, str) else "mapping" if isinstance(v, dict) else None


class SuiteData(StrictModel):
    """A suite file (:mod:`astsmc_gym.suites`)."""

    name: Name
    scenario: Annotated[
        Annotated[str, Tag("text")] | Annotated[dict[str, Any], Tag("mapping")],
        Discriminator(
            _text_tag,
            custom_error_type="scenario_form",
            custom_error_message="expected a preset name, a scenario file or a mapping of scenario fields",
        ),
    ]
    overrides: dict[str, Any] | None = None
    seeds: Annotated[
        Annotated[SeedRange, Tag("span")] | Annotated[SeedList, Tag("list")],
        Discriminator(
            _seeds_tag,
            custom_error_type="seeds_form",
            custom_error_message="expected {start: S, count: N} or a list of seeds",
        ),
    ]
    episodes: Annotated[int, Field(ge=1, le=MAX_EPISODES)] | None = None
    dt: Annotated[float, Field(gt=0, le=1.0, allow_inf_nan=False)] | None = None
    u_max: Positive | None = None
    obs_noise: (
        Annotated[
            Annotated[NonNegative, Tag("number")]
            | Annotated[list[NonNegative], Field(min_length=2, max_length=2), Tag("list")],
            Discriminator(
                _value_tag,
                custom_error_type="noise_form",
                custom_error_message="expected a std, or [angle std in deg, rate std in deg/s]",
            ),
        ]
        | None
    ) = None
    tv_budget: Budget | None = None


M = TypeVar("M")

#: the written forms of a per-joint parameter, as a validator
PARAM = TypeAdapter(ParamData)


class REFERENCE(StrictModel):
    """``{reference: ...}``: a reference as written, checked with its field name in the path."""

    reference: ReferenceLike


def plain(value: Any) -> Any:
    """``value`` with numpy arrays and scalars as Python lists and numbers, tuples as lists
    and mappings as dicts (the Python API passes them; files never hold them). Only the
    container and number types change: a string stays a string.
    """
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value


def check(schema: type[M] | TypeAdapter[M], data: Any, where: str, *, field_first: bool = False) -> M:
    """``data`` validated by ``schema`` (a model class, or a ``TypeAdapter`` such as
    :data:`PARAM`), after :func:`plain`.

    Raises:
        ValueError: one line, ``WHERE: FIELD.PATH: what was expected, got VALUE``; with
            ``field_first``, a problem of a field starts at the field (``FIELD.PATH: ...``, as
            the classes' own checks word it) and ``WHERE`` heads only the others.
    """
    try:
        if isinstance(schema, TypeAdapter):
            return schema.validate_python(plain(data))
        return schema.model_validate(plain(data))  # type: ignore[attr-defined]
    except ValidationError as e:
        raise ValueError(one_line(e, where, field_first=field_first)) from None


def one_line(error: ValidationError, where: str, *, field_first: bool = False) -> str:
    """The first problem of a pydantic ``ValidationError`` as one line (and how many more)."""
    errors = error.errors(include_url=False)
    first = errors[0]
    path = ".".join(str(p) if not isinstance(p, int) else f"[{p}]" for p in first["loc"] if p not in _TAGS)
    path = path.replace(".[", "[")
    msg = str(first["msg"]).removeprefix("Value error, ")
    msg = msg[0].lower() + msg[1:] if msg else msg
    text = repr(first.get("input"))
    if len(text) > 80:
        text = text[:77] + "..."
    if first["type"] == "missing":  # the key is the message, not a field path
        msg, path = f"missing key {path.rsplit('.', 1)[-1]!r}", path.rpartition(".")[0]
    head = (f"{path}: " if field_first else f"{where}: {path}: ") if path else f"{where}: "
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    got = "" if msg.startswith(("unknown key", "missing key")) else f", got {text}"
    return f"{head}{msg}{got}{more}".replace("\n", " ")


def check_periods(duration: float, dt: float, num_envs: int = 1) -> int:
    """The control periods of an episode of ``duration`` [s] at period ``dt`` [s], checked
    against :data:`MAX_PERIODS` (and ``num_envs`` x periods against :data:`MAX_ROLLOUT_PERIODS`
    when ``num_envs`` > 1).

    Raises:
        ValueError: naming the duration, the period and the limit.
    """
    periods = round(duration / dt)
    if periods > MAX_PERIODS:
        raise ValueError(
            f"duration: {duration} s at dt = {dt} s is {periods} control periods; "
            f"the limit is {MAX_PERIODS} periods per episode"
        )
    if num_envs * periods > MAX_ROLLOUT_PERIODS:
        raise ValueError(
            f"episodes: {num_envs} episodes of {periods} periods is {num_envs * periods} periods in one batch; "
            f"the limit is {MAX_ROLLOUT_PERIODS} (use fewer episodes or a shorter duration)"
        )
    return periods
