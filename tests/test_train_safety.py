"""astsmc-train's safety: nothing from a run folder executes on --resume, hostile or corrupt
checkpoints are skipped, a run folder has one writer, resume rewinds to its checkpoint, a
finished run is left alone, and the CLI reports the steps it ran.

Every payload below is live: a control shows that the unsafe reader (pickle, torch.load
without weights_only, np.load with allow_pickle, yaml.unsafe_load, SB3's json_to_data) runs
it and writes its marker file; the tests then show that astsmc-train never does.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import io
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")
import torch

from astsmc_eval.models import MAX_SPACE_ELEMENTS, check_zip, load_sb3_policy
from astsmc_train.checkpoints import Checkpoint, load_latest, rewind
from astsmc_train.cli import build, main

torch.set_num_threads(1)

TINY = {
    "n_envs": 2,
    "learning_starts": 50,
    "checkpoint_freq": 100,
    "eval_freq": 100,
    "eval_episodes": 1,
    "per_joint": False,
    "joint_weights": None,
    "batch_size": 32,
    "buffer_size": 2000,
    "policy_kwargs": {"net_arch": [16, 16]},
}


class Payload:
    """Unpickled, it writes ``marker``: what a hostile file would do instead."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('pwned')",))


def write_config(path: Path, **extra) -> Path:
    path.write_text(yaml.safe_dump({**TINY, **extra}))
    return path


def cli(*argv: str) -> int:
    return main([*argv, "--threads", "1", "--no-progress"])


@pytest.fixture(scope="module")
def base_run(tmp_path_factory) -> Path:
    """A finished SAC run of 300 steps: checkpoints at 100, 200, 300; validations at 2, 102,
    202 and 300.
    """
    tmp = tmp_path_factory.mktemp("base")
    out = tmp / "run"
    assert (
        cli("--algo", "sac", "--timesteps", "300", "--out", str(out), "--config", str(write_config(tmp / "t.yml"))) == 0
    )
    return out


@pytest.fixture
def killed(base_run, tmp_path) -> Path:
    """The base run as a SIGKILL during its checkpoint at 300 leaves it: no final model, and
    the newest checkpoint without its sidecar (so 200 is the last complete one).
    """
    run = tmp_path / "run"
    shutil.copytree(base_run, run)
    (run / "final_model.zip").unlink()
    return run


@pytest.fixture
def marker(tmp_path) -> Path:
    return tmp_path / "PWNED"


def fresh(run: Path):
    """The run's env and fresh-model factory, as a resume builds them."""
    params = yaml.safe_load((run / "config.yml").read_text())
    return build(argparse.Namespace(algo="sac", seed=0, threads=1), params, run)


def resume_latest(run: Path):
    """``load_latest`` on the run's checkpoints: (model, checkpoint, validation state)."""
    built = fresh(run)
    return load_latest(run / "checkpoints", built.make_model, built.model)


def replace_member(path: Path, name: str, data: bytes | None) -> None:
    """Rewrite the zip ``path`` with member ``name`` replaced by ``data`` (added if new,
    removed if None).
    """
    with zipfile.ZipFile(path) as z:
        members = {i.filename: z.read(i.filename) for i in z.infolist()}
    if data is None:
        members.pop(name)
    else:
        members[name] = data
    with zipfile.ZipFile(path, "w") as z:
        for n, d in members.items():
            z.writestr(n, d)


