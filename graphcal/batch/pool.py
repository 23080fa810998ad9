"""The ``--jobs`` workers of a batch: a process pool on this machine that leaves no process behind.

- The start method is :func:`resolve_start_method`'s.
- Every worker ends with the batch, even a batch killed with SIGKILL, with
  any start method: a thread of the worker waits on a pipe whose other end
  only the batch holds (multiprocessing's parent sentinel) and ends the
  worker when it closes; on Linux the kernel also signals a worker when the
  process that forked it dies (``prctl(PR_SET_PDEATHSIG)``). A forkserver's
  workers are forked by the server, not by the batch, so for them only the
  pipe tells; the server and the resource tracker end by themselves once
  the workers, which hold their pipes, are gone.
- A worker that dies (the out-of-memory killer, a crash) breaks the pool:
  the datasets it left unfinished run once more, in a new pool. Those still
  unfinished when that pool breaks too are recorded as errors
  (``BrokenProcessPool``) whose earlier results in the output directory are
  kept (:attr:`~graphcal.batch.worker.SolveOutcome.keep_earlier`): a result
  that finished is never deleted because a worker died.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
import time
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Iterator, Mapping, Sequence

from threadpoolctl import threadpool_limits

from graphcal.batch.worker import DatasetEntry, Done, SolveOutcome, _worker_failure, solve_one

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.batch.interrupts import Interrupts
    from graphcal.batch.options import BatchOptions
    from graphcal.batch.runner import _Progress

#: Environment every worker process gets: one BLAS/OpenMP thread each, so
#: N workers on N cores do not compete with each other's BLAS threads
#: (the sequential runner limits this process the same way).
WORKER_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Modules a forkserver imports once, so that each worker it forks starts warm.
FORKSERVER_PRELOAD = ["graphcal.batch.pool", "graphcal.batch.worker", "graphcal.data.dataset",
                      "graphcal.estimation.solve", "graphcal.estimation.fit_report"]
#: Pools a batch runs at most: the first, and one more for the datasets a dead worker left unfinished.
POOL_RUNS = 2


def resolve_start_method(method: str = "auto") -> str:
    """The multiprocessing start method for ``--jobs`` workers.

    ``"auto"`` picks ``"fork"`` on Linux when this process runs a single
    Python thread (forking a multi-threaded process can deadlock the
    child), else ``"forkserver"`` where available, else ``"spawn"``. Fork
    is the fastest by far: the workers inherit the imported numpy, pandas,
    scipy and GTSAM, where spawn and forkserver pay about 0.6 s of imports
    (2-core development machine) before the first solve, which is a large
    part of a batch of small datasets. GTSAM itself is fork-safe (the wheel
    has no TBB thread pool). A forked worker would also inherit the
    parent's OpenBLAS thread count and, with N workers on N cores,
    oversubscribe the machine (measured: each solve 3-4x slower), so
    every worker limits BLAS to one thread (:func:`_init_worker`).
    Results do not depend on the method.
    """
    if method != "auto":
        return method
    available = multiprocessing.get_all_start_methods()
    if "fork" in available and sys.platform.startswith("linux") and threading.active_count() == 1:
        return "fork"
    return "forkserver" if "forkserver" in available else "spawn"


#: prctl(2) option: the signal the kernel sends a process when its parent dies (Linux).
PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """Ask the kernel to end this worker when the process that forked it dies (Linux; elsewhere nothing).

    That process is the batch for fork and spawn, the forkserver for
    forkserver; :func:`_watch_batch` covers every case, this one also
    reaches a worker whose Python code does not run (a long call into C
    that holds the GIL).
    """
    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def _watch_batch() -> None:
    """End this worker at once when the batch that started it is gone, however it ended.

    The batch holds the write end of a pipe whose read end is this
    process's parent sentinel (``multiprocessing.parent_process()``); no
    other process holds it with spawn and forkserver (with fork a later
    sibling inherits it, and that sibling ends the same way first). A
    daemon thread waits for its end to close: at once if the batch died
    before this worker got here.
    """
    parent = multiprocessing.parent_process()
    if parent is None:  # pragma: no cover - a pool worker always has one
        return
    sentinel = parent.sentinel

    def watch() -> None:
        multiprocessing.connection.wait([sentinel])
        os._exit(1)

    threading.Thread(target=watch, name="graphcal-batch-watch", daemon=True).start()


def _init_worker() -> None:
    """Worker initializer: end with the batch, one BLAS/OpenMP thread (N workers share N cores).

    A worker ignores SIGINT (a Ctrl-C in the terminal reaches every process
    of the group: the parent stops the batch and kills its workers) and dies
    on SIGTERM, whatever handlers it inherited from the parent by fork.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    _watch_batch()
    threadpool_limits(1)


@contextlib.contextmanager
def _environment(values: Mapping[str, str]) -> Iterator[None]:
    """Set environment variables for the processes started inside the block, then restore them.

    BLAS libraries read their thread count when they load, before any
    worker initializer could run, so the variables must be in the
    environment the worker inherits.
    """
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


#: Seconds between two looks at the worker pool's futures (and at a signal noted meanwhile).
POLL_INTERVAL = 0.05


