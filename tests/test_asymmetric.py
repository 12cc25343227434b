"""The asymmetric actor-critic: the critic reads each episode's privileged features, the
actor and every model a run hands out never do.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import torch as th

from astsmc_baselines.residual import make_residual_vector_env
from astsmc_eval.models import load_sb3_policy
from astsmc_gym.params import B_NOMINAL, A
from astsmc_gym.privileged import PRIVILEGED_FEATURES, PRIVILEGED_NAMES, check_privileged_names, privileged_features
from astsmc_train.algorithms import ResidualSAC
from astsmc_train.asymmetric import AsymmetricSACPolicy, actor_only, evaluated_model
from astsmc_train.cli import main
from astsmc_train.vec_env import NativeVecEnv, PerJointVecEnv


def actor_actions(model, obs: np.ndarray) -> np.ndarray:
    """The deterministic actions of ``model``'s actor on ``obs`` ``(batch, entries)``, in [-1, 1]."""
    with th.no_grad():
        return model.actor(th.as_tensor(obs, dtype=th.float32), deterministic=True).numpy()


def nominal_params(n: int) -> dict[str, np.ndarray]:
    ones = np.ones((n, 3))
    return {
        "a": A * ones,
        "b": B_NOMINAL * ones,
        "rho": 0.0 * ones,
        "vibration_amp": 0.0 * ones,
        "vibration_freq": 5.0 * ones,
        "vibration_phase": np.pi / 2 * ones,
        "friction": A * 0.025 * ones,
        "noise_angle": 0.02 * ones,
        "noise_rate": 0.0 * ones,
        "quantization": 0.0 * ones,
        "delay": 2.0 * ones,
        "lag": 3.0 * ones,
    }


def test_privileged_features_scale_the_parameters_as_documented():
    params = nominal_params(2)
    params["a"] = params["a"] * np.exp(0.2)  # a 22 % larger input gain: one unit
    f = privileged_features(params, np.array([0.0, 5.0]))
    assert f.shape == (2, 3, PRIVILEGED_FEATURES) and f.dtype == np.float32
    col = dict(zip(PRIVILEGED_NAMES, np.moveaxis(f, -1, 0), strict=True))
    np.testing.assert_allclose(col["a"], 1.0, rtol=1e-6)
    np.testing.assert_allclose(col["b"], 0.0, atol=1e-7)  # the nominal b
    np.testing.assert_allclose(col["friction"], 1.0, rtol=1e-6)  # 0.025 V of friction
    np.testing.assert_allclose(col["sin_vibration_phase"], 1.0, rtol=1e-6)
    np.testing.assert_allclose(col["delay"], 1.0)
    np.testing.assert_allclose(col["lag"], 1.0)
    np.testing.assert_allclose(col["time"], [[0.0] * 3, [0.5] * 3])  # t / 10 s
    huge = {**params, "vibration_amp": params["vibration_amp"] + 1e9}
    assert privileged_features(huge, np.zeros(2)).max() == 10.0  # clipped as the observation
    chosen = privileged_features(params, np.array([0.0, 5.0]), ["time", "a"])  # in the table's order
    assert chosen.tobytes() == f[..., [0, PRIVILEGED_FEATURES - 1]].tobytes()
    for bad, why in ((["a", "a"], "a name repeated"), ([], "none given"), (["mass"], "unknown 'mass'")):
        with pytest.raises(ValueError, match=why):
            check_privileged_names(bad)
    with pytest.raises(ValueError, match="vibration_amp: expected shape"):
        privileged_features({**params, "vibration_amp": np.zeros(3)}, np.zeros(2))
    with pytest.raises(ValueError, match=r"missing \['lag'\]"):
        privileged_features({k: v for k, v in params.items() if k != "lag"}, np.zeros(2))


def make_env(per_joint: bool, privileged: bool, n: int = 3):
    venv = make_residual_vector_env(num_envs=n, scenario="realistic", decision_period=50, residual_limit=10.0)
    env = PerJointVecEnv(venv, privileged=privileged) if per_joint else NativeVecEnv(venv, privileged=privileged)
    env.seed(5)
    return env


