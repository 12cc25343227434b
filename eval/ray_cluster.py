"""Where the project's parallel work runs: Ray, on this machine or on a cluster by address.

``astsmc-tune`` (its trials) and ``astsmc-train --seeds`` (its members) both run on Ray. By
default :func:`ray_session` starts Ray on this machine with ``workers`` CPUs (default: all of
its cores); ``--address ADDRESS`` or the ``RAY_ADDRESS`` environment variable joins a running
cluster instead (``ray start --head`` on one node, ``ray start --address HEAD:6379`` on the
others; docs/tuning.md), and nothing else changes for the user. Each task or trial asks
for one CPU, and sets one BLAS and one torch thread where it runs (:func:`one_thread`).

A local Ray starts its workers at the priority of the command that started it (niceness 0, as a
plain process would run), not at Ray's default niceness of 15 (:data:`WORKER_NICENESS`). At 15 a
busy trial or training member yields its core to every other process of normal priority on the
machine, Ray's own driver and daemons included, so that how fast a sweep runs on a shared machine
would depend on its neighbours. Setting ``RAY_worker_niceness`` yourself overrides this; on a
cluster each node's ``ray start`` sets its own (docs/tuning.md).

``ray.init`` replaces the process's SIGTERM handler with Ray's own, which ends the process on the
spot, and ``ray.shutdown`` leaves Python's default one. :func:`ray_session` keeps the caller's
instead: a handler set before the session (:func:`astsmc_eval.io.sigterm_raises`, which makes
SIGTERM a ``KeyboardInterrupt`` so that a command stops with its summary and its files whole) is
set again once Ray has started and is in place after the session, and a SIGTERM that lands while
Ray starts reaches it too, after the half-started Ray is shut down.

Ray is the ``scale`` extra (``pip install 'astsmc-gym[scale]'``); without it, the commands that
need it say so in one line.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import signal
import threading
from collections.abc import Iterator
from typing import Any

__all__ = ["SCALE_EXTRA_HINT", "WORKER_NICENESS", "check_address", "one_thread", "ray_session", "require_ray"]

SCALE_EXTRA_HINT = "pip install 'astsmc-gym[scale]' (ray[tune], optuna)"
#: the niceness of a local Ray's workers, through Ray's ``RAY_worker_niceness`` (Ray's default: 15)
WORKER_NICENESS = 0
#: host:port, ray://host:port or auto: what ``ray.init(address=...)`` accepts
_ADDRESS = re.compile(r"^(auto|local|(ray://)?[A-Za-z0-9_.\-\[\]:]+:[0-9]{1,5})$")


def require_ray() -> Any:
    """``import ray``, or a one-line ``ValueError`` naming the extra to install."""
    try:
        import ray
    except ImportError:
        raise ValueError(f"this command runs on Ray: {SCALE_EXTRA_HINT}") from None
    return ray


def check_address(address: str | None) -> str | None:
    """The cluster to join: ``address``, else ``RAY_ADDRESS``, else None (start Ray here).

    Raises:
        ValueError: one line naming the value when it is not ``host:port``,
            ``ray://host:port``, ``auto`` or ``local``.
    """
    where = "--address"
    if address is None:
        address, where = os.environ.get("RAY_ADDRESS") or None, "RAY_ADDRESS"
    if address is None:
        return None
    if not _ADDRESS.match(address) or len(address) > 300:
        raise ValueError(
            f"{where}: expected host:port, ray://host:port, auto or local (a running Ray cluster), got {address!r}"
        )
    return address


@contextlib.contextmanager
def ray_session(address: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """Ray, started for the ``with`` block and shut down after it; yields the ``ray`` module.

    Args:
        address: a running cluster to join (see :func:`check_address`); None: ``RAY_ADDRESS``,
            else a local Ray with ``workers`` CPUs.
        workers: CPUs of a local Ray (default: the machine's cores); ignored on a cluster, whose
            nodes bring their own.

    A Ray already started in this process (a test, a notebook) is used as it is and left
    running. A cluster that cannot be reached is a one-line ``ValueError`` naming the address.
    The SIGTERM handler in place before the session (or ``SIG_IGN``) stays the process's
    through it and after it, not Ray's (module docstring); a SIGTERM while Ray starts shuts the
    half-started Ray down and then calls the caller's handler.
    """
    ray = require_ray()
    if ray.is_initialized():
        yield ray
        return
    address = check_address(address)
    quiet = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.ERROR}
    # the driver's own logs (Tune's tables, Ray's banners) stay off the terminal
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    if address not in (None, "local", "auto"):
        _probe(address)
    main = threading.current_thread() is threading.main_thread()  # only there can Python set handlers
    before = signal.getsignal(signal.SIGTERM) if main else None
    try:
        if address is None or address == "local":
            os.environ.setdefault("RAY_worker_niceness", str(WORKER_NICENESS))  # read by the raylet it starts
            ray.init(num_cpus=workers or os.cpu_count() or 1, **quiet)
        else:
            ray.init(address=address, logging_level=logging.ERROR, log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError, TimeoutError) as e:
        _restore(before)
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ValueError(f"cannot start or reach Ray at {address or 'this machine'!r}: {first}") from None
    except BaseException as e:  # Ctrl-C, or SIGTERM through Ray's handler, while Ray starts
        ray.shutdown()
        _restore(before)
        if callable(before) and isinstance(e, SystemExit) and _from_rays_sigterm_handler(e):
            before(signal.SIGTERM, None)  # the caller's handler: it raises (sigterm_raises' does)
        raise
    if before not in (None, signal.SIG_DFL):
        signal.signal(signal.SIGTERM, before)  # the caller's handler, not Ray's, for the session
    try:
        yield ray
    finally:
        ray.shutdown()
        _restore(before)


def _restore(before: Any) -> None:
    """Set SIGTERM's handler back to ``before`` (None: Python's default), in the main thread."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, signal.SIG_DFL if before is None else before)


def _from_rays_sigterm_handler(e: SystemExit) -> bool:
    """Whether ``e`` was raised by one of Ray's SIGTERM handlers (``ray.init``'s exits with the
    signal's number, the local node's with 1 after stopping its processes): the innermost frame of
    its traceback is a function Ray names ``sigterm_handler``.
    """
    tb = e.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb is not None and tb.tb_frame.f_code.co_name == "sigterm_handler"


def _probe(address: str, timeout: float = 5.0) -> None:
    """A one-line ``ValueError`` unless a TCP connection to ``address``'s host and port opens
    within ``timeout`` [s] (``ray.init`` itself retries an unreachable head for minutes).
    """
    import socket

    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except (OSError, ValueError) as e:
        raise ValueError(
            f"--address/RAY_ADDRESS: no Ray cluster answers at {address!r} ({e}); start one with "
            "'ray start --head' on its head node"
        ) from None


def one_thread() -> None:
    """Where a task or trial runs: one BLAS thread and, if torch is loaded, one torch thread
    (oversubscribed threads cost an order of magnitude on a shared 2-core machine).
    """
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    os.environ["OMP_NUM_THREADS"] = "1"
    import sys

    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
