"""ThreeDofArm-v0 and its vector env: API, checkers, determinism, equality, bad input."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import astsmc_gym
from astsmc_gym.env import ThreeDofArmEnv
from astsmc_gym.params import U_MAX
from astsmc_gym.vector_env import ThreeDofArmVectorEnv

ENV_ID = astsmc_gym.ENV_ID
NORMALISE_NOTE = "normalized"  # SB3's (and gymnasium's) advice to use a [-1, 1] action space


def rollout(env: gym.Env, seed: int, steps: int, actions_seed: int = 0):
    rng = np.random.default_rng(actions_seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info)]
    for _ in range(steps):
        out.append(env.step(rng.uniform(-12, 12, 3).astype(np.float32)))
    return out


def assert_same(a, b):
    assert len(a) == len(b)
    for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(a, b, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2 and te1 == te2 and tr1 == tr2
        assert i1.keys() == i2.keys()
        for k in i1:
            if isinstance(i1[k], dict):  # info["params"]
                assert i1[k].keys() == i2[k].keys()
                for name in i1[k]:
                    np.testing.assert_array_equal(i1[k][name], i2[k][name])
            else:
                np.testing.assert_array_equal(i1[k], i2[k])


# ---------------------------------------------------------------- registration and checkers
def test_registered_with_time_limit_and_vector_entry_point():
    spec = gym.spec(ENV_ID)
    assert spec.max_episode_steps == 10_000
    assert spec.vector_entry_point is not None
    env = gym.make(ENV_ID)
    assert isinstance(env.unwrapped, ThreeDofArmEnv)
    venv = gym.make_vec(ENV_ID, num_envs=3)
    assert isinstance(venv.unwrapped, ThreeDofArmVectorEnv)
    assert venv.unwrapped.max_episode_steps == 10_000


def test_make_with_module_prefix_in_a_fresh_interpreter():
    code = (
        "import gymnasium as gym, sys\n"
        "env = gym.make('astsmc_gym:ThreeDofArm-v0')\n"
        "obs, _ = env.reset(seed=1)\n"
        "assert obs.shape == (15,), obs.shape\n"
        "print('ok')\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("ok")


@pytest.mark.parametrize("scenario", sorted(astsmc_gym.PRESETS))
def test_gymnasium_check_env_only_warns_about_action_normalisation(scenario):
    env = gym.make(ENV_ID, scenario=scenario).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env, skip_render_check=True)
    others = [str(w.message) for w in caught if NORMALISE_NOTE not in str(w.message)]
    assert others == []


def test_stable_baselines3_check_env_only_warns_about_action_normalisation():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(gym.make(ENV_ID), warn=True)
    messages = [str(w.message) for w in caught]
    assert all(NORMALISE_NOTE in m for m in messages), messages


# ---------------------------------------------------------------- spaces, info, episode end
def test_spaces_and_info():
    env = gym.make(ENV_ID)
    assert env.action_space == gym.spaces.Box(-U_MAX, U_MAX, (3,), np.float32)
    assert env.observation_space.shape == (15,) and env.observation_space.dtype == np.float32
    obs, info = env.reset(seed=3)
    assert set(info) == {"time", "error", "u", "f", "b", "failure", "params", "reference_kind"}
    np.testing.assert_array_equal(info["params"]["b"], info["b"])
    obs2, reward, _term, _trunc, info2 = env.step(np.array([20.0, -20.0, 1.0], dtype=np.float32))
    assert set(info2) == {"time", "error", "u", "f", "b", "failure"}
    np.testing.assert_array_equal(info2["u"], [U_MAX, -U_MAX, 1.0])  # saturated, not an error
    assert info2["time"] == pytest.approx(1e-3)
    np.testing.assert_array_equal(info2["b"], info["b"])
    state = env.unwrapped.state
    np.testing.assert_allclose(info2["error"], obs2[0:3] - state[0], atol=1e-5)
    assert reward == pytest.approx(-np.mean((info2["error"] / 10.0) ** 2))
    assert obs2 is not obs and not np.shares_memory(obs, obs2)


def test_observation_layout_is_reference_then_true_state():
    env = gym.make(ENV_ID, scenario="paper-nominal")
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[0:3], [10.0, 10.0, 10.0])  # 10 deg step at t = 0
    np.testing.assert_array_equal(obs[3:15], np.zeros(12))  # step derivatives, at rest at 0
    obs, *_ = env.step(np.ones(3, dtype=np.float32))
    state = env.unwrapped.state
    np.testing.assert_allclose(obs[9:15], state.ravel().astype(np.float32))
    assert np.all(obs[12:15] > 0)  # a positive voltage accelerates every joint


def test_time_limit_truncates_after_10000_periods():
    env = gym.make(ENV_ID, scenario="paper-nominal")
    env.reset(seed=0)
    a = np.zeros(3, dtype=np.float32)
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(a)
        steps += 1
        assert not term
        if trunc or steps > 10_000:
            break
    assert steps == 10_000 and info["time"] == pytest.approx(10.0)


def test_leaving_the_envelope_terminates_as_failure():
    env = gym.make(ENV_ID, scenario="paper-nominal")
    env.reset(seed=0)
    full = np.full(3, U_MAX, dtype=np.float32)
    for _ in range(10_000):
        obs, _, term, trunc, info = env.step(full)
        if term or trunc:
            break
    assert term and info["failure"]
    assert np.isfinite(obs).all() and np.max(np.abs(env.unwrapped.state[0])) > 720.0


def test_failed_non_finite_state_never_reaches_the_observation():
    env = gym.make(ENV_ID, scenario="paper-nominal").unwrapped
    env.reset(seed=0)
    env._batch.state[0, 0, 1] = np.nan  # a state gone bad (e.g. a user's unstable plant)
    obs, _, term, _, info = env.step(np.zeros(3, dtype=np.float32))
    assert term and info["failure"]
    assert np.isfinite(obs).all() and env.observation_space.contains(obs)


# ---------------------------------------------------------------- determinism and pickling
@pytest.mark.parametrize("scenario", sorted(astsmc_gym.PRESETS))
def test_same_seed_gives_bit_identical_rollouts(scenario):
    a = rollout(gym.make(ENV_ID, scenario=scenario), seed=42, steps=500)
    b = rollout(gym.make(ENV_ID, scenario=scenario), seed=42, steps=500)
    assert_same(a, b)


def test_different_seeds_give_different_plants_and_references():
    env = gym.make(ENV_ID)
    seen_b, seen_ref = set(), set()
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        seen_b.add(tuple(info["b"]))
        seen_ref.add(tuple(obs[:3]))
    assert len(seen_b) == 20 and len(seen_ref) == 20


def test_reset_without_seed_continues_the_stream():
    env = gym.make(ENV_ID)
    _, i1 = env.reset(seed=5)
    _, i2 = env.reset()
    env2 = gym.make(ENV_ID)
    env2.reset(seed=5)
    _, i3 = env2.reset()
    assert not np.array_equal(i1["b"], i2["b"])
    np.testing.assert_array_equal(i2["b"], i3["b"])


def test_env_pickles_and_the_copy_continues_identically():
    env = gym.make(ENV_ID)
    env.reset(seed=9)
    for _ in range(100):
        env.step(np.full(3, 0.5, dtype=np.float32))
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(300):
        a = np.array([1.0, -2.0, 0.5], dtype=np.float32)
        r1, r2 = env.step(a), twin.step(a)
        np.testing.assert_array_equal(r1[0], r2[0])
        assert r1[1] == r2[1]


def test_measurement_noise_is_seeded_and_leaves_the_reward_alone():
    clean = rollout(gym.make(ENV_ID), seed=4, steps=50)
    noisy = rollout(gym.make(ENV_ID, obs_noise=(0.1, 1.0)), seed=4, steps=50)
    noisy2 = rollout(gym.make(ENV_ID, obs_noise=(0.1, 1.0)), seed=4, steps=50)
    assert_same(noisy, noisy2)
    diff = np.array([n[0] - c[0] for n, c in zip(noisy, clean, strict=True)])
    np.testing.assert_array_equal(diff[:, :9], 0.0)  # the reference is exact
    assert 0.05 < diff[:, 9:12].std() < 0.2 and 0.5 < diff[:, 12:15].std() < 2.0
    assert [n[1] for n in noisy] == [c[1] for c in clean]


# ---------------------------------------------------------------- vector env
@pytest.mark.parametrize("scenario", ["randomized", "ood", {"base": "randomized", "reference": {"kind": "sine"}}])
def test_vector_env_equals_scalar_envs_through_autoreset(scenario):
    n, steps, limit = 4, 1500, 600
    seeds = [100, 7, 3, 55]
    venv = gym.make_vec(ENV_ID, num_envs=n, scenario=scenario, max_episode_steps=limit)
    envs = [gym.make(ENV_ID, scenario=scenario, max_episode_steps=limit) for _ in range(n)]
    vobs, vinfo = venv.reset(seed=seeds)
    for i, e in enumerate(envs):
        o, info = e.reset(seed=seeds[i])
        np.testing.assert_array_equal(vobs[i], o)
        np.testing.assert_array_equal(vinfo["b"][i], info["b"])
    rng = np.random.default_rng(1)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(steps):
        act = rng.uniform(-12, 12, (n, 3)).astype(np.float32)
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(act)
        for i, e in enumerate(envs):
            if done[i]:  # NEXT_STEP autoreset: this step returns the first obs of the new episode
                o, info = e.reset()
                r, term, trunc = 0.0, False, False
                resets += 1
            else:
                o, r, term, trunc, info = e.step(act[i])
            np.testing.assert_array_equal(vobs[i], o)
            assert vrew[i] == r and vterm[i] == term and vtrunc[i] == trunc
            np.testing.assert_array_equal(vinfo["error"][i], info["error"])
            np.testing.assert_array_equal(vinfo["f"][i], info["f"])
        done = vterm | vtrunc
    assert resets >= n  # every sub-env went through an autoreset


def test_vector_env_seed_int_means_seed_plus_index():
    venv = gym.make_vec(ENV_ID, num_envs=3)
    obs, _ = venv.reset(seed=10)
    for i in range(3):
        o, _ = gym.make(ENV_ID).reset(seed=10 + i)
        np.testing.assert_array_equal(obs[i], o)


def test_vector_env_reset_mask_resets_only_the_masked_envs():
    venv = gym.make_vec(ENV_ID, num_envs=3)
    venv.reset(seed=0)
    for _ in range(10):
        obs, *_ = venv.step(np.ones((3, 3), dtype=np.float32))
    obs2, info = venv.reset(options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(obs2[[0, 2]], obs[[0, 2]])
    assert info["time"][1] == 0.0 and info["time"][0] == pytest.approx(0.01)
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.array([True, False])})


def test_vector_env_infos_are_not_mutated_later():
    venv = gym.make_vec(ENV_ID, num_envs=2, max_episode_steps=3)
    _, info0 = venv.reset(seed=0)
    b0 = info0["b"].copy()
    for _ in range(5):  # through an autoreset
        _, _, _, _, info = venv.step(np.zeros((2, 3), dtype=np.float32))
    np.testing.assert_array_equal(info0["b"], b0)
    assert not np.array_equal(info["b"], b0)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.array([np.nan, 0.0, 0.0]), "finite"),
        (np.array([0.0, np.inf, 0.0]), "finite"),
        (np.array([0.0, 0.0, -np.inf]), "finite"),
        (np.zeros(2), r"shape \(3,\)"),
        (np.zeros((1, 3)), r"shape \(3,\)"),
        ("volts", "action"),
    ],
)
def test_bad_actions_raise_value_error(action, match):
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.unwrapped.step(action)


def test_bad_vector_actions_raise_value_error():
    venv = gym.make_vec(ENV_ID, num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        venv.step(np.zeros((3, 3)))
    bad = np.zeros((2, 3))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        venv.step(bad)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"scenario": "nope"}, "valid scenarios are"),
        ({"dt": 0.0}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"u_max": -1.0}, "u_max"),
        ({"obs_noise": -0.1}, "obs_noise"),
        ({"obs_noise": (0.1, 0.2, 0.3)}, "obs_noise"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"scenario": {"bogus": 1}}, "unknown key"),
    ],
)
def test_bad_constructor_arguments_raise_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ThreeDofArmEnv(**kwargs)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"bogus": 1}, r"unknown key\(s\) \['bogus'\]; valid keys are"),
        ({"b": [-1.0, -2.0]}, "b: expected"),
        ({"b": [1.0, -2.0, -3.0]}, r"b \[1/s\]"),
        ({"reference": {"kind": "square"}}, "reference.kind"),
        ({"scenario": "nope"}, "valid scenarios are"),
        ("paper-nominal", "options: expected a mapping"),
    ],
)
def test_bad_reset_options_raise_value_error(options, match):
    env = gym.make(ENV_ID)
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def test_reset_options_override_one_episode_only():
    env = gym.make(ENV_ID)
    _, info = env.reset(seed=0, options={"b": [-20.0, -150.0, -150.0]})
    np.testing.assert_array_equal(info["b"], [-20.0, -150.0, -150.0])
    obs, info = env.reset(seed=0, options={"scenario": "paper-perturbed"})
    np.testing.assert_array_equal(info["b"], astsmc_gym.B_PERTURBED)
    np.testing.assert_array_equal(obs[:3], [10.0, 10.0, 10.0])
    _, info = env.reset(seed=0)
    assert np.all(info["b"] != astsmc_gym.B_PERTURBED)  # back to the env's scenario


def test_episode_length_follows_the_scenario_duration():
    env = gym.make(ENV_ID, scenario={"base": "paper-nominal", "duration": 0.5}, dt=2e-3)
    env.reset(seed=0)
    steps, trunc = 0, False
    while not trunc:
        _, _, _, trunc, info = env.step(np.zeros(3, dtype=np.float32))
        steps += 1
    assert steps == 250 and info["time"] == pytest.approx(0.5)
    venv = gym.make_vec(ENV_ID, num_envs=2, scenario={"base": "paper-nominal", "duration": 0.5}, dt=2e-3)
    venv.reset(seed=0)
    for k in range(250):
        _, _, _, trunc, _ = venv.step(np.zeros((2, 3), dtype=np.float32))
        assert trunc.all() == (k == 249)
