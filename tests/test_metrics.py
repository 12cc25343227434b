"""The shared metric against hand-computed values, and the rollout that feeds it."""

from __future__ import annotations

import numpy as np
import pytest

from astsmc_baselines.smc import ASTSMC
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout


def test_rms_by_hand():
    # one episode, 4 periods, 3 joints
    e = np.array([[[1.0, 0.0, 3.0], [-1.0, 0.0, -3.0], [1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]]])
    # joint 1: sqrt((1+1+1+1)/4) = 1; joint 2: sqrt((0+0+4+4)/4) = sqrt(2); joint 3: 3
    np.testing.assert_allclose(metrics.rms(e), [[1.0, np.sqrt(2.0), 3.0]])
    np.testing.assert_allclose(metrics.rms_score(e), [(1.0 + np.sqrt(2.0) + 3.0) / 3.0])


def test_iae_effort_and_tv_by_hand():
    dt = 0.5
    e = np.array([[[1.0], [-2.0], [3.0], [0.0]]])
    assert metrics.iae(e, dt)[0, 0] == pytest.approx((1 + 2 + 3 + 0) * 0.5)
    u = np.array([[[0.0], [1.0], [-1.0], [-1.0]]])
    assert metrics.effort_rms(u)[0, 0] == pytest.approx(np.sqrt((0 + 1 + 1 + 1) / 4))
    # |1-0| + |-1-1| + |-1+1| = 3 V over 4 periods of 0.5 s = 2 s: 1.5 V/s
    assert metrics.tv_rate(u, dt)[0, 0] == pytest.approx(1.5)


def test_hold_after_holds_the_last_value_so_failing_never_looks_better():
    e = np.array([[[1.0], [2.0], [50.0], [0.0], [0.0]], [[1.0], [1.0], [1.0], [1.0], [1.0]]])
    held = metrics.hold_after(e, np.array([3, 5]))
    np.testing.assert_array_equal(held[0, :, 0], [1.0, 2.0, 50.0, 50.0, 50.0])
    np.testing.assert_array_equal(held[1], e[1])
    assert metrics.rms(held)[0, 0] > metrics.rms(e)[0, 0]
    with pytest.raises(ValueError, match="length"):
        metrics.hold_after(e, np.array([0, 5]))


def test_bad_traces_raise_value_error():
    with pytest.raises(ValueError, match="error"):
        metrics.rms(np.zeros((3, 4)))


def test_rollout_samples_the_true_error_at_each_period_start():
    r = rollout(ASTSMC(), "paper-nominal", [0], overrides={"duration": 0.5}, record=True)
    assert r.error.shape == (1, 500, 3) and r.u.shape == (1, 500, 3)
    np.testing.assert_array_equal(r.error[0, 0], [10.0, 10.0, 10.0])  # k = 0: the step, at rest
    np.testing.assert_allclose(r.error, r.theta_ref - r.theta, atol=1e-12)
    np.testing.assert_allclose(r.rms(), np.sqrt(np.mean((r.theta_ref - r.theta) ** 2, axis=1)))


def test_rollout_with_measurement_noise_scores_the_true_state():
    clean = rollout(ASTSMC(), "paper-nominal", [0], overrides={"duration": 0.5}, record=True)
    noisy = rollout(ASTSMC(), "paper-nominal", [0], overrides={"duration": 0.5}, record=True, obs_noise=(0.5, 5.0))
    np.testing.assert_allclose(noisy.error, noisy.theta_ref - noisy.theta, atol=1e-12)
    assert not np.array_equal(noisy.u, clean.u)  # the controller saw the noise


def test_rollout_holds_a_failed_episode():
    class FullVoltage:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.full((obs.shape[0], 3), 10.0, dtype=np.float32), None

    r = rollout(FullVoltage(), "paper-nominal", [0, 1])
    assert r.failed.all()
    k = int(r.length[0])
    assert k < r.error.shape[1]
    np.testing.assert_array_equal(r.error[0, k:], np.broadcast_to(r.error[0, k - 1], r.error[0, k:].shape))
    assert np.abs(r.error[0, k - 1]).max() > 700.0  # the failing state's error is what is held


def test_ci95_and_cvar_by_hand():
    v = np.array([1.0, 2.0, 3.0, 4.0])
    # std (ddof 1) = sqrt(5/3); t(0.975, 3) = 3.182446305284263
    assert metrics.ci95(v) == pytest.approx(3.182446305284263 * np.sqrt(5 / 3) / 2)
    assert np.isnan(metrics.ci95(np.array([1.0])))
    assert metrics.cvar(np.arange(1.0, 21.0)) == pytest.approx((20 + 19) / 2)  # worst 10 % of 20 = 2
    assert metrics.cvar(np.array([5.0, 1.0])) == 5.0  # at least one value


