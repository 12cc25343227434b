"""The leaderboard's outputs and inputs under hostile conditions: the output set swapped in as
one folder (a failing writer, a full disk, SIGINT and SIGTERM at every stage), every output
path checked before any run, suites on training seeds or of one name, unique labels, Markdown
escaping, ``module:attr`` policies found in the current folder.
"""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from astsmc_baselines.classical import ZeroPolicy
from astsmc_eval import io, leaderboard
from astsmc_eval.io import read_block, replace_block, write_folder_atomic
from astsmc_eval.policies import make_policy, policy_label, policy_labels

OUTPUTS = set(leaderboard.OUTPUT_FILES)
CONSOLE = Path(sys.executable).with_name("astsmc-leaderboard")
README = f"# Title\n\nbefore\n\n{leaderboard.HEADLINE_START}\nold table\n{leaderboard.HEADLINE_END}\n\nafter\n"


def tiny_suite(folder: Path, name: str = "tiny", seeds: str = "[1000000, 1000001]", extra: str = "") -> Path:
    """A suite file of two 0.2 s episodes on test seeds."""
    path = folder / f"{name}.yaml"
    path.write_text(
        f"name: {json.dumps(name)}\nscenario: paper-nominal\noverrides: {{duration: 0.2}}\nseeds: {seeds}\n{extra}"
    )
    return path


def old_set(out: Path) -> dict[str, bytes]:
    """A previous run's outputs (recognisable bytes) in ``out``; returns them by name."""
    out.mkdir(parents=True, exist_ok=True)
    files = {name: f"old {name}\n".encode() for name in OUTPUTS}
    for name, data in files.items():
        (out / name).write_bytes(data)
    return files


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def is_new_complete_set(out: Path, old: dict[str, bytes], rows: int) -> bool:
    """Whether ``out`` holds a whole new set of ``rows`` rows, none of its files the old one's."""
    now = snapshot(out)
    if set(now) != OUTPUTS or any(now[k] == old.get(k) for k in now):
        return False
    data = json.loads(now["leaderboard.json"])
    return (
        len(data) == rows
        and now["leaderboard.md"].startswith(b"# Leaderboard")
        and now["leaderboard.png"][:4] == b"\x89PNG"
        and len(now["leaderboard.csv"].splitlines()) == rows + 1
        and len(now["episodes.csv"].splitlines()) == 1 + sum(r["episodes"] for r in data)
    )


@pytest.fixture(scope="module")
def rows(tmp_path_factory) -> list[dict]:
    folder = tmp_path_factory.mktemp("rows")
    return leaderboard.run(["zero", "astsmc"], [str(tiny_suite(folder))], show_progress=False)


# ----------------------------------------------------------------- the folder swap (io)
def test_the_new_set_replaces_the_old_one_whole_by_an_atomic_exchange(tmp_path, monkeypatch):
    out = tmp_path / "out"
    (out / "sub").mkdir(parents=True)
    (out / "a").write_text("old a")
    (out / "sub" / "b").write_text("old b")
    calls = []
    exchange = io._exchange
    monkeypatch.setattr(io, "_exchange", lambda a, b: calls.append((a, b)) or exchange(a, b))

    def writer(folder: Path) -> None:
        (folder / "a").write_text("new a")
        (folder / "c").write_text("new c")

    assert write_folder_atomic(out, writer) == out
    assert snapshot(out) == {"a": b"new a", "c": b"new c"}  # old b is gone with the old set
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    assert len(calls) == 1 and calls[0][1] == out.absolute()  # renameat2(RENAME_EXCHANGE) was used
    assert io._renameat2() is not None  # glibc has it: the exchange above really swapped


def test_without_the_exchange_two_renames_give_the_same_result(tmp_path, monkeypatch):
    monkeypatch.setattr(io, "_exchange", lambda a, b: False)
    out = tmp_path / "out"
    write_folder_atomic(out, lambda d: (d / "x").write_text("1"))  # a new folder: one rename
    assert snapshot(out) == {"x": b"1"} and oct(out.stat().st_mode & 0o777) == oct(0o777 & ~io._umask())
    write_folder_atomic(out, lambda d: (d / "y").write_text("2"))
    assert snapshot(out) == {"y": b"2"} and [p.name for p in tmp_path.iterdir()] == ["out"]


