"""Realistic sensing and actuation as scenario fields: noise, quantisation, input delay,
actuator lag; and the privileged episode parameters.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from astsmc_gym import ENV_ID
from astsmc_gym.params import U_MAX
from astsmc_gym.scenarios import MAX_DELAY, get_scenario


def run(scenario, seed=3, steps=300, obs_noise=0.0, actions=None):
    """(observations, infos, true states) of one episode under random (or given) actions [V]."""
    env = gym.make(ENV_ID, scenario=scenario, obs_noise=obs_noise)
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(11)
    acts = rng.uniform(-14, 14, (steps, 3)).astype(np.float32) if actions is None else actions
    out_obs, infos, states = [obs], [info], [env.unwrapped.state]
    for a in acts:
        obs, _, _, _, info = env.step(a)
        out_obs.append(obs)
        infos.append(info)
        states.append(env.unwrapped.state)
    return np.array(out_obs), infos, np.array(states), acts


def with_fields(**fields):
    return {"base": "randomized", **fields}


@pytest.mark.parametrize("obs_noise", [0.0, (0.1, 1.0)])
def test_ideal_sensing_fields_reproduce_todays_bits(obs_noise):
    plain = run("randomized", obs_noise=obs_noise)
    zeros = run(with_fields(noise_angle=0, noise_rate=0, quantization=0, delay=0, lag=0), obs_noise=obs_noise)
    np.testing.assert_array_equal(plain[0], zeros[0])
    np.testing.assert_array_equal(plain[2], zeros[2])


@pytest.mark.parametrize("d", [1, 2, 5])
def test_a_delay_of_d_periods_shifts_the_applied_voltage_by_exactly_d(d):
    _obs, infos, states, acts = run(with_fields(delay=d))
    command = np.clip(acts.astype(np.float64), -U_MAX, U_MAX)
    applied = np.array([i["u_applied"] for i in infos[1:]])
    np.testing.assert_array_equal(applied[:d], 0.0)  # nothing reaches the motor before d periods
    np.testing.assert_array_equal(applied[d:], command[:-d])
    np.testing.assert_array_equal(np.array([i["u"] for i in infos[1:]]), command)  # u: the command
    # the plant is the one of a delay-free run fed the delayed command
    shifted = np.concatenate((np.zeros((d, 3)), command[:-d])).astype(np.float32)
    _, _, states0, _ = run("randomized", actions=shifted)
    np.testing.assert_array_equal(states, states0)


def test_the_lag_is_the_documented_first_order_recursion():
    lag_ms, dt = 4.0, 1e-3
    _obs, infos, _states, acts = run(with_fields(lag=lag_ms))
    alpha = np.exp(-dt / (lag_ms * 1e-3))
    v, expected = np.zeros(3), []
    for a in np.clip(acts.astype(np.float64), -U_MAX, U_MAX):
        v = alpha * v + (1.0 - alpha) * a
        expected.append(v)
    np.testing.assert_allclose(np.array([i["u_applied"] for i in infos[1:]]), expected, rtol=0, atol=1e-12)
    # and the motor sees the lagged voltage: smoother than the command
    applied = np.array([i["u_applied"] for i in infos[1:]])
    assert np.abs(np.diff(applied, axis=0)).sum() < 0.5 * np.abs(np.diff(acts, axis=0)).sum()


def test_delay_and_lag_combine_in_that_order():
    d, lag_ms = 2, 3.0
    _, infos, _, acts = run(with_fields(delay=d, lag=lag_ms), steps=60)
    alpha = np.exp(-1e-3 / (lag_ms * 1e-3))
    command = np.clip(acts.astype(np.float64), -U_MAX, U_MAX)
    delayed = np.concatenate((np.zeros((d, 3)), command[:-d]))
    v, expected = np.zeros(3), []
    for x in delayed:
        v = alpha * v + (1.0 - alpha) * x
        expected.append(v)
    np.testing.assert_allclose(np.array([i["u_applied"] for i in infos[1:]]), expected, rtol=0, atol=1e-12)


def test_quantisation_puts_the_measured_angle_on_the_encoders_grid():
    q = 0.05
    obs, _, states, _ = run(with_fields(quantization=q))
    measured = obs[:, 9:12].astype(np.float64)
    np.testing.assert_allclose(measured / q, np.round(measured / q), atol=1e-4)
    assert np.abs(measured - states[:, 0]).max() <= q / 2 + 1e-5  # within half a step of the truth
    np.testing.assert_array_equal(obs[:, 12:15], states[:, 1].astype(np.float32))  # the rate is untouched


def test_scenario_noise_is_seeded_and_combines_with_the_envs():
    scen = with_fields(noise_angle=0.2, noise_rate=2.0)
    a, b = run(scen, seed=5), run(scen, seed=5)
    np.testing.assert_array_equal(a[0], b[0])  # deterministic for a seed
    c = run(scen, seed=6)
    assert not np.array_equal(a[0][1:, 9:12] - a[2][1:, 0], c[0][1:, 9:12] - c[2][1:, 0])
    obs, _, states, _ = run(scen, steps=2000, obs_noise=(0.15, 0.0))
    err = obs[:, 9:12].astype(np.float64) - states[:, 0]
    assert err.std() == pytest.approx(np.hypot(0.2, 0.15), rel=0.08)
    np.testing.assert_array_equal(obs[:, 0:9], run("randomized", steps=2000)[0][:, 0:9])  # the reference is exact


def test_sensing_draws_do_not_move_the_plant_draws():
    """A range on every sensing field leaves b, the start and the reference of each seed as
    they were (the sensing has a stream of its own).
    """
    scen = with_fields(noise_angle={"low": 0, "high": 0.1}, delay={"low": 0, "high": 3}, lag={"low": 0, "high": 5})
    for seed in (0, 1, 2):
        _, i1, s1, _ = run(scen, seed=seed, steps=1)
        _, i0, s0, _ = run("randomized", seed=seed, steps=1)
        np.testing.assert_array_equal(i1[0]["b"], i0[0]["b"])
        np.testing.assert_array_equal(s1[0], s0[0])


def test_delay_ranges_draw_whole_periods_with_equal_odds():
    scen = get_scenario("randomized").override(delay={"low": 0, "high": 3})
    draws = np.array([scen.sample_sensing(s).delay for s in range(3000)])
    assert draws.dtype.kind == "i" and set(np.unique(draws)) == {0, 1, 2}
    np.testing.assert_allclose(np.bincount(draws.ravel()) / draws.size, 1 / 3, atol=0.02)


def test_privileged_params_are_the_episodes_truth():
    scen = with_fields(delay=2, lag=1.5, quantization=0.01, a={"low": 300, "high": 400})
    env = gym.make(ENV_ID, scenario=scen)
    _, info = env.reset(seed=9)
    p = info["params"]
    np.testing.assert_array_equal(p["b"], info["b"])
    np.testing.assert_array_equal(p["delay"], [2, 2, 2])
    np.testing.assert_array_equal(p["lag"], [1.5, 1.5, 1.5])
    assert np.all((p["a"] >= 300) & (p["a"] <= 400))
    assert set(p) >= {"a", "b", "c", "rho", "vibration_amp", "vibration_freq", "vibration_phase", "friction"}
    venv = gym.make_vec(ENV_ID, num_envs=2, scenario=scen)
    _, vinfo = venv.reset(seed=[9, 10])
    for k in p:
        np.testing.assert_array_equal(vinfo["params"][k][0], p[k])


def test_vector_env_with_sensing_equals_scalar_envs_through_autoreset():
    scen = with_fields(noise_angle=0.05, noise_rate=0.5, quantization=0.02, delay={"low": 0, "high": 3}, lag=2.0)
    n, limit = 3, 150
    venv = gym.make_vec(ENV_ID, num_envs=n, scenario=scen, max_episode_steps=limit)
    envs = [gym.make(ENV_ID, scenario=scen, max_episode_steps=limit) for _ in range(n)]
    vobs, vinfo = venv.reset(seed=[4, 5, 6])
    for i, e in enumerate(envs):
        o, info = e.reset(seed=4 + i)
        np.testing.assert_array_equal(vobs[i], o)
    rng = np.random.default_rng(2)
    done = np.zeros(n, dtype=bool)
    for _ in range(400):
        a = rng.uniform(-12, 12, (n, 3)).astype(np.float32)
        vobs, _, vterm, vtrunc, vinfo = venv.step(a)
        for i, e in enumerate(envs):
            if done[i]:
                o, info = e.reset()
                np.testing.assert_array_equal(vinfo["params"]["delay"][i], info["params"]["delay"])
            else:
                o, _, _term, _trunc, info = e.step(a[i])
                np.testing.assert_array_equal(vinfo["u_applied"][i], info["u_applied"])
            np.testing.assert_array_equal(vobs[i], o)
        done = vterm | vtrunc


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"delay": 2.5}, "whole periods"),
        ({"delay": MAX_DELAY + 1}, "delay"),
        ({"delay": -1}, "delay"),
        ({"noise_angle": -0.1}, "noise_angle"),
        ({"noise_rate": float("nan")}, "noise_rate"),
        ({"quantization": -1}, "quantization"),
        ({"lag": "fast"}, "lag"),
    ],
)
def test_bad_sensing_fields_are_named(fields, message):
    with pytest.raises(ValueError, match=message):
        get_scenario("randomized").override(**fields)
