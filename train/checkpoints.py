"""Data-only checkpoints of a training run, and a run folder's one writer.

A checkpoint at ``N`` SB3 timesteps is, in ``OUT/checkpoints/``:

* ``model_N_steps.zip``: the model as ``model.save`` writes it. Only its ``.pth`` members are
  ever read back, with ``torch.load(weights_only=True)`` (SB3's ``set_parameters``, which
  restores the state dicts of the policy and optimizers, and ours for
  ``pytorch_variables.pth``: SAC's entropy coefficient); its ``data`` member, whose entries
  are cloudpickled, is never opened;
* ``model_replay_buffer_N_steps.npz`` (SAC, TD3): the replay buffer's filled rows as plain
  arrays, with ``pos`` and ``full``, read with ``np.load(allow_pickle=False)`` and checked,
  array by array, against the shapes and dtypes of the freshly built model's buffer;
* ``model_state_N_steps.npz``: the rest of what the training's continuation depends on, as
  plain arrays (read with ``allow_pickle=False``): torch's, numpy's and Python's global random
  states, SB3's ``_last_obs`` and ``_last_episode_starts``, the ``VecMonitor``'s running
  episode returns and lengths, and the training env's :class:`~astsmc_train.vec_env.EpisodeRecord`
  (the actions since its current episodes began);
* ``best_model_N_steps.zip``: ``best_model.zip`` as it was at the checkpoint (if any);
* ``model_N_steps.json``, written last: the counters ``learn(reset_num_timesteps=False)``
  goes on from (``num_timesteps``, ``_n_updates``, ``_episode_num``, the warm-up RNG), the
  scalars of the random states, the env rows' generator states before their episodes, the
  episode count and SB3's episode-info buffer, and the validation curve as it was at the
  checkpoint. A checkpoint exists when this file does.

A checkpoint is taken between two iterations of SB3's ``learn`` loop (at the start of a
rollout, or at the end of training), when the last rollout has been stored and trained on, so
that the resumed ``learn`` goes on exactly as the uninterrupted one: the model, buffer, random
states and counters are set back, and the training env is put back by
:meth:`~astsmc_train.vec_env.NativeVecEnv.replay` (its episodes drawn again and stepped with
the recorded actions: at most one episode of env steps), checked against the saved
``_last_obs``. A resumed run then ends bit for bit as the uninterrupted one (tested: SAC, TD3
and PPO, also after a SIGKILL), on the same machine and library versions; if the replay does not
reproduce the saved observation (another machine's numerics), the run resumes from the
replayed env with a one-line notice. A checkpoint of format 1 (before these states were
saved) still resumes, as it did then: the env starts new episodes, with a one-line notice.

On ``--resume`` the model is rebuilt from the run's ``config.yml`` exactly as a fresh run
builds it, then the newest checkpoint that passes every check is loaded into it; a corrupt,
truncated or hostile one is skipped with one line on stderr and the one before is tried.
:func:`rewind` then puts the run folder back as it was at that checkpoint: ``validation.json``
keeps only its points up to the checkpoint's timesteps, ``best_model.zip`` is the best among
them, and newer checkpoints (of the killed trajectory) move to ``checkpoints/discarded/``.
Replay buffers pickled by SB3 (``.pkl``, from older runs) are never opened.

A run folder has one writer: :func:`lock_folder` takes ``OUT/.lock`` (``filelock``, no wait)
for the whole run; a second writer gets a one-line error.
"""

from __future__ import annotations

import io
import json
import os
import random
import re
import shutil
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from filelock import FileLock
from stable_baselines3.common.callbacks import BaseCallback

from astsmc_eval.io import LOCK_NAME, write_json_atomic, write_with
from astsmc_eval.io import lock_folder as _lock_folder
from astsmc_eval.models import check_zip
from astsmc_train.callbacks import ValidationCallback, check_validation_state
from astsmc_train.files import MAX_VALIDATION_BYTES, describe, read_json
from astsmc_train.vec_env import EpisodeRecord, NativeVecEnv

__all__ = [
    "FORMAT",
    "LOCK_NAME",
    "Checkpoint",
    "CheckpointCallback",
    "check_run_folder",
    "checkpoints",
    "load_latest",
    "lock_folder",
    "restore",
    "rewind",
    "save_checkpoint",
    "start_over",
]

FORMAT = 2  #: the version of the sidecar's layout (2: with the state file and the random states)
FORMATS = (1, 2)  #: the versions that load (1: no state file; resumes, not bit for bit)
#: the replay buffer's arrays a checkpoint keeps (those the buffer has)
BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
#: the largest sidecar [bytes] (its validation curve is a few hundred bytes a point)
MAX_SIDECAR_BYTES = 16 * 2**20
#: members of an SB3 zip that are not state dicts (never read on resume)
_OTHER_MEMBERS = {"data", "_stable_baselines3_version", "system_info.txt"}
_FILE = re.compile(r"(?:model|model_replay_buffer|model_state|best_model)_(\d+)_steps\.(?:zip|json|npz|pkl)")
_SIDECAR = re.compile(r"model_(\d+)_steps\.json")


