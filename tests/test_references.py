"""Reference trajectories: ReferenceSpec sampling, ReferenceRow evaluation, ReferenceBatch stepping."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils import seeding

import astsmc_gym  # noqa: F401  (registers ThreeDofArm-v0)
from astsmc_gym.params import DT, N_JOINTS
from astsmc_gym.references import ReferenceBatch, ReferenceRow, ReferenceSpec
from astsmc_gym.scenarios import resolve_scenario

STEPS = ReferenceSpec(kind="steps", target={"low": -30.0, "high": 30.0}, hold={"low": 1.0, "high": 3.0})
MIN_JERK = ReferenceSpec(
    kind="min-jerk", target={"low": -40.0, "high": 40.0}, hold={"low": 0.8, "high": 2.0}, move_time=0.5
)
SINE = ReferenceSpec(
    kind="sine",
    offset={"low": -10.0, "high": 10.0},
    amplitude={"low": 5.0, "high": 30.0},
    frequency={"low": 0.2, "high": 3.0},
    phase={"low": 0.0, "high": 2 * np.pi},
)


def grid(duration: float, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """Period indices and times covering [0, duration]."""
    k = np.arange(round(duration / dt) + 1)
    return k, k * dt


def replay_schedule(spec: ReferenceSpec, seed: int, count: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Targets (3, count) and hold lengths in periods (3, count), drawn independently with the
    documented draw order (targets, then holds) from a twin generator.
    """
    twin = np.random.default_rng(seed)
    targets = spec.target.sample(twin, size=count).T
    holds = np.maximum(np.rint(spec.hold.sample(twin, size=count).T / dt), 1).astype(np.int64)
    return targets, holds


def segment_of(starts_j: np.ndarray, k: np.ndarray) -> np.ndarray:
    return np.searchsorted(starts_j, k, side="right") - 1


# ---------------------------------------------------------------------- steps
class TestSteps:
    @pytest.mark.parametrize("seed", range(4))
    @pytest.mark.parametrize("duration", [10.0, 4.3])
    def test_piecewise_constant(self, seed, duration):
        row = STEPS.sample(np.random.default_rng(seed), duration, DT)
        count = row.starts.shape[1]
        targets, holds = replay_schedule(STEPS, seed, count, DT)
        np.testing.assert_array_equal(row.targets, targets)
        # switch times are the cumulative rounded holds
        expected_starts = np.concatenate([np.zeros((N_JOINTS, 1), dtype=np.int64), np.cumsum(holds, axis=1)[:, :-1]], 1)
        np.testing.assert_array_equal(row.starts, expected_starts)
        # the holds cover the duration
        assert np.all((row.starts[:, -1] + holds[:, -1]) * DT >= duration)

        theta0 = np.array([1.0, -2.0, 3.0])
        k, t = grid(duration + 1.0)
        ref = row.evaluate(t, theta0)
        assert ref.shape == (len(t), 3, N_JOINTS)
        assert np.all(ref[:, 1:, :] == 0.0)  # rate and acceleration are zero
        for j in range(N_JOINTS):
            m = segment_of(expected_starts[j], k)
            np.testing.assert_array_equal(ref[:, 0, j], targets[j, m])
            # the angle changes exactly at the scheduled switch times inside the window
            switches = k[1:][np.diff(ref[:, 0, j]) != 0]
            inside = expected_starts[j][(expected_starts[j] > 0) & (expected_starts[j] <= k[-1])]
            np.testing.assert_array_equal(switches, inside)
            assert np.all(ref[:, 0, j] != theta0[j])  # a step starts at its target, not at theta0

    def test_fixed_holds_switch_on_schedule(self):
        spec = ReferenceSpec(kind="steps", target={"low": -10.0, "high": 10.0}, hold=[0.25, 0.5, 1.0])
        row = spec.sample(np.random.default_rng(0), 3.0, DT)
        for j, h in enumerate((250, 500, 1000)):
            starts = row.starts[j]
            np.testing.assert_array_equal(starts, np.arange(len(starts)) * h)
            assert starts[-1] * DT + h * DT >= 3.0

    def test_holds_cover_duration_with_coarse_dt(self):
        dt = 0.01
        row = STEPS.sample(np.random.default_rng(7), 10.0, dt)
        _, holds = replay_schedule(STEPS, 7, row.starts.shape[1], dt)
        assert np.all((row.starts[:, -1] + holds[:, -1]) * dt >= 10.0)

    # Regression test. The ReferenceSpec.sample first read for this suite sized the schedule as
    # ceil(duration / shortest_hold) + 1 segments from the *unrounded* shortest hold, while each
    # hold is rounded to whole periods (np.rint(hold / dt)); when the shortest hold rounded down
    # (10.4 ms -> 10 periods) the segments ran out before the duration (at 9.63 s of 10 s) and
    # the last target was held to the end. It now counts in rounded periods.
    @pytest.mark.parametrize("hold, dt", [(0.0104, 1e-3), (0.01, 0.004)])
    def test_holds_cover_duration_when_hold_rounds_down(self, hold, dt):
        spec = ReferenceSpec(kind="steps", target={"low": -10.0, "high": 10.0}, hold=hold)
        duration = 10.0
        row = spec.sample(np.random.default_rng(0), duration, dt)
        hold_steps = max(round(hold / dt), 1)
        assert np.all((row.starts[:, -1] + hold_steps) * dt >= duration - 1e-9), (
            f"schedule ends at {(row.starts[:, -1] + hold_steps) * dt} s < duration {duration} s"
        )

    def test_evaluate_rounds_times_to_periods(self):
        row = STEPS.sample(np.random.default_rng(1), 5.0, DT)
        k, t = grid(5.0)
        exact = row.evaluate(t, np.zeros(3))
        jitter = row.evaluate(t + 0.3 * DT * np.sin(k), np.zeros(3))
        np.testing.assert_array_equal(exact, jitter)


