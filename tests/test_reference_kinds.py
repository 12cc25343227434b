"""Each episode's reference kind: drawn with the reference, reported by the vector env and the
rollout, kept per episode by the leaderboard (its step metrics over a mixed suite's step
episodes), and the split of a paired comparison by kind (``astsmc-analysis paired
--by-reference``).
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils import seeding

from astsmc_eval.analysis import paired
from astsmc_eval.leaderboard import evaluate
from astsmc_eval.policies import make_policy
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.params import DT
from astsmc_gym.references import REFERENCE_KINDS, ReferenceRow, ReferenceSpec
from astsmc_gym.scenarios import PRESETS, draw_episode
from astsmc_gym.suites import get_suite
from astsmc_gym.vector_env import ThreeDofArmVectorEnv

MIXED = get_suite("realistic-test").head(12)  # the first 12 episodes: 5 steps, 4 min-jerk, 3 sines


def shape_of(row: ReferenceRow) -> str:
    """What the trajectory itself is, from its arrays (independent of the label)."""
    if np.any(row.amplitude != 0):
        return "sines" if row.amplitude.shape[1] > 1 else "sine"
    return "min-jerk" if row.move_steps > 0 else "steps"


@pytest.mark.parametrize("kind", REFERENCE_KINDS)
def test_a_drawn_reference_carries_its_spec_s_kind(kind):
    extra = {"amplitude": 5.0} if kind in ("sine", "sines") else {}
    row = ReferenceSpec(kind=kind, **extra).sample(np.random.default_rng(3), 10.0, DT)
    assert row.kind == kind == shape_of(row)


def test_a_mixture_labels_each_episode_with_the_spec_it_drew():
    mix = PRESETS["realistic"].reference
    rows = [mix.sample(np.random.default_rng(s), 10.0, DT) for s in range(60)]
    assert {r.kind for r in rows} == {"steps", "min-jerk", "sines"}
    assert all(r.kind == shape_of(r) for r in rows)


def test_a_reference_row_rejects_an_unknown_kind_in_one_line():
    z = np.zeros((3, 1))
    with pytest.raises(ValueError, match=r"^reference kind: 'ramp' is not one of \['steps'"):
        ReferenceRow(
            starts=z.astype(np.int64), targets=z, move_steps=0.0, dt=DT, amplitude=z, omega=z, phase=z, kind="ramp"
        )


def test_the_vector_env_reports_each_sub_env_s_kind_and_updates_only_the_rows_it_resets():
    seeds = list(MIXED.seeds[:6])
    env = ThreeDofArmVectorEnv(num_envs=6, scenario=MIXED.scenario, dt=DT, max_episode_steps=None)
    assert env.reference_kinds == ("",) * 6
    env.reset(seed=seeds)
    drawn = [draw_episode(MIXED.scenario, seeding.np_random(s)[0], DT)[0].reference for s in seeds]
    assert env.reference_kinds == tuple(r.kind for r in drawn)
    assert env.reference_kinds == tuple(shape_of(r) for r in drawn)
    before = env.reference_kinds
    mask = np.array([True, False, False, False, False, False])
    env.reset(seed=[MIXED.seeds[11], None, None, None, None, None], options={"reset_mask": mask})
    again = draw_episode(MIXED.scenario, seeding.np_random(MIXED.seeds[11])[0], DT)[0].reference.kind
    assert env.reference_kinds == (again, *before[1:])
    env.close()


def test_the_rollout_keeps_the_kinds_in_episode_order():
    r = rollout(make_policy("zero", dt=DT), MIXED.scenario, MIXED.seeds, dt=DT, overrides={"duration": 0.1})
    drawn = [draw_episode(MIXED.scenario, seeding.np_random(s)[0], DT)[0].reference.kind for s in MIXED.seeds]
    assert r.kinds == tuple(drawn) and len(set(drawn)) == 3


@pytest.fixture(scope="module")
def pid_row():
    return evaluate("pid-tuned", MIXED)


def test_the_board_s_step_metrics_come_from_a_mixed_suite_s_step_episodes(pid_row):
    env = MIXED.env_settings
    r = rollout(
        make_policy("pid-tuned", dt=env["dt"], suite=MIXED.name), MIXED.scenario, MIXED.seeds, record=True, **env
    )
    steps = np.array([k == "steps" for k in r.kinds])
    assert 0 < steps.sum() < steps.size
    over, settle = metrics.step_response(r.theta[steps], r.theta_ref[steps], env["dt"])
    assert pid_row["overshoot_pct"] == pytest.approx(float(np.nanmean(over)), rel=1e-12)
    assert pid_row["settling_time_s"] == pytest.approx(float(np.nanmean(settle)), rel=1e-12)
    assert pid_row["episode_reference"] == list(r.kinds)


def test_a_suite_without_step_episodes_has_no_step_metrics():
    row = evaluate("pid-tuned", get_suite("tracking-test").head(4))
    assert set(row["episode_reference"]) <= {"min-jerk", "sines"}
    assert row["overshoot_pct"] is None and row["settling_time_s"] is None


def test_the_split_by_kind_is_the_board_s_episodes_regrouped(pid_row):
    rows = paired.compare(["pid-tuned", "astsmc"], MIXED.name, episodes=12, by_reference=True)
    ast = evaluate("astsmc", MIXED)
    kinds = np.array(pid_row["episode_reference"])
    ref, other = np.array(pid_row["episode_rms_deg"]), np.array(ast["episode_rms_deg"])
    assert [r["reference_kind"] for r in rows] == ["all", *dict.fromkeys(kinds.tolist())]
    for r in rows:
        m = np.ones(kinds.size, bool) if r["reference_kind"] == "all" else kinds == r["reference_kind"]
        assert r["episodes"] == m.sum() == r["rms"].n
        assert r["reference_rms_deg"] == pytest.approx(ref[m].mean(), rel=1e-12)
        assert r["rms_deg"] == pytest.approx(other[m].mean(), rel=1e-12)
        expect = metrics.paired(ref[m], other[m])
        assert (r["rms"].mean, r["rms"].wins) == (pytest.approx(expect.mean, rel=1e-12), expect.wins)
        assert r["share"] == pytest.approx(ref[m].sum() / ref.sum(), rel=1e-12)
    assert sum(r["share"] for r in rows[1:]) == pytest.approx(1.0, rel=1e-12)
    steps = next(r for r in rows if r["reference_kind"] == "steps")
    assert steps["share"] > 0.9  # the steps' RMS decides the mixed suite's mean


def test_the_cli_prints_a_block_per_kind_and_only_with_the_flag(capsys):
    assert paired.main(["zero", "astsmc", "--suite", MIXED.name, "--episodes", "6", "--by-reference"]) == 0
    out = capsys.readouterr().out.splitlines()
    heads = [line for line in out if line.startswith("reference kind ")]
    kinds = dict.fromkeys(MIXED.scenario.sample(seeding.np_random(s)[0], DT).reference.kind for s in MIXED.seeds[:6])
    assert [h.split(":")[0].removeprefix("reference kind ") for h in heads] == list(kinds)
    assert all(" episodes, " in h and "% of zero's summed RMS" in h for h in heads)
    assert paired.main(["zero", "astsmc", "--suite", MIXED.name, "--episodes", "2"]) == 0
    assert not [line for line in capsys.readouterr().out.splitlines() if line.startswith("reference kind ")]


def test_the_markdown_has_a_table_by_kind_for_a_mixed_suite_only(pid_row):
    from astsmc_eval import leaderboard

    ast = evaluate("astsmc", MIXED)
    one_kind = evaluate("astsmc", get_suite("randomized-test").head(3))
    md = leaderboard.to_markdown(leaderboard.rank([pid_row, ast, one_kind]), "cmd")
    mixed, steps_only = (s.splitlines() for s in md.split("\n## ")[1:])
    order = list(dict.fromkeys(pid_row["episode_reference"]))
    counts = [pid_row["episode_reference"].count(k) for k in order]
    head = "| rank | policy | " + " | ".join(f"{k} ({n}) [deg]" for k, n in zip(order, counts, strict=True)) + " |"
    assert head in mixed and sorted(counts) == [3, 4, 5] and sum(counts) == MIXED.episodes
    table = mixed[mixed.index(head) + 2 :][:2]
    for line, row in zip(table, leaderboard.rank([pid_row, ast]), strict=True):
        rms, kinds = np.array(row["episode_rms_deg"]), np.array(row["episode_reference"])
        cells = [f"{rms[kinds == k].mean():.3f}" for k in order]
        assert line == f"| {row['rank']} | {row['policy']} | " + " | ".join(cells) + " |"
    assert not any("by the kind of each episode's reference" in line for line in steps_only)


def test_both_envs_hand_out_the_kind_at_a_reset_and_the_vector_env_at_an_autoreset():
    import gymnasium as gym

    import astsmc_gym  # noqa: F401  (registers the env)

    seed = MIXED.seeds[0]
    env = gym.make("ThreeDofArm-v0", scenario="realistic")
    _, info = env.reset(seed=seed)
    want = draw_episode(PRESETS["realistic"], seeding.np_random(seed)[0], DT)[0].reference.kind
    assert info["reference_kind"] == want
    env.close()
    venv = ThreeDofArmVectorEnv(num_envs=2, scenario="realistic", dt=DT, max_episode_steps=2)
    _, info = venv.reset(seed=[seed, seed])
    assert list(info["reference_kind"]) == [want, want] and info["_reference_kind"].all()
    for _ in range(2):
        _, _, _, truncated, info = venv.step(np.zeros((2, 3), np.float32))
    assert truncated.all() and "reference_kind" not in info
    _, _, _, _, info = venv.step(np.zeros((2, 3), np.float32))  # the autoreset: new episodes start
    assert info["_reference_kind"].all() and tuple(info["reference_kind"]) == venv.reference_kinds
    venv.close()


def test_by_kind_masks_each_kind_in_first_seen_order():
    from astsmc_gym.evaluation import by_kind

    masks = by_kind(["sines", "steps", "sines", "min-jerk"])
    assert list(masks) == ["sines", "steps", "min-jerk"]
    assert [m.tolist() for m in masks.values()] == [
        [True, False, True, False],
        [False, True, False, False],
        [False, False, False, True],
    ]
    assert by_kind([]) == {}