def lock_folder(out: Path) -> FileLock:
    """Take ``out/.lock`` for this process (:func:`astsmc_eval.io.lock_folder`).

    Raises:
        ValueError: one line, when another process holds it.
    """
    return _lock_folder(out, "astsmc-train")


@dataclass(frozen=True)
class Checkpoint:
    """The files of the checkpoint at ``steps`` SB3 timesteps in ``folder``."""

    folder: Path
    steps: int

    @property
    def name(self) -> str:
        """``model_N_steps``, as messages name it."""
        return f"model_{self.steps}_steps"

    @property
    def model(self) -> Path:
        """The model's zip (SB3's layout)."""
        return self.folder / f"{self.name}.zip"

    @property
    def buffer(self) -> Path:
        """The replay buffer's arrays (SAC, TD3)."""
        return self.folder / f"model_replay_buffer_{self.steps}_steps.npz"

    @property
    def state(self) -> Path:
        """The random states, SB3's last observation and the env's record (format 2)."""
        return self.folder / f"model_state_{self.steps}_steps.npz"

    @property
    def best(self) -> Path:
        """``best_model.zip`` as it was at the checkpoint."""
        return self.folder / f"best_model_{self.steps}_steps.zip"

    @property
    def sidecar(self) -> Path:
        """The counters and the validation curve (JSON), written last."""
        return self.folder / f"{self.name}.json"


def checkpoints(folder: Path) -> list[Checkpoint]:
    """The checkpoints in ``folder`` (those with a sidecar), newest first."""
    found = []
    for p in folder.glob("model_*_steps.json") if folder.is_dir() else []:
        m = _SIDECAR.fullmatch(p.name)
        if m:
            found.append(Checkpoint(folder, int(m.group(1))))
    return sorted(found, key=lambda c: c.steps, reverse=True)


def _buffer_arrays(buffer: Any) -> dict[str, np.ndarray]:
    """The replay buffer's arrays, by name (``(buffer_size, n_envs, ...)`` each)."""
    return {k: getattr(buffer, k) for k in BUFFER_ARRAYS if isinstance(getattr(buffer, k, None), np.ndarray)}


def _save_buffer(buffer: Any, path: str) -> None:
    """The buffer's filled rows, and ``pos`` and ``full``, as an uncompressed ``.npz``."""
    rows = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {k: a[:rows] for k, a in _buffer_arrays(buffer).items()}
    with open(path, "wb") as f:
        np.savez(f, pos=np.int64(buffer.pos), full=np.bool_(buffer.full), **arrays)


def _training_env(model: Any) -> tuple[Any, NativeVecEnv]:
    """The model's ``VecMonitor`` and the :class:`NativeVecEnv` it wraps (the training env
    ``astsmc_train.cli.build`` makes).

    Raises:
        TypeError: for another env.
    """
    from stable_baselines3.common.vec_env import VecMonitor

    env = model.env
    if not (isinstance(env, VecMonitor) and isinstance(env.venv, NativeVecEnv)):
        raise TypeError(f"a checkpoint needs the training env VecMonitor(NativeVecEnv), got {env!r}")
    return env, env.venv


