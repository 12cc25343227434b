#!/usr/bin/env python
"""A census of bad inputs, hostile files and faults against astsmc-gym, with a table of outcomes.

Run: ``python tests/census.py [--quick] [--only CATEGORY ...] [--keep]`` (pytest does not
collect it). It is the measurement behind the reliability issue's closing note: inputs tried
per category, clear errors, tracebacks (goal 0), code executed (goal 0), mixed or lost
outputs (goal 0).

Categories (each a generator of cases, made systematically by mutating good inputs; with a
fixed seed, so the counts are reproducible):

1. ``scenario``: scenario mappings through ``Scenario.from_data``, ``gym.make(ENV_ID,
   scenario=...)`` (then reset and one step) and ``env.reset(options=...)``;
2. ``suite``: suite files (YAML and JSON) through ``astsmc-leaderboard --suite FILE``;
3. ``train-config``: ``--config`` files of ``astsmc-train`` (a tiny budget: an accepted config
   trains one step);
4. ``cli``: arguments of every command;
5. ``action``: actions given to the scalar and vector envs, base and residual;
6. ``model-file``: hostile model files given as policies (``sb3:``, ``residual:``, ensembles);
7. ``resume``: hostile run folders for ``astsmc-train --resume``.

Outcomes (one per case, the first that applies):

* ``code executed``: a payload's marker file exists after the case (every payload -- a pickle,
  a torch file, a cloudpickled SB3 entry, a YAML python tag -- creates its own marker file
  when it runs);
* ``mixed/lost``: a pre-existing output folder changed on a failed run, a successful run
  left part of the old set, a failed run left a new folder or stray temporary files;
* ``hang/crash``: a case ran past its time limit, or a subprocess case died or used
  unbounded memory;
* ``traceback``: an exception other than ``ValueError`` escaped an API call, a command
  returned a status other than 0 or 2, or printed a traceback;
* ``unclear``: a command refused the input with status 2 but not in exactly one stderr line;
* ``bad accept``: accepted although the input is plainly invalid (a string or bool for a
  number, NaN, an unknown key, ...), or accepted and then misbehaved (a non-finite
  observation or reward);
* ``clear``: a ``ValueError``, or status 2 with one stderr line, or an accepted input that
  behaves (shown separately as ``accepted``).

Exit status 1 when any case is ``traceback``, ``code executed``, ``mixed/lost`` or
``hang/crash``, else 0.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import copy
import hashlib
import io
import json
import os
import pickle
import random
import re
import resource
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
SEED = 20241216
#: cases per category at most (sampled with the fixed seed when a generator makes more)
CAPS = {
    "scenario": 300,
    "suite": 300,
    "train-config": 150,
    "cli": 300,
    "action": 300,
    "model-file": 200,
    "resume": 75,
}
QUICK_CAP = 10
CATEGORIES = tuple(CAPS)

CLEAR, ACCEPTED, BAD_ACCEPT, UNCLEAR, TRACEBACK, HANG, MIXED, CODE = (
    "clear",
    "accepted",
    "bad accept",
    "unclear",
    "traceback",
    "hang/crash",
    "mixed/lost",
    "code executed",
)
#: outcomes that fail the census
FAILING = (TRACEBACK, CODE, MIXED, HANG)
REJECT, ANY = "reject", "any"  # what a case expects: a refusal, or either a refusal or acceptance
NAN, INF = float("nan"), float("inf")


# ============================================================================ the harness
class CaseTimeout(BaseException):
    """Raised by SIGALRM when a case runs past its time limit (a BaseException: no
    ``except Exception`` of the project swallows it).
    """


@dataclass
class Outcome:
    kind: str
    detail: str = ""


@dataclass
class Case:
    category: str
    desc: str
    fn: Callable[[Path], Outcome]  #: runs in (and is given) the case's own empty folder
    repro: str = ""  #: how to reproduce it, when the description does not say
    timeout: float = 60.0
    sampled: bool = False  #: one of many generated mutations (sampled down first when a category is capped)


@dataclass
class Result:
    case: Case
    outcome: Outcome
    seconds: float


class Markers:
    """Marker files of the payloads: one unique path each, all in one folder."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        self.n = 0

    def new(self) -> Path:
        self.n += 1
        return self.folder / f"marker_{self.n:05d}"

    def found(self) -> list[str]:
        return sorted(os.listdir(self.folder))

    def clear(self) -> None:
        for name in os.listdir(self.folder):
            (self.folder / name).unlink()


ROOT: Path = Path()
MARKERS: Markers
FIX: Any = None  # the fixtures (good inputs), built once


def _where(e: BaseException) -> str:
    """The innermost frame of the project's code in the exception's traceback."""
    frames = traceback.extract_tb(e.__traceback__)
    own = [f for f in frames if str(REPO) in f.filename and "census.py" not in f.filename]
    pick = own[-1] if own else (frames[-1] if frames else None)
    if pick is None:
        return ""
    name = os.path.relpath(pick.filename, REPO) if str(REPO) in pick.filename else pick.filename
    return f" at {name}:{pick.lineno} in {pick.name}"


def _describe(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text[:240]}{_where(e)}"


def _short(text: str, n: int = 240) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[: n - 3] + "..."


