r"""The shared tracking metric, and the figures reported beside it. One implementation, used
by the reproduction, the leaderboard and training.

Traces are arrays over episodes E, control periods K and joints: ``error[e, k, i]`` is
e_i = theta_ref_i - theta_i [deg] from the **true** state (never the noisy observation) at the
start of period k = 0 .. K-1, and ``u[e, k, i]`` the voltage applied over period k [V].

* RMS per episode and joint: :math:`\mathrm{RMS}_i = \sqrt{\frac1K \sum_k e_i[k]^2}` [deg];
  the headline figure is the mean over joints, then over episodes.
* IAE: :math:`\sum_k |e_i[k]|\,\tau` [deg s].
* effort: RMS of u [V]; chattering: total variation of u per second,
  :math:`\frac{1}{K\tau}\sum_k |u_i[k+1] - u_i[k]|` [V/s].
* over episodes: the mean with its 95 % confidence interval (Student t), the worst-case CVaR10
  (mean of the worst 10 % of episodes, at least one), and the failure rate.
* for step references: overshoot [%] and 2 % settling time [s] of every step, averaged; and
  where the mean square comes from: :math:`\sum_k e_i[k]^2\,\tau` [deg^2 s] split by the time
  since the reference last jumped (the transient against the offset left after it).

A failed episode (the env terminated it) keeps its trace up to the failure, then the error
and the voltage are held at their last values to the full length K, so failing never looks
better than tracking badly; :func:`hold_after` does this.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "Paired",
    "ci95",
    "cvar",
    "effort_rms",
    "hold_after",
    "iae",
    "paired",
    "rms",
    "rms_score",
    "squared_error_since_jump",
    "step_response",
    "tv_rate",
]


def _check(trace: np.ndarray, name: str) -> np.ndarray:
    t = np.asarray(trace, dtype=np.float64)
    if t.ndim != 3 or t.shape[1] < 1:
        raise ValueError(f"{name}: expected a trace of shape (episodes, periods, joints), got {t.shape}")
    return t


def hold_after(trace: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Copy of ``trace`` (E, K, J) with entries from period ``length[e]`` on replaced by the
    value at ``length[e] - 1`` (the last one recorded). ``length[e] = K`` keeps episode e.
    """
    t = _check(trace, "trace").copy()
    length = np.asarray(length, dtype=np.int64)
    if length.shape != (t.shape[0],) or np.any(length < 1) or np.any(length > t.shape[1]):
        raise ValueError(f"length: expected {t.shape[0]} values in [1, {t.shape[1]}], got {length!r}")
    k = np.arange(t.shape[1])
    for e in np.flatnonzero(length < t.shape[1]):
        t[e, k >= length[e]] = t[e, length[e] - 1]
    return t


def rms(error: np.ndarray) -> np.ndarray:
    """RMS tracking error per episode and joint [deg], shape (E, J)."""
    e = _check(error, "error")
    return np.sqrt(np.mean(e * e, axis=1))


def rms_score(error: np.ndarray) -> np.ndarray:
    """The headline per episode: RMS [deg] averaged over joints, shape (E,)."""
    return rms(error).mean(axis=1)


def iae(error: np.ndarray, dt: float) -> np.ndarray:
    """Integral of the absolute error per episode and joint [deg s], shape (E, J)."""
    return np.abs(_check(error, "error")).sum(axis=1) * dt


def effort_rms(u: np.ndarray) -> np.ndarray:
    """RMS of the applied voltage per episode and joint [V], shape (E, J)."""
    v = _check(u, "u")
    return np.sqrt(np.mean(v * v, axis=1))


def tv_rate(u: np.ndarray, dt: float) -> np.ndarray:
    """Total variation of the voltage per second, per episode and joint [V/s], shape (E, J)."""
    v = _check(u, "u")
    return np.abs(np.diff(v, axis=1)).sum(axis=1) / (v.shape[1] * dt)


