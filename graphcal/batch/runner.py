"""Batch calibration: many datasets, one machine or a Dask cluster.

``graphcal batch DATASET... --out DIR`` solves every dataset (paths, globs
or bundled names) with the same :class:`~graphcal.graph.SolveOptions` and
writes, in ``DIR``:

- ``<name>.json``: the result contract (``CalibrationResult.to_json()``),
- ``<name>.md``: the Markdown report (``report(fmt="markdown")``),
- ``summary.csv`` and ``summary.parquet``: one row per dataset, in input
  order, failed ones included (see :data:`SUMMARY_COLUMNS`).

``<name>`` is the dataset directory's name; a name that occurs more than
once gets ``-2``, ``-3``, ... in input order. Every file is written
atomically (:func:`graphcal.io.atomic_write`).

Where the solves run (:class:`BatchOptions`):

- ``jobs=1``, no scheduler: one after the other in this process;
- ``jobs=N``: a :class:`concurrent.futures.ProcessPoolExecutor` of N worker
  processes on this machine (start method: see :func:`resolve_start_method`);
- ``scheduler=ADDRESS``: the tasks go to an existing Dask distributed
  cluster through ``dask.distributed.Client(ADDRESS)``. The workers need
  graphcal installed and must see the dataset paths (a shared file
  system); the results come back to this process, which writes ``DIR``.

Each task is :func:`solve_one`, a pure function of the dataset and the
options, so the results are the same, bit for bit, whichever way the batch
ran and in whatever order the tasks finished: the output is ordered by the
input, never by completion. Dataset paths are made absolute before the
batch starts (the workers may run elsewhere), so ``dataset_path`` in each
result is absolute.

A dataset that fails, with a :class:`~graphcal.errors.GraphcalError` (a
malformed file, a rank-deficient problem) or with any other exception, is
recorded with its error type and one-line message and the batch carries on.
"Failed" here means the same as ``graphcal solve`` exiting non-zero: an
error, a rank-deficient problem (no result file, as with ``graphcal
solve``), or a solve that did not converge (its result and report are
written, status ``max-iterations`` or ``stalled``). :func:`cmd_batch`
returns 0 when every dataset converged and 1 otherwise, after writing
everything.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import glob
import io
import json
import math
import multiprocessing
import os
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import pandas as pd

from graphcal.batch.options import START_METHODS, BatchOptions
from graphcal.errors import GraphcalError
from graphcal.estimation.options import SolveOptions
from graphcal.io import atomic_write

#: The summary's leading columns, then ``<parameter>_deviation`` (estimate -
#: nominal) and ``<parameter>_std`` for every robot parameter (m or rad; 0
#: for fixed ones). ``dataset`` is the output name, ``path`` the dataset as
#: solved; ``poses`` the poses used; ``residual_rms``, ``rod_length`` and
#: ``rod_length_std`` in m; ``status`` the solver's (``converged``,
#: ``max-iterations``, ``stalled``, ``rank-deficient``) or ``error``;
#: ``error_type`` the exception's class name for errors, else empty;
#: ``message`` the solver's message or the error's one line.
SUMMARY_COLUMNS = (
    "dataset", "path", "robot", "poses", "status", "error_type", "message", "iterations",
    "residual_rms", "condition_number", "rod_length", "rod_length_std",
)
#: Environment every worker process gets: one BLAS/OpenMP thread each, so
#: N workers on N cores do not compete with each other's BLAS threads
#: (the sequential runner limits this process the same way).
WORKER_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Characters that make a DATASET argument a glob pattern.
GLOB_CHARACTERS = "*?["
#: Modules a forkserver imports once, so that each worker it forks starts warm.
FORKSERVER_PRELOAD = ["graphcal.batch.runner", "graphcal.data.dataset", "graphcal.estimation.solve", "graphcal.estimation.fit_report"]




@dataclass(frozen=True, eq=False)
class SolveOutcome:
    """What one dataset's solve produced, as it comes back from a worker.

    ``result`` is the result JSON dict and ``report`` the Markdown report,
    both None when the solve raised or was rank-deficient. ``error_type``
    and ``error`` (one line) describe an exception; ``status`` and
    ``message`` the solver's verdict, or ``"error"`` and the error message.
    ``seconds`` is the wall time of load + solve + JSON + report, s.
    """

    dataset: str
    status: str
    message: str
    result: Mapping[str, Any] | None = None
    report: str | None = None
    error_type: str | None = None
    error: str | None = None
    traceback: str | None = None
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        """True when the solve converged (what makes ``graphcal solve`` exit 0)."""
        return self.status == "converged"


@dataclass(frozen=True, eq=False)
class DatasetEntry:
    """One dataset of a batch: input position, what to load, output name."""

    index: int
    dataset: str
    name: str


@dataclass(frozen=True, eq=False)
class BatchResult:
    """A finished batch: the outcomes in input order and the summary table."""

    entries: tuple[DatasetEntry, ...]
    outcomes: tuple[SolveOutcome, ...]
    summary: pd.DataFrame
    out_dir: Path
    seconds: float
    skipped: tuple[str, ...] = field(default=())
    runner: str = ""

    @property
    def n_failed(self) -> int:
        return sum(not o.ok for o in self.outcomes)

    @property
    def exit_code(self) -> int:
        """0 when every dataset converged, 1 otherwise."""
        return 0 if self.n_failed == 0 else 1


# ------------------------------------------------------------------ worker
def one_line(exc: BaseException) -> str:
    """The first non-empty line of an exception's message (or its type when it has none)."""
    for line in str(exc).splitlines():
        if line.strip():
            return line.strip()
    return type(exc).__name__


