"""The leaderboard's statistics: per-episode values, paired comparisons against a reference,
ties, the TV(u) budget, the gap closed towards the oracle, and the suites' env settings.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from astsmc_eval import leaderboard
from astsmc_eval.policies import make_policy
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.suites import load_suite


def suite_file(tmp_path: Path, name: str, body: str) -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"name: {name}\n{body}")
    return str(path)


def hand_paired(a, b):
    """d = b - a per episode: mean, Student-t half-width, wins (b < a), n; by hand."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    n = d.size
    half = stats.t.ppf(0.975, n - 1) * d.std(ddof=1) / math.sqrt(n) if n > 1 else math.nan
    return float(d.mean()), float(half), int((d < 0).sum()), n


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    """Four 1 s episodes of the randomized scenario, four policies, written out."""
    tmp = tmp_path_factory.mktemp("stats")
    suite = suite_file(
        tmp, "short", "scenario: randomized\noverrides: {duration: 1.0}\nseeds: {start: 1000000, count: 4}\n"
    )
    rows = leaderboard.run(["zero", "astsmc", "pid-conservative", "astsmc-equal-slope"], [suite], show_progress=False)
    out = tmp / "out"
    leaderboard.write_outputs(rows, out, "astsmc-leaderboard --suites short.yaml")
    return rows, out


def test_rows_keep_their_episodes_and_the_means_are_theirs(short):
    rows, _ = short
    for r in rows:
        assert r["seeds"] == list(range(1_000_000, 1_000_004))
        e = np.array(r["episode_rms_deg"])
        assert e.shape == (4,) and r["rms_mean_deg"] == pytest.approx(e.mean(), rel=1e-12)
        assert r["rms_ci95_deg"] == pytest.approx(stats.t.ppf(0.975, 3) * e.std(ddof=1) / 2, rel=1e-12)
        assert r["tv_u"] == pytest.approx(np.mean(r["episode_tv_u"]), rel=1e-12, abs=1e-15)
        assert r["within_budget"] is None and r["tv_budget"] is None


def test_paired_comparisons_match_a_hand_computation(short):
    rows, _ = short
    ref = next(r for r in rows if r["policy"] == "astsmc")
    assert ref["paired_vs_reference"] is None and ref["reference"] == "astsmc"
    for r in rows:
        if r is ref:
            continue
        p = r["paired_vs_reference"]
        mean, half, wins, n = hand_paired(ref["episode_rms_deg"], r["episode_rms_deg"])
        assert p["reference"] == "astsmc" and p["n"] == n == 4 and p["wins"] == wins
        assert p["mean_deg"] == pytest.approx(mean, rel=1e-12)
        assert p["mean_deg"] == pytest.approx(r["rms_mean_deg"] - ref["rms_mean_deg"], rel=1e-9)
        assert p["ci95_deg"] == pytest.approx(half, rel=1e-12)
    zero = next(r for r in rows if r["policy"] == "zero")
    pid = next(r for r in rows if r["policy"] == "pid-conservative")
    assert zero["paired_vs_reference"]["mean_deg"] > 0 and zero["paired_vs_reference"]["wins"] == 0
    assert pid["paired_vs_reference"]["mean_deg"] < 0 and pid["paired_vs_reference"]["wins"] == 4


def test_ranks_and_ties_in_the_rows_follow_the_paired_interval_to_the_row_above(short):
    rows, _ = short
    assert [r["rms_mean_deg"] for r in rows] == sorted(r["rms_mean_deg"] for r in rows)
    assert rows[0]["rank"] == 1 and rows[0]["tied_with_above"] is False
    for i in range(1, len(rows)):
        mean, half, _, _ = hand_paired(rows[i - 1]["episode_rms_deg"], rows[i]["episode_rms_deg"])
        expected = mean - half <= 0 <= mean + half
        assert rows[i]["tied_with_above"] is expected
        assert rows[i]["rank"] == (rows[i - 1]["rank"] if expected else i + 1)