def test_step_response_by_hand():
    dt = 0.1
    # one joint: from 0, a step to 10 at k = 0 held 10 periods, then a step down to 0
    ref = np.array([10.0] * 10 + [0.0] * 10)[None, :, None]
    x = np.array([0, 5, 9, 11, 10.5, 10.1, 10.0, 10.0, 10.0, 10.0, 10, 4, 0.5, -1, 0, 0, 0, 0, 0, 0], float)
    os_, ts = metrics.step_response(x[None, :, None], ref, dt)
    # step 1 (from 0 to 10): overshoot 1/10 = 10 %, outside the 0.2 deg band until k = 4
    # (10.5): settles at 0.5 s; step 2 (from 10 at k = 10 to 0): overshoot 1/10 = 10 %, last
    # outside at k = 13 (-1): 4 periods in, settles at 0.4 s
    assert os_[0, 0] == pytest.approx(10.0)
    assert ts[0, 0] == pytest.approx((0.5 + 0.4) / 2)


def test_step_response_is_nan_without_steps():
    os_, ts = metrics.step_response(np.zeros((1, 5, 1)), np.zeros((1, 5, 1)), 0.1)
    assert np.isnan(os_).all() and np.isnan(ts).all()


def test_step_response_measures_from_where_the_arm_is():
    """An arm that never moves does not 'overshoot' when the reference comes back toward it."""
    ref = np.array([20.0] * 5 + [10.0] * 5)[None, :, None]
    os_, _ = metrics.step_response(np.zeros((1, 10, 1)), ref, 0.1)
    assert os_[0, 0] == 0.0
    # a step to where the arm already is (within min_step) is not a step
    os_, ts = metrics.step_response(np.full((1, 10, 1), 10.0), np.full((1, 10, 1), 10.5), 0.1)
    assert np.isnan(os_).all() and np.isnan(ts).all()


def test_squared_error_since_jump_splits_the_mean_square_by_time_since_the_jump():
    dt = 0.01
    ref = np.zeros((1, 10, 2))
    ref[0, 4:, 0] = 5.0  # joint 1 jumps at k = 4; joint 2 never after k = 0
    err = np.arange(1.0, 21.0).reshape(1, 10, 2)
    out = metrics.squared_error_since_jump(err, ref, dt, np.array([0.0, 0.02, 0.05]))
    e1, e2 = err[0, :, 0], err[0, :, 1]
    # joint 1: since-jump times 0, .01, .02, .03, then 0, .01, .02, .03, .04, .05
    np.testing.assert_allclose(
        out[0, 0],
        dt * np.array([e1[[0, 1, 4, 5]] @ e1[[0, 1, 4, 5]], e1[[2, 3, 6, 7, 8]] @ e1[[2, 3, 6, 7, 8]], e1[9] ** 2]),
    )
    np.testing.assert_allclose(out[0, 1], dt * np.array([e2[:2] @ e2[:2], e2[2:5] @ e2[2:5], e2[5:] @ e2[5:]]))
    np.testing.assert_allclose(out.sum(axis=2) / (10 * dt), metrics.rms(err) ** 2)


def test_squared_error_since_jump_refuses_bad_edges():
    z = np.zeros((1, 4, 3))
    with pytest.raises(ValueError, match="edges"):
        metrics.squared_error_since_jump(z, z, 0.01, np.array([0.1, 0.2]))
    with pytest.raises(ValueError, match="one shape"):
        metrics.squared_error_since_jump(z, np.zeros((1, 5, 3)), 0.01, np.array([0.0]))


def test_error_profile_prints_the_split_that_sums_to_the_rms(capsys):
    from astsmc_eval.analysis import error_profile

    assert error_profile.main(["pid-conservative", "--episodes", "2"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[2:]]
    assert [r[:2] for r in rows] == [["pid-conservative", "1"], ["pid-conservative", "2"], ["pid-conservative", "3"]]
    binned, joint_rms = error_profile.profile("pid-conservative", str(error_profile.VALIDATION_SUITE), 2)
    np.testing.assert_allclose([float(r[-1]) for r in rows], joint_rms, atol=5e-4)
    assert np.all(binned.sum(axis=1) / 10.0 >= (joint_rms**2) * 0.99)  # mean of MS >= (mean of RMS)^2
