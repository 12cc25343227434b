"""astsmc_baselines.stability against hand arithmetic and against simulations of the super-twisting loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from astsmc_baselines.stability import (
    convergence_time_bound,
    convergence_time_paper,
    is_stable,
    min_h_for_stability,
    p_matrix,
    q_tilde,
    table1_report,
)


def eig2(a: float, b: float, d: float) -> tuple[float, float]:
    """Eigenvalues (min, max) of the symmetric [[a, b], [b, d]], closed form: (tr -/+ sqrt(tr^2 - 4 det)) / 2."""
    tr, det = a + d, a * d - b * b
    root = math.sqrt(tr * tr - 4.0 * det)
    return (tr - root) / 2.0, (tr + root) / 2.0


# ---------------------------------------------------------------------------------------------------------------
# one case by hand: k = 15, h = 15, delta = 1, s0 = 15 deg/s, z0 = 0
# ---------------------------------------------------------------------------------------------------------------
K, H, DELTA, S0 = 15.0, 15.0, 1.0, 15.0
# Q~ = [[2*15 + 15^2 - (4*15/15 + 15)*1, -15 + 1/2], [-15 + 1/2, 1]] = [[30 + 225 - 19, -14.5], [-14.5, 1]]
Q_HAND = np.array([[236.0, -14.5], [-14.5, 1.0]])
# PD: 236 > 14.5^2 = 210.25, det = 236 - 210.25 = 25.75, trace = 237
# lambda = (237 -/+ sqrt(237^2 - 4*25.75)) / 2 = (237 -/+ sqrt(56169 - 103)) / 2 = (237 -/+ sqrt(56066)) / 2
LQ_MIN = (237.0 - math.sqrt(56066.0)) / 2.0  # ~0.10893
LQ_MAX = (237.0 + math.sqrt(56066.0)) / 2.0
# P = 0.5 * [[4*15 + 225, -15], [-15, 2]] = [[142.5, -7.5], [-7.5, 1]]
P_HAND = np.array([[142.5, -7.5], [-7.5, 1.0]])
# det P = 142.5 - 56.25 = 86.25 (= 2h + k^2/4 = 30 + 56.25), trace = 143.5
# lambda = (143.5 -/+ sqrt(143.5^2 - 4*86.25)) / 2 = (143.5 -/+ sqrt(20592.25 - 345)) / 2
LP_MIN = (143.5 - math.sqrt(20247.25)) / 2.0  # ~0.60357
LP_MAX = (143.5 + math.sqrt(20247.25)) / 2.0  # ~142.896
# zeta(0) = (sqrt(15), 0); V(0) = 142.5 * 15 = 2137.5
V0 = 2137.5
# gamma = (k/2) sqrt(lambda_min P) lambda_min Q~ / lambda_max P; T = 2 sqrt(V0) / gamma
GAMMA = 7.5 * math.sqrt(LP_MIN) * LQ_MIN / LP_MAX
T_HAND = 2.0 * math.sqrt(V0) / GAMMA  # ~2.09e4 s
# printed eq. (19): 2 lambda_min P / (sqrt(lambda_max P) lambda_min Q~) * ||zeta(0)|| with ||zeta(0)|| = sqrt(15)
T_PAPER_HAND = 2.0 * LP_MIN / (math.sqrt(LP_MAX) * LQ_MIN) * math.sqrt(15.0)  # ~3.60 s


def test_hand_case_matrices() -> None:
    np.testing.assert_allclose(q_tilde(K, H, DELTA), Q_HAND, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p_matrix(K, H), P_HAND, rtol=0, atol=1e-12)
    assert 236.0 > 14.5**2
    assert is_stable(K, H, DELTA) is True
    lam = np.linalg.eigvalsh(q_tilde(K, H, DELTA))
    np.testing.assert_allclose(lam, [LQ_MIN, LQ_MAX], rtol=1e-10)
    np.testing.assert_allclose(np.linalg.eigvalsh(p_matrix(K, H)), [LP_MIN, LP_MAX], rtol=1e-10)
    # closed-form checks of the hand eigenvalues themselves: product = det, sum = trace
    assert LQ_MIN * LQ_MAX == pytest.approx(25.75, rel=1e-12)
    assert LP_MIN * LP_MAX == pytest.approx(86.25, rel=1e-12)


def test_hand_case_min_h_and_times() -> None:
    # k delta^2 / (8 (k - 2 delta)) = 15 / (8 * 13) = 15 / 104
    assert min_h_for_stability(K, DELTA) == pytest.approx(15.0 / 104.0, rel=1e-14)
    # the same from the brief's form (B^2 - k^2 + k delta) / (2 - 4 delta / k), B = -14.5
    assert min_h_for_stability(K, DELTA) == pytest.approx((14.5**2 - 225.0 + 15.0) / (2.0 - 4.0 / 15.0), rel=1e-12)
    assert convergence_time_bound(K, H, DELTA, S0) == pytest.approx(T_HAND, rel=1e-9)
    assert convergence_time_paper(K, H, DELTA, S0) == pytest.approx(T_PAPER_HAND, rel=1e-9)
    assert T_HAND == pytest.approx(2.086e4, rel=1e-3)
    assert T_PAPER_HAND == pytest.approx(3.598, rel=1e-3)
    # sign of s0 does not matter; z0 enters V(0) = 142.5 * 15 + 2 * (-7.5) * sqrt(15) * z0 + z0^2
    assert convergence_time_bound(K, H, DELTA, -S0) == pytest.approx(T_HAND, rel=1e-12)
    z0 = 3.0
    v0 = 2137.5 - 15.0 * math.sqrt(15.0) * z0 + z0**2
    assert convergence_time_bound(K, H, DELTA, S0, z0) == pytest.approx(2.0 * math.sqrt(v0) / GAMMA, rel=1e-9)
    norm0 = math.sqrt(15.0 + z0**2)
    expected_paper = 2.0 * LP_MIN / (math.sqrt(LP_MAX) * LQ_MIN) * norm0
    assert convergence_time_paper(K, H, DELTA, S0, z0) == pytest.approx(expected_paper, rel=1e-9)


def test_scalar_outputs_are_python_scalars() -> None:
    assert isinstance(is_stable(K, H, DELTA), bool)
    assert isinstance(min_h_for_stability(K, DELTA), float)
    assert isinstance(convergence_time_bound(K, H, DELTA, S0), float)
    assert q_tilde(K, H, DELTA).shape == (2, 2)


# ---------------------------------------------------------------------------------------------------------------
# Remark 2: the threshold on h
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("k", "delta"), [(15.0, 1.0), (150.0, 10.0), (25.0, 10.0), (3.0, 1.4), (350.0, 170.0)])
def test_min_h_boundary(k: float, delta: float) -> None:
    h_min = min_h_for_stability(k, delta)
    assert math.isfinite(h_min) and h_min > 0
    assert is_stable(k, h_min * (1 + 1e-6), delta)
    assert not is_stable(k, h_min * (1 - 1e-6), delta)
    lam_min = np.linalg.eigvalsh(q_tilde(k, h_min, delta))[0]  # the infimum itself: det Q~ = 0 up to rounding
    assert abs(lam_min) < 1e-12 * np.linalg.norm(q_tilde(k, h_min, delta))
    # hand: det Q~ = h (2 - 4 delta / k) - delta^2 / 4 vanishes at h_min
    assert h_min * (2 - 4 * delta / k) == pytest.approx(delta**2 / 4, rel=1e-12)


@pytest.mark.parametrize(("k", "delta"), [(20.0, 10.0), (15.0, 10.0), (1.0, 3.0), (2.0, 1.0)])
def test_k_at_or_below_two_delta_has_no_h(k: float, delta: float) -> None:
    assert min_h_for_stability(k, delta) == math.inf
    for h in (0.0, 1.0, 1e3, 1e9):
        assert not is_stable(k, h, delta)


def test_printed_eq18_is_not_the_condition() -> None:
    # printed: k > delta/2, h > k (-8 delta k + delta^2) / (8 (k - 2 delta)); for k=15, delta=1 the right-hand
    # side is 15 * (-120 + 1) / 104 < 0, so it admits h = 0.1, but det Q~ = 0.1 * (2 - 4/15) - 1/4 < 0.
    k, delta, h = 15.0, 1.0, 0.1
    assert k > delta / 2 and h > k * (-8 * delta * k + delta**2) / (8 * (k - 2 * delta))
    assert not is_stable(k, h, delta)
    # and it admits delta/2 < k <= 2 delta, where no h works
    assert min_h_for_stability(1.5, 1.0) == math.inf


@pytest.mark.parametrize(("k", "h"), [(15.0, 15.0), (150.0, 100.0), (0.5, 3.0)])
def test_delta_zero(k: float, h: float) -> None:
    np.testing.assert_allclose(q_tilde(k, h, 0.0), [[2 * h + k**2, -k], [-k, 1.0]], rtol=0, atol=1e-12)
    assert min_h_for_stability(k, 0.0) == 0.0
    assert is_stable(k, h, 0.0)
    assert is_stable(k, 1e-6, 0.0)  # det = 2h > 0
    assert not is_stable(k, 0.0, 0.0)  # det = 2h = 0


# ---------------------------------------------------------------------------------------------------------------
# Remark 3: scaling, broadcasting
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("s0", [0.1, 1.0, 15.0, -7.0])
def test_bound_scales_with_sqrt_s0(s0: float) -> None:
    t1 = convergence_time_bound(K, H, DELTA, s0)
    assert convergence_time_bound(K, H, DELTA, 4 * s0) == pytest.approx(2 * t1, rel=1e-12)
    assert convergence_time_paper(K, H, DELTA, 4 * s0) == pytest.approx(2 * convergence_time_paper(K, H, DELTA, s0))
    assert convergence_time_bound(K, H, DELTA, 2 * s0) > t1
    assert convergence_time_bound(K, H, DELTA, 0.0) == 0.0


def test_broadcast_three_joints() -> None:
    k = np.array([15.0, 150.0, 350.0])
    h = np.array([15.0, 100.0, 100.0])
    delta = np.array([1.0, 10.0, 200.0])
    q = q_tilde(k, h, delta)
    assert q.shape == (3, 2, 2)
    for j in range(3):
        np.testing.assert_array_equal(q[j], q_tilde(k[j], h[j], delta[j]))
        np.testing.assert_array_equal(p_matrix(k, h)[j], p_matrix(k[j], h[j]))
    np.testing.assert_array_equal(is_stable(k, h, delta), [True, True, False])  # 350 < 2 * 200
    np.testing.assert_allclose(min_h_for_stability(k, delta), [15 / 104, 150 * 100 / (8 * 130), np.inf])
    # scalar delta and per-joint s0 broadcast against per-joint gains
    t = convergence_time_bound(k, h, 1.0, np.array([15.0, 15.0, 60.0]))
    assert t.shape == (3,)
    assert t[0] == pytest.approx(T_HAND, rel=1e-9)
    assert t[2] == pytest.approx(2 * convergence_time_bound(350.0, 100.0, 1.0, 15.0), rel=1e-12)
    assert convergence_time_paper(k, h, 1.0, 15.0).shape == (3,)


def test_bound_raises_when_not_pd() -> None:
    with pytest.raises(ValueError, match="positive definite"):
        convergence_time_bound(15.0, 15.0, 10.0, 15.0)
    with pytest.raises(ValueError, match="positive definite"):
        convergence_time_paper(15.0, 0.1, 1.0, 15.0)
    with pytest.raises(ValueError, match=r"entries \[2\]"):
        convergence_time_bound([15.0, 150.0, 350.0], [15.0, 100.0, 100.0], [1.0, 10.0, 200.0], 15.0)


# ---------------------------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [-1.0, 0.0, math.nan, math.inf, -math.inf, "15", None, 1 + 2j, True, [[15.0]]])
def test_bad_k(bad: object) -> None:
    with pytest.raises(ValueError, match=r"^k must"):
        q_tilde(bad, 1.0, 1.0)
    with pytest.raises(ValueError, match=r"^k must"):
        min_h_for_stability(bad, 1.0)
    with pytest.raises(ValueError, match=r"^k must"):
        convergence_time_bound(bad, 1.0, 1.0, 1.0)


def test_bad_messages_name_the_argument() -> None:
    with pytest.raises(ValueError, match=r"^k must be positive and finite, got -1"):
        is_stable(-1, 1.0, 1.0)
    with pytest.raises(ValueError, match=r"^h must be non-negative and finite, got -2"):
        is_stable(15.0, -2, 1.0)
    with pytest.raises(ValueError, match=r"^h must be non-negative and finite, got nan"):
        p_matrix(15.0, math.nan)
    with pytest.raises(ValueError, match=r"^delta must be non-negative and finite, got inf"):
        is_stable(15.0, 1.0, math.inf)
    with pytest.raises(ValueError, match=r"^delta must"):
        min_h_for_stability(15.0, "1")
    with pytest.raises(ValueError, match=r"^delta must"):
        is_stable(15.0, 1.0, [1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match=r"^s0 must be finite"):
        convergence_time_bound(15.0, 15.0, 1.0, math.nan)
    with pytest.raises(ValueError, match=r"^z0 must"):
        convergence_time_bound(15.0, 15.0, 1.0, 15.0, z0="0")
    with pytest.raises(ValueError, match=r"^z0 must be finite"):
        convergence_time_paper(15.0, 15.0, 1.0, 15.0, z0=math.inf)
    with pytest.raises(ValueError, match="broadcast"):
        is_stable([15.0, 150.0, 350.0], [1.0, 2.0], 1.0)
    with pytest.raises(ValueError, match=r"^delta must"):
        table1_report(-1.0)
    with pytest.raises(ValueError, match="shape"):
        table1_report([1.0, 2.0])


# ---------------------------------------------------------------------------------------------------------------
# Table 1
# ---------------------------------------------------------------------------------------------------------------
def test_table1_report() -> None:
    rows = table1_report(10.0)
    assert [(r["controller"], r["joint"]) for r in rows] == [(c, j) for c in ("STSMC", "ASTSMC") for j in (1, 2, 3)]
    by = {(r["controller"], r["joint"]): r for r in rows}
    # joint 1: STSMC k = 15 <= 2 * 10 (no h works); ASTSMC k = 25 > 20 needs h > 25 * 100 / (8 * 5) = 62.5 > 25
    assert not by["STSMC", 1]["stable"] and by["STSMC", 1]["min_h"] == math.inf
    assert by["STSMC", 1]["time_bound"] == math.inf and math.isnan(by["STSMC", 1]["time_paper"])
    assert not by["ASTSMC", 1]["stable"] and by["ASTSMC", 1]["min_h"] == pytest.approx(62.5)
    # joints 2 and 3 (same gains in both controllers): h_min = 150*100/(8*130) and 350*100/(8*330)
    for c in ("STSMC", "ASTSMC"):
        assert by[c, 2]["stable"] and by[c, 2]["min_h"] == pytest.approx(15000 / 1040)
        assert by[c, 3]["stable"] and by[c, 3]["min_h"] == pytest.approx(35000 / 2640)
        assert by[c, 2]["time_bound"] == pytest.approx(convergence_time_bound(150.0, 100.0, 10.0, 15.0))
        assert by[c, 3]["lambda_min_q_tilde"] > 0
    assert all(r["s0"] == 15.0 for r in rows)
    # per-joint delta
    rows = table1_report([1.0, 10.0, 10.0])
    assert rows[0]["stable"] and rows[0]["time_bound"] == pytest.approx(T_HAND, rel=1e-9)


# ---------------------------------------------------------------------------------------------------------------
# simulations of the scalar super-twisting loop (explicit Euler, fine step)
# ---------------------------------------------------------------------------------------------------------------
def simulate(
    k: float, h: float, delta: float, s0: float, *, kind: str, omega: float, t_end: float, dt: float = 5e-5
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Euler integration of ds/dt = -k|s|^(1/2) sign(s) + v (+ rho), dv/dt = -h sign(s) (+ df/dt), v(0) = 0.

    kind="rate": f(t) = (delta/omega) sin(omega t) moved into the integral channel, dv/dt gets df/dt =
    delta cos(omega t), |df/dt| <= delta (Remark 1's assumption; v is the integral state plus f, f(0) = 0).
    kind="surface": rho = delta |s|^(1/2) sin(omega t) in ds/dt, |rho| <= delta |s|^(1/2) (eq. 14's assumption).
    """
    n = round(t_end / dt)
    s_out = np.empty(n + 1)
    v_out = np.empty(n + 1)
    s, v = s0, 0.0
    s_out[0], v_out[0] = s, v
    rate = kind == "rate"
    for i in range(n):
        t = i * dt
        r = math.sqrt(abs(s))
        sg = (s > 0) - (s < 0)
        if rate:
            ds = -k * r * sg + v
            dv = -h * sg + delta * math.cos(omega * t)
        else:
            ds = -k * r * sg + v + delta * r * math.sin(omega * t)
            dv = -h * sg
        s += dt * ds
        v += dt * dv
        s_out[i + 1], v_out[i + 1] = s, v
    return np.arange(n + 1) * dt, s_out, v_out


