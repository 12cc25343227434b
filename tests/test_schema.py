"""The strict validation layer (astsmc_gym.schema): types, unknown keys, limits, one-line errors."""

import json
import math
import os
import re
import resource
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import astsmc_gym
from astsmc_gym import schema
from astsmc_gym.datafiles import read_data_file
from astsmc_gym.evaluation import rollout
from astsmc_gym.scenarios import Scenario, load_scenario
from astsmc_gym.suites import load_suite, suite_from_data
from astsmc_gym.vector_env import ThreeDofArmVectorEnv

GOOD_SUITE = {"name": "s", "scenario": "randomized", "seeds": [1_000_000]}


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"b": "-16"}, "b: expected a number, a list of 3 numbers"),  # a string is not a number
        ({"b": True}, "b: expected a number"),  # a bool is not a number
        ({"b": [-1.0, -2.0]}, "b: expected a number or a list of 3 numbers (one per joint), not 2"),
        ({"b": {"low": -2.0, "hi": -1.0}}, "b: unknown key(s) ['hi']; valid keys are ['low', 'high']"),
        ({"b": {"low": -2.0, "high": "x"}}, "b.high: expected a number or a list of 3 numbers"),
        ({"b": {"any_of": []}}, "b.any_of: list should have at least 1 item"),
        ({"b": {"any_of": [{"low": -2, "high": -1}] * 17}}, "b.any_of: list should have at most 16 items"),
        ({"b": float("nan")}, "b: input should be a finite number"),
        ({"duration": "10"}, "duration: input should be a valid number"),
        ({"duration": True}, "duration: input should be a valid number"),
        ({"duration": 1e6}, "duration: input should be less than or equal to 1000"),
        ({"duration": -1.0}, "duration: input should be greater than 0"),
        ({"name": "a\nb"}, "name: expected a name of 1 to 80 printable characters"),
        ({"name": 3}, "name: input should be a valid string"),
        ({"reference": {"kind": "ramp"}}, "reference.kind: input should be 'steps', 'min-jerk', 'sine' or 'sines'"),
        ({"reference": {"components": 2.0}}, "reference.components: input should be a valid integer"),
        ({"reference": {"any_of": [{"kind": "sines", "frequency": "1"}]}}, "reference.any_of[0].frequency"),
        ({"reference": [1, 2]}, "reference: expected a mapping of reference fields"),
        ({"bogus": 1}, "scenario: unknown key(s) ['bogus']"),
    ],
)
def test_scenario_fields_are_strict_and_errors_are_one_line(data, message):
    with pytest.raises(ValueError) as info:
        Scenario.from_data(data)
    text = str(info.value)
    assert message in text and "\n" not in text


def test_numpy_values_from_the_python_api_are_accepted_as_numbers():
    a = Scenario.from_data({"b": np.array([-20.0, -150.0, -150.0]), "rho": np.float64(0.1), "theta0": (1, 2, 3)})
    b = Scenario.from_data({"b": [-20.0, -150.0, -150.0], "rho": 0.1, "theta0": [1.0, 2.0, 3.0]})
    assert a == b


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"seeds": {"start": 1_000_000, "count": 10**12}}, "seeds.count: input should be less than or equal to 10000"),
        ({"seeds": [1_000_000, True]}, "seeds[1]: input should be a valid integer"),
        ({"seeds": [1_000_000, 1_000_000]}, "seeds: the list repeats the seed 1000000"),
        ({"seeds": "1000000"}, "seeds: expected {start: S, count: N} or a list of seeds"),
        ({"episodes": "2"}, "episodes: input should be a valid integer"),
        ({"dt": "0.001"}, "dt: input should be a valid number"),
        ({"dt": 5.0}, "dt: input should be less than or equal to 1"),
        ({"obs_noise": [1e300, 0.0]}, "obs_noise: expected stds of at most"),
        ({"obs_noise": [0.1]}, "obs_noise: list should have at least 2 items"),
        ({"tv_budget": {"max": 3.0, "reason": " "}}, "tv_budget.reason"),
        ({"tv_budget": {"max": True, "reason": "x"}}, "tv_budget.max: input should be a valid number"),
        ({"name": ""}, "name: expected a name of 1 to 80 printable characters"),
        ({"name": "a|b\nc"}, "name: expected a name of 1 to 80 printable characters"),
        ({"overrides": {"duration": 1000.0}, "seeds": {"start": 1_000_000, "count": 100}}, "the limit is 20000000"),
    ],
)
def test_suite_files_are_strict_and_bounded(changes, message):
    with pytest.raises(ValueError) as info:
        suite_from_data({**GOOD_SUITE, **changes}, where="suite file 'x.yaml'")
    text = str(info.value)
    assert text.startswith("suite file 'x.yaml': ") and message in text and "\n" not in text


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("a: &x [1, 2]\nb: *x\n", "uses YAML aliases"),
        ("!!python/object/apply:os.system ['touch MARKER']\n", "is not valid YAML"),
        ("name: !!python/name:os.system\n", "is not valid YAML"),
        ("[" * 5000, "is not valid YAML"),
        ("x" * (schema.MAX_FILE_BYTES + 1), "larger than the limit of 1048576 bytes"),
        (b"\xff\xfe\x00", "is not UTF-8 text"),
    ],
)
def test_hostile_data_files_are_refused_in_one_line(content, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "s.yaml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ValueError) as info:
        read_data_file(path, "suite")
    assert message in str(info.value) and "\n" not in str(info.value)
    assert not (tmp_path / "MARKER").exists()


def test_a_billion_laughs_yaml_is_refused_before_it_expands(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]
    path = tmp_path / "laughs.yaml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match="uses YAML aliases"):
        load_suite(path)


def test_vector_env_and_rollout_sizes_are_bounded_before_allocating():
    with pytest.raises(ValueError, match="num_envs: 1000000 episodes is more than the limit of 10000"):
        ThreeDofArmVectorEnv(num_envs=1_000_000)
    with pytest.raises(ValueError, match="num_envs: expected a positive integer, got True"):
        ThreeDofArmVectorEnv(num_envs=True)
    long = {"base": "randomized", "duration": 900.0}
    with pytest.raises(ValueError, match="the limit is 20000000"):
        rollout(lambda *a, **k: None, long, list(range(100)), dt=0.001)
    with pytest.raises(ValueError, match="is 9000000 control periods; the limit is 1000000"):
        gym.make(astsmc_gym.ENV_ID, scenario=long, dt=1e-4).reset(seed=0)


def test_a_long_scenario_fails_fast_under_a_memory_limit(tmp_path):
    """Run in a process limited to 2 GiB: the bound is checked before anything is allocated."""
    (tmp_path / "long.yaml").write_text("base: randomized\nduration: 1000\nreference: {hold: 0.001}\n")
    script = textwrap.dedent(
        f"""
        import resource, gymnasium as gym, astsmc_gym
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))
        try:
            gym.make(astsmc_gym.ENV_ID, scenario={str(tmp_path / "long.yaml")!r}, dt=1e-5).reset(seed=0)
        except ValueError as e:
            print("ValueError:", e)
        """
    )
    if resource.getrlimit(resource.RLIMIT_AS)[1] not in (resource.RLIM_INFINITY,) and resource.getrlimit(
        resource.RLIMIT_AS
    )[1] < (2 << 30):
        pytest.skip("the address-space limit is already below 2 GiB")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-500:]
    assert "ValueError: duration: 1000.0 s at dt = 1e-05 s is 100000000 control periods" in out.stdout


