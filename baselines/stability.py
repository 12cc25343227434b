r"""Super-twisting stability analysis of the paper (Remarks 2 and 3, eqs. 12-20), as code.

Per joint, with the STSMC gains ``k`` (the :math:`|s|^{1/2}` gain) and ``h`` (the integral gain), the closed
loop on the sliding variable is the super-twisting algorithm (docs/paper-notes.md, "Super-twisting SMC")::

    ds/dt = -k |s|^(1/2) sign(s) + v + rho        v(0) = z0
    dv/dt = -h sign(s)

and the paper uses Moreno and Osorio's quadratic strict Lyapunov function

    V = 2 h |s| + v^2 / 2 + (k |s|^(1/2) sign(s) - v)^2 / 2 = zeta^T P zeta,       (eq. 10 and 20)
    zeta = (|s|^(1/2) sign(s), v),                                                 (eq. 13)
    P = 1/2 [[4 h + k^2, -k], [-k, 2]].                                            (eq. 20)

Its derivative is (eqs. 12-17)

    dV/dt = -(1 / |s|^(1/2)) zeta^T Q zeta + (rho / |s|^(1/2)) q^T zeta,
    Q = (k/2) [[2 h + k^2, -k], [-k, 1]],   q = (2 h + k^2 / 2, -k / 2),
    dV/dt <= -(k / (2 |s|^(1/2))) zeta^T Q~ zeta,                                  (eq. 16)
    Q~ = [[2 h + k^2 - (4 h / k + k) delta, -k + delta / 2], [-k + delta / 2, 1]].  (eq. 17)

The gains are "stable" (Remark 2) when ``Q~`` is positive definite; docs/paper-notes.md says the printed
condition (18) on ``h`` is garbled, so :func:`is_stable` checks the eigenvalues of ``Q~`` and
:func:`min_h_for_stability` gives the exact threshold on ``h``. :func:`convergence_time_bound` is the
(valid) Moreno-Osorio finite-time bound;
:func:`convergence_time_paper` is the expression printed in eq. (19)-(20), kept for comparison only.

What ``delta`` means, and units
-------------------------------
``q`` is the gradient of ``V`` along the *first* channel, times :math:`|s|^{1/2}`: the ``rho q^T zeta`` term is what
a perturbation ``rho`` entering ``ds/dt`` produces (eq. 10 has ``+ f`` there). With ``zeta^T Delta zeta =
|s|^(1/2) sign(s) q^T zeta`` (``Delta`` of eq. 15 is exactly this quadratic form times ``k/2``), eq. (16)-(17) is
``(k/2) Q~ = Q - delta Delta``, the worst case of ``Q - eps Delta`` over ``|eps| <= delta`` with
``rho = eps |s|^(1/2) sign(s)``. So eqs. (14)-(17) are Moreno and Osorio's analysis for a perturbation that
vanishes at the surface, ``|rho| <= delta |s|^(1/2)``, not for Remark 1's ``|df/dt| <= delta``.

Units (degrees and seconds, as the rest of the package):

- ``s`` [deg/s]; ``|s|^(1/2) sign(s)`` [(deg/s)^(1/2)]; ``v`` (and ``z0``) has the units of ``ds/dt`` [deg/s^2].
- ``k`` [(deg/s)^(1/2) / s], since ``k |s|^(1/2)`` is in deg/s^2; ``h`` [deg/s^3], since ``dv/dt = -h sign(s)``.
- ``delta``: in eq. (17) ``delta`` is added to ``k`` (``-k + delta/2``) and ``(4 h / k + k) delta`` is added to
  ``k^2``, so it must carry the units of ``k``, (deg/s)^(1/2)/s: the bound ``|rho| <= delta |s|^(1/2)``. Read as
  Remark 1's bound on ``|df/dt|`` (``f`` in deg/s^2, ``delta`` in deg/s^3) eq. (17) is dimensionally inconsistent;
  the functions here take the number as given, in the package's deg/s units.
- ``V`` [deg^2/s^4]; the convergence times are in seconds. The entries of ``P`` and ``Q~`` and the two components
  of ``zeta`` have different units, so eigenvalues and ``||zeta||_2`` (hence the numerical value of the bounds)
  depend on the unit system: the bound is valid in every unit system but is a different number in rad and deg.

Every function accepts scalars or per-joint arrays of shape ``(3,)`` (any 0-d/1-d shapes that broadcast) and
returns scalars for scalar input.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from astsmc_baselines.smc import ASTSMC_GAINS, STSMC_GAINS

__all__ = [
    "ASTSMC_ETA",
    "ASTSMC_MU",
    "STSMC_H",
    "STSMC_K",
    "convergence_time_bound",
    "convergence_time_paper",
    "is_stable",
    "min_h_for_stability",
    "p_matrix",
    "q_tilde",
    "table1_report",
]

#: Table 1 gains, joints 1-3: STSMC ``k`` and ``h``; ASTSMC ``mu`` (plays ``k``) and ``eta`` (plays ``h``).
STSMC_K = STSMC_GAINS["k"]
STSMC_H = STSMC_GAINS["h"]
ASTSMC_MU = ASTSMC_GAINS["mu"]
ASTSMC_ETA = ASTSMC_GAINS["eta"]


# --------------------------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------------------------
def _real_array(value: Any, name: str, requirement: str) -> NDArray[np.float64]:
    """Convert ``value`` to a float array of ndim <= 1, or raise ValueError naming ``name``."""
    if isinstance(value, (str, bytes)) or value is None:
        raise ValueError(f"{name} must be {requirement}, got {value!r}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged sequences and the like
        raise ValueError(f"{name} must be {requirement}, got {value!r}") from exc
    if arr.dtype.kind not in "iuf":  # rejects bool, complex, object, strings
        raise ValueError(f"{name} must be {requirement} (a real number or array of shape (3,)), got {value!r}")
    if arr.ndim > 1:
        raise ValueError(f"{name} must be a scalar or a per-joint 1-D array such as shape (3,), got shape {arr.shape}")
    return arr.astype(np.float64)


def _positive(value: Any, name: str) -> NDArray[np.float64]:
    arr = _real_array(value, name, "positive and finite")
    if not (np.all(np.isfinite(arr)) and np.all(arr > 0.0)):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return arr


def _non_negative(value: Any, name: str) -> NDArray[np.float64]:
    arr = _real_array(value, name, "non-negative and finite")
    if not (np.all(np.isfinite(arr)) and np.all(arr >= 0.0)):
        raise ValueError(f"{name} must be non-negative and finite, got {value!r}")
    return arr


def _finite(value: Any, name: str) -> NDArray[np.float64]:
    arr = _real_array(value, name, "finite")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _broadcast(**arrays: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    try:
        return list(np.broadcast_arrays(*arrays.values()))
    except ValueError as exc:
        shapes = ", ".join(f"{n} {a.shape}" for n, a in arrays.items())
        raise ValueError(f"{', '.join(arrays)} must broadcast to a common shape, got {shapes}") from exc


def _gains(k: ArrayLike, h: ArrayLike, delta: ArrayLike) -> list[NDArray[np.float64]]:
    return _broadcast(k=_positive(k, "k"), h=_non_negative(h, "h"), delta=_non_negative(delta, "delta"))


def _out(x: NDArray[Any]) -> Any:
    """Python scalar for 0-d results, the array otherwise."""
    return x.item() if x.ndim == 0 else x


# --------------------------------------------------------------------------------------------------------------
# matrices
# --------------------------------------------------------------------------------------------------------------
def _q_tilde(k: NDArray[np.float64], h: NDArray[np.float64], delta: NDArray[np.float64]) -> NDArray[np.float64]:
    q = np.empty((*k.shape, 2, 2))
    q[..., 0, 0] = 2.0 * h + k**2 - (4.0 * h / k + k) * delta
    q[..., 0, 1] = q[..., 1, 0] = -k + 0.5 * delta
    q[..., 1, 1] = 1.0
    return q


def _p_matrix(k: NDArray[np.float64], h: NDArray[np.float64]) -> NDArray[np.float64]:
    p = np.empty((*k.shape, 2, 2))
    p[..., 0, 0] = 0.5 * (4.0 * h + k**2)
    p[..., 0, 1] = p[..., 1, 0] = -0.5 * k
    p[..., 1, 1] = 1.0
    return p


def q_tilde(k: ArrayLike, h: ArrayLike, delta: ArrayLike) -> NDArray[np.float64]:
    """Matrix ``Q~`` of eq. (17), exactly as printed.

    ``Q~ = [[2h + k^2 - (4h/k + k) delta, -k + delta/2], [-k + delta/2, 1]]``; eq. (16) is
    ``dV/dt <= -(k / (2 |s|^(1/2))) zeta^T Q~ zeta``.

    Parameters
    ----------
    k : float or array of shape (3,)
        Gain of ``|s|^(1/2) sign(s)`` [(deg/s)^(1/2)/s], > 0.
    h : float or array of shape (3,)
        Integral gain [deg/s^3], >= 0.
    delta : float or array of shape (3,)
        Perturbation bound of eq. (14) (see the module docstring for its meaning and units), >= 0.

    Returns
    -------
    numpy.ndarray
        Shape ``(2, 2)`` for scalar inputs, ``(n, 2, 2)`` for per-joint inputs of length ``n``.

    Raises
    ------
    ValueError
        If an argument is not a finite real number (array) of the right sign, or the shapes do not broadcast.

    """
    return _q_tilde(*_gains(k, h, delta))


def p_matrix(k: ArrayLike, h: ArrayLike) -> NDArray[np.float64]:
    """Matrix ``P`` of eq. (20): ``0.5 * [[4h + k^2, -k], [-k, 2]]``, with ``V = zeta^T P zeta``.

    ``P`` is positive definite for every ``k > 0``, ``h >= 0``: ``P_22 = 1 > 0`` and
    ``det P = (4h + k^2) / 2 - k^2 / 4 = 2h + k^2 / 4 > 0``.

    Parameters
    ----------
    k : float or array of shape (3,)
        Gain of ``|s|^(1/2) sign(s)`` [(deg/s)^(1/2)/s], > 0.
    h : float or array of shape (3,)
        Integral gain [deg/s^3], >= 0.

    Returns
    -------
    numpy.ndarray
        Shape ``(2, 2)`` or ``(n, 2, 2)``.

    """
    kk, hh = _broadcast(k=_positive(k, "k"), h=_non_negative(h, "h"))
    return _p_matrix(kk, hh)


# --------------------------------------------------------------------------------------------------------------
# Remark 2: gain condition
# --------------------------------------------------------------------------------------------------------------
def is_stable(k: ArrayLike, h: ArrayLike, delta: ArrayLike) -> bool | NDArray[np.bool_]:
    """Remark 2 as it must be read: ``Q~`` of eq. (17) positive definite.

    Checked with :func:`numpy.linalg.eigvalsh`: both eigenvalues strictly positive. (The printed condition (18),
    ``k > delta/2, h > k (-8 delta k + delta^2) / (8 (k - 2 delta))``, is garbled; see
    :func:`min_h_for_stability` for the exact one.)

    Parameters
    ----------
    k, h, delta : float or array of shape (3,)
        As in :func:`q_tilde`.

    Returns
    -------
    bool or numpy.ndarray of bool
        A Python bool for scalar inputs, one entry per joint otherwise.

    """
    lam = np.linalg.eigvalsh(_q_tilde(*_gains(k, h, delta)))
    return _out(np.all(lam > 0.0, axis=-1))


def min_h_for_stability(k: ArrayLike, delta: ArrayLike) -> float | NDArray[np.float64]:
    """Infimum of the integral gain ``h`` that makes ``Q~`` positive definite, for given ``k`` and ``delta``.

    Derivation. A symmetric ``[[A, B], [B, 1]]`` is positive definite iff its leading minors are positive:
    ``1 > 0`` (always) and ``det = A - B^2 > 0``, i.e. ``A > B^2``. In eq. (17) ``B = -k + delta/2`` does not
    depend on ``h`` and ``A`` is affine in ``h``::

        A = 2h + k^2 - (4h/k + k) delta = h (2 - 4 delta / k) + k^2 - k delta,
        A - B^2 = h (2 - 4 delta / k) + k^2 - k delta - (k^2 - k delta + delta^2 / 4)
                = h (2 - 4 delta / k) - delta^2 / 4.

    - If ``2 - 4 delta / k > 0``, i.e. ``k > 2 delta``: PD iff
      ``h > (B^2 - k^2 + k delta) / (2 - 4 delta / k) = (delta^2 / 4) / (2 - 4 delta / k)
      = k delta^2 / (8 (k - 2 delta))``; this infimum is returned (it is not itself stable).
    - If ``k <= 2 delta`` (and so ``delta > 0``): ``A - B^2 <= -delta^2 / 4 < 0`` for every ``h >= 0``; no ``h``
      works and ``inf`` is returned.

    So the exact Remark 2 condition is ``k > 2 delta`` and ``h > k delta^2 / (8 (k - 2 delta))``. The printed
    (18), ``k > delta / 2, h > k (-8 delta k + delta^2) / (8 (k - 2 delta))``, has the wrong bound on ``k`` (it
    admits ``delta / 2 < k <= 2 delta``, where no ``h`` works) and an extra ``-8 delta k`` in the numerator (for
    ``k > 2 delta`` its right-hand side is negative, so it admits every ``h > 0``, including the non-PD
    ``0 < h <= k delta^2 / (8 (k - 2 delta))``). With ``delta = 0`` the condition is ``h > 0``.

    Parameters
    ----------
    k : float or array of shape (3,)
        Gain of ``|s|^(1/2) sign(s)`` [(deg/s)^(1/2)/s], > 0.
    delta : float or array of shape (3,)
        Perturbation bound of eq. (14), >= 0.

    Returns
    -------
    float or numpy.ndarray
        ``k delta^2 / (8 (k - 2 delta))`` where ``k > 2 delta``, ``inf`` elsewhere [deg/s^3].

    """
    kk, dd = _broadcast(k=_positive(k, "k"), delta=_non_negative(delta, "delta"))
    feasible = kk > 2.0 * dd
    denom = np.where(feasible, 8.0 * (kk - 2.0 * dd), 1.0)
    h_min = np.where(feasible, kk * dd**2 / denom, np.inf)
    return _out(h_min)


# --------------------------------------------------------------------------------------------------------------
# Remark 3: convergence time
# --------------------------------------------------------------------------------------------------------------
def _eigen_terms(
    k: ArrayLike, h: ArrayLike, delta: ArrayLike, s0: ArrayLike, z0: ArrayLike
) -> tuple[NDArray[np.float64], ...]:
    """Validated, broadcast ``k, lambda_min(Q~), lambda_min(P), lambda_max(P), zeta(0), V(0)``."""
    kk, hh, dd, ss, zz = _broadcast(
        k=_positive(k, "k"),
        h=_non_negative(h, "h"),
        delta=_non_negative(delta, "delta"),
        s0=_finite(s0, "s0"),
        z0=_finite(z0, "z0"),
    )
    lam_q = np.linalg.eigvalsh(_q_tilde(kk, hh, dd))[..., 0]
    if not np.all(lam_q > 0.0):
        bad = np.flatnonzero(np.atleast_1d(lam_q <= 0.0)).tolist()
        raise ValueError(
            "the gains do not make Q~ of eq. (17) positive definite (Remark 2 fails"
            + (f" for entries {bad}" if kk.ndim else "")
            + f"): k={k!r}, h={h!r}, delta={delta!r}; need k > 2 delta and h > k delta^2 / (8 (k - 2 delta))"
        )
    p = _p_matrix(kk, hh)
    lam_p = np.linalg.eigvalsh(p)
    zeta = np.stack([np.sqrt(np.abs(ss)) * np.sign(ss), zz], axis=-1)
    v0 = np.einsum("...i,...ij,...j->...", zeta, p, zeta)
    return kk, lam_q, lam_p[..., 0], lam_p[..., 1], zeta, v0


def convergence_time_bound(
    k: ArrayLike, h: ArrayLike, delta: ArrayLike, s0: ArrayLike, z0: ArrayLike = 0.0
) -> float | NDArray[np.float64]:
    """Moreno-Osorio upper bound on the time for ``(s, v)`` to reach the origin [s] (valid form of Remark 3).

    Derivation. With ``V = zeta^T P zeta`` and eq. (16), ``dV/dt <= -(k / (2 |s|^(1/2))) zeta^T Q~ zeta``. Use

    1. ``zeta^T Q~ zeta >= lambda_min(Q~) ||zeta||^2`` (``Q~`` PD, Remark 2);
    2. ``|s|^(1/2) = |zeta_1| <= ||zeta|| <= V^(1/2) / lambda_min(P)^(1/2)`` (from ``V >= lambda_min(P) ||zeta||^2``),
       so ``1 / |s|^(1/2) >= lambda_min(P)^(1/2) / V^(1/2)``;
    3. ``||zeta||^2 >= V / lambda_max(P)``.

    Then ``dV/dt <= -(k/2) lambda_min(Q~) (V / lambda_max(P)) lambda_min(P)^(1/2) / V^(1/2) = -gamma V^(1/2)`` with::

        gamma = (k/2) lambda_min(P)^(1/2) lambda_min(Q~) / lambda_max(P).

    Integrating ``d(V^(1/2))/dt = dV/dt / (2 V^(1/2)) <= -gamma / 2`` gives ``V(t) = 0`` for all
    ``t >= T = 2 V(0)^(1/2) / gamma``, which is returned, with ``zeta(0) = (|s0|^(1/2) sign(s0), z0)`` (eq. 13),
    ``V(0) = zeta(0)^T P zeta(0)``. This ``gamma`` is Moreno and Osorio's published constant (times the ``k/2`` of
    eq. 16). Combining 1 with ``|s|^(1/2) <= ||zeta||`` directly gives the larger valid constant
    ``(k/2) lambda_min(Q~) / lambda_max(P)^(1/2)`` (a bound smaller by ``(lambda_min(P) / lambda_max(P))^(1/2)``);
    the standard, more conservative one is kept here. With ``z0 = 0``, ``T`` scales as ``|s0|^(1/2)``.

    The bound holds for every perturbation covered by eq. (14)-(17), ``|rho| <= delta |s|^(1/2)`` in ``ds/dt``
    (module docstring). It is very conservative: for Table 1's joint 1 (k = h = 15, delta = 1, s0 = 15 deg/s) it
    is about 2e4 s, while the loop settles in under a second.

    Parameters
    ----------
    k, h, delta : float or array of shape (3,)
        As in :func:`q_tilde`; must make ``Q~`` positive definite.
    s0 : float or array of shape (3,)
        Initial sliding variable [deg/s] (e.g. ``m * e(0)`` on a step).
    z0 : float or array of shape (3,), default 0
        Initial integral state ``v(0)`` [deg/s^2] (the controller's ``z(0) = 0``).

    Returns
    -------
    float or numpy.ndarray
        The bound ``T`` [s].

    Raises
    ------
    ValueError
        Bad arguments, or the gains do not make ``Q~`` positive definite (then no bound follows).

    """
    kk, lam_q, lam_p_min, lam_p_max, _, v0 = _eigen_terms(k, h, delta, s0, z0)
    gamma = 0.5 * kk * np.sqrt(lam_p_min) * lam_q / lam_p_max
    return _out(2.0 * np.sqrt(v0) / gamma)


def convergence_time_paper(
    k: ArrayLike, h: ArrayLike, delta: ArrayLike, s0: ArrayLike, z0: ArrayLike = 0.0
) -> float | NDArray[np.float64]:
    """The convergence time as printed in eq. (19)-(20) [s]; NOT a valid bound, kept for comparison.

    ``T = 2 lambda_min(P) / (lambda_max(P)^(1/2) lambda_min(Q~)) ||zeta(0)||_2 = 2 alpha beta ||zeta(0)||_2`` with
    the paper's ``alpha = lambda_min(P)^(1/2) / lambda_max(P)^(1/2)``, ``beta = lambda_min(P)^(1/2) / lambda_min(Q~)``.

    Why it differs from :func:`convergence_time_bound`:

    - eq. (19) writes ``T = (2 / gamma) V^(1/2)`` but prints ``gamma = lambda_min(P) / (lambda_max(P)^(1/2)
      lambda_min(Q~))``, for which ``2 / gamma`` would put ``lambda_min(Q~)`` in the numerator; the second line
      instead uses ``2 gamma``: the printed ``gamma`` is (up to the exponents) the reciprocal of a decay rate;
    - the ``k/2`` of eq. (16) is dropped;
    - ``V(0)^(1/2)`` is replaced by ``||zeta(0)||_2`` with no ``lambda_max(P)^(1/2)`` factor, and the exponents
      of ``lambda_min(P)`` and ``lambda_max(P)`` do not follow from ``dV/dt <= -gamma V^(1/2)``.

    Nothing in the Lyapunov argument supports it, and it can be violated: for ``k = h = 1``, ``delta = 0``,
    ``s0 = 1``, ``z0 = 0`` it gives about 1.78 s, whereas the unperturbed loop only settles (``|s| < 1e-3`` for
    good) after about 2.5 s; the valid bound is about 31 s. For Table 1's gains it is orders of magnitude below
    the valid bound.

    Parameters
    ----------
    k, h, delta, s0, z0
        As in :func:`convergence_time_bound`.

    Returns
    -------
    float or numpy.ndarray
        The printed expression [s].

    Raises
    ------
    ValueError
        Bad arguments, or the gains do not make ``Q~`` positive definite.

    """
    _, lam_q, lam_p_min, lam_p_max, zeta, _ = _eigen_terms(k, h, delta, s0, z0)
    return _out(2.0 * lam_p_min / (np.sqrt(lam_p_max) * lam_q) * np.linalg.norm(zeta, axis=-1))


# --------------------------------------------------------------------------------------------------------------
# Table 1
# --------------------------------------------------------------------------------------------------------------
def table1_report(delta: ArrayLike, s0: float = 15.0) -> list[dict[str, Any]]:
    """Remark 2 and 3 for the gains of Table 1, per controller and joint.

    STSMC uses ``(k, h) = ((15, 150, 350), (15, 100, 100))``; ASTSMC's ``(mu, eta) = ((25, 150, 350),
    (25, 100, 100))`` are read as ``(k, h)`` (its closed loop is the same super-twisting loop plus the adaptation
    error term ``b~ theta_d``, which this analysis does not cover).

    Parameters
    ----------
    delta : float or array of shape (3,)
        Perturbation bound of eq. (14) per joint, >= 0 (see the module docstring for its meaning).
    s0 : float, default 15
        Initial sliding variable [deg/s]: a 10 deg step on a surface of slope 1.5 gives ``s(0) = 15`` deg/s.
        (ASTSMC's slope n = 2 would give 20 deg/s, a bound larger by ``(20/15)^(1/2)``; the same ``s0`` is used for
        both rows so they compare gains only.)

    Returns
    -------
    list of dict
        One dict per (controller, joint), STSMC joints 1-3 then ASTSMC joints 1-3, with keys ``controller``,
        ``joint``, ``k``, ``h``, ``delta``, ``s0``, ``stable`` (``Q~`` PD), ``lambda_min_q_tilde``, ``min_h``
        (:func:`min_h_for_stability`, ``inf`` if none), ``time_bound`` (:func:`convergence_time_bound` [s],
        ``inf`` when not stable) and ``time_paper`` (:func:`convergence_time_paper` [s], ``nan`` when not stable).

    """
    dd = _non_negative(delta, "delta")
    if dd.ndim == 0:
        dd = np.broadcast_to(dd, (3,))
    if dd.shape != (3,):
        raise ValueError(f"delta must be a scalar or an array of shape (3,), got shape {dd.shape}")
    s0_arr = _finite(s0, "s0")
    if s0_arr.ndim != 0:
        raise ValueError(f"s0 must be a scalar, got shape {s0_arr.shape}")
    s0_val = float(s0_arr)
    rows: list[dict[str, Any]] = []
    for name, ks, hs in (("STSMC", STSMC_K, STSMC_H), ("ASTSMC", ASTSMC_MU, ASTSMC_ETA)):
        for j in range(3):
            k, h, d = ks[j], hs[j], float(dd[j])
            stable = bool(is_stable(k, h, d))
            rows.append(
                {
                    "controller": name,
                    "joint": j + 1,
                    "k": k,
                    "h": h,
                    "delta": d,
                    "s0": s0_val,
                    "stable": stable,
                    "lambda_min_q_tilde": float(np.linalg.eigvalsh(q_tilde(k, h, d))[0]),
                    "min_h": float(min_h_for_stability(k, d)),
                    "time_bound": float(convergence_time_bound(k, h, d, s0_val)) if stable else math.inf,
                    "time_paper": float(convergence_time_paper(k, h, d, s0_val)) if stable else math.nan,
                }
            )
    return rows