def torch_bytes(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def snapshot(folder: Path) -> dict[str, tuple[str, int]]:
    """Every file under ``folder``: its sha256 and mtime [ns]."""
    return {
        str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


# ---------------------------------------------------------------- the payloads are live


def test_the_payloads_run_when_read_unsafely(tmp_path, base_run):
    """Controls: each hostile input below does run its code through the unsafe reader."""
    from stable_baselines3.common.save_util import json_to_data

    def fired(name: str, read) -> bool:
        m = tmp_path / name
        read(m)
        return m.exists()

    assert fired("pickle", lambda m: pickle.loads(pickle.dumps(Payload(m))))
    assert fired("torch", lambda m: torch.load(io.BytesIO(torch_bytes(Payload(m))), weights_only=False))

    def npz(m):
        buf = io.BytesIO()
        np.savez(buf, observations=np.array([Payload(m)], dtype=object))
        buf.seek(0)
        np.load(buf, allow_pickle=True)["observations"]

    assert fired("npz", npz)
    assert fired("yaml", lambda m: yaml.unsafe_load(f"!!python/object/apply:os.system ['touch {m}']"))

    def sb3_data(m):
        with zipfile.ZipFile(base_run / "checkpoints" / "model_200_steps.zip") as z:
            data = json.loads(z.read("data"))
        json_to_data(json.dumps(hostile_data(data, m)))

    assert fired("sb3", sb3_data)


def hostile_data(data: dict, marker: Path) -> dict:
    """SB3's ``data`` JSON with a cloudpickled payload in two ``:serialized:`` entries, as SB3
    would serialise it (base64 of cloudpickle).
    """
    import cloudpickle

    evil = base64.b64encode(cloudpickle.dumps(Payload(marker))).decode()
    data = dict(data)
    data["learning_rate"] = {**data["learning_rate"], ":serialized:": evil}
    data["evil"] = {":type:": "<class 'Payload'>", ":serialized:": evil}
    return data


# ---------------------------------------------------------------- hostile checkpoints


def test_a_pickle_payload_in_the_checkpoints_data_is_never_read(killed, marker, capsys):
    """By design the ``data`` member (cloudpickled entries) is never opened on resume: the
    checkpoint resumes, and the payload does not run.
    """
    ckpt = killed / "checkpoints" / "model_300_steps.zip"
    with zipfile.ZipFile(ckpt) as z:
        data = json.loads(z.read("data"))
    replace_member(ckpt, "data", json.dumps(hostile_data(data, marker)).encode())
    model, found, _ = resume_latest(killed)
    assert found is not None and found.steps == 300 and model.num_timesteps == 300
    assert "skipping" not in capsys.readouterr().err
    assert not marker.exists()
    load_sb3_policy(ckpt)  # the evaluation loader does not unpickle it either
    assert not marker.exists()


@pytest.mark.parametrize("member", ["policy.pth", "actor.optimizer.pth", "pytorch_variables.pth"])
def test_a_pickled_object_in_a_weights_file_is_skipped(killed, marker, member, capsys):
    ckpt = killed / "checkpoints" / "model_300_steps.zip"
    replace_member(ckpt, member, torch_bytes({"weights": Payload(marker)}))
    model, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 200 and model.num_timesteps == 200  # the one before
    assert "skipping checkpoint model_300_steps: UnpicklingError: Weights only load failed" in err
    assert len([line for line in err.splitlines() if "skipping" in line]) == 1
    assert not marker.exists()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda z: replace_member(z, "evil.pth", torch_bytes({})), "unexpected member(s) ['evil.pth']"),
        (lambda z: replace_member(z, "critic.optimizer.pth", None), "missing member(s) ['critic.optimizer.pth']"),
        # cut in half, the zip's last directory is a stored .pth's (a zip itself): refused all the same
        (lambda z: z.write_bytes(z.read_bytes()[: z.stat().st_size // 2]), "ValueError: checkpoint file"),
        (lambda z: z.write_bytes(z.read_bytes()[:-30]), "ValueError: checkpoint file"),
        (lambda z: z.write_bytes(b"not a zip at all"), "not a readable zip archive"),
        (
            lambda z: replace_member(z, "pytorch_variables.pth", torch_bytes({"log_ent_coef": torch.zeros(5)})),
            "log_ent_coef: expected a torch.float32 tensor of shape (1,)",
        ),
        (lambda z: replace_member(z, "pytorch_variables.pth", torch_bytes([1, 2])), "expected the tensors"),
        (lambda z: replace_member(z, "policy.pth", torch_bytes({"x": torch.zeros(1)})), "RuntimeError"),
    ],
)
def test_a_corrupt_model_zip_is_skipped(killed, edit, message, capsys):
    edit(killed / "checkpoints" / "model_300_steps.zip")
    model, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 200 and model.num_timesteps == 200
    assert "skipping checkpoint model_300_steps: " in err and message in err


def declare_size(path: Path, member: str, size: int) -> None:
    """Patch the central directory of ``path`` so that ``member`` declares ``size`` bytes."""
    raw = bytearray(path.read_bytes())
    i = raw.find(b"PK\x01\x02")
    while i >= 0:
        name_len = int.from_bytes(raw[i + 28 : i + 30], "little")
        if raw[i + 46 : i + 46 + name_len].decode() == member:
            raw[i + 24 : i + 28] = size.to_bytes(4, "little")
            path.write_bytes(bytes(raw))
            return
        i = raw.find(b"PK\x01\x02", i + 4)
    raise AssertionError(member)


def test_zip_bombs_are_refused_before_reading(killed, tmp_path, capsys):
    """A member declaring 1 GiB, and one inflating 1000 times, fail before a byte is read."""
    big = tmp_path / "big.zip"
    shutil.copy(killed / "best_model.zip", big)
    declare_size(big, "policy.pth", 2**30)
    with pytest.raises(ValueError, match=r"^model file .*big\.zip'.*declare 1024 MiB uncompressed.*limit of 512 MiB$"):
        load_sb3_policy(big)
    dense = tmp_path / "dense.zip"
    with zipfile.ZipFile(dense, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("data", b"\0" * 8 * 2**20)
        z.writestr("policy.pth", b"")
    with pytest.raises(ValueError, match=r"member 'data' inflates \d+ times, more than the limit of 100$"):
        load_sb3_policy(dense)
    many = tmp_path / "many.zip"
    with zipfile.ZipFile(many, "w") as z:
        for i in range(100):
            z.writestr(f"m{i}", b"")
    with pytest.raises(ValueError, match=r"100 members, more than the limit of 64"):
        check_zip(many, "x")
    declare_size(killed / "checkpoints" / "model_300_steps.zip", "policy.pth", 2**30)
    _, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 200 and "skipping checkpoint model_300_steps: ValueError: checkpoint file" in err
    assert "limit of 512 MiB" in err


def test_a_huge_stored_space_is_one_line_not_an_allocation(base_run, tmp_path):
    model = tmp_path / "m.zip"
    shutil.copy(base_run / "final_model.zip", model)
    with zipfile.ZipFile(model) as z:
        data = json.loads(z.read("data"))
    data["observation_space"]["_shape"] = [100000, 100000]
    replace_member(model, "data", json.dumps(data).encode())
    with pytest.raises(ValueError) as e:
        load_sb3_policy(model)
    msg = str(e.value)
    assert "\n" not in msg and "m.zip" in msg and "observation_space has shape [100000, 100000]" in msg
    assert f"limit of {MAX_SPACE_ELEMENTS}" in msg
    data["observation_space"]["_shape"] = [-3]
    replace_member(model, "data", json.dumps(data).encode())
    with pytest.raises(ValueError, match=r"observation_space has shape \[-3\]; expected non-negative integers"):
        load_sb3_policy(model)


# ---------------------------------------------------------------- hostile replay buffers


def test_a_pickled_replay_buffer_is_never_opened(killed, marker, capsys):
    """SB3's ``.pkl`` buffers (a payload here, beside the checkpoint resumed and newer) are ignored."""
    folder = killed / "checkpoints"
    for steps in (200, 300, 400):
        (folder / f"model_replay_buffer_{steps}_steps.pkl").write_bytes(pickle.dumps(Payload(marker)))
    (folder / "model_replay_buffer_300_steps.npz").unlink()  # only the pickle is left for 300
    model, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 200 and model.replay_buffer.pos == 200 // 2  # 100 steps of 2 sub-envs, the last one too
    assert "skipping checkpoint model_300_steps: ValueError" in err and "model_replay_buffer_300_steps.npz" in err
    assert not marker.exists()


def buffer_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def rewrite_npz(path: Path, **arrays) -> None:
    with open(path, "wb") as f:
        np.savez(f, **arrays)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda a, m: {**a, "rewards": np.array([Payload(m)] * len(a["rewards"]), dtype=object)},
            "Object arrays cannot be loaded when allow_pickle=False",
        ),
        (
            lambda a, m: {**a, "observations": a["observations"].astype(np.float64)},
            "observations: expected float32 of shape (150, 2, 33), got float64 (150, 2, 33)",
        ),
        (lambda a, m: {**a, "actions": a["actions"][:10]}, "actions: expected float32 of shape (150, 2, 3)"),
        (lambda a, m: {k: v for k, v in a.items() if k != "dones"}, "expected ['actions', 'dones'"),
        (lambda a, m: {**a, "extra": np.zeros(3)}, "9 members, more than the limit of 8"),
        (lambda a, m: {**{k: v for k, v in a.items() if k != "dones"}, "extra": a["dones"]}, "'extra'"),
        (lambda a, m: {**a, "pos": np.int64(5000)}, "pos: expected 0 to 1000, got 5000"),
        (lambda a, m: {**a, "pos": np.float32(3)}, "pos and full: expected an int64 and a bool scalar"),
    ],
)
def test_a_bad_npz_replay_buffer_is_skipped(killed, marker, change, message, capsys):
    path = killed / "checkpoints" / "model_replay_buffer_300_steps.npz"
    rewrite_npz(path, **change(buffer_arrays(path), marker))
    model, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 200 and model.num_timesteps == 200
    assert "skipping checkpoint model_300_steps: ValueError: checkpoint file" in err and message in err
    assert not marker.exists()


