"""Scenarios and per-joint parameters: parsing, sampling, presets, files and validation."""

from __future__ import annotations

import json
import math
import re
from dataclasses import fields

import gymnasium
import numpy as np
import pytest
import yaml

import astsmc_gym
from astsmc_gym.params import B_NOMINAL, B_PERTURBED, DT, N_JOINTS, A, C
from astsmc_gym.params_dist import Param
from astsmc_gym.references import ReferenceSpec
from astsmc_gym.scenarios import PRESETS, Episode, Scenario, get_scenario, load_scenario, resolve_scenario

PRESET_NAMES = ("paper-nominal", "paper-perturbed", "randomized", "ood")
PLANT_FIELDS = ("a", "b", "c", "rho", "vibration_amp", "vibration_freq", "vibration_phase", "friction")


# ---------------------------------------------------------------------- helpers
def episode_arrays(ep: Episode) -> dict[str, np.ndarray]:
    """Every array of an episode, by name (plant fields, theta0 and the reference's)."""
    out = {f"plant.{f.name}": np.asarray(getattr(ep.plant, f.name)) for f in fields(ep.plant)}
    out["theta0"] = np.asarray(ep.theta0)
    for f in fields(ep.reference):
        out[f"reference.{f.name}"] = np.asarray(getattr(ep.reference, f.name))
    return out


def same_bits(x: np.ndarray, y: np.ndarray) -> bool:
    return x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()


def assert_episodes_identical(e1: Episode, e2: Episode, skip: tuple[str, ...] = ()) -> None:
    a1, a2 = episode_arrays(e1), episode_arrays(e2)
    assert a1.keys() == a2.keys()
    for k in a1:
        if k in skip:
            continue
        assert same_bits(a1[k], a2[k]), f"{k} differs: {a1[k]} vs {a2[k]}"


def draw_episodes(scenario: Scenario, n: int, seed: int = 0) -> list[Episode]:
    rng = np.random.default_rng(seed)
    return [scenario.sample(rng, DT) for _ in range(n)]


def field_samples(episodes: list[Episode], name: str) -> np.ndarray:
    """Shape (n, 3): one field of every episode."""
    if name == "theta0":
        return np.stack([e.theta0 for e in episodes])
    return np.concatenate([getattr(e.plant, name) for e in episodes])


def assert_uniform_on(x: np.ndarray, low: np.ndarray, high: np.ndarray) -> None:
    """Samples x (n, 3) lie in [low, high] per joint and spread over the whole range."""
    low, high = np.broadcast_to(low, (N_JOINTS,)), np.broadcast_to(high, (N_JOINTS,))
    assert np.all(x >= low) and np.all(x <= high), (x.min(axis=0), x.max(axis=0), low, high)
    width = high - low
    assert np.all(x.min(axis=0) < low + 0.05 * width)
    assert np.all(x.max(axis=0) > high - 0.05 * width)
    below_mid = np.mean(x < (low + high) / 2, axis=0)
    assert np.all(np.abs(below_mid - 0.5) < 0.06), below_mid


def next_uniform(rng: np.random.Generator) -> float:
    return float(rng.random())