def row(policy: str, rms, suite: str = "s", within: bool | None = None, **extra) -> dict:
    rms = [float(x) for x in rms]
    return {
        "policy": policy,
        "suite": suite,
        "episodes": len(rms),
        "seeds": list(range(len(rms))),
        "episode_rms_deg": rms,
        "rms_mean_deg": float(np.mean(rms)),
        "rms_ci95_deg": None if len(rms) < 2 else metrics.ci95(np.array(rms)),
        "within_budget": within,
        **extra,
    }


def test_ties_on_crafted_rows():
    a = np.array([1.0, 2.0, 3.0, 4.0])
    b = a + np.array([0.3, -0.2, 0.25, -0.25])  # d mean 0.025, spread 0.28: the interval holds 0
    c = b + np.array([1.0, 1.1, 0.9, 1.05])  # d mean 1.01, spread 0.08: it does not
    d = c + np.array([0.5, -0.5, 0.4, -0.3])  # holds 0 again: tied with c, so it shares c's rank
    for x, y, holds in ((a, b, True), (b, c, False), (c, d, True)):
        mean, half, _, _ = hand_paired(x, y)
        assert (abs(mean) <= half) is holds
        p = metrics.paired(x, y)
        assert p.mean == pytest.approx(mean) and p.ci95 == pytest.approx(half)
    ranked = [row("a", a), row("b", b), row("c", c), row("d", d)]
    assert leaderboard.ties(ranked) == [(1, False), (1, True), (3, False), (3, True)]
    # rank() gives the same, and sorts first
    out = leaderboard.rank([ranked[2], ranked[0], ranked[3], ranked[1]])
    assert [(r["policy"], r["rank"], r["tied_with_above"]) for r in out] == [
        ("a", 1, False),
        ("b", 1, True),
        ("c", 3, False),
        ("d", 3, True),
    ]


def test_ties_never_cross_the_budget_line_and_one_episode_ties_only_when_equal():
    same = [2.0, 3.0, 4.0]
    assert leaderboard.ties([row("a", same, within=True), row("b", same, within=False)]) == [(1, False), (2, False)]
    assert leaderboard.ties([row("a", same, within=False), row("b", same, within=False)]) == [(1, False), (1, True)]
    assert leaderboard.ties([row("a", [1.5]), row("b", [1.5]), row("c", [1.5000001])]) == [
        (1, False),
        (1, True),
        (3, False),
    ]


def test_paired_vs_reference_is_none_for_the_reference_and_for_one_episode():
    rows = leaderboard.rank([row("astsmc", [1.0, 2.0, 3.0]), row("pid", [0.5, 1.8, 2.0])], reference="astsmc")
    ast, pid = (next(r for r in rows if r["policy"] == p) for p in ("astsmc", "pid"))
    assert ast["paired_vs_reference"] is None
    mean, half, wins, n = hand_paired([1.0, 2.0, 3.0], [0.5, 1.8, 2.0])
    assert pid["paired_vs_reference"] == pytest.approx(
        {"reference": "astsmc", "mean_deg": mean, "ci95_deg": half, "wins": wins, "n": n}
    )
    one = leaderboard.rank([row("astsmc", [1.0]), row("pid", [0.5])], reference="astsmc")
    assert all(r["paired_vs_reference"] is None and r["reference"] == "astsmc" for r in one)
    assert all(r["paired_vs_reference"] is None and r["reference"] is None for r in leaderboard.rank(one))


