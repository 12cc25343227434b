"""The limit and classical rows: the oracle (true plant, privileged parameters) and the
disturbance-observer servo on the nominal model; the tracking and realistic scenarios.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from astsmc_baselines.classical import PID
from astsmc_baselines.dob import DOBServo
from astsmc_baselines.oracle import OracleServo
from astsmc_baselines.smc import ASTSMC
from astsmc_gym import ENV_ID, metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.params import B_NOMINAL
from astsmc_gym.references import ReferenceMix
from astsmc_gym.scenarios import get_scenario
from astsmc_gym.suites import SUITES, VALIDATION_TWINS, check_training_seeds, get_suite, load_suite


def score(policy, scenario, seeds, **settings):
    r = rollout(policy, scenario, seeds, **settings)
    return float(metrics.rms_score(r.error).mean()), float(metrics.tv_rate(r.u, r.dt).mean())


def test_only_a_privileged_policy_is_given_the_episodes_parameters():
    seen = []

    class Spy(ASTSMC):
        def set_episode_params(self, rows, params):
            seen.append(params)

    rollout(Spy(), "randomized", [1, 2])
    assert seen == []  # not privileged: never called
    Spy.privileged = True
    rollout(Spy(), "randomized", [1, 2])
    assert len(seen) == 1 and seen[0]["b"].shape == (2, 3)


def test_the_oracle_refuses_to_act_without_the_parameters():
    with pytest.raises(ValueError, match="set_episode_params"):
        OracleServo().predict(np.zeros(15, dtype=np.float32))


def test_the_oracle_tracks_a_smooth_reference_almost_exactly_with_ideal_sensing():
    short = get_scenario("tracking").override(duration=4.0)
    rms, _ = score(OracleServo(), short, [920000, 920001, 920002, 920003])
    assert rms < 1e-3  # deg: the exact model and the exact zero-order-hold inverse
    assert rms < 0.1 * score(PID.from_bandwidth([40, 32, 220], feedforward=True), short, [920000, 920001])[0]


def test_the_oracles_predictor_compensates_a_known_delay():
    scen = get_scenario("tracking").override(delay=2, duration=4.0)
    seeds = [920010, 920011, 920012]
    with_predictor = score(OracleServo(), scen, seeds)[0]

    class Unaware(OracleServo):  # the same oracle, told there is no delay
        def set_episode_params(self, rows, params):
            super().set_episode_params(rows, {**params, "delay": np.zeros_like(params["delay"])})

    assert with_predictor < 0.01 and with_predictor < 0.2 * score(Unaware(), scen, seeds)[0]


@pytest.mark.slow
@pytest.mark.parametrize("suite", ["randomized-validation", "tracking-validation", "realistic-validation"])
def test_the_oracle_is_at_or_below_the_classical_rows_within_budget(suite):
    s = get_suite(suite).head(12)
    oracle, oracle_tv = score(OracleServo(), s.scenario, s.seeds, **s.env_settings)
    assert oracle_tv <= s.tv_budget
    for rival in (ASTSMC(), PID(), PID(feedforward=True), DOBServo(), PID.from_bandwidth([40, 32, 220])):
        rms, tv = score(rival, s.scenario, s.seeds, **s.env_settings)
        if tv <= s.tv_budget:
            assert oracle <= rms + 1e-3, (type(rival).__name__, rms, oracle)


def test_the_disturbance_observer_estimates_what_the_nominal_model_misses():
    """On a sine reference the estimate d_hat follows the true lumped disturbance
    d = (b - b_nom) theta_d + f (b and f from the env's info), after its transient.
    """
    env = gym.make(
        ENV_ID, scenario={"base": "tracking", "reference": {"kind": "sine", "amplitude": 10, "frequency": 0.3}}
    )
    obs, info = env.reset(seed=5)
    dob, state, start = DOBServo(), None, True
    est, true = [], []
    for _ in range(3000):
        u, state = dob.predict(obs, state, episode_start=np.array([start]))
        start = False
        est.append(dob.last["d_hat"][0].copy())
        true.append((info["b"] - B_NOMINAL) * env.unwrapped.state[1] + info["f"])
        obs, _, _, _, info = env.step(u)
    est, true = np.array(est[1000:]), np.array(true[1000:])
    rel = np.sqrt(np.mean((est - true) ** 2, axis=0)) / np.sqrt(np.mean(true**2, axis=0))
    assert np.all(rel < 0.2), rel


def test_the_dob_beats_the_conservative_pid_on_tracking():
    seeds = list(range(920020, 920026))
    assert score(DOBServo(), "tracking", seeds)[0] < 0.5 * score(PID(), "tracking", seeds)[0]


def test_reference_mixtures_draw_each_kind():
    scen = get_scenario("realistic")
    assert isinstance(scen.reference, ReferenceMix) and len(scen.reference.specs) == 3
    kinds = {scen.sample(np.random.default_rng(s), 1e-3).reference.move_steps > 0 for s in range(40)}
    assert kinds == {True, False}  # min-jerk moves and the others
    again = scen.override(reference={"hold": {"low": 3.0, "high": 4.0}})  # a field over a mixture: every spec
    assert all(float(s.hold.low.min()) == 3.0 for s in again.reference.specs)


def test_the_tracking_references_are_within_the_actuators_reach():
    """Every joint of every tracking-validation episode: the reference's peak rate needs at
    most 9.5 V on joint 1 at its most damped b (1 + rho) of the randomized ranges.
    """
    s = get_suite("tracking-validation")
    r = rollout(ASTSMC(), s.scenario, s.seeds[:30], record=True)
    rate = np.abs(np.diff(r.theta_ref, axis=1)).max(axis=(0, 1)) / r.dt
    assert rate.max() < 40.0
    assert 69.0 * rate[0] / 350.0 < 9.5


def test_the_new_suites_have_validation_twins_and_budgets():
    for name in SUITES:
        suite = get_suite(name)
        assert suite.tv_budget is not None and suite.budget_reason
        if name in VALIDATION_TWINS:
            twin = load_suite(VALIDATION_TWINS[name])
            check_training_seeds(twin.seeds, "validation seeds")
            assert twin.episodes == 100 and twin.scenario == suite.scenario and twin.tv_budget == suite.tv_budget


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SUITES))
def test_each_budget_is_three_times_astsmcs_tv_on_the_validation_twin_rounded_up(name):
    twin = load_suite(VALIDATION_TWINS[name]) if name in VALIDATION_TWINS else get_suite(name)
    _, tv = score(ASTSMC(), twin.scenario, twin.seeds, **twin.env_settings)
    assert get_suite(name).tv_budget == np.ceil(3.0 * tv)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("dt: -1", "dt"),
        ("u_max: 0", "u_max"),
        ("obs_noise: [0.1, -1]", "obs_noise"),
        ("tv_budget: 30", "tv_budget"),
        ("tv_budget: {max: 30}", "tv_budget"),
        ("tv_budget: {max: -3, reason: why}", "tv_budget.max"),
        ("tv_budget: {max: 30, reason: ''}", "tv_budget.reason"),
    ],
)
def test_suite_env_settings_and_budgets_are_validated(text, message, tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(f"name: s\nscenario: randomized\nseeds: [900000]\n{text}\n")
    with pytest.raises(ValueError, match=message):
        load_suite(p)


def test_suite_env_settings_reach_the_rollout(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("name: s\nscenario: paper-nominal\nseeds: [900000]\ndt: 0.002\nu_max: 5\nobs_noise: [0.05, 0.5]\n")
    s = load_suite(p)
    assert s.env_settings == {"dt": 0.002, "u_max": 5.0, "obs_noise": (0.05, 0.5)}
    r = rollout(PID(dt=0.002), s.scenario, s.seeds, **s.env_settings)
    assert r.error.shape[1] == 5000 and np.abs(r.u).max() <= 5.0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["randomized-test", "ood", "tracking-test", "realistic-test"])
def test_a_gain_choice_a_user_finds_in_minutes_does_not_beat_the_tuned_pid(name):
    """4x the conservative PID's bandwidths, with and without feed-forward: over the budget, or
    not better than pid-tuned on the suite's episodes (paired 95 % interval).
    """
    from astsmc_eval.policies import make_policy

    s = get_suite(name)
    r = rollout(make_policy("pid-tuned", suite=name), s.scenario, s.seeds, **s.env_settings)
    tuned = metrics.rms_score(r.error)
    for ff in (False, True):
        quick = rollout(PID.from_bandwidth([40, 32, 220], feedforward=ff), s.scenario, s.seeds, **s.env_settings)
        if metrics.tv_rate(quick.u, quick.dt).mean() <= s.tv_budget:
            d = metrics.paired(tuned, metrics.rms_score(quick.error))
            assert d.mean + d.ci95 >= 0.0, (ff, d)