def _state(model: Any, torch_rng: Any = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The state file's arrays and the sidecar's entries of the training's state beyond the
    model and its buffer (module docstring); ``torch_rng`` is torch's state to save (None: now).
    """
    import torch as th

    monitor, venv = _training_env(model)
    record = venv.record()
    _, key, pos, has_gauss, cached = np.random.get_state(legacy=True)  # noqa: NPY002 - SB3 draws from it
    version, internal, gauss_next = random.getstate()
    torch_rng = th.get_rng_state() if torch_rng is None else torch_rng
    arrays = {
        "torch_rng": torch_rng.numpy().astype(np.uint8),
        "numpy_rng_key": np.asarray(key, dtype=np.uint32),
        "python_rng": np.asarray(internal, dtype=np.uint32),  # MT19937's 624 words and its position
        "last_obs": np.asarray(model._last_obs),
        "last_episode_starts": np.asarray(model._last_episode_starts, dtype=np.bool_),
        "monitor_returns": np.asarray(monitor.episode_returns, dtype=np.float32),
        "monitor_lengths": np.asarray(monitor.episode_lengths, dtype=np.int32),
        "env_actions": record.actions,
        "env_starts": record.starts,
    }
    meta = {
        "numpy_rng": {"pos": int(pos), "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
        "python_rng": {"version": int(version), "gauss_next": gauss_next},
        "env": {"episode_count": int(monitor.episode_count), "rngs": record.rngs},
        "ep_info_buffer": [{"r": float(e["r"]), "l": int(e["l"]), "t": float(e["t"])} for e in model.ep_info_buffer],
        "ep_success_buffer": [bool(x) for x in model.ep_success_buffer],
    }
    return arrays, meta


def _save_state(arrays: dict[str, np.ndarray], path: str) -> None:
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def save_checkpoint(
    model: Any, folder: Path, validation: dict[str, Any], best_model: Path, torch_rng: Any = None
) -> Checkpoint:
    """Write the checkpoint of ``model`` at its ``num_timesteps`` (see the module docstring);
    ``validation`` is the validation state now, ``best_model`` the run's ``best_model.zip``,
    ``torch_rng`` torch's random state to save (None: torch's state now). Call it between two
    iterations of SB3's ``learn`` loop (as :class:`CheckpointCallback` does).
    """
    ckpt = Checkpoint(folder, int(model.num_timesteps))
    folder.mkdir(parents=True, exist_ok=True)
    ckpt.sidecar.unlink(missing_ok=True)  # until it is written again, the checkpoint does not exist
    arrays, state = _state(model, torch_rng)
    write_with(ckpt.model, lambda tmp: model.save(tmp))
    off_policy = getattr(model, "replay_buffer", None) is not None
    if off_policy:
        write_with(ckpt.buffer, lambda tmp: _save_buffer(model.replay_buffer, tmp))
    write_with(ckpt.state, lambda tmp: _save_state(arrays, tmp))
    has_best = validation["best"] is not None and best_model.is_file()
    if has_best:
        write_with(ckpt.best, lambda tmp: shutil.copyfile(best_model, tmp))
    else:
        ckpt.best.unlink(missing_ok=True)
    rng = getattr(model, "_warmup_rng", None)
    meta = {
        "format": FORMAT,
        "algorithm": type(model).__name__,
        "num_timesteps": ckpt.steps,
        "n_updates": int(model._n_updates),
        "episode_num": int(model._episode_num),
        "warmup_rng": rng.bit_generator.state if rng is not None else None,
        "replay_buffer": off_policy,
        "best_model": has_best,
        **state,
        "validation": json.loads(json.dumps(validation)),  # a copy
    }
    write_json_atomic(ckpt.sidecar, meta)
    return ckpt


def _count(meta: dict[str, Any], key: str, where: str) -> int:
    value = meta.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{where}: {key}: expected a non-negative integer, got {value!r}")
    return value


def _flag(meta: dict[str, Any], key: str, where: str) -> bool:
    value = meta.get(key)
    if not isinstance(value, bool):
        raise ValueError(f"{where}: {key}: expected true or false, got {value!r}")
    return value


def _is_number(x: Any) -> bool:
    """A finite JSON number (not a bool)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x)


def _is_pcg64(state: Any) -> bool:
    """Whether ``state`` is a PCG64 ``bit_generator.state`` of plain ints."""
    return (
        isinstance(state, dict)
        and set(state) == {"bit_generator", "state", "has_uint32", "uinteger"}
        and state["bit_generator"] == "PCG64"
        and isinstance(state["state"], dict)
        and set(state["state"]) == {"state", "inc"}
        and all(type(v) is int and 0 <= v < 2**128 for v in state["state"].values())
        and state["has_uint32"] in (0, 1)
        and type(state["has_uint32"]) is int
        and type(state["uinteger"]) is int
        and 0 <= state["uinteger"] < 2**32
    )


def _check_state_entries(meta: dict[str, Any], where: str) -> None:
    """The format-2 entries of a sidecar (the random states' scalars, the env rows' generator
    states, the episode count and SB3's episode-info buffers), checked for types and ranges.
    """
    rng = meta.get("numpy_rng")
    if not (
        isinstance(rng, dict)
        and set(rng) == {"pos", "has_gauss", "cached_gaussian"}
        and type(rng["pos"]) is int
        and 0 <= rng["pos"] <= 624
        and type(rng["has_gauss"]) is int
        and rng["has_gauss"] in (0, 1)
        and _is_number(rng["cached_gaussian"])
    ):
        raise ValueError(
            f"{where}: numpy_rng: expected MT19937's pos, has_gauss and cached_gaussian, got {str(rng)[:80]!r}"
        )
    rng = meta.get("python_rng")
    if not (
        isinstance(rng, dict)
        and set(rng) == {"version", "gauss_next"}
        and rng["version"] == 3
        and type(rng["version"]) is int
        and (rng["gauss_next"] is None or _is_number(rng["gauss_next"]))
    ):
        raise ValueError(f"{where}: python_rng: expected version 3 and gauss_next, got {str(rng)[:80]!r}")
    env = meta.get("env")
    if not (isinstance(env, dict) and set(env) == {"episode_count", "rngs"} and isinstance(env["rngs"], list)):
        raise ValueError(f"{where}: env: expected a mapping of episode_count and rngs, got {str(env)[:80]!r}")
    _count(env, "episode_count", f"{where}: env")
    for i, state in enumerate(env["rngs"]):
        if not _is_pcg64(state):
            raise ValueError(f"{where}: env.rngs[{i}]: expected a PCG64 state, got {str(state)[:80]!r}")
    infos = meta.get("ep_info_buffer")
    if not isinstance(infos, list):
        raise ValueError(f"{where}: ep_info_buffer: expected a list, got {str(infos)[:80]!r}")
    for i, e in enumerate(infos):
        if not (
            isinstance(e, dict)
            and set(e) == {"r", "l", "t"}
            and _is_number(e["r"])
            and _is_number(e["t"])
            and type(e["l"]) is int
            and e["l"] >= 0
        ):
            raise ValueError(f"{where}: ep_info_buffer[{i}]: expected numbers r, t and a count l, got {str(e)[:80]!r}")
    success = meta.get("ep_success_buffer")
    if not (isinstance(success, list) and all(isinstance(x, bool) for x in success)):
        raise ValueError(f"{where}: ep_success_buffer: expected a list of true or false, got {str(success)[:80]!r}")