def test_an_oversized_npz_is_refused_before_reading(killed, capsys):
    path = killed / "checkpoints" / "model_replay_buffer_300_steps.npz"
    arrays = buffer_arrays(path)
    arrays["observations"] = np.zeros((1000, 2, 33 * 10), np.float32)  # 10 times the buffer's arrays
    rewrite_npz(path, **arrays)
    _, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 200 and "model_replay_buffer_300_steps.npz'" in err and "MiB, more than the limit of" in err


def test_the_buffer_restores_exactly(killed):
    model, found, _ = resume_latest(killed)
    saved = buffer_arrays(killed / "checkpoints" / "model_replay_buffer_300_steps.npz")
    assert found.steps == 300
    rb = model.replay_buffer
    assert rb.pos == int(saved["pos"]) and rb.full == bool(saved["full"])
    np.testing.assert_array_equal(rb.observations[: rb.pos], saved["observations"])
    assert not rb.observations[rb.pos :].any()  # the rest as a fresh buffer's
    assert model._n_updates == json.loads((killed / "checkpoints" / "model_300_steps.json").read_text())["n_updates"]


# ---------------------------------------------------------------- hostile env and random states


def state_file(run: Path, steps: int = 300) -> Path:
    return run / "checkpoints" / f"model_state_{steps}_steps.npz"


def nan_at_start(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    a.reshape(-1)[0] = np.nan
    return a


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda a, m: {**a, "last_obs": np.array([Payload(m)] * 2, dtype=object)},
            "last_obs: Object arrays cannot be loaded when allow_pickle=False",
        ),
        (lambda a, m: {**a, "last_obs": a["last_obs"][:1]}, "last_obs: expected float32 of shape (2, 33), got"),
        (lambda a, m: {**a, "last_obs": nan_at_start(a["last_obs"])}, "last_obs: expected finite values"),
        (lambda a, m: {**a, "env_actions": nan_at_start(a["env_actions"])}, "env_actions: expected finite values"),
        (
            lambda a, m: {**a, "env_actions": np.zeros((2001, 2, 3), np.float32)},
            "env_actions: expected float32 of shape (L, 2, 3) with L <= 2000 (one episode), got (2001, 2, 3)",
        ),
        (lambda a, m: {**a, "env_actions": a["env_actions"][..., :2]}, "env_actions: expected float32 of shape"),
        (
            lambda a, m: {**a, "env_actions": np.zeros((10**6, 2, 3), np.float32)},
            "the file is 23 MiB, more than the limit of 1 MiB",
        ),
        (lambda a, m: {**a, "env_starts": a["env_starts"] + 1000}, "env_starts: expected steps from 0 to 150"),
        (lambda a, m: {**a, "torch_rng": a["torch_rng"].astype(np.int64)}, "torch_rng: expected uint8 of shape"),
        (lambda a, m: {**a, "numpy_rng_key": np.zeros(624, np.uint32)}, "numpy_rng_key: all zero"),
        (lambda a, m: {**a, "python_rng": np.full(625, 700, np.uint32)}, "python_rng: expected a position of at most"),
        (lambda a, m: {**a, "monitor_lengths": -a["monitor_lengths"] - 1}, "monitor_lengths: expected non-negative"),
        (lambda a, m: {k: v for k, v in a.items() if k != "torch_rng"}, "arrays: missing ['torch_rng'], unexpected []"),
        (lambda a, m: {**a, "extra": np.zeros(3)}, "10 members, more than the limit of 9"),
    ],
)
def test_a_bad_state_file_is_skipped(killed, marker, change, message, capsys):
    """A hostile or corrupt env and random state is one line naming the file and the array,
    before anything is replayed or set; the checkpoint before it is resumed.
    """
    path = state_file(killed)
    rewrite_npz(path, **change(buffer_arrays(path), marker))
    model, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 200 and model.num_timesteps == 200
    assert err.count("\n") == 1, err
    assert f"skipping checkpoint model_300_steps: ValueError: checkpoint file {str(path)!r}: " in err and message in err
    assert not marker.exists()


