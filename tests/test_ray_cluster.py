"""Where the parallel work runs: the priority of a local Ray's workers, the caller's SIGTERM
handler kept through a session, and addresses.

Each Ray here starts in its own Python process, so that the environment it reads and the Ray it
starts are its own (other modules share one Ray per module).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from astsmc_eval.ray_cluster import WORKER_NICENESS, check_address

#: prints the driver's niceness and that of a task's worker, on ray_session's local Ray
NICENESS = """
import os
from astsmc_eval.ray_cluster import ray_session
with ray_session(None, 1) as ray:
    task = ray.remote(lambda: os.nice(0))
    print(os.nice(0), ray.get(task.remote()))
"""


#: a command's shape: SIGTERM raises (sigterm_raises) around a ray_session; it prints which
#: handler is SIGTERM's in the session and after it, or that it was terminated (status 130)
SIGTERM_SCRIPT = """
import signal, sys, time
from astsmc_eval.io import sigterm_raises
from astsmc_eval.ray_cluster import ray_session
name = lambda: getattr(signal.getsignal(signal.SIGTERM), "__qualname__", None) or signal.getsignal(signal.SIGTERM).name
with sigterm_raises():
    try:
        print("starting", flush=True)
        with ray_session(None, 1):
            print("in the session:", name(), flush=True)
            time.sleep(float(sys.argv[1]))
        print("after the session:", name(), flush=True)
    except KeyboardInterrupt as e:
        print("terminated:", type(e).__name__, name(), flush=True)
        sys.exit(130)
print("after sigterm_raises:", name(), flush=True)
"""
OURS = "sigterm_raises.<locals>.handler"


def _sigterm_run(when: str) -> tuple[subprocess.CompletedProcess, list]:
    """:data:`SIGTERM_SCRIPT`, sent SIGTERM ``when`` ("never", "starting": once Ray's first
    daemon is up, inside ``ray.init``, or "session": inside the session); its outcome and the Ray
    processes it had started.
    """
    psutil = pytest.importorskip("psutil")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    sleep = "0" if when == "never" else "120"
    proc = subprocess.Popen(
        [sys.executable, "-c", SIGTERM_SCRIPT, sleep],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines = [proc.stdout.readline()]
    assert lines[0] == "starting\n", proc.communicate(timeout=60)
    me, started, deadline = psutil.Process(proc.pid), [], time.monotonic() + 180
    if when == "starting":  # gcs_server is the first daemon ray.init starts; the driver connects seconds later
        while not any("gcs_server" in " ".join(_cmd(c)) for c in started) and time.monotonic() < deadline:
            started = me.children(recursive=True)
            time.sleep(0.02)
    elif when == "session":
        lines.append(proc.stdout.readline())
        started = me.children(recursive=True)
    if when != "never":
        assert proc.poll() is None, "the script ended before the signal"
        proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=180)
    return subprocess.CompletedProcess(proc.args, proc.returncode, "".join(lines) + out, err), started


def _cmd(p) -> list[str]:
    try:
        return p.cmdline()
    except Exception:
        return []


def test_a_session_keeps_the_callers_sigterm_handler_and_gives_it_back():
    """ray.init sets Ray's own handler (which ends the process) and a shutdown Python's default;
    the caller's is SIGTERM's in the session and after it.
    """
    pytest.importorskip("ray")
    done, _ = _sigterm_run("never")
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.splitlines()[1:] == [
        f"in the session: {OURS}",
        f"after the session: {OURS}",
        "after sigterm_raises: SIG_DFL",
    ], done.stdout


@pytest.mark.parametrize("when", ["starting", "session"])
def test_sigterm_while_ray_starts_or_runs_reaches_the_callers_handler_and_stops_ray(when):
    """Ray's handler would end the process with status 15 or 1, its summary unwritten; the
    caller's raises (a KeyboardInterrupt), the half-started or running Ray is shut down.
    """
    pytest.importorskip("ray")
    psutil = pytest.importorskip("psutil")
    done, started = _sigterm_run(when)
    assert done.returncode == 130, (done.stdout, done.stderr[-2000:])
    assert done.stdout.splitlines()[-1] == f"terminated: Terminated {OURS}", done.stdout
    assert started, "no Ray process was seen before the signal"
    _, alive = psutil.wait_procs(started, timeout=30)
    assert not [p for p in alive if p.status() != psutil.STATUS_ZOMBIE], f"Ray's processes outlived it: {alive}"


def _niceness(env: dict[str, str], prefix: tuple[str, ...] = ()) -> tuple[int, int]:
    """(driver's, worker's) niceness of :data:`NICENESS` run with ``env``."""
    done = subprocess.run(
        [*prefix, sys.executable, "-c", NICENESS], env=env, capture_output=True, text=True, timeout=180
    )
    assert done.returncode == 0, done.stderr[-2000:]
    driver, worker = done.stdout.split()[-2:]
    return int(driver), int(worker)


@pytest.mark.parametrize("nice", [0, 4])
def test_a_local_rays_workers_run_at_the_commands_priority(nice):
    """Ray's own default would put them at 15 above the driver; the session starts them at the
    driver's niceness (WORKER_NICENESS = 0 above it), under ``nice`` too.
    """
    pytest.importorskip("ray")
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_worker_niceness", "RAY_ADDRESS")}
    driver, worker = _niceness(env, ("nice", "-n", str(nice)) if nice else ())
    assert driver == nice
    assert worker == driver + WORKER_NICENESS


def test_a_users_ray_worker_niceness_is_kept():
    pytest.importorskip("ray")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env["RAY_worker_niceness"] = "7"
    driver, worker = _niceness(env)
    assert (driver, worker) == (0, 7)


@pytest.mark.parametrize("bad", ["localhost", "host:port", "http://h:1", "h:123456", " "])
def test_a_bad_address_is_one_line_naming_it(bad):
    with pytest.raises(ValueError, match="expected host:port") as e:
        check_address(bad)
    assert "\n" not in str(e.value)
    assert repr(bad) in str(e.value)


def test_no_address_is_rays_environment_variable_else_this_machine(monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert check_address(None) is None
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.2:6379")
    assert check_address(None) == "10.0.0.2:6379"
    monkeypatch.setenv("RAY_ADDRESS", "nowhere")
    with pytest.raises(ValueError, match=r"^RAY_ADDRESS: expected"):
        check_address(None)
    assert check_address("ray://head:10001") == "ray://head:10001"