def read_sidecar(ckpt: Checkpoint, model: Any) -> dict[str, Any]:
    """The checkpoint's sidecar, type-checked against ``model`` (a fresh model of the run).

    Raises:
        ValueError: one line naming the file and the bad entry.
    """
    where = str(ckpt.sidecar)
    meta = read_json(ckpt.sidecar, MAX_SIDECAR_BYTES, where)  # a regular file, at most the limit read
    if not isinstance(meta, dict):
        raise ValueError(f"{where}: expected a JSON mapping, got {type(meta).__name__}")
    if meta.get("format") not in FORMATS or type(meta.get("format")) is not int:
        raise ValueError(f"{where}: format: expected one of {list(FORMATS)}, got {meta.get('format')!r}")
    if meta.get("algorithm") != type(model).__name__:
        raise ValueError(f"{where}: algorithm: expected {type(model).__name__!r}, got {meta.get('algorithm')!r}")
    if _count(meta, "num_timesteps", where) != ckpt.steps:
        raise ValueError(
            f"{where}: num_timesteps: expected {ckpt.steps} (the file's name), got {meta['num_timesteps']}"
        )
    _count(meta, "n_updates", where)
    _count(meta, "episode_num", where)
    if _flag(meta, "replay_buffer", where) != (getattr(model, "replay_buffer", None) is not None):
        raise ValueError(
            f"{where}: replay_buffer: {meta['replay_buffer']} for an algorithm that has none, or vice versa"
        )
    best = _flag(meta, "best_model", where)
    state = check_validation_state(meta.get("validation"), f"{where}: validation")
    size = len(json.dumps(state, indent=2)) + 1  # as rewind writes it to validation.json (ASCII)
    if size > MAX_VALIDATION_BYTES:  # it could not be read back
        raise ValueError(
            f"{where}: validation: {size} bytes as validation.json, above its limit of {MAX_VALIDATION_BYTES}"
        )
    if state["curve"] and state["curve"][-1]["timesteps"] > ckpt.steps:
        raise ValueError(f"{where}: validation: a point after the checkpoint's {ckpt.steps} timesteps")
    if best != (state["best"] is not None):
        raise ValueError(f"{where}: best_model: {best}, but the curve's best is {state['best']!r}")
    rng = meta.get("warmup_rng")
    if rng is not None and not _is_pcg64(rng):
        raise ValueError(f"{where}: warmup_rng: expected null or a PCG64 state, got {str(rng)[:80]!r}")
    if meta["format"] >= 2:
        _check_state_entries(meta, where)
    return meta


def _load_pytorch_variables(model: Any, path: Path, where: str) -> None:
    """Copy ``pytorch_variables.pth`` (tensors, read with ``weights_only=True``) into ``model``."""
    import torch as th

    names = list(model._get_torch_save_params()[1])
    with zipfile.ZipFile(path) as z:
        if "pytorch_variables.pth" not in z.namelist():
            if names:
                raise ValueError(f"{where}: no pytorch_variables.pth (expected {names})")
            return
        saved = th.load(io.BytesIO(z.read("pytorch_variables.pth")), map_location="cpu", weights_only=True)
    if not isinstance(saved, dict) or set(saved) != set(names):
        got = sorted(saved) if isinstance(saved, dict) else type(saved).__name__
        raise ValueError(f"{where}: pytorch_variables.pth: expected the tensors {names}, got {got}")
    for name in names:
        current, value = _recursive_getattr(model, name), saved[name]
        if not (isinstance(value, th.Tensor) and value.shape == current.shape and value.dtype == current.dtype):
            raise ValueError(
                f"{where}: pytorch_variables.pth: {name}: expected a {current.dtype} tensor of shape "
                f"{tuple(current.shape)}"
            )
    with th.no_grad():
        for name in names:
            _recursive_getattr(model, name).copy_(saved[name])


def _recursive_getattr(obj: Any, name: str) -> Any:
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


