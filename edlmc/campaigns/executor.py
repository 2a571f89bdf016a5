"""Where a campaign's chunks run: in-process, a local dask cluster or an existing scheduler.

:func:`open_executor` is entered by :func:`edlmc.run_campaign` *before* the output directory
is created, so that a cluster that cannot start or a scheduler that cannot be reached is one
:class:`~edlmc.config.ConfigError` and writes nothing:

* ``scheduler=ADDRESS``: the address is checked (``tcp://HOST:PORT`` or ``tls://HOST:PORT``),
  the scheduler must answer an ``identity`` request within ``connect_timeout`` seconds (a
  closed port, a peer that never answers), then a client connects and waits for a worker.
* ``workers=N``: a ``LocalCluster`` of N single-threaded worker processes (nannies, which
  restart a worker process that dies). The workers ignore SIGINT (started with it ignored,
  and :mod:`._dask_worker` preloaded, also into a restarted one), so Ctrl-C to the process
  group stops the campaign process alone, which shuts its workers down quietly. When the call
  comes from the top level of a script outside ``if __name__ == "__main__":``, the script's
  path is hidden from multiprocessing while the cluster lives (spawn would re-run the script
  in every worker, which would try to start a campaign of its own).
"""

from __future__ import annotations

import ast
import asyncio
import concurrent.futures
import contextlib
import logging
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from types import FrameType
from typing import Any

from ..config import ConfigError

#: Default longest wait for a scheduler to answer [s] (``--connect-timeout``).
CONNECT_TIMEOUT_S = 10.0

#: Longest wait for a first dask worker [s].
WORKER_WAIT_S = 300.0

_OPTIONS = "<options>"


class Executor:
    """An opened place to run chunks: ``client`` is None for in-process (``workers=0``)."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 connect_timeout: float = CONNECT_TIMEOUT_S):
        self.workers = workers
        self.scheduler = scheduler
        self.connect_timeout = float(connect_timeout)
        self.client: Any = None
        self._cluster: Any = None
        self._stack = contextlib.ExitStack()

    @property
    def in_process(self) -> bool:
        return self.scheduler is None and self.workers == 0

    @property
    def n_workers(self) -> int:
        """Chunks that run at once: 1 in-process, the local cluster's worker processes, or
        the threads an existing scheduler's workers have now (at least 1)."""
        if self.in_process:
            return 1
        if self.scheduler is None:
            from .runner import default_workers

            return default_workers() if self.workers is None else max(1, int(self.workers))
        with contextlib.suppress(Exception):
            info = self.client.scheduler_info().get("workers", {})
            return max(1, sum(int(w.get("nthreads", 1)) for w in info.values()))
        return 1

    def open(self) -> Executor:
        if self.in_process or self.client is not None:
            return self
        if self.scheduler is not None:
            self.client = connect(self.scheduler, self.connect_timeout)
        else:
            # for the cluster's lifetime: a nanny restarting a dead worker spawns it again
            self._stack.enter_context(_main_script_hidden(unguarded_main_call()))
            try:
                self._cluster, self.client = start_local_cluster(self.workers)
            except BaseException:
                self._stack.close()
                raise
        return self

    def close(self) -> None:
        """Disconnect; a local cluster is closed without log lines from its processes (the
        results are in: a worker's heartbeat meeting the closed scheduler is not news)."""
        client, cluster, self.client, self._cluster = self.client, self._cluster, None, None
        with contextlib.ExitStack() as quiet:
            if cluster is not None:
                quiet.enter_context(_quiet_distributed())
                _quiet_workers(client)
            with contextlib.suppress(Exception):
                if client is not None:
                    client.close()
            with contextlib.suppress(Exception):
                if cluster is not None:
                    cluster.close()
        self._stack.close()

    def __enter__(self) -> Executor:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()


#: How long closing a local cluster waits for its workers to take :func:`quiet_shutdown` [s]
#: (a live worker answers in milliseconds; a hung one is not waited for).
QUIET_WAIT_S = 2.0


def _quiet_workers(client: Any) -> None:
    """Run :func:`edlmc.campaigns._dask_worker.quiet_shutdown` in every worker, waiting at
    most :data:`QUIET_WAIT_S`; a failure changes nothing but the log lines."""
    from ._dask_worker import quiet_shutdown

    def run() -> None:
        with contextlib.suppress(Exception):
            client.run(quiet_shutdown)

    t = threading.Thread(target=run, name="edlmc-quiet-workers", daemon=True)
    t.start()
    t.join(QUIET_WAIT_S)


