"""The leaderboard: rows, ranking, outputs, the committed LEADERBOARD.md, bad input."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from astsmc_eval import leaderboard
from astsmc_eval.io import read_block, write_with
from astsmc_eval.policies import BUILTIN
from astsmc_gym.suites import FIRST_TEST_SEED, SUITES, TRAIN_SEEDS, VALIDATION_SEEDS, check_training_seeds, get_suite

ROOT = Path(__file__).resolve().parents[1]
REQUIRED = {
    "policy",
    "suite",
    "episodes",
    "rms_mean_deg",
    "rms_ci95_deg",
    "rms_per_joint_deg",
    "rms_cvar10_deg",
    "failure_rate",
    "tv_u",
    "effort_rms_v",
}


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("lb")
    rows = leaderboard.run(
        ["zero", "astsmc", "pid-conservative"], ["paper-nominal", "randomized-test"], episodes=3, show_progress=False
    )
    leaderboard.write_outputs(rows, out, "astsmc-leaderboard --episodes 3")
    return out, rows


def test_rows_have_the_documented_fields_and_are_ranked(small):
    _, rows = small
    assert len(rows) == 6
    for r in rows:
        assert REQUIRED <= set(r)
        assert len(r["rms_per_joint_deg"]) == 3 and r["rms_cvar10_deg"] >= r["rms_mean_deg"] - 1e-12
    for suite in ("paper-nominal", "randomized-test"):
        group = [r for r in rows if r["suite"] == suite]
        assert [r["rms_mean_deg"] for r in group] == sorted(r["rms_mean_deg"] for r in group)
    zero = next(r for r in rows if r["policy"] == "zero" and r["suite"] == "paper-nominal")
    assert zero["rms_mean_deg"] == 10.0 and zero["tv_u"] == 0.0 and zero["rms_ci95_deg"] is None
    rnd = [r for r in rows if r["suite"] == "randomized-test"]
    assert all(r["episodes"] == 3 and r["rms_ci95_deg"] > 0 for r in rnd)


def test_outputs_are_written_and_agree(small):
    out, rows = small
    data = json.loads((out / "leaderboard.json").read_text())
    assert data == json.loads(json.dumps(rows))
    csv_lines = (out / "leaderboard.csv").read_text().splitlines()
    assert csv_lines[0].startswith("policy,suite,episodes,rms_mean_deg") and len(csv_lines) == 7
    md = (out / "leaderboard.md").read_text()
    assert md.startswith("# Leaderboard") and "astsmc-leaderboard --episodes 3" in md
    assert (out / "leaderboard.png").read_bytes()[:4] == b"\x89PNG"
    assert not list(out.glob(".*"))


def table_rows(md: str) -> list[str]:
    return [line for line in md.splitlines() if line.startswith("## ") or line.startswith("| ")]


NUMBER = re.compile(r"-?\d+\.\d+")


def assert_same_to_the_last_digit(fresh: list[str], committed: list[str]) -> None:
    """The same lines, letter for letter outside the printed decimals, and each decimal within
    one unit of its last digit: a CPU with other vector units rounds a float operation of the
    plant or the policies differently, and over 10 000 periods such an episode can move a
    printed digit (on an AVX-512 machine `sac-pure`'s `realistic-test` row moved by 0.001 deg).
    """
    assert len(fresh) == len(committed)
    for a, b in zip(fresh, committed, strict=True):
        assert NUMBER.sub("#", a) == NUMBER.sub("#", b), (a, b)
        for x, y in zip(NUMBER.findall(a), NUMBER.findall(b), strict=True):
            places = len(y.split(".")[1])
            assert len(x.split(".")[1]) == places and abs(float(x) - float(y)) <= 1.0001 * 10**-places, (a, b)


def test_the_boards_comparison_allows_one_unit_in_the_last_digit_and_nothing_else():
    row = "| 8 | sac-pure | 2.260 ± 0.185 | 2.017 | 25.51 | -0.259 ± 0.392 (32/100) |"
    assert_same_to_the_last_digit([row.replace("2.017", "2.016")], [row])
    assert_same_to_the_last_digit([row.replace("25.51", "25.52")], [row])
    for changed in (
        row.replace("2.017", "2.019"),
        row.replace("25.51", "25.5"),
        row.replace("sac-pure", "sac-pur"),
        row.replace("(32/100)", "(33/100)"),
    ):
        with pytest.raises(AssertionError):
            assert_same_to_the_last_digit([changed], [row])
    with pytest.raises(AssertionError):
        assert_same_to_the_last_digit([row, row], [row])


@pytest.mark.slow
def test_committed_leaderboard_and_readme_headline_are_reproduced_from_their_seeds():
    committed = (ROOT / "LEADERBOARD.md").read_text()
    rows = leaderboard.run(leaderboard.default_policies(), list(SUITES), show_progress=False)
    fresh = leaderboard.to_markdown(rows, "")
    assert_same_to_the_last_digit(table_rows(fresh), table_rows(committed))
    readme = read_block(ROOT / "README.md", leaderboard.HEADLINE_START, leaderboard.HEADLINE_END)
    assert_same_to_the_last_digit(leaderboard.headline_block(rows).splitlines(), readme.splitlines())
    # the oracle is the floor estimate: within its suite's budget, and no row within budget below
    # it by more than the noise of the paired comparison
    for suite in SUITES:
        group = [r for r in rows if r["suite"] == suite]
        oracle = next(r for r in group if r["policy"] == "oracle")
        assert oracle["within_budget"] is not False
        for r in group:
            if r["within_budget"] is not False and r is not oracle:
                d = leaderboard.paired_vs(oracle, r)
                slack = 0.0 if d is None else max(d["ci95_deg"], 0.0)
                assert r["rms_mean_deg"] >= oracle["rms_mean_deg"] - slack, (suite, r["policy"])


@pytest.mark.slow
def test_processes_give_the_same_rows_as_one():
    policies, suites = ["astsmc", "pid-conservative", "residual-sac"], ["paper-nominal", "realistic-test"]
    one = leaderboard.run(policies, suites, episodes=4, show_progress=False, jobs=1)
    two = leaderboard.run(policies, suites, episodes=4, show_progress=False, jobs=2)
    strip = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in one]
    assert strip == [{k: v for k, v in r.items() if k != "wall_time_s"} for r in two]


def test_suite_seeds_are_test_seeds_and_training_ranges_are_disjoint_from_them():
    for name in SUITES:
        assert min(get_suite(name).seeds) >= FIRST_TEST_SEED
    assert TRAIN_SEEDS.stop <= VALIDATION_SEEDS.start and VALIDATION_SEEDS.stop <= FIRST_TEST_SEED
    check_training_seeds(TRAIN_SEEDS)
    check_training_seeds(VALIDATION_SEEDS, "validation seeds")
    with pytest.raises(ValueError, match="1000005 is a test seed"):
        check_training_seeds([3, 1_000_005])
    with pytest.raises(ValueError, match="test seed"):
        check_training_seeds(range(999_000, 1_000_001))


def test_module_attribute_policies_and_suite_files(tmp_path):
    suite = tmp_path / "mine.yaml"
    suite.write_text("name: mine\nscenario: paper-nominal\noverrides: {duration: 0.5}\nseeds: [1000007]\n")
    rows = leaderboard.run(["astsmc_baselines.smc:ASTSMC", "astsmc"], [str(suite)], show_progress=False)
    assert rows[0]["rms_mean_deg"] == rows[1]["rms_mean_deg"]  # the same controller, two specs
    assert {r["policy"] for r in rows} == {"astsmc_baselines.smc:ASTSMC", "astsmc"}


def test_sb3_model_by_path(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    import gymnasium as gym

    import astsmc_gym  # noqa: F401

    env = gym.make("ThreeDofArm-v0", max_episode_steps=50)
    model = sb3.SAC("MlpPolicy", env, learning_starts=10, policy_kwargs={"net_arch": [8]}, verbose=0, seed=0)
    model.learn(30)
    path = tmp_path / "tiny.zip"
    model.save(path)
    suite = tmp_path / "short.yaml"
    suite.write_text("name: short\nscenario: paper-nominal\noverrides: {duration: 0.2}\nseeds: [3000000]\n")
    rows = leaderboard.run([f"sb3:{path}"], [str(suite)], show_progress=False)
    assert rows[0]["policy"] == "tiny" and np.isfinite(rows[0]["rms_mean_deg"])


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--policies", "nope"], "unknown policy 'nope'; valid policies are ['stsmc', 'astsmc'"),
        (["--suites", "nope"], "unknown suite 'nope'; valid suites are ['paper-nominal'"),
        (["--policies", "sb3:/no/such/model.zip"], "no such file"),
        (["--policies", "no_such_module:thing"], "cannot import it"),
        (["--episodes", "0"], "--episodes"),
    ],
)
def test_bad_arguments_give_one_line_and_status_2(argv, message, tmp_path, capsys):
    status = leaderboard.main([*argv, "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1 and message in err
    assert not (tmp_path / "out").exists()  # nothing written


@pytest.mark.parametrize("content", [b"not a zip at all", b"PK\x03\x04truncated"])
def test_non_model_and_truncated_files_give_one_line(content, tmp_path, capsys):
    bad = tmp_path / "bad.zip"
    bad.write_bytes(content)
    status = leaderboard.main(["--policies", f"sb3:{bad}", "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1 and "not a stable-baselines3 model" in err


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name: x\nscenario: randomized\nseeds: [1]\nbogus: 1\n", "unknown key(s) ['bogus']"),
        ("name: x\nscenario: randomized\nseeds: {start: -1, count: 3}\n", "seeds.start: input should be greater than"),
        ("name: x\nscenario: randomized\nseeds: [1, 2]\nepisodes: 5\n", "episodes"),
        ("name: x\nscenario: randomized\nseeds: [1]\noverrides: {b: 5}\n", "b [1/s]"),
        ("name: x\nseeds: [1]\n", "missing key 'scenario'"),
        ("name: x\nscenario: nope\nseeds: [1]\n", "valid scenarios are"),
    ],
)
def test_bad_suite_files_are_rejected_naming_the_key(text, message, tmp_path, capsys):
    path = tmp_path / "bad-suite.yaml"
    path.write_text(text)
    status = leaderboard.main(["--suite", str(path), "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and message in err and "bad-suite.yaml" in err


def test_an_interrupted_write_leaves_no_half_written_output(tmp_path):
    target = tmp_path / "leaderboard.json"
    target.write_text("previous complete result\n")

    def interrupted(tmp: str) -> None:
        Path(tmp).write_text('{"half": ')
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_with(target, interrupted)
    assert target.read_text() == "previous complete result\n"
    assert [p.name for p in tmp_path.iterdir()] == ["leaderboard.json"]


@pytest.mark.parametrize(
    ("spec", "label"),
    [
        ("pid-conservative", "pid-conservative"),
        ("residual:runs/sac0/best_model.zip", "sac0"),
        ("residual:runs/sac0/final_model.zip", "sac0"),
        ("sb3:models/my-agent.zip:SAC", "my-agent"),
        ("residual:eval/shipped/residual-sac/model.zip", "residual-sac"),
    ],
)
def test_policy_labels_name_the_run_not_its_file(spec, label):
    from astsmc_eval.policies import policy_label

    assert policy_label(spec) == label


def run_without_rl(args: list[str], tmp_path: Path) -> subprocess.CompletedProcess:
    """``astsmc-leaderboard ARGS`` in a fresh interpreter where stable-baselines3 and torch
    cannot be imported (what a core install, ``pip install .``, has).
    """
    code = (
        "import sys\n"
        "for m in ('torch', 'stable_baselines3'): sys.modules[m] = None\n"
        "from astsmc_eval.leaderboard import main\n"
        f"sys.exit(main({args!r}))\n"
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path)


@pytest.mark.slow  # a fresh interpreter per case
def test_a_core_install_ranks_the_builtin_policies_and_says_how_to_add_the_models(tmp_path):
    res = run_without_rl(["--suites", "paper-nominal", "--out", "out", "--no-progress"], tmp_path)
    assert res.returncode == 0, res.stderr
    notice = [line for line in res.stderr.splitlines() if "rl extra" in line]
    assert len(notice) == 1 and "residual-sac" in notice[0] and "pip install 'astsmc-gym[rl]'" in notice[0]
    ranked = {r["policy"] for r in json.loads((tmp_path / "out" / "leaderboard.json").read_text())}
    assert ranked == set(BUILTIN)


@pytest.mark.slow  # a fresh interpreter per case
def test_a_core_install_refuses_a_model_in_one_line(tmp_path):
    res = run_without_rl(["--policies", "residual-sac", "--suites", "paper-nominal", "--out", "out"], tmp_path)
    err = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(err) == 1 and "needs the rl extra" in err[0]
    assert not (tmp_path / "out").exists()