# ---------------------------------------------------------------------- sine
class TestSine:
    @pytest.mark.parametrize("seed", range(4))
    def test_matches_analytic(self, seed):
        row = SINE.sample(np.random.default_rng(seed), 10.0, DT)
        # independent draws in the documented order: offset, amplitude, frequency, phase
        twin = np.random.default_rng(seed)
        off, amp, freq, ph = (p.sample(twin) for p in (SINE.offset, SINE.amplitude, SINE.frequency, SINE.phase))
        _, t = grid(10.0)
        ref = row.evaluate(t, np.array([7.0, -7.0, 0.0]))  # theta0 plays no role for a sine
        w = 2 * np.pi * freq
        arg = w[None, :] * t[:, None] + ph[None, :]
        angle = off + amp * np.sin(arg)
        rate = amp * w * np.cos(arg)
        acc = -amp * w**2 * np.sin(arg)
        for got, want in ((ref[:, 0], angle), (ref[:, 1], rate), (ref[:, 2], acc)):
            scale = np.abs(want).max()
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * max(scale, 1.0))

    @pytest.mark.parametrize("seed", range(3))
    def test_derivatives_are_finite_differences(self, seed):
        row = SINE.sample(np.random.default_rng(seed), 10.0, DT)
        _, t = grid(5.0)
        ref = row.evaluate(t, np.zeros(3))
        for lower, upper in ((0, 1), (1, 2)):
            fd = (ref[2:, lower] - ref[:-2, lower]) / (2 * DT)
            scale = np.abs(ref[:, upper]).max()
            np.testing.assert_allclose(ref[1:-1, upper], fd, atol=1e-3 * scale)

    def test_fixed_sine_values(self):
        spec = ReferenceSpec(kind="sine", offset=5.0, amplitude=[10.0, 0.0, 2.0], frequency=1.0, phase=0.5)
        row = spec.sample(np.random.default_rng(0), 3.0, DT)
        _, t = grid(3.0)
        ref = row.evaluate(t, np.zeros(3))
        np.testing.assert_array_equal(ref[:, :, 1], np.broadcast_to([5.0, 0.0, 0.0], (len(t), 3)))
        np.testing.assert_allclose(ref[:, 0, 0], 5.0 + 10.0 * np.sin(2 * np.pi * t + 0.5), rtol=0, atol=1e-12)