def _a_changed_sidecar_is_skipped_in_one_line(killed, change, message, capsys):
    """The newest checkpoint's sidecar, changed by ``change``: resume skips it for the one
    before, in one line naming it and ``message``.
    """
    path = killed / "checkpoints" / "model_300_steps.json"
    path.write_text(json.dumps(change(json.loads(path.read_text()))))
    model, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 200 and model.num_timesteps == 200
    assert err.count("\n") == 1 and "skipping checkpoint model_300_steps: ValueError: " in err and message in err


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda m: {**m, "numpy_rng": {**m["numpy_rng"], "pos": 625}}, "numpy_rng: expected MT19937's pos"),
        (lambda m: {**m, "numpy_rng": {**m["numpy_rng"], "cached_gaussian": "0"}}, "numpy_rng: expected MT19937's"),
        (lambda m: {**m, "python_rng": {"version": 2, "gauss_next": None}}, "python_rng: expected version 3"),
        (lambda m: {**m, "env": {**m["env"], "rngs": [{"bit_generator": "MT19937"}] * 2}}, "env.rngs[0]: expected"),
        (lambda m: {**m, "env": {**m["env"], "rngs": m["env"]["rngs"][:1]}}, "env.rngs: expected 2 generator states"),
        (lambda m: {**m, "env": {**m["env"], "episode_count": -1}}, "env: episode_count: expected a non-negative"),
        (lambda m: {**m, "ep_info_buffer": [{"r": "x", "l": 1, "t": 0.0}]}, "ep_info_buffer[0]: expected numbers"),
        (lambda m: {**m, "ep_info_buffer": [{"r": 0.0, "l": 1, "t": 0.0}] * 101}, "more than stats_window_size 100"),
        (lambda m: {**m, "ep_success_buffer": [1]}, "ep_success_buffer: expected a list of true or false"),
        (lambda m: {k: v for k, v in m.items() if k != "env"}, "env: expected a mapping of episode_count and rngs"),
    ],
)
def test_bad_state_entries_in_a_sidecar_are_skipped(killed, change, message, capsys):
    _a_changed_sidecar_is_skipped_in_one_line(killed, change, message, capsys)


def test_a_bad_state_file_loses_nothing(killed, marker, capsys):
    """Through the command line: the run resumes from the checkpoint before the bad one and
    finishes; the bad checkpoint's files are set aside unchanged, not deleted.
    """
    path = state_file(killed)
    rewrite_npz(path, **{**buffer_arrays(path), "last_obs": np.array([Payload(marker)] * 2, dtype=object)})
    kept = {p.name: p.read_bytes() for p in (killed / "checkpoints").glob("*_300_steps.*")}
    assert len(kept) == 5
    assert cli("--out", str(killed), "--resume") == 0
    err = capsys.readouterr().err
    assert "skipping checkpoint model_300_steps: ValueError: " in err and "resuming from model_200_steps" in err
    discarded = killed / "checkpoints" / "discarded"
    assert {name: (discarded / name).read_bytes() for name in kept} == kept
    assert load_sb3_policy(killed / "final_model.zip").num_timesteps == 300
    assert not marker.exists()


def test_the_env_and_random_states_restore_exactly(killed, capsys):
    """What the state file holds is what the resumed model has: the replayed env gives the
    saved last observation bit for bit, and the random states are the saved ones.
    """
    model, found, _ = resume_latest(killed)
    assert found.steps == 300 and capsys.readouterr().err == ""
    saved = buffer_arrays(state_file(killed))
    meta = json.loads((killed / "checkpoints" / "model_300_steps.json").read_text())
    assert model._last_obs.tobytes() == saved["last_obs"].tobytes()
    np.testing.assert_array_equal(model._last_episode_starts, saved["last_episode_starts"])
    assert torch.equal(torch.get_rng_state(), torch.from_numpy(saved["torch_rng"]))
    _, key, pos, *_ = np.random.get_state()  # noqa: NPY002 - the global state SB3 draws from
    np.testing.assert_array_equal(key, saved["numpy_rng_key"])
    assert pos == meta["numpy_rng"]["pos"]
    np.testing.assert_array_equal(model.env.episode_lengths, saved["monitor_lengths"])
    record = model.env.venv.record()  # the env goes on recording from where the checkpoint was
    np.testing.assert_array_equal(record.actions, saved["env_actions"])
    assert record.rngs == meta["env"]["rngs"]


def test_an_env_replay_that_differs_resumes_with_a_notice(killed, capsys):
    """A replay that does not give the saved observation (another machine's numerics, or an
    edited file) resumes from the replayed env, not bit for bit, and says so.
    """
    path = state_file(killed)
    arrays = buffer_arrays(path)
    arrays["last_obs"] = np.nextafter(arrays["last_obs"], np.float32(np.inf))
    rewrite_npz(path, **arrays)
    model, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 300 and err.count("\n") == 1
    assert "model_300_steps: replaying the training env did not reproduce its last observation" in err
    assert model._last_obs.tobytes() != arrays["last_obs"].tobytes()  # the replayed one


def test_a_checkpoint_of_format_1_resumes_with_a_notice(killed, capsys):
    """A checkpoint written before the env and random states were saved still loads: the
    run resumes from it as it did then (new episodes, not bit for bit), and says so.
    """
    path = killed / "checkpoints" / "model_300_steps.json"
    meta = json.loads(path.read_text())
    state = ("numpy_rng", "python_rng", "env", "ep_info_buffer", "ep_success_buffer")
    path.write_text(json.dumps({**{k: v for k, v in meta.items() if k not in state}, "format": 1}))
    state_file(killed).unlink()
    model, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 300 and model.num_timesteps == 300 and model._last_obs is None  # SB3 resets the env
    assert err.count("\n") == 1 and "checkpoint model_300_steps has no env and random states (format 1" in err
    assert cli("--out", str(killed), "--resume") == 0  # and it trains on
    assert "resuming from model_300_steps" in capsys.readouterr().err


