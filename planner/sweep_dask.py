"""Running a sweep on Dask: the cluster, its workers' environment, batches of strategies.

A sweep is many short, independent evaluations (~10 ms of CPU each on the default model),
so the per-task cost of Dask (a few ms of scheduling, messages and bookkeeping in the
client) would dominate one task per strategy: strategies go out in batches
(:func:`batch_size`), the reduced catalogue and the usability model are scattered to every
worker once, and each batch comes back as small arrays (weekly counts), not tables.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import threading
import uuid
import warnings
from collections.abc import Callable, Mapping, Sequence

from catalog.errors import InputError, PointcalError, ServiceError, UsageError

#: Seconds allowed to reach an existing scheduler before giving up with ServiceError.
CONNECT_TIMEOUT_S = 5

#: Environment of the local cluster's worker processes (set before they start).  Dask sets
#: ``MALLOC_TRIM_THRESHOLD_=65536`` for its workers, to hand freed memory back to the
#: system at once.  Setting any of glibc's malloc thresholds switches off its dynamic mmap
#: threshold, so every numpy array above 128 KiB is then mapped and unmapped afresh: the
#: crossing search (many short-lived arrays of a few MiB) page-faults ~25x more and runs
#: ~2x slower in a worker than in a plain process.  These values are the ones glibc's
#: dynamic rule converges to in a plain process (mmap threshold at its 32 MiB ceiling, trim
#: threshold twice that): freed arrays are reused from the heap, and a worker still returns
#: memory beyond 64 MiB of free heap top.  Workers started by hand for a remote scheduler
#: should get the same two variables.
WORKER_ENV = {"MALLOC_MMAP_THRESHOLD_": 33554432, "MALLOC_TRIM_THRESHOLD_": 67108864}

#: Dask settings of the local cluster (scheduler, nannies, workers).  A sweep runs a few
#: dozen tasks of ~0.1-1 s on as many processes as cores, with no dashboard: the periodic
#: housekeeping Dask does for long interactive sessions is then a measurable share of the
#: CPU the sweep competes for.  Idle, a 2-worker cluster's client process (it runs the
#: scheduler) spent ~70 ms of CPU per second and each worker ~55 ms/s; with these ~13 and
#: ~5 ms/s.  The workers' statistical profiler (a stack sample of every thread every
#: 10 ms, feeding the dashboard's profile page) is off; the event-loop health check
#: (a warning when a loop blocks for seconds) ticks every second instead of every 20 ms;
#: memory is read every second instead of every 100 ms (the nanny still restarts a worker
#: above its memory limit) and the resource monitor (dashboard plots) every 5 s.
CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
}


def connect(scheduler=None, *, n_workers: int | None = None):
    """A ``(client, cluster)`` pair: a LocalCluster by default, or an existing scheduler.

    Parameters
    ----------
    scheduler : None, str or distributed.Client
        None: a LocalCluster of ``n_workers`` processes (default ``os.cpu_count()``), one
        thread each, dashboard off. ``"tcp://HOST:PORT"``: connect to that scheduler
        (``ServiceError`` after :data:`CONNECT_TIMEOUT_S` s when unreachable). A Client:
        used as is (not closed by the caller's cleanup; ``cluster`` is None).

    Examples
    --------
    >>> client, cluster = connect(n_workers=2)  # doctest: +SKIP
    """
    from distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        return scheduler, None
    if scheduler is None:
        n = int(n_workers or os.cpu_count() or 1)
        if n < 1:
            raise InputError(
                f"n_workers (--workers): got {n}; expected a positive number of workers"
            )
        # Ctrl-C (or `timeout -s INT`) reaches the whole process group: worker processes
        # that inherit an ignored SIGINT (Python keeps SIG_IGN across spawn) stay quiet, and
        # this process saves what finished and closes the cluster cleanly.
        import dask

        env_cfg = {f"distributed.nanny.pre-spawn-environ.{k}": v for k, v in WORKER_ENV.items()}
        env_cfg.update(CLUSTER_CONFIG)
        with (
            _sigint_ignored(),
            warnings.catch_warnings(),
            dask.config.set(env_cfg),
            _environ(WORKER_ENV),
        ):
            # the scheduler's HTTP endpoint falls back to a free port when 8787 is taken
            # (the dashboard itself is off): nothing for the user to act on
            warnings.filterwarnings("ignore", message="Port .* is already in use")
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.CRITICAL,
            )
        return Client(cluster), cluster
    addr = str(scheduler)
    scheme, sep, host_port = addr.rpartition("://")
    host, _, port = host_port.rpartition(":")
    if not host or not port.isdigit():
        raise UsageError(
            f"--scheduler {addr!r}: expected a Dask scheduler address tcp://HOST:PORT (or "
            "HOST:PORT), or 'synchronous'"
        )
    if sep and scheme != "tcp":
        why = (
            f"the {scheme}:// protocol needs security settings this option cannot carry"
            if scheme in ("tls", "wss")
            else f"--scheduler takes tcp:// addresses (not {scheme}://)"
        )
        raise UsageError(
            f"--scheduler {addr!r}: {why}; expected tcp://HOST:PORT (from Python, pass a "
            "connected distributed.Client as scheduler)"
        )
    if not 1 <= int(port) <= 65535:
        raise UsageError(f"--scheduler {addr!r}: port {port} out of range (expected 1-65535)")
    _probe_scheduler(addr)
    # Client's timeout covers the TCP connect but not the handshake: a listener that never
    # answers (not a Dask scheduler) would hang forever. Connect in a daemon thread and
    # give up after a bounded wait.
    box: dict = {}

    def attempt():
        try:
            box["client"] = Client(addr, timeout=f"{CONNECT_TIMEOUT_S}s")
        except BaseException as exc:  # noqa: BLE001 - reported below
            box["error"] = exc

    worker = threading.Thread(target=attempt, name="pointcal-connect", daemon=True)
    worker.start()
    worker.join(2 * CONNECT_TIMEOUT_S + 1)
    if worker.is_alive():
        raise _scheduler_error(addr, f"no Dask answer within {2 * CONNECT_TIMEOUT_S + 1} s")
    exc = box.get("error")
    if isinstance(exc, OSError | TimeoutError | ValueError):
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise _scheduler_error(addr, f"within {CONNECT_TIMEOUT_S} s: {msg}")
    if exc is not None:
        raise exc
    return box["client"], None


def _scheduler_error(addr: str, why: str) -> ServiceError:
    return ServiceError(
        f"--scheduler {addr}: Dask scheduler unreachable ({why}); expected a running "
        "scheduler at tcp://HOST:PORT, or omit --scheduler to use a local cluster"
    )


def _probe_scheduler(addr: str) -> None:
    """Fail at once when nothing listens at a ``tcp://HOST:PORT`` address.

    ``distributed.Client`` retries a refused connection until its timeout; a plain socket
    connect says "connection refused" immediately. Other schemes are left to Dask.
    """
    import socket
    from urllib.parse import urlsplit

    if not addr.startswith("tcp://"):
        return
    try:
        parts = urlsplit(addr)
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise InputError(f"--scheduler {addr}: expected tcp://HOST:PORT")
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        raise _scheduler_error(addr, exc.strerror or type(exc).__name__) from None


@contextlib.contextmanager
def _environ(values: Mapping):
    """Set environment variables for the duration (Dask reads its workers' pre-spawn
    variables from this process's environment first, and an earlier cluster may have
    left its own there)."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update({k: str(v) for k, v in values.items()})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def _sigint_ignored():
    """Ignore SIGINT while child processes are started (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _quiet_dask() -> None:
    """Silence the scheduler's and workers' loggers: after Ctrl-C (or a failure) their
    connection-closed errors are expected and not the user's business."""
    import logging

    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _kill_local_workers(cluster) -> None:
    """Kill the worker processes of our own LocalCluster (after Ctrl-C)."""
    for w in list(getattr(cluster, "workers", {}).values()):
        proc = getattr(getattr(w, "process", None), "process", None)
        pid = getattr(proc, "pid", None)
        if pid:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


#: Tasks per worker a sweep aims at: enough for the last ones to balance the load.
TASKS_PER_WORKER = 4
#: Most strategies in one task (a batch's result is held by the client until written).
MAX_BATCH = 25


def batch_size(n_strategies: int, n_workers: int) -> int:
    """Strategies per task: about :data:`TASKS_PER_WORKER` tasks per worker, at most
    :data:`MAX_BATCH` strategies each (and one strategy per task for small sweeps).

    Examples
    --------
    >>> batch_size(1000, 2), batch_size(8, 2), batch_size(100, 8)
    (25, 1, 4)
    """
    n = max(1, int(n_workers)) * TASKS_PER_WORKER
    return max(1, min(MAX_BATCH, math.ceil(int(n_strategies) / n)))


def batch_sizes(n_strategies: int, n_workers: int) -> list[int]:
    """Strategies per task, in submission order: :func:`batch_size` each, except the last
    ones, which shrink to the remaining strategies over the workers (down to a quarter of
    a batch), so that the workers finish together rather than one waiting on the other's
    last full batch.

    Examples
    --------
    >>> batch_sizes(1000, 2)[-5:], len(batch_sizes(1000, 2))
    ([25, 25, 13, 6, 6], 42)
    >>> batch_sizes(8, 1)
    [2, 2, 2, 2]
    """
    size = batch_size(n_strategies, n_workers)
    smallest = max(1, size // 4)
    out, left = [], int(n_strategies)
    while left > 0:
        n = min(left, size, max(smallest, math.ceil(left / max(1, int(n_workers)))))
        out.append(n)
        left -= n
    return out


def n_workers_of(client) -> int:
    """Worker threads of a connected client (1 when it cannot say)."""
    try:
        return max(1, int(sum(client.nthreads().values())))
    except Exception:  # noqa: BLE001 - only sets the batch size
        return 1


def evaluate_and_write(data, strategies, model, *args, part=None):
    """:func:`planner.sweep_eval.evaluate_batch`, then the batch's part file written here
    (``part``, a :class:`planner.sweep_parts.PartSpec`) when given: run on a worker that
    shares the client's filesystem, the client only receives the arrays."""
    from planner.sweep_eval import evaluate_batch
    from planner.sweep_parts import write_batch_part

    results = evaluate_batch(data, strategies, model, *args)
    if part is not None:
        write_batch_part(part, results)
    return results


def _local_addresses() -> set[str]:
    import socket

    out = {"127.0.0.1", "::1", "localhost"}
    with contextlib.suppress(OSError):
        name = socket.gethostname()
        out.add(name)
        out.update(info[4][0] for info in socket.getaddrinfo(name, None))
    return out


def workers_are_local(client) -> bool:
    """Whether every worker of ``client`` runs on this machine (so writes the same
    filesystem): true for a LocalCluster, false when any worker is elsewhere or the
    scheduler cannot say."""
    from urllib.parse import urlsplit

    try:
        info = client.scheduler_info()
        workers = list(info["workers"])
        # the scheduler too: workers on a remote machine's loopback look local otherwise
        addresses = [info["address"], *workers]
    except Exception:  # noqa: BLE001 - then the client writes the parts
        return False
    if not workers:
        return False
    local = _local_addresses()
    try:
        return all(urlsplit(a).hostname in local for a in addresses)
    except ValueError:
        return False


def run_batches(
    todo: Sequence,
    data,
    model,
    args: tuple,
    scheduler,
    n_workers: int | None,
    save: Callable,
    part_spec: Callable | None = None,
) -> None:
    """Evaluate ``todo`` (``[(key, strategy), ...]``) on Dask; ``save(batch)`` each batch.

    ``data`` and ``model`` are scattered to every worker once; the strategies go in
    batches (:func:`batch_size`) to :func:`planner.sweep_eval.evaluate_batch` with
    ``args``. ``save`` gets ``[(key, result), ...]`` in the client as each batch finishes,
    so an interrupted sweep keeps every finished batch. With ``part_spec`` (batch keys ->
    :class:`planner.sweep_parts.PartSpec`) and workers on this machine
    (:func:`workers_are_local`), each worker writes its batch's part file itself and
    ``save`` is called with ``written=True``: the client's share of the compute stage is
    then only receiving the arrays.
    """
    from distributed import as_completed

    client, cluster = connect(scheduler, n_workers=n_workers)
    own_client = not _is_client(scheduler)
    try:
        data_f = client.scatter(data, broadcast=True)
        model_f = client.scatter(model, broadcast=True)
        on_workers = part_spec is not None and workers_are_local(client)
        run_id = uuid.uuid4().hex[:8]  # task keys unique even on a shared scheduler
        batches, futs, i = {}, [], 0
        for task, size in enumerate(batch_sizes(len(todo), n_workers_of(client))):
            batch = list(todo[i : i + size])
            i += size
            part = part_spec([k for k, _ in batch]) if on_workers else None
            fut = client.submit(
                evaluate_and_write,
                data_f,
                [s for _, s in batch],
                model_f,
                *args,
                part=part,
                key=f"pointcal-sweep-{run_id}-{task}",
                pure=False,
            )
            batches[fut.key] = [k for k, _ in batch]
            futs.append(fut)
        pending = as_completed(futs)
        del futs  # as_completed now holds the only references: results freed once saved
        for fut in pending:
            results = fut.result()  # a worker's PointcalError is re-raised here as such
            batch = list(zip(batches.pop(fut.key), results, strict=True))
            if on_workers:
                save(batch, written=True)
            else:
                save(batch)
            fut.release()
    except BaseException as exc:
        _quiet_dask()
        if isinstance(exc, KeyboardInterrupt) and cluster is not None:
            _kill_local_workers(cluster)  # Ctrl-C: stop now, not after their tasks finish
        if _is_cluster_failure(exc):
            # the cluster, not pointcal, failed (no workers, a worker gone, the link lost):
            # a service error, and what finished is kept for --resume
            where = "local Dask cluster" if cluster is not None else f"Dask scheduler {scheduler}"
            msg = (str(exc).strip().splitlines() or [""])[0][:200]
            raise ServiceError(
                f"{where} failed during the sweep ({type(exc).__name__}: {msg}); the "
                "finished strategies are kept in the part files: run the same command with "
                "--resume once the cluster has workers"
            ) from None
        raise
    finally:
        with contextlib.suppress(Exception):
            if own_client:
                client.close(timeout=3)
        with contextlib.suppress(Exception):
            if cluster is not None:
                cluster.close(timeout=3)


def _is_cluster_failure(exc: BaseException) -> bool:
    """A failure of the Dask cluster itself (not of the code it runs)."""
    from concurrent.futures import CancelledError

    from distributed.comm.core import CommClosedError
    from distributed.scheduler import KilledWorker

    if isinstance(exc, PointcalError):
        return False
    # (TimeoutError: "No valid workers found" when scattering to a scheduler without any)
    return isinstance(exc, CancelledError | KilledWorker | CommClosedError | TimeoutError)


def _is_client(obj) -> bool:
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover
        return False
    return isinstance(obj, Client)
