"""``astsmc-analysis TOOL ...``: the analysis tools under one command.

Each tool is a module of :mod:`astsmc_eval.analysis` with its own ``--help``, and keeps the
contract of :mod:`astsmc_eval.cli` (exit status 0, or 2 with one line for bad input).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

from astsmc_eval.cli import fail

__all__ = ["TOOLS", "main"]

#: tool name -> (module, one-line summary)
TOOLS = {
    "paired": (
        "astsmc_eval.analysis.paired",
        "paired differences of policies on the same episodes, with 95 % intervals",
    ),
    "error-profile": (
        "astsmc_eval.analysis.error_profile",
        "where the mean-square error comes from, by time since a step",
    ),
    "reward-terms": (
        "astsmc_eval.analysis.reward_terms",
        "each term of a residual agent's reward, per decision, on a suite",
    ),
    "gain-scales": (
        "astsmc_eval.analysis.gain_scales",
        "Table 1's ASTSMC with fixed factors on its gains (a gain schedule's rival)",
    ),
    "reference-shaping": (
        "astsmc_eval.analysis.reference_shaping",
        "Table 1's ASTSMC behind a reference prefilter (a reference shaper's rival)",
    ),
    "residual-probe": ("astsmc_eval.analysis.residual_probe", "hand-written residuals on ASTSMC (bang-off, oracle)"),
    "training-figures": (
        "astsmc_eval.analysis.training_figures",
        "learning curve and tracking figure of a training run",
    ),
}


def usage() -> str:
    """The list of tools."""
    lines = [
        "usage: astsmc-analysis TOOL [ARGS ...]   (astsmc-analysis TOOL --help for a tool's arguments)",
        "",
        "tools:",
    ]
    lines += [f"  {name:<18} {summary}" for name, (_, summary) in TOOLS.items()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the tool named by the first argument; returns its exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:  # the list of tools on stdout, the error as one line on stderr
        print(usage())
        return fail("astsmc-analysis", f"expected a tool, one of {list(TOOLS)}")
    if args[0] in ("-h", "--help"):
        print(usage())
        return 0
    name, rest = args[0], args[1:]
    if name not in TOOLS:
        return fail("astsmc-analysis", f"unknown tool {name!r}; expected one of {list(TOOLS)}")
    return int(importlib.import_module(TOOLS[name][0]).main(rest))


if __name__ == "__main__":
    raise SystemExit(main())