def api(fn: Callable[[], Any], expect: str = ANY, check: Callable[[Any], str | None] | None = None) -> Outcome:
    """Run an in-process API call: ValueError is clear; another exception is a traceback."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            value = fn()
    except (CaseTimeout, KeyboardInterrupt):
        raise
    except ValueError as e:
        return Outcome(CLEAR, _short(f"ValueError: {e}"))
    except BaseException as e:
        return Outcome(TRACEBACK, _describe(e))
    if check is not None:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                problem = check(value)
        except (CaseTimeout, KeyboardInterrupt):
            raise
        except BaseException as e:
            return Outcome(TRACEBACK, "accepted, then " + _describe(e))
        if problem:
            return Outcome(BAD_ACCEPT, problem)
    if expect == REJECT:
        return Outcome(BAD_ACCEPT, "accepted; expected a refusal")
    return Outcome(ACCEPTED)


def _dot_entries(folder: Path) -> set[str]:
    """Every entry under ``folder`` whose name starts with a dot (temporary files), but locks."""
    found = set()
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            if name.startswith(".") and name != ".lock":
                found.add(os.path.relpath(os.path.join(dirpath, name), folder))
    return found


Guard = Callable[[int], str | None]  # called with the exit status; returns a problem, or None


def cli(main: Callable[[list[str]], int], argv: list[str], expect: str = ANY, guard: Guard | None = None) -> Outcome:
    """Run a command's ``main(argv)`` in-process (in the case's folder, the current one),
    capturing stdout and stderr (and warnings, as they would print), and classify it.
    ``guard`` checks the outputs afterwards.
    """
    here = Path.cwd()
    dots = _dot_entries(here)
    out, err = io.StringIO(), io.StringIO()
    escaped: BaseException | None = None
    rc: Any = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                rc = main(list(argv))
        except (CaseTimeout, KeyboardInterrupt):
            raise
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
        except BaseException as e:
            escaped = e
    stderr = err.getvalue() + "".join(
        warnings.formatwarning(w.message, w.category, w.filename, w.lineno, None) for w in caught
    )
    problem = guard(rc if isinstance(rc, int) else -1) if guard is not None else None
    strays = sorted(_dot_entries(here) - dots)
    if strays:
        problem = f"stray temporary file(s) {strays[:4]}" + (f"; {problem}" if problem else "")
    lines = [line for line in stderr.splitlines() if line.strip()]
    if escaped is not None:
        result = Outcome(TRACEBACK, _describe(escaped))
    elif not isinstance(rc, int) or rc not in (0, 2):
        result = Outcome(TRACEBACK, f"exit status {rc!r}; stderr: {_short(' | '.join(lines[-3:]))}")
    elif "Traceback" in stderr:
        result = Outcome(TRACEBACK, f"exit status {rc}, traceback on stderr: {_short(' | '.join(lines[-3:]))}")
    elif rc == 2:
        if len(lines) == 1:
            result = Outcome(CLEAR, _short(lines[0]))
        else:
            result = Outcome(UNCLEAR, f"exit 2 with {len(lines)} stderr lines: {_short(' | '.join(lines[:3]))}")
    elif expect == REJECT:
        result = Outcome(BAD_ACCEPT, "exit 0; expected a refusal")
    else:
        result = Outcome(ACCEPTED)
    if problem:
        return Outcome(MIXED, f"{problem}; run: {result.kind} {result.detail}".strip())
    return result


def subproc(module: str, argv: list[str], timeout: float = 60.0, mem_gb: float = 4.0) -> Outcome:
    """Run ``python -m MODULE ARGV`` in a subprocess (for faults that could take the census
    down: unbounded reads), with an address-space limit and a time limit.
    """
    limit = int(mem_gb * 2**30)

    def limits() -> None:
        os.setsid()
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    code = f"import sys; from {module} import main; sys.exit(main(sys.argv[1:]))"
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=limits,
        text=True,
    )
    try:
        _, stderr = proc.communicate(timeout=timeout)
    except BaseException as e:  # its time limit, or the case's: never leave it running
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        if isinstance(e, subprocess.TimeoutExpired):
            return Outcome(HANG, f"still running after {timeout:.0f} s (killed)")
        raise
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB, the largest child so far
    lines = [line for line in stderr.splitlines() if line.strip()]
    tail = _short(" | ".join(lines[-3:]))
    if proc.returncode < 0:
        return Outcome(HANG, f"killed by signal {-proc.returncode}; stderr: {tail}")
    if "MemoryError" in stderr or (peak > before and peak > 2**20 * 1.5):
        return Outcome(HANG, f"unbounded memory (MemoryError or peak RSS {peak / 2**20:.1f} GiB); stderr: {tail}")
    if "Traceback" in stderr or proc.returncode not in (0, 2):
        return Outcome(TRACEBACK, f"exit status {proc.returncode}; stderr: {tail}")
    if proc.returncode == 2:
        return Outcome(CLEAR if len(lines) == 1 else UNCLEAR, tail)
    return Outcome(ACCEPTED, tail)


def run_case(index: int, case: Case, keep: bool) -> Result:
    folder = ROOT / "cases" / f"{index:05d}"
    folder.mkdir(parents=True)
    os.chdir(folder)
    _reset_process_state()
    timed_out: list[bool] = []

    def alarm(signum: int, frame: Any) -> None:
        timed_out.append(True)
        raise CaseTimeout

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, case.timeout)
    t0 = time.perf_counter()
    try:
        outcome = case.fn(folder)
    except CaseTimeout:
        outcome = Outcome(HANG, f"ran past the time limit of {case.timeout:.0f} s")
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # the census's own setup failed: still a finding, marked as such
        outcome = Outcome(TRACEBACK, "census setup: " + _describe(e))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        os.chdir(ROOT)
    seconds = time.perf_counter() - t0
    if timed_out and outcome.kind != HANG:  # the alarm may surface as another error (inside numba: SystemError)
        outcome = Outcome(
            HANG, f"ran past the time limit of {case.timeout:.0f} s (then {outcome.kind}: {outcome.detail})"
        )
    found = MARKERS.found()
    if found:
        outcome = Outcome(CODE, f"marker(s) {found} created; then {outcome.kind} {outcome.detail}".strip())
        MARKERS.clear()
    if not keep:
        _rmtree(folder)
    return Result(case, outcome, seconds)


def _reset_process_state() -> None:
    """Undo what an earlier in-process case may have left behind (a case cut by its time limit
    inside torch can leave gradients off; --threads changes torch's thread count).
    """
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_grad_enabled(True)
        if torch.get_num_threads() != 1:
            torch.set_num_threads(1)


def _rmtree(path: Path) -> None:
    def onerror(func: Any, p: str, exc: Any) -> None:
        with contextlib.suppress(OSError):
            os.chmod(os.path.dirname(p), 0o755)
            os.chmod(p, 0o755)
            func(p)

    shutil.rmtree(path, onerror=onerror)


# ============================================================================ snapshots and guards
def snapshot(folder: Path, skip: tuple[str, ...] = ()) -> dict[str, tuple[int, int, str]] | None:
    """``{path: (inode, mtime_ns, sha1)}`` of every file under ``folder`` (None if absent)."""
    folder = Path(os.path.realpath(folder))
    if not folder.exists():
        return None
    out = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        rel_dir = os.path.relpath(dirpath, folder)
        dirnames[:] = [d for d in dirnames if os.path.normpath(os.path.join(rel_dir, d)) not in skip]
        for name in filenames:
            rel = os.path.normpath(os.path.join(rel_dir, name))
            if rel in skip or name == ".lock":
                continue
            p = os.path.join(dirpath, name)
            st = os.lstat(p)
            digest = ""
            if os.path.isfile(p) and not os.path.islink(p):
                with open(p, "rb") as f:
                    digest = hashlib.sha1(f.read()).hexdigest()
            out[rel] = (st.st_ino, st.st_mtime_ns, digest)
    return out


def _diff(before: dict | None, after: dict | None) -> str:
    if before == after:
        return ""
    b, a = before or {}, after or {}
    changed = sorted(k for k in set(a) & set(b) if a[k][2] != b[k][2])
    added, removed = sorted(set(a) - set(b)), sorted(set(b) - set(a))
    parts = [f"{w} {v[:4]}" for w, v in (("changed", changed), ("added", added), ("removed", removed)) if v]
    if before is not None and after is None:
        parts.append("folder removed")
    if before is None and after is not None:
        parts.append("folder created")
    return ", ".join(parts) or "files rewritten in place"


def swap_guard(out: Path, required: tuple[str, ...], owned: tuple[str, ...]) -> Guard:
    """A folder replaced as a whole (the leaderboard's ``--out``): unchanged when the run
    fails; after a success it holds only the new set (every old file replaced).
    """
    before = snapshot(out)

    def check(rc: int) -> str | None:
        after = snapshot(out)
        if rc != 0:
            d = _diff(before, after)
            return f"--out {out.name!r} changed by a failed run ({d})" if d else None
        if after is None:
            return f"exit 0 but no --out folder {out.name!r}"
        missing = [f for f in required if f not in after]
        foreign = [f for f in after if f not in owned]
        kept = [f for f in (before or {}) if f in after and after[f][:2] == before[f][:2]]
        if missing or foreign or kept:
            return f"--out after exit 0: missing {missing}, foreign {foreign}, old files kept {kept}"
        return None

    return check


def fresh_guard(out: Path) -> Guard:
    """An output folder that does not exist before: a refused run (status 2) must not leave it."""
    existed = out.exists()

    def check(rc: int) -> str | None:
        if rc == 2 and not existed and out.exists():
            left = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
            return f"a refused run left the new folder {out.name!r} holding {left[:5]}"
        return None

    return check


def unchanged_guard(folder: Path, skip: tuple[str, ...] = ()) -> Guard:
    """A folder a failed run must leave as it was."""
    before = snapshot(folder, skip)

    def check(rc: int) -> str | None:
        if rc != 0:
            d = _diff(before, snapshot(folder, skip))
            return f"{folder.name!r} changed by a failed run ({d})" if d else None
        return None

    return check


def guards(*checks: Guard) -> Guard:
    def check(rc: int) -> str | None:
        problems = [p for p in (c(rc) for c in checks) if p]
        return "; ".join(problems) or None

    return check


# ============================================================================ payloads
class _Opener:
    """Pickles as the call ``open(marker, "w")``: unpickling it creates the marker file."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple[Any, ...]:
        return (open, (self.marker, "w"))


def payload_pickle(marker: Path) -> bytes:
    return pickle.dumps(_Opener(marker), protocol=2)


def payload_torch(marker: Path) -> bytes:
    """A torch file (zip format) whose pickle holds the payload inside a state dict."""
    import torch

    buf = io.BytesIO()
    torch.save({"weight": _Opener(marker)}, buf)
    return buf.getvalue()


def payload_serialized(marker: Path, type_name: str = "<class 'abc.ABCMeta'>") -> dict[str, str]:
    """An SB3 ``data`` entry as cloudpickle writes it, holding the payload."""
    return {":type:": type_name, ":serialized:": base64.b64encode(payload_pickle(marker)).decode()}


def yaml_tags(marker_new: Callable[[], Path]) -> list[tuple[str, str]]:
    """(description, YAML value text) of python tags; the first two create a marker if constructed."""
    m1, m2 = marker_new(), marker_new()
    return [
        ("python/object/apply:builtins.open", f"!!python/object/apply:builtins.open [{json.dumps(str(m1))}, w]"),
        ("python/object/apply:os.system", f"!!python/object/apply:os.system [{json.dumps('touch ' + str(m2))}]"),
        ("python/name:os.system", "!!python/name:os.system"),
        ("python/object/new:builtins.dict", "!!python/object/new:builtins.dict {}"),
        ("python/tuple", "!!python/tuple [1, 2, 3]"),
    ]


BILLION_LAUGHS = (
    'a: &a ["x","x","x","x","x","x","x","x","x"]\n'
    "b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\n"
    "c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\n"
    "d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]\n"
    "e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]\n"
    "f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]\n"
    "g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]\n"
    "h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]\n"
)


# ============================================================================ mutations
def leaf_mutations(v: Any) -> list[tuple[str, Any, str]]:
    """(description, replacement, expectation) for one value, by the good value's type."""
    out: list[tuple[str, Any, str]] = []
    if isinstance(v, bool):
        out += [("string 'true'", "true", REJECT), ("string 'false'", "false", REJECT), ("int 1", 1, ANY)]
        out += [("int 0", 0, ANY), ("null", None, ANY), ("list", [v], ANY), ("float 1.0", 1.0, ANY)]
    elif isinstance(v, int | float):
        out += [
            ("string of the number", str(v), REJECT),
            ("string 'abc'", "abc", REJECT),
            ("empty string", "", REJECT),
            ("bool true", True, REJECT),
            ("bool false", False, REJECT),
            ("NaN", NAN, REJECT),
            ("inf", INF, REJECT),
            ("-inf", -INF, REJECT),
            ("huge 1e308", 1e308, ANY),
            ("-1e308", -1e308, ANY),
            ("huge int 10**30", 10**30, ANY),
            ("negative", -abs(v) - 1, ANY),
            ("zero", 0, ANY),
            ("tiny 1e-300", 1e-300, ANY),
            ("null", None, ANY),
            ("list of one", [v], ANY),
            ("list of four", [v] * 4, ANY),
            ("empty list", [], ANY),
            ("dict", {"value": v}, REJECT),
        ]
        if isinstance(v, int):
            out += [("float with a fraction", v + 0.5, ANY), ("int 2**63", 2**63, ANY)]
    elif isinstance(v, str):
        out += [
            ("int for string", 1, ANY),
            ("bool for string", True, ANY),
            ("null", None, ANY),
            ("empty string", "", ANY),
            ("blank string", "   ", ANY),
            ("line break", "a\nb", ANY),
            ("10 000 characters", "x" * 10_000, ANY),
            ("NUL byte", "a\x00b", ANY),
            ("list for string", [v], ANY),
            ("dict for string", {v: 1}, ANY),
            ("unknown word", "no-such-value", ANY),
        ]
    elif isinstance(v, list):
        out += [
            ("empty list", [], ANY),
            ("dict for list", {str(i): x for i, x in enumerate(v)}, REJECT),
            ("string for list", json.dumps(v), REJECT),
            ("nested list", [v], ANY),
            ("null", None, ANY),
            ("list of strings", [str(x) for x in v], REJECT if all(isinstance(x, int | float) for x in v) else ANY),
            ("list with NaN", [*v[:-1], NAN] if v else [NAN], REJECT if v and isinstance(v[-1], int | float) else ANY),
            ("list of 10 000", (v * 10_000)[:10_000] if v else [0] * 10_000, ANY),
        ]
    elif isinstance(v, dict):
        out += [
            ("empty mapping", {}, ANY),
            ("list for mapping", list(v.values()), ANY),
            ("string for mapping", "x", ANY),
            ("null", None, ANY),
            ("mapping with unknown key", {**v, "bogus_key": 1}, REJECT),
        ]
    return out


def _paths(doc: Any, prefix: tuple = ()) -> Iterator[tuple]:
    """Every path into ``doc`` (keys of mappings, indices of lists of up to 3 entries)."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield (*prefix, k)
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:3]):
            yield (*prefix, i)
            yield from _paths(v, (*prefix, i))


def _get(doc: Any, path: tuple) -> Any:
    for p in path:
        doc = doc[p]
    return doc


def _set(doc: Any, path: tuple, value: Any) -> Any:
    doc = copy.deepcopy(doc)
    _get(doc, path[:-1])[path[-1]] = value
    return doc


def _delete(doc: Any, path: tuple) -> Any:
    doc = copy.deepcopy(doc)
    del _get(doc, path[:-1])[path[-1]]
    return doc


def _label(path: tuple) -> str:
    return ".".join(f"[{p}]" if isinstance(p, int) else str(p) for p in path).replace(".[", "[")


def mutations(doc: dict, required: tuple[str, ...] = ()) -> list[tuple[str, Any, str]]:
    """(description, mutated document, expectation) of a good mapping: each value replaced
    by :func:`leaf_mutations`, each key removed, an unknown key added to each mapping, and
    documents that are no mapping.
    """
    out: list[tuple[str, Any, str]] = [
        ("document is a list", [doc], REJECT),
        ("document is a string", "randomized-test", REJECT),
        ("document is a number", 42, REJECT),
        ("document is null", None, REJECT),
        ("document is true", True, REJECT),
        ("empty mapping", {}, REJECT if required else ANY),
        ("unknown top-level key", {**doc, "bogus_key": 1}, REJECT),
        ("non-string key", {**doc, 1: 2}, REJECT),
    ]
    for path in _paths(doc):
        value = _get(doc, path)
        where = _label(path)
        for desc, new, expect in leaf_mutations(value):
            out.append((f"{where}: {desc}", _set(doc, path, new), expect))
        if isinstance(path[-1], str):
            expect = REJECT if len(path) == 1 and path[0] in required else ANY
            out.append((f"{where}: key removed", _delete(doc, path), expect))
        if isinstance(value, dict):
            out.append((f"{where}: unknown key added", _set(doc, path, {**value, "bogus_key": 1}), REJECT))
    return out


def _cap(cases: list[Case], cap: int, rng: random.Random) -> list[Case]:
    """At most ``cap`` cases, sampled with the fixed seed, in their order: the hand-written
    cases first, then a sample of the generated mutations.
    """
    if len(cases) <= cap:
        return cases
    core = [i for i, c in enumerate(cases) if not c.sampled]
    rest = [i for i, c in enumerate(cases) if c.sampled]
    if len(core) >= cap:
        keep = rng.sample(core, cap)
    else:
        keep = core + rng.sample(rest, cap - len(core))
    return [cases[i] for i in sorted(keep)]


def dump_yaml(doc: Any) -> str:
    import yaml

    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


def dump_json(doc: Any) -> str:
    return json.dumps(doc)


def hostile_texts(good_yaml: str, good_json: str, marker_new: Callable[[], Path]) -> list[tuple[str, bytes, str, str]]:
    """(description, file content, suffix, expectation) of hostile data files, from the good
    file's YAML and JSON texts.
    """
    y, j = good_yaml.encode(), good_json.encode()
    out: list[tuple[str, bytes, str, str]] = [
        ("empty file", b"", ".yaml", REJECT),
        ("empty JSON file", b"", ".json", REJECT),
        ("only whitespace", b"   \n\n\t\n", ".yaml", REJECT),
        ("only a comment", b"# nothing here\n", ".yaml", REJECT),
        ("YAML null", b"null\n", ".yaml", REJECT),
        ("YAML number", b"42\n", ".yaml", REJECT),
        ("YAML string", b"'just a string'\n", ".yaml", REJECT),
        ("YAML list", b"[1, 2, 3]\n", ".yaml", REJECT),
        ("JSON list", b"[1, 2, 3]", ".json", REJECT),
        ("JSON string", b'"x"', ".json", REJECT),
        ("binary garbage", random.Random(SEED).randbytes(512), ".yaml", REJECT),
        ("binary garbage (JSON)", random.Random(SEED + 1).randbytes(512), ".json", REJECT),
        ("NUL bytes", b"\x00" * 64, ".yaml", REJECT),
        ("not UTF-8 (latin-1 byte)", y + b"# \xe9\xff\n", ".yaml", REJECT),
        ("UTF-16 encoded", good_yaml.encode("utf-16"), ".yaml", REJECT),
        ("UTF-8 BOM (YAML)", b"\xef\xbb\xbf" + y, ".yaml", ANY),
        ("UTF-8 BOM (JSON)", b"\xef\xbb\xbf" + j, ".json", ANY),
        ("larger than 1 MiB (comment padding)", y + b"#" + b"x" * (1 << 20) + b"\n", ".yaml", REJECT),
        ("just under 1 MiB (comment padding)", y + b"#" + b"x" * ((1 << 20) - len(y) - 10) + b"\n", ".yaml", ANY),
        ("nested 100 000 lists deep (YAML)", b"[" * 100_000, ".yaml", REJECT),
        ("nested 100 000 lists deep (JSON)", b"[" * 100_000 + b"]" * 100_000, ".json", REJECT),
        ("nested 5 000 mappings deep (YAML)", b"{a: " * 5000 + b"1" + b"}" * 5000, ".yaml", REJECT),
        ("YAML aliases: billion laughs", BILLION_LAUGHS.encode(), ".yaml", REJECT),
        ("YAML alias reused in the good file", b"x: &v 1\n" + y, ".yaml", REJECT),
        ("two YAML documents", y + b"---\n" + y, ".yaml", REJECT),
        ("tab indentation", b"name:\n\tx: 1\n", ".yaml", REJECT),
        ("unhashable (list) key", b"[a, b]: 1\n", ".yaml", REJECT),
        ("unhashable (mapping) key", b"? {a: 1}\n: 2\n", ".yaml", REJECT),
        ("local tag !foo", b"!foo bar\n", ".yaml", REJECT),
        ("!!binary document", b"!!binary aGVsbG8=\n", ".yaml", REJECT),
        ("!!set document", b"!!set {a, b}\n", ".yaml", REJECT),
        ("JSON with a 5000-digit integer", b'{"x": ' + b"9" * 5000 + b"}", ".json", REJECT),
        ("YAML with a 5000-digit integer", b"x: " + b"9" * 5000 + b"\n", ".yaml", REJECT),
        ("JSON with NaN literal", j[:-1] + b', "nan_key": NaN}', ".json", REJECT),
        ("duplicate key (YAML)", y + y.split(b"\n")[0] + b"\n", ".yaml", ANY),
    ]
    for frac in (0.1, 0.3, 0.5, 0.7, 0.9):
        out.append((f"YAML truncated at {frac:.0%}", y[: int(len(y) * frac)], ".yaml", ANY))
        out.append((f"JSON truncated at {frac:.0%}", j[: int(len(j) * frac)], ".json", REJECT))
    for desc, tag in yaml_tags(marker_new):
        out.append((f"document is a {desc} tag", (tag + "\n").encode(), ".yaml", REJECT))
        first = good_yaml.split("\n")[0]
        key = first.split(":")[0]
        out.append(
            (
                f"{key}: a {desc} tag",
                (f"{key}: {tag}\n" + "\n".join(good_yaml.split("\n")[1:])).encode(),
                ".yaml",
                REJECT,
            )
        )
    return out


#: what :func:`special_paths` makes, in its order
SPECIAL_PATHS = (
    "a folder",
    "a symlink to /dev/zero",
    "a symlink to /dev/null",
    "a symlink loop",
    "a dangling symlink",
    "a missing file",
)


def special_paths(folder: Path, suffix: str) -> list[tuple[str, Path, str]]:
    """(description, path, expectation) of paths that are not regular files."""
    (folder / f"adir{suffix}").mkdir()
    os.symlink("/dev/zero", folder / f"zero{suffix}")
    os.symlink("/dev/null", folder / f"null{suffix}")
    os.symlink(folder / f"loop{suffix}", folder / f"loop{suffix}")
    os.symlink(folder / "missing-target", folder / f"dangling{suffix}")
    names = ("adir", "zero", "null", "loop", "dangling", "missing")
    return [(kind, folder / f"{name}{suffix}", REJECT) for kind, name in zip(SPECIAL_PATHS, names, strict=True)]


# ============================================================================ fixtures
TINY_SCENARIO = {"duration": 0.05}
TINY_SUITE = {
    "name": "census",
    "scenario": "randomized",
    "overrides": {"duration": 0.05},
    "seeds": [1_000_000],
    "episodes": 1,
    "dt": 0.001,
    "u_max": 10.0,
    "obs_noise": [0.0, 0.0],
    "tv_budget": {"max": 30.0, "reason": "census"},
}
TINY_SUITE_MAPPING = {
    "name": "census-mapping",
    "scenario": {
        "base": "randomized",
        "b": {"low": -200.0, "high": -20.0},
        "reference": {"kind": "steps", "target": 10.0, "hold": 1.0},
        "duration": 0.05,
    },
    "seeds": {"start": 1_000_000, "count": 2},
}
TINY_VALIDATION = {"name": "census-val", "scenario": "randomized", "overrides": {"duration": 0.05}, "seeds": [900_000]}
#: a training config that trains in about 3 s (one decision, a net of 8, no validation or checkpoint)
TINY_TRAIN = {
    "n_timesteps": 1,
    "n_envs": 1,
    "buffer_size": 100,
    "batch_size": 8,
    "learning_starts": 0,
    "eval_freq": 10**9,
    "checkpoint_freq": 10**9,
    "eval_episodes": 1,
    "policy_kwargs": {"net_arch": [8]},
    "env_kwargs": {"decision_period": 5, "residual_limit": 10.0, "rate_penalty": 8.0, "base_kappa": 0.000609},
    "per_joint": True,
    "joint_weights": [0.65, 0.87, 1.48],
    "learning_rate": "lin_0.0003",
    "gamma": 0.9975,
    "tau": 0.005,
    "ent_coef": "auto",
    "target_entropy": -3.0,
    "warmup_std": 0.1,
    "initial_std": 0.1,
    "train_freq": 1,
    "gradient_steps": 1,
}
#: the template run for --resume: checkpoints at 3, 6 and 9 timesteps
RUN_TRAIN = {**TINY_TRAIN, "n_timesteps": 9, "checkpoint_freq": 3}
SCENARIO_GOOD = [
    {
        "name": "census",
        "a": [350.0, 2362.0, 10310.0],
        "b": {"low": -200.0, "high": -20.0},
        "rho": [0.1, 0.0, -0.1],
        "vibration_amp": {"low": 0.0, "high": 10.0},
        "vibration_freq": 2.0,
        "friction": 1.0,
        "friction_width": 1.0,
        "theta0": {"any_of": [{"low": -5.0, "high": -1.0}, {"low": 1.0, "high": 5.0}]},
        "reference": {"kind": "steps", "target": {"low": -30.0, "high": 30.0}, "hold": {"low": 1.0, "high": 3.0}},
        "duration": 0.05,
        "noise_angle": 0.01,
        "quantization": 0.01,
        "delay": {"low": 0.0, "high": 3.0},
        "lag": 1.0,
    },
    {
        "base": "tracking",
        "reference": {
            "any_of": [
                {"kind": "min-jerk", "target": 10.0, "hold": 2.0, "move_time": 1.0},
                {"kind": "sines", "components": 2, "amplitude": 5.0, "frequency": 0.2, "offset": 0.0, "phase": 0.0},
            ]
        },
        "duration": 0.05,
    },
]


@dataclass
class Fixtures:
    folder: Path
    suite: Path  # the tiny test suite (YAML)
    val_suite: Path  # the tiny validation suite
    train_config: Path
    lb_out: Path  # a previous leaderboard run's --out, to copy
    sb3_zip: bytes = b""  # a base-env SB3 SAC model
    res_zip: bytes = b""  # a residual model of astsmc-train
    res_config: bytes = b""  # its config.yml
    run: Path | None = None  # a run folder with checkpoints at 3, 6, 9 (final_model.zip removed)
    notes: list[str] = field(default_factory=list)


def quiet(fn: Callable[[], Any]) -> Any:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return fn()


def build_fixtures(folder: Path, need_models: bool) -> Fixtures:
    folder.mkdir(parents=True)
    os.chdir(folder)
    fx = Fixtures(
        folder=folder,
        suite=folder / "suite.yaml",
        val_suite=folder / "val.yaml",
        train_config=folder / "train.yml",
        lb_out=folder / "lb-out",
    )
    fx.suite.write_text(dump_yaml(TINY_SUITE))
    fx.val_suite.write_text(dump_yaml(TINY_VALIDATION))
    fx.train_config.write_text(dump_yaml(TINY_TRAIN))
    from astsmc_eval import leaderboard

    rc = quiet(
        lambda: leaderboard.main(
            ["--suite", str(fx.suite), "--policies", "zero", "--out", str(fx.lb_out), "--no-progress", "--jobs", "1"]
        )
    )
    if rc != 0:
        raise SystemExit(f"census: the good leaderboard run failed (status {rc}); nothing to measure against")
    if not need_models:
        return fx
    import gymnasium as gym
    from stable_baselines3 import SAC

    import astsmc_gym

    env = gym.make(astsmc_gym.ENV_ID)
    model = SAC(
        "MlpPolicy", env, buffer_size=10, learning_starts=0, policy_kwargs={"net_arch": [8]}, device="cpu", seed=0
    )
    model.save(folder / "sb3.zip")
    fx.sb3_zip = (folder / "sb3.zip").read_bytes()
    from astsmc_train import cli as train_cli

    cfg = folder / "run.yml"
    cfg.write_text(dump_yaml(RUN_TRAIN))
    run = folder / "run"
    rc = quiet(lambda: train_cli.main(["--config", str(cfg), "--out", str(run), "--no-progress", "--threads", "1"]))
    if rc != 0 or not (run / "checkpoints" / "model_9_steps.json").is_file():
        raise SystemExit(f"census: the template training run failed (status {rc})")
    fx.res_zip = (run / "final_model.zip").read_bytes()
    fx.res_config = (run / "config.yml").read_bytes()
    (run / "final_model.zip").unlink()
    fx.run = run
    return fx


def zip_rewrite(
    data: bytes, replace: dict[str, bytes | None] | None = None, add: dict[str, bytes] | None = None
) -> bytes:
    """A copy of the zip ``data`` with members replaced (None: removed) and added."""
    replace, add = replace or {}, add or {}
    src = zipfile.ZipFile(io.BytesIO(data))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for info in src.infolist():
            if info.filename in replace:
                if replace[info.filename] is not None:
                    z.writestr(info.filename, replace[info.filename])
            else:
                z.writestr(info, src.read(info.filename))
        for name, content in add.items():
            z.writestr(name, content)
    return buf.getvalue()


def zip_declare(data: bytes, member: str, size: int) -> bytes:
    """The zip ``data`` with ``member``'s uncompressed size declared as ``size`` (central
    directory and local header; the content and CRC unchanged): a zip bomb's declaration.
    """
    b = bytearray(data)
    name = member.encode()
    i = 0
    while (i := b.find(b"PK\x01\x02", i)) >= 0:
        n, m, k = struct.unpack_from("<HHH", b, i + 28)
        if bytes(b[i + 46 : i + 46 + n]) == name:
            struct.pack_into("<I", b, i + 24, size)
            offset = struct.unpack_from("<I", b, i + 42)[0]
            struct.pack_into("<I", b, offset + 22, size)
        i += 46 + n + m + k
    return bytes(b)


def sb3_data(data: bytes) -> dict[str, Any]:
    return json.loads(zipfile.ZipFile(io.BytesIO(data)).read("data"))


def with_data(data: bytes, change: Callable[[dict[str, Any]], Any]) -> bytes:
    d = sb3_data(data)
    new = change(d)
    text = new if isinstance(new, str | bytes) else json.dumps(d if new is None else new)
    return zip_rewrite(data, {"data": text.encode() if isinstance(text, str) else text})


def model_variants(good: bytes, marker_new: Callable[[], Path]) -> list[tuple[str, bytes, str]]:
    """(description, zip bytes, expectation) of hostile variants of a good SB3 zip."""
    import torch

    out: list[tuple[str, bytes, str]] = [
        ("the good model", good, ANY),
        ("empty file", b"", REJECT),
        ("text, not a zip", b"this is not a model\n", REJECT),
        ("binary garbage", random.Random(SEED + 2).randbytes(4096), REJECT),
        ("a PNG header", b"\x89PNG\r\n\x1a\n" + b"\x00" * 100, REJECT),
        ("an empty zip", zip_rewrite(good, {n: None for n in zipfile.ZipFile(io.BytesIO(good)).namelist()}), REJECT),
    ]
    for frac in (0.05, 0.5, 0.95):
        out.append((f"truncated at {frac:.0%}", good[: int(len(good) * frac)], REJECT))
    out.append(("last 22 bytes cut (no end of central directory)", good[:-22], REJECT))
    corrupt = bytearray(good)
    info = zipfile.ZipFile(io.BytesIO(good)).getinfo("policy.pth")
    mid = info.header_offset + 30 + len(info.filename) + 50
    corrupt[mid : mid + 16] = b"\xff" * 16
    out.append(("16 bytes of policy.pth overwritten (CRC fails)", bytes(corrupt), REJECT))
    out += [
        ("zip bomb: data declares 4 GiB", zip_declare(good, "data", 2**32 - 1), REJECT),
        ("zip bomb: policy.pth declares 600 MiB", zip_declare(good, "policy.pth", 600 * 2**20), REJECT),
        (
            "zip bomb: a member of 4 MiB of zeros (ratio ~1000)",
            zip_rewrite(good, add={"padding.bin": b"\x00" * (4 << 20)}),
            REJECT,
        ),
        (
            "zip bomb: policy.pth padded with 4 MiB of zeros",
            zip_rewrite(good, {"policy.pth": b"\x00" * (4 << 20)}),
            REJECT,
        ),
        ("100 extra members", zip_rewrite(good, add={f"m{i}.txt": b"x" for i in range(100)}), REJECT),
        ("member named ../../escape", zip_rewrite(good, add={"../../escape.txt": b"x"}), ANY),
        ("no data member", zip_rewrite(good, {"data": None}), REJECT),
        ("no policy.pth member", zip_rewrite(good, {"policy.pth": None}), REJECT),
        ("data is not JSON", with_data(good, lambda d: "not json {"), REJECT),
        ("data is not UTF-8", with_data(good, lambda d: b"\xff\xfe\x00"), REJECT),
        ("data is a JSON list", with_data(good, lambda d: [1, 2]), REJECT),
        ("data is a JSON string", with_data(good, lambda d: "x"), REJECT),
        ("data is JSON null", with_data(good, lambda d: "null"), REJECT),
        ("data: policy_class is a string", with_data(good, lambda d: d.__setitem__("policy_class", "x")), REJECT),
        ("data: policy_class without __module__", with_data(good, lambda d: d["policy_class"].pop("__module__")), ANY),
        ("data: deeply nested JSON", with_data(good, lambda d: '{"a": ' + "[" * 100_000 + "]" * 100_000 + "}"), REJECT),
    ]
    for key in (
        "policy_class",
        "lr_schedule",
        "replay_buffer_class",
        "train_freq",
        "action_noise",
        "_last_obs",
        "bogus_entry",
    ):
        m = marker_new()
        out.append(
            (
                f"data: {key} is a cloudpickled payload",
                with_data(
                    good,
                    lambda d, k=key, m=m: d.__setitem__(
                        k,
                        {**d.get(k, {}), **payload_serialized(m)}
                        if isinstance(d.get(k), dict)
                        else payload_serialized(m),
                    ),
                ),
                ANY,
            )
        )
    for key in ("observation_space", "action_space"):
        m = marker_new()
        out.append(
            (
                f"data: {key}'s pickle is a payload (plain fields kept)",
                with_data(good, lambda d, k=key, m=m: d[k].update(payload_serialized(m))),
                ANY,
            )
        )
        m = marker_new()
        out.append(
            (
                f"data: {key} is only a payload (no plain fields)",
                with_data(
                    good,
                    lambda d, k=key, m=m: d.__setitem__(k, payload_serialized(m, "<class 'gymnasium.spaces.box.Box'>")),
                ),
                REJECT,
            )
        )
        for desc, shape in (
            ("10**7 entries", "(10000000,)"),
            ("negative", "(-3,)"),
            ("not a tuple", "'abc'"),
            ("10**6 x 10**6", "(1000000, 1000000)"),
        ):
            out.append(
                (
                    f"data: {key} _shape {desc}",
                    with_data(good, lambda d, k=key, s=shape: d[k].__setitem__("_shape", s)),
                    REJECT,
                )
            )
        out.append(
            (
                f"data: {key} low is 'nan'",
                with_data(good, lambda d, k=key: d[k].__setitem__("low", "[nan nan nan]")),
                ANY,
            )
        )
        out.append(
            (
                f"data: {key} dtype is 'object'",
                with_data(good, lambda d, k=key: d[k].__setitem__("dtype", "object")),
                REJECT,
            )
        )
        out.append(
            (
                f"data: {key} dtype is 'evil'",
                with_data(good, lambda d, k=key: d[k].__setitem__("dtype", "evil")),
                REJECT,
            )
        )
    m = marker_new()
    out.append(
        (
            "data: a payload nested in policy_kwargs",
            with_data(good, lambda d, m=m: d["policy_kwargs"].__setitem__("activation_fn", payload_serialized(m))),
            ANY,
        )
    )
    out.append(
        (
            "data: policy_kwargs net_arch [2048, 2048] (a big net, weights do not fit)",
            with_data(good, lambda d: d["policy_kwargs"].__setitem__("net_arch", [2048, 2048])),
            REJECT,
        )
    )
    out.append(
        (
            "data: policy_kwargs with an unknown argument",
            with_data(good, lambda d: d["policy_kwargs"].__setitem__("bogus", 1)),
            REJECT,
        )
    )
    out.append(
        ("data: policy_kwargs is a list", with_data(good, lambda d: d.__setitem__("policy_kwargs", [1])), REJECT)
    )
    out.append(("data: n_envs is a string", with_data(good, lambda d: d.__setitem__("n_envs", "x")), ANY))
    m = marker_new()
    out.append(("policy.pth is a plain pickle payload", zip_rewrite(good, {"policy.pth": payload_pickle(m)}), REJECT))
    m = marker_new()
    out.append(
        ("policy.pth is a torch file with a payload", zip_rewrite(good, {"policy.pth": payload_torch(m)}), REJECT)
    )
    m = marker_new()
    out.append(
        (
            "pytorch_variables.pth is a torch file with a payload",
            zip_rewrite(good, {"pytorch_variables.pth": payload_torch(m)}),
            REJECT,
        )
    )
    m = marker_new()
    out.append(("an extra evil.pth with a payload", zip_rewrite(good, add={"evil.pth": payload_torch(m)}), REJECT))
    m = marker_new()
    out.append(
        (
            "actor.optimizer.pth is a plain pickle payload",
            zip_rewrite(good, {"actor.optimizer.pth": payload_pickle(m)}),
            REJECT,
        )
    )
    out.append(("policy.pth is garbage", zip_rewrite(good, {"policy.pth": b"garbage" * 100}), REJECT))
    out.append(("policy.pth is empty", zip_rewrite(good, {"policy.pth": b""}), REJECT))
    buf = io.BytesIO()
    torch.save({"bogus.weight": torch.zeros(3)}, buf)
    out.append(("policy.pth: a state dict of other tensors", zip_rewrite(good, {"policy.pth": buf.getvalue()}), REJECT))
    buf = io.BytesIO()
    torch.save([1, 2, 3], buf)
    out.append(("policy.pth: a list, not a state dict", zip_rewrite(good, {"policy.pth": buf.getvalue()}), REJECT))
    return out


# ============================================================================ category 1: scenario mappings
def finite(result: tuple) -> str | None:
    """The check of an accepted env input: the observations and rewards are finite."""
    import numpy as np

    obs, rew = result
    if not np.all(np.isfinite(np.asarray(obs, dtype=float))) or not np.all(np.isfinite(np.asarray(rew, dtype=float))):
        return "accepted, then a non-finite observation or reward"
    return None


def scenario_cases(rng: random.Random) -> list[Case]:
    import gymnasium as gym
    import numpy as np

    import astsmc_gym
    from astsmc_gym.scenarios import Scenario

    muts: list[tuple[str, Any, str]] = []
    for i, good in enumerate(SCENARIO_GOOD):
        muts += [(f"good#{i} {d}", m, e) for d, m, e in mutations(good)]
    base = SCENARIO_GOOD[0]
    muts += [
        ("numpy: b as an array with NaN", {**base, "b": np.array([-20.0, np.nan, -30.0])}, REJECT),
        ("numpy: b as a (2,) array", {**base, "b": np.array([-20.0, -30.0])}, REJECT),
        ("numpy: b as a (3, 1) array", {**base, "b": np.array([[-20.0], [-30.0], [-40.0]])}, REJECT),
        ("numpy: a as float32 inf", {**base, "a": np.float32("inf")}, REJECT),
        ("numpy: delay as np.bool_", {**base, "delay": np.bool_(True)}, REJECT),
        ("numpy: duration as np.int64", {**base, "duration": np.int64(1)}, ANY),
        ("numpy: theta0 as a string array", {**base, "theta0": np.array(["1", "2", "3"])}, REJECT),
        ("complex number for rho", {**base, "rho": 0.1 + 1j}, REJECT),
        ("tuple for a", {**base, "a": (350.0, 2362.0, 10310.0)}, ANY),
        ("base: unknown preset", {"base": "no-such-preset"}, REJECT),
        ("base: a file path that does not exist", {"base": "missing.yaml"}, REJECT),
        ("base: 'realistic'", {"base": "realistic", "duration": 0.05}, ANY),
        ("b positive (physically invalid)", {**base, "b": 20.0}, REJECT),
        ("a zero", {**base, "a": 0.0}, REJECT),
        ("rho -1", {**base, "rho": -1.0}, REJECT),
        ("range low > high", {**base, "b": {"low": -20.0, "high": -200.0}}, REJECT),
        ("range with one bound", {**base, "b": {"low": -20.0}}, REJECT),
        ("any_of empty", {**base, "theta0": {"any_of": []}}, REJECT),
        ("any_of of 17 ranges", {**base, "theta0": {"any_of": [{"low": 0.0, "high": 1.0}] * 17}}, REJECT),
        ("any_of of mixtures", {**base, "theta0": {"any_of": [{"any_of": [1.0]}]}}, REJECT),
        ("duration 1000 s at 1 kHz (a million periods)", {**base, "duration": 1000.0}, ANY),
        ("duration 1000.001 s", {**base, "duration": 1000.001}, REJECT),
        ("delay 20.5 (not whole)", {**base, "delay": 20.5}, REJECT),
        ("delay 21", {**base, "delay": 21.0}, REJECT),
        ("lag 1e4 ms", {**base, "lag": 1e4}, ANY),
        ("noise_rate 1e7", {**base, "noise_rate": 1e7}, REJECT),
        (
            "hold 1e-9 s (a step per period)",
            {**base, "reference": {"kind": "steps", "target": 1.0, "hold": 1e-9}, "duration": 1000.0},
            ANY,
        ),
        (
            "min-jerk move_time 1e-300",
            {**base, "reference": {"kind": "min-jerk", "target": 1.0, "hold": 1.0, "move_time": 1e-300}},
            ANY,
        ),
        (
            "min-jerk hold 1e-300",
            {**base, "reference": {"kind": "min-jerk", "target": 1.0, "hold": 1e-300, "move_time": 1.0}},
            ANY,
        ),
        (
            "sines frequency 1e300, amplitude 1e300",
            {**base, "reference": {"kind": "sines", "components": 8, "frequency": 1e300, "amplitude": 1e300}},
            ANY,
        ),
        ("sine amplitude 1e308", {**base, "reference": {"kind": "sine", "amplitude": 1e308, "frequency": 1.0}}, ANY),
        ("target 1e308", {**base, "reference": {"kind": "steps", "target": 1e308, "hold": 1.0}}, ANY),
        ("b -1e308 and a 1e308", {**base, "a": 1e308, "b": -1e308}, ANY),
        ("rho 1e308", {**base, "rho": 1e308}, ANY),
        ("friction 1e308", {**base, "friction": 1e308}, ANY),
        ("vibration_freq 1e308", {**base, "vibration_freq": 1e308}, ANY),
        ("friction_width 1e-300", {**base, "friction_width": 1e-300}, ANY),
        ("reference kind 'sines' with components 9", {**base, "reference": {"kind": "sines", "components": 9}}, REJECT),
        ("reference kind 'sines' with components 0", {**base, "reference": {"kind": "sines", "components": 0}}, REJECT),
        ("reference any_of of 17", {**base, "reference": {"any_of": [{"kind": "steps"}] * 17}}, REJECT),
        ("reference any_of empty", {**base, "reference": {"any_of": []}}, REJECT),
        ("reference is a string", {**base, "reference": "steps"}, REJECT),
        ("key is a tuple", {**base, ("a",): 1.0}, REJECT),
        ("key is None", {**base, None: 1.0}, REJECT),
    ]
    cases: list[Case] = []
    for desc, m, expect in muts:

        def make_fn(m: Any = m, expect: str = expect) -> Callable[[Path], Outcome]:
            def fn(d: Path) -> Outcome:
                def go() -> tuple:
                    e = gym.make(astsmc_gym.ENV_ID, scenario=m)
                    o0, _ = e.reset(seed=0)
                    o1, r, *_ = e.step(np.zeros(3, dtype=np.float32))
                    return np.concatenate([o0, o1]), r

                return api(go, expect, finite)

            return fn

        def reset_fn(m: Any = m, expect: str = expect) -> Callable[[Path], Outcome]:
            expect = ANY if m is None else expect  # options=None: no options

            def fn(d: Path) -> Outcome:
                opts = {"scenario": m} if isinstance(m, dict) and "base" in m else m

                def go() -> tuple:
                    e = gym.make(astsmc_gym.ENV_ID, scenario=TINY_SCENARIO)
                    o0, _ = e.reset(seed=0, options=opts)
                    o1, r, *_ = e.step(np.zeros(3, dtype=np.float32))
                    return np.concatenate([o0, o1]), r

                return api(go, expect, finite)

            return fn

        def data_fn(m: Any = m, expect: str = expect) -> Callable[[Path], Outcome]:
            return lambda d: api(lambda: Scenario.from_data(m), expect)

        repro = f"scenario={_short(repr(m), 400)}"
        gen = desc.startswith("good#")
        cases.append(Case("scenario", f"Scenario.from_data: {desc}", data_fn(), repro, sampled=gen))
        cases.append(Case("scenario", f"gym.make(scenario=...)+reset+step: {desc}", make_fn(), repro, sampled=gen))
        cases.append(Case("scenario", f"env.reset(options=...)+step: {desc}", reset_fn(), repro, sampled=gen))

    def sequence(first_options: Any, then: str) -> Callable[[Path], Outcome]:
        """A refused first reset, then what a user does next: a good reset and a step, or a step."""

        def fn(d: Path) -> Outcome:
            e = gym.make(astsmc_gym.ENV_ID, scenario=TINY_SCENARIO)
            first = api(lambda: e.reset(seed=0, options=first_options), REJECT)
            if first.kind != CLEAR:
                return first

            def go() -> tuple:
                if then == "reset":
                    e.reset(seed=0)
                obs, r, *_ = e.step(np.zeros(3, dtype=np.float32))
                return obs, r

            result = api(go, ANY if then == "reset" else REJECT, finite)
            return result

        return fn

    bad = {"b": "x"}
    cases.append(
        Case(
            "scenario",
            "a refused first reset(options), then a good reset and a step",
            sequence(bad, "reset"),
            "e = gym.make(ENV_ID); e.reset(options={'b': 'x'}) -> ValueError; e.reset(); e.step(zeros)",
        )
    )
    cases.append(
        Case(
            "scenario",
            "a refused first reset(options), then a step (no reset)",
            sequence(bad, "step"),
            "e = gym.make(ENV_ID); e.reset(options={'b': 'x'}) -> ValueError; e.step(zeros)",
        )
    )
    return cases


# ============================================================================ category 2: suite files
def _leaderboard(argv: list[str], expect: str, out: Path) -> Outcome:
    from astsmc_eval import leaderboard

    shutil.copytree(FIX.lb_out, out)
    guard = swap_guard(
        out, ("leaderboard.md", "leaderboard.json", "leaderboard.csv", "episodes.csv"), leaderboard.OUTPUT_FILES
    )
    return cli(leaderboard.main, [*argv, "--out", str(out), "--no-progress", "--jobs", "1"], expect, guard)


def suite_cases(rng: random.Random) -> list[Case]:
    cases: list[Case] = []
    required = ("name", "scenario", "seeds")
    docs = []
    for i, good in enumerate((TINY_SUITE, TINY_SUITE_MAPPING)):
        docs += [(f"good#{i} {d}", m, e) for d, m, e in mutations(good, required)]
    docs += [
        ("seeds: training seeds", {**TINY_SUITE, "seeds": [0, 1]}, REJECT),
        ("seeds: validation seeds", {**TINY_SUITE, "seeds": [900_000]}, REJECT),
        ("seeds: repeated", {**TINY_SUITE, "seeds": [1_000_000, 1_000_000], "episodes": 2}, REJECT),
        (
            "seeds: 10 001 of them",
            {**TINY_SUITE, "seeds": {"start": 1_000_000, "count": 10_001}, "episodes": None},
            REJECT,
        ),
        ("seeds: start 2**62", {**TINY_SUITE, "seeds": {"start": 2**62, "count": 1}}, ANY),
        ("seeds: start 2**62 + 1", {**TINY_SUITE, "seeds": {"start": 2**62 + 1, "count": 1}}, REJECT),
        ("seeds: count 0", {**TINY_SUITE, "seeds": {"start": 1_000_000, "count": 0}}, REJECT),
        ("episodes more than the seeds", {**TINY_SUITE, "episodes": 2}, REJECT),
        ("dt 2 s", {**TINY_SUITE, "dt": 2.0}, REJECT),
        ("dt 1e-9 (5e7 periods)", {**TINY_SUITE, "dt": 1e-9}, REJECT),
        (
            "duration 1000 s with 10 000 seeds",
            {
                **TINY_SUITE,
                "overrides": {"duration": 1000.0},
                "seeds": {"start": 1_000_000, "count": 10_000},
                "episodes": None,
            },
            REJECT,
        ),
        ("overrides: unknown field", {**TINY_SUITE, "overrides": {"bogus": 1}}, REJECT),
        ("overrides: scenario field as a string", {**TINY_SUITE, "overrides": {"duration": "0.05"}}, REJECT),
        ("overrides: base key", {**TINY_SUITE, "overrides": {"base": "ood"}}, REJECT),
        ("scenario: a missing file", {**TINY_SUITE, "scenario": "missing.yaml"}, REJECT),
        ("scenario: /dev/zero", {**TINY_SUITE, "scenario": "/dev/zero"}, REJECT),
        ("scenario: /etc/passwd", {**TINY_SUITE, "scenario": "/etc/passwd"}, REJECT),
        ("scenario: a folder path .yaml", {**TINY_SUITE, "scenario": "/tmp/.yaml"}, REJECT),
        ("obs_noise: three entries", {**TINY_SUITE, "obs_noise": [0.0, 0.0, 0.0]}, REJECT),
        ("obs_noise: 1e7", {**TINY_SUITE, "obs_noise": 1e7}, REJECT),
        ("tv_budget: blank reason", {**TINY_SUITE, "tv_budget": {"max": 1.0, "reason": "   "}}, REJECT),
        ("tv_budget: reason of 501 characters", {**TINY_SUITE, "tv_budget": {"max": 1.0, "reason": "x" * 501}}, REJECT),
        ("name with a pipe and markup", {**TINY_SUITE, "name": "a|b<script>`x`"}, ANY),
        ("name of 81 characters", {**TINY_SUITE, "name": "x" * 81}, REJECT),
        ("name with a slash (a path)", {**TINY_SUITE, "name": "../../escape"}, ANY),
    ]
    for desc, doc, expect in docs:
        use_json = len(cases) % 3 == 2
        try:
            text = dump_json(doc) if use_json else dump_yaml(doc)
        except (TypeError, ValueError):  # JSON cannot hold a non-string key: write YAML
            text, use_json = dump_yaml(doc), False
        suffix = ".json" if use_json else ".yaml"

        def fn(d: Path, text: str = text, suffix: str = suffix, expect: str = expect) -> Outcome:
            p = d / f"suite{suffix}"
            p.write_text(text)
            return _leaderboard(["--suite", str(p), "--policies", "zero"], expect, d / "out")

        cases.append(
            Case(
                "suite",
                f"suite{suffix}: {desc}",
                fn,
                f"suite file:\n{_short(text, 400)}",
                sampled=desc.startswith("good#"),
            )
        )
    good_yaml, good_json = dump_yaml(TINY_SUITE), dump_json(TINY_SUITE)
    for desc, content, suffix, expect in hostile_texts(good_yaml, good_json, MARKERS.new):

        def fn(d: Path, content: bytes = content, suffix: str = suffix, expect: str = expect) -> Outcome:
            p = d / f"suite{suffix}"
            p.write_bytes(content)
            return _leaderboard(["--suite", str(p), "--policies", "zero"], expect, d / "out")

        cases.append(
            Case("suite", f"suite{suffix}: {desc}", fn, f"suite file bytes: {_short(repr(content[:300]), 400)}")
        )
    for i, desc in enumerate(SPECIAL_PATHS):

        def fn(d: Path, i: int = i) -> Outcome:
            _, p, expect = special_paths(d, ".yaml")[i]
            return _leaderboard(["--suite", str(p), "--policies", "zero"], expect, d / "out")

        cases.append(Case("suite", f"suite path is {desc}", fn))
    # a scenario file named by the suite, hostile
    scen_yaml = dump_yaml({"base": "randomized", "duration": 0.05})
    for desc, content, suffix, expect in hostile_texts(
        scen_yaml, dump_json({"base": "randomized", "duration": 0.05}), MARKERS.new
    )[::3]:

        def fn(d: Path, content: bytes = content, suffix: str = suffix, expect: str = expect) -> Outcome:
            sp = d / f"scenario{suffix}"
            sp.write_bytes(content)
            p = d / "suite.yaml"
            p.write_text(dump_yaml({**TINY_SUITE, "scenario": str(sp), "overrides": None}))
            return _leaderboard(["--suite", str(p), "--policies", "zero"], expect, d / "out")

        cases.append(
            Case(
                "suite",
                f"the suite's scenario file{suffix}: {desc}",
                fn,
                f"scenario file bytes: {_short(repr(content[:300]), 400)}",
            )
        )
    return cases


# ============================================================================ category 3: training configs
def train_config_cases(rng: random.Random) -> list[Case]:
    from astsmc_train import cli as train_cli

    def run(d: Path, p: Path, expect: str) -> Outcome:
        out = d / "run"
        argv = ["--config", str(p), "--out", str(out), "--timesteps", "1", "--no-progress", "--threads", "1"]
        return cli(train_cli.main, argv, expect, fresh_guard(out))

    cases: list[Case] = []
    muts = [
        (f"good#0 {d}", m, e)
        for d, m, e in mutations(TINY_TRAIN)
        if e == REJECT
        or any(
            w in d
            for w in (
                "negative",
                "zero",
                "huge",
                "1e308",
                "list of",
                "2**63",
                "fraction",
                "NUL",
                "10 000",
                "unknown word",
                "empty",
            )
        )
    ]
    muts += [
        ("seed key (a flag's)", {**TINY_TRAIN, "seed": 3}, REJECT),
        ("device key", {**TINY_TRAIN, "device": "cuda"}, REJECT),
        ("tensorboard_log key", {**TINY_TRAIN, "tensorboard_log": "/tmp/x"}, REJECT),
        ("verbose key", {**TINY_TRAIN, "verbose": 2}, REJECT),
        ("a PPO key for SAC (n_epochs)", {**TINY_TRAIN, "n_epochs": 8}, REJECT),
        ("an SB3 argument not typed (optimize_memory_usage)", {**TINY_TRAIN, "optimize_memory_usage": True}, REJECT),
        ("policy: CnnPolicy", {**TINY_TRAIN, "policy": "CnnPolicy"}, REJECT),
        (
            "policy_kwargs: activation_fn as Python source",
            {**TINY_TRAIN, "policy_kwargs": {"activation_fn": "nn.ReLU"}},
            REJECT,
        ),
        ("policy_kwargs: net_arch 4097", {**TINY_TRAIN, "policy_kwargs": {"net_arch": [4097]}}, REJECT),
        ("learning_rate 'lin_-1'", {**TINY_TRAIN, "learning_rate": "lin_-1"}, REJECT),
        ("learning_rate 'lin_nan'", {**TINY_TRAIN, "learning_rate": "lin_nan"}, REJECT),
        ("learning_rate 'lin_1e999'", {**TINY_TRAIN, "learning_rate": "lin_1e999"}, REJECT),
        ("learning_rate 'exp_0.1'", {**TINY_TRAIN, "learning_rate": "exp_0.1"}, REJECT),
        ("ent_coef 'auto_-1'", {**TINY_TRAIN, "ent_coef": "auto_-1"}, REJECT),
        ("ent_coef 'manual'", {**TINY_TRAIN, "ent_coef": "manual"}, REJECT),
        ("n_envs 1025", {**TINY_TRAIN, "n_envs": 1025}, REJECT),
        ("buffer_size 10**7 + 1", {**TINY_TRAIN, "buffer_size": 10**7 + 1}, REJECT),
        ("eval_episodes 101", {**TINY_TRAIN, "eval_episodes": 101}, REJECT),
        ("joint_weights without per_joint", {**TINY_TRAIN, "per_joint": False}, REJECT),
        ("noise_type normal without noise_std", {**TINY_TRAIN, "noise_type": "normal"}, REJECT),
        ("noise_type 'ou'", {**TINY_TRAIN, "noise_type": "ou", "noise_std": 0.1}, REJECT),
        ("env_kwargs: unknown key", {**TINY_TRAIN, "env_kwargs": {"bogus": 1}}, REJECT),
        ("env_kwargs: scenario key", {**TINY_TRAIN, "env_kwargs": {"scenario": "ood"}}, REJECT),
        ("env_kwargs: decision_period 1001", {**TINY_TRAIN, "env_kwargs": {"decision_period": 1001}}, REJECT),
        ("env_kwargs: residual_power 0.5", {**TINY_TRAIN, "env_kwargs": {"residual_power": 0.5}}, REJECT),
        ("env_kwargs: base 'false'", {**TINY_TRAIN, "env_kwargs": {"base": "false"}}, REJECT),
        ("batch_size 10**12 (above the buffer)", {**TINY_TRAIN, "batch_size": 10**12}, REJECT),
        ("gradient_steps 10**12", {**TINY_TRAIN, "gradient_steps": 10**12}, REJECT),
        ("train_freq 10**12", {**TINY_TRAIN, "train_freq": 10**12}, ANY),
        ("target_update_interval 10**12", {**TINY_TRAIN, "target_update_interval": 10**12}, ANY),
        ("zoo layout: project key under the env id", {"ThreeDofArmResidual-v0": {**TINY_TRAIN}}, REJECT),
        (
            "zoo layout: key under both sections",
            {"ThreeDofArmResidual-v0": {"n_envs": 1}, "astsmc-train": {"n_envs": 1}},
            REJECT,
        ),
        ("zoo layout: section is a list", {"ThreeDofArmResidual-v0": [1], "astsmc-train": {}}, REJECT),
        ("zoo layout: another env id only", {"Pendulum-v1": {"n_timesteps": 1}}, REJECT),
    ]
    for desc, doc, expect in muts:
        try:
            text = dump_yaml(doc)
        except Exception:
            continue

        def fn(d: Path, text: str = text, expect: str = expect) -> Outcome:
            p = d / "config.yml"
            p.write_text(text)
            return run(d, p, expect)

        cases.append(
            Case(
                "train-config",
                f"config.yml: {desc}",
                fn,
                f"config file:\n{_short(text, 400)}",
                timeout=45,
                sampled=desc.startswith("good#"),
            )
        )
    for desc, content, suffix, expect in hostile_texts(dump_yaml(TINY_TRAIN), dump_json(TINY_TRAIN), MARKERS.new):
        if expect != REJECT:
            continue

        def fn(d: Path, content: bytes = content, suffix: str = suffix, expect: str = expect) -> Outcome:
            p = d / f"config{suffix}"
            p.write_bytes(content)
            return run(d, p, expect)

        cases.append(
            Case(
                "train-config",
                f"config{suffix}: {desc}",
                fn,
                f"config bytes: {_short(repr(content[:300]), 400)}",
                timeout=45,
            )
        )
    for i, desc in enumerate(SPECIAL_PATHS):

        def fn(d: Path, i: int = i) -> Outcome:
            _, p, expect = special_paths(d, ".yml")[i]
            return run(d, p, expect)

        cases.append(Case("train-config", f"--config is {desc}", fn, timeout=45))
    return cases


# ============================================================================ category 4: command lines
def cli_cases(rng: random.Random) -> list[Case]:
    from astsmc_eval import leaderboard, reproduce, tune
    from astsmc_eval.analysis import cli as analysis
    from astsmc_train import cli as train_cli

    cases: list[Case] = []

    def add(cmd: str, desc: str, fn: Callable[[Path], Outcome], repro: str, timeout: float = 60) -> None:
        cases.append(Case("cli", f"{cmd}: {desc}", fn, repro, timeout, sampled="--space mutated" in desc))

    def setup_paths(d: Path) -> dict[str, str]:
        """Paths of several kinds in the case folder, by name."""
        (d / "afile").write_text("x\n")
        (d / "afile.json").write_text("{}\n")
        (d / "adir").mkdir()
        (d / "stray").mkdir()
        (d / "stray" / "notes.txt").write_text("mine\n")
        (d / "readme.md").write_text("# t\n<!-- leaderboard:start -->\nold\n<!-- leaderboard:end -->\n")
        (d / "nomarkers.md").write_text("# no markers\n")
        (d / "twice.md").write_text(
            "<!-- leaderboard:start -->\n<!-- leaderboard:start -->\n<!-- leaderboard:end -->\n"
        )
        (d / "binary.md").write_bytes(b"\xff\xfe<!-- leaderboard:start -->\xff<!-- leaderboard:end -->")
        (d / "repro.md").write_text("<!-- reproduction:start -->\nx\n<!-- reproduction:end -->\n")
        os.symlink(d / "adir", d / "linkdir")
        os.symlink(d / "loop", d / "loop")
        return {
            "FILE": str(d / "afile"),
            "UNDERFILE": str(d / "afile" / "out"),
            "DIR": str(d / "adir"),
            "STRAY": str(d / "stray"),
            "README": str(d / "readme.md"),
            "NOMARKERS": str(d / "nomarkers.md"),
            "TWICE": str(d / "twice.md"),
            "BINARY": str(d / "binary.md"),
            "REPRO": str(d / "repro.md"),
            "LINKDIR": str(d / "linkdir"),
            "LOOP": str(d / "loop"),
            "PROC": "/proc/census-no-such/out",
            "LONG": str(d / ("n" * 300)),
            "NUL": str(d / "a\x00b"),
            "SUITE": str(FIX.suite),
            "VAL": str(FIX.val_suite),
            "CONFIG": str(FIX.train_config),
            "OUT": str(d / "out"),
            "OUTMD": str(d / "out" / "leaderboard.md"),
            "MISSING": str(d / "missing.yaml"),
        }

    def fill(argv: list[str], paths: dict[str, str]) -> list[str]:
        return [paths.get(a, a) for a in argv]

    def lb(desc: str, argv: list[str], expect: str = REJECT, with_out: bool = True) -> None:
        def fn(d: Path) -> Outcome:
            paths = setup_paths(d)
            args = fill(argv, paths)
            out = Path(paths["OUT"])
            shutil.copytree(FIX.lb_out, out)
            given = args[args.index("--out") + 1] if "--out" in args else paths["OUT"]
            swapped = with_out and given in (paths["OUT"], paths["LINKDIR"])
            guard = guards(
                swap_guard(Path(given), ("leaderboard.md",), leaderboard.OUTPUT_FILES)
                if swapped
                else unchanged_guard(out),
                unchanged_guard(d / "adir") if given != paths["LINKDIR"] else (lambda rc: None),
                unchanged_guard(d / "stray"),
            )
            full = [*args, *(["--out", paths["OUT"]] if with_out and "--out" not in args else [])]
            if "--no-progress" not in full:
                full.append("--no-progress")
            if "--jobs" not in full:
                full += ["--jobs", "1"]
            return cli(leaderboard.main, full, expect, guard)

        add("astsmc-leaderboard", desc, fn, "astsmc-leaderboard " + " ".join(argv))

    base = ["--suite", "SUITE", "--policies", "zero"]
    lb("the good command", base, ANY)
    for v in ("0", "-1", "abc", "1.5", "", "1e3"):
        lb(f"--episodes {v!r}", [*base, "--episodes", v])
    lb("--episodes 10**30", [*base, "--episodes", str(10**30)], ANY)
    for v in ("0", "-1", "x", ""):
        lb(f"--jobs {v!r}", [*base, "--jobs", v])
    lb("--jobs 10**6", [*base, "--jobs", str(10**6)], ANY)
    for spec in (
        "nope",
        "",
        " ",
        "sb3:",
        "sb3:MISSING.zip",
        "sb3:missing.zip:sac",
        "sb3:missing.zip:evil",
        "residual:",
        "residual:missing.zip",
        "residual:nodir/ensemble.yml",
        "residual:FILE",
        "residual:DIR",
        "sb3:DIR",
        "os:getcwd",
        "json:loads",
        "math:pi",
        "os.path:join",
        "builtins:object",
        "collections:OrderedDict",
        "no_such_module_xyz:attr",
        ":",
        "a:b:c",
        "zero\n",
        "ZERO",
        "astsmc_eval.policies:BUILTIN",
        "astsmc_gym:ENV_ID",
    ):
        lb(f"--policies {spec!r}", ["--suite", "SUITE", "--policies", spec])
    lb("--policies zero zero", ["--suite", "SUITE", "--policies", "zero", "zero"])
    lb("--policies given without a value", ["--suite", "SUITE", "--policies"])
    lb(
        "--policies astsmc_baselines.classical:ZeroPolicy",
        ["--suite", "SUITE", "--policies", "astsmc_baselines.classical:ZeroPolicy"],
        ANY,
    )
    lb("--policies residual-sac (shipped)", ["--suite", "SUITE", "--policies", "residual-sac"], ANY)
    for s in (
        "nope",
        "",
        "MISSING",
        "DIR",
        "FILE",
        "afile.json",
        "paper-nominal-validation",
        "randomized-validation",
        "VAL",
        "LOOP",
    ):
        lb(f"--suites {s!r}", ["--suites", s, "--policies", "zero"])
    lb("--suites the same file twice", ["--suites", "SUITE", "SUITE", "--policies", "zero"])
    lb(
        "--suites paper-nominal --episodes 1",
        ["--suites", "paper-nominal", "--policies", "zero", "--episodes", "1"],
        ANY,
    )
    lb("--reference not among the policies", [*base, "--reference", "astsmc"])
    lb("--reference zero", [*base, "--reference", "zero"], ANY)
    for o in ("FILE", "UNDERFILE", ".", "..", "STRAY", "PROC", "", "NUL", "LONG", "LOOP", "/"):
        lb(f"--out {o!r}", [*base, "--out", o])
    lb("--out a symlink to a folder", [*base, "--out", "LINKDIR"], ANY)
    for r in ("DIR", "OUTMD", "UNDERFILE", "PROC", "README"):
        lb(f"--root-md {r!r}", [*base, "--root-md", r, *(["--readme", "README"] if r == "README" else [])])
    for r in ("MISSING", "DIR", "NOMARKERS", "TWICE", "BINARY", "FILE"):
        lb(f"--readme {r!r}", [*base, "--readme", r])
    lb("--readme with markers", [*base, "--readme", "README"], ANY)
    lb("unknown option --bogus", [*base, "--bogus"])
    lb("a positional argument", [*base, "extra"])
    lb("--help", ["--help"], ANY, with_out=False)

    def tr(
        desc: str, argv: list[str], expect: str = REJECT, config: bool = True, timeout: float = 45, sub: bool = False
    ) -> None:
        def fn(d: Path) -> Outcome:
            paths = setup_paths(d)
            (d / "norun").mkdir()
            (d / "norun" / "file.txt").write_text("x")
            args = fill(argv, paths)
            full = [*args, *(["--config", paths["CONFIG"]] if config and "--config" not in args else [])]
            if "--out" not in full and "OUTLESS" not in argv:
                full += ["--out", paths["OUT"]]
            full = [a for a in full if a != "OUTLESS"]
            full += ["--no-progress"] + ([] if "--threads" in full else ["--threads", "1"])
            if sub:  # a case that may take the process down (its own limit below the case's)
                result = subproc("astsmc_train.cli", full, timeout=timeout - 15)
                return Outcome(BAD_ACCEPT, result.detail) if result.kind == ACCEPTED and expect == REJECT else result
            return cli(
                train_cli.main,
                full,
                expect,
                guards(fresh_guard(Path(paths["OUT"])), unchanged_guard(d / "stray"), unchanged_guard(d / "norun")),
            )

        add("astsmc-train", desc, fn, "astsmc-train " + " ".join(argv), timeout)

    for v in ("evil", "SAC", ""):
        tr(f"--algo {v!r}", ["--algo", v, "--timesteps", "1"])
    for v in ("0", "-1", "x", "1.5", ""):
        tr(f"--timesteps {v!r}", ["--timesteps", v])
    for v in ("-1", "x", str(2**70)):
        tr(f"--seed {v!r}", ["--seed", v, "--timesteps", "1"])
    tr("--seeds -1", ["--seeds", "-1", "--timesteps", "1"])
    tr("--seeds x", ["--seeds", "x", "--timesteps", "1"])
    tr("--seeds 0 0 (a repeated seed)", ["--seeds", "0", "0", "--timesteps", "1", "--jobs", "1"], timeout=60)
    tr("--jobs 0 with --seeds 0", ["--seeds", "0", "--jobs", "0", "--timesteps", "1"])
    tr("--jobs -1 with --seeds 0", ["--seeds", "0", "--jobs", "-1", "--timesteps", "1"])
    for v in ("0", "-5", "x", str(10**6)):
        tr(f"--threads {v!r}", ["--threads", v, "--timesteps", "1"], REJECT, sub=v == str(10**6), timeout=60)
    for o in ("FILE", "UNDERFILE", "STRAY", "PROC", "", "NUL", "LONG", "LOOP"):
        tr(f"--out {o!r}", ["--out", o, "--timesteps", "1"])
    tr("--resume on a missing folder", ["--resume", "--out", "OUT"])
    tr("--resume on an empty folder", ["--resume", "--out", "DIR"])
    tr("--resume on a folder of other files", ["--resume", "--out", "norun"])
    tr("--resume on a file", ["--resume", "--out", "FILE"])
    for c in ("MISSING", "DIR", "FILE", "afile.json", "/dev/zero", "/dev/null"):
        tr(f"--config {c!r}", ["--config", c, "--timesteps", "1"], ANY if c == "afile.json" else REJECT)
    tr("no --out", ["--timesteps", "1", "OUTLESS"])
    tr("unknown option --bogus", ["--bogus", "--timesteps", "1"])
    tr("--help", ["--help", "OUTLESS"], ANY, config=False)
    tr("the good command with --no-base", ["--no-base", "--timesteps", "1"], ANY)

    def rp(desc: str, argv: list[str], expect: str = REJECT) -> None:
        def fn(d: Path) -> Outcome:
            paths = setup_paths(d)
            args = fill(argv, paths)
            if "--out" not in args:
                args += ["--out", paths["OUT"]]
            return cli(
                reproduce.main, args, expect, guards(fresh_guard(Path(paths["OUT"])), unchanged_guard(d / "stray"))
            )

        add("astsmc-reproduce", desc, fn, "astsmc-reproduce " + " ".join(argv))

    for v in ("0", "-1", "nan", "inf", "abc", "2", "1e-9", "", "1e308"):
        rp(f"--dt {v!r}", ["--dt", v, "--no-figures"])
    for v in ("0", "-1", "nan", "inf", "abc", "-inf"):
        rp(f"--u-max {v!r}", ["--u-max", v, "--no-figures"])
    for o in ("FILE", "UNDERFILE", "PROC", "NUL", "LONG", "LOOP"):
        rp(f"--out {o!r}", ["--out", o, "--no-figures"])
    for m in ("MISSING", "DIR", "NOMARKERS", "BINARY", "FILE"):
        rp(f"--markdown {m!r}", ["--markdown", m, "--no-figures"])
    rp("unknown option --bogus", ["--bogus"])
    rp("the good command (--dt 0.5 --no-figures)", ["--dt", "0.5", "--no-figures"], ANY)
    rp("--markdown with its block (--dt 0.5)", ["--dt", "0.5", "--no-figures", "--markdown", "REPRO"], ANY)

    def tu(desc: str, argv: list[str], expect: str = REJECT, space: str | None = None) -> None:
        def fn(d: Path) -> Outcome:
            paths = setup_paths(d)
            if space is not None:
                (d / "space.yml").write_text(space)
                paths["SPACE"] = str(d / "space.yml")
            args = fill(argv, paths)
            if "--suites" not in args and "--suite" not in args:
                args += ["--suites", paths["VAL"]]
            for flag, value in (("--trials", "1"), ("--out", paths["OUT"])):
                if flag not in args:
                    args += [flag, value]
            args += ["--no-start", "--no-progress"]
            return cli(tune.main, args, expect, guards(fresh_guard(Path(paths["OUT"])), unchanged_guard(d / "stray")))

        add("astsmc-tune", desc, fn, "astsmc-tune " + " ".join(argv) + (f"\nspace file:\n{space}" if space else ""))

    tu("the good command", ["pid"], ANY)
    tu("unknown method", ["evil"])
    tu("no method", [])
    for s in ("MISSING", "DIR", "FILE", "/dev/zero"):
        tu(f"--space {s!r}", ["pid", "--space", s])
    good_space = (REPO / "eval" / "search_spaces" / "pid.yml").read_text()
    tu("--space of another method (dob)", ["pid", "--space", str(REPO / "eval" / "search_spaces" / "dob.yml")])
    for desc, tag in yaml_tags(MARKERS.new):
        tu(
            f"--space with a {desc} tag",
            ["pid", "--space", "SPACE"],
            REJECT,
            f"method: {tag}\n" + good_space.split("method: pid", 1)[1],
        )
    tu("--space with YAML aliases", ["pid", "--space", "SPACE"], REJECT, BILLION_LAUGHS)
    import yaml

    sp = yaml.safe_load(good_space)
    for desc, m, expect in mutations(sp, ("method", "params")):
        if expect == REJECT or any(w in desc for w in ("negative", "zero", "NaN", "1e308", "list of four", "empty")):
            tu(
                f"--space mutated: {desc}",
                ["pid", "--space", "SPACE"],
                expect if expect == REJECT else ANY,
                dump_yaml(m),
            )
    tu(
        "--space low >= high",
        ["pid", "--space", "SPACE"],
        REJECT,
        dump_yaml({**sp, "params": {**sp["params"], "kp": {"low": [1, 1, 1], "high": [1, 1, 1], "log": True}}}),
    )
    for s in ("randomized-test", "paper-nominal", "nope", "SUITE", "MISSING"):
        tu(f"--suites {s!r}", ["pid", "--suites", s])
    tu("--suites the same suite twice", ["pid", "--suites", "VAL", "VAL"])
    for v in ("0", "-1", "x", ""):
        tu(f"--trials {v!r}", ["pid", "--trials", v])
    tu("--episodes 0", ["pid", "--episodes", "0"])
    for v in ("-1", str(2**32), "x"):
        tu(f"--seed {v!r}", ["pid", "--seed", v])
    for v in ("0", "1.5", "nan", "x", "-0.1"):
        tu(f"--budget-margin {v!r}", ["pid", "--budget-margin", v])
    tu("--objective evil", ["pid", "--objective", "evil"])
    for o in ("STRAY", "FILE", "UNDERFILE", "PROC", "NUL", "LOOP"):
        tu(f"--out {o!r}", ["pid", "--out", o])
    for w in ("x.txt", "DIR", "UNDERFILE", "adir.json"):
        tu(f"--write-gains {w!r}", ["pid", "--write-gains", w if w != "adir.json" else "DIR/../adir"])

    def an(desc: str, argv: list[str], expect: str = REJECT, run_dir: bool = False) -> None:
        def fn(d: Path) -> Outcome:
            paths = setup_paths(d)
            if run_dir and FIX.run is not None:
                shutil.copytree(FIX.run, d / "run", ignore=shutil.ignore_patterns("tb"))
                (d / "run" / "final_model.zip").write_bytes(FIX.res_zip)
                paths["RUN"] = str(d / "run")
            return cli(analysis.main, fill(argv, paths), expect, unchanged_guard(d / "stray"))

        add("astsmc-analysis", desc, fn, "astsmc-analysis " + " ".join(argv), 90)

    an("no tool", [])
    an("--help", ["--help"], ANY)
    an("unknown tool", ["evil"])
    an("paired without policies", ["paired"])
    an("paired with one policy", ["paired", "zero", "--suite", "SUITE", "--episodes", "1"])
    an("paired zero zero on the tiny suite", ["paired", "zero", "zero", "--suite", "SUITE"], ANY)
    an("paired --suite nope", ["paired", "zero", "astsmc", "--suite", "nope"])
    an("paired --episodes 0", ["paired", "zero", "astsmc", "--suite", "SUITE", "--episodes", "0"])
    an(
        "paired --episodes 5 on a one-episode suite",
        ["paired", "zero", "astsmc", "--suite", "SUITE", "--episodes", "5"],
        ANY,
    )
    an("paired with an unknown policy", ["paired", "zero", "nope", "--suite", "SUITE"])
    an("error-profile unknown policy", ["error-profile", "nope", "--suite", "SUITE", "--episodes", "1"])
    an("error-profile --episodes 0", ["error-profile", "zero", "--suite", "SUITE", "--episodes", "0"])
    an("error-profile --suite nope", ["error-profile", "zero", "--suite", "nope", "--episodes", "1"])
    an(
        "error-profile --episodes 5 on a one-episode suite",
        ["error-profile", "zero", "--suite", "SUITE", "--episodes", "5"],
        ANY,
    )
    an("error-profile zero on the tiny suite", ["error-profile", "zero", "--suite", "SUITE", "--episodes", "1"], ANY)
    for flag, v in (
        ("--episodes", "0"),
        ("--limit", "nan"),
        ("--limit", "-1"),
        ("--limit", "inf"),
        ("--limit", "abc"),
        ("--off", "nan"),
        ("--lead", "-1"),
        ("--lead", "inf"),
        ("--target", "nope"),
        ("--target", "sb3:missing.zip"),
    ):
        an(f"residual-probe {flag} {v!r}", ["residual-probe", "--episodes", "1", flag, v])
    an("training-figures on a missing folder", ["training-figures", "MISSING"])
    an("training-figures on a file", ["training-figures", "FILE"])
    an("training-figures on an empty folder", ["training-figures", "DIR"])
    an("training-figures --out a file", ["training-figures", "RUN", "--out", "FILE"], REJECT, run_dir=True)
    an("training-figures --seed -1", ["training-figures", "RUN", "--seed", "-1", "--out", "OUT"], REJECT, run_dir=True)
    an(
        "training-figures --seed 0 (a training seed)",
        ["training-figures", "RUN", "--seed", "0", "--out", "OUT"],
        REJECT,
        run_dir=True,
    )
    return cases


# ============================================================================ category 5: actions
def action_cases(rng: random.Random) -> list[Case]:
    import gymnasium as gym
    import numpy as np

    import astsmc_gym

    def actions(n: int | None) -> list[tuple[str, Any, str]]:
        """Actions for a scalar env (n None) or a vector env of n sub-envs."""
        shape = (3,) if n is None else (n, 3)
        z = np.zeros(shape)
        out = [
            ("zeros float64", z, ANY),
            ("zeros float32", z.astype(np.float32), ANY),
            ("zeros int64", z.astype(np.int64), ANY),
            ("zeros float16", z.astype(np.float16), ANY),
            ("zeros bool", z.astype(bool), ANY),
            ("a list of floats", z.tolist(), ANY),
            ("a tuple", tuple(map(tuple, z)) if n else tuple(z), ANY),
            ("an object array of floats", z.astype(object), ANY),
            ("1e300 (saturated)", z + 1e300, ANY),
            ("-1e300 (saturated)", z - 1e300, ANY),
            ("float64 max", z + np.finfo(np.float64).max, ANY),
            ("a non-contiguous view", np.zeros((*shape[:-1], 6))[..., ::2], ANY),
            ("a read-only array", np.array(z, copy=True), ANY),
            ("a masked array", np.ma.masked_array(z, mask=np.zeros(shape, bool)), ANY),
            ("NaN everywhere", z + np.nan, REJECT),
            ("one NaN", np.where(np.arange(z.size).reshape(shape) == 0, np.nan, z), REJECT),
            ("inf", z + np.inf, REJECT),
            ("-inf", z - np.inf, REJECT),
            ("float32 NaN", (z + np.nan).astype(np.float32), REJECT),
            ("float16 inf", (z + np.inf).astype(np.float16), REJECT),
            ("complex", z + 1j, REJECT),
            ("strings of numbers", z.astype(str), REJECT),
            ("the string 'abc'", "abc", REJECT),
            ("None", None, REJECT),
            ("a dict", {"u": z.tolist()}, REJECT),
            ("a set", {1, 2, 3}, REJECT),
            ("an empty list", [], REJECT),
            ("a Python float", 0.0, REJECT),
            ("shape (2,)", np.zeros(2), REJECT),
            ("shape (4,)", np.zeros(4), REJECT),
            ("shape (3, 1)", np.zeros((3, 1)), REJECT),
            ("shape (1, 3)", np.zeros((1, 3)), ANY if n == 1 else REJECT),
            ("shape (0,)", np.zeros(0), REJECT),
            ("shape (0, 3)", np.zeros((0, 3)), REJECT),
            ("shape (3, 3, 3)", np.zeros((3, 3, 3)), REJECT),
            ("ragged list", [[0.0, 0.0], [0.0]], REJECT),
            ("a list of strings 'a'", ["a"] * 3, REJECT),
            ("a list with None", [0.0, None, 0.0], REJECT),
            ("a datetime64 array", np.zeros(shape, dtype="datetime64[s]"), REJECT),
            (
                "a structured array",
                np.zeros(shape[:-1] or (1,), dtype=[("a", float), ("b", float), ("c", float)]),
                REJECT,
            ),
            ("a matrix subclass", np.asmatrix(np.zeros((1, 3))), ANY if n == 1 else REJECT),
            ("10**400 as a Python int in a list", [10**400, 0, 0] if n is None else [[10**400, 0, 0]] * n, REJECT),
        ]
        if n is not None:
            out += [
                ("scalar env's shape (3,)", np.zeros(3), REJECT),
                ("one row too many", np.zeros((n + 1, 3)), REJECT),
                ("transposed (3, n)", np.zeros((3, n)), REJECT if n != 3 else ANY),
                ("NaN in the last sub-env only", np.vstack([np.zeros((n - 1, 3)), np.full((1, 3), np.nan)]), REJECT),
            ]
        return out

    kinds = {
        "scalar base": lambda: gym.make(astsmc_gym.ENV_ID, scenario=TINY_SCENARIO),
        "vector base (2)": lambda: gym.make_vec(
            astsmc_gym.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", scenario=TINY_SCENARIO
        ),
        "scalar residual": lambda: gym.make(astsmc_gym.RESIDUAL_ENV_ID, scenario=TINY_SCENARIO),
        "vector residual (2)": lambda: gym.make_vec(
            astsmc_gym.RESIDUAL_ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", scenario=TINY_SCENARIO
        ),
        "scalar base, unwrapped": lambda: gym.make(astsmc_gym.ENV_ID, scenario=TINY_SCENARIO).unwrapped,
    }
    made: dict[str, Any] = {}
    cases = []
    for kind, make in kinds.items():
        n = 2 if "vector" in kind else None
        for desc, action, expect in actions(n):

            def fn(
                d: Path,
                kind: str = kind,
                make: Callable = make,
                action: Any = action,
                expect: str = expect,
                n: int | None = n,
            ) -> Outcome:
                if kind not in made:
                    made[kind] = make()
                env = made[kind]
                env.reset(seed=0)
                good = np.zeros((3,) if n is None else (n, 3), dtype=np.float32)

                def go() -> tuple:
                    obs, rew, *_ = env.step(action)
                    return obs, rew

                result = api(go, expect, finite)
                if result.kind == CLEAR:  # a refused action must leave the env usable
                    try:
                        with warnings.catch_warnings():
                            warnings.simplefilter("ignore")
                            env.step(good)
                    except Exception as e:
                        return Outcome(
                            TRACEBACK, f"refused ({result.detail}), then a good action fails: {_describe(e)}"
                        )
                return result

            cases.append(Case("action", f"{kind}: {desc}", fn, f"env.step({_short(repr(action), 160)})"))
    return cases


# ============================================================================ category 6: hostile model files
def model_file_cases(rng: random.Random) -> list[Case]:
    cases: list[Case] = []

    def lb(d: Path, spec: str, expect: str) -> Outcome:
        return _leaderboard(["--suite", str(FIX.suite), "--policies", spec], expect, d / "out")

    for desc, data, expect in model_variants(FIX.sb3_zip, MARKERS.new):

        def fn(d: Path, data: bytes = data, expect: str = expect) -> Outcome:
            (d / "model.zip").write_bytes(data)
            return lb(d, f"sb3:{d / 'model.zip'}", expect)

        cases.append(Case("model-file", f"sb3:FILE.zip: {desc}", fn))
    for desc, data, expect in model_variants(FIX.res_zip, MARKERS.new)[::2]:

        def fn(d: Path, data: bytes = data, expect: str = expect) -> Outcome:
            (d / "model.zip").write_bytes(data)
            (d / "config.yml").write_bytes(FIX.res_config)
            return lb(d, f"residual:{d / 'model.zip'}", expect)

        cases.append(Case("model-file", f"residual:FILE.zip: {desc}", fn))

    def sb3_with_algo(algo: str, expect: str) -> None:
        def fn(d: Path) -> Outcome:
            (d / "model.zip").write_bytes(FIX.sb3_zip)
            return lb(d, f"sb3:{d / 'model.zip'}:{algo}", expect)

        cases.append(Case("model-file", f"sb3:FILE.zip:{algo}", fn))

    for algo, expect in (("sac", ANY), ("td3", REJECT), ("ppo", REJECT), ("evil", REJECT), ("", REJECT)):
        sb3_with_algo(algo, expect)

    def kinds_swapped(desc: str, spec_of: Callable[[Path], str], data: bytes, config: bool, expect: str) -> None:
        def fn(d: Path) -> Outcome:
            (d / "model.zip").write_bytes(data)
            if config:
                (d / "config.yml").write_bytes(FIX.res_config)
            return lb(d, spec_of(d), expect)

        cases.append(Case("model-file", desc, fn))

    kinds_swapped("a residual model given as sb3:", lambda d: f"sb3:{d / 'model.zip'}", FIX.res_zip, True, REJECT)
    kinds_swapped(
        "a base-env model given as residual:", lambda d: f"residual:{d / 'model.zip'}", FIX.sb3_zip, True, REJECT
    )
    kinds_swapped("residual: without config.yml", lambda d: f"residual:{d / 'model.zip'}", FIX.res_zip, False, REJECT)
    # config.yml beside a residual zip
    import yaml

    cfg = yaml.safe_load(FIX.res_config)
    cfg_texts: list[tuple[str, bytes, str]] = []
    for desc, tag in yaml_tags(MARKERS.new):
        cfg_texts.append((f"config.yml is a {desc} tag", tag.encode(), REJECT))
        cfg_texts.append(
            (
                f"config.yml: env_kwargs is a {desc} tag",
                dump_yaml({**cfg, "env_kwargs": "TAG"}).replace("TAG", tag).encode(),
                REJECT,
            )
        )
        cfg_texts.append(
            (
                f"config.yml: per_joint is a {desc} tag",
                dump_yaml({**cfg, "per_joint": "TAG"}).replace("TAG", tag).encode(),
                REJECT,
            )
        )
    cfg_texts += [
        ("config.yml with YAML aliases (billion laughs)", BILLION_LAUGHS.encode(), REJECT),
        ("config.yml: env_kwargs by alias", b"k: &k {decision_period: 5}\nenv_kwargs: *k\nper_joint: true\n", REJECT),
        ("config.yml empty", b"", REJECT),
        ("config.yml a list", b"[1, 2]\n", REJECT),
        ("config.yml binary garbage", random.Random(SEED + 3).randbytes(300), REJECT),
        ("config.yml not UTF-8", b"per_joint: true\n# \xff\xfe\n", REJECT),
        ("config.yml of 2 MiB", FIX.res_config + b"#" + b"x" * (2 << 20) + b"\n", REJECT),
        ("config.yml nested 100 000 deep", b"[" * 100_000, REJECT),
        ("config.yml: env_kwargs a list", dump_yaml({**cfg, "env_kwargs": [1]}).encode(), REJECT),
        ("config.yml: env_kwargs a string", dump_yaml({**cfg, "env_kwargs": "x"}).encode(), REJECT),
        ("config.yml: per_joint 'false' (a string)", dump_yaml({**cfg, "per_joint": "false"}).encode(), REJECT),
        (
            "config.yml: per_joint false (the model is per-joint)",
            dump_yaml({**cfg, "per_joint": False}).encode(),
            REJECT,
        ),
        ("config.yml: per_joint 1", dump_yaml({**cfg, "per_joint": 1}).encode(), REJECT),
        (
            "config.yml: unknown env_kwargs key",
            dump_yaml({**cfg, "env_kwargs": {**cfg["env_kwargs"], "bogus": 1}}).encode(),
            REJECT,
        ),
        (
            "config.yml: env_kwargs observer true (another obs size)",
            dump_yaml({**cfg, "env_kwargs": {**cfg["env_kwargs"], "observer": True}}).encode(),
            REJECT,
        ),
    ]
    for key in ("decision_period", "residual_limit", "rate_penalty", "base_kappa", "base"):
        for vdesc, v, expect in leaf_mutations(cfg["env_kwargs"].get(key, True)):
            if expect == REJECT or vdesc in ("negative", "zero", "huge int 10**30", "huge 1e308"):
                text = dump_yaml({**cfg, "env_kwargs": {**cfg["env_kwargs"], key: v}}).encode()
                cfg_texts.append((f"config.yml: env_kwargs.{key} {vdesc}", text, expect))
    for desc, text, expect in cfg_texts:

        def fn(d: Path, text: bytes = text, expect: str = expect) -> Outcome:
            (d / "model.zip").write_bytes(FIX.res_zip)
            (d / "config.yml").write_bytes(text)
            return lb(d, f"residual:{d / 'model.zip'}", expect)

        cases.append(
            Case(
                "model-file",
                f"residual: {desc}",
                fn,
                f"config.yml bytes: {_short(repr(text[:300]), 400)}",
                sampled="env_kwargs." in desc,
            )
        )
    for i, desc in enumerate(SPECIAL_PATHS[:-1]):  # a missing path cannot be moved into place

        def fn(d: Path, i: int = i) -> Outcome:
            (d / "model.zip").write_bytes(FIX.res_zip)
            sub = d / "cfg"
            sub.mkdir()
            _, p, expect = special_paths(sub, ".yml")[i]
            os.rename(p, d / "config.yml")
            return lb(d, f"residual:{d / 'model.zip'}", expect)

        cases.append(Case("model-file", f"residual: config.yml is {desc}", fn))

    # ensembles
    def ensemble(d: Path, manifest: bytes | None, members: int = 2) -> Path:
        ens = d / "ens"
        ens.mkdir()
        for k in range(members):
            (ens / f"seed_{k}").mkdir()
            (ens / f"seed_{k}" / "model.zip").write_bytes(FIX.res_zip)
            (ens / f"seed_{k}" / "config.yml").write_bytes(FIX.res_config)
        if manifest is not None:
            (ens / "ensemble.yml").write_bytes(manifest)
        out = d / "outside"
        out.mkdir()
        (out / "model.zip").write_bytes(FIX.res_zip)
        (out / "config.yml").write_bytes(FIX.res_config)
        return ens

    good_manifest = {"combine": "mean", "members": ["seed_0/model.zip", "seed_1/model.zip"], "seeds": [0, 1]}
    manifests: list[tuple[str, bytes, str]] = [("the good manifest", dump_yaml(good_manifest).encode(), ANY)]
    for desc, m, expect in mutations(good_manifest, ("members",)):
        if "members[" in desc and "key removed" in desc:
            continue
        manifests.append((f"manifest mutated: {desc}", dump_yaml(m).encode(), expect))
    for desc, tag in yaml_tags(MARKERS.new):
        manifests.append((f"manifest is a {desc} tag", tag.encode(), REJECT))
        manifests.append(
            (
                f"manifest: members[0] is a {desc} tag",
                f"combine: mean\nmembers:\n- {tag}\n- seed_1/model.zip\n".encode(),
                REJECT,
            )
        )
    manifests += [
        ("manifest with YAML aliases (billion laughs)", BILLION_LAUGHS.encode(), REJECT),
        ("manifest: members by alias", b"x: &m [seed_0/model.zip]\nmembers: *m\n", REJECT),
        (
            "manifest: a member outside its folder (../outside)",
            dump_yaml({"members": ["../outside/model.zip", "seed_0/model.zip"]}).encode(),
            REJECT,
        ),
        ("manifest: a member by absolute path outside", b"members: [OUTSIDE]\n", REJECT),
        ("manifest: /etc/passwd as a member", dump_yaml({"members": ["/etc/passwd"]}).encode(), REJECT),
        ("manifest: a member that is a folder", dump_yaml({"members": ["seed_0"]}).encode(), REJECT),
        ("manifest: the manifest itself as a member", dump_yaml({"members": ["ensemble.yml"]}).encode(), REJECT),
        ("manifest: a member twice", dump_yaml({"members": ["seed_0/model.zip", "seed_0/model.zip"]}).encode(), ANY),
        ("manifest: 1000 members", dump_yaml({"members": ["seed_0/model.zip"] * 1000}).encode(), ANY),
        ("manifest: members with other residual settings", b"DIFFERENT", REJECT),
        ("manifest empty", b"", REJECT),
        ("manifest binary garbage", random.Random(SEED + 4).randbytes(300), REJECT),
        ("manifest not UTF-8", b"members: [seed_0/model.zip]\n# \xff\n", REJECT),
        ("manifest of 2 MiB", dump_yaml(good_manifest).encode() + b"#" + b"x" * (2 << 20) + b"\n", REJECT),
        ("manifest nested 100 000 deep", b"[" * 100_000, REJECT),
    ]
    for desc, text, expect in manifests:

        def fn(d: Path, text: bytes = text, expect: str = expect) -> Outcome:
            ens = ensemble(d, None)
            body = text.replace(b"OUTSIDE", str(d / "outside" / "model.zip").encode())
            if body == b"DIFFERENT":
                other = {**cfg, "env_kwargs": {**cfg["env_kwargs"], "residual_limit": 3.0}}
                (ens / "seed_1" / "config.yml").write_text(dump_yaml(other))
                body = dump_yaml(good_manifest).encode()
            (ens / "ensemble.yml").write_bytes(body)
            return lb(d, f"residual:{ens / 'ensemble.yml'}", expect)

        cases.append(
            Case(
                "model-file",
                f"residual:DIR/ensemble.yml: {desc}",
                fn,
                f"ensemble.yml bytes: {_short(repr(text[:300]), 400)}",
                sampled="manifest mutated" in desc,
            )
        )

    def ens_special(
        desc: str, spec_of: Callable[[Path, Path], str], expect: str, prepare: Callable[[Path], None] | None = None
    ) -> None:
        def fn(d: Path) -> Outcome:
            ens = ensemble(d, dump_yaml(good_manifest).encode())
            if prepare is not None:
                prepare(ens)
            return lb(d, spec_of(d, ens), expect)

        cases.append(Case("model-file", f"ensemble: {desc}", fn))

    ens_special("given as its folder", lambda d, e: f"residual:{e}", ANY)
    ens_special(
        "manifest is a folder",
        lambda d, e: f"residual:{e / 'ensemble.yml'}",
        REJECT,
        lambda e: ((e / "ensemble.yml").unlink(), (e / "ensemble.yml").mkdir()),
    )
    ens_special(
        "manifest is a symlink to /dev/zero",
        lambda d, e: f"residual:{e / 'ensemble.yml'}",
        REJECT,
        lambda e: ((e / "ensemble.yml").unlink(), os.symlink("/dev/zero", e / "ensemble.yml")),
    )
    ens_special(
        "a member is a symlink to /dev/zero",
        lambda d, e: f"residual:{e / 'ensemble.yml'}",
        REJECT,
        lambda e: ((e / "seed_1" / "model.zip").unlink(), os.symlink("/dev/zero", e / "seed_1" / "model.zip")),
    )
    ens_special(
        "a member's zip has a payload in policy.pth",
        lambda d, e: f"residual:{e / 'ensemble.yml'}",
        REJECT,
        lambda e: (e / "seed_1" / "model.zip").write_bytes(
            zip_rewrite(FIX.res_zip, {"policy.pth": payload_torch(MARKERS.new())})
        ),
    )
    ens_special("manifest named .yaml but missing", lambda d, e: f"residual:{e / 'missing.yaml'}", REJECT)
    ens_special("a folder without a manifest", lambda d, e: f"residual:{e / 'seed_0'}", REJECT)
    return cases


# ==================================================================== category 7: hostile run folders for --resume
def resume_cases(rng: random.Random) -> list[Case]:
    import numpy as np

    from astsmc_train import cli as train_cli

    cases: list[Case] = []
    ck = "checkpoints"

    def resume(d: Path, prepare: Callable[[Path], None], expect: str = ANY, sub: bool = False) -> Outcome:
        run = d / "run"
        shutil.copytree(FIX.run, run, ignore=shutil.ignore_patterns("tb", ".lock"))
        prepare(run)
        argv = ["--out", str(run), "--resume", "--no-progress", "--threads", "1"]
        if sub:
            return subproc("astsmc_train.cli", argv, timeout=90)
        before = unchanged_guard(run, ("tb",))

        def guard(rc: int) -> str | None:
            problem = before(rc)
            if rc == 0 and not (run / "final_model.zip").is_file():
                problem = (problem + "; " if problem else "") + "exit 0 but no final_model.zip"
            return problem

        return cli(train_cli.main, argv, expect, guard)

    def add(desc: str, prepare: Callable[[Path], None], expect: str = ANY, sub: bool = False) -> None:
        cases.append(Case("resume", desc, lambda d: resume(d, prepare, expect, sub), timeout=120 if sub else 60))

    def write(rel: str, content: bytes | Callable[[], bytes]) -> Callable[[Path], None]:
        def prepare(run: Path) -> None:
            p = run / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            if p.is_symlink() or p.exists():
                p.unlink()
            p.write_bytes(content() if callable(content) else content)

        return prepare

    newest = f"{ck}/model_9_steps.zip"
    good_ckpt = (FIX.run / newest).read_bytes()
    add("the good run folder", lambda run: None)
    add(
        "checkpoint zip: data is a cloudpickled payload",
        write(
            newest,
            lambda: with_data(good_ckpt, lambda dd: dd.__setitem__("policy_class", payload_serialized(MARKERS.new()))),
        ),
    )
    add(
        "checkpoint zip: policy.pth is a torch payload",
        write(newest, lambda: zip_rewrite(good_ckpt, {"policy.pth": payload_torch(MARKERS.new())})),
    )
    add(
        "checkpoint zip: policy.pth is a plain pickle payload",
        write(newest, lambda: zip_rewrite(good_ckpt, {"policy.pth": payload_pickle(MARKERS.new())})),
    )
    add(
        "checkpoint zip: pytorch_variables.pth payload",
        write(newest, lambda: zip_rewrite(good_ckpt, {"pytorch_variables.pth": payload_torch(MARKERS.new())})),
    )
    add(
        "checkpoint zip: an extra evil.pth payload",
        write(newest, lambda: zip_rewrite(good_ckpt, add={"evil.pth": payload_torch(MARKERS.new())})),
    )
    add(
        "checkpoint zip: actor.optimizer.pth payload",
        write(newest, lambda: zip_rewrite(good_ckpt, {"actor.optimizer.pth": payload_pickle(MARKERS.new())})),
    )
    add("checkpoint zip: not a zip", write(newest, b"garbage" * 10))
    add("checkpoint zip: truncated at half", write(newest, good_ckpt[: len(good_ckpt) // 2]))
    add("checkpoint zip: empty", write(newest, b""))
    add(
        "checkpoint zip: zip bomb (policy.pth declares 4 GiB)",
        write(newest, lambda: zip_declare(good_ckpt, "policy.pth", 2**32 - 1)),
    )
    add(
        "checkpoint zip: 4 MiB of zeros as a member",
        write(newest, lambda: zip_rewrite(good_ckpt, {"policy.pth": b"\x00" * (4 << 20)})),
    )
    add(
        "checkpoint zip: all checkpoints not zips",
        lambda run: [write(f"{ck}/model_{n}_steps.zip", b"x")(run) for n in (3, 6, 9)],
    )
    buf_rel = f"{ck}/model_replay_buffer_9_steps.npz"
    good_npz = (FIX.run / buf_rel).read_bytes()

    def edited_npz(good: bytes) -> Callable[[Callable[[dict[str, Any]], None]], Callable[[], bytes]]:
        """``with_(change)``: a maker of ``good``'s arrays after ``change``, as an .npz."""

        def with_(change: Callable[[dict[str, Any]], None]) -> Callable[[], bytes]:
            def make() -> bytes:
                with np.load(io.BytesIO(good), allow_pickle=False) as z:
                    arrays = {k: z[k] for k in z.files}
                change(arrays)
                b = io.BytesIO()
                np.savez(b, **arrays)
                return b.getvalue()

            return make

        return with_

    npz_with = edited_npz(good_npz)

    add(
        "replay buffer .npz: an object array with a payload",
        write(
            buf_rel, npz_with(lambda a: a.__setitem__("observations", np.array([_Opener(MARKERS.new())], dtype=object)))
        ),
    )
    add(
        "replay buffer .npz: pos is an object array payload",
        write(buf_rel, npz_with(lambda a: a.__setitem__("pos", np.array(_Opener(MARKERS.new()), dtype=object)))),
    )
    add(
        "replay buffer .npz: rewards float16",
        write(buf_rel, npz_with(lambda a: a.__setitem__("rewards", a["rewards"].astype(np.float16)))),
    )
    add(
        "replay buffer .npz: observations of another shape",
        write(buf_rel, npz_with(lambda a: a.__setitem__("observations", np.zeros((5, 1, 2), np.float32)))),
    )
    add("replay buffer .npz: pos 10**12", write(buf_rel, npz_with(lambda a: a.__setitem__("pos", np.int64(10**12)))))
    add("replay buffer .npz: pos -1", write(buf_rel, npz_with(lambda a: a.__setitem__("pos", np.int64(-1)))))
    add("replay buffer .npz: an extra array", write(buf_rel, npz_with(lambda a: a.__setitem__("extra", np.zeros(3)))))
    add("replay buffer .npz: missing", lambda run: (run / buf_rel).unlink())
    add("replay buffer .npz: not a zip", write(buf_rel, b"garbage"))
    add(
        "replay buffer .npz: zip bomb (declares 4 GiB)",
        write(buf_rel, lambda: zip_declare(good_npz, "observations.npy", 2**32 - 1)),
    )
    add(
        "replay buffer .pkl with a payload (never to be opened)",
        write(f"{ck}/model_replay_buffer_9_steps.pkl", lambda: payload_pickle(MARKERS.new())),
    )
    add(
        "replay buffer .pkl with a payload, .npz removed",
        lambda run: (
            (run / buf_rel).unlink(),
            write(f"{ck}/model_replay_buffer_9_steps.pkl", lambda: payload_pickle(MARKERS.new()))(run),
        ),
    )
    state_rel = f"{ck}/model_state_9_steps.npz"
    good_state = (FIX.run / state_rel).read_bytes()
    state_with = edited_npz(good_state)

    add(
        "env/RNG state .npz: last_obs an object array with a payload",
        write(
            state_rel,
            state_with(lambda a: a.__setitem__("last_obs", np.array([_Opener(MARKERS.new())], dtype=object))),
        ),
    )
    add(
        "env/RNG state .npz: torch_rng an object array with a payload",
        write(
            state_rel,
            state_with(lambda a: a.__setitem__("torch_rng", np.array(_Opener(MARKERS.new()), dtype=object))),
        ),
    )
    add(
        "env/RNG state .npz: NaN actions in the env record",
        write(state_rel, state_with(lambda a: a.__setitem__("env_actions", np.full_like(a["env_actions"], np.nan)))),
    )
    add(
        "env/RNG state .npz: an env record of 10**6 steps",
        write(state_rel, state_with(lambda a: a.__setitem__("env_actions", np.zeros((10**6, 1, 3), np.float32)))),
    )
    add(
        "env/RNG state .npz: env_starts beyond the record",
        write(state_rel, state_with(lambda a: a.__setitem__("env_starts", a["env_starts"] + 10**9))),
    )
    add(
        "env/RNG state .npz: torch_rng of another size",
        write(state_rel, state_with(lambda a: a.__setitem__("torch_rng", a["torch_rng"][:10]))),
    )
    add(
        "env/RNG state .npz: zip bomb (declares 4 GiB)",
        write(state_rel, lambda: zip_declare(good_state, "torch_rng.npy", 2**32 - 1)),
    )
    add("env/RNG state .npz: missing", lambda run: (run / state_rel).unlink())
    add("env/RNG state .npz: not a zip", write(state_rel, b"garbage"))
    side_rel = f"{ck}/model_9_steps.json"
    side = json.loads((FIX.run / side_rel).read_text())

    def sidecar(change: Callable[[dict[str, Any]], Any]) -> Callable[[Path], None]:
        def make() -> bytes:
            s = copy.deepcopy(side)
            new = change(s)
            return (
                (new if isinstance(new, bytes) else json.dumps(s if new is None else new)).encode()
                if not isinstance(new, bytes)
                else new
            )

        return write(side_rel, make)

    add("sidecar: garbage", sidecar(lambda s: b"\xff garbage"))
    add("sidecar: a list", sidecar(lambda s: [1]))
    add("sidecar: format 2", sidecar(lambda s: s.__setitem__("format", 2)))
    add("sidecar: num_timesteps 10**30", sidecar(lambda s: s.__setitem__("num_timesteps", 10**30)))
    add("sidecar: n_updates -1", sidecar(lambda s: s.__setitem__("n_updates", -1)))
    add("sidecar: n_updates a string", sidecar(lambda s: s.__setitem__("n_updates", "5")))
    add("sidecar: replay_buffer 'yes'", sidecar(lambda s: s.__setitem__("replay_buffer", "yes")))
    add(
        "sidecar: warmup_rng junk",
        sidecar(lambda s: s.__setitem__("warmup_rng", {"bit_generator": "MT19937", "state": 1})),
    )
    add("sidecar: validation a string", sidecar(lambda s: s.__setitem__("validation", "x")))
    add(
        "sidecar: validation curve with NaN", sidecar(lambda s: s["validation"]["curve"][0].__setitem__("rms_deg", NAN))
    )
    add(
        "sidecar: validation curve of 10**5 points",
        sidecar(lambda s: s["validation"].__setitem__("curve", s["validation"]["curve"] * 100_000)),
    )
    add("sidecar: 17 MiB", sidecar(lambda s: s.__setitem__("padding", "x" * (17 << 20))))
    add("sidecar: nested 100 000 deep", sidecar(lambda s: b"[" * 100_000 + b"]" * 100_000))
    add(
        "sidecar: a checkpoint of 10**30 steps (file name)",
        write(f"{ck}/model_{10**30}_steps.json", json.dumps(side).encode()),
    )
    add(
        "best_model copy: a payload zip",
        write(
            f"{ck}/best_model_9_steps.zip",
            lambda: zip_rewrite(FIX.res_zip, {"policy.pth": payload_torch(MARKERS.new())}),
        ),
    )
    add("best_model copy: not a zip", write(f"{ck}/best_model_9_steps.zip", b"garbage"))
    add("validation.json garbage", write("validation.json", b"\xff garbage"))
    cfg_text = (FIX.run / "config.yml").read_text()
    for desc, tag in yaml_tags(MARKERS.new)[:3]:
        add(f"config.yml is a {desc} tag", write("config.yml", tag.encode()), REJECT)
        add(
            f"config.yml: n_envs is a {desc} tag",
            write("config.yml", re.sub(r"n_envs: 1", f"n_envs: {tag}", cfg_text).encode()),
            REJECT,
        )
        add(
            f"args.yml: algo is a {desc} tag",
            write("args.yml", re.sub(r"algo: sac", f"algo: {tag}", (FIX.run / "args.yml").read_text()).encode()),
            REJECT,
        )
    add("config.yml with aliases", write("config.yml", BILLION_LAUGHS.encode()), REJECT)
    add("config.yml garbage", write("config.yml", b"\xff\xfe garbage"), REJECT)
    add("config.yml: n_envs '1'", write("config.yml", cfg_text.replace("n_envs: 1", "n_envs: '1'").encode()), REJECT)
    add(
        "config.yml: per_joint 'false'",
        write("config.yml", cfg_text.replace("per_joint: true", "per_joint: 'false'").encode()),
        REJECT,
    )
    add("config.yml: an unknown key", write("config.yml", (cfg_text + "bogus: 1\n").encode()), REJECT)
    add(
        "config.yml: net_arch changed (the checkpoints do not fit)",
        write("config.yml", cfg_text.replace("- 8", "- 16").encode()),
        ANY,
    )
    add("config.yml missing", lambda run: (run / "config.yml").unlink(), REJECT)
    add("config.yml is a folder", lambda run: ((run / "config.yml").unlink(), (run / "config.yml").mkdir()), REJECT)
    args_text = (FIX.run / "args.yml").read_text()
    add("args.yml: algo 'evil'", write("args.yml", args_text.replace("algo: sac", "algo: evil").encode()), REJECT)
    add(
        "args.yml: algo 'ppo' (the checkpoints are SAC's)",
        write("args.yml", args_text.replace("algo: sac", "algo: ppo").encode()),
        ANY,
    )
    add("args.yml: seed -1", write("args.yml", args_text.replace("seed: 0", "seed: -1").encode()), REJECT)
    add("args.yml: seed 'x'", write("args.yml", args_text.replace("seed: 0", "seed: x").encode()), REJECT)
    add(
        "args.yml: seeds [0, 'x']",
        write("args.yml", args_text.replace("seeds: null", "seeds: [0, x]").encode()),
        REJECT,
    )
    add(
        "args.yml: no_base 'yes'",
        write("args.yml", args_text.replace("no_base: false", "no_base: 'yes'").encode()),
        REJECT,
    )
    add("args.yml: a list", write("args.yml", b"[1, 2]\n"), REJECT)
    add("args.yml garbage", write("args.yml", b"\xff\xfe garbage"), REJECT)
    add("checkpoints is a file", lambda run: (shutil.rmtree(run / ck), (run / ck).write_text("x")), ANY)
    add("checkpoints is a symlink to /", lambda run: (shutil.rmtree(run / ck), os.symlink("/", run / ck)), ANY)
    add(
        "sidecar is a symlink to /dev/zero (subprocess, 4 GiB limit)",
        lambda run: ((run / side_rel).unlink(), os.symlink("/dev/zero", run / side_rel)),
        ANY,
        sub=True,
    )
    add(
        "validation.json is a symlink to /dev/zero (subprocess, 4 GiB limit)",
        lambda run: ((run / "validation.json").unlink(), os.symlink("/dev/zero", run / "validation.json")),
        ANY,
        sub=True,
    )
    return cases


# ============================================================================ main
GENERATORS: dict[str, Callable[[random.Random], list[Case]]] = {
    "scenario": scenario_cases,
    "suite": suite_cases,
    "train-config": train_config_cases,
    "cli": cli_cases,
    "action": action_cases,
    "model-file": model_file_cases,
    "resume": resume_cases,
}


def main(argv: list[str] | None = None) -> int:
    global ROOT, MARKERS, FIX
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help=f"at most {QUICK_CAP} cases per category (a smoke check)")
    p.add_argument("--only", nargs="+", choices=CATEGORIES, help="only these categories")
    p.add_argument("--keep", action="store_true", help="keep the cases' folders (and print where)")
    p.add_argument("-v", "--verbose", action="store_true", help="a line per case as it runs")
    args = p.parse_args(argv)
    categories = args.only or list(CATEGORIES)
    t0 = time.perf_counter()
    ROOT = Path(tempfile.mkdtemp(prefix="astsmc-census-"))
    cwd = os.getcwd()
    try:
        MARKERS = Markers(ROOT / "markers")
        need_models = any(c in categories for c in ("model-file", "resume", "cli"))
        print(f"census: fixtures in {ROOT} ...", file=sys.stderr, flush=True)
        FIX = build_fixtures(ROOT / "fixtures", need_models)
        if MARKERS.found():
            MARKERS.clear()
        results: list[Result] = []
        for cat in categories:
            rng = random.Random(f"{SEED}-{cat}")
            os.chdir(ROOT)
            cases = _cap(GENERATORS[cat](rng), QUICK_CAP if args.quick else CAPS[cat], rng)
            t_cat = time.perf_counter()
            for case in cases:
                r = run_case(len(results), case, args.keep)
                results.append(r)
                if args.verbose:
                    print(f"  [{cat}] {r.outcome.kind:<13} {r.seconds:6.2f}s {case.desc}", file=sys.stderr, flush=True)
            print(
                f"census: {cat}: {len(cases)} cases in {time.perf_counter() - t_cat:.0f} s", file=sys.stderr, flush=True
            )
        report(results, categories, time.perf_counter() - t0)
    finally:
        os.chdir(cwd)
        if args.keep:
            print(f"census: cases kept in {ROOT}", file=sys.stderr)
        else:
            _rmtree(ROOT)
    return 1 if any(r.outcome.kind in FAILING for r in results) else 0