def _check_model_zip(model: Any, path: Path, where: str) -> None:
    """The zip's size and members: the model's state dicts and pytorch variables, nothing else."""
    infos = check_zip(path, where)
    state_dicts = model._get_torch_save_params()[0]
    allowed = {f"{n}.pth" for n in state_dicts} | _OTHER_MEMBERS | {"pytorch_variables.pth"}
    names = {i.filename for i in infos}
    unknown = sorted(names - allowed)
    if unknown:
        raise ValueError(f"{where}: unexpected member(s) {unknown}; expected {sorted(allowed)}")
    missing = sorted({f"{n}.pth" for n in state_dicts} - names)
    if missing:
        raise ValueError(f"{where}: missing member(s) {missing}")


def _load_buffer(model: Any, path: Path, where: str, cut: bool) -> None:
    """Copy the ``.npz`` buffer into ``model.replay_buffer`` once every array has passed;
    ``cut``: end its last trajectory (the env will not continue it).
    """
    buffer = model.replay_buffer
    fresh = _buffer_arrays(buffer)
    limit = sum(a.nbytes for a in fresh.values()) + 2**20  # the arrays in full, and the zip's own bytes
    check_zip(path, where, max_bytes=limit, max_members=len(fresh) + 2)
    with np.load(path, allow_pickle=False) as npz:
        expected = {*fresh, "pos", "full"}
        if set(npz.files) != expected:
            raise ValueError(f"{where}: arrays {sorted(npz.files)}; expected {sorted(expected)}")
        pos, full = npz["pos"], npz["full"]
        if pos.shape != () or pos.dtype != np.int64 or full.shape != () or full.dtype != np.bool_:
            raise ValueError(f"{where}: pos and full: expected an int64 and a bool scalar")
        pos, full = int(pos), bool(full)
        size = buffer.buffer_size
        if not (0 <= pos < size or (pos == size and not full)):
            raise ValueError(f"{where}: pos: expected 0 to {size}, got {pos}")
        rows = size if full else pos
        loaded = {}
        for name, current in fresh.items():
            try:
                a = npz[name]  # allow_pickle=False: an object array raises here
            except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
                raise ValueError(f"{where}: {name}: {e}") from None
            shape = (rows, *current.shape[1:])
            if a.dtype != current.dtype or a.shape != shape:
                raise ValueError(f"{where}: {name}: expected {current.dtype} of shape {shape}, got {a.dtype} {a.shape}")
            loaded[name] = a
    for name, a in loaded.items():
        fresh[name][:rows] = a
    buffer.pos, buffer.full = pos % size, full or pos == size
    if cut and buffer.optimize_memory_usage and (buffer.pos > 0 or buffer.full):  # SB3's cut of the last trajectory
        buffer.dones[(buffer.pos - 1) % size] = True


def _array(npz: Any, name: str, dtype: Any, shape: tuple[int, ...] | None, where: str) -> np.ndarray:
    """``npz[name]``, which must have ``dtype`` and ``shape`` (None: any)."""
    try:
        a = npz[name]  # allow_pickle=False: an object array raises here
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
        raise ValueError(f"{where}: {name}: {e}") from None
    if a.dtype != np.dtype(dtype) or (shape is not None and a.shape != shape):
        expected = f"{np.dtype(dtype)} of shape {shape}" if shape is not None else np.dtype(dtype)
        raise ValueError(f"{where}: {name}: expected {expected}, got {a.dtype} {a.shape}")
    return a


def _finite(a: np.ndarray, name: str, where: str) -> None:
    if not np.isfinite(a).all():
        raise ValueError(f"{where}: {name}: expected finite values, got NaN or inf")