# ---------------------------------------------------------------------- Param.parse
class TestParamParse:
    def test_number_is_fixed_on_all_joints(self):
        p = Param.parse(2.5, what="x")
        assert p.is_fixed
        np.testing.assert_array_equal(p.low, [2.5, 2.5, 2.5])
        np.testing.assert_array_equal(p.high, [2.5, 2.5, 2.5])

    @pytest.mark.parametrize("value", [[1.0, -2.0, 3.5], (1.0, -2.0, 3.5), np.array([1.0, -2.0, 3.5])])
    def test_three_numbers_are_fixed_per_joint(self, value):
        p = Param.parse(value, what="x")
        assert p.is_fixed
        np.testing.assert_array_equal(p.low, [1.0, -2.0, 3.5])
        np.testing.assert_array_equal(p.high, [1.0, -2.0, 3.5])

    def test_low_high_range(self):
        p = Param.parse({"low": [-1.0, 0.0, 2.0], "high": 3.0}, what="x")
        assert not p.is_fixed
        assert p.lows.shape == (1, N_JOINTS)
        np.testing.assert_array_equal(p.low, [-1.0, 0.0, 2.0])
        np.testing.assert_array_equal(p.high, [3.0, 3.0, 3.0])

    def test_any_of_mixture(self):
        p = Param.parse({"any_of": [{"low": -2.0, "high": -1.0}, {"low": 1.0, "high": [3.0, 4.0, 5.0]}]}, what="x")
        assert p.lows.shape == (2, N_JOINTS)
        np.testing.assert_array_equal(p.low, [-2.0, -2.0, -2.0])
        np.testing.assert_array_equal(p.high, [3.0, 4.0, 5.0])

    def test_param_passes_through(self):
        p = Param.uniform(0.0, 1.0)
        assert Param.parse(p) is p

    @pytest.mark.parametrize(
        "bad",
        [
            [1.0, 2.0],  # wrong length
            [1.0, 2.0, 3.0, 4.0],
            [[1.0, 2.0, 3.0]],  # wrong rank
            "abc",
            None,
            float("nan"),  # non-finite
            [1.0, float("inf"), 2.0],
            -math.inf,
            {"low": 2.0, "high": 1.0},  # low > high
            {"low": [0.0, 0.0, 0.0], "high": [1.0, -1.0, 1.0]},
            {"low": 0.0, "high": float("nan")},
            {"low": [0.0, 0.0], "high": 1.0},
            {"low": 1.0},  # unknown / missing keys
            {"high": 1.0},
            {"low": 0.0, "high": 1.0, "mid": 0.5},
            {"lo": 0.0, "hi": 1.0},
            {"any_of": []},
            {"any_of": "ab"},
            {"any_of": [{"low": 1.0, "high": 0.0}]},
            {"any_of": [{"low": 0.0, "high": 1.0}, [1.0, 2.0]]},
            {"any_of": [{"low": 0.0, "high": 1.0}], "low": 0.0},
        ],
    )
    def test_rejects_bad_forms_naming_the_field(self, bad):
        with pytest.raises(ValueError, match=r"^my_field\b"):
            Param.parse(bad, what="my_field")

    def test_round_trip_of_written_forms(self):
        for written in (1.5, [1.0, 2.0, 3.0], {"low": 0.0, "high": [1.0, 2.0, 3.0]}, PRESETS["ood"].b.to_data()):
            p = Param.parse(written)
            assert Param.parse(p.to_data()) == p
            assert Param.parse(json.loads(json.dumps(p.to_data()))) == p


# ---------------------------------------------------------------------- Param.sample
SAMPLE_FORMS = {
    "fixed-number": 0.25,
    "fixed-vector": [0.1, -2.5, 1.0 / 3.0],
    "uniform": {"low": -1.0, "high": [1.0, 2.0, 3.0]},
    "degenerate-range": {"low": 0.3, "high": 0.3},
    "mixture": {"any_of": [{"low": -2.0, "high": -1.0}, {"low": 1.0, "high": 3.0}]},
    "mixture-with-fixed": {"any_of": [0.7, {"low": 1.0, "high": 2.0}, {"low": -5.0, "high": -4.0}]},
}