def test_the_shipped_suites_and_presets_pass_the_schema():
    for name in astsmc_gym.PRESETS:
        data = astsmc_gym.PRESETS[name].to_data()
        assert Scenario.from_data(data) == astsmc_gym.PRESETS[name]
    for path in sorted((astsmc_gym.suites.SUITE_DIR).glob("*.yaml")):
        assert load_suite(path).episodes >= 1


# --- fuzz: every rejection of a scenario mapping or a suite file is one clear line -------------

_json = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**15), 10**15) | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=12,
)
_fields = st.sampled_from([*Scenario.field_names(), "base", "bogus"])
_values = st.one_of(
    _json,
    st.floats(-1e3, 1e3),
    st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3),
    st.fixed_dictionaries({"low": st.floats(-1e3, 1e3), "high": st.floats(-1e3, 1e3)}),
    st.fixed_dictionaries({"kind": st.sampled_from(["steps", "min-jerk", "sine", "sines", "x"])}),
)


def _one_clear_line(call) -> str:
    try:
        call()
    except ValueError as e:
        text = str(e)
        assert text and "\n" not in text and len(text) < 600, text
        assert "Traceback" not in text and "pydantic" not in text.lower(), text
        return "rejected"
    return "accepted"


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.dictionaries(_fields, _values, max_size=4))
def test_fuzz_scenario_mappings_are_accepted_or_refused_in_one_line(data):
    outcome = _one_clear_line(lambda: Scenario.from_data(data))
    if outcome == "accepted":
        s = Scenario.from_data(data)
        assert math.isfinite(s.duration) and 0 < s.duration <= schema.MAX_DURATION