def _load_state(model: Any, ckpt: Checkpoint, meta: dict[str, Any]) -> bool:
    """Check the state file and the sidecar's state entries against ``model`` (a fresh model
    of the run), then put them back: the training env by its replay, SB3's last observation,
    episode starts and episode-info buffers, the monitor's running episodes, and torch's,
    numpy's and Python's random states. Returns whether the replay reproduced the saved
    ``_last_obs`` bit for bit.

    Raises:
        ValueError: one line naming the file and the bad entry, before anything is changed.
    """
    import collections

    import torch as th

    where = f"checkpoint file {str(ckpt.state)!r}"
    monitor, venv = _training_env(model)
    n, rows = model.env.num_envs, venv.venv.num_envs
    act = tuple(venv.venv.single_action_space.shape)
    obs = model.observation_space
    fixed = {
        "torch_rng": (np.uint8, tuple(th.get_rng_state().shape)),
        "numpy_rng_key": (np.uint32, (624,)),
        "python_rng": (np.uint32, (625,)),
        "last_obs": (obs.dtype, (n, *obs.shape)),
        "last_episode_starts": (np.bool_, (n,)),
        "monitor_returns": (np.float32, (n,)),
        "monitor_lengths": (np.int32, (n,)),
        "env_starts": (np.int64, (rows,)),
    }
    most = venv.max_record_steps()
    sizes = [np.dtype(d).itemsize * int(np.prod(shape)) for d, shape in fixed.values()]
    limit = sum(sizes) + 4 * most * rows * int(np.prod(act)) + 2**20  # the arrays at their largest, and the zip's own
    check_zip(ckpt.state, where, max_bytes=limit, max_members=len(fixed) + 1)
    with np.load(ckpt.state, allow_pickle=False) as npz:
        expected = {*fixed, "env_actions"}
        if set(npz.files) != expected:
            missing, unknown = sorted(expected - set(npz.files)), sorted(set(npz.files) - expected)
            raise ValueError(f"{where}: arrays: missing {missing}, unexpected {unknown}")
        a = {name: _array(npz, name, dtype, shape, where) for name, (dtype, shape) in fixed.items()}
        actions = _array(npz, "env_actions", np.float32, None, where)
    if actions.ndim != 2 + len(act) or actions.shape[1:] != (rows, *act) or len(actions) > most:
        raise ValueError(
            f"{where}: env_actions: expected float32 of shape (L, {rows}, {', '.join(map(str, act))}) with L <= {most} "
            f"(one episode), got {actions.shape}"
        )
    for name in ("last_obs", "monitor_returns", "env_actions"):
        _finite(actions if name == "env_actions" else a[name], name, where)
    starts = a["env_starts"]
    if rows and not (starts.min() == 0 and starts.max() <= len(actions)):
        raise ValueError(f"{where}: env_starts: expected steps from 0 to {len(actions)}, the first 0")
    if (a["monitor_lengths"] < 0).any():
        raise ValueError(f"{where}: monitor_lengths: expected non-negative counts")
    if a["python_rng"][-1] > 624:
        raise ValueError(f"{where}: python_rng: expected a position of at most 624, got {a['python_rng'][-1]}")
    if not a["numpy_rng_key"].any():
        raise ValueError(f"{where}: numpy_rng_key: all zero (not a state MT19937 reaches)")
    side = str(ckpt.sidecar)
    if len(meta["env"]["rngs"]) != rows:
        raise ValueError(f"{side}: env.rngs: expected {rows} generator states, got {len(meta['env']['rngs'])}")
    window = int(model._stats_window_size)
    for key in ("ep_info_buffer", "ep_success_buffer"):
        if len(meta[key]) > window:
            raise ValueError(f"{side}: {key}: {len(meta[key])} entries, more than stats_window_size {window}")
    # every check has passed: put the state back
    replayed, as_recorded = venv.replay(EpisodeRecord(actions, starts, meta["env"]["rngs"]))
    saved = a["last_obs"]
    model._last_obs = replayed
    model._last_original_obs = None
    model._last_episode_starts = a["last_episode_starts"].copy()
    monitor.episode_returns = a["monitor_returns"].copy()
    monitor.episode_lengths = a["monitor_lengths"].copy()
    monitor.episode_count = meta["env"]["episode_count"]
    model.ep_info_buffer = collections.deque((dict(e) for e in meta["ep_info_buffer"]), maxlen=window)
    model.ep_success_buffer = collections.deque(meta["ep_success_buffer"], maxlen=window)
    th.set_rng_state(th.from_numpy(a["torch_rng"].copy()))
    np_rng = meta["numpy_rng"]
    key = a["numpy_rng_key"]
    np.random.set_state(("MT19937", key, np_rng["pos"], np_rng["has_gauss"], np_rng["cached_gaussian"]))  # noqa: NPY002
    py_rng = meta["python_rng"]
    random.setstate((py_rng["version"], tuple(int(x) for x in a["python_rng"]), py_rng["gauss_next"]))
    return as_recorded and replayed.dtype == saved.dtype and replayed.tobytes() == saved.tobytes()