class TestParamSample:
    @pytest.mark.parametrize("form", list(SAMPLE_FORMS))
    @pytest.mark.parametrize("size", [None, 1, 7])
    def test_consumes_six_uniforms_per_draw(self, form, size):
        p = Param.parse(SAMPLE_FORMS[form])
        for seed in range(5):
            rng, twin = np.random.default_rng(seed), np.random.default_rng(seed)
            p.sample(rng, size=size)
            twin.random(2 * N_JOINTS * (size or 1))
            assert next_uniform(rng) == next_uniform(twin)

    @pytest.mark.parametrize("form", list(SAMPLE_FORMS))
    def test_shapes(self, form):
        p = Param.parse(SAMPLE_FORMS[form])
        rng = np.random.default_rng(0)
        assert p.sample(rng).shape == (N_JOINTS,)
        assert p.sample(rng, size=5).shape == (5, N_JOINTS)

    def test_fixed_values_returned_exactly(self):
        values = np.array([0.1, -2.5, 1.0 / 3.0])
        rng = np.random.default_rng(3)
        for p in (Param.fixed(values), Param.parse(values.tolist()), Param.uniform(values, values)):
            x = p.sample(rng, size=200)
            assert same_bits(x, np.broadcast_to(values, x.shape).copy())
        x = Param.parse(0.3).sample(rng, size=50)
        assert np.all(x == 0.3)

    def test_uniform_samples_inside_range_and_spread(self):
        low, high = np.array([-1.0, 0.0, 10.0]), np.array([1.0, 1e-3, 20.0])
        x = Param.uniform(low, high).sample(np.random.default_rng(1), size=4000)
        assert_uniform_on(x, low, high)

    def test_mixture_lands_in_both_components_never_between(self):
        p = Param.parse({"any_of": [{"low": -2.0, "high": -1.0}, {"low": 1.0, "high": 3.0}]})
        x = p.sample(np.random.default_rng(2), size=2000)
        left = (x >= -2.0) & (x <= -1.0)
        right = (x >= 1.0) & (x <= 3.0)
        assert np.all(left | right), "a mixture sample fell between (or outside) the components"
        for j in range(N_JOINTS):
            assert left[:, j].any() and right[:, j].any(), f"joint {j} never saw both components"
        # equal odds for the two ranges
        assert np.all(np.abs(left.mean(axis=0) - 0.5) < 0.05)

    def test_mixture_with_fixed_component(self):
        p = Param.parse(SAMPLE_FORMS["mixture-with-fixed"])
        x = p.sample(np.random.default_rng(4), size=1500)
        fixed = x == 0.7
        mid = (x >= 1.0) & (x <= 2.0)
        neg = (x >= -5.0) & (x <= -4.0)
        assert np.all(fixed | mid | neg)
        for part in (fixed, mid, neg):
            assert np.all(np.abs(part.mean(axis=0) - 1 / 3) < 0.05)


