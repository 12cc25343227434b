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

If numba's internals this relies on are missing (a future numba), :func:`njit_noalias` falls
back to ``numba.njit``: the same results, without the vector speed-up; :data:`NOALIAS` says
which one is in use.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba

__all__ = ["NOALIAS", "njit_noalias"]

try:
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

    NOALIAS = True
except (ImportError, AttributeError):  # pragma: no cover - depends on numba's internals
    NOALIAS = False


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
        disp = _NoAliasDispatcher(py_func=func, locals={}, targetoptions={"nopython": True, **opts})
        if cache:
            disp.enable_caching()
        return disp

    return wrap