def settle_time(t: np.ndarray, s: np.ndarray, eps: float = 1e-3) -> tuple[float, float]:
    """(first time |s| < eps, time after which |s| < eps until the end of the run)."""
    inside = np.abs(s) < eps
    assert inside[-1], "did not end inside the band"
    first = t[np.argmax(inside)]
    outside = np.flatnonzero(~inside)
    return float(first), float(t[outside[-1] + 1]) if outside.size else 0.0


@pytest.mark.parametrize(
    ("k", "h", "delta", "omega"),
    [(15.0, 15.0, 1.0, 10.0), (15.0, 15.0, 5.0, 10.0), (20.0, 60.0, 8.0, 3.0)],
)
def test_simulated_rate_perturbation_converges_before_bound(k: float, h: float, delta: float, omega: float) -> None:
    assert is_stable(k, h, delta) and h > delta  # h > delta: needed for |df/dt| <= delta (see the next tests)
    t, s, _ = simulate(k, h, delta, S0, kind="rate", omega=omega, t_end=2.0)
    first, settled = settle_time(t, s)
    bound = convergence_time_bound(k, h, delta, S0)
    assert first <= settled < 1.5 < bound


@pytest.mark.parametrize(("k", "h", "delta", "omega"), [(15.0, 15.0, 5.0, 10.0), (20.0, 60.0, 8.0, 3.0)])
def test_simulated_surface_perturbation_obeys_lyapunov_decay(k: float, h: float, delta: float, omega: float) -> None:
    # under eq. (14)'s hypothesis the derivation gives V(t)^(1/2) <= V(0)^(1/2) (1 - t / T) along solutions
    t, s, v = simulate(k, h, delta, S0, kind="surface", omega=omega, t_end=1.5)
    first, settled = settle_time(t, s)
    bound = convergence_time_bound(k, h, delta, S0)
    assert settled < bound
    p = p_matrix(k, h)
    phi = np.sqrt(np.abs(s)) * np.sign(s)
    sqrt_v = np.sqrt(p[0, 0] * phi**2 + 2 * p[0, 1] * phi * v + p[1, 1] * v**2)
    assert np.all(sqrt_v <= sqrt_v[0] * (1 - t / bound) + 1e-6)
    # V non-increasing until the band is reached (inside it the Euler scheme's own chattering takes over)
    assert np.all(np.diff(sqrt_v[t <= first]) <= 0.0)