def restore(model: Any, ckpt: Checkpoint) -> dict[str, Any]:
    """Load the checkpoint into ``model`` (freshly built, as the run's config builds it);
    returns the validation state at the checkpoint. ``model`` is undefined if this fails:
    build a new one.

    Raises:
        ValueError (or another error of the readers): one line naming the bad file.
    """
    meta = read_sidecar(ckpt, model)
    where = f"checkpoint file {str(ckpt.model)!r}"
    with_state = meta["format"] >= 2
    files = [
        ckpt.model,
        *([ckpt.best] if meta["best_model"] else []),
        *([ckpt.buffer] if meta["replay_buffer"] else []),
        *([ckpt.state] if with_state else []),
    ]
    for path in files:  # before any reader opens them: a FIFO would block it, a device feed it forever
        kind = describe(path)
        if kind != "file":
            raise ValueError(f"checkpoint file {str(path)!r}: {'missing' if kind is None else kind}; expected a file")
    _check_model_zip(model, ckpt.model, where)
    if meta["best_model"]:
        check_zip(ckpt.best, f"checkpoint file {str(ckpt.best)!r}")
    model.set_parameters(str(ckpt.model), exact_match=True, device="cpu")  # .pth only, weights_only=True
    _load_pytorch_variables(model, ckpt.model, where)
    if meta["replay_buffer"]:
        _load_buffer(model, ckpt.buffer, f"checkpoint file {str(ckpt.buffer)!r}", cut=not with_state)
    model.num_timesteps = meta["num_timesteps"]
    model._n_updates = meta["n_updates"]
    model._episode_num = meta["episode_num"]
    if meta["warmup_rng"] is not None and hasattr(model, "warmup_std"):
        rng = np.random.default_rng()
        rng.bit_generator.state = meta["warmup_rng"]
        model._warmup_rng = rng
    if not with_state:
        print(
            f"checkpoint {ckpt.name} has no env and random states (format 1, from an older version): "
            "resuming from it with new episodes, not bit for bit as the run would have gone on",
            file=sys.stderr,
        )
    elif not _load_state(model, ckpt, meta):
        print(
            f"checkpoint {ckpt.name}: replaying the training env did not reproduce its last observation "
            "(another machine or library version?): resuming from the replayed env, not bit for bit",
            file=sys.stderr,
        )
    return meta["validation"]


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text[:300]}{'...' if len(text) > 300 else ''}"


def load_latest(
    folder: Path, make_model: Callable[[], Any], model: Any = None
) -> tuple[Any, Checkpoint | None, dict[str, Any]]:
    """The model of the newest checkpoint in ``folder`` that loads whole, that checkpoint and
    its validation state; a fresh model, None and an empty state when none does. A checkpoint
    that fails is named on stderr in one line (a SIGKILL may have cut the newest one).
    ``make_model`` builds a fresh model of the run; ``model`` is one, if already built.
    """
    model = make_model() if model is None else model
    for ckpt in checkpoints(folder):
        try:
            state = restore(model, ckpt)
        except Exception as e:  # whatever a cut or hostile file makes the readers raise
            print(f"skipping checkpoint {ckpt.name}: {_one_line(e)}", file=sys.stderr)
            model = make_model()  # the failed load may have filled part of it
            continue
        return model, ckpt, state
    return model, None, {"curve": [], "best": None}


def _discard_after(folder: Path, steps: int) -> None:
    """Move the checkpoint files after ``steps`` (a killed trajectory's) to ``discarded/``."""
    later = []
    for p in sorted(folder.iterdir()) if folder.is_dir() else []:
        m = _FILE.fullmatch(p.name)
        if m and int(m.group(1)) > steps:
            later.append(p)
    if not later:
        return
    aside = folder / "discarded"
    aside.mkdir(exist_ok=True)
    for p in later:
        p.replace(aside / p.name)
    print(f"moved {len(later)} checkpoint file(s) after {steps} steps to {aside}", file=sys.stderr)


def rewind(out: Path, ckpt: Checkpoint, state: dict[str, Any]) -> None:
    """Put the run folder ``out`` back as it was at ``ckpt`` (its validation ``state``):
    ``best_model.zip`` from the checkpoint's copy (or none), ``validation.json`` without the
    points after it, and the checkpoints after it set aside.
    """
    dropped = len(_current_curve(out)) - len(state["curve"])
    if state["best"] is not None:
        write_with(out / "best_model.zip", lambda tmp: shutil.copyfile(ckpt.best, tmp))
    else:
        (out / "best_model.zip").unlink(missing_ok=True)
    write_json_atomic(out / "validation.json", state)
    if dropped > 0:
        print(f"dropped {dropped} validation point(s) made after the checkpoint at {ckpt.steps} steps", file=sys.stderr)
    _discard_after(ckpt.folder, ckpt.steps)


#: what a run folder holds, as astsmc-train writes it: these are folders when present ...
RUN_FOLDERS = ("checkpoints", "checkpoints/discarded", "tb")
#: ... and these regular files (a symlink to one is one)
RUN_FILES = (
    "config.yml",
    "args.yml",
    "command.txt",
    "validation.json",
    "best_model.zip",
    "final_model.zip",
    "warm_start.json",
    "warm_start_data.npz",
)


MAX_ANCHOR_SAMPLES = 100_000_000  #: samples of a teacher anchor's file (a warm start labels far fewer)


