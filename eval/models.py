"""Loading trained stable-baselines3 models as data, without running code from the file.

A stable-baselines3 ``.zip`` holds ``policy.pth`` (the weights, a torch file) and ``data``
(JSON). Some JSON entries (the spaces, the policy class, schedules) are cloudpickled objects,
and unpickling runs whatever code the file's author put there. :func:`load_sb3_policy` never
unpickles them: it reads the JSON as text, rebuilds the spaces from their plain fields, names
the policy class from the algorithm, replaces every other pickled entry by a harmless
placeholder (SB3's documented ``custom_objects`` safeguard), and SB3 then reads the weights
with ``torch.load(weights_only=True)``, which refuses anything but tensors.

A model loads for prediction: its replay buffer is not allocated (``buffer_size`` 1), and a
file loads once per process (a cache keyed by its path, size and modification time; the
leaderboard builds each policy once per suite). Treat the returned model as read-only.

Before any member of a zip is read, :func:`check_zip` checks the sizes its central directory
declares (zipfile never inflates a member past its declared size): at most
:data:`MAX_ZIP_BYTES` in all, :data:`MAX_ZIP_MEMBERS` members, and no member over 1 MiB
inflating more than :data:`MAX_ZIP_RATIO` times its compressed size. A stored space is
rebuilt only when it has at most :data:`MAX_SPACE_ELEMENTS` entries. The training side
(``astsmc_train.checkpoints``) checks its checkpoints with the same :func:`check_zip`.

What remains of the risk: a malicious file can still hold wrong weights (a policy that acts
badly), and a bug in torch's or zipfile's readers could be exploited; load untrusted models
in a sandbox all the same.
"""

from __future__ import annotations

import importlib.util
import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ALGORITHMS",
    "MAX_SPACE_ELEMENTS",
    "MAX_ZIP_BYTES",
    "MAX_ZIP_MEMBERS",
    "MAX_ZIP_RATIO",
    "RL_EXTRA_HINT",
    "check_zip",
    "load_sb3_policy",
    "require_rl",
    "rl_available",
    "set_torch_threads",
]

ALGORITHMS = ("sac", "td3", "ppo", "a2c", "ddpg")
#: what to install for the learned policies (a core install has neither SB3 nor torch)
RL_EXTRA_HINT = "pip install 'astsmc-gym[rl]' (stable-baselines3 and torch, CPU wheel)"
#: the uncompressed size [bytes] a zip's members may declare in all (a model is a few MiB)
MAX_ZIP_BYTES = 512 * 2**20
#: the members a zip may hold (an SB3 model has about 6)
MAX_ZIP_MEMBERS = 64
#: the largest uncompressed/compressed ratio of a member over 1 MiB (DEFLATE peaks near 1032)
MAX_ZIP_RATIO = 100
#: the entries a stored observation or action space may have (ours have 14 to 39)
MAX_SPACE_ELEMENTS = 1_000_000


def rl_available() -> bool:
    """Whether stable-baselines3 and torch are installed (the ``rl`` extra)."""
    try:
        return all(importlib.util.find_spec(m) is not None for m in ("stable_baselines3", "torch"))
    except (ImportError, ValueError):  # a broken or half-removed install
        return False


def require_rl(what: str) -> None:
    """Raise a one-line ``ValueError`` naming ``what`` when the ``rl`` extra is missing."""
    if not rl_available():
        raise ValueError(f"{what} needs the rl extra: {RL_EXTRA_HINT}")


def set_torch_threads(threads: int = 1) -> None:
    """Give torch ``threads`` intra-op threads (one per worker): on a shared 2-core machine
    torch's default of one per core makes small-MLP inference contend and slow down about 10x.
    """
    import torch

    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def _mib(n: int) -> str:
    return f"{n / 2**20:.0f} MiB" if n >= 2**20 else f"{n} bytes"


