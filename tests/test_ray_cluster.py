"""Where the parallel work runs: the priority of a local Ray's workers, and addresses.

Each Ray here starts in its own Python process, so that the environment it reads and the Ray it
starts are its own (other modules share one Ray per module).
"""

from __future__ import annotations

import os
import subprocess
import sys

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
