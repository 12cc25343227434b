"""ThreeDofArmResidual-v0 and the policy that puts a residual agent on the base env."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import astsmc_gym
from astsmc_baselines.residual import astsmc_base
from astsmc_baselines.smc import ASTSMC, KAPPA_RAD
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.residual import (
    OBSERVER_OBS_SIZE,
    RESIDUAL_OBS_SIZE,
    REWARD_TERMS,
    ResidualAgentPolicy,
    ResidualBatch,
    residual_features,
)
from astsmc_gym.residual_env import ThreeDofArmResidualVectorEnv

RID = astsmc_gym.RESIDUAL_ENV_ID


class LinearAgent:
    """A fixed, deterministic stand-in for a trained agent: a = tanh(W x)."""

    def __init__(self, seed: int = 0, scale: float = 0.3, size: int = RESIDUAL_OBS_SIZE) -> None:
        self.w = np.random.default_rng(seed).normal(0, scale, (3, size))

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        x = np.asarray(obs, dtype=np.float64)
        # an elementwise product and sum, not BLAS: its bits do not depend on memory layout
        return np.tanh((x[:, None, :] * self.w[None]).sum(axis=2)).astype(np.float32), None


def episode_traces(env, seed, agent=None, steps=None):
    obs, _ = env.reset(seed=seed)
    errs, us, n = [], [], 0
    while True:
        a = np.zeros(3, np.float32) if agent is None else agent.predict(obs[None])[0][0]
        obs, _, term, trunc, info = env.step(a)
        errs.append(info["error_trace"])
        us.append(info["u_trace"])
        n += 1
        if term or trunc or (steps and n >= steps):
            return np.concatenate(errs)[None], np.concatenate(us)[None]


def test_zero_action_reproduces_the_base_with_its_own_adaptation_gain():
    env = gym.make(RID, scenario="randomized", base_kappa=6e-4)
    err, u = episode_traces(env, seed=3)
    ref = rollout(ASTSMC(kappa=6e-4), "randomized", [3])
    np.testing.assert_array_equal(err, ref.error)
    np.testing.assert_array_equal(u, ref.u)
    assert not np.array_equal(u, rollout(ASTSMC(), "randomized", [3]).u)  # kappa reached the controller


def test_a_loaded_agent_rebuilds_the_base_it_was_trained_on(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    import yaml

    from astsmc_eval.policies import load_residual_agent

    model = sb3.SAC("MlpPolicy", gym.make(RID), policy_kwargs={"net_arch": [8]}, device="cpu")
    model.save(tmp_path / "best_model.zip")
    env_kwargs = {"residual_limit": 5.0, "base_kappa": 6e-4}
    (tmp_path / "config.yml").write_text(yaml.safe_dump({"env_kwargs": env_kwargs}))
    policy = load_residual_agent(tmp_path / "best_model.zip")
    assert policy.limit_v == 5.0
    assert policy.controller.kappa.tolist() == [6e-4] * 3


@pytest.mark.parametrize("scenario", ["randomized", "paper-perturbed", "ood"])
def test_zero_action_reproduces_astsmc_exactly(scenario):
    env = gym.make(RID, scenario=scenario)
    err, u = episode_traces(env, seed=11)
    ref = rollout(ASTSMC(), scenario, [11])
    np.testing.assert_array_equal(err, ref.error)
    np.testing.assert_array_equal(u, ref.u)
    assert metrics.rms(err)[0].tolist() == ref.rms()[0].tolist()


def test_the_agent_acts_on_the_base_env_exactly_as_in_the_residual_env():
    agent = LinearAgent()
    err, u = episode_traces(gym.make(RID, scenario="randomized"), seed=4, agent=agent)
    via_base = rollout(ResidualAgentPolicy(agent, base_factory=astsmc_base), "randomized", [4])
    np.testing.assert_array_equal(err, via_base.error)
    np.testing.assert_array_equal(u, via_base.u)
    assert not np.array_equal(u, rollout(ASTSMC(), "randomized", [4]).u)  # the residual did something


def test_the_agent_with_a_power_map_acts_on_the_base_env_as_in_the_residual_env():
    agent = LinearAgent(seed=1)
    env = gym.make(RID, scenario="randomized", residual_power=2.0)
    err, u = episode_traces(env, seed=4, agent=agent)
    assert err.shape == (1, 10_000, 3)  # the whole episode, no failure
    policy = ResidualAgentPolicy(agent, residual_power=2.0, base_factory=astsmc_base)
    via_base = rollout(policy, "randomized", [4])
    np.testing.assert_array_equal(err, via_base.error)
    np.testing.assert_array_equal(u, via_base.u)
    linear = ResidualAgentPolicy(agent, base_factory=astsmc_base)
    assert not np.array_equal(u, rollout(linear, "randomized", [4]).u)  # the power reached the command


@pytest.mark.parametrize("leak", [1.0, 1000.0])
def test_the_agent_with_the_observer_acts_on_the_base_env_as_in_the_residual_env(leak):
    agent = LinearAgent(seed=2, size=OBSERVER_OBS_SIZE)
    env = gym.make(RID, scenario="randomized", observer=True, obs_noise=(0.01, 0.5), error_leak_s=leak)
    assert env.observation_space.shape == (OBSERVER_OBS_SIZE,)
    err, u = episode_traces(env, seed=8, agent=agent)
    assert err.shape == (1, 10_000, 3)
    policy = ResidualAgentPolicy(agent, observer=True, error_leak_s=leak, base_factory=astsmc_base)
    via_base = rollout(policy, "randomized", [8], obs_noise=(0.01, 0.5))
    np.testing.assert_array_equal(err, via_base.error)
    np.testing.assert_array_equal(u, via_base.u)
    if leak != 1.0:  # the leak reached the observation
        assert not np.array_equal(u, episode_traces(gym.make(RID, observer=True, obs_noise=(0.01, 0.5)), 8, agent)[1])
        return
    blind = LinearAgent(seed=2, size=OBSERVER_OBS_SIZE)
    blind.w[:, RESIDUAL_OBS_SIZE:] = 0.0  # the same agent without the observer's entries
    padded = type("Padded", (), {"predict": lambda _, x, **k: blind.predict(np.pad(x, ((0, 0), (0, 6))))})()
    assert not np.array_equal(
        u, rollout(ResidualAgentPolicy(padded, base_factory=astsmc_base), "randomized", [8], obs_noise=(0.01, 0.5)).u
    )


def observer_batch(scenario: str, seed: int, leak_s: float = 1.0) -> tuple[ResidualBatch, np.ndarray]:
    from astsmc_gym.scenarios import get_scenario

    batch = ResidualBatch(1, 1e-3, 10.0, (0.0, 0.0), observer=True, error_leak_s=leak_s, base_factory=astsmc_base)
    episode = get_scenario(scenario).sample(np.random.default_rng(seed), 1e-3)
    feats, _ = batch.load(np.array([0]), [episode], [0], [10_000])
    return batch, feats


@pytest.mark.parametrize("leak_s", [1.0, 0.05, 1e6])
def test_observer_integrates_the_error_leakily(leak_s):
    batch, feats = observer_batch("randomized", 5, leak_s)
    assert feats.shape == (1, OBSERVER_OBS_SIZE)
    assert feats[0, RESIDUAL_OBS_SIZE:].tolist() == [0.0] * 6  # nothing seen yet
    errors = [batch.step(np.full((1, 3), 0.2)).extra["error_trace"][0] for _ in range(50)]
    leak, integral = np.exp(-1e-3 / leak_s), np.zeros(3)  # the time constant [s]
    for e in np.concatenate(errors):  # each error held over its 1 ms period [deg s]
        integral = leak * integral + 1e-3 * e
    assert np.abs(integral).min() > 0.05
    np.testing.assert_allclose(batch.features()[0, 33:36] * 5.0, integral, rtol=1e-5)


def test_observer_estimates_what_the_nominal_model_misses():
    # paper-perturbed: theta_dd = a u + 1.15 b_pert theta_d + c theta, so the nominal model misses
    # (1.15 b_pert - b_nom) theta_d; over a window the mean of theta_d is exactly the angle's change
    # over the window's length, and the estimate [V] is the missed acceleration over a
    from astsmc_gym.params import B_NOMINAL, B_PERTURBED, A

    batch, _ = observer_batch("paper-perturbed", 0)
    compared = []
    for _ in range(100):
        theta0 = batch.true_state()[0, 0]
        res = batch.step(np.zeros((1, 3)))
        if np.abs(res.extra["u_trace"]).max() >= 10.0:
            continue  # a saturated period: the estimate also holds the command's lost part
        mean_rate = (batch.true_state()[0, 0] - theta0) / 0.01
        expected = (1.15 * B_PERTURBED - B_NOMINAL) * mean_rate / A
        compared.append((res.obs[0, 36:39], expected))
    got, expected = (np.array(x) for x in zip(*compared, strict=True))
    assert len(compared) > 50 and np.abs(expected).max() > 0.3  # volts: not a trivial comparison
    np.testing.assert_allclose(got, expected, atol=0.02 * np.abs(expected).max())


def test_power_map_keeps_the_range_and_sign_and_shrinks_small_actions():
    env = gym.make(RID, scenario="paper-nominal", residual_limit=4.0, residual_power=2.0, rate_penalty=1.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, -0.5, 0.1], dtype=np.float32))
    np.testing.assert_allclose(info["residual"], [4.0, -1.0, 0.04], rtol=1e-6)
    _, r2, _, _, info2 = env.step(np.array([1.0, -0.5, -0.1], dtype=np.float32))
    # the penalty counts the residual's change in units of the limit: |(-0.01) - 0.01| / 3 joints
    base = np.mean([-np.mean((e / 10.0) ** 2) for e in (*info2["error_trace"][1:], info2["error"])])
    assert r2 == pytest.approx(base - 1.0 * 0.02 / 3, rel=1e-6)


def test_residual_is_added_before_saturation_and_held_over_the_decision():
    env = gym.make(RID, scenario="paper-nominal", residual_limit=2.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, -0.5, 5.0], dtype=np.float32))  # 5.0 is clipped to 1
    np.testing.assert_array_equal(info["residual"], [2.0, -1.0, 2.0])
    assert info["u_trace"].shape == (10, 3)
    np.testing.assert_allclose(info["u"], np.clip(info["u_base"] + info["residual"], -10, 10))


def test_pure_rl_variant_applies_the_action_alone():
    env = gym.make(RID, scenario="paper-nominal", base=False)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.5, 0.0, -1.0], dtype=np.float32))
    np.testing.assert_array_equal(info["u_base"], 0.0)
    np.testing.assert_array_equal(info["u_trace"], np.tile([5.0, 0.0, -10.0], (10, 1)))  # limit = u_max


def test_reward_is_the_mean_base_reward_over_the_decision_minus_the_rate_penalty():
    env = gym.make(RID, scenario="randomized", rate_penalty=0.5)
    env.reset(seed=2)
    a = np.array([0.2, -0.4, 0.6], dtype=np.float32)
    _, r, _, _, info = env.step(a)
    base = -np.mean((info["error_trace"][1:] / 10.0) ** 2)  # periods' rewards use the errors after each period
    expected = (base * 9 - np.mean((info["error"] / 10.0) ** 2)) / 10 - 0.5 * np.mean(np.abs(a.astype(np.float64)))
    assert r == pytest.approx(expected, rel=1e-12)


def test_the_l1_term_adds_the_mean_absolute_error_over_the_decision():
    plain, shaped = gym.make(RID, rate_penalty=0.5), gym.make(RID, rate_penalty=0.5, error_l1_weight=0.3)
    plain.reset(seed=2)
    shaped.reset(seed=2)
    a = np.array([0.2, -0.4, 0.6], dtype=np.float32)
    _, r0, _, _, info = plain.step(a)
    _, r1, _, _, info1 = shaped.step(a)
    np.testing.assert_array_equal(info["error_trace"], info1["error_trace"])  # the same motion
    after = np.concatenate((info["error_trace"][1:], info["error"][None]))  # the errors after each period
    assert r1 - r0 == pytest.approx(-0.3 * np.mean(np.abs(after) / 10.0), rel=1e-9)
    assert r1 < r0


def test_the_command_term_charges_the_whole_commands_total_variation_as_the_metric_counts_it():
    """Over an episode the term adds up to w / limit * mean_i sum_k |u_i[k] - u_i[k-1]| with
    u the applied command (the base's moves included), which is metrics.tv_rate times the
    duration: the same motion as without the term, only the reward differs.
    """
    w, limit = 0.7, 3.0
    agent = LinearAgent(seed=4, scale=0.5)
    plain = gym.make(RID, scenario="realistic", residual_limit=limit, rate_penalty=0.5, max_episode_steps=120)
    charged = gym.make(
        RID, scenario="realistic", residual_limit=limit, rate_penalty=0.5, command_rate_penalty=w, max_episode_steps=120
    )
    runs = []
    for env in (plain, charged):
        obs, _ = env.reset(seed=5)
        rewards, us, done = [], [], False
        while not done:
            obs, r, term, trunc, info = env.step(agent.predict(obs[None])[0][0])
            rewards.append(r)
            us.append(info["u_trace"])
            done = term or trunc
        runs.append((np.array(rewards), np.concatenate(us)))
    (r0, u0), (r1, u1) = runs
    np.testing.assert_array_equal(u0, u1)  # the term changes the reward only
    per_decision = r0 - r1
    assert (per_decision >= 0).all() and per_decision[1:].min() > 0
    duration = u0.shape[0] * 1e-3  # [s]
    tv = metrics.tv_rate(u0[None], 1e-3)[0]  # [V/s] per joint
    assert per_decision.sum() == pytest.approx(w / limit * np.mean(tv * duration), rel=1e-9)
    # decision by decision: the step from the last decision's final period counts in the next
    moved = np.abs(np.diff(u0, axis=0, prepend=u0[:1])).reshape(-1, 10, 3).sum(axis=1).mean(axis=1)
    np.testing.assert_allclose(per_decision, w / limit * moved, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("scenario", ["realistic", "paper-nominal"])
def test_the_reward_terms_add_up_to_the_reward_and_asking_for_them_changes_nothing(scenario):
    """On paper-nominal the pure-RL push fails the episode: the held error is in the terms too."""
    kwargs = {"rate_penalty": 2.0, "error_l1_weight": 0.3, "command_rate_penalty": 0.5, "residual_limit": 10.0}
    if scenario == "paper-nominal":
        kwargs["base"] = False
    out = []
    for terms in (False, True):
        env = ThreeDofArmResidualVectorEnv(num_envs=3, scenario=scenario, base_factory=astsmc_base, **kwargs)
        env.report(reward_terms=terms)
        env.reset(seed=[4, 5, 6])
        rng = np.random.default_rng(2)
        steps = []
        for _ in range(400 if scenario == "paper-nominal" else 40):
            push = np.ones((3, 3)) if scenario == "paper-nominal" else rng.uniform(-1, 1, (3, 3))
            _, r, term, _, info = env.step(push.astype(np.float32))
            steps.append((r.copy(), {k: info[k].copy() for k in info if k.startswith("reward_")}, term.copy()))
        out.append(steps)
    failed = False
    for (r0, none, _), (r1, parts, term) in zip(*out, strict=True):
        np.testing.assert_array_equal(r0, r1)
        assert not none and sorted(parts) == ["reward_command", "reward_error", "reward_l1", "reward_rate"]
        np.testing.assert_allclose(sum(parts.values()), r1, rtol=1e-12, atol=1e-15)
        assert (parts["reward_command"] <= 0).all() and (parts["reward_l1"] <= 0).all()
        failed |= bool(term.any())
    assert failed == (scenario == "paper-nominal")


def test_the_single_env_reports_each_joints_share_and_the_terms_for_its_one_episode():
    env = gym.make(RID, scenario="realistic", rate_penalty=2.0, error_l1_weight=0.3, command_rate_penalty=0.5)
    env.unwrapped.report(joint_rewards=True, reward_terms=True)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(5):
        _, r, _, _, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        assert info["joint_reward"].shape == (3,) and info["joint_error_reward"].shape == (3,)
        assert np.isclose(info["joint_reward"].mean(), r, rtol=1e-12, atol=1e-15)
        assert np.isclose(sum(float(info[f"reward_{k}"]) for k in REWARD_TERMS), r, rtol=1e-12, atol=1e-15)
    env.unwrapped.report()
    _, _, _, _, info = env.step(np.zeros(3, dtype=np.float32))
    assert not any(k.startswith(("reward_", "joint_")) for k in info)


def test_a_zero_command_term_is_the_reward_without_it_bit_for_bit():
    a = np.array([0.2, -0.4, 0.6], dtype=np.float32)
    rewards = []
    for kwargs in ({}, {"command_rate_penalty": 0.0}):
        env = gym.make(RID, scenario="randomized", rate_penalty=0.5, **kwargs)
        env.reset(seed=2)
        rewards.append([env.step(a * k)[1] for k in (1.0, -0.5, 0.25)])
    assert rewards[0] == rewards[1]


def test_failing_never_pays():
    class Push:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.ones((len(obs), 3), dtype=np.float32), None

    env = gym.make(RID, scenario="paper-nominal", base=False)
    env.reset(seed=0)
    total, term = 0.0, False
    while not term:
        _, r, term, trunc, info = env.step(np.ones(3, dtype=np.float32))
        total += r
        assert not trunc
    assert info["failure"]
    # the held error (over 700 deg) for the rest of 10 s costs far more than standing still (-1000)
    assert total < -1000 * 10
    del Push


def test_features_layout_and_scaling():
    obs = np.zeros((1, 15), dtype=np.float32)
    obs[0, 0:3] = 10.0  # reference 10 deg, arm at 0
    f = residual_features(
        obs, np.zeros((1, 3)), np.full((1, 3), -150.0), np.ones((1, 3)), np.full((1, 3), 0.5), ASTSMC().slope
    )
    np.testing.assert_allclose(f[0, 0:3], 1.0)  # e / 10 deg
    np.testing.assert_allclose(f[0, 6:9], 10.0 / 45.0)
    np.testing.assert_allclose(f[0, 18:21], 20.0 / 100.0)  # s = e_d + 2 e
    np.testing.assert_allclose(f[0, 24:27], -0.5)
    np.testing.assert_allclose(f[0, 27:33], [0.1, 0.1, 0.1, 0.5, 0.5, 0.5])


@pytest.mark.parametrize("kwargs", [{}, {"base": False}])
def test_checkers_are_clean(kwargs):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(gym.make(RID, **kwargs).unwrapped, skip_render_check=True)
        sb3_checker.check_env(gym.make(RID, **kwargs))
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("decision_period", [1, 5, 10, 20])
def test_registered_episodes_last_the_scenarios_duration_at_any_decision_period(decision_period):
    """gym.make and make_vec give 10 s episodes whatever the decision period (no fixed step limit)."""
    assert gym.spec(RID).max_episode_steps is None
    env = gym.make(RID, decision_period=decision_period)
    venv = gym.make_vec(RID, num_envs=2, decision_period=decision_period)
    env.reset(seed=3)
    venv.reset(seed=[3, 4])
    steps, done = 0, False
    while not done:
        _, _, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
        _, _, vterm, vtrunc, _ = venv.step(np.zeros((2, 3), dtype=np.float32))
        steps += 1
        done = term or trunc
        assert bool(vterm[0] or vtrunc[0]) == done
    assert not term
    assert steps == round(10.0 / (0.001 * decision_period))
    assert info["time"] == pytest.approx(10.0)


def test_vector_env_equals_scalar_env_and_counts_decisions():
    venv = gym.make_vec(RID, num_envs=3)
    obs, _ = venv.reset(seed=[5, 6, 7])
    envs = [gym.make(RID) for _ in range(3)]
    for i, e in enumerate(envs):
        np.testing.assert_array_equal(obs[i], e.reset(seed=5 + i)[0])
    agent = LinearAgent(1)
    for _ in range(30):
        act = agent.predict(obs)[0]
        obs, rew, *_ = venv.step(act)
        for i, e in enumerate(envs):
            o, r, *_ = e.step(act[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"decision_period": 0}, "decision_period"),
        ({"residual_limit": -1.0}, "residual_limit"),
        ({"residual_power": 0.5}, "residual_power"),
        ({"residual_power": float("nan")}, "residual_power"),
        ({"base": "yes"}, "base"),
        ({"observer": 1}, "observer"),
        ({"error_l1_weight": -0.1}, "error_l1_weight"),
        ({"command_rate_penalty": -0.1}, "command_rate_penalty"),
        ({"command_rate_penalty": float("inf")}, "command_rate_penalty"),
        ({"command_rate_penalty": True}, "command_rate_penalty"),
        ({"observer": True, "error_leak_s": 0.0}, "error_leak_s: expected a time constant in"),
        ({"observer": True, "error_leak_s": float("nan")}, "error_leak_s"),
        ({"observer": True, "error_leak_s": 1e7}, "error_leak_s"),
        ({"error_leak_s": 5.0}, "error_leak_s: 5.0 s sets the observer's integral, but observer is False"),
        ({"rate_penalty": float("nan")}, "rate_penalty"),
        ({"base_kappa": -2.0}, "base_kappa"),
        ({"base_kappa": "fast"}, "base_kappa"),
    ],
)
def test_bad_arguments_raise_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(RID, **kwargs)


def test_decision_period_must_divide_the_episode():
    env = gym.make(RID, decision_period=7)
    with pytest.raises(ValueError, match="decision_period"):
        env.reset(seed=0)


def test_bad_actions_raise_value_error():
    env = gym.make(RID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.unwrapped.step(np.array([np.nan, 0.0, 0.0]))


@pytest.mark.slow
def test_residual_probe_prints_its_table(capsys):
    from astsmc_eval.analysis.residual_probe import main

    main(["--episodes", "1"])
    out = capsys.readouterr().out
    assert out.count("RMS") == 1 and out.count("oracle residual") == 24 and "ASTSMC (kappa 0)" in out
    assert "ASTSMC (kappa 0.0002)" in out  # the adaptation channel's b = -1 at R = 1e4


@pytest.mark.slow
def test_residual_probe_scores_a_suite_with_its_sensing(capsys):
    from astsmc_eval.analysis.residual_probe import main
    from astsmc_eval.policies import make_policy
    from astsmc_gym.suites import get_suite

    suite = get_suite("realistic-validation").head(1)
    pid = rollout(make_policy("pid-tuned", suite="realistic-test"), suite.scenario, suite.seeds, **suite.env_settings)
    assert main(["--suite", "realistic-validation", "--episodes", "1", "--target", "pid-tuned"]) == 0
    target_row = next(line for line in capsys.readouterr().out.splitlines() if "the oracle's target" in line)
    assert f"{float(metrics.rms_score(pid.error).mean()):.3f}" in target_row


def test_residual_probe_refuses_test_seeds_and_a_bad_range(capsys):
    from astsmc_eval.analysis.residual_probe import main

    for argv, message in (
        (["--suite", "realistic-test"], "seed 4000000 is not a validation seed"),
        (["--adaptation-range", "0.5"], "expected a finite number >= 1, got '0.5'"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1


def test_oracle_residual_bounds():
    """With no room it is ASTSMC; with all the room, decided every period, it is its target."""
    from astsmc_eval.analysis.residual_probe import OracleResidual
    from astsmc_eval.policies import make_policy

    seeds = [900_000, 900_001]
    none = rollout(OracleResidual(make_policy("pid-conservative"), 0.0), "randomized", seeds)
    np.testing.assert_array_equal(none.error, rollout(ASTSMC(), "randomized", seeds).error)
    full = rollout(OracleResidual(make_policy("pid-conservative"), 1e9, decision_period=1), "randomized", seeds)
    target = rollout(make_policy("pid-conservative"), "randomized", seeds)
    np.testing.assert_allclose(full.rms(), target.rms(), rtol=1e-6)


def test_the_adaptation_is_what_stops_the_oracle():
    """The finding of docs/residual-rl.md, on 4 validation episodes: the oracle residual (PID's command, held
    10 ms, 10 V) makes ASTSMC worse with Table 1's kappa and better with a slow adaptation.
    """
    from astsmc_eval.analysis.residual_probe import OracleResidual
    from astsmc_eval.policies import make_policy

    seeds = list(range(900_000, 900_004))

    def score(policy):
        return float(metrics.rms_score(rollout(policy, "randomized", seeds).error).mean())

    astsmc = score(ASTSMC())
    assert score(OracleResidual(make_policy("pid-conservative"), 10.0, kappa=2.0)) > astsmc
    assert score(OracleResidual(make_policy("pid-conservative"), 10.0, kappa=KAPPA_RAD)) < 0.7 * astsmc