def test_gap_closed_is_0_for_astsmc_and_1_for_the_oracle():
    rows = leaderboard.rank(
        [row("astsmc", [9.0, 11.0]), row("oracle", [3.0, 5.0]), row("pid", [6.0, 8.0]), row("zero", [15.0, 17.0])]
    )
    gap = {r["policy"]: r["gap_closed"] for r in rows}
    assert gap == pytest.approx({"astsmc": 0.0, "oracle": 1.0, "pid": 0.5, "zero": -1.0})
    assert all(r["gap_closed"] is None for r in leaderboard.rank([row("astsmc", [9.0]), row("pid", [6.0])]))
    assert all(r["gap_closed"] is None for r in leaderboard.rank([row("astsmc", [9.0]), row("oracle", [9.0])]))
    assert leaderboard.gap_closed(7.0, 9.0, 5.0) == 0.5 and leaderboard.gap_closed(7.0, None, 5.0) is None


def markdown_rows(**over) -> list[dict]:
    """Crafted rows of two suites, complete enough for the Markdown and the headline."""
    base = {
        "rms_per_joint_deg": [1.0, 2.0, 3.0],
        "rms_cvar10_deg": 1.0,
        "failure_rate": 0.0,
        "tv_u": 5.0,
        "effort_rms_v": 1.0,
        "overshoot_pct": None,
        "settling_time_s": None,
        "tv_budget": 30.0,
        "budget_reason": "3 x ASTSMC's",
    }
    big = [
        row("smc", [3.0, 3.5, 4.0], suite="big", within=False, **{**base, "tv_u": 400.0}),
        row("astsmc", [9.0, 10.0, 11.0], suite="big", within=True, **base),
        row("oracle", [4.0, 5.0, 6.0], suite="big", within=True, **base),
        row("pid", [4.1, 4.9, 6.1], suite="big", within=True, **base),
    ]
    one = [row(p, [x], suite="one", **{**base, "tv_budget": None}) for p, x in (("astsmc", 2.0), ("pid", 1.0))]
    return leaderboard.rank(one + big, reference="astsmc")


def test_markdown_marks_budget_ties_paired_and_gap():
    rows = markdown_rows()
    assert [(r["policy"], r["rank"], r["tied_with_above"]) for r in rows if r["suite"] == "big"] == [
        ("oracle", 1, False),
        ("pid", 1, True),
        ("astsmc", 3, False),
        ("smc", 4, False),
    ]
    md = leaderboard.to_markdown(rows, "cmd")
    assert "paired Student t" in md
    assert "## big (3 episodes, TV(u) budget 30 V/s)" in md and "Why 30 V/s: 3 x ASTSMC's." in md
    one, big = (section.splitlines() for section in md.split("\n## ")[1:])
    header = next(line for line in big if line.startswith("| rank"))
    assert header.endswith("| settling [s] | vs astsmc [deg] | gap closed |")
    big = [line for line in big if line.startswith("| ")][-4:]
    assert big[0].startswith("| 1 | oracle |") and big[0].endswith(" | -5.000 ± 0.000 (3/3) | 1.00 |")
    assert big[1].startswith("| =1 | pid |") and big[2].startswith("| 3 | astsmc |")
    assert big[2].endswith(" | reference | 0.00 |")
    assert big[3].startswith("| 4 | smc |") and "| 400.00 (over budget) |" in big[3]
    assert big[3].endswith(" | -6.500 ± 1.242 (3/3) | 1.30 |")
    # the one-episode suite, without a budget: neither a paired nor a gap column, no budget line
    assert one[0] == "one (1 episode)" and not any("budget" in line for line in one)
    assert next(line for line in one if line.startswith("| rank")).endswith("| settling [s] |")


def test_headline_orders_by_the_suite_of_most_episodes_and_marks_rows():
    block = leaderboard.headline_block(markdown_rows())
    lines = block.splitlines()
    assert lines[0] == leaderboard.HEADLINE_START and lines[-1] == leaderboard.HEADLINE_END
    assert lines[1] == "| policy | big [deg] | one [deg] |"
    body = [line for line in lines if line.startswith("| ") and not line.startswith("| policy")]
    assert [line.split(" | ")[0][2:] for line in body] == ["oracle", "pid", "astsmc", "smc"]
    assert body[0] == "| oracle | 5.000 ± 2.484 (gap 1.00) |  |"
    assert body[1].startswith("| pid | =5.033 ± ") and "(gap 0.99)" in body[1] and body[1].endswith(" | 1.000 |")
    assert body[3].startswith("| smc | 3.500 ± 1.242 (gap 1.30) (over budget) |")
    assert '"=": tied' in block and "over budget: over the suite's TV(u) budget" in block


