"""``astsmc-train --seeds`` on Ray: members as Ray tasks, killed workers, interrupts, resume,
``--address``, and the one-line hint without Ray.

The slow tests run the ensemble as a command (``python -m astsmc_train``), each with its own
local Ray, and compare its members with an uninterrupted ensemble of the same seeds, trained
here on one Ray for the module.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

pytest.importorskip("stable_baselines3")

from astsmc_train.cli import main
from astsmc_train.ensemble import _train_member, member_argv

#: a budget of 600 agent steps: checkpoints every 100, validation every 300 on 2 episodes
TINY = {
    "learning_starts": 100,
    "eval_freq": 300,
    "checkpoint_freq": 100,
    "eval_episodes": 2,
    "n_envs": 4,
    "batch_size": 32,
    "policy_kwargs": {"net_arch": [8, 8]},
}
SEEDS = ("3", "4")
BUDGET = 600


def ensemble_argv(out: Path, config: Path) -> list[str]:
    return [
        "--algo",
        "sac",
        "--timesteps",
        str(BUDGET),
        "--seeds",
        *SEEDS,
        "--jobs",
        "2",
        "--out",
        str(out),
        "--config",
        str(config),
        "--no-progress",
    ]


def start(argv: list[str]) -> subprocess.Popen[str]:
    """``python -m astsmc_train ARGV`` in its own session, on a Ray of its own."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    cmd = [sys.executable, "-m", "astsmc_train", *argv]
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True
    )


def finish(proc: subprocess.Popen[str], timeout: float = 600) -> tuple[int, str]:
    """Wait for ``proc``; returns its exit status and stderr. Its session is killed on a timeout."""
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise
    return proc.returncode, err


def wait_for(condition, what: str, timeout: float = 300) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def worker_pids(log: Path) -> list[int]:
    """The Ray worker pids a member's log names, oldest first."""
    return [int(p) for p in re.findall(r"Ray worker pid (\d+)", log.read_text())] if log.is_file() else []


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie has ended)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def policy_parameters(run: Path) -> dict:
    from astsmc_eval.models import load_sb3_policy

    return load_sb3_policy(run / "final_model.zip").policy.state_dict()


def assert_same_parameters(a: Path, b: Path) -> None:
    import torch

    pa, pb = policy_parameters(a), policy_parameters(b)
    assert pa.keys() == pb.keys()
    different = [k for k in pa if not torch.equal(pa[k], pb[k])]
    assert not different, f"{a} and {b} differ in {different}"


def same_curve(a: Path, b: Path) -> bool:
    """Whether the validation curves of runs ``a`` and ``b`` are the same, wall times aside."""
    import json

    def points(run: Path) -> list[dict]:
        state = json.loads((run / "validation.json").read_text())
        return [{k: v for k, v in p.items() if k != "wall_time_s"} for p in [*state["curve"], state["best"]]]

    return points(a) == points(b)