def solve_one(dataset: str, options: SolveOptions = SolveOptions(), exclude_outliers: bool = False) -> SolveOutcome:
    """Load and solve one dataset; never raises for a dataset's own problems.

    Parameters
    ----------
    dataset : dataset directory or bundled dataset name.
    options : solve options.
    exclude_outliers : refit without the poses beyond 3 sigma, as
        ``graphcal solve --exclude-outliers`` does.

    Returns
    -------
    SolveOutcome with the result JSON dict and Markdown report, or the
    error's type and one-line message. A rank-deficient problem gives
    status ``"rank-deficient"`` and no result, as ``graphcal solve``
    writes no result file for it.
    """
    from graphcal.data.dataset import load_dataset
    from graphcal.estimation.solve import solve

    start = time.perf_counter()
    try:
        ds = load_dataset(dataset)
        result = solve(ds, options, refit_outliers=exclude_outliers)
        if result.status == "rank-deficient":
            return SolveOutcome(dataset, result.status, result.message, seconds=time.perf_counter() - start)
        # A JSON round trip: exactly what <name>.json holds, and plain data for pickling.
        data = json.loads(json.dumps(result.to_json(), allow_nan=False))
        report = result.report(fmt="markdown")
        return SolveOutcome(dataset, result.status, result.message, data, report,
                            seconds=time.perf_counter() - start)
    except GraphcalError as exc:
        return SolveOutcome(dataset, "error", one_line(exc), error_type=type(exc).__name__, error=one_line(exc),
                            seconds=time.perf_counter() - start)
    except Exception as exc:  # noqa: BLE001 - a surprise in one dataset must not stop the batch
        return SolveOutcome(dataset, "error", one_line(exc), error_type=type(exc).__name__, error=one_line(exc),
                            traceback=traceback.format_exc(), seconds=time.perf_counter() - start)


def _worker_failure(dataset: str, exc: BaseException) -> SolveOutcome:
    """An outcome for a task that died outside :func:`solve_one` (a killed worker, a lost connection)."""
    return SolveOutcome(dataset, "error", one_line(exc), error_type=type(exc).__name__, error=one_line(exc),
                        traceback="".join(traceback.format_exception(exc)))


# --------------------------------------------------------------- expansion
def expand_datasets(specs: Sequence[str | Path]) -> tuple[list[str], list[str]]:
    """Dataset paths from paths, globs and bundled names, in the order given.

    A spec with ``*``, ``?`` or ``[`` is a glob: its matches, sorted, that
    are directories (other matches are returned as skipped). A glob that
    matches nothing, or no directory, is an error naming it. Any other
    spec is kept as given (a missing one fails as its own dataset, so the
    rest of the batch still runs); existing paths are made absolute.

    Returns
    -------
    (datasets, skipped): the datasets to solve, and the glob matches that
    were not directories.
    """
    out: list[str] = []
    skipped: list[str] = []
    for spec in map(str, specs):
        if any(c in spec for c in GLOB_CHARACTERS):
            matches = sorted(glob.glob(os.path.expanduser(spec)))
            dirs = [m for m in matches if os.path.isdir(m)]
            if not dirs:
                what = "nothing" if not matches else f"no directory ({len(matches)} file(s))"
                raise GraphcalError(f"{spec}: the glob matches {what}; quote it if the shell expanded it already")
            skipped += [m for m in matches if not os.path.isdir(m)]
            out += [os.path.abspath(m) for m in dirs]
        elif os.path.exists(spec):
            out.append(os.path.abspath(spec))
        else:
            out.append(spec)
    if not out:
        raise GraphcalError("no datasets given: name dataset directories, globs or bundled datasets")
    return out, skipped