# ---------------------------------------------------------------------- sums of sines
SINES = ReferenceSpec(
    kind="sines",
    components=3,
    offset={"low": -5.0, "high": 5.0},
    amplitude={"low": 2.0, "high": 10.0},
    frequency={"low": 0.1, "high": 2.0},
    phase={"low": 0.0, "high": 2 * np.pi},
)


class TestSines:
    @pytest.mark.parametrize("seed", range(3))
    def test_matches_the_analytic_sum(self, seed):
        row = SINES.sample(np.random.default_rng(seed), 10.0, DT)
        twin = np.random.default_rng(seed)  # the documented order: offset, then each component
        off = SINES.offset.sample(twin)
        comps = [tuple(p.sample(twin) for p in (SINES.amplitude, SINES.frequency, SINES.phase)) for _ in range(3)]
        _, t = grid(10.0)
        ref = row.evaluate(t, np.zeros(3))
        angle, rate, acc = np.full((len(t), 3), off), np.zeros((len(t), 3)), np.zeros((len(t), 3))
        for amp, freq, ph in comps:
            w = 2 * np.pi * freq
            arg = w[None, :] * t[:, None] + ph[None, :]
            angle = angle + amp * np.sin(arg)
            rate = rate + amp * w * np.cos(arg)
            acc = acc - amp * w**2 * np.sin(arg)
        for got, want in ((ref[:, 0], angle), (ref[:, 1], rate), (ref[:, 2], acc)):
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * max(np.abs(want).max(), 1.0))

    def test_one_component_is_the_sine_bit_for_bit(self):
        one = ReferenceSpec(kind="sines", components=1, amplitude=7.0, frequency=0.7, phase=0.2, offset=1.0)
        sine = ReferenceSpec(kind="sine", amplitude=7.0, frequency=0.7, phase=0.2, offset=1.0)
        _, t = grid(4.0)
        a = one.sample(np.random.default_rng(3), 4.0, DT).evaluate(t, np.zeros(3))
        b = sine.sample(np.random.default_rng(3), 4.0, DT).evaluate(t, np.zeros(3))
        np.testing.assert_array_equal(a, b)

    def test_the_env_serves_a_batch_mixing_sums_and_steps_as_alone(self):
        """A batch holding sums of sines and steps: each episode's reference is the one its
        row evaluates alone (the batch pads the components with zero amplitudes).
        """
        import gymnasium as gym

        mix = {"base": "randomized", "reference": {"any_of": [SINES.to_data(), {"kind": "steps"}]}}
        venv = gym.make_vec("ThreeDofArm-v0", num_envs=4, scenario=mix)
        obs, _ = venv.reset(seed=[1, 2, 3, 4])
        for i, seed in enumerate([1, 2, 3, 4]):
            env = gym.make("ThreeDofArm-v0", scenario=mix)
            o, _ = env.reset(seed=seed)
            np.testing.assert_array_equal(obs[i], o)
            for _ in range(50):
                o, *_ = env.step(np.zeros(3, np.float32))
            ob = obs
            for _ in range(50):
                ob, *_ = venv.step(np.zeros((4, 3), np.float32))
            np.testing.assert_array_equal(ob[i], o)
            venv.reset(seed=[1, 2, 3, 4])

    @pytest.mark.parametrize("bad", [0, 9, 2.5, True, "two"])
    def test_bad_component_counts_are_named(self, bad):
        with pytest.raises(ValueError, match=r"reference\.components"):
            ReferenceSpec(kind="sines", components=bad)


