"""The reference prefilter (``astsmc_baselines.shaping``): a step reaches the base as the
critically damped response, a smooth reference that starts at the arm reaches it unchanged, an
episode starts at the arm, bad bandwidths are one line; and the ``reference-shaping`` tool
scores what the prefilter does on a suite."""

from __future__ import annotations

import numpy as np
import pytest

from astsmc_baselines.shaping import ReferenceShaping
from astsmc_baselines.smc import ASTSMC
from astsmc_gym.policy import Observation

TAU = 1e-3


class Spy(ASTSMC):
    """Table 1's ASTSMC that keeps the reference it was handed at every period."""

    def __init__(self) -> None:
        super().__init__(dt=TAU)
        self.seen: list[Observation] = []

    def control(self, obs, state, kappa_scale=None, gain_scale=None):
        self.seen.append(obs)
        return super().control(obs, state, kappa_scale, gain_scale)


def _drive(omega: float, r: np.ndarray, r_d: np.ndarray, r_dd: np.ndarray, theta0: float | None = 0.0):
    """Run the prefilter over references ``r`` [deg] (periods,) on joint 1 (the other joints at
    0), the arm held at ``theta0`` (None: the arm on the reference, at its rate); the shaped
    references (r', r'_d, r'_dd), each (periods,).
    """
    spy = Spy()
    pol = ReferenceShaping(spy, omega)
    state = pol.initial_state(1)
    z = np.zeros((1, 3))

    def row(v: float) -> np.ndarray:
        out = z.copy()
        out[0, 0] = v
        return out

    for k in range(len(r)):
        on = theta0 is None
        obs = Observation(row(r[k]), row(r_d[k]), row(r_dd[k]), row(r[k] if on else theta0), row(r_d[k]) if on else z)
        _, state = pol.control(obs, state)
    return tuple(
        np.array([getattr(o, f)[0, 0] for o in spy.seen]) for f in ("theta_ref", "theta_ref_d", "theta_ref_dd")
    )


def test_a_step_reaches_the_base_critically_damped():
    omega, height, k0, n = 20.0, 10.0, 100, 600
    r = np.where(np.arange(n) >= k0, height, 0.0)
    shaped, shaped_d, _ = _drive(omega, r, np.zeros(n), np.zeros(n))
    assert np.all(shaped[:k0] == 0.0)  # the arm on a constant reference: nothing to hand over
    t = (np.arange(n - k0)) * TAU
    exact = height - height * (1 + omega * t) * np.exp(-omega * t)  # r - delta, delta's step response
    assert np.max(np.abs(shaped[k0:] - exact)) < 0.02 * height
    assert shaped[k0] == 0.0 and abs(shaped[-1] - height) < 1e-3 * height  # starts at the arm, ends at r
    assert np.all(np.diff(shaped[k0:]) >= 0)  # no overshoot: critically damped
    assert np.max(shaped_d) == pytest.approx(height * omega / np.e, rel=0.03)  # peak rate J omega / e [deg/s]


def test_a_smooth_reference_that_starts_at_the_arm_reaches_the_base_unchanged():
    n = 3000
    t = np.arange(n) * TAU
    w = 2 * np.pi * 0.4
    r, r_d, r_dd = 5 * np.sin(w * t), 5 * w * np.cos(w * t), -5 * w * w * np.sin(w * t)
    shaped, shaped_d, shaped_dd = _drive(40.0, r, r_d, r_dd, theta0=None)
    # the jump each period is r's increment its rate does not explain: O(tau^3) [deg]
    assert np.max(np.abs(shaped - r)) < 1e-6  # [deg], of a 5 deg sine
    assert np.max(np.abs(shaped_d - r_d)) < 1e-4  # [deg/s], of 12.6 deg/s
    assert np.max(np.abs(shaped_dd - r_dd)) < 1e-3  # [deg/s^2], of 31.6 deg/s^2


def test_an_episode_starts_at_the_arm():
    shaped, shaped_d, _ = _drive(10.0, np.full(5, 8.0), np.zeros(5), np.zeros(5), theta0=3.0)
    assert shaped[0] == 3.0 and shaped_d[0] == 0.0  # delta = r - theta, delta_d = r_d - theta_d
    assert np.all(np.diff(shaped) > 0)  # then moves towards r = 8 deg