def test_eq17_does_not_cover_rate_bounded_perturbation() -> None:
    # k = 15, delta = 3: Q~ PD for h > 15 * 9 / (8 * 9) = 1.875, so h = 2 passes Remark 2, yet h < delta means the
    # integral cannot follow df/dt = 3 cos(t): s keeps leaving the 1e-3 band, no finite-time convergence.
    k, h, delta = 15.0, 2.0, 3.0
    assert is_stable(k, h, delta)
    t, s, _ = simulate(k, h, delta, S0, kind="rate", omega=1.0, t_end=8.0)
    assert np.min(np.abs(s[t < 1.0])) < 1e-3  # it does reach the band ...
    assert np.max(np.abs(s[t > 4.0])) > 4e-3  # ... but leaves it again, periodically, much later


def test_printed_time_is_not_a_bound() -> None:
    # k = h = 1, delta = 0, s0 = 1: the printed eq. (19) gives ~1.78 s, the unperturbed loop settles at ~2.5 s
    k, h, s0 = 1.0, 1.0, 1.0
    t, s, _ = simulate(k, h, 0.0, s0, kind="rate", omega=1.0, t_end=4.0)
    _, settled = settle_time(t, s)
    assert convergence_time_paper(k, h, 0.0, s0) < 2.0 < settled < convergence_time_bound(k, h, 0.0, s0)
