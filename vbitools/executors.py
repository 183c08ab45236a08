"""Executors: where the runs of a parameter study are computed.

One interface, :class:`Executor`, with three implementations:

:class:`SerialExecutor`
    every call in this process, one after the other (debugging, tests);
:class:`ProcessExecutor`
    a pool of local worker processes (the default of ``vbitools study``);
:class:`DaskExecutor`
    an existing Dask distributed cluster, reached through its scheduler
    address (``tcp://HOST:PORT``); needs the ``distributed`` extra.

An executor calls one function on many independent items and yields each
result as soon as it is ready, in completion order, with the index of its
item: the caller (:func:`vbitools.studies.study.run_study`) writes every result
the moment it arrives, so nothing that finished is lost when the study is
stopped.

Threads of the linear-algebra library
-------------------------------------
A study is many small matrix problems (tens of states). A multi-threaded BLAS
gains nothing on them, and several processes each starting one BLAS thread per
core on the same cores slow each other down (the paper's simulation: 0.10 s
with one thread, 0.45 s with the default thread count beside one busy
process). The worker processes therefore run with one BLAS/OpenMP thread:
:class:`ProcessExecutor` starts them with the variables of
:data:`SINGLE_THREAD_ENVIRONMENT` set (the libraries read them when they
load, so they must be in place before the worker imports numpy), and Dask's
nanny sets the same variables for the workers it starts (its configuration
key ``distributed.nanny.pre-spawn-environ``).
"""

from __future__ import annotations

import abc
import contextlib
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from vbitools import __version__
from vbitools.errors import MismatchError, ParameterError, VbitoolsError

__all__ = [
    "Executor",
    "SerialExecutor",
    "ProcessExecutor",
    "DaskExecutor",
    "TaskLost",
    "WorkerLostError",
    "SINGLE_THREAD_ENVIRONMENT",
    "default_workers",
]

#: Environment variables that limit BLAS / OpenMP libraries to one thread per process.
SINGLE_THREAD_ENVIRONMENT = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
}


@dataclass(frozen=True)
class TaskLost:
    """The result of a call that did not return: the engine lost it, or it raised.

    For example a Dask task whose workers kept dying (``KilledWorker``), or a
    result that could not be pickled. (The study's run function catches its
    own errors, so for a study this means the execution engine failed.)

    Attributes
    ----------
    message : str
        One line: the engine's error type and message.
    """

    message: str


class WorkerLostError(RuntimeError):
    """A local worker process died (killed, out of memory); the pool cannot go on."""


def default_workers() -> int:
    """The number of CPUs this process may use (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


class Executor(abc.ABC):
    """Calls a function on many items and yields the results as they finish.

    Use as a context manager (``with ProcessExecutor(workers=2) as pool:``)
    so its processes or its connection are released.
    """

    #: A short description for messages, e.g. ``"2 local worker processes"``.
    description: str = ""

    @abc.abstractmethod
    def imap_unordered(self, function: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, function(items[index]))`` for every item, in completion order.

        Parameters
        ----------
        function : callable
            A module-level function (it is pickled by reference for other
            processes); it should catch its own errors and return them.
        items : sequence
            Picklable arguments, one call each.

        Yields
        ------
        tuple
            ``(index, result)``; ``result`` is a :class:`TaskLost` when the
            engine lost the call or the call raised.
        """

    def close(self) -> None:
        """Release processes or connections (default: nothing to release)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


class SerialExecutor(Executor):
    """Every call in this process, in order (no parallelism, nothing to start)."""

    description = "this process"

    def imap_unordered(self, function: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, function(items[index]))`` in item order.

        Parameters
        ----------
        function : callable
            Called once per item.
        items : sequence
            The arguments.
        """
        for index, item in enumerate(items):
            yield index, function(item)


