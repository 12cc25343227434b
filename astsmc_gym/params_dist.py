"""Per-joint random parameters: fixed values, uniform ranges and mixtures of ranges.

A :class:`Param` is plain data. It is written in code, YAML or JSON as

* a number (the same fixed value on all three joints),
* a list of three numbers (a fixed value per joint),
* ``{"low": L, "high": H}`` (uniform on [L, H]; L and H each a number or three numbers),
* ``{"any_of": [{"low": ..., "high": ...}, ...]}`` (each joint picks one of the ranges with
  equal odds, then draws uniformly in it).

Sampling always consumes the same random numbers (two uniforms per joint and draw: one picks
the range, one the value), whether the value is fixed or not, so overriding one field of a
scenario leaves every other field's draw unchanged for the same seed (common random numbers).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from astsmc_gym.params import N_JOINTS
from astsmc_gym.schema import PARAM, check, plain

__all__ = ["Param", "ParamLike"]

ParamLike = Any  # number | sequence of 3 numbers | mapping | Param


def _vec(value: Any, what: str) -> np.ndarray:
    """A number or three numbers as a float array of shape (3,)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: expected a number or a list of {N_JOINTS} numbers, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(N_JOINTS, float(arr))
    if arr.shape != (N_JOINTS,):
        raise ValueError(f"{what}: expected a number or a list of {N_JOINTS} numbers, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: values must be finite, got {value!r}")
    return arr


@dataclass(frozen=True, eq=False)
class Param:
    """A per-joint parameter: a mixture of uniform ranges (a fixed value is a range of width 0).

    Attributes:
        lows: lower bounds, shape ``(k, 3)``, one row per range.
        highs: upper bounds, shape ``(k, 3)``.

    """

    lows: np.ndarray
    highs: np.ndarray

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Param)
            and np.array_equal(self.lows, other.lows)
            and np.array_equal(self.highs, other.highs)
        )

    def __hash__(self) -> int:
        return hash((self.lows.tobytes(), self.highs.tobytes()))

    @classmethod
    def fixed(cls, value: Any, what: str = "value") -> Param:
        """A fixed value (number or three numbers)."""
        v = _vec(value, what)
        return cls(v[None, :].copy(), v[None, :].copy())

    @classmethod
    def uniform(cls, low: Any, high: Any, what: str = "value") -> Param:
        """Uniform on [low, high] per joint."""
        lo, hi = _vec(low, f"{what}.low"), _vec(high, f"{what}.high")
        if np.any(lo > hi):
            raise ValueError(f"{what}: low {lo.tolist()} must not exceed high {hi.tolist()}")
        return cls(lo[None, :], hi[None, :])

    @classmethod
    def parse(cls, value: ParamLike, what: str = "value") -> Param:
        """Build from any accepted written form (see the module docstring), checked by
        :data:`astsmc_gym.schema.PARAM` (strict: a string or a bool is not a number).
        """
        if isinstance(value, Param):
            return value
        check(PARAM, value, what)
        value = plain(value)
        if isinstance(value, Mapping):
            keys = set(value)
            if keys == {"low", "high"}:
                return cls.uniform(value["low"], value["high"], what)
            if keys == {"any_of"}:
                parts = value["any_of"]
                if not isinstance(parts, Sequence) or isinstance(parts, str) or not parts:
                    raise ValueError(f"{what}.any_of: expected a non-empty list of ranges, got {parts!r}")
                ranges = [cls.parse(p, f"{what}.any_of[{i}]") for i, p in enumerate(parts)]
                return cls(np.concatenate([r.lows for r in ranges]), np.concatenate([r.highs for r in ranges]))
            raise ValueError(
                f"{what}: a range is written {{'low': L, 'high': H}} or {{'any_of': [ranges]}}; "
                f"got keys {sorted(map(str, keys))}"
            )
        return cls.fixed(value, what)

    @property
    def is_fixed(self) -> bool:
        """True when every joint takes one value."""
        return bool(np.all(self.lows == self.lows[0]) and np.all(self.highs == self.lows[0]))

    @property
    def low(self) -> np.ndarray:
        """Smallest value each joint can take, shape (3,)."""
        return self.lows.min(axis=0)

    @property
    def high(self) -> np.ndarray:
        """Largest value each joint can take, shape (3,)."""
        return self.highs.max(axis=0)

    def sample(self, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
        """Draw per joint: shape (3,), or (size, 3).

        Consumes exactly ``2 * 3 * (size or 1)`` uniforms from ``rng``, fixed or not.
        """
        shape = (N_JOINTS,) if size is None else (size, N_JOINTS)
        pick = rng.random(shape)
        u = rng.random(shape)
        k = len(self.lows)
        idx = np.minimum((pick * k).astype(np.intp), k - 1)
        cols = np.broadcast_to(np.arange(N_JOINTS), shape)
        lo, hi = self.lows[idx, cols], self.highs[idx, cols]
        return np.where(lo == hi, lo, lo + (hi - lo) * u)

    def check(
        self, what: str, *, min_value: float | None = None, max_value: float | None = None, strict: bool = False
    ) -> None:
        """Raise ``ValueError`` naming ``what`` when a value can leave the allowed interval."""
        if min_value is not None:
            bad = self.low <= min_value if strict else self.low < min_value
            if np.any(bad):
                op = ">" if strict else ">="
                raise ValueError(f"{what}: every value must be {op} {min_value}, got range {self.describe()}")
        if max_value is not None:
            bad = self.high >= max_value if strict else self.high > max_value
            if np.any(bad):
                op = "<" if strict else "<="
                raise ValueError(f"{what}: every value must be {op} {max_value}, got range {self.describe()}")

    def to_data(self) -> Any:
        """The written form (inverse of :meth:`parse`), JSON/YAML serialisable."""

        def one(lo: np.ndarray, hi: np.ndarray) -> Any:
            if np.array_equal(lo, hi):
                return _compact(lo)
            return {"low": _compact(lo), "high": _compact(hi)}

        if len(self.lows) == 1:
            return one(self.lows[0], self.highs[0])
        return {
            "any_of": [
                {"low": _compact(lo), "high": _compact(hi)} for lo, hi in zip(self.lows, self.highs, strict=True)
            ]
        }

    def describe(self) -> str:
        """Short human-readable form."""
        return repr(self.to_data())

    def __repr__(self) -> str:
        return f"Param({self.describe()})"


def _compact(v: np.ndarray) -> float | list[float]:
    """One number when all joints agree, else a list of three."""
    if np.all(v == v[0]):
        return float(v[0])
    return [float(x) for x in v]