def test_the_prefilter_acts_through_predict_and_the_same_seed_gives_the_same_bits():
    from astsmc_gym.evaluation import rollout

    pol = ReferenceShaping(ASTSMC(), 10.0)
    a = rollout(pol, "realistic", [11, 12])
    b = rollout(ReferenceShaping(ASTSMC(), 10.0), "realistic", [12])
    base = rollout(ASTSMC(), "realistic", [11, 12])
    assert np.array_equal(a.u[1], b.u[0]) and np.array_equal(a.error[1], b.error[0])  # batched = alone
    assert not np.array_equal(a.u, base.u)


@pytest.mark.parametrize(
    ("omega", "message"),
    [
        (0.0, "gain omega: must be > 0 on every joint, got [0.0, 0.0, 0.0]"),
        (float("nan"), "gain omega: must be finite"),
        ((1.0, 2.0), "gain omega: expected a number or 3 numbers"),
        (1000.0, "omega: expected below 1 / dt = 1000 rad/s, got [1000.0, 1000.0, 1000.0]"),
    ],
)
def test_a_bad_bandwidth_is_one_line_naming_it(omega, message):
    with pytest.raises(ValueError) as e:
        ReferenceShaping(ASTSMC(), omega)
    assert str(e.value).startswith(message) and "\n" not in str(e.value)


def test_the_tool_scores_the_base_and_the_prefilter_as_the_leaderboard_does(capsys):
    from astsmc_eval.analysis.reference_shaping import main
    from astsmc_eval.tune import evaluate
    from astsmc_gym.suites import get_suite

    suite = get_suite("realistic-validation").head(2)
    assert main(["--episodes", "2", "--omegas", "10", "--scales", "1", "2", "--kappa-scales", "1", "0.5"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[2:]]
    assert [r[:3] for r in rows] == [[w, s, k] for s in ("1", "2") for k in ("1", "0.5") for w in ("none", "10")]
    for row, policy in (
        (rows[0], lambda s: ASTSMC(dt=s.dt)),
        (rows[1], lambda s: ReferenceShaping(ASTSMC(dt=s.dt), 10.0)),
        (rows[3], lambda s: ReferenceShaping(ASTSMC(kappa=1.0, dt=s.dt), 10.0)),
        (rows[5], lambda s: ReferenceShaping(ASTSMC(n=4.0, mu=(50, 300, 700), eta=(50, 200, 200), dt=s.dt), 10.0)),
    ):
        m = evaluate(policy, [suite])
        assert row[3:5] == [f"{m['rms_deg'][suite.name]:.3f}", f"{m['tv_u'][suite.name]:.1f}"]
        assert row[5] == ("yes" if m["tv_u"][suite.name] <= suite.tv_budget else "no")
    assert len({tuple(r[3:5]) for r in rows}) == len(rows)  # every setting acts


def test_the_tool_refuses_a_test_suite_and_a_bad_bandwidth(capsys):
    from astsmc_eval.analysis.reference_shaping import main

    for argv, message in (
        (["--suite", "realistic-test"], "seed 4000000 is not a validation seed"),
        (["--omegas", "0"], "expected a number from 0.1 to 500, got '0'"),
        (["--omegas", "inf"], "expected a number from 0.1 to 500, got 'inf'"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1


def test_a_suites_budget_check_is_inclusive_and_none_without_a_budget():
    """``Suite.within_budget``, the one check the leaderboard's rows and the tools' tables use."""
    from dataclasses import replace

    from astsmc_eval.analysis.gain_scales import budget_mark
    from astsmc_gym.suites import get_suite

    suite = get_suite("realistic-validation")
    assert suite.tv_budget == 110.0
    assert [suite.within_budget(tv) for tv in (109.9, 110.0, 110.1)] == [True, True, False]
    assert [budget_mark(suite, tv) for tv in (110.0, 110.1)] == ["yes", "no"]
    free = replace(suite, tv_budget=None)
    assert free.within_budget(1e9) is None and budget_mark(free, 1e9) == "n/a"
