"""The one contract every command of the project keeps.

``main(argv)`` returns an int and never lets an input error escape as a traceback:

* 0 on success;
* 2 for bad input (an unknown option or value, a missing, corrupt or unreadable file, an
  invalid config): one line on stderr, ``PROG: error: WHAT``, naming the bad value and what
  was expected;
* 130 when interrupted (Ctrl-C), with one line saying so.

``--help`` prints the usage and returns 0. A command is written as a function of its parsed
arguments and wrapped by :func:`run`; :class:`Parser` is argparse with the one-line error.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

__all__ = ["EXIT_INPUT", "EXIT_INTERRUPTED", "Parser", "bounded_float", "bounded_int", "fail", "positive_int", "run"]

EXIT_INPUT = 2  #: bad input
EXIT_INTERRUPTED = 130  #: Ctrl-C, as a shell reports SIGINT


def fail(prog: str, message: str) -> int:
    """Print ``PROG: error: MESSAGE`` as one line on stderr; returns :data:`EXIT_INPUT`."""
    one_line = " ".join(str(message).split())
    print(f"{prog}: error: {one_line}", file=sys.stderr)
    return EXIT_INPUT


def positive_int(text: str) -> int:
    """An argparse ``type``: a positive integer (a count of episodes, trials, ...)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def bounded_int(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer from ``lo`` to ``hi`` (a count of threads, jobs, ...
    that must stay within what the machine can start).
    """
    expected = f"a positive number (an integer up to {hi})" if lo == 1 else f"an integer from {lo} to {hi}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    parse.__name__ = f"int_from_{lo}_to_{hi}"
    return parse


def bounded_float(lo: float, hi: float = math.inf) -> Callable[[str], float]:
    """An argparse ``type``: a finite number from ``lo`` to ``hi`` (``hi`` infinite: at least
    ``lo``), in the unit the flag names.
    """
    expected = f"a finite number >= {lo:g}" if math.isinf(hi) else f"a number from {lo:g} to {hi:g}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and lo <= value <= hi):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    parse.__name__ = f"number_from_{lo:g}_to_{hi:g}"
    return parse


class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line (``PROG: error: ...
    (see --help)``) and exit with status 2.
    """

    def error(self, message: str) -> NoReturn:
        """Report a usage error in one line and exit with status 2."""
        fail(self.prog, f"{message} (see --help)")
        raise SystemExit(EXIT_INPUT)


def run(
    prog: str,
    parser: argparse.ArgumentParser,
    body: Callable[[argparse.Namespace], int | None],
    argv: Sequence[str] | None,
) -> int:
    """Parse ``argv`` with ``parser`` and run ``body`` under the contract (module docstring).

    ``ValueError`` and ``OSError`` raised by ``body`` are input errors (the package raises
    ``ValueError`` with a one-line message for every bad value or file it meets; an
    ``OSError`` is a file the system refused). Anything else is a bug and keeps its traceback.
    """
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except SystemExit as e:  # --help (0) or a usage error (2, already reported)
        return int(e.code or 0) if not isinstance(e.code, str) else EXIT_INPUT
    try:
        status = body(args)
    except ValueError as e:
        return fail(prog, str(e))
    except OSError as e:
        where = f" {e.filename!r}" if getattr(e, "filename", None) else ""
        return fail(prog, f"{e.strerror or e}{where}")
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0 if status is None else int(status)