# ---------------------------------------------------------------- hostile sidecars


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda m: {**m, "num_timesteps": "300"}, "num_timesteps: expected a non-negative integer, got '300'"),
        (lambda m: {**m, "num_timesteps": 250}, "num_timesteps: expected 300"),
        (lambda m: {**m, "n_updates": -1}, "n_updates: expected a non-negative integer, got -1"),
        (lambda m: {**m, "episode_num": 1.5}, "episode_num: expected a non-negative integer"),
        (lambda m: {**m, "replay_buffer": "yes"}, "replay_buffer: expected true or false"),
        (lambda m: {**m, "format": 99}, "format: expected one of [1, 2], got 99"),
        (lambda m: {**m, "algorithm": "ResidualPPO"}, "algorithm: expected 'ResidualSAC'"),
        (lambda m: {**m, "warmup_rng": {"bit_generator": "MT19937"}}, "warmup_rng: expected null or a PCG64 state"),
        (lambda m: {**m, "validation": {"curve": "x", "best": None}}, "validation: expected a mapping of 'curve'"),
        (
            lambda m: {**m, "validation": {**m["validation"], "best": {**m["validation"]["best"], "rms_deg": 0.0}}},
            "best: expected one of the curve's points",
        ),
        (
            lambda m: {
                **m,
                "validation": {"curve": [{**m["validation"]["curve"][0], "timesteps": 9999}], "best": None},
            },
            "best: null, but the curve has 1 points",
        ),
        (lambda m: [m], "expected a JSON mapping, got list"),
    ],
)
def test_a_bad_sidecar_is_skipped(killed, change, message, capsys):
    _a_changed_sidecar_is_skipped_in_one_line(killed, change, message, capsys)


def test_a_validation_point_after_its_checkpoint_is_refused(killed, capsys):
    path = killed / "checkpoints" / "model_200_steps.json"
    meta = json.loads(path.read_text())
    late = {**meta["validation"]["curve"][-1], "timesteps": 250}
    meta["validation"]["curve"].append(late)
    path.write_text(json.dumps(meta))
    (killed / "checkpoints" / "model_300_steps.json").write_text("{not json")
    _, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert "skipping checkpoint model_300_steps: ValueError" in err and "not valid JSON" in err
    assert "skipping checkpoint model_200_steps: ValueError" in err and "a point after the checkpoint's 200" in err
    assert found.steps == 100


# ---------------------------------------------------------------- hostile YAML


@pytest.mark.parametrize("name", ["config.yml", "args.yml"])
def test_a_python_tag_in_the_runs_yaml_is_a_one_line_error(killed, marker, name, capsys):
    before = snapshot(killed)
    (killed / name).write_text(f"!!python/object/apply:os.system ['touch {marker}']\n")
    assert cli("--out", str(killed), "--resume") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{name[:-4]} file" in err and "python/object/apply" in err
    assert not marker.exists()
    after = snapshot(killed)
    assert {k: v for k, v in after.items() if k != name} == {k: v for k, v in before.items() if k != name}


def test_a_python_tag_in_the_config_flag_is_a_one_line_error(tmp_path, marker, capsys):
    bad = tmp_path / "bad.yml"
    bad.write_text(f"learning_rate: !!python/object/apply:os.system ['touch {marker}']\n")
    assert cli("--out", str(tmp_path / "o"), "--config", str(bad)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "config file" in err
    assert not marker.exists() and not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("args_yml", "message"),
    [
        ({"algo": "dqn", "seed": 0}, "algo: expected one of ['sac', 'td3', 'ppo'], got 'dqn'"),
        ({"algo": "sac", "seed": -4}, "seed: expected a non-negative integer, got -4"),
        ({"algo": "sac", "seeds": "0 1"}, "seeds: expected a list of non-negative integers"),
        ({"algo": "sac", "no_base": "no"}, "no_base: expected true or false"),
    ],
)
def test_bad_saved_args_are_one_line_errors(killed, args_yml, message, capsys):
    (killed / "args.yml").write_text(yaml.safe_dump(args_yml))
    assert cli("--out", str(killed), "--resume") == 2
    assert message in capsys.readouterr().err


# ---------------------------------------------------------------- end to end


def test_resume_after_a_kill_drops_later_points_and_restores_the_best_model(killed, marker, capsys):
    """A kill mid-checkpoint at 300: the validation points the killed trajectory wrote after
    the checkpoint at 200 (202, 300, and a planted best at 250) go, ``best_model.zip`` is the
    checkpoint's again (not the planted one), newer checkpoint files are set aside; the
    payloads planted beside it (a pickled buffer) never run.
    """
    folder = killed / "checkpoints"
    (folder / "model_300_steps.json").unlink()  # the kill came before the sidecar
    (folder / "model_replay_buffer_200_steps.pkl").write_bytes(pickle.dumps(Payload(marker)))
    state = json.loads((killed / "validation.json").read_text())
    planted = {**state["curve"][-1], "timesteps": 250, "rms_deg": 0.0}
    state["curve"].insert(3, planted)
    state["best"] = planted
    (killed / "validation.json").write_text(json.dumps(state))
    (killed / "best_model.zip").write_bytes(b"the killed trajectory's best")
    kept = json.loads((folder / "model_200_steps.json").read_text())["validation"]
    assert [p["timesteps"] for p in kept["curve"]] == [2, 102]
    built = fresh(killed)
    _, ckpt, restored = load_latest(folder, built.make_model, built.model)
    assert ckpt.steps == 200 and restored == kept
    rewind(killed, ckpt, restored)
    assert json.loads((killed / "validation.json").read_text()) == kept
    assert (killed / "best_model.zip").read_bytes() == (folder / "best_model_200_steps.zip").read_bytes()
    assert kept["best"]["rms_deg"] == min(p["rms_deg"] for p in kept["curve"])
    assert sorted(p.name for p in (folder / "discarded").iterdir()) == [
        "best_model_300_steps.zip",
        "model_300_steps.zip",
        "model_replay_buffer_300_steps.npz",
        "model_state_300_steps.npz",
    ]
    assert "dropped 3 validation point(s) made after the checkpoint at 200 steps" in capsys.readouterr().err
    # and through the command line, to the end of the budget
    assert cli("--out", str(killed), "--resume") == 0
    err = capsys.readouterr().err
    assert "resuming from model_200_steps at 200 steps" in err and "learns nothing" not in err
    curve = json.loads((killed / "validation.json").read_text())
    assert curve["curve"][:2] == kept["curve"] and planted not in curve["curve"]
    assert [p["timesteps"] for p in curve["curve"]] == [2, 102, 202, 300]
    assert curve["best"]["rms_deg"] == min(p["rms_deg"] for p in curve["curve"])
    assert load_sb3_policy(killed / "best_model.zip").num_timesteps == curve["best"]["timesteps"]
    assert load_sb3_policy(killed / "final_model.zip").num_timesteps == 300
    assert not marker.exists()


