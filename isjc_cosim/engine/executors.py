"""Executors of a sweep: one ``concurrent.futures`` loop over this process, a local
process pool or a Dask cluster (distributed's ``Client.get_executor()``).

Results always travel back to this process, which alone writes the store.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import FIRST_COMPLETED, CancelledError, Executor, Future, ProcessPoolExecutor, wait
from typing import Callable

import pandas as pd

from ..arguments import MAX_WORKERS
from ..errors import InputError
from ..study import RunSpec

RunFn = Callable[[RunSpec], "tuple[pd.DataFrame, dict]"]
OnResult = Callable[[RunSpec, pd.DataFrame, dict], None]

#: How long a Dask sweep waits for a worker: at the start, for the first one to join,
#: and later, when every worker has left [s] (``--dask-wait``).
DASK_WORKER_WAIT_S = 60.0
_DASK_POLL_S = 1.0
#: Loggers of the Dask stack silenced during a Dask sweep: a lost scheduler is reported
#: in one line (:class:`ClusterLost`), not as their pages of asyncio tracebacks.
_DASK_LOGGERS = ("distributed", "asyncio", "tornado")


class ClusterLost(RuntimeError):
    """The Dask scheduler went away, or every worker left for longer than the wait."""


def execute(specs: list[RunSpec], run_fn: RunFn, *, workers: int | None = None,
            on_result: OnResult,
            on_error: Callable[[RunSpec, BaseException], None] | None = None,
            dask_client=None, dask_wait_s: float = DASK_WORKER_WAIT_S) -> None:
    """Run ``run_fn`` on every spec; call ``on_result`` in this process as each finishes.

    ``workers == 1`` (or one spec) runs in this process; otherwise a local
    :class:`~concurrent.futures.ProcessPoolExecutor` with ``workers`` processes
    (default: the CPU count), or the Dask cluster of ``dask_client`` (from
    :func:`connect_dask`).  A run that raises is passed to ``on_error`` (the others go
    on); without ``on_error`` the exception propagates.  A lost Dask scheduler, or a
    cluster without workers for ``dask_wait_s``, raises :class:`ClusterLost`.
    """
    if not specs:
        return

    def failed(spec, exc):
        if on_error is None or isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise exc
        on_error(spec, exc)

    if dask_client is not None:
        watch = _DaskWatch(dask_client, dask_wait_s)
        with quiet_dask():
            drain(dask_client.get_executor(pure=False), specs, run_fn, on_result, failed,
                  poll_s=_DASK_POLL_S, watch=watch)
        return
    n = workers or min(os.cpu_count() or 1, MAX_WORKERS)
    if not 1 <= n <= MAX_WORKERS:
        raise InputError(f"expected 1..{MAX_WORKERS} workers, got {n}", key="--workers")
    if n == 1 or len(specs) == 1:
        drain(_InProcess(), specs, run_fn, on_result, failed, in_flight=1)
        return
    pool = ProcessPoolExecutor(max_workers=min(n, len(specs)), initializer=_worker_init,
                               initargs=(os.getpid(),))
    try:
        _launch_workers(pool)
        drain(pool, specs, run_fn, on_result, failed, cancel=False)
    except BaseException:
        stop_pool(pool)            # now: a run in flight may take minutes
        raise
    pool.shutdown(wait=True)


#: the signals that stop a sweep (``cli.Interrupted`` and Ctrl-C's KeyboardInterrupt)
_STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


def _stop_signals() -> set:
    import signal
    return {getattr(signal, name) for name in _STOP_SIGNALS if hasattr(signal, name)}


def _launch_workers(pool: ProcessPoolExecutor) -> None:
    """Fork the pool's workers with the stop signals blocked.

    A stop signal that lands while the main thread forks runs its handler inside
    multiprocessing's at-fork callbacks, where the exception is printed ("Exception
    ignored in ... _releaseLock") and dropped, and the sweep would run on to its end.
    Blocked, the signal waits and is raised once the workers exist.  With the fork
    start method the first submit forks every worker, so a no-op task launches them;
    each worker unblocks the signals in :func:`_worker_init`.
    """
    import signal
    if not hasattr(signal, "pthread_sigmask"):
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _stop_signals())
    try:
        pool.submit(int)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


#: ``prctl(2)`` option: the signal a process gets when its parent dies (Linux).
_PR_SET_PDEATHSIG = 1


def _worker_init(parent_pid: int) -> None:
    """In each pool worker: die with the parent, leave interrupts to it.

    * Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, so a parent killed by any signal,
      ``kill -9`` included, takes its workers along; elsewhere a watchdog thread ends
      the worker once the parent's pid is gone.
    * SIGINT (Ctrl-C goes to the whole process group) and SIGHUP are ignored: the
      parent stops the pool, and no worker prints a ``KeyboardInterrupt`` traceback;
      SIGTERM (the parent's way to stop a worker) ends it at once, silently.
    * The copies of the parent's output locks are closed, so a lock lives only as
      long as the sweep that took it.
    """
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)   # the parent's handler is the parent's
    if hasattr(signal, "pthread_sigmask"):          # forked with them blocked
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _stop_signals())
    from .staging import close_inherited_locks
    close_inherited_locks()
    if not _die_with_parent():
        import threading
        threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    if os.getppid() != parent_pid:      # the parent died before prctl took hold
        os._exit(1)


def _die_with_parent() -> bool:
    import signal
    import sys
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int, poll_s: float = 1.0) -> None:
    while os.getppid() == parent_pid:
        time.sleep(poll_s)
    os._exit(1)


def stop_pool(pool: ProcessPoolExecutor, grace_s: float = 5.0) -> None:
    """Stop a process pool now: cancel what has not started, terminate the workers
    (SIGTERM, then SIGKILL after ``grace_s``) and reap them."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    # Only the pool's own manager thread may cancel its futures: one cancelled from here
    # makes that thread raise (InvalidStateError) once it fails the pending items of a
    # pool whose workers died -- a traceback on stderr (CPython 3.11).
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        try:
            p.terminate()
        except (OSError, ValueError, AttributeError):
            pass
    deadline = time.monotonic() + grace_s
    for p in procs:
        try:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(1.0)
        except (OSError, ValueError, AttributeError):
            pass


def drain(executor: Executor, specs: list[RunSpec], run_fn: RunFn, on_result: OnResult,
          failed: Callable[[RunSpec, BaseException], None], *, poll_s: float | None = None,
          watch: "_DaskWatch | None" = None, in_flight: int | None = None,
          cancel: bool = True) -> None:
    """Submit the specs to ``executor`` and hand each outcome on as it completes.

    At most ``in_flight`` runs are submitted at a time (default: all at once), so an
    executor that runs a call on submission stores each result before the next run.
    ``watch`` (Dask) is asked after each poll whether the cluster is still there, and
    tells a run's own exception from one the lost cluster gave its future.  On an
    exception the pending futures are cancelled unless ``cancel`` is false (a process
    pool, which :func:`stop_pool` stops)."""
    queue = list(reversed(specs))
    pending: dict[Future, RunSpec] = {}

    def top_up() -> None:
        while queue and (in_flight is None or len(pending) < in_flight):
            s = queue.pop()
            pending[executor.submit(run_fn, s, **(
                {"key": f"isjc-run-{s.run_id}"} if watch else {}))] = s

    try:
        top_up()
        while pending:
            done, _ = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
            for fut in done:
                spec = pending.pop(fut)
                try:
                    slots, summary = fut.result()
                except Exception as exc:
                    if watch is not None:
                        watch.check_outcome(exc)
                    failed(spec, exc)
                    continue
                on_result(spec, slots, summary)
            top_up()
            if watch is not None and pending:
                watch.check_cluster(progressed=bool(done))
    except BaseException:
        if cancel:
            for fut in pending:
                fut.cancel()
        raise


class _InProcess(Executor):
    """Runs each submitted call at once, in this process (one worker, or one run)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        fut: Future = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as exc:
            fut.set_exception(exc)
        return fut


class _DaskWatch:
    """The Dask cluster's health between polls: the scheduler still connected, and a
    worker present (or one back within ``wait_s``)."""

    def __init__(self, client, wait_s: float):
        self.client, self.wait_s = client, wait_s
        self.address = client.scheduler.address if client.scheduler is not None else "?"
        self.no_workers_since: float | None = None

    def lost(self, why: str) -> ClusterLost:
        return ClusterLost(f"lost the Dask scheduler at {self.address} ({why})")

    def check_outcome(self, exc: BaseException) -> None:
        """A future cancelled, or failed while the client is down: the cluster's doing,
        not the run's."""
        if isinstance(exc, CancelledError) or self.client.status != "running":
            raise self.lost(type(exc).__name__) from None

    def check_cluster(self, *, progressed: bool) -> None:
        if progressed:
            self.no_workers_since = None
            return
        if self.client.status != "running":
            raise self.lost(f"client {self.client.status}")
        try:
            n_workers = len(self.client.scheduler_info().get("workers", {}))
        except Exception as exc:
            raise self.lost(type(exc).__name__) from None
        if n_workers:
            self.no_workers_since = None
        elif self.no_workers_since is None:
            self.no_workers_since = time.monotonic()
        elif time.monotonic() - self.no_workers_since > self.wait_s:
            raise ClusterLost(f"every Dask worker of the scheduler at {self.address} left, "
                              f"and none joined within {self.wait_s:g} s")


#: How long connecting to a Dask scheduler, handshake included, may take [s].
DASK_CONNECT_S = 10.0


def _client_within(Client, address: str, limit_s: float):
    """``Client(address)`` or InputError once ``limit_s`` has passed: the connect runs in
    a daemon thread, so a peer that accepts and then says nothing (or answers in another
    protocol) cannot hold the sweep."""
    import threading
    box: dict = {}

    def connect():
        try:
            box["client"] = Client(address, timeout=limit_s)
        except BaseException as exc:  # noqa: BLE001 - any failure is "not a scheduler"
            box["error"] = exc

    th = threading.Thread(target=connect, name="isjc-dask-connect", daemon=True)
    th.start()
    th.join(limit_s)
    if th.is_alive():
        raise InputError(f"no Dask scheduler answered at {address} within {limit_s:g} s "
                         "(is it a Dask scheduler's address?)", key="--dask")
    exc = box.get("error")
    if exc is not None:
        why = " ".join(str(exc).split())[:160] or type(exc).__name__
        if isinstance(exc, (MemoryError, EOFError)) or "deserial" in why.lower():
            why = f"it does not speak Dask's protocol: {type(exc).__name__}"
        raise InputError(f"cannot reach the Dask scheduler at {address} ({why})",
                         key="--dask") from None
    return box["client"]


def connect_dask(address: str, wait_s: float = DASK_WORKER_WAIT_S):
    """A client of the Dask scheduler at ``address`` with at least one worker.

    InputError (one line) if the scheduler cannot be reached, handshake included,
    within :data:`DASK_CONNECT_S`, or no worker joins it within ``wait_s`` seconds."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--dask needs the optional extra: python3 -m pip install "
                         "'isjc-cosim[dask]'", key="--dask") from None
    with quiet_dask():
        client = _client_within(Client, address, DASK_CONNECT_S)
        try:
            client.wait_for_workers(1, timeout=wait_s)
        except (OSError, TimeoutError):
            close_dask(client)
            raise InputError(f"no Dask worker joined the scheduler at {address} within "
                             f"{wait_s:g} s (start one with: dask worker {address}; "
                             "--dask-wait sets the wait)", key="--dask") from None
    return client


def close_dask(client) -> None:
    with quiet_dask():
        try:
            client.close(timeout=5)
        except Exception:   # a client of a lost scheduler may fail to close; nothing to keep
            pass


class quiet_dask:
    """Silence the Dask stack's loggers (see :data:`_DASK_LOGGERS`) inside the block."""

    def __enter__(self):
        import logging
        names = set(_DASK_LOGGERS) | {n for n in logging.root.manager.loggerDict
                                      if n.split(".")[0] in _DASK_LOGGERS}
        self._levels = []
        for name in sorted(names):     # children carry levels of their own (dask config)
            log = logging.getLogger(name)
            self._levels.append((log, log.level))
            log.setLevel(logging.CRITICAL + 1)
        return self

    def __exit__(self, *exc):
        for log, level in self._levels:
            log.setLevel(level)
        return False