def test_a_failed_second_rename_puts_the_old_set_back(tmp_path, monkeypatch):
    monkeypatch.setattr(io, "_exchange", lambda a, b: False)
    out = tmp_path / "out"
    old = old_set(out)
    rename, seen = os.rename, []

    def second_fails(src, dst):
        seen.append(src)
        if len(seen) == 2:
            raise OSError(errno.EIO, "Input/output error", str(dst))
        rename(src, dst)

    monkeypatch.setattr(io.os, "rename", second_fails)
    with pytest.raises(OSError, match="Input/output error"):
        write_folder_atomic(out, lambda d: (d / "leaderboard.md").write_text("new"))
    assert snapshot(out) == old and [p.name for p in tmp_path.iterdir()] == ["out"]


@pytest.mark.parametrize(
    "error",
    [RuntimeError("bug"), KeyboardInterrupt(), io.Terminated("signal 15"), OSError(errno.ENOSPC, "No space left")],
    ids=["exception", "ctrl-c", "sigterm", "enospc"],
)
def test_a_writer_that_fails_midway_leaves_the_old_set_byte_identical_and_nothing_stray(error, tmp_path):
    out = tmp_path / "out"
    old = old_set(out)

    def midway(folder: Path) -> None:
        (folder / "leaderboard.json").write_text('{"half": ')
        (folder / "leaderboard.md").write_text("# new")
        raise error

    with pytest.raises(type(error)):
        write_folder_atomic(out, midway)
    assert snapshot(out) == old
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_a_full_disk_is_one_line_naming_the_file_and_that_the_old_set_is_unchanged(tmp_path):
    out = tmp_path / "out"
    old_set(out)

    def full(folder: Path) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(folder / "episodes.csv"))

    with pytest.raises(OSError) as info:
        write_folder_atomic(out, full)
    msg = info.value.strerror
    assert info.value.errno == errno.ENOSPC and "\n" not in msg
    meant, whole = str(out.absolute() / "episodes.csv"), str(out.absolute())
    assert msg == f"No space left on device writing {meant!r}; {whole!r} is unchanged"


def test_a_file_in_the_place_of_the_folder_is_refused_and_kept(tmp_path):
    (tmp_path / "out").write_text("a file")
    with pytest.raises(ValueError, match="is a file; expected a folder to replace"):
        write_folder_atomic(tmp_path / "out", lambda d: (d / "x").write_text("1"))
    assert snapshot(tmp_path) == {"out": b"a file"}


