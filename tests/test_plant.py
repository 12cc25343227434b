"""The integrator against independent solutions of eq. (1)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from astsmc_gym import plant
from astsmc_gym.params import B_NOMINAL, B_PERTURBED, A, C
from astsmc_gym.plant import Discretization, PlantParams


def params(n: int = 1, **kw: np.ndarray | float) -> PlantParams:
    base = dict(
        a=A,
        b=B_NOMINAL,
        c=C,
        rho=0.0,
        vibration_amp=0.0,
        vibration_freq=0.0,
        vibration_phase=0.0,
        friction=0.0,
        friction_width=1.0,
    )
    base.update(kw)
    return PlantParams(**{k: np.broadcast_to(np.asarray(v, dtype=float), (n, 3)).copy() for k, v in base.items()})


def simulate(p: PlantParams, theta0: np.ndarray, u: np.ndarray, steps: int, dt: float) -> np.ndarray:
    """Angles [deg] and rates [deg/s] after each period, shape (steps, 2, n, 3)."""
    d = Discretization.from_params(p, dt)
    state = np.zeros((4, p.n, 3))
    state[0] = theta0
    state[2] = np.sin(p.vibration_phase)
    state[3] = np.cos(p.vibration_phase)
    out = np.empty((steps, 2, p.n, 3))
    for k in range(steps):
        plant.step(state, u, 10.0, d)
        out[k] = state[:2]
    return out


def analytic_constant_input(a, beta, c, u, theta0, omega0, t):
    """theta(t), theta_d(t) of theta'' = a u + beta theta' + c theta (distinct real roots)."""
    disc = np.sqrt(beta**2 + 4 * c)
    l1, l2 = (beta + disc) / 2, (beta - disc) / 2
    # write theta = theta0 + x with x'' = (a u + c theta0) + beta x' + c x, x(0) = 0, x'(0) = omega0
    g = a * u + c * theta0
    # x = g * phi(t) + omega0 * psi(t): phi solves x(0)=x'(0)=0 with unit forcing, psi the free response
    e1, e2 = np.expm1(l1 * t), np.expm1(l2 * t)
    psi = (e1 - e2) / (l1 - l2)
    dpsi = (l1 * np.exp(l1 * t) - l2 * np.exp(l2 * t)) / (l1 - l2)
    phi = (e1 / l1 - e2 / l2) / (l1 - l2)  # integral of psi
    return theta0 + g * phi + omega0 * psi, g * psi + omega0 * dpsi


@pytest.mark.parametrize("b", [B_NOMINAL, B_PERTURBED, 1.6 * B_PERTURBED])
@pytest.mark.parametrize("volts", [-7.5, 3.0, 10.0])
def test_open_loop_constant_voltage_matches_analytic_solution(b, volts):
    dt, steps = 1e-3, 1000
    theta0 = np.array([[5.0, -3.0, 12.0]])
    p = params(b=b)
    traj = simulate(p, theta0, np.full((1, 3), volts), steps, dt)
    t = dt * np.arange(1, steps + 1)[:, None]
    th, om = analytic_constant_input(A, b, C, volts, theta0[0], 0.0, t)
    assert np.max(np.abs(traj[:, 0, 0] - th)) < 1e-6  # deg, the bound
    assert np.max(np.abs(traj[:, 1, 0] - om)) < 1e-5  # deg/s
    assert np.max(np.abs(th)) > 10.0  # the response moved: the test is not vacuous


def test_saturation_applies_u_max():
    dt = 1e-3
    p = params()
    d = Discretization.from_params(p, dt)
    s1, s2 = np.zeros((4, 1, 3)), np.zeros((4, 1, 3))
    s1[3] = s2[3] = 1.0
    u1, _ = plant.step(s1, np.array([[50.0, -50.0, 4.0]]), 10.0, d)
    _u2, _ = plant.step(s2, np.array([[10.0, -10.0, 4.0]]), 10.0, d)
    np.testing.assert_array_equal(u1, [[10.0, -10.0, 4.0]])
    np.testing.assert_array_equal(s1, s2)


def rhs(p: PlantParams, u: np.ndarray):
    def f(t, y):
        th, om = y[:3][None], y[3:][None]
        return np.concatenate([om[0], plant.derivatives(p, t, th, om, u)[0]])

    return f