def test_resume_without_a_checkpoint_starts_over_with_an_empty_curve(killed, capsys):
    for p in (killed / "checkpoints").glob("model_*_steps.json"):
        p.unlink()
    config = yaml.safe_load((killed / "config.yml").read_text())
    (killed / "config.yml").write_text(yaml.safe_dump({**config, "n_timesteps": 60, "eval_freq": 1000}))
    assert cli("--out", str(killed), "--resume") == 0
    err = capsys.readouterr().err
    assert "no complete checkpoint to resume from: starting this run from scratch" in err
    curve = json.loads((killed / "validation.json").read_text())["curve"]
    assert [p["timesteps"] for p in curve] == [2, 60]  # the old curve is gone
    assert not list((killed / "checkpoints").glob("model_*_steps.zip"))
    assert len(list((killed / "checkpoints" / "discarded").iterdir())) == 12


def test_resume_on_a_finished_run_changes_nothing(base_run, capsys):
    before = snapshot(base_run)
    assert cli("--out", str(base_run), "--resume") == 0
    out = capsys.readouterr().out
    assert out.strip() == f"--resume: the run in {str(base_run)!r} has finished (final_model.zip); nothing to do"
    assert snapshot(base_run) == before


def test_a_second_writer_is_refused(killed, tmp_path, capsys):
    from filelock import FileLock

    before = snapshot(killed)
    with FileLock(str(killed / ".lock"), timeout=0):
        assert cli("--out", str(killed), "--resume") == 2
        err = capsys.readouterr().err
        assert err.strip() == (
            f"astsmc-train: error: --out: {str(killed)!r} is in use by another astsmc-train "
            f"(lock {killed / '.lock'}); wait for it or choose another folder"
        )
        assert snapshot(killed) == before
        empty = tmp_path / "empty"  # a fresh run into a folder another writer holds
        empty.mkdir()
        with FileLock(str(empty / ".lock"), timeout=0):
            cfg = write_config(tmp_path / "c.yml")
            assert cli("--out", str(empty), "--config", str(cfg), "--timesteps", "100") == 2
            assert "is in use by another astsmc-train" in capsys.readouterr().err
            assert [p.name for p in empty.iterdir()] == [".lock"]
            ens = tmp_path / "ens"
            ens.mkdir()
            with FileLock(str(ens / ".lock"), timeout=0):
                argv = ["--seeds", "0", "1", "--out", str(ens), "--config", str(cfg), "--timesteps", "100"]
                assert cli(*argv) == 2
                assert "is in use by another astsmc-train" in capsys.readouterr().err
                assert [p.name for p in ens.iterdir()] == [".lock"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [  # the first two pass the schema (astsmc_train.config) and fail as the env and model are built
        ({"joint_weights": [1.0, 1.0, 1.0]}, "joint_weights: only a per-joint run"),
        ({"n_envs": 1000}, "training seeds"),  # with --seed 1000: seeds from 1e6, test seeds
        ({"ent_coef": "lots"}, "ent_coef"),
        ({"n_envs": 0}, "n_envs"),
        ({"env_kwargs": {"no_such_option": 1}}, "no_such_option"),
        ({"initial_std": -1.0}, "initial_std"),
        ({"noise_type": "ornstein"}, "noise_type"),
    ],
)
@pytest.mark.parametrize("ensemble", [False, True])
def test_a_rejected_config_leaves_no_folder(tmp_path, extra, message, ensemble, capsys):
    out = tmp_path / "o" / "run"
    seeds = ["--seeds", "0", "1000"] if ensemble else ["--seed", "1000"]
    assert cli("--out", str(out), "--config", str(write_config(tmp_path / "c.yml", **extra)), *seeds) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "o").exists()


