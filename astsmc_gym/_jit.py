"""Compiling the per-period kernels so that LLVM can vectorise them.

numba passes every array to a compiled function as a raw data pointer, and tells LLVM nothing
about whether two arrays overlap. A loop that writes four state rows while it reads eighteen
coefficient rows then needs a run-time overlap check for every pair, LLVM gives up ("too many
memory checks needed") and the loop runs one element at a time. numba has a compiler flag,
``noalias``, that marks every pointer argument ``noalias`` (its parallel back end sets it on
the kernels it proves alias-free); :func:`njit_noalias` compiles with it set, so the same
loops run on SIMD registers. The flag changes no arithmetic: without fast-math every element
still gets the IEEE operations of the source in their order, so the bits are those of a plain
``numba.njit`` compile (tested), whether an element falls in a vector lane or in the
loop's scalar remainder.

The flag is a promise: **the arrays passed to such a kernel must not overlap in memory**
(distinct rows of one array are fine). Every caller in this package passes distinct buffers.

The hook uses numba internals, so it sits behind a pinned range and a probe. The package
requires numba in the range the hook is tested with (:data:`TESTED_NUMBA`, also the bound in
``pyproject.toml``); at import a probe compiles and runs a small kernel through the hook and
checks its result. If anything in that fails (the internals are missing, a signature changed,
the compile or the call raises, the result is wrong), :func:`njit_noalias` falls back to
``numba.njit`` (the same results, without the vector speed-up) and warns once, naming the
reason; :data:`NOALIAS` says which one is in use and :data:`FALLBACK_REASON` why.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numba

__all__ = ["FALLBACK_REASON", "NOALIAS", "TESTED_NUMBA", "njit_noalias"]

#: numba releases the hook is tested with: ``>=`` the first, ``<`` the second (pyproject's bound)
TESTED_NUMBA = ((0, 60), (0, 69))


def _build_dispatcher() -> type:
    """Numba's CPU dispatcher with the ``noalias`` flag set (raises if the internals moved)."""
    from numba.core import cpu, registry

    class _NoAliasOptions(cpu.CPUTargetOptions):
        """numba's CPU options, with the compiler flag ``noalias`` set."""

        def finalize(self, flags: Any, options: dict[str, Any]) -> None:
            super().finalize(flags, options)
            flags.noalias = True

    class _NoAliasTarget(registry.CPUTarget):
        """The CPU target with :class:`_NoAliasOptions`, sharing numba's own typing and
        target contexts (one LLVM engine, one set of registered functions).
        """

        options = _NoAliasOptions

        @property
        def target_context(self) -> Any:
            return registry.cpu_target.target_context

        @property
        def typing_context(self) -> Any:
            return registry.cpu_target.typing_context

    class _NoAliasDispatcher(registry.CPUDispatcher):
        targetdescr = _NoAliasTarget("cpu")

    return _NoAliasDispatcher


def _probe_kernel(x: Any, y: Any) -> None:  # pragma: no cover - compiled
    for i in range(x.shape[0]):
        y[i] = 2.0 * x[i] + 1.0


def _probe(dispatcher: type) -> None:
    """Compile and run a small kernel through ``dispatcher``; raise unless it is right."""
    import numpy as np

    kernel = dispatcher(py_func=_probe_kernel, locals={}, targetoptions={"nopython": True, "nogil": True})
    x = np.arange(37, dtype=np.float64)
    y = np.empty_like(x)
    kernel(x, y)
    if not np.array_equal(y, 2.0 * x + 1.0):
        raise RuntimeError("the probe kernel computed wrong values")
    if not kernel.signatures:
        raise RuntimeError("the probe kernel was not compiled")


def _version(text: str) -> tuple[int, int]:
    major, minor = text.split(".")[:2]
    return int(major), int("".join(c for c in minor if c.isdigit()) or 0)


def _select() -> tuple[type | None, str]:
    """The noalias dispatcher and ``""``, or ``None`` and the reason to fall back."""
    low, high = TESTED_NUMBA
    try:
        if not low <= _version(numba.__version__) < high:
            return None, f"numba {numba.__version__} is outside the tested range >={low}, <{high}"
        dispatcher = _build_dispatcher()
        _probe(dispatcher)
    except Exception as e:  # any failure of the hook means the plain compile
        return None, f"the noalias probe failed on numba {numba.__version__} ({type(e).__name__}: {e})"
    return dispatcher, ""


_NoAliasDispatcher, FALLBACK_REASON = _select()
NOALIAS = _NoAliasDispatcher is not None
if not NOALIAS:
    warnings.warn(
        f"astsmc_gym: compiling the kernels with plain numba.njit, without the vector speed-up: {FALLBACK_REASON}",
        RuntimeWarning,
        stacklevel=2,
    )


def njit_noalias(*, cache: bool = True, **options: Any) -> Callable[[Callable[..., Any]], Any]:
    """Like ``numba.njit(cache=cache, nogil=True, error_model="numpy", **options)``, with
    every array argument marked non-overlapping (see the module's docstring).

    ``error_model="numpy"``: a division by zero gives inf or NaN as IEEE says instead of
    raising, which leaves the loop without early exits (LLVM vectorises only such loops).
    """
    opts = {"nogil": True, "error_model": "numpy", **options}

    def wrap(func: Callable[..., Any]) -> Any:
        if not NOALIAS:
            return numba.njit(cache=cache, **opts)(func)
        assert _NoAliasDispatcher is not None
        disp = _NoAliasDispatcher(py_func=func, locals={}, targetoptions={"nopython": True, **opts})
        if cache:
            disp.enable_caching()
        return disp

    return wrap