# ---------------------------------------------------------------------- presets
class TestPresets:
    def test_names(self):
        assert set(PRESET_NAMES) <= set(PRESETS)
        for name in PRESET_NAMES:
            assert PRESETS[name].name == name
            assert get_scenario(name) is PRESETS[name]

    @pytest.mark.parametrize(
        "name, b, rho", [("paper-nominal", B_NOMINAL, 0.0), ("paper-perturbed", B_PERTURBED, 0.15)]
    )
    def test_paper_presets(self, name, b, rho):
        s = PRESETS[name]
        for ep in draw_episodes(s, 20, seed=5):
            np.testing.assert_array_equal(ep.plant.b[0], b)
            np.testing.assert_array_equal(ep.plant.a[0], A)
            np.testing.assert_array_equal(ep.plant.c[0], C)
            np.testing.assert_array_equal(ep.plant.rho[0], np.full(N_JOINTS, rho))
            np.testing.assert_array_equal(ep.plant.vibration_amp[0], np.zeros(N_JOINTS))
            np.testing.assert_array_equal(ep.plant.friction[0], np.zeros(N_JOINTS))
            np.testing.assert_array_equal(ep.theta0, np.zeros(N_JOINTS))
            # a 10 deg step at t = 0 on every joint, held the whole episode
            steps = round(s.duration / DT)
            ref = ep.reference.evaluate(np.arange(steps + 1) * DT, ep.theta0)
            assert np.all(ref[:, 0, :] == 10.0)
            assert np.all(ref[:, 1:, :] == 0.0)

    def test_paper_nominal_perturbation_is_zero_in_env(self):
        env = gymnasium.make("ThreeDofArm-v0", scenario="paper-nominal")
        obs, info = env.reset(seed=0)
        np.testing.assert_array_equal(info["b"], B_NOMINAL)
        np.testing.assert_array_equal(obs[0:3], np.full(N_JOINTS, 10.0, dtype=np.float32))
        np.testing.assert_array_equal(obs[9:15], np.zeros(6, dtype=np.float32))
        rng = np.random.default_rng(0)
        for _ in range(300):
            obs, _, _, _, info = env.step(rng.uniform(-10, 10, 3))
            assert np.all(info["f"] == 0.0)
        assert np.any(obs[12:15] != 0)  # the arm moved, so f = 0 is not trivially from rest
        env.close()

    def test_paper_perturbed_perturbation_is_viscous_mismatch_in_env(self):
        env = gymnasium.make("ThreeDofArm-v0", scenario="paper-perturbed")
        _, info = env.reset(seed=0)
        np.testing.assert_array_equal(info["b"], B_PERTURBED)
        rng = np.random.default_rng(1)
        for _ in range(300):
            theta_d = env.unwrapped.state[1]
            _, _, _, _, info = env.step(rng.uniform(-10, 10, 3))
            np.testing.assert_allclose(info["f"], 0.15 * B_PERTURBED * theta_d, rtol=1e-12, atol=1e-12)
        env.close()

    def test_randomized_ranges(self):
        s = PRESETS["randomized"]
        expected = {
            "b": (1.2 * B_PERTURBED, 0.8 * B_NOMINAL),
            "rho": (-0.15, 0.15),
            "vibration_amp": (0.0, 0.1 * A),
            "vibration_freq": (0.5, 5.0),
            "vibration_phase": (0.0, 2 * np.pi),
            "friction": (0.0, 0.05 * A),
            "theta0": (-5.0, 5.0),
        }
        for name, (lo, hi) in expected.items():
            assert getattr(s, name) == Param.uniform(lo, hi), name
        eps = draw_episodes(s, 2000, seed=11)
        for name, (lo, hi) in expected.items():
            assert_uniform_on(field_samples(eps, name), np.asarray(lo), np.asarray(hi))
        for name, value in (("a", A), ("c", C)):
            assert np.all(field_samples(eps, name) == value)
        self._check_steps_reference(eps, 30.0, s.duration)

    @staticmethod
    def _check_steps_reference(eps: list[Episode], max_target: float, duration: float) -> None:
        targets, holds = [], []
        for ep in eps:
            r = ep.reference
            assert r.move_steps == 0.0 and np.all(r.amplitude == 0)  # plain steps
            targets.append(r.targets.ravel())
            holds.append(np.diff(r.starts, axis=1).ravel() * DT)
            assert np.all(r.starts[:, -1] * DT + 1.0 >= duration)  # the schedule covers the episode
        t, h = np.concatenate(targets), np.concatenate(holds)
        assert np.all(np.abs(t) <= max_target)
        assert t.min() < -0.95 * max_target and t.max() > 0.95 * max_target
        assert np.all(h >= 1.0 - 1e-9) and np.all(h <= 3.0 + 1e-9)
        assert h.min() < 1.05 and h.max() > 2.95

    def test_ood_ranges(self):
        s, rz = PRESETS["ood"], PRESETS["randomized"]
        eps = draw_episodes(s, 2000, seed=12)
        b = field_samples(eps, "b")
        mag = np.abs(b)
        high_side = (mag >= 1.2 * np.abs(B_PERTURBED)) & (mag <= 1.6 * np.abs(B_PERTURBED))
        low_side = (mag >= 0.5 * np.abs(B_NOMINAL)) & (mag <= 0.8 * np.abs(B_NOMINAL))
        assert np.all(b < 0)
        assert np.all(high_side | low_side), "an ood b fell outside both ranges"
        for j in range(N_JOINTS):
            assert high_side[:, j].any() and low_side[:, j].any(), f"joint {j}: both sides of b must occur"
        assert np.all(np.abs(high_side.mean(axis=0) - 0.5) < 0.05)  # equal odds
        assert_uniform_on(field_samples(eps, "vibration_freq"), np.asarray(5.0), np.asarray(15.0))
        assert_uniform_on(field_samples(eps, "vibration_amp"), np.zeros(N_JOINTS), 0.2 * A)
        self._check_steps_reference(eps, 45.0, s.duration)
        # "the rest as randomized"
        for name in ("a", "c", "rho", "vibration_phase", "friction", "friction_width", "theta0", "duration"):
            assert getattr(s, name) == getattr(rz, name), name
        assert s.reference.hold == rz.reference.hold
        assert s.reference.kind == rz.reference.kind == "steps"
        for name in ("rho", "vibration_phase", "friction", "theta0"):
            lo, hi = getattr(rz, name).low, getattr(rz, name).high
            x = field_samples(eps, name)
            assert np.all(x >= lo) and np.all(x <= hi)

    def test_presets_are_valid_env_scenarios(self):
        for name in PRESET_NAMES:
            env = gymnasium.make("ThreeDofArm-v0", scenario=name)
            obs, _ = env.reset(seed=3)
            assert obs.shape == (15,)
            env.close()