def test_episodes_csv_has_one_line_per_episode_and_row_and_averages_to_the_row(short):
    rows, out = short
    with (out / "episodes.csv").open() as f:
        lines = list(csv.DictReader(f))
    assert list(lines[0]) == ["suite", "policy", "seed", "reference", "rms_deg", "tv_u_v_per_s"]
    assert len(lines) == sum(r["episodes"] for r in rows) == 16
    for r in rows:
        mine = [x for x in lines if x["policy"] == r["policy"] and x["suite"] == r["suite"]]
        assert [int(x["seed"]) for x in mine] == r["seeds"]
        assert [x["reference"] for x in mine] == r["episode_reference"] == ["steps"] * 4  # randomized: steps
        assert np.mean([float(x["rms_deg"]) for x in mine]) == pytest.approx(r["rms_mean_deg"], rel=1e-12)
        assert np.mean([float(x["tv_u_v_per_s"]) for x in mine]) == pytest.approx(r["tv_u"], rel=1e-12, abs=1e-15)
    flat = (out / "leaderboard.csv").read_text()
    header = flat.splitlines()[0].split(",")
    assert not set(leaderboard.EPISODE_KEYS) & set(header) and "[" not in flat
    assert {"rank", "tied_with_above", "within_budget", "gap_closed", "vs_reference_mean_deg"} <= set(header)
    data = json.loads((out / "leaderboard.json").read_text())
    assert all(d["episode_rms_deg"] == r["episode_rms_deg"] for d, r in zip(data, rows, strict=True))
    assert not list(out.glob(".*"))  # atomic writes leave no temporary file


def test_an_over_budget_row_ranks_after_a_within_budget_row_of_larger_rms(tmp_path):
    suite = suite_file(
        tmp_path,
        "budget",
        "scenario: paper-perturbed\noverrides: {duration: 1.0}\nseeds: [3000001, 3000002]\n"
        'tv_budget: {max: 5.0, reason: "test"}\n',
    )
    rows = leaderboard.run(["smc", "astsmc"], [suite], show_progress=False)
    assert [r["policy"] for r in rows] == ["astsmc", "smc"]
    ast, smc = rows
    assert smc["rms_mean_deg"] < ast["rms_mean_deg"]  # smc tracks better here, but chatters
    assert smc["tv_u"] > 100 and smc["within_budget"] is False and smc["rank"] == 2
    assert ast["tv_u"] <= 5.0 and ast["within_budget"] is True and ast["rank"] == 1
    assert not smc["tied_with_above"] and smc["tv_budget"] == 5.0 and smc["budget_reason"] == "test"
    md = leaderboard.to_markdown(rows, "cmd")
    assert "TV(u) budget 5 V/s" in md and "Why 5 V/s: test." in md
    assert next(line for line in md.splitlines() if "| smc |" in line).count("(over budget)") == 1