@pytest.mark.parametrize("per_joint", [False, True])
def test_the_training_env_appends_each_episodes_truth_after_the_observation(per_joint):
    """The privileged env's leading entries are the plain env's bit for bit; the rest are the
    features of the episode (and joint) the sub-env is in, the ended episode's in its
    terminal observation, the next one's after the reset.
    """
    plain, priv = make_env(per_joint, False), make_env(per_joint, True)
    assert priv.actor_entries == plain.observation_space.shape[0] == (14 if per_joint else 33)
    extra = PRIVILEGED_FEATURES * (1 if per_joint else 3)
    assert priv.observation_space.shape == (priv.actor_entries + extra,)
    o1, o2 = plain.reset(), priv.reset()
    k = priv.actor_entries
    assert o2[:, :k].tobytes() == o1.tobytes()

    def expected(params, time):
        f = privileged_features(params, time)
        return f.reshape(-1, PRIVILEGED_FEATURES) if per_joint else f.reshape(len(f), -1)

    first = {key: v.copy() for key, v in priv.venv.episode_params.items()}
    np.testing.assert_array_equal(o2[:, k:], expected(first, np.zeros(3)))
    assert len({round(float(x), 6) for x in first["a"][:, 0]}) == 3  # the realistic preset draws a per episode
    action = np.zeros((priv.num_envs, *priv.action_space.shape), np.float32)
    steps = 0
    while True:
        (p1, _, d1, i1), (p2, _, d2, i2) = plain.step(action), priv.step(action)
        steps += 1
        assert p2[:, :k].tobytes() == p1.tobytes() and (d1 == d2).all()
        if d2.any():
            break
        np.testing.assert_array_equal(p2[:, k:], expected(first, np.full(3, steps * 0.05)))
    assert (i2[0]["terminal_observation"][k:] == expected(first, np.full(3, 10.0))[0]).all()  # the ended one's
    assert i2[0]["terminal_observation"][:k].tobytes() == i1[0]["terminal_observation"].tobytes()
    np.testing.assert_array_equal(p2[:, k:], expected(priv.venv.episode_params, np.zeros(3)))  # the next ones'
    assert not np.array_equal(priv.venv.episode_params["a"], first["a"])


def test_the_critic_reads_only_the_entries_chosen():
    venv = make_residual_vector_env(num_envs=2, scenario="realistic", decision_period=50, residual_limit=10.0)
    env = PerJointVecEnv(venv, privileged=True, privileged_names=["b", "a"])
    full = make_env(True, True, n=2)
    assert env.observation_space.shape == (14 + 2,)
    env.seed(5)
    obs, reference = env.reset(), full.reset()
    assert obs.tobytes() == reference[:, : 14 + 2].tobytes()  # a and b: the table's first two


def small_model(env, seed: int = 0) -> ResidualSAC:
    kwargs = {"actor_entries": env.actor_entries, "net_arch": [16, 16]}
    return ResidualSAC(
        AsymmetricSACPolicy,
        env,
        policy_kwargs=kwargs,
        learning_starts=12,
        buffer_size=500,
        batch_size=16,
        seed=seed,
        device="cpu",
    )


def test_the_critics_privileged_inputs_never_reach_the_actor_or_the_exported_policy(tmp_path):
    """After training, the actor's actions and their gradient do not depend on the privileged
    entries; the critics' do. The exported model takes the observation alone (its input has
    no room for the rest), acts bit for bit as the actor, and loads as data.
    """
    env = make_env(True, True, n=2)
    model = small_model(env)
    model.learn(120)
    obs = th.as_tensor(env.reset())
    k = env.actor_entries
    scrambled = obs.clone()
    scrambled[:, k:] = th.as_tensor(np.random.default_rng(1).uniform(-10, 10, (len(obs), obs.shape[1] - k)))
    assert actor_actions(model, obs.numpy()).tobytes() == actor_actions(model, scrambled.numpy()).tobytes()
    x = obs.clone().requires_grad_(True)
    model.actor(x, deterministic=True).sum().backward()
    assert th.all(x.grad[:, k:] == 0) and th.any(x.grad[:, :k] != 0)
    a = th.zeros((len(obs), 1))
    q, q_scrambled = model.critic(obs, a)[0], model.critic(scrambled, a)[0]
    assert not th.equal(q, q_scrambled)  # the critic does read them
    export = evaluated_model(model)
    assert export.observation_space.shape == (k,) and export.policy.actor.latent_pi[0].in_features == k
    assert actor_actions(export, obs[:, :k].numpy()).tobytes() == actor_actions(model, obs.numpy()).tobytes()
    with pytest.raises(ValueError):
        export.predict(obs.numpy(), deterministic=True)  # a privileged observation does not fit
    export.save(tmp_path / "m.zip")
    loaded = load_sb3_policy(tmp_path / "m.zip")
    assert loaded.observation_space.shape == (k,)
    assert (
        loaded.predict(obs[:, :k].numpy(), deterministic=True)[0].tobytes()
        == export.predict(obs[:, :k].numpy(), deterministic=True)[0].tobytes()
    )


