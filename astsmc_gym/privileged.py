"""Privileged features for an asymmetric critic: each episode's true parameters, scaled.

An asymmetric actor-critic (Pinto et al., 2018) gives the critic what the policy never sees:
here the episode's true plant, perturbation and sensing (``Episode.params()``, the
vector env's :attr:`~astsmc_gym.vector_env.ThreeDofArmVectorEnv.episode_params`) and the
time into the episode (with the vibration's amplitude, frequency and phase it fixes the
perturbation's vibration term). The critic's value estimates then need not average over the
plants a partial observation cannot tell apart. The evaluated policy never reads them: a
training run's exported actor takes the observation alone (``astsmc_train.asymmetric``).

Per joint i, :data:`PRIVILEGED_FEATURES` entries (float32, clipped to [-10, 10]):

=====  ==============================================  =================================
Num    entry (joint i)                                 scaled as
=====  ==============================================  =================================
0      input gain a_i                                  ln(a_i / A_i) / 0.2
1      velocity coefficient b_i [1/s]                  ln(b_i / B_i) / 0.5 (B nominal)
2      viscous mismatch rho_i                          rho_i / 0.15
3      vibration amplitude A_v,i [deg/s^2]             A_v,i / A_i / 0.05 V
4      vibration frequency nu_i [Hz]                   nu_i / 5 Hz
5, 6   vibration phase phi_i [rad]                     sin phi_i, cos phi_i
7      Coulomb friction F_i [deg/s^2]                  F_i / A_i / 0.025 V
8      angle noise std [deg]                           / 0.02 deg
9      rate noise std [deg/s]                          / 2 deg/s
10     encoder step [deg]                              / 0.01 deg
11     input delay [control periods]                   / 2
12     actuator lag T [ms]                             / 3 ms
13     time into the episode t [s]                     t / 10 s
=====  ==============================================  =================================

A_i and B_i are the paper's a_i and nominal b_i (:mod:`astsmc_gym.params`); the amplitudes
are divided by A_i to be in volts, the scales are about the largest values of the
``realistic`` preset, so the entries are of order 1 there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from astsmc_gym.params import B_NOMINAL, N_JOINTS, A
from astsmc_gym.residual import FEATURE_CLIP

__all__ = ["PRIVILEGED_FEATURES", "PRIVILEGED_NAMES", "check_privileged_names", "privileged_features"]

#: each entry's name and the parameter it is computed from (None: the time), in order
_COLUMNS = (
    ("a", "a"),
    ("b", "b"),
    ("rho", "rho"),
    ("vibration_amp", "vibration_amp"),
    ("vibration_freq", "vibration_freq"),
    ("sin_vibration_phase", "vibration_phase"),
    ("cos_vibration_phase", "vibration_phase"),
    ("friction", "friction"),
    ("noise_angle", "noise_angle"),
    ("noise_rate", "noise_rate"),
    ("quantization", "quantization"),
    ("delay", "delay"),
    ("lag", "lag"),
    ("time", None),
)
#: the names of the entries, per joint, in order (module docstring)
PRIVILEGED_NAMES = tuple(name for name, _ in _COLUMNS)
PRIVILEGED_FEATURES = len(PRIVILEGED_NAMES)  #: 14 entries per joint
_KEYS = tuple(dict.fromkeys(key for _, key in _COLUMNS if key is not None))  #: the parameters read


def check_privileged_names(names: Sequence[str] | None, where: str = "privileged_entries") -> tuple[str, ...]:
    """``names`` as a tuple of distinct entries of :data:`PRIVILEGED_NAMES` in their table's
    order (None: all of them).

    Raises:
        ValueError: one line naming the first unknown or repeated name, or an empty list.
    """
    if names is None:
        return PRIVILEGED_NAMES
    chosen = [str(n) for n in names]
    unknown = [n for n in chosen if n not in PRIVILEGED_NAMES]
    if unknown or not chosen or len(set(chosen)) != len(chosen):
        what = f"unknown {unknown[0]!r}" if unknown else ("none given" if not chosen else "a name repeated")
        raise ValueError(f"{where}: {what}; expected distinct names from {list(PRIVILEGED_NAMES)}")
    return tuple(n for n in PRIVILEGED_NAMES if n in chosen)


def privileged_features(
    params: Mapping[str, np.ndarray], time: np.ndarray, names: Sequence[str] | None = None
) -> np.ndarray:
    """The privileged features of ``n`` episodes (module docstring's table), all of them or
    the entries ``names`` (:func:`check_privileged_names`) in the table's order.

    Args:
        params: the episodes' true parameters, each ``(n, 3)`` (the vector env's
            ``episode_params``: ``a`` [deg/s^2/V], ``b`` [1/s], ``rho``, ``vibration_amp``
            [deg/s^2], ``vibration_freq`` [Hz], ``vibration_phase`` [rad], ``friction``
            [deg/s^2], ``noise_angle`` [deg], ``noise_rate`` [deg/s], ``quantization`` [deg],
            ``delay`` [periods], ``lag`` [ms]).
        time: time into each episode [s], ``(n,)``.
        names: the entries to return (None: all 14).

    Returns:
        ``(n, 3, k)`` float32 (k = 14, or the names given): joint i's entries in ``[:, i]``.

    Raises:
        ValueError: a key is missing or an array is not ``(n, 3)``.
    """
    t = np.asarray(time, dtype=np.float64)
    n = t.shape[0] if t.ndim == 1 else -1
    missing = [k for k in _KEYS if k not in params]
    if missing or n < 0:
        raise ValueError(
            f"privileged features: expected params with keys {list(_KEYS)} and time (n,), "
            f"missing {missing}, time of shape {t.shape}"
        )
    p = {k: np.asarray(params[k], dtype=np.float64) for k in _KEYS}
    bad = [k for k, v in p.items() if v.shape != (n, N_JOINTS)]
    if bad:
        raise ValueError(f"privileged features: {bad[0]}: expected shape ({n}, {N_JOINTS}), got {p[bad[0]].shape}")
    phase = p["vibration_phase"]
    columns = [
        np.log(p["a"] / A) / 0.2,
        np.log(p["b"] / B_NOMINAL) / 0.5,
        p["rho"] / 0.15,
        p["vibration_amp"] / A / 0.05,
        p["vibration_freq"] / 5.0,
        np.sin(phase),
        np.cos(phase),
        p["friction"] / A / 0.025,
        p["noise_angle"] / 0.02,
        p["noise_rate"] / 2.0,
        p["quantization"] / 0.01,
        p["delay"] / 2.0,
        p["lag"] / 3.0,
        np.broadcast_to((t / 10.0)[:, None], (n, N_JOINTS)),
    ]
    keep = [PRIVILEGED_NAMES.index(n) for n in check_privileged_names(names)]
    out = np.stack([columns[i] for i in keep], axis=-1)
    return np.clip(np.nan_to_num(out, nan=0.0), -FEATURE_CLIP, FEATURE_CLIP).astype(np.float32)
