"""The paper's STSMC and ASTSMC: the control law, the paper's findings, the API."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import astsmc_gym
from astsmc_baselines.smc import ASTSMC, STSMC
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.params import B_NOMINAL, B_PERTURBED, A, C


@pytest.fixture(scope="module")
def paper_runs():
    """One recorded episode of each controller on each paper scenario (explicit Euler)."""
    return {
        (scen, name): rollout(ctrl, scen, [0], record=True)
        for scen in ("paper-nominal", "paper-perturbed")
        for name, ctrl in (("STSMC", STSMC()), ("ASTSMC", ASTSMC()))
    }


def test_defaults_are_table_1():
    st, ad = STSMC(), ASTSMC()
    np.testing.assert_array_equal(st.slope, [1.5, 1.5, 1.5])
    np.testing.assert_array_equal(st.k, [15, 150, 350])
    np.testing.assert_array_equal(st.h, [15, 100, 100])
    np.testing.assert_array_equal(st.kappa, [0, 0, 0])
    np.testing.assert_array_equal(ad.slope, [2, 2, 2])
    np.testing.assert_array_equal(ad.k, [25, 150, 350])
    np.testing.assert_array_equal(ad.h, [25, 100, 100])
    np.testing.assert_array_equal(ad.kappa, [2, 2, 2])
    np.testing.assert_array_equal(ad.b0, B_NOMINAL)


def test_one_period_of_the_control_law_by_hand():
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 5, (4, 15))
    ctrl = ASTSMC()
    z0 = rng.normal(0, 3, (4, 3))
    b0 = np.tile(B_NOMINAL, (4, 1)) + rng.normal(0, 10, (4, 3))
    u, (z1, b1) = ctrl.predict(obs, state=(z0, b0))
    ref, ref_d, ref_dd, th, th_d = (obs[:, 3 * i : 3 * i + 3] for i in range(5))
    n, mu, eta, kappa, dt = 2.0, np.array([25, 150, 350.0]), np.array([25, 100, 100.0]), 2.0, 1e-3
    e, e_d = ref - th, ref_d - th_d
    s = e_d + n * e
    expected = (ref_dd - b0 * th_d - C * th + n * e_d + mu * np.sqrt(np.abs(s)) * np.sign(s) + z0) / A
    np.testing.assert_allclose(u, expected.astype(np.float32), rtol=1e-6)
    np.testing.assert_allclose(z1, z0 + dt * eta * np.sign(s))
    np.testing.assert_allclose(b1, b0 - dt * kappa * th_d * s)
    np.testing.assert_allclose(ctrl.last["s"], s)


def entry_time(s: np.ndarray, bound: float, dt: float = 1e-3) -> np.ndarray:
    """Per joint, the time [s] after which |s| stays below ``bound`` (inf if it ends above)."""
    out = np.empty(s.shape[1])
    for j in range(s.shape[1]):
        above = np.flatnonzero(np.abs(s[:, j]) >= bound)
        out[j] = 0.0 if above.size == 0 else (np.inf if above[-1] == len(s) - 1 else (above[-1] + 1) * dt)
    return out


@pytest.mark.parametrize("name", ["STSMC", "ASTSMC"])
def test_nominal_sliding_variable_converges_and_the_error_settles(paper_runs, name):
    r = paper_runs[("paper-nominal", name)]
    s = r.internals["s"][0]  # (K, 3) [deg/s]
    # joints 1-2: |s| < 1e-2 deg/s reached within the first second and kept to the end
    assert np.all(entry_time(s, 1e-2)[:2] < 1.0)
    # joint 3 (k = 350) chatters in the explicit Euler discretisation at 1 kHz, in a band of
    # the order of (k tau)^2 / 4 = 0.03 deg/s; the implicit form removes it (test below)
    assert entry_time(s, 1e-2)[2] == np.inf and entry_time(s, 0.05)[2] < 0.1
    assert np.all(np.abs(r.error[0, -1000:]) < 0.02)  # [deg] settled


@pytest.mark.parametrize("cls", [STSMC, ASTSMC])
def test_implicit_discretisation_reaches_the_surface_on_every_joint(cls):
    r = rollout(cls(discretization="implicit"), "paper-nominal", [0], record=True)
    s = r.internals["s"][0]
    assert np.all(entry_time(s, 1e-2) < 1.5)
    assert np.all(np.abs(s[6000:]) < 1e-4)


@pytest.mark.parametrize("cls", [STSMC, ASTSMC])
def test_implicit_removes_discretisation_chattering_at_10_ms(cls):
    dt = 0.01
    tv = {}
    for disc in ("euler", "implicit"):
        r = rollout(cls(discretization=disc, dt=dt), "paper-nominal", [0], dt=dt)
        assert not r.failed.any()
        tv[disc] = metrics.tv_rate(r.u, dt)[0]  # [V/s] per joint
    assert np.all(tv["implicit"] < tv["euler"])
    assert tv["implicit"][2] < 0.05 * tv["euler"][2]  # joint 3, where the explicit form chatters most


def test_paper_findings_perturbed_astsmc_beats_stsmc_on_all_joints(paper_runs):
    ad = paper_runs[("paper-perturbed", "ASTSMC")].rms()[0]
    st = paper_runs[("paper-perturbed", "STSMC")].rms()[0]
    assert np.all(ad < st)


def test_paper_findings_nominal_astsmc_beats_stsmc_on_joints_2_and_3(paper_runs):
    ad = paper_runs[("paper-nominal", "ASTSMC")].rms()[0]
    st = paper_runs[("paper-nominal", "STSMC")].rms()[0]
    assert ad[1] < st[1] and ad[2] < st[2]


def test_b_hat_moves_toward_the_true_b_under_persistent_excitation():
    """paper-perturbed's f = 0.15 b theta_d is viscous: the plant's velocity coefficient is
    b (1 + rho), and that is what the adaptation can identify."""
    r = rollout(
        ASTSMC(),
        "paper-perturbed",
        [0],
        record=True,
        overrides={"reference": {"kind": "sine", "amplitude": 20.0, "frequency": 0.5}, "duration": 20.0},
    )
    true_b = B_PERTURBED * 1.15
    start = np.abs(B_NOMINAL - true_b)
    end = np.abs(r.internals["b_hat"][0, -1] - true_b)
    assert np.all(end < 0.5 * start)
    assert np.all(end[1:] < 0.02 * start[1:])  # joints 2, 3 within 2 % of the initial error


def test_batched_equals_one_at_a_time():
    seeds = [3, 14, 15]
    batch = rollout(ASTSMC(), "randomized", seeds, overrides={"duration": 2.0})
    for i, s in enumerate(seeds):
        one = rollout(ASTSMC(), "randomized", [s], overrides={"duration": 2.0})
        np.testing.assert_array_equal(batch.error[i], one.error[0])
        np.testing.assert_array_equal(batch.u[i], one.u[0])


def test_state_passing_and_kept_state_are_equivalent_and_episode_start_resets_rows():
    env = gym.make_vec(astsmc_gym.ENV_ID, num_envs=2, scenario="paper-perturbed")
    obs, _ = env.reset(seed=0)
    kept, passed = ASTSMC(), ASTSMC()
    state = None
    for _ in range(50):
        a1, _ = kept.predict(obs)
        a2, state = passed.predict(obs, state=state)
        np.testing.assert_array_equal(a1, a2)
        obs, *_ = env.step(a1)
    _, (z, b_hat) = passed.predict(obs, state=state, episode_start=np.array([True, False]))
    fresh_z, fresh_b = ASTSMC().initial_state(1)
    # the reset row continues from the initial state, the other from its own
    z_ref, b_ref = ASTSMC().predict(obs[:1], state=(fresh_z, fresh_b))[1]
    np.testing.assert_array_equal(z[0], z_ref[0])
    np.testing.assert_array_equal(b_hat[0], b_ref[0])
    assert not np.array_equal(b_hat[1], b_ref[0])


def test_single_observation_gives_a_single_action():
    obs, _ = gym.make(astsmc_gym.ENV_ID, scenario="paper-nominal").reset(seed=0)
    action, state = STSMC().predict(obs)
    assert action.shape == (3,) and action.dtype == np.float32 and state[0].shape == (1, 3)


@pytest.mark.parametrize("cls", [STSMC, ASTSMC])
def test_stable_baselines3_evaluate_policy_runs(cls):
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    steps = 2000

    def make():
        return Monitor(gym.make(astsmc_gym.ENV_ID, scenario="paper-nominal", max_episode_steps=steps))

    mean, std = evaluate_policy(cls(), DummyVecEnv([make, make]), n_eval_episodes=2, deterministic=True)
    # standing still at a 10 deg error costs -1 per period; tracking costs much less
    assert sb3 is not None and -0.3 * steps < mean < 0.0
    assert std == 0.0  # the same deterministic episode in both sub-envs


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"m": -1.0}, "m"),
        ({"k": [15.0, 150.0]}, "k"),
        ({"h": [15.0, np.nan, 100.0]}, "h"),
        ({"k": 0.0}, "k"),
        ({"h": "big"}, "h"),
    ],
)
def test_bad_stsmc_gains_raise_value_error_naming_the_gain(kwargs, name):
    with pytest.raises(ValueError, match=rf"gain {name}\b"):
        STSMC(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n": np.inf}, "gain n"),
        ({"mu": [-1.0, 1.0, 1.0]}, "gain mu"),
        ({"eta": np.zeros((3, 3))}, "gain eta"),
        ({"kappa": -2.0}, "gain kappa"),
        ({"discretization": "rk4"}, "discretization"),
        ({"dt": 0.0}, "dt"),
        ({"b0": [1.0, np.nan, 2.0]}, "b0"),
    ],
)
def test_bad_astsmc_arguments_raise_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ASTSMC(**kwargs)


def test_bad_observations_raise_value_error():
    with pytest.raises(ValueError, match="observation"):
        ASTSMC().predict(np.zeros((2, 14)))
    bad = np.zeros(15)
    bad[3] = np.nan
    with pytest.raises(ValueError, match="observation"):
        ASTSMC().predict(bad)
