"""Property tests of ThreeDofArm-v0 (scalar and vector) under arbitrary finite and non-finite actions."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import astsmc_gym  # noqa: F401  (registers ThreeDofArm-v0)
from astsmc_gym.params import N_JOINTS

PRESET_NAMES = ["paper-nominal", "paper-perturbed", "randomized", "ood"]
NUM_ENVS = 3

SETTINGS = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)

# finite voltages, in and far out of range
volts = st.one_of(
    st.floats(-12.0, 12.0, allow_nan=False),
    st.floats(-1e6, 1e6, allow_nan=False),
    st.sampled_from([0.0, -0.0, 10.0, -10.0, 1e6, -1e6, 5e-324, float(np.nextafter(10.0, 11.0))]),
    st.floats(allow_nan=False, allow_infinity=False),  # up to +-1.8e308
)
bad_values = st.sampled_from([float("nan"), float("inf"), -float("inf"), float(np.float64("-nan"))])
seeds = st.integers(0, 2**32 - 1)
# how the action is handed over: float64 array, float32 array or nested Python list
forms = st.sampled_from(["float64", "float32", "list"])
F32_MAX = float(np.finfo(np.float32).max)
scenarios = st.sampled_from(PRESET_NAMES)


@st.composite
def action_sequences(draw, shape: tuple[int, ...], max_len: int = 300) -> np.ndarray:
    """Piecewise-constant sequences of arbitrary finite actions, total length 1..max_len."""
    n_elem = int(np.prod(shape))
    pieces = draw(
        st.lists(
            st.tuples(st.lists(volts, min_size=n_elem, max_size=n_elem), st.integers(1, 60)),
            min_size=1,
            max_size=15,
        )
    )
    seq = [np.asarray(v, dtype=np.float64).reshape(shape) for v, reps in pieces for _ in range(reps)]
    return np.stack(seq[:max_len])


@st.composite
def bad_actions(draw, shape: tuple[int, ...]) -> np.ndarray:
    """An action with at least one NaN or infinite entry, the rest arbitrary finite."""
    n_elem = int(np.prod(shape))
    a = np.asarray(draw(st.lists(volts, min_size=n_elem, max_size=n_elem)), dtype=np.float64)
    where = draw(st.lists(st.integers(0, n_elem - 1), min_size=1, max_size=n_elem, unique=True))
    for i in where:
        a[i] = draw(bad_values)
    return a.reshape(shape)


_ENVS: dict[tuple[str, str, int], object] = {}


@pytest.fixture(scope="module", autouse=True)
def _close_cached_envs():
    yield
    for env in _ENVS.values():
        env.close()
    _ENVS.clear()


def cached_env(scenario: str, vector: bool = False, copy: int = 0):
    """One env per (scenario, kind, copy), reused across examples: every example starts with
    ``reset(seed=...)``, which fully determines the episode, and creating envs is the slow part.
    An env and its twin (copy 1) have different histories before that reset (copy 0 also
    serves the other tests), so the twin comparisons also check that nothing leaks across resets.
    """
    key = (scenario, "vector" if vector else "scalar", copy)
    if key not in _ENVS:
        if vector:
            _ENVS[key] = gymnasium.make_vec("ThreeDofArm-v0", num_envs=NUM_ENVS, scenario=scenario)
        else:
            _ENVS[key] = gymnasium.make("ThreeDofArm-v0", scenario=scenario)
    return _ENVS[key]


def as_form(a: np.ndarray, form: str) -> tuple[object, np.ndarray]:
    """The action in the given form, and its float64 value (float32 clipped to its finite range)."""
    if form == "float32":
        a32 = np.clip(a, -F32_MAX, F32_MAX).astype(np.float32)
        return a32, a32.astype(np.float64)
    if form == "list":
        return a.tolist(), a
    return a, a


def bad_as_float32(bad: np.ndarray) -> np.ndarray:
    """A bad action as float32, keeping its NaN/inf entries and clipping the finite ones."""
    return np.where(np.isfinite(bad), np.clip(bad, -F32_MAX, F32_MAX), bad).astype(np.float32)


def check_obs(obs: np.ndarray, space: gymnasium.Space, shape: tuple[int, ...]) -> None:
    assert isinstance(obs, np.ndarray)
    assert obs.dtype == np.float32
    assert obs.shape == shape
    assert np.all(np.isfinite(obs))
    assert space.contains(obs)


def same_step(r1: tuple, r2: tuple) -> None:
    """Two step results are identical (bitwise for arrays)."""
    obs1, rew1, term1, trunc1, info1 = r1
    obs2, rew2, term2, trunc2, info2 = r2
    assert obs1.tobytes() == obs2.tobytes()
    assert np.asarray(rew1).tobytes() == np.asarray(rew2).tobytes()
    assert np.array_equal(term1, term2) and np.array_equal(trunc1, trunc2)
    assert info1.keys() == info2.keys()
    for k in info1:
        assert np.asarray(info1[k]).tobytes() == np.asarray(info2[k]).tobytes(), k


# ---------------------------------------------------------------------- scalar env
@SETTINGS
@given(seed=seeds, scenario=scenarios, actions=action_sequences((N_JOINTS,)), form=forms)
def test_scalar_env_outputs_are_valid(seed, scenario, actions, form):
    env = cached_env(scenario)
    u_max = env.unwrapped.u_max
    obs, info = env.reset(seed=seed)
    check_obs(obs, env.observation_space, (15,))
    for a64 in actions:
        a, value = as_form(a64, form)
        obs, reward, terminated, truncated, info = env.step(a)
        check_obs(obs, env.observation_space, (15,))
        assert isinstance(reward, float)
        assert np.isfinite(reward) and reward <= 0.0
        u = np.asarray(info["u"])
        assert u.shape == (N_JOINTS,)
        assert np.all(np.abs(u) <= u_max)
        # the applied voltage is the saturated action
        np.testing.assert_array_equal(u, np.clip(value, -u_max, u_max))
        assert np.all(np.isfinite(info["f"])) and np.all(np.isfinite(info["error"]))
        assert info["failure"] == terminated
        if terminated or truncated:
            obs, info = env.reset()
            check_obs(obs, env.observation_space, (15,))


# ---------------------------------------------------------------------- vector env
@SETTINGS
@given(seed=seeds, scenario=scenarios, actions=action_sequences((NUM_ENVS, N_JOINTS)), form=forms)
def test_vector_env_outputs_are_valid(seed, scenario, actions, form):
    envs = cached_env(scenario, vector=True)
    u_max = envs.unwrapped.u_max if hasattr(envs, "unwrapped") else envs.u_max
    obs, info = envs.reset(seed=seed)
    check_obs(obs, envs.observation_space, (NUM_ENVS, 15))
    for a64 in actions:
        a, value = as_form(a64, form)
        obs, reward, terminated, truncated, info = envs.step(a)
        check_obs(obs, envs.observation_space, (NUM_ENVS, 15))
        assert terminated.dtype == truncated.dtype == np.bool_
        reward = np.asarray(reward)
        assert reward.shape == (NUM_ENVS,)
        assert np.all(np.isfinite(reward)) and np.all(reward <= 0.0)
        u = np.asarray(info["u"])
        assert u.shape == (NUM_ENVS, N_JOINTS)
        assert np.all(np.abs(u) <= u_max)
        np.testing.assert_array_equal(u, np.clip(value, -u_max, u_max))
        assert np.all(np.isfinite(info["f"])) and np.all(np.isfinite(info["error"]))


# ---------------------------------------------------------------------- non-finite actions
@SETTINGS
@given(
    seed=seeds,
    scenario=scenarios,
    prefix=action_sequences((N_JOINTS,), max_len=60),
    bad=bad_actions((N_JOINTS,)),
    good=st.lists(volts, min_size=N_JOINTS, max_size=N_JOINTS),
)
def test_scalar_non_finite_action_raises_and_leaves_state(seed, scenario, prefix, bad, good):
    env, twin = cached_env(scenario, copy=0), cached_env(scenario, copy=1)
    env.reset(seed=seed)
    twin.reset(seed=seed)
    for a in prefix:
        same_step(env.step(a), twin.step(a))
    before = env.unwrapped.state
    with pytest.raises(ValueError, match="finite"):
        env.step(bad)
    with pytest.raises(ValueError, match="finite"):
        env.step(bad.tolist())  # as a plain list too
    with pytest.raises(ValueError, match="finite"):
        env.step(bad_as_float32(bad))  # and as float32
    np.testing.assert_array_equal(env.unwrapped.state, before)
    good = np.asarray(good, dtype=np.float64)
    for _ in range(3):
        same_step(env.step(good), twin.step(good))


@SETTINGS
@given(
    seed=seeds,
    scenario=scenarios,
    prefix=action_sequences((NUM_ENVS, N_JOINTS), max_len=60),
    bad=bad_actions((NUM_ENVS, N_JOINTS)),
    good=st.lists(volts, min_size=NUM_ENVS * N_JOINTS, max_size=NUM_ENVS * N_JOINTS),
)
def test_vector_non_finite_action_raises_and_leaves_state(seed, scenario, prefix, bad, good):
    envs, twin = cached_env(scenario, vector=True, copy=0), cached_env(scenario, vector=True, copy=1)
    envs.reset(seed=seed)
    twin.reset(seed=seed)
    for a in prefix:
        same_step(envs.step(a), twin.step(a))
    before = envs.unwrapped.state
    with pytest.raises(ValueError, match="finite"):
        envs.step(bad)
    with pytest.raises(ValueError, match="finite"):
        envs.step(bad_as_float32(bad))
    with pytest.raises(ValueError, match="finite"):
        envs.step(bad.tolist())
    np.testing.assert_array_equal(envs.unwrapped.state, before)
    good = np.asarray(good, dtype=np.float64).reshape(NUM_ENVS, N_JOINTS)
    for _ in range(3):
        same_step(envs.step(good), twin.step(good))


# ---------------------------------------------------------------------- deterministic companions
def test_observations_stay_finite_through_failure():
    """A huge saturation drives the arm out of the envelope: the failure step is still finite."""
    env = gymnasium.make("ThreeDofArm-v0", scenario="ood", u_max=1e30)
    obs, _ = env.reset(seed=0)
    terminated = False
    for _ in range(200):
        obs, reward, terminated, _, info = env.step(np.full(3, 1e30))
        check_obs(obs, env.observation_space, (15,))
        assert np.isfinite(reward) and reward <= 0.0
        if terminated:
            assert info["failure"]
            break
    assert terminated
    env.close()


def test_wrong_shape_action_raises():
    env = gymnasium.make("ThreeDofArm-v0")
    env.reset(seed=0)
    for bad in (np.zeros(2), np.zeros((1, 3)), np.zeros(4), 0.0):
        with pytest.raises(ValueError, match="shape"):
            env.step(bad)
    env.close()
    envs = gymnasium.make_vec("ThreeDofArm-v0", num_envs=NUM_ENVS)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros(3))
    envs.close()