def reference_solution(p, theta0, u, t_end, dt):
    sol = solve_ivp(
        rhs(p, u),
        (0.0, t_end),
        np.concatenate([theta0[0], np.zeros(3)]),
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        t_eval=dt * np.arange(1, round(t_end / dt) + 1),
        max_step=dt / 2,
    )
    return sol.y[:3].T, sol.y[3:].T


def test_vibration_and_viscous_mismatch_are_integrated_exactly():
    """rho and the sinusoid are in the exact part: only round-off remains."""
    dt = 1e-3
    p = params(
        b=B_PERTURBED,
        rho=[0.15, -0.1, 0.05],
        vibration_amp=0.1 * A,
        vibration_freq=[4.0, 11.0, 15.0],
        vibration_phase=[0.3, 2.0, -1.0],
    )
    theta0, u = np.array([[1.0, -2.0, 3.0]]), np.array([[2.0, -1.0, 0.5]])
    traj = simulate(p, theta0, u, 1000, dt)
    th, om = reference_solution(p, theta0, u, 1.0, dt)
    assert np.max(np.abs(traj[:, 0, 0] - th)) < 1e-7
    assert np.max(np.abs(traj[:, 1, 0] - om)) < 1e-5


def test_friction_is_second_order_accurate():
    """Coulomb friction is the only approximated term: the error falls ~4x per halving of dt."""
    p = params(b=B_NOMINAL, friction=0.05 * A, vibration_amp=0.05 * A, vibration_freq=3.0)
    theta0 = np.array([[0.0, 0.0, 0.0]])
    # a small voltage keeps the rates near zero, where the smoothed friction is stiffest
    u = np.array([[0.06, 0.06, 0.06]])
    errors = []
    for dt in (2e-3, 1e-3, 5e-4):
        traj = simulate(p, theta0, u, round(0.5 / dt), dt)
        th, _ = reference_solution(p, theta0, u, 0.5, dt)
        errors.append(np.max(np.abs(traj[:, 0, 0] - th)))
    assert errors[1] < 1e-3  # deg, at the default 1 kHz
    assert errors[0] / errors[1] > 3.0 and errors[1] / errors[2] > 3.0


def test_step_reports_the_perturbation_at_the_period_start():
    dt = 1e-3
    p = params(rho=0.1, vibration_amp=30.0, vibration_freq=2.0, vibration_phase=0.5, friction=10.0)
    d = Discretization.from_params(p, dt)
    state = np.zeros((4, 1, 3))
    state[1] = [[3.0, -1.0, 0.2]]
    state[2], state[3] = np.sin(p.vibration_phase), np.cos(p.vibration_phase)
    for k in range(5):
        omega = state[1].copy()
        _, f = plant.step(state, np.zeros((1, 3)), 10.0, d)
        np.testing.assert_allclose(f, plant.perturbation(p, k * dt, omega), rtol=1e-9, atol=1e-9)


def test_batch_rows_are_independent_of_their_neighbours():
    """An episode's bits do not depend on the batch it runs in."""
    rng = np.random.default_rng(3)
    n, dt = 64, 1e-3
    kw = dict(
        b=rng.uniform(-300, -12, (n, 3)),
        rho=rng.uniform(-0.15, 0.15, (n, 3)),
        vibration_amp=rng.uniform(0, 100, (n, 3)),
        vibration_freq=rng.uniform(0.5, 15, (n, 3)),
        vibration_phase=rng.uniform(0, 6, (n, 3)),
        friction=rng.uniform(0, 50, (n, 3)),
    )
    p = params(n, **kw)
    u = rng.uniform(-12, 12, (n, 3))
    theta0 = rng.uniform(-5, 5, (n, 3))
    batch = simulate(p, theta0, u, 200, dt)
    for i in (0, 17, 63):
        one = simulate(params(1, **{k: v[i] for k, v in kw.items()}), theta0[i : i + 1], u[i : i + 1], 200, dt)
        np.testing.assert_array_equal(batch[:, :, i], one[:, :, 0])


def test_bad_dt_is_rejected():
    with pytest.raises(ValueError, match="dt"):
        Discretization.from_params(params(), 0.0)


def test_plant_params_shape_is_checked():
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        PlantParams(**{k: np.zeros((1, 2)) for k in PlantParams.__dataclass_fields__})
