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

A failed episode (the env terminated it) keeps its trace up to the failure, then the error
and the voltage are held at their last values to the full length K, so failing never looks
better than tracking badly; :func:`hold_after` does this.
"""

from __future__ import annotations

import numpy as np

__all__ = ["effort_rms", "hold_after", "iae", "rms", "rms_score", "tv_rate"]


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