def check_zip(
    path: str | Path,
    where: str,
    max_bytes: int = MAX_ZIP_BYTES,
    max_ratio: float = MAX_ZIP_RATIO,
    max_members: int = MAX_ZIP_MEMBERS,
) -> list[zipfile.ZipInfo]:
    """Check what the zip ``path`` declares before any member is read (its central directory
    only): at most ``max_members`` members, ``max_bytes`` uncompressed bytes in all, and no
    member over 1 MiB with an uncompressed/compressed ratio above ``max_ratio``. zipfile
    never inflates a member past its declared size (a lie fails its CRC), so the check holds.

    Returns:
        the members' ``ZipInfo``.

    Raises:
        ValueError: one line naming ``where`` (the file) and the limit it breaks, or saying it
            is not a zip.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > max_bytes:  # a stored zip is about as large as its content
            raise ValueError(f"{where}: the file is {_mib(size)}, more than the limit of {_mib(max_bytes)}")
        with zipfile.ZipFile(p) as z:
            infos = z.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError) as e:
        raise ValueError(f"{where}: not a readable zip archive ({e})") from None
    if len(infos) > max_members:
        raise ValueError(f"{where}: {len(infos)} members, more than the limit of {max_members}")
    total = sum(i.file_size for i in infos)
    if total > max_bytes:
        msg = f"{where}: its members declare {_mib(total)} uncompressed, more than the limit of {_mib(max_bytes)}"
        raise ValueError(msg)
    for i in infos:
        if i.file_size > 2**20 and i.file_size > max_ratio * max(i.compress_size, 1):
            ratio = i.file_size / max(i.compress_size, 1)
            msg = f"{where}: member {i.filename!r} inflates {ratio:.0f} times, more than the limit of {max_ratio:g}"
            raise ValueError(msg)
    return infos


def _algorithm_class(name: str) -> Any:
    import stable_baselines3 as sb3

    return getattr(sb3, name.upper())


BOX_ONLY = "only Box spaces are supported"


def _space_from_json(entry: dict[str, Any], key: str, where: str) -> Any:
    """A Box space rebuilt from the plain fields SB3 writes beside the pickled one (at most
    :data:`MAX_SPACE_ELEMENTS` entries).
    """
    from gymnasium import spaces

    try:
        shape = tuple(json.loads(str(entry["_shape"]).replace("(", "[").replace(",)", "]").replace(")", "]")))
    except (KeyError, ValueError, TypeError) as e:
        raise ValueError(f"{where}: cannot rebuild {key} from the file's data ({e}); {BOX_ONLY}") from None
    if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape):
        raise ValueError(f"{where}: {key} has shape {list(shape)}; expected non-negative integers")
    elements = math.prod(shape)
    if elements > MAX_SPACE_ELEMENTS:
        limit = MAX_SPACE_ELEMENTS
        raise ValueError(f"{where}: {key} has shape {list(shape)} ({elements} entries), more than the limit of {limit}")
    try:
        dtype = np.dtype(str(entry["dtype"]))

        def arr(text: str) -> np.ndarray:
            values = np.array(str(text).replace("[", " ").replace("]", " ").split(), dtype=np.float64)
            return values.reshape(shape) if values.size == elements else np.full(shape, values[0])

        low, high = arr(entry["low"]), arr(entry["high"])
    except (KeyError, ValueError, TypeError, IndexError) as e:
        msg = f"{where}: cannot rebuild {key} from the file's data ({e}); {BOX_ONLY}"
        raise ValueError(msg) from None
    return spaces.Box(low.astype(dtype), high.astype(dtype), shape, dtype)


_CACHE: dict[tuple[str, int, int, str | None], Any] = {}


def load_sb3_policy(path: str | Path, algo: str | None = None) -> Any:
    """Load a stable-baselines3 model for prediction, without unpickling anything (cached per
    file and modification; see the module docstring).

    Args:
        path: the model's ``.zip``.
        algo: ``sac``, ``td3``, ``ppo``, ...; read from the file when omitted.

    Raises:
        ValueError: one line, when the file is missing, not a zip, truncated or corrupt, not an
            SB3 model, of an unknown algorithm, or fails to load.
    """
    p = Path(path)
    where = f"model file {str(p)!r}"
    require_rl(where)
    if not p.is_file():
        raise ValueError(f"{where}: no such file")
    stat = p.stat()
    key = (str(p.resolve()), stat.st_size, stat.st_mtime_ns, algo)
    if key not in _CACHE:
        _CACHE[key] = _load(p, algo, where)
    return _CACHE[key]


def _load(p: Path, algo: str | None, where: str) -> Any:
    """:func:`load_sb3_policy` without the cache."""
    if not zipfile.is_zipfile(p):
        raise ValueError(f"{where}: not a stable-baselines3 model (not a zip archive, or truncated)")
    check_zip(p, where)  # before any member is read
    try:
        with zipfile.ZipFile(p) as z:
            names = set(z.namelist())
            if "data" not in names or "policy.pth" not in names:
                raise ValueError(f"{where}: not a stable-baselines3 model (no 'data' and 'policy.pth' inside)")
            bad = z.testzip()
            if bad is not None:
                raise ValueError(f"{where}: corrupt entry {bad!r}")
            data = json.loads(z.read("data").decode())
    except (zipfile.BadZipFile, OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{where}: corrupt ({e})") from None
    except RecursionError:
        raise ValueError(f"{where}: corrupt (its 'data' JSON is nested too deeply)") from None
    if not isinstance(data, dict):
        kind = type(data).__name__
        raise ValueError(f"{where}: not a stable-baselines3 model ('data' is a JSON {kind}, not an object)")
    if algo is None:
        policy_class = data.get("policy_class")
        module = str(policy_class.get("__module__", "")) if isinstance(policy_class, dict) else ""
        algo = next((a for a in ALGORITHMS if f".{a}." in module), None)
        if algo is None and module.endswith("common.policies"):  # actor-critic: PPO or A2C
            algo = "ppo" if "clip_range" in data else "a2c"
        if algo is None:
            msg = f"{where}: cannot tell the algorithm; give it as sb3:PATH.zip:ALGO, one of {list(ALGORITHMS)}"
            raise ValueError(msg)
    algo = algo.lower()
    if algo not in ALGORITHMS:
        raise ValueError(f"{where}: unknown algorithm {algo!r}; valid algorithms are {list(ALGORITHMS)}")
    cls = _algorithm_class(algo)
    custom: dict[str, Any] = {}
    for key, entry in data.items():
        if not (isinstance(entry, dict) and ":serialized:" in entry):
            continue
        if key in ("observation_space", "action_space"):
            custom[key] = _space_from_json(entry, key, where)
        else:
            custom[key] = _placeholder(key, cls)
    if "buffer_size" in data:  # prediction needs no replay buffer (SB3 would allocate it in full)
        custom["buffer_size"] = 1
    try:
        return cls.load(p, custom_objects=custom, device="cpu")
    except Exception as e:  # a failed load is one line, whatever the library raised
        raise ValueError(f"{where}: cannot load it as {algo.upper()} ({type(e).__name__}: {e})") from None


def _constant(*_: Any) -> float:
    """Placeholder for a pickled schedule: never used for prediction."""
    return 0.0


def _placeholder(key: str, cls: Any) -> Any:
    """A harmless stand-in for a pickled entry of SB3's data (what prediction needs of it)."""
    from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer
    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit

    if key == "policy_class":
        return cls.policy_aliases["MlpPolicy"]
    if key == "policy_kwargs":
        return {}
    if key == "replay_buffer_class":
        return ReplayBuffer
    if key == "rollout_buffer_class":
        return RolloutBuffer
    if key == "train_freq":
        return TrainFreq(1, TrainFrequencyUnit.STEP)
    if key.startswith("_last") or key.endswith("_buffer") or key == "action_noise":
        return None
    return _constant  # schedules (learning rate, clip range, ...)