def run_processes(entries: Sequence[DatasetEntry], options: BatchOptions, done: Done, progress: _Progress,
                  interrupts: Interrupts | None = None) -> str:
    """Solve ``entries`` in worker processes, calling ``done`` with each outcome; return the runner's description.

    A pool broken by a dead worker is replaced once for the datasets it
    left unfinished (the start method resolved again: a fork is not safe
    once this process runs threads); what the second pool leaves
    unfinished is recorded by :func:`_lost_with_worker`.
    """
    workers = min(options.jobs, len(entries))
    methods: list[str] = []
    deaths: list[str] = []
    remaining = list(entries)
    if interrupts is not None:  # from here a signal is only noted, and the wait loop raises it
        interrupts.polled = True
    try:
        while remaining and len(methods) < POOL_RUNS:
            if interrupts is not None:
                interrupts.check()
            methods.append(resolve_start_method(options.start_method))
            remaining, died = _run_pool(remaining, methods[-1], min(workers, len(remaining)), options, done, progress,
                                        interrupts)
            deaths.append(died)
        for e in remaining:
            done(e.index, _lost_with_worker(e.dataset, deaths))
    finally:
        if interrupts is not None:
            interrupts.polled = False
    runner = f"{workers} processes ({methods[0]})"
    if len(methods) > 1:
        runner += f"; restarted once after a worker died ({deaths[0]})"
        if methods[1] != methods[0]:
            runner += f", with {methods[1]}"
    return runner


def _lost_with_worker(dataset: str, deaths: Sequence[str]) -> SolveOutcome:
    """The outcome of a dataset that two pools in turn left unfinished, each broken by a worker's death."""
    message = (f"not solved: a worker process died in the batch's pool ({deaths[0]}) and again in the pool restarted "
               f"for the unfinished datasets ({deaths[-1]}); any earlier result of this dataset is kept")
    return SolveOutcome(dataset, "error", message, error_type=BrokenProcessPool.__name__, error=message,
                        keep_earlier=True)


def _run_pool(entries: Sequence[DatasetEntry], method: str, workers: int, options: BatchOptions, done: Done,
              progress: _Progress, interrupts: Interrupts | None) -> tuple[list[DatasetEntry], str]:
    """One pool over ``entries``: ``done`` for each that finished; returns the unfinished ones if a worker died.

    Returns
    -------
    (unfinished, deaths): the entries whose futures the broken pool failed,
    in input order, and how its dead workers ended (empty when none died).
    """
    context = multiprocessing.get_context(method)
    if method == "forkserver":
        context.set_forkserver_preload(FORKSERVER_PRELOAD)
    futures: dict[cf.Future, DatasetEntry] = {}
    unfinished: list[DatasetEntry] = []
    with _environment(WORKER_ENVIRONMENT):
        pool = cf.ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker)
        processes: dict[int, multiprocessing.process.BaseProcess] = {}
        try:
            # Every worker is started by the first submits, before any thread of ours (the progress bar) exists.
            for k, e in enumerate(entries):
                try:
                    futures[pool.submit(solve_one, e.dataset, options.solve, options.exclude_outliers)] = e
                except BrokenProcessPool:  # a worker died already: the rest is unfinished too
                    unfinished += entries[k:]
                    break
                processes.update(getattr(pool, "_processes", None) or {})
            progress.start()
            pending = set(futures)
            while pending:
                finished, pending = cf.wait(pending, timeout=POLL_INTERVAL, return_when=cf.FIRST_COMPLETED)
                for fut in sorted(finished, key=lambda f: futures[f].index):
                    e = futures[fut]
                    try:
                        outcome = fut.result()
                    except BrokenProcessPool:  # this dataset's solve did not finish
                        unfinished.append(e)
                        continue
                    except Exception as exc:  # noqa: BLE001 - e.g. a result that cannot be unpickled: record, carry on
                        outcome = _worker_failure(e.dataset, exc)
                    done(e.index, outcome)
                if interrupts is not None:
                    interrupts.check()
        except BaseException as exc:
            _stop_workers(pool)
            if isinstance(exc, KeyboardInterrupt):  # keep what came back before the workers were killed
                for fut, e in futures.items():
                    if fut.done() and not fut.cancelled() and fut.exception() is None:
                        done(e.index, fut.result())
            raise
        deaths = ""
        if unfinished:
            manager = getattr(pool, "_executor_manager_thread", None)
            if manager is not None:  # it ends the other workers (SIGTERM) and reaps them all
                manager.join(timeout=WORKER_EXIT_TIMEOUT)
            deaths = _deaths(processes.values())
            _stop_workers(pool)
        pool.shutdown(wait=True)
    return sorted(unfinished, key=lambda e: e.index), deaths


def _deaths(processes) -> str:
    """How the workers of a broken pool that died by themselves ended ("killed by SIGKILL", "exit code 1").

    The pool ends the other workers with SIGTERM; a worker still unreaped
    is not counted.
    """
    how = []
    for process in processes:
        code = process.exitcode
        if code is None or code == 0 or code == -signal.SIGTERM:  # alive, done, or ended by the broken pool
            continue
        how.append(f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit code {code}")
    return ", ".join(sorted(set(how))) or "ended abruptly"


#: Seconds to wait for killed workers to be gone.
WORKER_EXIT_TIMEOUT = 5.0


def _stop_workers(pool: cf.ProcessPoolExecutor) -> None:
    """Kill the pool's workers now (SIGKILL: no solve is waited for) and wait until they are gone.

    ``ProcessPoolExecutor`` can kill its workers only from Python 3.14
    (``kill_workers``); before, ``shutdown`` waits for the running tasks,
    so the processes are taken from the pool (``_processes``).
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        with contextlib.suppress(Exception):  # already gone
            process.kill()
    pool.shutdown(wait=False, cancel_futures=True)
    sentinels = []
    for process in processes:
        with contextlib.suppress(ValueError):  # closed
            sentinels.append(process.sentinel)
    deadline = time.monotonic() + WORKER_EXIT_TIMEOUT
    while sentinels and time.monotonic() < deadline:
        ready = multiprocessing.connection.wait(sentinels, timeout=max(deadline - time.monotonic(), 0.0))
        sentinels = [s for s in sentinels if s not in ready]
