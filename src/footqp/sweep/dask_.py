"""The distributed part of a sweep: checking workers and scheduler, the Dask client.

With ``workers=N`` a ``distributed.LocalCluster`` of ``N`` single-threaded
processes is started (``N`` at most the cores this process may use); with
``scheduler=ADDRESS`` the blocks go to that scheduler.  Blocks are submitted
as tasks of :func:`footqp.sweep.blocks.solve_block` with a bounded window of
tasks in flight, and their results are written in the input order, so the
output equals a serial run's.
"""

from __future__ import annotations

import logging
import os
import re
import signal
import threading
from collections import deque
from collections.abc import Callable, Iterable

from ..errors import FootqpError
from .errors import SweepError

__all__ = ["CONNECT_TIMEOUT_S", "WORKER_MALLOC_ENV", "available_cores", "check_scheduler",
           "check_workers", "dask_client", "local_cluster", "run_distributed"]

DASK_HINT = 'a distributed sweep needs dask.distributed: pip install "footqp[dask]"'
#: Seconds to wait for a scheduler before giving up.
CONNECT_TIMEOUT_S = 10.0
_PROTOCOLS = ("tcp", "tls", "inproc", "ucx", "ws", "wss")
_HOST_PORT = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


def available_cores() -> int:
    """Cores this process may run on (``os.sched_getaffinity``, else ``os.cpu_count``)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def check_workers(workers) -> int:
    """A number of local workers: a positive integer, at most :func:`available_cores`."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SweepError(f"workers must be a positive integer, got {workers!r}")
    cores = available_cores()
    if workers > cores:
        raise SweepError(
            f"workers = {workers}: this process may use {cores} cores "
            f"(os.sched_getaffinity); each worker is a single-threaded process, so more "
            f"workers than cores only compete for them and multiply the memory used"
        )
    return workers


def check_scheduler(address) -> str:
    """A Dask scheduler address: ``[PROTOCOL://]HOST:PORT`` with a known protocol."""
    if not isinstance(address, str):
        raise SweepError(f"scheduler address must be text, got {address!r}")
    text = address.strip()
    if not text:
        raise SweepError("scheduler address is empty: give HOST:PORT or tcp://HOST:PORT")
    rest = text
    if "://" in text:
        proto, rest = text.split("://", 1)
        if proto.lower() not in _PROTOCOLS:
            raise SweepError(f"scheduler address {address!r}: unknown protocol {proto!r} "
                             f"(known: {', '.join(_PROTOCOLS)})")
        if proto.lower() == "inproc":
            return text
    m = _HOST_PORT.match(rest)
    if m is None or not 0 < int(m.group(2)) < 65536:
        raise SweepError(f"scheduler address {address!r}: expected [PROTOCOL://]HOST:PORT "
                         "with a port in 1..65535")
    return text


def _distributed():
    try:
        import distributed
    except ImportError as exc:
        raise ImportError(DASK_HINT) from exc
    return distributed


def dask_client(scheduler: str | None, workers: int | None):
    """``(client, cluster)``: a client of ``scheduler`` or of a new LocalCluster."""
    distributed = _distributed()
    if scheduler is not None:
        try:
            return distributed.Client(scheduler, timeout=CONNECT_TIMEOUT_S), None
        except (OSError, TimeoutError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler!r} within "
                             f"{CONNECT_TIMEOUT_S:g} s: {first}") from None
    cluster = local_cluster(int(workers))
    try:
        return distributed.Client(cluster), cluster
    except BaseException:
        cluster.close()
        raise


#: The workers' allocator (glibc) settings: freed memory stays in the process (up to
#: 256 MB) and blocks below 32 MB come from its heap, so a task reuses the pages the last
#: one freed.  Dask's default (``MALLOC_TRIM_THRESHOLD_=65536``, for long-lived workers)
#: hands every task's arrays back to the system, and on a virtual machine each fresh page
#: can cost a fault in the host: a 65,536-row part took 0.12 s of CPU that way, 0.07 s
#: with these (``benchmarks/bench_dask.py``).
WORKER_MALLOC_ENV = {"MALLOC_TRIM_THRESHOLD_": str(256 << 20),
                     "MALLOC_MMAP_THRESHOLD_": str(32 << 20)}


def local_cluster(workers: int):
    """The ``LocalCluster`` of a sweep with ``workers=N``: ``N`` single-threaded worker
    processes, no dashboard, quiet logs, the allocator settings of
    :data:`WORKER_MALLOC_ENV`, and SIGINT ignored in the workers (Ctrl-C stops the
    sweep in this process, which closes the cluster).  The caller closes it."""
    import dask

    distributed = _distributed()
    # Ctrl-C reaches the whole process group: the worker processes inherit SIGINT
    # ignored (a disposition survives exec), so only this process reacts (one message,
    # no tracebacks from the workers); the cluster is closed by the caller
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    # variables set before the worker processes start (glibc reads them at start-up);
    # an explicit setting in the environment still wins (dask's rule)
    spawn = {f"distributed.nanny.pre-spawn-environ.{k}": v
             for k, v in WORKER_MALLOC_ENV.items()}
    # the nanny writes them into this process's environment too: put it back after
    saved = {k: os.environ.get(k) for k in WORKER_MALLOC_ENV}
    try:
        with dask.config.set(spawn):
            return distributed.LocalCluster(
                n_workers=int(workers), threads_per_worker=1, processes=True,
                dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
                # the workers' own log lines (cancelled tasks on an error or Ctrl-C,
                # shutdown) are not for the user: task errors come back through the futures
                silence_logs=logging.CRITICAL,
            )
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        if main:
            signal.signal(signal.SIGINT, previous)


def run_distributed(client, task: Callable, params, items: Iterable, emit: Callable) -> int:
    """Submit ``task(params, *args)`` for each ``(tag, args)``; ``emit(tag, result)`` in order.

    At most ``2 * workers + 1`` tasks are in flight (bounded memory); on an error
    or an interruption the tasks still running are cancelled.  Returns the
    number of worker threads.
    """
    n_workers = int(sum(client.nthreads().values())) or 1
    remote_params = client.scatter(params, broadcast=True)
    window: deque = deque()
    try:
        for tag, args in items:
            window.append((tag, client.submit(task, remote_params, *args, pure=False)))
            while len(window) > 2 * n_workers + 1:
                t, f = window.popleft()
                emit(t, f.result())
        while window:
            t, f = window.popleft()
            emit(t, f.result())
    except KeyboardInterrupt:
        # keep what the workers have already finished, in order, then stop
        while window and window[0][1].status == "finished":
            t, f = window.popleft()
            try:
                emit(t, f.result())
            except FootqpError:  # a bad row in a finished block: its rows before it are in
                break
        raise
    finally:
        if window:
            client.cancel([f for _, f in window])
    return n_workers
