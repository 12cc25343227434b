"""The classical reference policies: PID, boundary-layer SMC and the zero floor."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import astsmc_gym  # noqa: F401  (registers ThreeDofArm-v0)
from astsmc_baselines.classical import (
    PID,
    PID_BANDWIDTH,
    BoundaryLayerSMC,
    ZeroPolicy,
    pid_bandwidth,
    pid_gains,
)
from astsmc_baselines.smc import ASTSMC
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.params import B_NOMINAL, A

POLICIES = [PID, BoundaryLayerSMC, ZeroPolicy]


def random_observations(rng: np.random.Generator, n: int) -> np.ndarray:
    """n distinct observations with errors large enough that the PID saturates on some rows."""
    ref = rng.uniform(-40, 40, (n, 3))
    ref_d = rng.uniform(-20, 20, (n, 3))
    ref_dd = rng.uniform(-50, 50, (n, 3))
    theta = ref + rng.uniform(-15, 15, (n, 3))
    theta_d = rng.uniform(-30, 30, (n, 3))
    return np.hstack([ref, ref_d, ref_dd, theta, theta_d]).astype(np.float32)


# ---------------------------------------------------------------------------- batching
@pytest.mark.parametrize("cls", POLICIES)
def test_batched_equals_one_at_a_time(cls):
    rng = np.random.default_rng(0)
    n, periods = 5, 4
    obs_seq = [random_observations(rng, n) for _ in range(periods)]
    batched = cls()
    singles = [cls() for _ in range(n)]
    state, single_states = None, [None] * n
    for k, obs in enumerate(obs_seq):
        start = np.full(n, k == 0)
        action, state = batched.predict(obs, state=state, episode_start=start)
        assert action.shape == (n, 3) and action.dtype == np.float32
        for i in range(n):
            a_i, single_states[i] = singles[i].predict(obs[i], state=single_states[i], episode_start=start[i : i + 1])
            assert a_i.shape == (3,)
            np.testing.assert_array_equal(action[i], a_i)
            for s_b, s_i in zip(state, single_states[i], strict=True):
                np.testing.assert_array_equal(s_b[i], s_i[0])
            for key, val in singles[i].last.items():
                np.testing.assert_array_equal(batched.last[key][i], val[0])


@pytest.mark.parametrize("cls", POLICIES)
def test_episode_start_resets_only_its_rows(cls):
    rng = np.random.default_rng(1)
    n = 5
    warm = [random_observations(rng, n) for _ in range(3)]
    obs = random_observations(rng, n)
    mask = np.array([False, True, False, True, False])

    def warmed():
        p = cls()
        st = None
        for o in warm:
            _, st = p.predict(o, state=st)
        return p, st

    p, st = warmed()
    a_masked, st_masked = p.predict(obs, state=st, episode_start=mask)
    p, st = warmed()
    a_cont, st_cont = p.predict(obs, state=st, episode_start=np.zeros(n, dtype=bool))
    a_fresh, st_fresh = cls().predict(obs)  # every row from its initial state

    np.testing.assert_array_equal(a_masked[mask], a_fresh[mask])
    np.testing.assert_array_equal(a_masked[~mask], a_cont[~mask])
    for sm, sc, sf in zip(st_masked, st_cont, st_fresh, strict=True):
        np.testing.assert_array_equal(sm[mask], sf[mask])
        np.testing.assert_array_equal(sm[~mask], sc[~mask])
    if cls is PID:
        (integral,) = st
        assert np.all(integral != 0), "the warm-up must have charged every integrator"
        assert not np.array_equal(a_cont[mask], a_fresh[mask]), "the reset must matter on the masked rows"
        # the state passed in is not modified in place
        _, st2 = warmed()
        np.testing.assert_array_equal(st2[0], integral)
    else:
        assert st_masked == ()


@pytest.mark.parametrize("cls", POLICIES)
def test_last_holds_u(cls):
    p = cls()
    obs = random_observations(np.random.default_rng(2), 5)
    action, _ = p.predict(obs)
    assert p.last["u"].shape == (5, 3)
    np.testing.assert_array_equal(action, p.last["u"].astype(np.float32))
    if cls is PID:
        assert np.any(np.abs(p.last["u_unsat"]) > p.u_max), "some rows saturate"
        np.testing.assert_array_equal(p.last["u"], np.clip(p.last["u_unsat"], -p.u_max, p.u_max))
    if cls is BoundaryLayerSMC:
        assert p.last["s"].shape == (5, 3)


# ---------------------------------------------------------------------------- SB3
@pytest.mark.parametrize("cls", POLICIES)
def test_sb3_evaluate_policy(cls):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make():
        return Monitor(gym.make("ThreeDofArm-v0", scenario="paper-nominal", max_episode_steps=2000))

    venv = DummyVecEnv([make, make])
    mean, std = evaluate_policy(cls(), venv, n_eval_episodes=2, deterministic=True)
    venv.close()
    assert np.isfinite(mean) and np.isfinite(std)
    if cls is ZeroPolicy:  # the arm stays at 0: reward -(10/10)^2 every period
        assert mean == pytest.approx(-2000.0)
    else:
        assert -2000.0 < mean < 0.0


# ---------------------------------------------------------------------------- PID
def test_pid_defaults_are_the_documented_design():
    bound = pid_bandwidth(10.0, 0.9 * 10.0)
    np.testing.assert_allclose(bound, [10.247, 8.337, 55.615], atol=1e-3)
    np.testing.assert_array_equal(PID_BANDWIDTH, np.floor(bound))
    default, designed = PID(), PID.from_bandwidth(PID_BANDWIDTH)
    for g in ("kp", "ki", "kd"):
        np.testing.assert_array_equal(getattr(default, g), getattr(designed, g))
    np.testing.assert_allclose(default.kp, [0.8571, 0.8671, 0.8802], atol=1e-4)
    np.testing.assert_allclose(default.ki, [2.857, 3.360, 16.137], atol=1e-3)
    np.testing.assert_allclose(default.kd, [0.04, 0.0, 0.002134], atol=1e-6)
    # the closed-loop poles of the nominal model are where the design puts them
    for i in range(3):
        nb = -B_NOMINAL[i]
        poly = [1.0, nb + A[i] * default.kd[i], A[i] * default.kp[i], A[i] * default.ki[i]]
        w = PID_BANDWIDTH[i]
        want = sorted([-w, -w, -max(w, nb - 2 * w)])
        np.testing.assert_allclose(sorted(np.roots(poly).real), want, rtol=1e-5, atol=1e-3)
        np.testing.assert_allclose(np.roots(poly).imag, 0.0, atol=1e-3 * w)
    # at the bound the step's initial command is 0.9 u_max
    np.testing.assert_allclose(pid_gains(bound)["kp"] * 10.0, 9.0)


def test_pid_tracks_a_step_without_steady_state_error():
    for scenario in ("paper-nominal", "paper-perturbed"):
        r = rollout(PID(), scenario, [0], record=True)
        last_second = r.error[0, -round(1.0 / r.dt) :]
        assert np.abs(last_second).max() < 0.01, scenario
        assert not r.failed.any()
        assert np.abs(r.u).max() < 10.0, "the 10 deg step does not saturate"


def test_pid_anti_windup_reduces_overshoot():
    overshoot = {}
    for aw in (True, False):
        r = rollout(PID(anti_windup=aw), "paper-nominal", [0], record=True, overrides={"reference": {"target": 60.0}})
        assert np.abs(r.internals["u_unsat"]).max() > 10.0, "the 60 deg step saturates"
        overshoot[aw] = r.theta[0].max(axis=0) - 60.0
    assert np.all(overshoot[True] < overshoot[False]), overshoot
    assert np.all(overshoot[True] < 5.0) and np.all(overshoot[False] > 25.0), overshoot


def test_pid_output_saturates_inside_the_controller():
    p = PID(u_max=2.0)
    obs = np.zeros(15, dtype=np.float32)
    obs[0:3] = 50.0  # 50 deg error
    action, _ = p.predict(obs)
    np.testing.assert_array_equal(action, [2.0, 2.0, 2.0])
    assert np.all(p.last["u_unsat"] > 2.0)


# ---------------------------------------------------------------------------- SMC
def test_smc_reaches_the_boundary_layer():
    p = BoundaryLayerSMC()
    r = rollout(p, "paper-nominal", [0], record=True)
    s = r.internals["s"][0]
    inside = np.abs(s) < p.phi
    assert inside.any(axis=0).all(), "every joint reaches the layer"
    assert not inside[0].any(), "s(0) = lam * 10 deg is outside the layer"


def test_smc_chatters_more_than_astsmc():
    """Total variation of u [V/s] on paper-perturbed. With the default gains (seed 0):
    SMC (0.30, 1102, 437) against ASTSMC (1.55, 4.04, 4.02): far more on joints 2 and 3,
    whose layer is thinner than tau K / 2 and so chatters period by period; less on joint 1,
    whose layer loop is stable (see BoundaryLayerSMC's docstring)."""
    tv = {}
    for policy in (BoundaryLayerSMC(), ASTSMC()):
        r = rollout(policy, "paper-perturbed", [0])
        tv[policy.name] = metrics.tv_rate(r.u, r.dt)[0]
    assert tv["smc"].mean() > 10 * tv["astsmc"].mean(), tv
    assert np.all(tv["smc"][1:] > 10 * tv["astsmc"][1:]), tv
    assert tv["smc"][0] < tv["astsmc"][0], tv  # the documented exception


# ---------------------------------------------------------------------------- zero
def test_zero_policy_is_the_floor():
    p = ZeroPolicy()
    r = rollout(p, "paper-nominal", [0, 1], record=True)
    np.testing.assert_array_equal(r.u, 0.0)
    np.testing.assert_array_equal(r.theta, 0.0)  # the arm does not move
    np.testing.assert_allclose(r.rms(), 10.0)
    action, state = p.predict(random_observations(np.random.default_rng(3), 5))
    np.testing.assert_array_equal(action, 0.0)
    assert state == ()


# ---------------------------------------------------------------------------- bad gains
@pytest.mark.parametrize(
    ("cls", "gain", "value"),
    [
        (PID, "kp", -1.0),
        (PID, "kp", 0.0),
        (PID, "ki", float("nan")),
        (PID, "ki", -0.5),
        (PID, "kd", [1.0, 2.0]),
        (PID, "kd", -1e-3),
        (PID, "u_max", 0.0),
        (PID, "u_max", float("inf")),
        (BoundaryLayerSMC, "lam", -1.5),
        (BoundaryLayerSMC, "K", float("nan")),
        (BoundaryLayerSMC, "K", [[1.0, 2.0, 3.0]]),
        (BoundaryLayerSMC, "phi", 0.0),
        (BoundaryLayerSMC, "phi", "wide"),
    ],
)
def test_bad_gains_raise_naming_the_gain(cls, gain, value):
    with pytest.raises(ValueError, match=rf"\b{gain}\b"):
        cls(**{gain: value})


def test_bad_anti_windup_flag():
    with pytest.raises(ValueError, match="anti_windup"):
        PID(anti_windup="yes")


def test_zero_gains_allowed_where_documented():
    PID(ki=0.0, kd=0.0)  # a P controller
    with pytest.raises(ValueError, match="bandwidth"):
        pid_gains(-1.0)