# ---------------------------------------------------------------------- sampling / common random numbers
class TestScenarioSample:
    @pytest.mark.parametrize("name", PRESET_NAMES)
    def test_same_seed_identical(self, name):
        s = PRESETS[name]
        for seed in range(5):
            assert_episodes_identical(
                s.sample(np.random.default_rng(seed), DT), s.sample(np.random.default_rng(seed), DT)
            )

    @pytest.mark.parametrize("name", ["randomized", "ood"])
    def test_different_seeds_differ(self, name):
        s = PRESETS[name]
        e1, e2 = s.sample(np.random.default_rng(1), DT), s.sample(np.random.default_rng(2), DT)
        for key in ("plant.b", "plant.rho", "theta0", "reference.targets"):
            assert not np.array_equal(episode_arrays(e1)[key], episode_arrays(e2)[key]), key

    @pytest.mark.parametrize(
        "field, value",
        [
            ("b", -20.0),
            ("b", PRESETS["ood"].b.to_data()),
            ("b", [-30.0, -100.0, -150.0]),
            ("rho", {"low": 0.0, "high": 0.5}),
            ("friction", 0.0),
            ("vibration_freq", {"any_of": [{"low": 1.0, "high": 2.0}, {"low": 8.0, "high": 9.0}]}),
            ("theta0", 3.0),
            ("a", {"low": 300.0, "high": 400.0}),
        ],
    )
    @pytest.mark.parametrize("base", ["randomized", "paper-perturbed"])
    def test_override_keeps_other_draws(self, base, field, value):
        s = PRESETS[base]
        o = s.override(**{field: value})
        assert getattr(o, field) == Param.parse(value)
        key = "theta0" if field == "theta0" else f"plant.{field}"
        for seed in range(10):
            e_base = s.sample(np.random.default_rng(seed), DT)
            e_over = o.sample(np.random.default_rng(seed), DT)
            assert_episodes_identical(e_base, e_over, skip=(key,))
            changed = episode_arrays(e_over)[key].ravel()
            assert np.all(changed >= getattr(o, field).low) and np.all(changed <= getattr(o, field).high)

    def test_override_reference_target_keeps_plant_and_holds(self):
        s = PRESETS["randomized"]
        o = s.override(reference={"target": {"low": -5.0, "high": 5.0}})
        for seed in range(5):
            e1, e2 = s.sample(np.random.default_rng(seed), DT), o.sample(np.random.default_rng(seed), DT)
            assert_episodes_identical(e1, e2, skip=("reference.targets",))
            assert np.all(np.abs(e2.reference.targets) <= 5.0)