_suite_keys = st.sampled_from([*schema.SuiteData.model_fields, "bogus"])


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.dictionaries(_suite_keys, _json, max_size=5))
def test_fuzz_suite_files_are_accepted_or_refused_in_one_line(data, tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "suite.json"
    path.write_text(json.dumps({**GOOD_SUITE, **data}))
    _one_clear_line(lambda: load_suite(path))


def test_scenario_files_are_read_through_the_same_layer(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("base: paper-nominal\nb: '-16'\n")
    with pytest.raises(ValueError, match=r"^b: expected a number, a list of 3 numbers"):
        load_scenario(path)


@pytest.mark.parametrize("env_id", [astsmc_gym.ENV_ID, astsmc_gym.RESIDUAL_ENV_ID])
@pytest.mark.parametrize(
    "action",
    [np.array(["0.0", "0.0", "0.0"]), np.array([True, False, True]), np.array([0.0, None, 0.0], dtype=object)],
)
def test_actions_that_are_not_numbers_are_refused_even_when_they_convert(env_id, action):
    env = gym.make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be an array of volts of shape"):
        env.step(action)


@pytest.mark.parametrize("env_id", [astsmc_gym.ENV_ID, astsmc_gym.RESIDUAL_ENV_ID])
def test_a_failed_reset_is_one_line_and_the_env_recovers(env_id):
    env = gym.make(env_id)
    with pytest.raises(ValueError, match=r"^b: expected a number"):
        env.reset(options={"b": "x"})
    with pytest.raises(ValueError, match="call reset"):
        env.step(np.zeros(3, dtype=np.float32))
    env.reset(seed=0)
    obs2, reward, *_ = env.step(np.zeros(3, dtype=np.float32))
    assert np.all(np.isfinite(obs2)) and np.isfinite(reward)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"a": 1e308, "b": -1e308}, "a [deg/s^2/V]: every value must be < 1000000.0"),
        ({"b": -1e308}, "b [1/s]: every value must be > -100000.0"),
        ({"rho": 1e308}, "rho: every value must be < 100.0"),
        ({"friction": 1e308}, "friction [deg/s^2]: every value must be <= 10000000.0"),
        ({"vibration_freq": 1e308}, "vibration_freq [Hz]: every value must be <= 10000.0"),
        ({"reference": {"kind": "sine", "amplitude": 1e308}}, "reference.amplitude [deg]: every value must be <="),
        ({"reference": {"kind": "sines", "frequency": 1e300}}, "reference.frequency [Hz]: every value must be <="),
    ],
)
def test_values_that_would_overflow_the_plant_are_refused(data, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        Scenario.from_data({"base": "paper-nominal", **data})


def test_a_move_shorter_than_a_period_is_refused_at_reset_and_base_is_not_an_override():
    scenario = {"base": "paper-nominal", "reference": {"kind": "min-jerk", "hold": 1.0, "move_time": 1e-300}}
    env = gym.make(astsmc_gym.ENV_ID, scenario=scenario)
    with pytest.raises(ValueError, match=r"move_time: 1e-300 s is shorter than one control period \(0.001 s\)"):
        env.reset(seed=0)
    with pytest.raises(ValueError, match="overrides: 'base' would replace the scenario"):
        suite_from_data({**GOOD_SUITE, "overrides": {"base": "ood"}})


def test_eval_side_inputs_found_by_the_census_are_one_line(tmp_path):
    """Each of these escaped as a traceback (or was accepted) before the census."""
    import zipfile

    pytest.importorskip("stable_baselines3")

    from astsmc_eval.models import load_sb3_policy
    from astsmc_eval.policies import make_policy
    from astsmc_gym.residual_env import residual_settings

    for spec in ("json:loads", "os.path:join"):
        with pytest.raises(ValueError, match="calling it to build the policy failed"):
            make_policy(spec)
    for data in ("[]", "null", '{"policy_class": "x"}', "[" * 100_000 + "]" * 100_000):
        path = tmp_path / "m.zip"
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("data", data)
            z.writestr("policy.pth", b"")
        with pytest.raises(ValueError) as info:
            load_sb3_policy(path)
        assert "\n" not in str(info.value) and "m.zip" in str(info.value)
    for kwargs in ({"residual_limit": 10**30}, {"base_kappa": 1e308}, {"base_kappa": False}):
        with pytest.raises(ValueError, match=next(iter(kwargs))):
            residual_settings(**kwargs)


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["residual-probe", "--limit", "-1"],
        ["residual-probe", "--off", "nan"],
        ["residual-probe", "--lead", "inf"],
        ["training-figures", "run", "--seed", "-1"],
        ["training-figures", "run", "--seed", "0"],
    ],
)
def test_analysis_command_lines_fail_in_one_line(argv, capsys):
    from astsmc_eval.analysis.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("astsmc-analysis") and "\n" not in err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--seed", "4000000"], r"--seed: 4000000 needs one --suite, got 2"),  # the default: two suites
        (["--suite", "realistic-test", "--seed", "5"], r"--seed"),  # a training seed
        (["--suite", "realistic-validation"], r"'realistic-validation' is not a test suite"),
        (["--suite", "realistic-test", "--seed", "4000100"], r"4000100 is not a seed of .realistic-test."),
    ],
)
def test_training_figures_checks_suites_and_seed_before_loading(extra, message, tmp_path, capsys):
    """The figures' suites and episode are checked before the run's model is read (tmp_path
    holds none): a one-line error that names the bad value.
    """
    from astsmc_eval.analysis.cli import main

    assert main(["training-figures", str(tmp_path), "--out", str(tmp_path / "out"), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and re.search(message, err), err


def test_a_fifo_or_device_given_as_a_data_file_is_refused_without_blocking(tmp_path):
    """A FIFO would block the read forever; /dev/zero would be read up to the limit."""
    fifo = tmp_path / "suite.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match=r"suite file '.*suite\.yaml': a FIFO; expected a regular file"):
        load_suite(fifo)
    zero = tmp_path / "zero.yaml"
    zero.symlink_to("/dev/zero")
    with pytest.raises(ValueError, match="a device; expected a regular file"):
        read_data_file(zero, "scenario")
