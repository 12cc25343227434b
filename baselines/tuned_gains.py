r"""Tuned gains as data: the controllers ``astsmc-tune`` tunes, built from its ``best.json``.

A gains file is a JSON object written by ``astsmc-tune METHOD ... --write-gains FILE`` (its
``best.json``): ``method`` names the controller and the tuned gains follow, one list of three
numbers (joints 1, 2, 3) per gain; every other key (objective, budget, command, ...) is a record
of how the gains were found. :func:`tuned_policy` builds the controller:

=================  ==========================================================================
``method``         controller
=================  ==========================================================================
``pid``            ``PID(kp [V/deg], ki [V/(deg s)], kd [V s/deg], feedforward=True)``
``pid-bandwidth``  ``PID.from_bandwidth(w [rad/s], feedforward=True)``: gains placed on the
                   nominal model (:func:`~astsmc_baselines.classical.pid_gains`)
``dob``            ``DOBServo(wc [rad/s], wo [rad/s])``: the disturbance-observer servo
``astsmc``         ``ASTSMC(n [1/s], mu, eta, kappa)``: the paper's controller with tuned gains
                   (mu [deg^0.5/s^1.5], eta [deg/s^3] in the units of ds/dt, kappa [1/deg^2])
=================  ==========================================================================

The shipped rows ``pid-tuned``, ``dob-tuned`` and ``astsmc-tuned`` read this package's
``tuned/ROW-SUITE.json`` (tuned on the validation twin of test suite SUITE) or, for a suite
without a twin, ``tuned/ROW.json`` (tuned on the four twins at once): :func:`shipped_gains`.
A file is read as plain JSON (at most 1 MiB); nothing in it is executed.
"""

from __future__ import annotations

import importlib.resources
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from astsmc_baselines.classical import PID
from astsmc_baselines.dob import DOBServo
from astsmc_baselines.smc import ASTSMC
from astsmc_gym.datafiles import read_data_file
from astsmc_gym.params import DT, U_MAX
from astsmc_gym.policy import BatchedPolicy

__all__ = ["GAINS", "TUNED_ROWS", "read_gains", "shipped_gains", "shipped_gains_file", "tuned_policy"]

#: the tuned gains of each method, in the order of the controller's arguments
GAINS: dict[str, tuple[str, ...]] = {
    "pid": ("kp", "ki", "kd"),
    "pid-bandwidth": ("w",),
    "dob": ("wc", "wo"),
    "astsmc": ("n", "mu", "eta", "kappa"),
}
#: the leaderboard rows of shipped tuned gains, and the methods their files may hold
TUNED_ROWS: dict[str, tuple[str, ...]] = {
    "pid-tuned": ("pid", "pid-bandwidth"),
    "dob-tuned": ("dob",),
    "astsmc-tuned": ("astsmc",),
}

_BUILD: dict[str, Callable[[Mapping[str, Any], float, float], BatchedPolicy]] = {
    "pid": lambda g, dt, u_max: PID(g["kp"], g["ki"], g["kd"], feedforward=True, dt=dt, u_max=u_max),
    "pid-bandwidth": lambda g, dt, u_max: PID.from_bandwidth(g["w"], feedforward=True, dt=dt, u_max=u_max),
    "dob": lambda g, dt, u_max: DOBServo(g["wc"], g["wo"], dt=dt, u_max=u_max),
    "astsmc": lambda g, dt, u_max: ASTSMC(n=g["n"], mu=g["mu"], eta=g["eta"], kappa=g["kappa"], dt=dt),
}


def tuned_policy(data: Any, dt: float = DT, u_max: float = U_MAX, where: str = "tuned gains") -> BatchedPolicy:
    """The controller of a gains file's content ``data`` (module docstring), at control period
    ``dt`` [s] and saturation ``u_max`` [V] (the ASTSMC has none of its own: the actuator's).

    Raises:
        ValueError: one line naming ``where``: not a JSON object, an unknown ``method``, a
            missing gain, or a gain that is not 1 or 3 finite numbers the controller takes.
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a JSON object with a 'method' key, got {type(data).__name__}")
    method = data.get("method")
    if method not in GAINS:
        raise ValueError(f"{where}: method: expected one of {list(GAINS)}, got {method!r}")
    missing = [g for g in GAINS[method] if g not in data]
    if missing:
        raise ValueError(f"{where}: missing gain(s) {missing} of method {method!r}")
    gains = {g: data[g] for g in GAINS[method]}
    if any(isinstance(v, bool | str | Mapping) for v in gains.values()):
        raise ValueError(f"{where}: expected numbers for the gains {list(gains)}, got {gains}")
    try:
        return _BUILD[method](gains, dt, u_max)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


def read_gains(path: str | Path) -> dict[str, Any]:
    """The content of a gains file (plain JSON, at most 1 MiB), checked by building its
    controller once.

    Raises:
        ValueError: one line naming the file (see :func:`tuned_policy`).
    """
    where = f"gains file {str(path)!r}"
    data = read_data_file(path, "gains")
    tuned_policy(data, where=where)
    return data


def shipped_gains_file(row: str, suite: str | None = None) -> Path:
    """The shipped gains file of ``row`` for test suite ``suite`` (module docstring)."""
    if row not in TUNED_ROWS:
        raise ValueError(f"tuned row: expected one of {list(TUNED_ROWS)}, got {row!r}")
    folder = Path(str(importlib.resources.files("astsmc_baselines").joinpath("tuned")))
    own = folder / f"{row}-{suite}.json"
    return own if suite and own.is_file() else folder / f"{row}.json"


def shipped_gains(row: str, suite: str | None = None) -> dict[str, Any]:
    """The content of :func:`shipped_gains_file`, its method checked against the row's.

    Raises:
        ValueError: naming the file, when it is missing, not JSON, of another method or its
            gains are not ones the controller takes.
    """
    path = shipped_gains_file(row, suite)
    data = read_gains(path)
    if data["method"] not in TUNED_ROWS[row]:
        raise ValueError(f"gains file {str(path)!r}: method {data['method']!r} is not one of {row}'s {TUNED_ROWS[row]}")
    return data