# ---------------------------------------------------------------------- data round trip and files
class TestData:
    @pytest.mark.parametrize("name", PRESET_NAMES)
    def test_round_trip(self, name):
        s = PRESETS[name]
        data = s.to_data()
        through_json = json.loads(json.dumps(data))
        through_yaml = yaml.safe_load(yaml.safe_dump(data))
        for d in (data, through_json, through_yaml):
            back = Scenario.from_data(d)
            assert back == s
            for seed in range(3):
                assert_episodes_identical(
                    back.sample(np.random.default_rng(seed), DT), s.sample(np.random.default_rng(seed), DT)
                )

    def test_from_data_with_base(self):
        s = Scenario.from_data({"base": "randomized", "rho": 0.1})
        assert s == PRESETS["randomized"].override(rho=0.1)
        assert s.name == "randomized"

    def test_from_data_reference_merges_into_base(self):
        s = Scenario.from_data({"reference": {"kind": "min-jerk", "move_time": 0.25}}, base=PRESETS["ood"])
        assert s.reference.kind == "min-jerk"
        assert s.reference.move_time == 0.25
        assert s.reference.target == PRESETS["ood"].reference.target
        assert s.reference.hold == PRESETS["ood"].reference.hold

    @pytest.mark.parametrize("suffix", [".yaml", ".yml", ".json"])
    def test_load_file_with_base(self, tmp_path, suffix):
        data = {
            "base": "randomized",
            "b": {"low": [-30.0, -150.0, -200.0], "high": [-20.0, -130.0, -150.0]},
            "reference": {"kind": "sine", "amplitude": 15.0},
        }
        path = tmp_path / f"my_scen{suffix}"
        path.write_text(json.dumps(data) if suffix == ".json" else yaml.safe_dump(data))
        s = load_scenario(path)
        expected = PRESETS["randomized"].override(
            name="my_scen", b=data["b"], reference={"kind": "sine", "amplitude": 15.0}
        )
        assert s == expected
        assert s.vibration_amp == PRESETS["randomized"].vibration_amp
        assert resolve_scenario(str(path)) == expected
        assert resolve_scenario(path) == expected

    @pytest.mark.parametrize("suffix", [".yaml", ".json"])
    def test_load_file_without_base(self, tmp_path, suffix):
        data = {"name": "plain", "rho": 0.05, "theta0": [1.0, 2.0, 3.0], "duration": 4.0}
        path = tmp_path / f"f{suffix}"
        path.write_text(json.dumps(data) if suffix == ".json" else yaml.safe_dump(data))
        s = load_scenario(path)
        assert s == Scenario(name="plain", rho=0.05, theta0=[1.0, 2.0, 3.0], duration=4.0)
        default = Scenario()
        for name in ("a", "b", "c", "vibration_amp", "friction", "reference"):
            assert getattr(s, name) == getattr(default, name)

    def test_yaml_written_by_hand(self, tmp_path):
        path = tmp_path / "hand.yaml"
        path.write_text(
            "base: paper-nominal\n"
            "b: {any_of: [{low: -60, high: -50}, {low: -20, high: -10}]}\n"
            "reference:\n  kind: steps\n  target: [5, -5, 10]\n"
        )
        s = load_scenario(path)
        assert s.name == "hand"
        assert s.b == Param.parse({"any_of": [{"low": -60, "high": -50}, {"low": -20, "high": -10}]})
        np.testing.assert_array_equal(s.reference.target.low, [5.0, -5.0, 10.0])
        assert s.reference.hold == PRESETS["paper-nominal"].reference.hold

    @pytest.mark.parametrize("suffix", [".yaml", ".json"])
    def test_unknown_key_lists_valid_keys(self, tmp_path, suffix):
        data = {"b": -20.0, "stiffness": 3.0}
        path = tmp_path / f"bad{suffix}"
        path.write_text(json.dumps(data) if suffix == ".json" else yaml.safe_dump(data))
        with pytest.raises(ValueError, match="stiffness") as exc:
            load_scenario(path)
        msg = str(exc.value)
        for name in Scenario.field_names():
            assert repr(name) in msg, name

    def test_unknown_reference_key_lists_valid_keys(self):
        with pytest.raises(ValueError, match="amplitud") as exc:
            Scenario.from_data({"reference": {"amplitud": 3.0}})
        for f in fields(ReferenceSpec):
            assert repr(f.name) in str(exc.value)

    def test_invalid_yaml_names_the_file(self, tmp_path):
        path = tmp_path / "broken.yaml"
        path.write_text("b: [1, 2\nrho: {low: 0\n")
        with pytest.raises(ValueError, match=re.escape(str(path))):
            load_scenario(path)

    def test_invalid_json_names_the_file(self, tmp_path):
        path = tmp_path / "broken.json"
        path.write_text('{"b": -20,,}')
        with pytest.raises(ValueError, match=re.escape(str(path))):
            load_scenario(path)

    def test_missing_file_names_the_path(self, tmp_path):
        path = tmp_path / "does_not_exist.yaml"
        with pytest.raises(ValueError, match=re.escape(str(path))):
            load_scenario(path)
        with pytest.raises(ValueError, match=re.escape(str(path))):
            resolve_scenario(str(path))

    @pytest.mark.parametrize(
        ("suffix", "text"),
        [(".yaml", "[1, 2, 3]\n"), (".yaml", "just a string\n"), (".yaml", ""), (".yaml", "42\n"), (".json", "3.5")],
    )
    def test_non_mapping_file_is_value_error_naming_the_file(self, tmp_path, suffix, text):
        path = tmp_path / f"not-a-mapping{suffix}"
        path.write_text(text)
        with pytest.raises(ValueError, match=r"not-a-mapping.*expected a mapping"):
            load_scenario(path)


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "changes, field",
    [
        ({"b": 0.0}, "b"),
        ({"b": 5.0}, "b"),
        ({"b": [-10.0, -20.0, 0.0]}, "b"),
        ({"b": {"low": -10.0, "high": 1.0}}, "b"),
        ({"b": {"any_of": [{"low": -10.0, "high": -5.0}, {"low": 1.0, "high": 2.0}]}}, "b"),
        ({"a": 0.0}, "a"),
        ({"a": [350.0, -1.0, 10.0]}, "a"),
        ({"rho": -1.0}, "rho"),
        ({"rho": {"low": -1.5, "high": 0.0}}, "rho"),
        ({"vibration_amp": -1.0}, "vibration_amp"),
        ({"vibration_amp": {"low": -0.1, "high": 5.0}}, "vibration_amp"),
        ({"vibration_freq": -0.5}, "vibration_freq"),
        ({"friction": -1.0}, "friction"),
        ({"friction": [0.0, 0.0, -1e-9]}, "friction"),
        ({"friction_width": 0.0}, "friction_width"),
        ({"friction_width": -1.0}, "friction_width"),
        ({"friction_width": float("nan")}, "friction_width"),
        ({"duration": 0.0}, "duration"),
        ({"duration": -3.0}, "duration"),
        ({"duration": float("inf")}, "duration"),
        ({"theta0": 721.0}, "theta0"),
        ({"reference": {"kind": "ramp"}}, "reference.kind"),
        ({"reference": {"hold": 0.0}}, "reference.hold"),
        ({"reference": {"hold": {"low": -1.0, "high": 2.0}}}, "reference.hold"),
        ({"reference": {"kind": "min-jerk", "move_time": 1.5}}, "reference.move_time"),
        (
            {"reference": {"kind": "min-jerk", "move_time": 0.5, "hold": {"low": 0.4, "high": 2.0}}},
            "reference.move_time",
        ),
        ({"reference": {"move_time": 0.0}}, "reference.move_time"),
        ({"reference": {"target": 721.0}}, "reference.target"),
        ({"reference": {"target": {"low": -800.0, "high": 0.0}}}, "reference.target"),
        ({"reference": {"offset": -721.0, "kind": "sine"}}, "reference.offset"),
        ({"reference": {"amplitude": -1.0, "kind": "sine"}}, "reference.amplitude"),
        ({"reference": {"frequency": -1.0, "kind": "sine"}}, "reference.frequency"),
    ],
)
def test_validation_names_the_field(changes, field):
    pattern = rf"^{re.escape(field)}\b"
    with pytest.raises(ValueError, match=pattern):
        Scenario.from_data(changes)
    with pytest.raises(ValueError, match=pattern):
        PRESETS["randomized"].override(**changes)
    if "reference" not in changes:
        with pytest.raises(ValueError, match=pattern):
            Scenario(**changes)