def ci95(values: np.ndarray) -> float:
    """Half-width of the 95 % confidence interval of the mean (Student t); NaN for one value."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size < 2:
        return float("nan")
    from scipy.stats import t

    return float(t.ppf(0.975, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size))


class Paired(NamedTuple):
    """A paired comparison of two policies over the same episodes: d = b - a per episode."""

    mean: float  #: mean of d (negative: b is better) [the values' unit]
    ci95: float  #: half-width of its 95 % interval (Student t on the paired differences)
    wins: int  #: episodes where b is strictly better (d < 0)
    n: int  #: episodes


def paired(a: np.ndarray, b: np.ndarray) -> Paired:
    """Paired difference of per-episode scores ``b - a``, each shape ``(E,)`` over the same
    episodes (same seeds), with its 95 % interval and the count of episodes ``b`` wins.

    Raises:
        ValueError: when the shapes differ or there are no episodes.
    """
    x, y = np.asarray(a, dtype=np.float64).ravel(), np.asarray(b, dtype=np.float64).ravel()
    if x.shape != y.shape or x.size == 0:
        raise ValueError(f"paired: expected two equal, non-empty sets of episodes, got {x.size} and {y.size}")
    d = y - x
    return Paired(float(d.mean()), ci95(d), int((d < 0).sum()), int(d.size))


def cvar(values: np.ndarray, fraction: float = 0.1) -> float:
    """Mean of the worst (largest) ``fraction`` of ``values``, at least one value."""
    v = np.sort(np.asarray(values, dtype=np.float64).ravel())[::-1]
    if v.size == 0:
        raise ValueError("cvar: no values")
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction: expected a number in (0, 1], got {fraction}")
    return float(v[: max(1, int(np.ceil(fraction * v.size)))].mean())


def step_response(
    theta: np.ndarray, theta_ref: np.ndarray, dt: float, band: float = 0.02, min_step: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Overshoot [%] and settling time [s] per episode and joint, averaged over the steps.

    A step is a jump of the reference (at k = 0: the first reference) that leaves the arm at
    least ``min_step`` deg from its new target. Measured from where the arm is at the jump,
    its overshoot is the largest excursion past the target, in percent of the move, and its
    settling time the time after which the angle stays within ``band`` (2 %) of the move
    around the target, up to the next jump (a step that never settles counts its whole
    duration). NaN where a joint has no step.

    Args:
        theta: true angles [deg], ``(E, K, J)``.
        theta_ref: reference [deg], ``(E, K, J)`` (piecewise constant for step references).
        dt: control period [s].
        band: settling band as a fraction of the jump.
        min_step: smallest jump counted [deg].
    """
    th, ref = _check(theta, "theta"), _check(theta_ref, "theta_ref")
    if th.shape != ref.shape:
        raise ValueError(f"theta and theta_ref must have one shape, got {th.shape} and {ref.shape}")
    n_ep, n_k, n_j = th.shape
    overshoot = np.full((n_ep, n_j), np.nan)
    settle = np.full((n_ep, n_j), np.nan)
    for e in range(n_ep):
        for j in range(n_j):
            r, x = ref[e, :, j], th[e, :, j]
            jumps = np.flatnonzero(np.concatenate(([True], r[1:] != r[:-1])))
            starts = jumps[np.abs(r[jumps] - x[jumps]) >= min_step]
            if starts.size == 0:
                continue
            ends = np.append(jumps, n_k)[np.searchsorted(jumps, starts, side="right")]
            os_, ts_ = [], []
            for k0, k1 in zip(starts, ends, strict=True):
                jump = r[k0] - x[k0]
                past = (x[k0:k1] - r[k0]) * np.sign(jump)
                os_.append(max(0.0, float(past.max())) / abs(jump) * 100.0)
                outside = np.flatnonzero(np.abs(x[k0:k1] - r[k0]) > band * abs(jump))
                ts_.append(0.0 if outside.size == 0 else (outside[-1] + 1) * dt)
            overshoot[e, j], settle[e, j] = np.mean(os_), np.mean(ts_)
    return overshoot, settle


def squared_error_since_jump(error: np.ndarray, theta_ref: np.ndarray, dt: float, edges: np.ndarray) -> np.ndarray:
    r"""The integral of the squared error, :math:`\sum_k e_i[k]^2 \tau` [deg^2 s], per episode
    and joint, split by the time since the reference last jumped (k = 0 counts as a jump).

    Bin b holds the periods whose time since the jump t lies in [edges[b], edges[b + 1]) [s];
    the last bin is open-ended. Summed over the bins and divided by the duration K tau it is
    :func:`rms` squared.

    Returns:
        ``(E, J, len(edges))`` [deg^2 s].
    """
    err, ref = _check(error, "error"), _check(theta_ref, "theta_ref")
    if err.shape != ref.shape:
        raise ValueError(f"error and theta_ref must have one shape, got {err.shape} and {ref.shape}")
    e = np.asarray(edges, dtype=np.float64)
    if e.ndim != 1 or e.size < 1 or e[0] != 0 or np.any(np.diff(e) <= 0):
        raise ValueError(f"edges: expected increasing times [s] starting at 0, got {edges!r}")
    n_ep, n_k, n_j = err.shape
    k = np.arange(n_k)
    jumped = np.concatenate((np.ones((n_ep, 1, n_j), dtype=bool), ref[:, 1:] != ref[:, :-1]), axis=1)
    last = np.maximum.accumulate(np.where(jumped, k[None, :, None], 0), axis=1)
    bins = np.searchsorted(e, (k[None, :, None] - last) * dt, side="right") - 1  # (E, K, J)
    out = np.zeros((n_ep, n_j, e.size))
    sq = err**2 * dt
    for b in range(e.size):
        out[:, :, b] = np.where(bins == b, sq, 0.0).sum(axis=1)
    return out
