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
* ``best_model_N_steps.zip``: ``best_model.zip`` as it was at the checkpoint (if any);
* ``model_N_steps.json``, written last: the counters ``learn(reset_num_timesteps=False)``
  goes on from (``num_timesteps``, ``_n_updates``, ``_episode_num``, the warm-up RNG), and the
  validation curve as it was at the checkpoint. A checkpoint exists when this file does.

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

FORMAT = 1  #: the version of the sidecar's layout
#: the replay buffer's arrays a checkpoint keeps (those the buffer has)
BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
#: the largest sidecar [bytes] (its validation curve is a few hundred bytes a point)
MAX_SIDECAR_BYTES = 16 * 2**20
#: members of an SB3 zip that are not state dicts (never read on resume)
_OTHER_MEMBERS = {"data", "_stable_baselines3_version", "system_info.txt"}
_FILE = re.compile(r"(?:model|model_replay_buffer|best_model)_(\d+)_steps\.(?:zip|json|npz|pkl)")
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


def save_checkpoint(model: Any, folder: Path, validation: dict[str, Any], best_model: Path) -> Checkpoint:
    """Write the checkpoint of ``model`` at its ``num_timesteps`` (see the module docstring);
    ``validation`` is the validation state now, ``best_model`` the run's ``best_model.zip``.
    """
    ckpt = Checkpoint(folder, int(model.num_timesteps))
    folder.mkdir(parents=True, exist_ok=True)
    ckpt.sidecar.unlink(missing_ok=True)  # until it is written again, the checkpoint does not exist
    write_with(ckpt.model, lambda tmp: model.save(tmp))
    off_policy = getattr(model, "replay_buffer", None) is not None
    if off_policy:
        write_with(ckpt.buffer, lambda tmp: _save_buffer(model.replay_buffer, tmp))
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


def read_sidecar(ckpt: Checkpoint, model: Any) -> dict[str, Any]:
    """The checkpoint's sidecar, type-checked against ``model`` (a fresh model of the run).

    Raises:
        ValueError: one line naming the file and the bad entry.
    """
    where = str(ckpt.sidecar)
    meta = read_json(ckpt.sidecar, MAX_SIDECAR_BYTES, where)  # a regular file, at most the limit read
    if not isinstance(meta, dict):
        raise ValueError(f"{where}: expected a JSON mapping, got {type(meta).__name__}")
    if meta.get("format") != FORMAT:
        raise ValueError(f"{where}: format: expected {FORMAT}, got {meta.get('format')!r}")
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
    if rng is not None:
        ok = (
            isinstance(rng, dict)
            and set(rng) == {"bit_generator", "state", "has_uint32", "uinteger"}
            and rng["bit_generator"] == "PCG64"
            and isinstance(rng["state"], dict)
            and set(rng["state"]) == {"state", "inc"}
            and all(type(v) is int and 0 <= v < 2**128 for v in rng["state"].values())
            and type(rng["has_uint32"]) is int
            and type(rng["uinteger"]) is int
            and 0 <= rng["uinteger"] < 2**32
        )
        if not ok:
            raise ValueError(f"{where}: warmup_rng: expected null or a PCG64 state, got {str(rng)[:80]!r}")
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


def _load_buffer(model: Any, path: Path, where: str) -> None:
    """Copy the ``.npz`` buffer into ``model.replay_buffer`` once every array has passed."""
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
    if buffer.optimize_memory_usage and (buffer.pos > 0 or buffer.full):  # SB3's cut of the last trajectory
        buffer.dones[(buffer.pos - 1) % size] = True


def restore(model: Any, ckpt: Checkpoint) -> dict[str, Any]:
    """Load the checkpoint into ``model`` (freshly built, as the run's config builds it);
    returns the validation state at the checkpoint. ``model`` is undefined if this fails:
    build a new one.

    Raises:
        ValueError (or another error of the readers): one line naming the bad file.
    """
    meta = read_sidecar(ckpt, model)
    where = f"checkpoint file {str(ckpt.model)!r}"
    files = [
        ckpt.model,
        *([ckpt.best] if meta["best_model"] else []),
        *([ckpt.buffer] if meta["replay_buffer"] else []),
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
        _load_buffer(model, ckpt.buffer, f"checkpoint file {str(ckpt.buffer)!r}")
    model.num_timesteps = meta["num_timesteps"]
    model._n_updates = meta["n_updates"]
    model._episode_num = meta["episode_num"]
    if meta["warmup_rng"] is not None and hasattr(model, "warmup_std"):
        rng = np.random.default_rng()
        rng.bit_generator.state = meta["warmup_rng"]
        model._warmup_rng = rng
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
RUN_FILES = ("config.yml", "args.yml", "command.txt", "validation.json", "best_model.zip", "final_model.zip")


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
    """Write a data-only checkpoint every ``freq`` SB3 timesteps (summed over sub-envs; at the
    first step on or after each multiple of ``freq``) into ``folder``.

    Put it after ``validation`` in the callback list, so that a validation at the same step is
    in the checkpoint's snapshot.
    """

    def __init__(self, freq: int, folder: Path, validation: ValidationCallback) -> None:
        super().__init__()
        self.freq, self.folder, self.validation = int(freq), Path(folder), validation
        self._next = self.freq

    def _on_training_start(self) -> None:
        self._next = (self.model.num_timesteps // self.freq + 1) * self.freq

    def _on_step(self) -> bool:
        if self.model.num_timesteps >= self._next:
            save_checkpoint(self.model, self.folder, self.validation.state, self.validation.out / "best_model.zip")
            self._next = (self.model.num_timesteps // self.freq + 1) * self.freq
        return True