def output_names(datasets: Sequence[str]) -> list[str]:
    """Output file stems: each dataset's directory name, made unique in input order.

    The first occurrence keeps the name; later ones get ``-2``, ``-3``, ...
    (skipping names already taken), so the mapping depends only on the
    input order.
    """
    base = [Path(d.rstrip("/\\")).name or "dataset" for d in datasets]
    taken = set(base)
    seen: set[str] = set()
    out = []
    for name in base:
        if name in seen:
            k = 2
            while f"{name}-{k}" in taken:
                k += 1
            name = f"{name}-{k}"
            taken.add(name)
        seen.add(name)
        out.append(name)
    return out


def batch_entries(specs: Sequence[str | Path]) -> tuple[tuple[DatasetEntry, ...], tuple[str, ...]]:
    """Expand ``specs`` (:func:`expand_datasets`) and name each dataset's outputs."""
    datasets, skipped = expand_datasets(specs)
    names = output_names(datasets)
    return tuple(DatasetEntry(i, d, n) for i, (d, n) in enumerate(zip(datasets, names))), tuple(skipped)


# ------------------------------------------------------------------ runners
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


def _init_worker() -> None:
    """Worker initializer: one BLAS/OpenMP thread (N workers share N cores)."""
    from threadpoolctl import threadpool_limits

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


Done = Callable[[int, SolveOutcome], None]