def open_executor(workers: int | None = None, scheduler: str | None = None,
                  connect_timeout: float | None = None) -> Executor:
    """An :class:`Executor` (a context manager: entering it connects or starts the cluster)."""
    if connect_timeout is not None and not connect_timeout > 0:
        raise ConfigError(_OPTIONS, "connect_timeout",
                          f"{connect_timeout} is out of range; allowed > 0 seconds")
    return Executor(workers, scheduler,
                    CONNECT_TIMEOUT_S if connect_timeout is None else connect_timeout)


# --------------------------------------------------------------------------------------
# An existing scheduler
# --------------------------------------------------------------------------------------

def check_address(address: str) -> str:
    """``address`` if it is ``tcp://HOST:PORT`` / ``tls://HOST:PORT`` (``HOST:PORT`` means
    tcp), else a ConfigError. A port is required, so that nothing is looked up for a typo."""
    from distributed.comm import parse_address, parse_host_port

    bad = ConfigError(_OPTIONS, "scheduler", f"{address!r} is not a scheduler address; "
                      "allowed: tcp://HOST:PORT or tls://HOST:PORT, e.g. tcp://127.0.0.1:8786")
    try:
        scheme, loc = parse_address(str(address))
        host, port = parse_host_port(loc)
    except (ValueError, TypeError):
        raise bad from None
    if scheme not in ("tcp", "tls") or not host or not 0 < int(port) < 65536:
        raise bad
    return f"{scheme}://{loc}"


async def _identity(address: str, timeout: float) -> Any:
    from distributed.comm import connect as comm_connect

    comm = await comm_connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _ask_identity(address: str, timeout: float) -> Any:
    """The scheduler's identity reply, bounded by ``timeout`` in all (connect, handshake and
    answer); run on a fresh event loop in a helper thread (the caller may be in a loop)."""
    with concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="edlmc-connect") as pool:
        return pool.submit(asyncio.run,
                           asyncio.wait_for(_identity(address, timeout), timeout)).result()