@pytest.mark.parametrize(
    "changes",
    [
        {"b": -1e-9},
        {"a": 1e-9},
        {"rho": -0.999},
        {"vibration_amp": 0.0},
        {"friction": 0.0},
        {"theta0": [-720.0, 0.0, 720.0]},
        {"reference": {"kind": "min-jerk", "move_time": 1.0, "hold": {"low": 1.0, "high": 2.0}}},
        {"reference": {"target": [720.0, -720.0, 0.0]}},
    ],
)
def test_validation_boundaries_accepted(changes):
    Scenario.from_data(changes)


def test_validation_in_env_reset_options():
    env = gymnasium.make("ThreeDofArm-v0")
    with pytest.raises(ValueError, match=r"^b\b"):
        env.reset(seed=0, options={"b": 1.0})
    with pytest.raises(ValueError, match="valid keys"):
        env.reset(seed=0, options={"nonsense": 1.0})
    env.close()


# ---------------------------------------------------------------------- resolve_scenario
class TestResolve:
    @pytest.mark.parametrize("name", PRESET_NAMES)
    def test_preset_name(self, name):
        assert resolve_scenario(name) is PRESETS[name]

    def test_scenario_instance(self):
        s = Scenario(name="mine", rho=0.2)
        assert resolve_scenario(s) is s

    def test_mapping(self):
        s = resolve_scenario({"base": "ood", "friction": 1.0})
        assert s == PRESETS["ood"].override(friction=1.0)
        assert resolve_scenario({"rho": 0.1}) == Scenario(rho=0.1)

    def test_path(self, tmp_path):
        path = tmp_path / "x.yml"
        path.write_text("base: paper-perturbed\nrho: 0.3\n")
        expected = PRESETS["paper-perturbed"].override(rho=0.3, name="x")
        assert resolve_scenario(path) == expected
        assert resolve_scenario(str(path)) == expected

    @pytest.mark.parametrize("bad", ["nominal", "Randomized", "", "paper_nominal"])
    def test_unknown_name_lists_valid(self, bad):
        with pytest.raises(ValueError, match=re.escape(repr(bad))) as exc:
            resolve_scenario(bad)
        for name in PRESET_NAMES:
            assert name in str(exc.value)
        with pytest.raises(ValueError):
            get_scenario(bad)

    def test_env_accepts_every_form(self, tmp_path):
        path = tmp_path / "e.json"
        path.write_text(json.dumps({"base": "paper-nominal", "theta0": 2.0}))
        forms = [
            ("paper-nominal", 0.0),
            (path, 2.0),
            (str(path), 2.0),
            ({"base": "paper-nominal", "theta0": 2.0}, 2.0),
            (PRESETS["paper-nominal"], 0.0),
        ]
        for spec, theta0 in forms:
            env = gymnasium.make("ThreeDofArm-v0", scenario=spec)
            obs, info = env.reset(seed=0)
            np.testing.assert_array_equal(info["b"], B_NOMINAL)
            np.testing.assert_array_equal(obs[9:12], np.full(N_JOINTS, theta0, dtype=np.float32))
            env.close()
        with pytest.raises(ValueError, match="paper-nominal"):
            gymnasium.make("ThreeDofArm-v0", scenario="nope")


def test_package_exports():
    assert astsmc_gym.PRESETS is PRESETS
    assert astsmc_gym.Scenario is Scenario