class _Progress:
    """A tqdm bar on stderr, created by :meth:`start` (after the workers are forked).

    ``enabled`` None shows it only when stderr is a terminal (so CI logs
    stay quiet). The bar runs without tqdm's monitor thread, so the
    process stays single-threaded (see :func:`resolve_start_method`).
    """

    def __init__(self, total: int, enabled: bool | None) -> None:
        if enabled is None:
            enabled = bool(getattr(sys.stderr, "isatty", lambda: False)())
        self.total, self.enabled, self.failed = total, enabled, 0
        self.bar: Any = None

    def start(self) -> None:
        if self.bar is None and self.enabled:
            from tqdm import tqdm

            class _Bar(tqdm):  # type: ignore[misc]
                monitor_interval = 0  # no monitor thread

            self.bar = _Bar(total=self.total, desc="graphcal batch", unit="dataset", file=sys.stderr, leave=False)

    def update(self, outcome: SolveOutcome) -> None:
        self.start()
        self.failed += not outcome.ok
        if self.bar is None:
            return
        if self.failed:
            self.bar.set_postfix_str(f"{self.failed} failed", refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _run_sequential(entries: Sequence[DatasetEntry], options: BatchOptions, done: Done, progress: _Progress) -> None:
    """Solve in this process, with one BLAS thread for the batch's duration (restored after).

    These problems are too small to gain from BLAS threads, and OpenBLAS's
    threads lose badly when another process holds a core: measured on the
    2-core machine under load, 2.0 s with one thread against 5.6-7.4 s
    with two for the same ten solves (equal when the machine is idle).
    """
    from threadpoolctl import threadpool_limits

    progress.start()
    with threadpool_limits(1):
        for e in entries:
            done(e.index, solve_one(e.dataset, options.solve, options.exclude_outliers))


def _run_processes(entries: Sequence[DatasetEntry], options: BatchOptions, done: Done, progress: _Progress) -> None:
    method = resolve_start_method(options.start_method)
    context = multiprocessing.get_context(method)
    if method == "forkserver":
        context.set_forkserver_preload(FORKSERVER_PRELOAD)
    workers = min(options.jobs, len(entries))
    with _environment(WORKER_ENVIRONMENT), cf.ProcessPoolExecutor(
        workers, mp_context=context, initializer=_init_worker
    ) as pool:
        # Every worker is started by the first submit, before any thread of ours (the progress bar) exists.
        futures = {pool.submit(solve_one, e.dataset, options.solve, options.exclude_outliers): e for e in entries}
        progress.start()
        try:
            for fut in cf.as_completed(futures):
                e = futures[fut]
                try:
                    outcome = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. BrokenProcessPool: record, carry on
                    outcome = _worker_failure(e.dataset, exc)
                done(e.index, outcome)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


#: Seconds to wait for a Dask scheduler to answer.
SCHEDULER_TIMEOUT = 10


def _probe_scheduler(address: str) -> None:
    """Open and close one plain TCP comm to the scheduler; raise OSError/ValueError when it does not answer.

    A ``Client`` that fails to connect lingers and blocks the interpreter's
    exit for another 20 s while it tries to close; probing first avoids
    creating one. Secure addresses (``tls://``, ``wss://``) need the
    security settings ``Client`` reads from the Dask configuration and go
    straight to it.
    """
    import asyncio

    if address.startswith(("tls://", "wss://")):
        return
    try:
        asyncio.get_running_loop()
        return  # inside an event loop (a notebook): asyncio.run is not allowed, let Client connect
    except RuntimeError:
        pass
    from distributed.comm import connect

    async def probe() -> None:
        comm = await connect(address, timeout=SCHEDULER_TIMEOUT)
        await comm.close()

    asyncio.run(probe())


def _run_dask(entries: Sequence[DatasetEntry], options: BatchOptions, done: Done, progress: _Progress) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - a runtime dependency
        raise GraphcalError(f"--scheduler needs dask.distributed ({exc}); pip install 'dask[distributed]'") from None
    address = str(options.scheduler)
    try:
        _probe_scheduler(address)
        client = Client(address, timeout=f"{SCHEDULER_TIMEOUT}s", set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ValueError for a bad address
        raise GraphcalError(f"--scheduler {address}: cannot connect ({one_line(exc)})") from None
    with client:
        futures = {
            client.submit(solve_one, e.dataset, options.solve, options.exclude_outliers, pure=False): e
            for e in entries
        }
        progress.start()
        try:
            for fut in as_completed(list(futures), loop=client.loop):
                e = futures[fut]
                try:
                    outcome = fut.result()
                except Exception as exc:  # noqa: BLE001 - a worker lost, a task that could not be unpickled
                    outcome = _worker_failure(e.dataset, exc)
                done(e.index, outcome)
        except BaseException:
            client.cancel(list(futures))
            raise


def run_batch(
    specs: Sequence[str | Path],
    out_dir: Path | str,
    options: BatchOptions = BatchOptions(),
) -> BatchResult:
    """Solve every dataset of ``specs`` and write the results and the summary in ``out_dir``.

    Parameters
    ----------
    specs : dataset directories, globs and bundled dataset names.
    out_dir : output directory; created when missing (its parent must exist).
        Existing files of the same names are replaced.
    options : where and how to solve.

    Returns
    -------
    BatchResult, outcomes in input order. Raises :class:`GraphcalError`
    only for problems of the whole batch (a glob matching nothing, an
    output directory that cannot be made, a scheduler that cannot be
    reached); a dataset's own failure is recorded in its outcome.
    """
    out_dir = Path(out_dir)
    entries, skipped = batch_entries(specs)
    if out_dir.exists() and not out_dir.is_dir():
        raise GraphcalError(f"{out_dir}: --out exists and is not a directory")
    if not out_dir.parent.is_dir():
        raise GraphcalError(f"{out_dir}: --out parent directory {out_dir.parent} does not exist")
    out_dir.mkdir(exist_ok=True)

    outcomes: list[SolveOutcome | None] = [None] * len(entries)
    progress = _Progress(len(entries), options.progress)

    def done(index: int, outcome: SolveOutcome) -> None:
        outcomes[index] = outcome
        write_outcome(out_dir, entries[index].name, outcome)
        progress.update(outcome)

    if options.scheduler is not None:
        runner = f"dask distributed ({options.scheduler})"
    elif options.jobs > 1 and len(entries) > 1:
        runner = f"{min(options.jobs, len(entries))} processes ({resolve_start_method(options.start_method)})"
    else:
        runner = "sequential (this process)"
    start = time.perf_counter()
    try:
        if options.scheduler is not None:
            _run_dask(entries, options, done, progress)
        elif options.jobs > 1 and len(entries) > 1:
            _run_processes(entries, options, done, progress)
        else:
            _run_sequential(entries, options, done, progress)
    finally:
        progress.close()
    seconds = time.perf_counter() - start
    missing = [e.dataset for e, o in zip(entries, outcomes) if o is None]
    if missing:  # pragma: no cover - every runner reports every task
        raise GraphcalError(f"the batch lost {len(missing)} dataset(s): {', '.join(missing)}")
    final = tuple(o for o in outcomes if o is not None)
    summary = summary_table(entries, final)
    write_summary(out_dir, summary)
    return BatchResult(entries, final, summary, out_dir, seconds, skipped, runner)


# ------------------------------------------------------------------ outputs
def write_outcome(out_dir: Path, name: str, outcome: SolveOutcome) -> None:
    """``<name>.json`` and ``<name>.md`` of a solved dataset (nothing for a failed one)."""
    if outcome.result is not None:
        atomic_write(out_dir / f"{name}.json", json.dumps(outcome.result, indent=2, allow_nan=False) + "\n")
    if outcome.report is not None:
        atomic_write(out_dir / f"{name}.md", outcome.report)


def _nan(value: Any) -> float:
    return float("nan") if value is None else float(value)


def summary_row(entry: DatasetEntry, outcome: SolveOutcome) -> dict[str, Any]:
    """One summary row (SI units; NaN where the dataset gave no value)."""
    r = outcome.result
    row: dict[str, Any] = {
        "dataset": entry.name, "path": entry.dataset, "robot": r["robot"] if r else None,
        "poses": r["n_poses"] if r else None, "status": outcome.status, "error_type": outcome.error_type,
        "message": outcome.message, "iterations": r["iterations"] if r else None,
        "residual_rms": _nan(r["residual_rms"]) if r else math.nan,
        "condition_number": _nan(r["identifiability"]["condition_number"]) if r else math.nan,
        "rod_length": _nan(r["rod_length"]["estimate"]) if r else math.nan,
        "rod_length_std": _nan(r["rod_length"]["stddev"]) if r else math.nan,
    }
    if r:
        for pname, p in r["parameters"].items():
            row[f"{pname}_deviation"] = float(p["estimate"]) - float(p["nominal"])
            row[f"{pname}_std"] = _nan(p["stddev"])
    return row


def summary_table(entries: Sequence[DatasetEntry], outcomes: Sequence[SolveOutcome]) -> pd.DataFrame:
    """The summary: one row per dataset, in input order, failed ones included."""
    rows = [summary_row(e, o) for e, o in zip(entries, outcomes)]
    columns = list(SUMMARY_COLUMNS)
    for row in rows:
        columns += [c for c in row if c not in columns]
    df = pd.DataFrame.from_records(rows, columns=columns)
    for col in ("poses", "iterations"):
        df[col] = df[col].astype("Int64")
    for col in ("dataset", "path", "robot", "status", "error_type", "message"):
        df[col] = df[col].astype("string")
    for col in columns[len(SUMMARY_COLUMNS) - 4:]:
        df[col] = df[col].astype("float64")
    return df


def write_summary(out_dir: Path, summary: pd.DataFrame) -> None:
    """``summary.csv`` and ``summary.parquet`` (pyarrow), atomically."""
    atomic_write(out_dir / "summary.csv", summary.to_csv(index=False, float_format="%.17g"))
    buffer = io.BytesIO()
    summary.to_parquet(buffer, engine="pyarrow", index=False)
    atomic_write(out_dir / "summary.parquet", buffer.getvalue())


def read_summary(out_dir: Path | str) -> pd.DataFrame:
    """The summary of a batch directory (``summary.parquet``, else ``summary.csv``)."""
    out_dir = Path(out_dir)
    if (out_dir / "summary.parquet").is_file():
        return pd.read_parquet(out_dir / "summary.parquet", engine="pyarrow")
    if (out_dir / "summary.csv").is_file():
        return pd.read_csv(out_dir / "summary.csv", keep_default_na=False, na_values=[""])
    raise GraphcalError(f"{out_dir}: no summary.parquet or summary.csv here; run graphcal batch ... --out {out_dir}")


def format_summary(summary: pd.DataFrame) -> str:
    """A plain-text table of the summary: dataset, status, poses, rms (um), condition, rod (m), message."""
    lines = [f"{'dataset':<24} {'status':<15} {'poses':>6} {'rms um':>8} {'cond':>9} {'rod m':>10}  message"]
    for r in summary.itertuples(index=False):
        poses = "" if pd.isna(r.poses) else str(int(r.poses))
        rms = "" if math.isnan(r.residual_rms) else f"{r.residual_rms * 1e6:.2f}"
        cond = "" if math.isnan(r.condition_number) else f"{r.condition_number:.3g}"
        rod = "" if math.isnan(r.rod_length) else f"{r.rod_length:.6f}"
        msg = r.message if pd.isna(r.error_type) else f"{r.error_type}: {r.message}"
        lines.append(f"{r.dataset:<24} {r.status:<15} {poses:>6} {rms:>8} {cond:>9} {rod:>10}  {msg}")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------- CLI