def test_an_out_that_is_a_file_fails_before_any_work(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("keep")
    assert cli("--out", str(f)) == 2
    assert f"--out: {str(f)!r} is a file; expected a folder" in capsys.readouterr().err
    assert cli("--out", str(f / "run")) == 2
    assert "lies under the file" in capsys.readouterr().err
    assert cli("--out", str(f), "--resume") == 2
    assert "is a file" in capsys.readouterr().err
    assert f.read_text() == "keep"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_an_unwritable_out_fails_before_any_work(tmp_path, capsys):
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert cli("--out", str(locked / "run")) == 2
        assert "is not writable" in capsys.readouterr().err
    finally:
        locked.chmod(0o700)


def test_ppo_reports_the_steps_it_ran(tmp_path, capsys):
    """PPO collects whole rollouts of n_steps x n_envs = 128: a budget of 100 runs 128."""
    cfg = write_config(tmp_path / "p.yml", n_steps=64, batch_size=64, n_epochs=1, eval_freq=1000, checkpoint_freq=1000)
    text = cfg.read_text().replace("learning_starts: 50\n", "").replace("buffer_size: 2000\n", "")
    cfg.write_text(text)
    out = tmp_path / "ppo"
    assert cli("--algo", "ppo", "--timesteps", "100", "--out", str(out), "--config", str(cfg)) == 0
    captured = capsys.readouterr()
    assert "trained 128 agent steps (asked for 100: PPO steps in rollouts of 128)" in captured.out
    assert "learns nothing" not in captured.err
    assert load_sb3_policy(out / "final_model.zip").num_timesteps == 128


def test_a_budget_within_learning_starts_warns(tmp_path, capsys):
    cfg = write_config(tmp_path / "w.yml", eval_freq=1000)
    assert cli("--timesteps", "40", "--out", str(tmp_path / "w"), "--config", str(cfg)) == 0
    err = capsys.readouterr().err
    warning = [line for line in err.splitlines() if "learns nothing" in line]
    assert warning == [
        "astsmc-train: warning: the budget of 40 agent steps ends at or before learning_starts (50): "
        "the agent learns nothing"
    ]


def test_checkpoint_layout_of_a_run(base_run):
    """What a checkpoint holds: SB3's zip, the buffer's filled rows, the env and random
    states, the best model then, the sidecar; the snapshot of the curve ends at the checkpoint.
    """
    folder = base_run / "checkpoints"
    assert sorted(p.name for p in folder.glob("*.json")) == [f"model_{n}_steps.json" for n in (100, 200, 300)]
    for steps in (100, 200, 300):
        assert Checkpoint(folder, steps).model.is_file() and Checkpoint(folder, steps).best.is_file()
        meta = json.loads((folder / f"model_{steps}_steps.json").read_text())
        assert meta["num_timesteps"] == steps and meta["replay_buffer"] and meta["best_model"]
        assert meta["format"] == 2 and len(meta["env"]["rngs"]) == 2  # one generator state per episode
        state = buffer_arrays(Checkpoint(folder, steps).state)
        assert state["last_obs"].shape == (2, 33) and state["env_actions"].shape == (steps // 2, 2, 3)
        assert all(p["timesteps"] <= steps for p in meta["validation"]["curve"])
        arrays = buffer_arrays(folder / f"model_replay_buffer_{steps}_steps.npz")
        assert arrays["observations"].shape[0] == int(arrays["pos"]) and not arrays["full"]
    assert not list(folder.glob("*.pkl"))


@pytest.mark.slow
def test_resume_on_a_finished_ensemble_changes_nothing(tmp_path, capsys):
    out = tmp_path / "ens"
    cfg = write_config(tmp_path / "e.yml", eval_freq=1000, checkpoint_freq=1000)
    assert cli("--seeds", "0", "1", "--jobs", "2", "--timesteps", "60", "--out", str(out), "--config", str(cfg)) == 0
    assert (out / "ensemble.yml").is_file() and (out / ".lock").is_file() and (out / "seed_1" / ".lock").is_file()
    capsys.readouterr()
    before = snapshot(out)
    assert cli("--out", str(out), "--resume") == 0
    assert capsys.readouterr().out.strip() == (
        f"--resume: the ensemble in {str(out)!r} has finished (ensemble.yml); nothing to do"
    )
    assert snapshot(out) == before


# ---------------------------------------------------------------- bounded flags, layout, bounded reads


@pytest.mark.parametrize(
    ("argv", "message"),
    [  # --threads 1000000 used to hang in torch.set_num_threads, then segfault
        (
            ["--threads", "1000000"],
            "argument --threads: expected a positive number (an integer up to 256), got '1000000'",
        ),
        (["--threads", "0"], "argument --threads: expected a positive number (an integer up to 256), got '0'"),
        (["--threads", "257"], "argument --threads: expected a positive number (an integer up to 256)"),
        (
            ["--seeds", "0", "1", "--jobs", "1000000"],
            "argument --jobs: expected a positive number (an integer up to 256)",
        ),
        (["--seeds", "0", "1", "--jobs", "-1"], "argument --jobs: expected a positive number"),
        (
            ["--timesteps", str(10**10)],
            "argument --timesteps: expected a positive number (an integer up to 1000000000)",
        ),
    ],
)
def test_threads_jobs_and_timesteps_are_bounded_in_one_line(tmp_path, argv, message, capsys):
    out = tmp_path / "o"
    assert main([*argv, "--out", str(out), "--config", str(write_config(tmp_path / "c.yml")), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and not out.exists()


def test_bounded_int_and_builds_threads():
    from astsmc_eval.cli import bounded_int

    parse = bounded_int(1, 256)
    assert parse("1") == 1 and parse("256") == 256
    for bad in ("0", "257", "x", "1.5", ""):
        with pytest.raises(argparse.ArgumentTypeError, match="expected a positive number"):
            parse(bad)
    with pytest.raises(argparse.ArgumentTypeError, match="expected an integer from -1 to 3, got '4'"):
        bounded_int(-1, 3)("4")
    params = {**yaml.safe_load(yaml.safe_dump(TINY)), "n_timesteps": 10, "policy": "MlpPolicy"}
    with pytest.raises(ValueError, match="--threads: expected an integer from 1 to 256, got 1000000"):
        build(argparse.Namespace(algo="sac", seed=0, threads=10**6), params, Path("unused"))
    assert torch.get_num_threads() == 1


def _fifo(path: Path) -> None:
    path.unlink(missing_ok=True)
    os.mkfifo(path)


def _replace_tree(path: Path, make) -> None:
    shutil.rmtree(path) if path.is_dir() else path.unlink(missing_ok=True)
    make(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda r: _replace_tree(r / "checkpoints", lambda p: p.write_text("x")), "checkpoints is a regular file"),
        (
            lambda r: _replace_tree(r / "checkpoints", lambda p: os.symlink(r.parent, p)),
            "checkpoints is a symlink to",
        ),
        (lambda r: _replace_tree(r / "tb", lambda p: p.write_text("x")), "tb is a regular file; expected a folder"),
        (lambda r: (r / "checkpoints" / "discarded").write_text("x"), "checkpoints/discarded is a regular file"),
        (lambda r: _replace_tree(r / "validation.json", lambda p: p.mkdir()), "validation.json is a folder"),
        (
            lambda r: _replace_tree(r / "validation.json", lambda p: os.symlink("/dev/zero", p)),
            "validation.json is a device; expected a regular file",
        ),
        (lambda r: _fifo(r / "validation.json"), "validation.json is a FIFO; expected a regular file"),
        (lambda r: _fifo(r / "best_model.zip"), "best_model.zip is a FIFO; expected a regular file"),
        (
            lambda r: _replace_tree(r / "best_model.zip", lambda p: os.symlink(r / "gone", p)),
            "best_model.zip is a dangling symlink",
        ),
        (lambda r: _fifo(r / "config.yml"), "config.yml is a FIFO"),
        (lambda r: _replace_tree(r / "args.yml", lambda p: p.mkdir()), "args.yml is a folder"),
    ],
)
def test_resume_refuses_a_run_folder_laid_out_otherwise_and_changes_nothing(killed, change, message, capsys):
    """``checkpoints`` a file used to start the run over (deleting best_model.zip and
    validation.json) and then fail with "File exists"; /dev/zero as validation.json was a
    MemoryError. The layout is checked before anything is read or changed.
    """
    change(killed)
    before = snapshot(killed)
    assert cli("--out", str(killed), "--resume") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "nothing changed" in err
    assert "from scratch" not in err and "skipping" not in err
    assert snapshot(killed) == before


def test_a_sidecar_that_is_not_a_regular_file_or_too_large_is_skipped(killed, capsys):
    """A sidecar linked to /dev/zero used to be read whole (3.3 GiB); a FIFO would block."""
    from astsmc_train.checkpoints import MAX_SIDECAR_BYTES

    folder = killed / "checkpoints"
    (folder / "model_300_steps.json").unlink()
    os.symlink("/dev/zero", folder / "model_300_steps.json")
    _fifo(folder / "model_200_steps.json")
    with open(folder / "model_100_steps.json", "r+b") as f:  # sparse: larger than the limit, nothing on disk
        f.truncate(MAX_SIDECAR_BYTES + 1)
    _, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found is None
    assert "model_300_steps.json: a device; expected a regular file" in err
    assert "model_200_steps.json: a FIFO; expected a regular file" in err
    assert f"model_100_steps.json: larger than the limit of {MAX_SIDECAR_BYTES} bytes" in err


def test_a_checkpoint_file_that_is_not_a_regular_file_is_skipped(killed, capsys):
    folder = killed / "checkpoints"
    _fifo(folder / "best_model_300_steps.zip")  # zipfile would block opening it
    (folder / "model_replay_buffer_200_steps.npz").unlink()
    os.symlink("/dev/zero", folder / "model_replay_buffer_200_steps.npz")
    _, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 100
    assert "best_model_300_steps.zip': a FIFO; expected a file" in err
    assert "model_replay_buffer_200_steps.npz': a device; expected a file" in err


def test_run_files_are_read_with_a_stated_limit(killed, tmp_path):
    """validation.json and the other JSON files of a run are read at most their limit + 1
    bytes: a 1 GiB (sparse) file costs no more memory than the limit.
    """
    import tracemalloc

    from astsmc_gym.params import DT
    from astsmc_train.callbacks import ValidationCallback
    from astsmc_train.checkpoints import _current_curve
    from astsmc_train.files import MAX_VALIDATION_BYTES, read_json, read_regular, read_tail

    built = fresh(killed)
    big = tmp_path / "big"
    big.mkdir()
    with open(big / "validation.json", "wb") as f:
        f.truncate(2**30)
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=f"larger than the limit of {MAX_VALIDATION_BYTES} bytes"):
            read_json(big / "validation.json", MAX_VALIDATION_BYTES, "v")
        assert _current_curve(big) == []
        with pytest.raises(ValueError, match="larger than the limit") as info:
            ValidationCallback(built.suite, big, 100, built.residual, DT)
        assert "\n" not in str(info.value) and "validation.json" in str(info.value)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2 * MAX_VALIDATION_BYTES + 2**20
    zero = tmp_path / "zero"
    zero.mkdir()
    os.symlink("/dev/zero", zero / "validation.json")
    assert _current_curve(zero) == []
    with pytest.raises(ValueError, match=r"validation\.json': a device; expected a regular file"):
        ValidationCallback(built.suite, zero, 100, built.residual, DT)
    with pytest.raises(ValueError, match="a folder; expected a regular file"):
        read_regular(tmp_path, 10, "here")
    (tmp_path / "deep.json").write_text("[" * 100_000)
    with pytest.raises(ValueError, match="nested too deeply"):
        read_json(tmp_path / "deep.json", 10**6, "deep")
    (tmp_path / "log").write_text("x" * 100_000 + "\nlast line\n")
    assert read_tail(tmp_path / "log", 1000).strip().splitlines()[-1] == "last line"
    assert read_tail(zero / "validation.json") == ""


def test_a_sidecar_whose_curve_could_not_be_read_back_is_skipped(killed, capsys):
    """A sidecar under its limit may hold a curve that, written to validation.json, is over
    that file's limit: it is skipped before anything is written (the census's 10**5 points).
    """
    from astsmc_train.checkpoints import MAX_SIDECAR_BYTES
    from astsmc_train.files import MAX_VALIDATION_BYTES

    path = killed / "checkpoints" / "model_300_steps.json"
    meta = json.loads(path.read_text())
    point = meta["validation"]["curve"][0]
    meta["validation"] = {"curve": [point] * 100_000, "best": point}
    text = json.dumps(meta)
    assert len(text) < MAX_SIDECAR_BYTES
    assert len(json.dumps(meta["validation"], indent=2)) > MAX_VALIDATION_BYTES
    path.write_text(text)
    before = (killed / "validation.json").read_bytes()
    _, found, _ = resume_latest(killed)
    err = capsys.readouterr().err
    assert found.steps == 200
    assert f"validation: {len(json.dumps(meta['validation'], indent=2)) + 1} bytes as validation.json" in err
    assert (killed / "validation.json").read_bytes() == before


def test_a_run_of_too_many_validations_is_refused_before_its_folder_exists(tmp_path, capsys):
    from astsmc_train.callbacks import MAX_VALIDATIONS

    cfg = write_config(tmp_path / "c.yml", eval_freq=1)
    out = tmp_path / "o"
    assert cli("--timesteps", str(MAX_VALIDATIONS), "--out", str(out), "--config", str(cfg)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"validations; expected at most {MAX_VALIDATIONS} (raise eval_freq)" in err
    assert not out.exists()