def test_exporting_leaves_the_training_runs_random_state_alone():
    env = make_env(True, True, n=1)
    model = small_model(env)
    before = th.get_rng_state()
    first, second = actor_only(model), actor_only(model)
    assert th.equal(th.get_rng_state(), before)
    for p, q in zip(first.policy.parameters(), second.policy.parameters(), strict=True):
        assert th.equal(p, q)  # the same export, critics included, every time
    plain = ResidualSAC("MlpPolicy", make_env(True, False, n=1), device="cpu")
    assert evaluated_model(plain) is plain
    with pytest.raises(ValueError, match="expected a SAC with AsymmetricSACPolicy"):
        actor_only(plain)


@pytest.mark.slow
def test_a_privileged_critic_run_hands_out_observation_only_models(tmp_path):
    """``privileged_critic: true``: validation scores the export, the run's models take the
    observation alone, its checkpoints keep the whole model for resuming.
    """
    from astsmc_eval.policies import load_residual_agent

    cfg = tmp_path / "c.yml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "learning_starts": 120,
                "eval_freq": 240,
                "checkpoint_freq": 240,
                "eval_episodes": 2,
                "n_envs": 4,
                "batch_size": 32,
                "policy_kwargs": {"net_arch": [16, 16]},
                "privileged_critic": True,
            }
        )
    )
    out = tmp_path / "run"
    assert main(["--algo", "sac", "--timesteps", "480", "--out", str(out), "--config", str(cfg), "--no-progress"]) == 0
    for name in ("best_model.zip", "final_model.zip"):
        model = load_sb3_policy(out / name)
        assert model.observation_space.shape == (14,)
        assert all(p.shape[-1] != 28 for p in model.policy.state_dict().values() if p.ndim == 2)
    import zipfile

    with zipfile.ZipFile(sorted((out / "checkpoints").glob("model_*_steps.zip"))[-1]) as z:
        weights = th.load(z.open("policy.pth"), weights_only=True)
    assert weights["critic.qf0.0.weight"].shape[1] == 14 + PRIVILEGED_FEATURES + 1  # obs, privileged, action
    assert weights["actor.latent_pi.0.weight"].shape[1] == 14
    agent = load_residual_agent(out / "best_model.zip")
    assert agent.agent.predict(np.zeros((2, 33), np.float32))[0].shape == (2, 3)


@pytest.mark.parametrize(
    ("algo", "extra", "message"),
    [
        ("td3", {}, "the asymmetric critic is for SAC, not TD3"),
        ("sac", {"policy_kwargs": {"share_features_extractor": True}}, "cannot share the critics' features extractor"),
        ("sac", {"privileged_critic": "yes"}, "privileged_critic"),
        ("sac", {"privileged_entries": ["a", "lag", "mass"]}, "privileged_entries: unknown 'mass'"),
        ("sac", {"privileged_critic": False, "privileged_entries": ["a"]}, "need privileged_critic: true"),
    ],
)
def test_bad_privileged_critic_configs_are_one_line_errors(tmp_path, capsys, algo, extra, message):
    cfg = tmp_path / "c.yml"
    cfg.write_text(yaml.safe_dump({"privileged_critic": True, **extra}))
    out = tmp_path / "run"
    assert main(["--algo", algo, "--out", str(out), "--config", str(cfg), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
