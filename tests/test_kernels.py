"""The compiled per-period kernels: their tanh, their finiteness check, and that compiling
them with numba's noalias flag (so that LLVM vectorises them) changes no bit.
"""

from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

import gymnasium as gym
import numba
import numpy as np
import pytest

import astsmc_gym
from astsmc_gym import _jit, core, plant

N_COEF = len(plant.COEF_NAMES)


def ulps(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    """|got - want| in units of the last place of want."""
    return np.abs(got - want) / np.spacing(np.abs(want))


def test_tanh_is_within_a_few_ulp_of_libm_everywhere():
    rng = np.random.default_rng(0)
    x = np.concatenate(
        [
            np.linspace(-25.0, 25.0, 200_001),
            np.geomspace(1e-300, 30.0, 20_000),
            rng.standard_normal(20_000) * 3.0,
            [0.34657359027997264, 0.625, 19.06, 20.0, 21.0, 1e300, 5e-324],  # ln2/2, branch and cap edges
        ]
    )
    x = np.concatenate([x, -x])
    got = plant.tanh_array(x)
    want = np.array([math.tanh(v) for v in x])
    assert ulps(got, want).max() <= 4.0  # libm's own error is within 1 ulp
    assert np.all(np.abs(got) <= 1.0) and np.array_equal(np.sign(got), np.sign(want))


def test_tanh_special_values():
    got = plant.tanh_array(np.array([0.0, -0.0, np.inf, -np.inf, np.nan]))
    assert got[0] == 0.0 and not np.signbit(got[0])
    assert got[1] == 0.0 and np.signbit(got[1])  # -0 keeps its sign, as libm's
    assert got[2] == 1.0 and got[3] == -1.0 and np.isnan(got[4])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("where", [0, 1, 4, 7, 8, 100, 12_287])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_all_finite_finds_one_bad_entry_anywhere(dtype, where, bad):
    x = np.linspace(-10.0, 10.0, 12_288).astype(dtype)
    assert core._all_finite(x)
    x[where] = bad
    assert not core._all_finite(x)


def random_batch(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A state, a discretisation (flat) and an action for n episodes drawn from "randomized"."""
    env = gym.make_vec(astsmc_gym.ENV_ID, num_envs=n)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(30):  # away from rest, so that the friction's tanh is not at 0
        env.step(rng.uniform(-12, 12, (n, 3)).astype(np.float32))
    batch = env.unwrapped._batch
    return batch.state.copy(), batch.disc, rng.uniform(-12, 12, (n, 3)).astype(np.float32)


@pytest.mark.parametrize("n", [1, 5, 37])  # remainders of every size beside full vector lanes
def test_noalias_compile_gives_the_bits_of_a_plain_compile(n):
    state, disc, action = random_batch(n)
    plain = numba.njit(cache=False, error_model="numpy")(plant.advance.py_func)
    s_fast, s_plain = state.copy(), state.copy()
    rows_fast, k = plant.flat_views(s_fast, disc)
    rows_plain, _ = plant.flat_views(s_plain, disc)
    out_fast = plant.advance(*rows_fast, action.reshape(-1), k, 10.0)
    out_plain = plain(*rows_plain, action.reshape(-1), k, 10.0)
    assert np.abs(s_fast - state).max() > 1e-6  # the step moved the state
    np.testing.assert_array_equal(s_fast, s_plain)
    for a, b in zip(out_fast, out_plain, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.skipif(not _jit.NOALIAS, reason="numba's internals for the noalias flag are missing")
def test_noalias_kernels_mark_their_array_arguments():
    fresh = _jit.njit_noalias(cache=False)(plant.advance.py_func)
    rows = [np.zeros(6) for _ in range(4)]
    fresh(*rows, np.zeros(6), np.zeros((N_COEF, 6)), 10.0)
    llvm_ir = next(iter(fresh.inspect_llvm().values()))
    inner = [line for line in llvm_ir.splitlines() if line.startswith("define") and "noalias" in line]
    assert any(line.count("noalias") >= 8 for line in inner)  # every array's data pointer, at least


def test_episode_bits_do_not_depend_on_the_batch_or_position():
    """Episode i of a batch of 37 (inside a vector lane or in the remainder) equals the same
    episode alone, for each of a few positions.
    """
    state, disc, action = random_batch(37)
    s_all = state.copy()
    rows, k = plant.flat_views(s_all, disc)
    plant.advance(*rows, action.reshape(-1), k, 10.0)
    for i in (0, 13, 36):
        s_one = np.ascontiguousarray(state[:, i : i + 1])
        one = plant.Discretization(disc.dt, np.ascontiguousarray(disc.coef[:, i : i + 1]))
        rows1, k1 = plant.flat_views(s_one, one)
        plant.advance(*rows1, action[i].copy(), k1, 10.0)
        np.testing.assert_array_equal(s_one[:, 0], s_all[:, i])


def test_unpickled_vector_env_continues_identically_through_autoresets():
    """Unpickling rebuilds the batch's views (pickle copies views apart), so the twin's resets
    and truncations still follow the original.
    """
    env = gym.make_vec(astsmc_gym.ENV_ID, num_envs=3, max_episode_steps=40)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    for _ in range(25):
        env.step(rng.uniform(-5, 5, (3, 3)).astype(np.float32))
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(100):  # two truncations and their autoresets
        a = rng.uniform(-5, 5, (3, 3)).astype(np.float32)
        r1, r2 = env.step(a), twin.step(a)
        for x, y in zip(r1[:4], r2[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(r1[4]["time"], r2[4]["time"])
    assert twin.unwrapped._batch.origin.base is twin.unwrapped._batch._meta


def test_without_numbas_internals_the_kernels_fall_back_to_a_plain_compile(monkeypatch):
    """A numba without the internals njit_noalias relies on gets numba.njit: same results."""
    monkeypatch.setattr(_jit, "NOALIAS", False)
    fallback = _jit.njit_noalias(cache=False)(plant.advance.py_func)
    assert type(fallback) is type(numba.njit(lambda: 0))  # a plain CPU dispatcher
    state, disc, action = random_batch(5)
    s1, s2 = state.copy(), state.copy()
    (r1, k), (r2, _) = plant.flat_views(s1, disc), plant.flat_views(s2, disc)
    for a, b in zip(
        fallback(*r1, action.reshape(-1), k, 10.0), plant.advance(*r2, action.reshape(-1), k, 10.0), strict=True
    ):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(s1, s2)


def test_the_fast_path_is_active_on_the_pinned_numba_range():
    """The installed numba lies in the tested range, pyproject pins exactly that range, and the
    probe passed: the kernels are compiled with the noalias flag.
    """
    low, high = _jit.TESTED_NUMBA
    assert low <= _jit._version(numba.__version__) < high
    pyproject = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    pin = f'"numba>={low[0]}.{low[1]},<{high[0]}.{high[1]}"'
    assert pin in pyproject
    assert _jit.NOALIAS and _jit.FALLBACK_REASON == ""
    assert type(plant.advance).__name__ == "_NoAliasDispatcher"


@pytest.mark.slow  # a fresh interpreter per case
@pytest.mark.parametrize(
    ("patch", "reason"),
    [
        ("numba.__version__ = '0.99.0'", "outside the tested range"),
        ("import numba.core.registry as r; del r.CPUDispatcher", "AttributeError"),
        ("import numba.core.registry as r; r.CPUTarget.__init__ = lambda self: None", "TypeError"),  # a new signature
    ],
)
def test_a_failed_probe_falls_back_to_plain_njit_with_one_warning(patch, reason):
    """Outside the range, with internals missing or a changed signature, the import still
    works, warns once naming the reason, and the kernels give the same results.
    """
    code = (
        f"import numba; {patch}\n"
        "import warnings, numpy as np\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    from astsmc_gym import _jit\n"
        "    import gymnasium as gym, astsmc_gym\n"
        "    env = gym.make('ThreeDofArm-v0'); obs, _ = env.reset(seed=3)\n"
        "    for _ in range(5): obs, *_ = env.step(np.ones(3, np.float32))\n"
        "msgs = [str(x.message) for x in w if 'plain numba.njit' in str(x.message)]\n"
        "print(_jit.NOALIAS, len(msgs), msgs[0] if msgs else '', repr(obs.tolist()))\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp()}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert res.returncode == 0, res.stderr
    noalias, count, rest = res.stdout.split(" ", 2)
    assert noalias == "False" and count == "1" and reason in rest
    env_fast = gym.make(astsmc_gym.ENV_ID)
    obs, _ = env_fast.reset(seed=3)
    for _ in range(5):
        obs, *_ = env_fast.step(np.ones(3, np.float32))
    assert rest.rstrip().endswith(repr(obs.tolist()))  # the same bits on the fallback
