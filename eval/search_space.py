r"""Search spaces of ``astsmc-tune``: YAML data files, one per method, checked strictly.

A file names its method and gives every tuned parameter a range or a set of choices::

    method: pid-bandwidth
    params:
      w: {low: [2, 2, 10], high: [200, 200, 1000], log: true}   # per joint [rad/s]

    method: residual
    params:
      learning_rate: {low: 1.0e-4, high: 3.0e-3, log: true}    # one number
      decision_period: {choices: [1, 2, 5, 10]}                  # periods of dt

A range is ``{low, high, log: false, integer: false}``: ``low < high``, sampled uniformly (on a
log scale when ``log``, which needs ``low > 0``; integers when ``integer``). A parameter the
method tunes per joint takes a list of 3 numbers (joints 1, 2, 3) for ``low`` and ``high``,
sampled independently per joint; any other takes one number. ``choices`` lists 2 to 64
values. The file is read as data (:func:`astsmc_gym.datafiles.read_data_file`: at most 1 MiB,
no YAML tags or aliases) and validated by the pydantic models below, then against the
method's parameters (names, per-joint form, the values a parameter can take), so a bad file is
one line before Ray starts.

The sampler sees one Optuna distribution per sampled number: ``NAME_joint1..3`` for a
per-joint parameter, ``NAME`` for the others (:meth:`SearchSpace.distributions`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field

from astsmc_gym.datafiles import read_data_file
from astsmc_gym.params import N_JOINTS
from astsmc_gym.schema import Name, Number, StrictModel, check

__all__ = ["Choices", "Param", "Range", "SearchSpace", "SpaceData", "load_space", "space_from_data"]

MAX_PARAMS = 32  #: tuned parameters in one file
MAX_CHOICES = 64  #: values of one categorical parameter

Bound = Number | Annotated[list[Number], Field(min_length=1, max_length=N_JOINTS)]


class RangeData(StrictModel):
    """``{low, high, log, integer}``: a number or a list of 3 for ``low`` and ``high``."""

    low: Bound
    high: Bound
    log: bool = False
    integer: bool = False


class ChoicesData(StrictModel):
    """``{choices: [values]}``."""

    choices: Annotated[list[Number], Field(min_length=2, max_length=MAX_CHOICES)]


class SpaceData(StrictModel):
    """The written form of a search space."""

    method: Name
    params: Annotated[dict[Name, RangeData | ChoicesData], Field(min_length=1, max_length=MAX_PARAMS)]


@dataclass(frozen=True)
class Param:
    """A parameter a method tunes.

    Attributes:
        name: its name in the files, the trials table and best.json.
        unit: its unit (shown with every value).
        per_joint: one value per joint (3) rather than one number.
        minimum: the least value it can take ...
        strict: ... excluded (``value > minimum``) when True.
        integer: it takes whole numbers only.
        maximum: the largest value it can take (inclusive), if any.
    """

    name: str
    unit: str
    per_joint: bool = True
    minimum: float = 0.0
    strict: bool = True
    integer: bool = False
    maximum: float | None = None

    def admits(self, value: float) -> bool:
        """Whether ``value`` is one this parameter can take."""
        above = value > self.minimum if self.strict else value >= self.minimum
        below = self.maximum is None or value <= self.maximum
        return above and below and (not self.integer or float(value).is_integer())

    def expected(self) -> str:
        """What :meth:`admits` accepts, in words."""
        lo = f"{'>' if self.strict else '>='} {self.minimum:g}"
        hi = "" if self.maximum is None else f" and <= {self.maximum:g}"
        return f"{'whole numbers ' if self.integer else ''}{lo}{hi}"


@dataclass(frozen=True)
class Range:
    """Bounds of one parameter: per joint (tuples of 3) or one number each."""

    low: tuple[float, ...] | float
    high: tuple[float, ...] | float
    log: bool = False
    integer: bool = False


@dataclass(frozen=True)
class Choices:
    """The values a categorical parameter may take."""

    choices: tuple[float, ...]


@dataclass(frozen=True)
class SearchSpace:
    """A method's search space: a :class:`Range` or :class:`Choices` per parameter, in the
    method's order, and the parameters themselves.
    """

    method: str
    params: dict[str, Range | Choices]
    specs: tuple[Param, ...]

    def keys(self) -> list[str]:
        """The sampled numbers' names: ``NAME_joint1..3`` per joint, ``NAME`` otherwise."""
        return [k for p in self.specs for k in _keys(p)]

    def distributions(self) -> dict[str, Any]:
        """One ``optuna.distributions`` object per name of :meth:`keys`."""
        from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

        out: dict[str, Any] = {}
        for p in self.specs:
            r = self.params[p.name]
            for j, key in enumerate(_keys(p)):
                if isinstance(r, Choices):
                    out[key] = CategoricalDistribution([_native(v, p.integer) for v in r.choices])
                    continue
                lo, hi = (r.low[j], r.high[j]) if p.per_joint else (r.low, r.high)  # type: ignore[index]
                if r.integer:
                    out[key] = IntDistribution(int(lo), int(hi), log=r.log)
                else:
                    out[key] = FloatDistribution(float(lo), float(hi), log=r.log)
        return out

    def values(self, flat: Mapping[str, Any]) -> dict[str, Any]:
        """The parameters of a sampled point ``flat`` (name of :meth:`keys` -> number):
        name -> a list of 3 (per joint) or a number.
        """
        return {
            p.name: [flat[k] for k in _keys(p)] if p.per_joint else flat[p.name]  # one number
            for p in self.specs
        }

    def flat(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """The inverse of :meth:`values`, each number clipped into its range (or, for
        choices, left as it is): a hand-made design as a point of the space.
        """
        out: dict[str, Any] = {}
        for p in self.specs:
            r, v = self.params[p.name], values[p.name]
            for j, key in enumerate(_keys(p)):
                x = v[j] if p.per_joint else v
                if isinstance(r, Range):
                    lo, hi = (r.low[j], r.high[j]) if p.per_joint else (r.low, r.high)  # type: ignore[index]
                    x = min(max(x, lo), hi)
                out[key] = _native(x, p.integer or (isinstance(r, Range) and r.integer))
        return out

    def as_data(self) -> dict[str, Any]:
        """The written form (what the YAML file holds)."""
        params: dict[str, Any] = {}
        for name, r in self.params.items():
            if isinstance(r, Choices):
                params[name] = {"choices": list(r.choices)}
            else:
                low, high = (list(r.low), list(r.high)) if isinstance(r.low, tuple) else (r.low, r.high)
                params[name] = {"low": low, "high": high, "log": r.log, "integer": r.integer}
        return {"method": self.method, "params": params}


def _keys(p: Param) -> list[str]:
    return [f"{p.name}_joint{j + 1}" for j in range(N_JOINTS)] if p.per_joint else [p.name]


def _native(x: float, integer: bool) -> int | float:
    return int(x) if integer else float(x)


def load_space(path: str | Path, method: str, params: Sequence[Param]) -> SearchSpace:
    """Read and check a search-space file for ``method`` (tuning ``params``).

    Raises:
        ValueError: one line naming the file and the bad entry (:func:`space_from_data`), or
            saying that the file is missing, unreadable, too large or not YAML.
    """
    data = read_data_file(path, "search-space")
    return space_from_data(data, method, params, f"search-space file {str(path)!r}")


def space_from_data(data: Any, method: str, params: Sequence[Param], where: str = "search space") -> SearchSpace:
    """Check the written form of a search space against ``method``'s ``params`` and build it.

    Raises:
        ValueError: one line naming ``where`` and the bad entry: an unknown or missing key,
            another method, a per-joint parameter without 3 bounds (or another with more than
            one), low >= high, a bound <= 0 on a log scale, non-integer bounds of an integer
            range, or a value the parameter cannot take (a gain <= 0, ...).
    """
    d = check(SpaceData, data, where)
    if d.method != method:
        raise ValueError(f"{where}: method: the file is for {d.method!r}, the command tunes {method!r}")
    names = [p.name for p in params]
    unknown = [k for k in d.params if k not in names]
    if unknown:
        raise ValueError(f"{where}: params: unknown parameter(s) {unknown}; {method} tunes {names}")
    missing = [k for k in names if k not in d.params]
    if missing:
        raise ValueError(f"{where}: params: missing parameter(s) {missing}; {method} tunes {names}")
    ranges: dict[str, Range | Choices] = {}
    for p in params:
        at = f"{where}: params.{p.name}"
        spec = d.params[p.name]
        if isinstance(spec, ChoicesData):
            bad = [v for v in spec.choices if not p.admits(v)]
            if bad:
                raise ValueError(f"{at}.choices: {p.name} [{p.unit}] takes {p.expected()}, got {bad[0]!r}")
            if len(set(spec.choices)) != len(spec.choices):
                raise ValueError(f"{at}.choices: expected distinct values, got {spec.choices}")
            ranges[p.name] = Choices(tuple(spec.choices))
            continue
        low, high = _bound(spec.low, p, f"{at}.low"), _bound(spec.high, p, f"{at}.high")
        lows, highs = (low, high) if p.per_joint else ((low,), (high,))
        if not all(lo < hi for lo, hi in zip(lows, highs, strict=True)):  # type: ignore[arg-type]
            raise ValueError(f"{at}: expected low < high{' on every joint' if p.per_joint else ''}, got {low}, {high}")
        if spec.log and min(lows) <= 0:  # type: ignore[type-var]
            raise ValueError(f"{at}.low: a log scale needs bounds > 0, got {low}")
        if spec.integer and not all(float(v).is_integer() for v in (*lows, *highs)):  # type: ignore[arg-type]
            raise ValueError(f"{at}: an integer range needs whole-number bounds, got {low}, {high}")
        if p.integer and not spec.integer:
            raise ValueError(f"{at}: {p.name} takes whole numbers: expected integer: true (or choices)")
        for v in (*lows, *highs):  # type: ignore[arg-type]
            if not p.admits(v):
                raise ValueError(f"{at}: {p.name} [{p.unit}] takes {p.expected()}, got the bound {v!r}")
        ranges[p.name] = Range(low, high, spec.log, spec.integer)
    return SearchSpace(method, ranges, tuple(params))


def _bound(value: float | list[float], p: Param, at: str) -> tuple[float, ...] | float:
    if p.per_joint:
        if not isinstance(value, list) or len(value) != N_JOINTS:
            raise ValueError(f"{at}: {p.name} is tuned per joint: expected {N_JOINTS} numbers, got {value!r}")
        return tuple(float(v) for v in value)
    if isinstance(value, list):
        raise ValueError(f"{at}: {p.name} is one number for all joints: expected a number, got {value!r}")
    return float(value)
