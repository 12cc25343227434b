"""The studies behind the shipped tuned rows, as commands: ``python -m astsmc_eval.tune_shipped``.

Each tuned row of the leaderboard (``pid-tuned``, ``dob-tuned``, ``astsmc-tuned``) has one
set of gains per test suite, tuned on that suite's validation twin alone (a practitioner tunes
for the deployment at hand), and one set tuned on the four twins at once (for the paper's
suites, which have no twin, and any other suite). Every study has the same budget: 64 trials
(``--trials 64 --seed 0``), 100 episodes per suite, the default objective and TV(u) margin,
two trials at once in batches of 2 (``--schedule batch``: the schedule they ran under, the
default then; ``astsmc-tune``'s default is now ``window``, which gives other trials). This
module is the one list of those commands:

* ``python -m astsmc_eval.tune_shipped --dry-run`` prints them;
* ``python -m astsmc_eval.tune_shipped --table [--docs docs/tuning.md]`` prints the Markdown
  table of the shipped gains files, read from the files themselves (and puts it in the page);
* ``python -m astsmc_eval.tune_shipped [--rows dob-tuned ...] [--address ADDRESS]`` runs them
  one after another (each on Ray, two trials at once), writing ``runs/tune/ROW[-SUITE]/`` and
  the shipped ``baselines/tuned/ROW[-SUITE].json`` with its ``.trials.csv``.

A test checks that every shipped gains file's ``command`` is the one listed here.
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import sys
from pathlib import Path

from astsmc_eval.cli import Parser
from astsmc_eval.cli import run as cli_run
from astsmc_gym.suites import VALIDATION_TWINS

__all__ = ["ROWS", "SCHEDULE", "TRIALS", "commands", "main"]

#: each shipped tuned row and the astsmc-tune METHOD that tunes it
ROWS = {"pid-tuned": "pid-bandwidth", "dob-tuned": "dob", "astsmc-tuned": "astsmc"}
TRIALS = 64  #: every study's trials (the equal budget)
SCHEDULE = "batch"  #: every study's --schedule (the one they ran under)
TABLE_START, TABLE_END = "<!-- tuned:start -->", "<!-- tuned:end -->"  #: the table's markers in docs/tuning.md
GAINS_DIR = Path("baselines/tuned")  #: where the shipped gains files live, from the repository's root
#: the keys of a gains file the table shows (astsmc-tune writes them)
_RECORD = ("suites", "rms_deg", "tv_u", "objective_value", "feasible_trials", "trials", "cpu_time_s", "wall_time_s")


def commands(rows: list[str] | None = None) -> list[tuple[str, list[str]]]:
    """``(gains file stem, astsmc-tune argv)`` of every shipped study of ``rows`` (default all)."""
    out = []
    for row in rows or list(ROWS):
        targets = [(row, None)] + [(f"{row}-{test}", twin.stem) for test, twin in VALIDATION_TWINS.items()]
        for stem, twin in targets:
            argv = [ROWS[row], "--trials", str(TRIALS), "--seed", "0", "--schedule", SCHEDULE]
            argv += ["--suites", twin] if twin else []
            argv += ["--out", f"runs/tune/{stem}", "--write-gains", str(GAINS_DIR / f"{stem}.json"), "--no-progress"]
            out.append((stem, argv))
    return out


def _fmt(v: object) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")" if isinstance(v, list) else f"{v:.4g}"  # type: ignore[union-attr]


def table(rows: list[str] | None = None) -> str:
    """The Markdown table of the shipped gains files of ``rows`` (default all)."""
    from astsmc_baselines.tuned_gains import GAINS, read_gains

    lines = [
        "| gains file | tuned on | tuned gains | objective (RMS / ASTSMC's) | validation RMS [deg] / TV(u) [V/s] "
        "| feasible trials | trial CPU time [s] | wall time [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for stem, _ in commands(rows):
        path = GAINS_DIR / f"{stem}.json"
        d = read_gains(path)
        missing = [k for k in _RECORD if k not in d]
        if missing:
            raise ValueError(f"gains file {str(path)!r}: missing {missing} (not written by this astsmc-tune)")
        gains = ", ".join(f"{g} {_fmt(d[g])}" for g in GAINS[d["method"]])
        on = "the four twins" if len(d["suites"]) > 1 else d["suites"][0]
        val = ", ".join(
            f"{s.removesuffix('-validation')} {d['rms_deg'][s]:.4g} / {d['tv_u'][s]:.3g}" for s in d["suites"]
        )
        lines.append(
            f"| `{stem}.json` | {on} | {gains} | {d['objective_value']:.4g} | {val} | "
            f"{d['feasible_trials']} of {d['trials']} | {d['cpu_time_s']:.0f} | {d['wall_time_s']:.0f} |"
        )
    return "\n".join(lines)


def _main(args: argparse.Namespace) -> int:
    from astsmc_eval import tune

    todo = commands(args.rows)
    if args.table:
        text = table(args.rows)
        if args.docs:
            from astsmc_eval.io import replace_block

            replace_block(args.docs, TABLE_START, TABLE_END, f"{TABLE_START}\n{text}\n{TABLE_END}")
        print(text)
        return 0
    if args.dry_run:
        for _, argv in todo:
            print(shlex.join(["astsmc-tune", *argv]))
        return 0
    if not GAINS_DIR.is_dir():
        raise ValueError(f"run from the repository's root: {str(GAINS_DIR)!r} is not a folder here")
    for stem, argv in todo:
        if args.address:
            argv = [*argv, "--address", args.address]
        print(f"== {stem}: {shlex.join(['astsmc-tune', *argv])}", flush=True)
        status = tune.main(argv)
        if status != 0:
            return status
        shutil.copyfile(f"runs/tune/{stem}/trials.csv", GAINS_DIR / f"{stem}.trials.csv")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Command line; returns the exit status."""
    p = Parser(prog="python -m astsmc_eval.tune_shipped", description=__doc__.splitlines()[0])
    p.add_argument("--rows", nargs="+", choices=list(ROWS), help=f"which rows (default all: {list(ROWS)})")
    p.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    p.add_argument("--table", action="store_true", help="print the Markdown table of the shipped gains files")
    p.add_argument("--docs", metavar="FILE", help="with --table: also put it in FILE, between its tuned markers")
    p.add_argument("--address", help="a running Ray cluster (default: Ray on this machine)")
    return cli_run("tune_shipped", p, _main, argv)


if __name__ == "__main__":
    sys.exit(main())