def read_anchor(path: Path, obs_size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The teacher anchor's samples (``astsmc_train.cli.WARM_DATA``: ``obs`` (m, ``obs_size``),
    ``labels`` (m, actions) and ``next_obs`` (m, ``obs_size``; a file written before the anchor
    had smoothness terms has none: None), float32, finite), read as data only
    (``allow_pickle=False``).

    Raises:
        ValueError: one line naming the file and what is wrong: missing, not an .npz, an entry
            missing, of another dtype or shape, or not finite.
    """
    where = f"teacher anchor file {str(path)!r}"
    if not path.is_file():
        raise ValueError(f"{where}: missing (written by the warm start; the run needs it with bc_weight > 0)")
    try:
        npz = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
        raise ValueError(f"{where}: not a numpy .npz file ({_one_line(e)})") from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise ValueError(f"{where}: expected a numpy .npz file of the arrays obs and labels, got one array")
    with npz:
        if sorted(npz.files) not in (["labels", "obs"], ["labels", "next_obs", "obs"]):
            raise ValueError(f"{where}: expected the arrays obs, labels and next_obs, got {sorted(npz.files)}")
        obs = _array(npz, "obs", np.float32, None, where)
        labels = _array(npz, "labels", np.float32, None, where)
        following = _array(npz, "next_obs", np.float32, None, where) if "next_obs" in npz.files else None
    if obs.ndim != 2 or obs.shape[1] != obs_size or labels.ndim != 2 or len(labels) != len(obs):
        raise ValueError(
            f"{where}: expected obs (m, {obs_size}) and labels (m, actions), got {obs.shape} and {labels.shape}"
        )
    if following is not None and following.shape != obs.shape:
        raise ValueError(f"{where}: expected next_obs of obs's shape {obs.shape}, got {following.shape}")
    if not 0 < len(obs) <= MAX_ANCHOR_SAMPLES:
        raise ValueError(f"{where}: expected 1 to {MAX_ANCHOR_SAMPLES} samples, got {len(obs)}")
    _finite(obs, "obs", where)
    _finite(labels, "labels", where)
    if following is not None:
        _finite(following, "next_obs", where)
    return obs, labels, following


def check_run_folder(out: Path) -> None:
    """Refuse a run folder ``out`` that is not laid out as astsmc-train writes it, before
    ``--resume`` changes anything in it: each of :data:`RUN_FOLDERS` must be a folder if
    present (``checkpoints`` its own, not a symlink: checkpoints are written and moved in it),
    each of :data:`RUN_FILES` a regular file if present.

    Raises:
        ValueError: one line naming the entry, what it is and what was expected.
    """
    article = {"file": "a regular file", "folder": "a folder"}
    problem = None
    for name in (*RUN_FOLDERS, *RUN_FILES):
        expected = "folder" if name in RUN_FOLDERS else "file"
        kind = describe(out / name)
        if kind not in (None, expected):
            problem = f"{name} is {article.get(kind, kind)}; expected {article[expected]}"
        elif name == "checkpoints" and (out / name).is_symlink():
            problem = f"{name} is a symlink to {os.readlink(out / name)!r}; expected the run's own folder"
        if problem:
            break
    if problem:
        raise ValueError(
            f"--resume: {str(out)!r} is not a run folder as astsmc-train writes it: {problem}; nothing changed"
        )


def start_over(out: Path, folder: Path) -> None:
    """Clear what a run wrote before it had a checkpoint: no curve, no best model, and every
    checkpoint file set aside.
    """
    (out / "best_model.zip").unlink(missing_ok=True)
    (out / "validation.json").unlink(missing_ok=True)
    _discard_after(folder, -1)


def _current_curve(out: Path) -> list[Any]:
    """The points of ``out/validation.json`` now ([] when unreadable, not a regular file or
    larger than :data:`~astsmc_train.files.MAX_VALIDATION_BYTES`).
    """
    path = out / "validation.json"
    try:
        curve = read_json(path, MAX_VALIDATION_BYTES, str(path))["curve"]
    except (ValueError, KeyError, TypeError):
        return []
    return curve if isinstance(curve, list) else []


class CheckpointCallback(BaseCallback):
    """Write a data-only checkpoint every ``freq`` SB3 timesteps (summed over sub-envs) into
    ``folder``: at the first rollout start on or after each multiple of ``freq``, and at the
    end of training if one is due. A rollout's start is between two iterations of SB3's
    ``learn`` loop (the last rollout stored and trained on), where a resumed ``learn`` goes on
    as the uninterrupted one; torch's random state is the one the rollout began with
    (``_rollout_torch_rng``, :mod:`astsmc_train.algorithms`: gSDE draws its noise before this
    callback runs).

    Put it after ``validation`` in the callback list, so that the final validation is in the
    last checkpoint's snapshot.
    """

    def __init__(self, freq: int, folder: Path, validation: ValidationCallback) -> None:
        super().__init__()
        self.freq, self.folder, self.validation = int(freq), Path(folder), validation
        self._next = self.freq

    def _on_training_start(self) -> None:
        self._next = (self.model.num_timesteps // self.freq + 1) * self.freq

    def _save(self, torch_rng: Any) -> None:
        if self.model.num_timesteps >= self._next:
            best = self.validation.out / "best_model.zip"
            save_checkpoint(self.model, self.folder, self.validation.state, best, torch_rng)
            self._next = (self.model.num_timesteps // self.freq + 1) * self.freq

    def _on_rollout_start(self) -> None:
        self._save(getattr(self.model, "_rollout_torch_rng", None))

    def _on_training_end(self) -> None:
        self._save(None)

    def _on_step(self) -> bool:
        return True