@pytest.fixture(scope="module")
def config(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("config") / "tiny.yml"
    path.write_text(yaml.safe_dump(TINY))
    return path


@pytest.fixture(scope="module")
def reference(tmp_path_factory, config) -> Path:
    """An uninterrupted ensemble of seeds 3 and 4, trained in this process on one local Ray
    (which :func:`astsmc_eval.ray_cluster.ray_session` reuses and leaves running).
    """
    ray = pytest.importorskip("ray")
    out = tmp_path_factory.mktemp("reference") / "ens"
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert main(ensemble_argv(out, config)) == 0
        assert ray.is_initialized()  # reused, not shut down
    finally:
        ray.shutdown()
    return out


# ---------------------------------------------------------------- fast: checks before anything runs


def test_a_bad_address_is_one_line_before_any_folder(tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    assert main(["--seeds", "1", "2", "--address", "not an address", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--address: expected host:port, ray://host:port, auto or local" in err
    assert "'not an address'" in err and not out.exists()
    monkeypatch.setenv("RAY_ADDRESS", "http://head")
    assert main(["--seeds", "1", "2", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "RAY_ADDRESS: expected host:port" in err and "'http://head'" in err
    assert not out.exists()


def test_a_single_run_refuses_an_address(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["--seed", "1", "--address", "head:6379", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--address: only an ensemble (--seeds) trains on Ray" in err
    assert "'head:6379'" in err and not out.exists()


def test_seeds_without_ray_name_the_scale_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails as if it were not installed
    out = tmp_path / "o"
    assert main(["--seeds", "1", "2", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err == "astsmc-train: error: this command runs on Ray: pip install 'astsmc-gym[scale]' (ray[tune], optuna)\n"
    assert not out.exists()


def test_a_members_arguments(tmp_path, monkeypatch):
    import argparse

    monkeypatch.chdir(tmp_path)
    args = argparse.Namespace(algo="td3", out="ens", timesteps=500, config="c.yml", no_base=True)
    argv = member_argv(args, 7, resume=False)
    assert argv == [
        "--algo",
        "td3",
        "--seed",
        "7",
        "--out",
        str(tmp_path / "ens" / "seed_7"),
        "--threads",
        "1",
        "--no-progress",
        "--timesteps",
        "500",
        "--config",
        str(tmp_path / "c.yml"),
        "--no-base",
    ]
    args = argparse.Namespace(algo="sac", out=str(tmp_path / "e"), timesteps=None, config=None, no_base=False)
    assert member_argv(args, 0, resume=True)[-1] == "--resume" and "--timesteps" not in member_argv(args, 0, True)


def test_a_member_task_writes_to_its_log_at_the_descriptor_level(tmp_path, capfd):
    log = tmp_path / "seed_1.log"
    log.write_text("earlier\n")
    # a member that fails at once: its error line goes to the log, not to this process's stderr
    status = _train_member(["--seed", "-1", "--out", str(tmp_path / "seed_1"), "--no-progress"], str(log))
    assert status == 2
    lines = log.read_text().splitlines()
    assert lines[0] == "earlier" and lines[1] == f"astsmc-train: Ray worker pid {os.getpid()} on {os.uname()[1]}"
    assert lines[2] == "astsmc-train: error: --seed: expected a non-negative integer, got -1"
    os.write(1, b"out again\n")
    os.write(2, b"err again\n")  # file descriptors 1 and 2 are restored
    captured = capfd.readouterr()
    assert captured.out == "out again\n" and captured.err == "err again\n"
    assert "again" not in log.read_text()


# ---------------------------------------------------------------- slow: members on Ray, killed, resumed


@pytest.mark.slow
def test_a_killed_member_is_reported_and_resumes_from_its_checkpoint(reference, config, tmp_path):
    out = tmp_path / "ens"
    proc = start(ensemble_argv(out, config))
    try:
        wait_for(lambda: list((out / "seed_4" / "checkpoints").glob("model_*_steps.json")), "seed 4's checkpoint")
        (pid,) = worker_pids(out / "seed_4.log")
        os.kill(pid, signal.SIGKILL)  # the member's Ray worker, mid-training
        assert not (out / "seed_4" / "final_model.zip").exists(), "killed too late: seed 4 had finished"
    finally:
        status, err = finish(proc)
    assert status == 2, err
    assert err.strip().splitlines()[-1] == (
        f"astsmc-train: error: members of seeds [4] failed; see {out / 'seed_4.log'} "
        "(rerun with --resume to continue them)"
    )
    assert "WorkerCrashedError" in (out / "seed_4.log").read_text()
    assert not (out / "ensemble.yml").exists() and (out / "seed_3" / "final_model.zip").is_file()
    finished = (out / "seed_3" / "final_model.zip").stat().st_mtime_ns

    status, err = finish(start(["--out", str(out), "--resume", "--no-progress"]))
    assert status == 0, err
    log = (out / "seed_4.log").read_text()
    assert re.search(r"resuming from model_\d+_steps", log) and len(worker_pids(out / "seed_4.log")) == 2
    assert (out / "seed_3" / "final_model.zip").stat().st_mtime_ns == finished  # left alone
    assert "not bit for bit" not in log
    for s in SEEDS:  # same seed, same result, on any worker; the killed member too, bit for bit
        assert_same_parameters(out / f"seed_{s}", reference / f"seed_{s}")
        assert same_curve(out / f"seed_{s}", reference / f"seed_{s}")
    from astsmc_eval.ensemble import read_manifest
    from astsmc_eval.models import load_sb3_policy

    assert load_sb3_policy(out / "seed_4" / "final_model.zip").num_timesteps == BUDGET
    assert read_manifest(out / "ensemble.yml") == [out / f"seed_{s}" / "best_model.zip" for s in SEEDS]


@pytest.mark.slow
@pytest.mark.parametrize("checkpointed", [False, True], ids=["before-checkpoints", "after-checkpoints"])
def test_sigterm_cancels_the_members_and_resume_gives_the_same_ensemble(reference, config, tmp_path, checkpointed):
    """The whole ensemble interrupted, before its members' first checkpoints (they start again
    from scratch on ``--resume``) or after them (they resume from them): either way the
    ensemble equals the uninterrupted one bit for bit.
    """
    late = tmp_path / "late.yml"  # checkpoint only at the end; checkpoints do not change training
    late.write_text(yaml.safe_dump({**TINY, "checkpoint_freq": BUDGET}))
    out = tmp_path / "ens"

    def ready() -> bool:
        if checkpointed:
            return all(any((out / f"seed_{s}" / "checkpoints").glob("model_*_steps.json")) for s in SEEDS)
        return all((out / f"seed_{s}" / "validation.json").is_file() for s in SEEDS)

    proc = start(ensemble_argv(out, config if checkpointed else late))
    try:
        wait_for(ready, "both members")
        pids = [p for s in SEEDS for p in worker_pids(out / f"seed_{s}.log")]
        proc.send_signal(signal.SIGTERM)
    finally:
        status, err = finish(proc)
    assert status == 130 and err.strip().splitlines()[-1] == "astsmc-train: interrupted", err
    assert len(pids) == 2
    wait_for(lambda: not any(alive(p) for p in pids), "the cancelled workers to end", timeout=30)
    assert not (out / "ensemble.yml").exists()
    unfinished = [s for s in SEEDS if not (out / f"seed_{s}" / "final_model.zip").exists()]
    assert unfinished, "interrupted too late: both members had finished"

    status, err = finish(start(["--out", str(out), "--resume", "--no-progress"]))
    assert status == 0, err
    for s in unfinished:
        log = (out / f"seed_{s}.log").read_text()
        if checkpointed:
            assert re.search(r"resuming from model_\d+_steps", log) and "not bit for bit" not in log
        else:
            assert "starting this run from scratch" in log
    for s in SEEDS:
        assert_same_parameters(out / f"seed_{s}", reference / f"seed_{s}")
        assert same_curve(out / f"seed_{s}", reference / f"seed_{s}")
    assert (out / "ensemble.yml").is_file()


@pytest.mark.slow
def test_a_cluster_that_does_not_answer_is_one_line_before_any_folder(config, tmp_path):
    out = tmp_path / "ens"
    status, err = finish(start([*ensemble_argv(out, config), "--address", "127.0.0.1:1"]))
    assert status == 2 and err.count("\n") == 1, err
    assert "no Ray cluster answers at '127.0.0.1:1'" in err and not out.exists()