# ---------------------------------------------------------------------- min-jerk
class TestMinJerk:
    @pytest.mark.parametrize("move_time", [0.5, 0.7])
    @pytest.mark.parametrize("seed", range(3))
    def test_moves(self, seed, move_time):
        spec = ReferenceSpec(
            kind="min-jerk", target={"low": -40.0, "high": 40.0}, hold={"low": 0.8, "high": 2.0}, move_time=move_time
        )
        row = spec.sample(np.random.default_rng(seed), 8.0, DT)
        targets, _ = replay_schedule(spec, seed, row.starts.shape[1], DT)
        np.testing.assert_array_equal(row.targets, targets)
        theta0 = np.array([3.0, -4.0, 0.5])
        k, t = grid(8.0)
        ref = row.evaluate(t, theta0)
        n = round(move_time / DT)  # the move in periods
        for j in range(N_JOINTS):
            starts = row.starts[j][row.starts[j] <= k[-1] - n]
            assert len(starts) >= 3
            assert ref[0, 0, j] == theta0[j]  # starts from theta0
            for m, s in enumerate(starts):
                q_prev = theta0[j] if m == 0 else targets[j, m - 1]
                q = targets[j, m]
                # at the segment start: still at the previous target, at rest
                assert ref[s, 0, j] == pytest.approx(q_prev, abs=1e-12)
                assert ref[s, 1, j] == 0.0 and ref[s, 2, j] == 0.0
                # reaches the target exactly at move_time, at rest, and stays there
                nxt = row.starts[j][m + 1]
                held = ref[s + n : nxt, 0, j]
                np.testing.assert_array_equal(held, np.full_like(held, q))
                assert np.all(ref[s + n : nxt, 1:, j] == 0.0)
                # still moving just before the end
                assert abs(ref[s + n - 1, 0, j] - q) > 1e-9 * max(abs(q - q_prev), 1e-300)
                assert ref[s + n - 1, 1, j] != 0.0
                # the analytic peak rate of a min-jerk move, at mid-move
                peak = np.abs(ref[s : s + n + 1, 1, j]).max()
                assert peak == pytest.approx(1.875 * abs(q - q_prev) / move_time, rel=1e-6)
                assert abs(ref[s + n // 2, 1, j]) == pytest.approx(peak, rel=1e-6)
                # monotone between the two targets
                seg = ref[s : s + n + 1, 0, j]
                assert np.all(np.sign(np.diff(seg)) * np.sign(q - q_prev) >= 0)

    def test_peak_rate_exact_with_even_move(self):
        spec = ReferenceSpec(kind="min-jerk", target=[10.0, -20.0, 5.0], hold=2.0, move_time=0.5)
        row = spec.sample(np.random.default_rng(0), 4.0, DT)
        _, t = grid(4.0)
        theta0 = np.array([0.0, 10.0, 5.0])
        ref = row.evaluate(t, theta0)
        dq = np.array([10.0, -30.0, 0.0])
        np.testing.assert_allclose(ref[250, 1], 1.875 * dq / 0.5, rtol=1e-12)
        np.testing.assert_allclose(np.abs(ref[:600, 1]).max(axis=0), 1.875 * np.abs(dq) / 0.5, rtol=1e-12)
        # the second segment repeats the target: no motion at all
        assert np.all(ref[2000:, 0] == np.array([10.0, -20.0, 5.0]))
        assert np.all(ref[2000:, 1:] == 0.0)

    @pytest.mark.parametrize("seed", range(3))
    def test_derivatives_are_finite_differences(self, seed):
        row = MIN_JERK.sample(np.random.default_rng(seed), 6.0, DT)
        _, t = grid(6.0)
        ref = row.evaluate(t, np.array([1.0, 2.0, -3.0]))
        for lower, upper in ((0, 1), (1, 2)):
            fd = (ref[2:, lower] - ref[:-2, lower]) / (2 * DT)
            scale = np.abs(ref[:, upper]).max()
            # away from the (kinked) ends of each move, central differences match closely
            np.testing.assert_allclose(ref[1:-1, upper], fd, atol=2e-2 * scale)

    def test_min_jerk_polynomial(self):
        spec = ReferenceSpec(kind="min-jerk", target=20.0, hold=3.0, move_time=1.0)
        row = spec.sample(np.random.default_rng(0), 3.0, DT)
        _, t = grid(1.0)
        ref = row.evaluate(t, np.zeros(3))
        tau = t
        np.testing.assert_allclose(ref[:, 0, 0], 20.0 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5), atol=1e-10)
        np.testing.assert_allclose(ref[:, 1, 0], 20.0 * (30 * tau**2 - 60 * tau**3 + 30 * tau**4), atol=1e-9)
        np.testing.assert_allclose(ref[:, 2, 0], 20.0 * (60 * tau - 180 * tau**2 + 120 * tau**3), atol=1e-8)


# ---------------------------------------------------------------------- ReferenceBatch
def run_batch(
    n: int, schedule: dict[int, list[tuple[int, ReferenceRow, np.ndarray]]], until: int, dt: float = DT
) -> None:
    """Drive a ReferenceBatch period by period; at the periods in ``schedule`` load the given
    (row, reference, theta0); check every loaded row against ReferenceRow.evaluate, bitwise.
    """
    batch = ReferenceBatch(n, dt)
    out = np.full((n, 9), np.nan)
    current: dict[int, tuple[int, ReferenceRow, np.ndarray, np.ndarray]] = {}
    checked = 0
    for now in range(until):
        if now in schedule:
            loads = schedule[now]
            rows = np.array([r for r, _, _ in loads], dtype=np.intp)
            batch.load(rows, [ref for _, ref, _ in loads], np.stack([th for _, _, th in loads]), now)
            for r, ref, th in loads:
                _, t = grid((until - now) * dt, dt)
                current[r] = (now, ref, th, ref.evaluate(t, th))
        batch.update(now, out)
        for r, (origin, _, _, expected) in current.items():
            want = expected[now - origin].reshape(9)  # (theta_ref, rate, acc) x joint
            got = out[r]
            assert got.tobytes() == want.tobytes(), f"row {r} at now={now} (k={now - origin}): {got} != {want}"
            checked += 1
    assert checked > 0


def _rows(seed: int, *specs_durations: tuple[ReferenceSpec, float]) -> list[ReferenceRow]:
    rng = np.random.default_rng(seed)
    return [spec.sample(rng, dur, DT) for spec, dur in specs_durations]


class TestReferenceBatch:
    def test_mixed_kinds_and_origins_with_partial_reload(self):
        r = _rows(
            0, (STEPS, 3.0), (MIN_JERK, 3.0), (SINE, 3.0), (STEPS, 6.0), (MIN_JERK, 1.0), (STEPS, 5.0), (SINE, 2.0)
        )
        th = [
            np.array(v, dtype=float)
            for v in ([1, 2, 3], [-4, 5, -6], [0, 0, 0], [7, -8, 9], [2, 2, 2], [0, 1, 0], [3, 3, 3])
        ]
        schedule = {
            0: [(0, r[0], th[0]), (1, r[1], th[1])],
            137: [(2, r[2], th[2])],
            1001: [(3, r[3], th[3])],  # longer schedule: the batch widens
            1900: [(1, r[4], th[4])],  # partial reload of one row mid-way (min-jerk -> min-jerk)
            2500: [(2, r[5], th[5]), (0, r[6], th[6])],  # sine -> steps and steps -> sine
        }
        run_batch(4, schedule, until=4200)

    def test_steps_only_batch_with_partial_reload(self):
        r = _rows(1, (STEPS, 4.0), (STEPS, 4.0), (STEPS, 8.0), (STEPS, 2.0))
        th = [np.zeros(3), np.ones(3), -np.ones(3), np.array([5.0, -5.0, 0.0])]
        schedule = {
            0: [(0, r[0], th[0]), (1, r[1], th[1])],
            333: [(2, r[2], th[2])],
            1700: [(1, r[3], th[3])],
        }
        run_batch(3, schedule, until=4500)

    def test_continuous_rows_replaced_by_steps(self):
        # the batch stops being "continuous" once its last sinusoid / move is replaced
        r = _rows(2, (SINE, 2.0), (STEPS, 3.0), (MIN_JERK, 2.0), (STEPS, 3.0), (STEPS, 3.0))
        th = [np.zeros(3)] * 5
        schedule = {
            0: [(0, r[0], th[0]), (1, r[1], th[1]), (2, r[2], th[2])],
            800: [(0, r[3], th[3])],
            1500: [(2, r[4], th[4])],
        }
        run_batch(3, schedule, until=4000)

    def test_all_rows_reloaded_same_period(self):
        r = _rows(3, (SINE, 1.0), (MIN_JERK, 2.0), (STEPS, 2.0), (SINE, 1.0))
        th = [np.full(3, float(i)) for i in range(4)]
        schedule = {
            5: [(0, r[0], th[0]), (1, r[1], th[1])],
            900: [(0, r[2], th[2]), (1, r[3], th[3])],
        }
        run_batch(2, schedule, until=2600)


# ---------------------------------------------------------------------- in the env
ENV_REFERENCES = {
    "steps": {"kind": "steps"},
    "min-jerk": {"kind": "min-jerk", "move_time": 0.4},
    "sine": {
        "kind": "sine",
        "offset": {"low": -5.0, "high": 5.0},
        "amplitude": {"low": 5.0, "high": 25.0},
        "frequency": {"low": 0.2, "high": 2.0},
        "phase": {"low": 0.0, "high": 6.0},
    },
}


@pytest.mark.parametrize("kind", list(ENV_REFERENCES))
@pytest.mark.parametrize("seed", [0, 12345])
def test_env_observation_reference_matches_evaluate(kind, seed):
    options = {"reference": ENV_REFERENCES[kind]}
    env = gymnasium.make("ThreeDofArm-v0")
    dt = env.unwrapped.dt
    obs, info = env.reset(seed=seed, options=options)
    # the env draws its episode from np_random seeded by super().reset(seed=seed)
    rng = seeding.np_random(seed)[0]
    scenario = resolve_scenario("randomized").override(**options)
    episode = scenario.sample(rng, dt)
    np.testing.assert_array_equal(info["b"], episode.plant.b[0])
    np.testing.assert_array_equal(obs[9:12], episode.theta0.astype(np.float32))
    n = 2600  # long enough to cross at least one switch (holds are 1-3 s)
    ref = episode.reference.evaluate(np.arange(n + 1) * dt, episode.theta0)
    expected = ref.reshape(n + 1, 9).astype(np.float32)
    actions = np.random.default_rng(seed).uniform(-10.0, 10.0, (n, 3))
    got = [obs[:9]]
    for a in actions:
        obs, _, terminated, truncated, _ = env.step(a)
        assert not (terminated or truncated)
        got.append(obs[:9])
    got = np.stack(got)
    np.testing.assert_array_equal(got, expected)
    if kind != "sine":
        assert len(np.unique(got[:, 0])) > 1  # a switch was crossed
    env.close()


def test_env_reset_options_reference_kind_changes_only_that_episode():
    env = gymnasium.make("ThreeDofArm-v0")
    env.reset(seed=1, options={"reference": {"kind": "sine"}})
    obs_sine, _, _, _, _ = env.step(np.zeros(3))
    assert np.any(obs_sine[3:6] != 0)  # sinusoid: non-zero rate
    obs, _ = env.reset(seed=2)
    for _ in range(10):
        obs, *_ = env.step(np.zeros(3))
    assert np.all(obs[3:9] == 0)  # back to the scenario's steps
    env.close()


def test_spec_rejects_non_numeric_move_time():
    with pytest.raises(ValueError, match=r"^reference\.move_time"):
        ReferenceSpec(kind="min-jerk", move_time="fast")
    with pytest.raises(ValueError, match=r"^reference\.move_time"):
        ReferenceSpec(kind="min-jerk", move_time=math.nan)