class ProcessExecutor(Executor):
    """A pool of local worker processes with single-threaded BLAS.

    The workers are started with the ``spawn`` method (a fresh interpreter:
    a forked child would inherit the parent's already loaded BLAS and its
    threads) and the variables of :data:`SINGLE_THREAD_ENVIRONMENT`; they
    start when the first items are submitted.

    Parameters
    ----------
    workers : int, optional
        Number of worker processes (default: :func:`default_workers`).
    """

    def __init__(self, *, workers: int | None = None):
        if workers is None:
            workers = default_workers()
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ParameterError(f"workers must be a positive integer (processes), got {workers!r}")
        self.workers = workers
        self.description = f"{workers} local worker process{'es' if workers > 1 else ''}"
        self._pool = None

    def imap_unordered(self, function: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, function(items[index]))`` as each worker finishes.

        Parameters
        ----------
        function : callable
            A module-level function.
        items : sequence
            Picklable arguments.

        Raises
        ------
        WorkerLostError
            A worker process died; the results yielded before stay valid.
        """
        import multiprocessing
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        if not items:
            return
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=min(self.workers, len(items)),
                                             mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_start_worker,
                                             initargs=(os.getpid(), _spawns_from_main_thread()))
        # With "spawn" the pool starts its processes inside submit(); the variables
        # are set in this process only while they start (the children copy them).
        with _environment(SINGLE_THREAD_ENVIRONMENT):
            pending = {self._pool.submit(function, item): index for index, item in enumerate(items)}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    index = pending.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        raise WorkerLostError("a worker process died (killed or out of memory); "
                                              "the finished runs are saved") from None
                    except Exception as error:  # raised outside the function's own handling (pickling, ...)
                        message = " ".join(str(error).split())
                        result = TaskLost(f"{type(error).__name__}: {message}" if message else type(error).__name__)
                    yield index, result
        finally:
            if pending:  # stopped early (error, interrupt, generator closed)
                for future in pending:
                    future.cancel()

    def close(self) -> None:
        """Stop the worker processes (a queued call is cancelled, a running one finishes)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor(Executor):
    """An existing Dask distributed cluster, through its scheduler.

    Every item is one task; results come back as they finish. The workers
    must be able to import vbitools (install it where they run). Start the
    workers with one thread each (``dask worker ADDRESS --nthreads 1``): a
    run holds the interpreter lock most of the time, so threads of one
    worker would wait for each other.

    Parameters
    ----------
    scheduler : str or distributed.Client
        Scheduler address, e.g. ``"tcp://10.0.0.5:8786"``, or a connected
        client (which :meth:`close` then leaves open).
    timeout : float
        Seconds to wait for the scheduler when connecting.
    max_in_flight : int, optional
        Tasks submitted at a time: the next item is submitted when one
        finishes, so a million items never sit in the scheduler (and their
        futures in this process) at once. Default four per worker thread,
        at least 64.
    """

    def __init__(self, scheduler, *, timeout: float = 30.0, max_in_flight: int | None = None):
        if max_in_flight is not None and (isinstance(max_in_flight, bool) or not isinstance(max_in_flight, int)
                                          or max_in_flight < 1):
            raise ParameterError(f"max_in_flight must be a positive number of tasks, got {max_in_flight!r}")
        self.max_in_flight = max_in_flight
        try:
            from distributed import Client
        except ImportError:
            raise VbitoolsError("--scheduler needs Dask distributed: pip install 'vbitools[distributed]' "
                                "(or pip install 'dask[distributed]')") from None
        if isinstance(scheduler, Client):
            self._client, self._own_client = scheduler, False
        else:
            address = str(scheduler)
            if "://" not in address and ":" not in address:
                raise ParameterError(f"scheduler address must look like tcp://HOST:PORT, got {address!r}")
            try:
                self._client = Client(address, timeout=timeout, set_as_default=False)
            except (OSError, TimeoutError) as error:
                raise OSError(f"cannot reach the Dask scheduler at {address}: "
                              f"{str(error).splitlines()[0] if str(error) else type(error).__name__}") from None
            self._own_client = True
        _check_worker_versions(self._client)
        workers = len(self._client.scheduler_info().get("workers", {}))
        self.description = f"Dask scheduler {self._client.scheduler.address} ({workers} workers)"

    def imap_unordered(self, function: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, function(items[index]))`` as each task finishes on the cluster.

        Parameters
        ----------
        function : callable
            A module-level function importable on the workers.
        items : sequence
            Picklable arguments.
        """
        from distributed import as_completed

        if not items:
            return
        prefix = f"vbitools-run-{uuid.uuid4().hex[:12]}"
        window = self.max_in_flight or max(64, 4 * sum(self._client.nthreads().values()))
        pending = as_completed(loop=self._client.loop)
        in_flight: dict[str, tuple[int, Any]] = {}      # key -> (index, future)
        submitted = 0

        def submit_next() -> None:
            nonlocal submitted
            future = self._client.submit(function, items[submitted], key=f"{prefix}-{submitted}", pure=False)
            in_flight[future.key] = (submitted, future)
            pending.add(future)
            submitted += 1

        while submitted < len(items) and len(in_flight) < window:
            submit_next()
        try:
            for future in pending:
                index, _ = in_flight.pop(future.key)
                if future.status == "finished":
                    result = future.result()
                else:  # "error" (e.g. KilledWorker) or "cancelled" (e.g. the scheduler restarted)
                    try:
                        error = future.exception()
                    except BaseException as raised:  # a cancelled future raises instead of returning
                        error = raised
                    message = " ".join(str(error).split())
                    result = TaskLost(f"{type(error).__name__}: {message}" if message else type(error).__name__)
                future.release()
                if submitted < len(items):
                    submit_next()
                yield index, result
        finally:
            left = [future for _, future in in_flight.values()]
            if left:
                self._client.cancel(left)
            in_flight.clear()

    def close(self) -> None:
        """Close the connection to the scheduler if this executor opened it."""
        if self._own_client:
            self._client.close()
            self._own_client = False


def _worker_version() -> str:
    """The vbitools version importable where this runs (called on every Dask worker)."""

    return __version__


def _check_worker_versions(client) -> None:
    """Refuse a cluster whose workers cannot import vbitools or run another version of it.

    Otherwise every task would fail (``ModuleNotFoundError`` when a worker
    unpickles the run function) or, worse, give rows of another version.
    Workers that join later are not checked.
    """
    local = _worker_version()
    try:
        versions = client.run(_worker_version)
    except Exception as error:  # raised on a worker: vbitools missing or broken there
        message = " ".join(str(error).split()) or type(error).__name__
        raise MismatchError(f"the Dask workers cannot run vbitools ({type(error).__name__}: {message}); "
                            f"install vbitools {local} where the workers run") from None
    others = sorted({str(version) for version in versions.values() if version != local})
    if others:
        raise MismatchError(f"Dask workers run vbitools {', '.join(others)}, this process {local}: "
                            f"install the same version on every worker")


def _start_worker(parent: int, kernel: bool = True) -> None:
    """Prepare a local worker process: Ctrl-C left to the parent, and death with the parent.

    Ctrl-C (SIGINT, sent to the whole terminal group) is ignored: the parent
    stops submitting, lets the running calls finish and shuts the pool down;
    without this every idle worker would print a traceback.

    A worker must not outlive its parent. When the parent is killed
    (``kill -9``, out of memory) it cannot shut the pool down, and an idle
    worker would wait on the pool's queue for good: every worker holds both
    ends of that pipe, so it never sees the end of the file. On Linux the
    kernel kills the worker with the parent (``PR_SET_PDEATHSIG``, used only
    when the pool is started from the main thread: the kernel ties it to the
    starting thread, not to the process); on every system a watchdog thread
    also ends the worker within :data:`PARENT_CHECK_INTERVAL` seconds of the
    parent's death (the worker is then adopted by another process, so its
    parent process id changes).

    Parameters
    ----------
    parent : int
        Process id of the process that started the pool.
    kernel : bool
        Also ask the kernel (Linux) to kill the worker with its parent.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent, kernel=kernel)


#: Seconds between two checks of a local worker process that its parent is alive.
PARENT_CHECK_INTERVAL = 0.5


def _spawns_from_main_thread() -> bool:
    """Whether the pool's processes are started by the main thread (which lives as long as the process)."""
    return threading.current_thread() is threading.main_thread()


def _die_with_parent(parent: int, *, kernel: bool = True) -> None:
    """End this process when the process ``parent`` ends (see :func:`_start_worker`)."""
    if os.getppid() != parent:  # the parent died before this worker got here
        os._exit(1)
    if kernel and sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):  # no libc, no prctl: the watchdog below still works
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
            if os.getppid() != parent:  # the parent died between the first check and prctl
                os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(PARENT_CHECK_INTERVAL)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="vbitools-parent-watchdog", daemon=True).start()


@contextlib.contextmanager
def _environment(variables: dict[str, str]):
    """Set environment variables for the duration of the block, then restore the old values."""
    saved = {name: os.environ.get(name) for name in variables}
    os.environ.update(variables)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