def test_a_symlinked_out_replaces_the_folder_it_points_to(tmp_path):
    real = tmp_path / "real"
    old_set(real)
    link = tmp_path / "link"
    link.symlink_to(real)
    write_folder_atomic(link, lambda d: (d / "leaderboard.md").write_text("new"))
    assert link.is_symlink() and snapshot(real) == {"leaderboard.md": b"new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]


# ------------------------------------------------------------- the leaderboard's outputs
def test_write_outputs_failing_midway_keeps_the_old_set_and_writes_no_root_md(rows, tmp_path, monkeypatch):
    out, root = tmp_path / "res" / "lb", tmp_path / "LEADERBOARD.md"
    old = old_set(out)
    wrote = []

    def plot_then_fail(rows, path):
        Path(path).write_bytes(b"\x89PNG half")
        wrote.append(sorted(p.name for p in Path(path).parent.iterdir()))
        raise RuntimeError("matplotlib died")

    monkeypatch.setattr(leaderboard, "plot", plot_then_fail)
    with pytest.raises(RuntimeError, match="matplotlib died"):
        leaderboard.write_outputs(rows, out, "cmd", root)
    assert wrote == [["episodes.csv", "leaderboard.csv", "leaderboard.json", "leaderboard.png"]]  # failed midway
    assert snapshot(out) == old and not root.exists()
    assert [p.name for p in (tmp_path / "res").iterdir()] == ["lb"]


def test_a_full_disk_during_writing_is_one_line_exit_2_and_the_old_set_root_md_and_readme_stay(
    tmp_path, monkeypatch, capsys
):
    res = tmp_path / "res"
    out, root, readme = res / "lb", res / "LEADERBOARD.md", res / "README.md"
    old = old_set(out)
    root.write_text("old root\n")
    readme.write_text(README)
    real_write = leaderboard.write_atomic

    def disk_fills(path, text):
        if Path(path).name == "episodes.csv":
            Path(path).write_text(text[: len(text) // 2])
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real_write(path, text)

    monkeypatch.setattr(leaderboard, "write_atomic", disk_fills)
    argv = ["--policies", "zero", "--suites", str(tiny_suite(tmp_path)), "--out", str(out)]
    status = leaderboard.main([*argv, "--root-md", str(root), "--readme", str(readme), "--no-progress", "--jobs", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1
    assert "No space left on device" in err[0] and "episodes.csv" in err[0] and "is unchanged" in err[0]
    assert snapshot(out) == old and root.read_text() == "old root\n" and readme.read_text() == README
    assert sorted(p.name for p in res.iterdir()) == ["LEADERBOARD.md", "README.md", "lb"]


def test_a_run_writes_the_set_then_root_md_and_readme(tmp_path, capsys):
    res = tmp_path / "res"
    out, root, readme = res / "lb", res / "LEADERBOARD.md", res / "README.md"
    old = old_set(out)
    readme.write_text(README)
    argv = ["--policies", "zero", "astsmc", "--suites", str(tiny_suite(tmp_path)), "--out", str(out), "--jobs", "1"]
    assert leaderboard.main([*argv, "--root-md", str(root), "--readme", str(readme), "--no-progress"]) == 0
    assert is_new_complete_set(out, old, rows=2)
    assert root.read_text() == (out / "leaderboard.md").read_text()
    text = readme.read_text()
    assert text.startswith("# Title\n\nbefore\n\n") and text.endswith("\n\nafter\n") and "old table" not in text
    assert "| astsmc |" in read_block(readme, leaderboard.HEADLINE_START, leaderboard.HEADLINE_END)
    assert sorted(p.name for p in res.iterdir()) == ["LEADERBOARD.md", "README.md", "lb"]


# ----------------------------------------------------------------- killed while it runs
SCRIPT = """
import os, signal, sys, time
from pathlib import Path
import astsmc_eval.io as io
from astsmc_eval import leaderboard

signal.signal(signal.SIGINT, signal.default_int_handler)  # a background job may start with SIGINT ignored
stage, marker = os.environ["STAGE"], Path(os.environ["MARKER"])


def hold(fn, before=True, seconds=60.0):
    def wrapped(*args, **kwargs):
        if not before:
            out = fn(*args, **kwargs)
        marker.write_text(stage)
        time.sleep(seconds)  # the signal lands here
        return fn(*args, **kwargs) if before else out
    return wrapped


if stage == "evaluating":
    leaderboard.evaluate = hold(leaderboard.evaluate)
elif stage == "writing":  # json, both csv and the png written into the temporary folder, the md not yet
    leaderboard.plot = hold(leaderboard.plot, before=False)
elif stage == "swapping":  # the new set in place, the old one not yet removed: signals are held back
    remove, calls = io._remove, []
    def slow_remove(path):
        calls.append(path)
        if len(calls) == 1:
            marker.write_text(stage)
            time.sleep(1.5)
        remove(path)
    io._remove = slow_remove
elif stage == "readme":  # the set swapped in, the README not yet rewritten
    leaderboard.replace_block = hold(leaderboard.replace_block)
sys.exit(leaderboard.main(sys.argv[1:]))
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("stage", ["evaluating", "writing", "swapping", "readme"])
def test_a_killed_run_leaves_the_old_set_or_the_new_one_and_nothing_stray(stage, sig, tmp_path):
    script, marker = tmp_path / "run.py", tmp_path / "marker"
    script.write_text(SCRIPT)
    res = tmp_path / "res"
    out, readme = res / "lb", res / "README.md"
    old = old_set(out)
    readme.write_text(README)
    argv = ["--policies", "zero", "--suites", str(tiny_suite(tmp_path)), "--out", str(out), "--readme", str(readme)]
    env = {**os.environ, "STAGE": stage, "MARKER": str(marker)}
    proc = subprocess.Popen(
        [sys.executable, str(script), *argv, "--no-progress", "--jobs", "1"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert marker.exists(), proc.communicate(timeout=5)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    lines = err.strip().splitlines()
    expected = {
        signal.SIGINT: (130, "astsmc-leaderboard: interrupted"),
        signal.SIGTERM: (143, "astsmc-leaderboard: terminated"),
    }
    assert (proc.returncode, lines[-1:]) == (expected[sig][0], [expected[sig][1]]), err
    assert "Traceback" not in err
    if stage in ("evaluating", "writing"):
        assert snapshot(out) == old
    else:
        assert is_new_complete_set(out, old, rows=1)
    assert readme.read_text() == README  # the README comes last: never reached
    assert sorted(p.name for p in res.iterdir()) == ["README.md", "lb"]  # no temporary folder or file


# ------------------------------------------------------ every output path, before any run
@pytest.fixture
def no_run(monkeypatch):
    def spy(*args, **kwargs):
        raise AssertionError("a policy was evaluated")

    monkeypatch.setattr(leaderboard, "evaluate", spy)


def bad_paths(tmp: Path) -> list[tuple[list[str], str]]:
    """(arguments, what the one-line error must say) for every kind of bad output path."""
    (tmp / "a-file").write_text("x")
    (tmp / "foreign").mkdir()
    (tmp / "foreign" / "notes.txt").write_text("mine")
    (tmp / "nested").mkdir()
    (tmp / "nested" / "sub").mkdir()
    (tmp / "no-markers.md").write_text("# README\n")
    (tmp / "twice.md").write_text(README + leaderboard.HEADLINE_START + "\n")
    (tmp / "reversed.md").write_text(f"{leaderboard.HEADLINE_END}\n{leaderboard.HEADLINE_START}\n")
    (tmp / "binary.md").write_bytes(b"\xff\xfe" + README.encode())
    (tmp / "ok.md").write_text(README)
    old_set(tmp / "lb")
    (tmp / "lb" / "leaderboard.md").write_text(README)  # a previous run's file, with markers
    out = ["--out", str(tmp / "lb")]
    return [
        (["--out", str(tmp / "a-file")], "--out: " + repr(str(tmp / "a-file")) + " is a file"),
        (["--out", str(tmp / "a-file" / "lb")], "lies under the file"),
        (["--out", str(tmp / "foreign")], "holds ['notes.txt']"),
        (["--out", str(tmp / "nested")], "holds ['sub']"),
        (["--out", "."], "is the current folder or holds it"),
        (["--out", str(tmp.parent)], "is the current folder or holds it"),
        ([*out, "--root-md", str(tmp / "foreign")], "--root-md: " + repr(str(tmp / "foreign")) + " is a folder"),
        ([*out, "--root-md", str(tmp / "a-file" / "L.md")], "--root-md: " + repr(str(tmp / "a-file" / "L.md"))),
        ([*out, "--root-md", str(tmp / "lb" / "L.md")], "lies inside --out"),
        ([*out, "--readme", str(tmp / "missing.md")], "--readme: " + repr(str(tmp / "missing.md")) + " does not exist"),
        ([*out, "--readme", str(tmp / "foreign")], "--readme: " + repr(str(tmp / "foreign")) + " is a folder"),
        (
            [*out, "--readme", str(tmp / "no-markers.md")],
            "no <!-- leaderboard:start --> ... <!-- leaderboard:end --> block",
        ),
        ([*out, "--readme", str(tmp / "twice.md")], "appears 2 times"),
        ([*out, "--readme", str(tmp / "reversed.md")], "block to update"),
        ([*out, "--readme", str(tmp / "binary.md")], "not UTF-8 text"),
        ([*out, "--readme", str(tmp / "lb" / "leaderboard.md")], "lies inside --out"),
        ([*out, "--readme", str(tmp / "ok.md"), "--root-md", str(tmp / "ok.md")], "are the same file"),
    ]


def test_every_bad_output_path_is_one_line_exit_2_before_any_run(tmp_path, monkeypatch, capsys, no_run):
    cases = bad_paths(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    for argv, message in cases:
        status = leaderboard.main(["--policies", "zero", "--suites", "paper-nominal", *argv, "--no-progress"])
        err = capsys.readouterr().err.strip().splitlines()
        assert (status, len(err)) == (2, 1), (argv, err)
        assert message in err[0], (argv, err)
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before  # nothing written
    assert len(cases) == 17


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_an_out_whose_folder_refuses_new_entries_is_refused_before_any_run(tmp_path, capsys, no_run):
    locked = tmp_path / "locked"
    old_set(locked / "lb")
    locked.chmod(0o500)
    try:
        status = leaderboard.main(["--policies", "zero", "--suites", "paper-nominal", "--out", str(locked / "lb")])
    finally:
        locked.chmod(0o700)
    err = capsys.readouterr().err.strip()
    assert status == 2 and "cannot be replaced" in err and "refuses new files" in err


# ------------------------------------------------------------------------------ suites
def test_suites_on_training_or_validation_seeds_or_of_one_name_are_refused_before_any_run(tmp_path, capsys, no_run):
    (tmp_path / "b").mkdir()
    cases = [
        ([str(tiny_suite(tmp_path, "train", "[5]"))], "suite 'train': seed 5 is a training seed"),
        ([str(tiny_suite(tmp_path, "val", "{start: 900000, count: 2}"))], "seed 900000 is a validation seed"),
        ([str(tiny_suite(tmp_path, "mixed", "[1000000, 3]"))], "seed 3 is a training seed"),
        (["randomized-validation"], "suite 'randomized-validation': seed 900000 is a validation seed"),
        (
            [str(tiny_suite(tmp_path, "same")), str(tiny_suite(tmp_path / "b", "same"))],
            f"two suites are named 'same': {str(tmp_path / 'same.yaml')!r} and {str(tmp_path / 'b' / 'same.yaml')!r}",
        ),
        (
            ["paper-nominal", "paper-nominal"],
            "two suites are named 'paper-nominal': 'paper-nominal' and 'paper-nominal'",
        ),
        (
            ["paper-nominal", str(tiny_suite(tmp_path, "paper-nominal"))],
            f"two suites are named 'paper-nominal': 'paper-nominal' and {str(tmp_path / 'paper-nominal.yaml')!r}",
        ),
    ]
    for suites, message in cases:
        status = leaderboard.main(
            ["--policies", "zero", "--suites", *suites, "--out", str(tmp_path / "o"), "--no-progress"]
        )
        err = capsys.readouterr().err.strip().splitlines()
        assert (status, len(err)) == (2, 1) and message in err[0], (suites, err)
        assert suites[0] in err[0]  # the source is named
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------ labels
@pytest.mark.parametrize(
    ("spec", "label"),
    [
        ("sb3:model.zip", "here"),  # the folder it is in, not ""
        ("sb3:./model.zip", "here"),
        ("sb3:../here/best_model.zip:SAC", "here"),
        ("sb3:/model.zip", "model"),  # no folder to go by
        ("sb3:logs/sac/ThreeDofArmResidual-v0_1/ThreeDofArmResidual-v0.zip", "sac/ThreeDofArmResidual-v0_1"),
        ("sb3:logs/sac/ThreeDofArmResidual-v0_1/best_model.zip", "sac/ThreeDofArmResidual-v0_1"),
        ("residual:ensA/seed_0/best_model.zip", "ensA/seed_0"),
        ("residual:runs/ens/ensemble.yml", "ens"),
        ("sb3:my.zip.d/agent.zip", "agent"),
        ("sb3:a/b.zip:PPO", "b"),
    ],
)
def test_labels_are_never_empty_and_name_the_run(spec, label, tmp_path, monkeypatch):
    (tmp_path / "here").mkdir()
    monkeypatch.chdir(tmp_path / "here")
    assert policy_label(spec) == label


def test_specs_of_one_label_are_told_apart_by_their_parent_folders():
    cases = {
        ("residual:ensA/seed_0/best_model.zip", "residual:ensB/seed_0/best_model.zip"): ["ensA/seed_0", "ensB/seed_0"],
        ("residual:a/run/best_model.zip", "residual:b/run/best_model.zip", "astsmc"): ["a/run", "b/run", "astsmc"],
        ("residual:x/a/run/model.zip", "residual:y/a/run/model.zip"): ["x/a/run", "y/a/run"],
        ("residual:x/run/best_model.zip", "residual:x/run/final_model.zip"): ["run/best_model", "run/final_model"],
        ("sb3:x/run/model.zip", "residual:x/run/model.zip"): ["sb3:x/run/model.zip", "residual:x/run/model.zip"],
        ("sb3:runs/astsmc/model.zip", "astsmc"): ["runs/astsmc", "astsmc"],  # a built-in keeps its name
        ("sb3:runs/oracle.zip",): ["runs/oracle"],  # never taken for the built-in oracle (gap closed)
        ("mymod:Policy", "other.mod:Policy"): ["mymod:Policy", "other.mod:Policy"],
    }
    for specs, labels in cases.items():
        got = policy_labels(list(specs))
        assert [got[s] for s in specs] == labels
        assert all(got.values()) and len(set(got.values())) == len(specs)


@pytest.mark.parametrize(
    ("specs", "message"),
    [
        (["astsmc", "astsmc"], "'astsmc' is given twice"),
        (["sb3:a/model.zip", "sb3:./a/model.zip"], "'sb3:a/model.zip' and 'sb3:./a/model.zip' are the same policy"),
        (["residual:e", "residual:e/ensemble.yml"], "are the same policy"),
        (["sb3:m.zip", "sb3:m.zip:SAC"], "are the same policy"),
        (["zero", ""], "policy: expected a name"),
    ],
)
def test_a_policy_given_twice_is_one_line_before_any_run(specs, message, tmp_path, capsys, no_run):
    status = leaderboard.main(["--policies", *specs, "--suites", "paper-nominal", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert (status, len(err)) == (2, 1) and message in err[0]
    assert not (tmp_path / "o").exists()


def test_rows_of_two_models_of_one_label_get_their_unique_labels(tmp_path, monkeypatch):
    monkeypatch.setattr(leaderboard, "make_policy", lambda spec, dt, suite=None: ZeroPolicy(dt=dt))
    specs = ["residual:a/seed_0/best_model.zip", "residual:b/seed_0/best_model.zip", "residual:c/run/best_model.zip"]
    got = leaderboard.run(specs, [str(tiny_suite(tmp_path))], show_progress=False)
    assert sorted(r["policy"] for r in got) == ["a/seed_0", "b/seed_0", "run"]
    assert all(r["rms_mean_deg"] == got[0]["rms_mean_deg"] for r in got)  # the same policy three times
    assert [r["rank"] for r in got] == [1, 1, 1] and [r["tied_with_above"] for r in got] == [False, True, True]


# ---------------------------------------------------------------------------- Markdown
HOSTILE = [
    "a|b\nc",
    "`code` ``two``",
    "<script>alert(1)</script>",
    "<!-- leaderboard:end -->",
    "[click](javascript:alert(1))",
    "*bold* _it_ ~~gone~~",
    "back\\slash\\|",
    "cr\r\nlf\ttab\x1b[31m",
    "&amp; &#124;",
    "line\u2028sep",
]


def hostile_rows(rows: list[dict], name: str, label: str) -> list[dict]:
    out = []
    for r in rows:
        extra = {"tv_budget": 1.0, "budget_reason": name + " reason", "within_budget": False}
        out.append({**r, "suite": name, "policy": label if r["policy"] == "zero" else r["policy"], **extra})
    return leaderboard.rank(out, reference="astsmc")


def render(md: str) -> list:
    markdown_it = pytest.importorskip("markdown_it")
    return markdown_it.MarkdownIt("commonmark", {"html": True}).enable(["table", "strikethrough"]).parse(md)


def flat(text: str) -> str:
    """``text`` with its line breaks and control characters as single spaces."""
    return " ".join(re.sub(r"[\x00-\x1f\x7f\u2028]", " ", text).split())


def check_markdown(md: str, label: str, suite: str, tables: int, rows_per_table: int, code_spans: int = 0) -> None:
    """Rendered as GFM: no raw HTML (but a headline block's markers), no link or emphasis,
    ``code_spans`` code spans (the command's),
    ``tables`` tables of ``rows_per_table`` body rows with as many cells as their header, the
    label and the suite shown as they are (line breaks as spaces).
    """
    tokens = render(md)
    markers = (
        [leaderboard.HEADLINE_START, leaderboard.HEADLINE_END] if md.startswith(leaderboard.HEADLINE_START) else []
    )
    assert [t.content.strip() for t in tokens if t.type.startswith("html")] == markers  # the block's own only
    inline = [c for t in tokens if t.type == "inline" for c in (t.children or [])]
    assert not [c.type for c in inline if c.type.startswith(("html", "link", "em", "strong", "s_", "image"))]
    assert sum(c.type == "code_inline" for c in inline) == code_spans
    assert sum(t.type == "table_open" for t in tokens) == tables
    assert sum(t.type == "tr_open" for t in tokens) == tables * (rows_per_table + 1)
    cells, in_row, widths = 0, False, []
    for t in tokens:
        if t.type == "tr_open":
            cells, in_row = 0, True
        elif t.type in ("th_open", "td_open"):
            cells += 1
        elif t.type == "tr_close" and in_row:
            widths.append(cells)
    shown = [
        flat("".join(c.content for c in (t.children or []) if c.type in ("text", "text_special")))
        for t in tokens
        if t.type == "inline"
    ]
    assert flat(label) in shown and any(flat(suite) in s for s in shown), (label, suite, shown)
    assert len(set(widths[: rows_per_table + 1])) == 1


@pytest.mark.parametrize("text", HOSTILE)
def test_user_text_cannot_break_the_tables_or_inject_html(text, rows):
    ranked = hostile_rows(rows, "S " + text, "P " + text)
    md = leaderboard.to_markdown(ranked, "astsmc-leaderboard --policies " + text)
    assert len([line for line in md.splitlines() if line.startswith("| ")]) == 1 + 2  # header + 2 rows
    check_markdown(md, "P " + text, "S " + text, tables=1, rows_per_table=2, code_spans=1)
    block = leaderboard.headline_block(ranked)
    assert block.count(leaderboard.HEADLINE_END) == 1 and block.count(leaderboard.HEADLINE_START) == 1
    check_markdown(block, "P " + text, "S " + text, tables=1, rows_per_table=2)


def test_the_command_is_shown_literally_in_one_code_span():
    md = leaderboard.to_markdown([], "astsmc-leaderboard --suites 'a|b\nc' `x` ``y``")
    line = next(line for line in md.splitlines() if line.startswith("Generated by"))
    assert line.startswith("Generated by ``` astsmc-leaderboard --suites 'a|b\\nc' `x` ``y`` ```. RMS")
    code = [c for t in render(md) if t.type == "inline" for c in (t.children or []) if c.type == "code_inline"]
    assert [c.content for c in code] == ["astsmc-leaderboard --suites 'a|b\\nc' `x` ``y``"]


def test_a_run_with_a_hostile_suite_and_label_writes_sound_markdown_readme_and_png(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(leaderboard, "make_policy", lambda spec, dt, suite=None: ZeroPolicy(dt=dt))
    suite = tmp_path / "hostile.yaml"
    suite.write_text(
        'name: "a|b `c` $x$ <b>"\nscenario: paper-nominal\noverrides: {duration: 0.2}\nseeds: [1000000, 1000001]\n'
        'tv_budget: {max: 5, reason: "<img src=x onerror=alert(1)> | `x`"}\n'
    )
    res = tmp_path / "res"
    res.mkdir()
    readme = res / "README.md"
    readme.write_text(README)
    spec = "residual:runs/we|rd $1$ <i>/best_model.zip"
    argv = ["--policies", spec, "astsmc", "--suites", str(suite), "--out", str(res / "lb"), "--readme", str(readme)]
    assert leaderboard.main([*argv, "--no-progress", "--jobs", "1"]) == 0, capsys.readouterr().err
    data = json.loads((res / "lb" / "leaderboard.json").read_text())
    assert {r["policy"] for r in data} == {"we|rd $1$ <i>", "astsmc"} and data[0]["suite"] == "a|b `c` $x$ <b>"
    md = (res / "lb" / "leaderboard.md").read_text()
    check_markdown(md, "we|rd $1$ <i>", "a|b `c` $x$ <b>", tables=1, rows_per_table=2, code_spans=1)
    assert "Why 5 V/s: &lt;img src=x onerror=alert(1)&gt; \\| \\`x\\`." in md
    block = read_block(readme, leaderboard.HEADLINE_START, leaderboard.HEADLINE_END)
    check_markdown(block, "we|rd $1$ <i>", "a|b `c` $x$ <b>", tables=1, rows_per_table=2)
    assert (res / "lb" / "leaderboard.png").read_bytes()[:4] == b"\x89PNG"  # "$" did not start mathtext
    replace_block(readme, leaderboard.HEADLINE_START, leaderboard.HEADLINE_END, block)  # still one block
    assert readme.read_text().endswith("\n\nafter\n")


# ------------------------------------------------------------ module:attr from the cwd
MODULE = '''
from astsmc_baselines.classical import ZeroPolicy


class Policy(ZeroPolicy):
    """A user's policy in a file of the current folder."""
'''


def test_module_attribute_specs_are_imported_from_the_current_folder_and_sys_path_restored(tmp_path, monkeypatch):
    (tmp_path / "mymod_in_cwd.py").write_text(MODULE)
    monkeypatch.chdir(tmp_path)
    path = list(sys.path)
    policy = make_policy("mymod_in_cwd:Policy", dt=0.002)
    assert type(policy).__name__ == "Policy" and policy.dt == 0.002 and sys.path == path
    monkeypatch.chdir(tmp_path.parent)
    with pytest.raises(ValueError, match="'nowhere_mod:Policy': cannot import it"):
        make_policy("nowhere_mod:Policy")
    assert sys.path == path


def test_the_console_script_finds_a_module_of_the_current_folder(tmp_path):
    (tmp_path / "mymod.py").write_text(MODULE)
    suite = tiny_suite(tmp_path)
    argv = [str(CONSOLE), "--policies", "mymod:Policy", "--suites", str(suite), "--no-progress", "--jobs", "1"]
    res = subprocess.run([*argv, "--out", "out"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    data = json.loads((tmp_path / "out" / "leaderboard.json").read_text())
    assert [r["policy"] for r in data] == ["mymod:Policy"] and data[0]["tv_u"] == 0.0
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    res = subprocess.run([*argv, "--out", "o2"], cwd=elsewhere, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "'mymod:Policy': cannot import it" in res.stderr and not (elsewhere / "o2").exists()


def test_an_output_path_that_refuses_files_fails_before_the_run_even_for_root(tmp_path):
    """/proc refuses new files whatever os.access says (the census ran as root)."""
    from astsmc_eval.io import check_writable

    with pytest.raises(ValueError, match=r"--root-md: '/proc/no-such/out' is not writable \('/proc' refuses"):
        check_writable("/proc/no-such/out", "--root-md", "a file", is_file=True)
    assert check_writable(tmp_path / "new" / "x.md", "--root-md", "a file", is_file=True)
    assert list(tmp_path.iterdir()) == []  # the probe leaves nothing