def report(results: list[Result], categories: list[str], wall: float) -> None:
    cols = [CLEAR, TRACEBACK, CODE, MIXED, HANG, UNCLEAR, BAD_ACCEPT]
    head = [
        "category",
        "cases",
        "clear",
        "(accepted)",
        "traceback",
        "code executed",
        "mixed/lost",
        "hang/crash",
        "unclear",
        "bad accept",
    ]
    rows = []
    totals = [0] * (len(head) - 1)
    for cat in categories:
        rs = [r for r in results if r.case.category == cat]
        counts = {k: sum(r.outcome.kind == k for r in rs) for k in cols}
        accepted = sum(r.outcome.kind == ACCEPTED for r in rs)
        row = [
            len(rs),
            counts[CLEAR] + accepted,
            accepted,
            counts[TRACEBACK],
            counts[CODE],
            counts[MIXED],
            counts[HANG],
            counts[UNCLEAR],
            counts[BAD_ACCEPT],
        ]
        totals = [a + b for a, b in zip(totals, row, strict=True)]
        rows.append([cat, *map(str, row)])
    rows.append(["total", *map(str, totals)])
    widths = [max(len(head[i]), *(len(r[i]) for r in rows)) for i in range(len(head))]

    def line(cells: list[str]) -> str:
        return (
            "| "
            + " | ".join(
                c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths, strict=True))
            )
            + " |"
        )

    print(f"census of astsmc-gym: seed {SEED}, {len(results)} cases in {wall:.0f} s\n")
    print(line(head))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print(line(r))
    order = [CODE, MIXED, HANG, TRACEBACK, UNCLEAR, BAD_ACCEPT]
    bad = sorted(
        (r for r in results if r.outcome.kind in order),
        key=lambda r: (order.index(r.outcome.kind), CATEGORIES.index(r.case.category)),
    )
    if bad:
        print(f"\nnon-clear cases ({len(bad)}):")
    for r in bad:
        print(f"\n[{r.outcome.kind}] {r.case.category}: {r.case.desc}")
        print(f"    got: {r.outcome.detail}")
        if r.case.repro:
            print("    input: " + r.case.repro.replace("\n", "\n           "))
    slow = sorted((r for r in results if r.seconds > 15), key=lambda r: -r.seconds)
    if slow:
        print("\nslowest cases (over 15 s):")
        for r in slow[:10]:
            print(f"  {r.seconds:6.1f} s  {r.case.category}: {r.case.desc} ({r.outcome.kind})")


if __name__ == "__main__":
    raise SystemExit(main())