def connect(address: str, timeout: float) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address`` with at least one worker."""
    from distributed import Client

    address = check_address(address)
    where = f"cannot use the dask scheduler at {address}"
    with _quiet_distributed():
        try:
            reply = _ask_identity(address, timeout)
        except TimeoutError:
            raise ConfigError(_OPTIONS, "scheduler", f"{where}: no answer within {timeout:g} s "
                              "(--connect-timeout)") from None
        except OSError as exc:
            raise ConfigError(_OPTIONS, "scheduler", f"{where}: {_one_line(exc)}") from None
        if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
            raise ConfigError(_OPTIONS, "scheduler", f"{where}: the peer is not a dask "
                              "scheduler")
        try:
            client = Client(address, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(_OPTIONS, "scheduler", f"{where}: {_one_line(exc)}") from None
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except TimeoutError:
        client.close()
        raise ConfigError(_OPTIONS, "scheduler", f"no worker joined the dask scheduler at "
                          f"{address} within {WORKER_WAIT_S:g} s") from None
    return client


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """No distributed log lines on stderr while connecting (a failure is one ConfigError) or
    while a local cluster closes."""
    log = logging.getLogger("distributed")
    old = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(old)


# --------------------------------------------------------------------------------------
# A local cluster
# --------------------------------------------------------------------------------------

#: What the worker processes get from the nanny's default environment, changed: dask sets
#: ``MALLOC_TRIM_THRESHOLD_=65536`` so glibc returns freed memory at once, which also turns off
#: glibc's adaptive mmap threshold: every numpy temporary above 128 kB (a state array of a
#: 2,500-lane chunk is ~0.5 MB) is then mmap'd, page-faulted and unmapped again, and a chunk
#: flew 1.7x slower in a worker than in-process (measured: 24.2 s against 14.1 s for the same
#: 2,508 cases, MALLOC_TRIM_THRESHOLD_ set or not). Unset (None: the nanny's own way to drop a
#: default), glibc's defaults apply; the peak memory is measured in ``make bench``.
WORKER_ENVIRON: dict[str, Any] = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_":
                                  None}

#: The local cluster's own housekeeping, made rarer. A worker runs its chunk in one thread and
#: its event loop in another; whatever the loop does takes the GIL from the chunk. With dask's
#: defaults the loop of a worker used 1.61 s of CPU during an 18 s chunk (8.9 %; measured per
#: thread from ``/proc/self/task``), and the campaign process's loop (scheduler and nannies)
#: 3.0 s during a 10,000-case campaign, on the same two cores as the workers:
#:
#: * the statistical profiler, which samples the chunk's stack every 10 ms for the
#:   dashboard's profile page (~1.1 s of the 1.61): off;
#: * the event loop's blocked-loop watchdog tick, every 20 ms (~0.26 s): every 1 s (it still
#:   warns of a loop blocked for ``distributed.admin.tick.limit``, 3 s);
#: * the system monitor (CPU, memory and network plots of the dashboard), every 0.5 s, and
#:   the memory monitor (the spill, pause and restart thresholds), every 0.1 s (~0.2 s
#:   together): every 5 s and 1 s. A chunk's memory grows over tens of seconds, so a check a
#:   second still acts in time.
#:
#: With them the worker's loop used 0.08 s during the same chunk, and the campaign process's
#: 0.6 s. Nothing here touches what a chunk computes.
CLUSTER_CONFIG: dict[str, Any] = {"distributed.worker.profile.enabled": False,
                                  "distributed.admin.tick.interval": "1s",
                                  "distributed.admin.system-monitor.interval": "5s",
                                  "distributed.worker.memory.monitor-interval": "1s"}


def start_local_cluster(workers: int | None) -> tuple[Any, Any]:
    """``(LocalCluster, Client)`` of ``workers`` single-threaded worker processes (default:
    one per core) that ignore SIGINT, with glibc's default allocator settings
    (:data:`WORKER_ENVIRON`) and rarer housekeeping (:data:`CLUSTER_CONFIG`)."""
    import dask
    from distributed import Client, LocalCluster

    from .runner import default_workers

    n = default_workers() if workers is None else int(workers)
    cluster = None
    try:
        # the scheduler, nannies and client read the settings when they are built; each
        # nanny hands them to its worker process (and to a restarted one)
        with _sigint_ignored(), dask.config.set({**WORKER_ENVIRON, **CLUSTER_CONFIG}):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR,
                                   preload=["edlmc.campaigns._dask_worker"])
            client = Client(cluster)
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except Exception as exc:  # noqa: BLE001 - any start failure is one line
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()
        raise ConfigError(_OPTIONS, "workers", f"cannot start {n} local dask worker "
                          f"processes: {_one_line(exc)}") from None
    return cluster, client


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the worker processes are started: they inherit SIG_IGN (a Python
    process keeps an ignored SIGINT ignored) until the preload ignores it for good. Only in
    the main thread; a Ctrl-C in these seconds is lost."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def unguarded_main_call() -> bool:
    """True when this call runs in the top-level code of a script (``python script.py``)
    outside ``if __name__ == "__main__":``; multiprocessing's spawn re-runs such a script in
    every child process it starts."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or path is None or getattr(main, "__spec__", None) is not None:
        return False
    frame: FrameType | None = sys._getframe()
    while frame is not None and not (frame.f_code.co_name == "<module>"
                                     and frame.f_globals is vars(main)):
        frame = frame.f_back
    if frame is None:
        return False
    try:
        tree = ast.parse(Path(path).read_text(encoding="utf-8"))
    except (OSError, SyntaxError, UnicodeDecodeError, ValueError):
        return True
    line = frame.f_lineno
    return not any(_is_main_guard(node) and node.lineno <= line <= (node.end_lineno or line)
                   for node in tree.body)


def _is_main_guard(node: ast.stmt) -> bool:
    if not isinstance(node, ast.If) or not isinstance(node.test, ast.Compare):
        return False
    parts = [node.test.left, *node.test.comparators]
    names = {p.id for p in parts if isinstance(p, ast.Name)}
    consts = {p.value for p in parts if isinstance(p, ast.Constant)}
    return (names == {"__name__"} and consts == {"__main__"}
            and all(isinstance(op, ast.Eq) for op in node.test.ops))


@contextlib.contextmanager
def _main_script_hidden(hide: bool) -> Iterator[None]:
    """``__main__.__file__`` removed (multiprocessing then does not re-run the script in the
    worker processes it spawns); restored on exit."""
    main = sys.modules.get("__main__")
    if not hide or main is None or not hasattr(main, "__file__"):
        yield
        return
    path = main.__file__
    del main.__file__
    try:
        yield
    finally:
        main.__file__ = path


__all__ = ["CONNECT_TIMEOUT_S", "Executor", "check_address", "connect", "open_executor",
           "start_local_cluster", "unguarded_main_call"]
