"""Fixtures shared by the benches' tests (``tests/test_bench_*.py``): a bench loaded as a module,
and what their stop tests need."""

from __future__ import annotations

import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="session")
def load_bench() -> Callable[[str], ModuleType]:
    """``load_bench(name)``: ``benchmarks/NAME.py`` as a module, its folder on the path while it
    loads, as running it puts it (the benches import ``bench_tune``'s helpers).
    """

    def load(name: str) -> ModuleType:
        spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.path.insert(0, str(BENCHMARKS))
        try:
            spec.loader.exec_module(module)
        finally:
            sys.path.remove(str(BENCHMARKS))
        return module

    return load


def _cmdline(p: Any) -> str:
    """A process's command line, or "" once it is gone."""
    try:
        return " ".join(p.cmdline())
    except Exception:
        return ""


@pytest.fixture
def all_gone() -> Callable[[list[Any]], None]:
    """``check(procs)``: every process of ``procs`` has ended within 30 s, or the test fails
    naming the survivors.
    """
    psutil = pytest.importorskip("psutil")

    def check(procs: list[Any]) -> None:
        _, alive = psutil.wait_procs(procs, timeout=30)
        assert not alive, f"processes outlived the bench: {[_cmdline(p) for p in alive]}"

    return check


@pytest.fixture
def short_tmpdir() -> Iterator[Path]:
    """A fresh, empty folder with a short path, for a child's ``TMPDIR``: Ray puts its sockets
    under the temporary directory, and pytest's ``tmp_path`` is too long for a socket's path
    (107 bytes). Removed afterwards.
    """
    path = Path(tempfile.mkdtemp(prefix="t", dir="/tmp"))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


@pytest.fixture
def stopped_at_first_trial(short_tmpdir: Path) -> Callable[[list[str]], tuple[int, str, str, list[Any], Path]]:
    """``run(argv)``: runs ``argv`` with :func:`short_tmpdir` as its ``TMPDIR``, waits (up to
    600 s) until a Ray Tune trial's actor (``ImplicitFunc``) runs among its descendants, well
    past ``ray.init``, then sends it SIGTERM, as ``kill`` stops a long run, and waits (up to
    300 s) for it to end. Returns its exit status, stdout, stderr, the descendants seen at the
    signal (``psutil.Process``, so that a test can check that none outlives it) and the
    ``TMPDIR``. Fails if the process ends, or no trial starts, before the signal.
    """
    psutil = pytest.importorskip("psutil")

    def sigterm_at_first_trial(proc: subprocess.Popen) -> list[Any]:
        parent = psutil.Process(proc.pid)
        seen: list[Any] = []
        deadline = time.monotonic() + 600
        while not any("ImplicitFunc" in _cmdline(p) for p in seen):
            assert proc.poll() is None, f"the process ended (status {proc.returncode}) before a trial started"
            assert time.monotonic() < deadline, "no trial started on Ray within 600 s"
            time.sleep(0.1)
            seen = parent.children(recursive=True)
        proc.send_signal(signal.SIGTERM)
        return seen

    def run(argv: list[str]) -> tuple[int, str, str, list[Any], Path]:
        env = {**os.environ, "TMPDIR": str(short_tmpdir)}
        # files, not pipes: nobody reads a pipe while waiting for the trial, and a full one would block
        with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
            with subprocess.Popen(argv, stdout=out, stderr=err, text=True, env=env) as proc:
                procs = sigterm_at_first_trial(proc)
                proc.wait(timeout=300)
            out.seek(0)
            err.seek(0)
            return proc.returncode, out.read(), err.read(), procs, short_tmpdir

    return run


@pytest.fixture
def stopped_after_line(short_tmpdir: Path) -> Callable[[list[str], str], tuple[int, str, str]]:
    """``run(argv, prefix)``: runs ``argv`` with :func:`short_tmpdir` as its ``TMPDIR``, reads its
    stdout as it comes (so that the pipe cannot fill) until a line starts with ``prefix``, then
    sends it SIGTERM, as ``kill`` stops a long run, and waits (up to 900 s) for it to end.
    Returns its exit status, its whole stdout and its stderr.
    """

    def run(argv: list[str], prefix: str) -> tuple[int, str, str]:
        env = {**os.environ, "TMPDIR": str(short_tmpdir)}
        with (
            tempfile.TemporaryFile("w+") as err,
            subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=err, text=True, env=env) as proc,
        ):
            assert proc.stdout is not None
            lines = []
            for line in proc.stdout:
                lines.append(line)
                if line.startswith(prefix):
                    proc.send_signal(signal.SIGTERM)
                    break
            rest, _ = proc.communicate(timeout=900)
            err.seek(0)
            return proc.returncode, "".join(lines) + rest, err.read()

    return run