def test_an_unknown_reference_is_one_line_before_any_run(tmp_path, capsys, monkeypatch):
    def no_run(*args, **kwargs):
        raise AssertionError("ran a policy")

    monkeypatch.setattr(leaderboard, "evaluate", no_run)
    out = tmp_path / "out"
    argv = [
        "--policies",
        "astsmc",
        "pid-conservative",
        "--reference",
        "nope",
        "--suites",
        "paper-nominal",
        "--out",
        str(out),
    ]
    status = leaderboard.main([*argv, "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1 and "--reference" in err and "'nope'" in err
    assert not out.exists()


def test_the_reference_defaults_to_astsmc_only_when_it_is_ranked(tmp_path):
    suite = suite_file(
        tmp_path, "ref", "scenario: randomized\noverrides: {duration: 0.3}\nseeds: [1000005, 1000006, 1000007]\n"
    )
    rows = leaderboard.run(["pid-conservative", "zero"], [suite], show_progress=False)
    assert all(r["reference"] is None and r["paired_vs_reference"] is None for r in rows)
    assert "vs " not in leaderboard.to_markdown(rows, "cmd").split("## ref")[1]
    rows = leaderboard.run(["pid-conservative", "zero"], [suite], show_progress=False, reference="zero")
    pid = next(r for r in rows if r["policy"] == "pid-conservative")
    assert pid["paired_vs_reference"]["reference"] == "zero" and pid["paired_vs_reference"]["wins"] == 3
    with pytest.raises(ValueError, match="--reference: 'astsmc' is not among the policies"):
        leaderboard.run(["pid-conservative", "zero"], [suite], show_progress=False, reference="astsmc")


def test_a_suite_s_env_settings_reach_the_rollout(tmp_path):
    body = "scenario: randomized\noverrides: {duration: 0.5}\nseeds: [1000011, 1000012]\n"
    plain = suite_file(tmp_path, "plain", body)
    coarse = suite_file(tmp_path, "coarse", body + "dt: 0.002\nu_max: 5\nobs_noise: [0.05, 0.5]\n")
    rows = leaderboard.run(["pid-conservative"], [plain, coarse], show_progress=False)
    p, c = (next(r for r in rows if r["suite"] == s) for s in ("plain", "coarse"))
    assert (p["dt_s"], p["u_max_v"], p["obs_noise"]) == (0.001, 10.0, [0.0, 0.0])
    assert (c["dt_s"], c["u_max_v"], c["obs_noise"]) == (0.002, 5.0, [0.05, 0.5])
    assert p["env_steps"] == 1000 and c["env_steps"] == 500  # dt doubled: half the steps
    s = load_suite(coarse)
    r = rollout(
        make_policy("pid-conservative", dt=0.002), s.scenario, s.seeds, dt=0.002, u_max=5.0, obs_noise=(0.05, 0.5)
    )
    assert c["episode_rms_deg"] == metrics.rms_score(r.error).tolist()
    assert np.abs(r.u).max() <= 5.0 and c["rms_mean_deg"] != p["rms_mean_deg"]


def test_the_progress_total_uses_each_suite_s_dt_and_is_reached(tmp_path, monkeypatch):
    import tqdm

    seen = {}

    class Bar:
        def __init__(self, total, **kwargs):
            seen["total"], seen["done"] = total, 0

        def update(self, n):
            seen["done"] += n

        def set_postfix_str(self, text):
            pass

        def close(self):
            pass

    monkeypatch.setattr(tqdm, "tqdm", Bar)
    body = "scenario: randomized\noverrides: {duration: 0.25}\nseeds: [1000001, 1000002]\n"
    suites = [suite_file(tmp_path, "fine", body), suite_file(tmp_path, "coarse", body + "dt: 0.002\n")]
    leaderboard.run(["zero"], suites, show_progress=True)
    assert seen == {"total": 250 * 2 + 125 * 2, "done": 250 * 2 + 125 * 2}


def test_the_paired_tool_scores_a_row_as_the_leaderboard_does():
    """astsmc-analysis paired builds each policy for the suite (a tuned row's gains for that
    test suite) and runs the suite's env settings (sensing, delay): its means are the board's.
    """
    from astsmc_eval.analysis.paired import compare
    from astsmc_eval.leaderboard import evaluate
    from astsmc_gym.suites import get_suite

    suite = get_suite("realistic-test").head(3)
    (row,) = compare(["pid-tuned", "dob-tuned"], "realistic-test", episodes=3)
    assert row["reference_rms_deg"] == evaluate("pid-tuned", suite)["rms_mean_deg"]
    assert row["rms_deg"] == evaluate("dob-tuned", suite)["rms_mean_deg"]
