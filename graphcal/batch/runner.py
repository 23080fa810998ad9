"""Batch calibration: many datasets, one machine or a Dask cluster.

``graphcal batch DATASET... --out DIR`` solves every dataset (paths, globs
or bundled names) with the same :class:`~graphcal.estimation.options.SolveOptions` and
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
  processes on this machine (start method: see :func:`resolve_start_method`;
  the workers end with the batch, and a pool broken by a worker that died
  runs once more for the datasets left unfinished: :mod:`graphcal.batch.pool`);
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

SIGINT (Ctrl-C) or SIGTERM stops the batch at once: the ``--jobs`` workers
are killed without waiting for their current solves, every result that
finished is kept (written as it arrived), the summary is written with the
datasets not run marked ``interrupted``, and :func:`run_batch` raises
:class:`BatchInterrupted` (a ``KeyboardInterrupt``) carrying that
:class:`BatchResult`; ``graphcal batch`` then exits 130 (SIGINT) or 143
(SIGTERM). :func:`run_batch` handles these two signals itself while it
runs, from the main thread, unless the program has installed its own
handlers for them (then a ``KeyboardInterrupt`` still stops it the same way).
"Failed" here means the same as ``graphcal solve`` exiting non-zero: an
error, a rank-deficient problem (no result file, as with ``graphcal
solve``), or a solve that did not converge (its result and report are
written, status ``max-iterations`` or ``stalled``). :func:`cmd_batch`
returns 0 when every dataset converged and 1 otherwise, after writing
everything.
"""

from __future__ import annotations

import contextlib
import fcntl
import glob
import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import pandas as pd
from threadpoolctl import threadpool_limits

from graphcal.batch.interrupts import Interrupts, signal_name
from graphcal.batch.options import BatchOptions
from graphcal.batch.pool import resolve_start_method, run_processes
from graphcal.batch.summary import INTERRUPTED, format_summary, not_run, summary_table, write_summary
from graphcal.batch.worker import DatasetEntry, Done, SolveOutcome, solve_one
from graphcal.errors import GraphcalError, param
from graphcal.io import check_writable_directory, write_outputs
from graphcal.progress import progress, progress_enabled
from graphcal.protocol import Reportable, json_text, provenance

#: Characters that make a DATASET argument a glob pattern.
GLOB_CHARACTERS = "*?["

@dataclass(frozen=True, eq=False)
class BatchResult(Reportable):
    """A finished batch: the outcomes in input order and the summary table."""

    entries: tuple[DatasetEntry, ...]
    outcomes: tuple[SolveOutcome, ...]
    summary: pd.DataFrame
    out_dir: Path
    seconds: float
    skipped: tuple[str, ...] = field(default=())
    runner: str = ""
    #: The signal (SIGINT, SIGTERM) that stopped the batch, None when it ran to the end.
    interrupted_by: int | None = None

    @property
    def n_failed(self) -> int:
        """Datasets that did not converge, the ones not run (interrupted) included."""
        return sum(not o.ok for o in self.outcomes)

    @property
    def n_finished(self) -> int:
        """Datasets whose solve finished (converged or not): all of them unless the batch was interrupted."""
        return sum(o.status != INTERRUPTED for o in self.outcomes)

    @property
    def interruption(self) -> str:
        """One line on what an interrupted batch left (empty when it ran to the end)."""
        if self.interrupted_by is None:
            return ""
        n, k = len(self.outcomes), self.n_finished
        return (f"interrupted by {signal_name(self.interrupted_by)} after {k} of {n} datasets; "
                f"{self.out_dir / 'summary.csv'} covers the {k} that finished and marks the other {n - k} "
                f"'{INTERRUPTED}'")

    def table(self) -> pd.DataFrame:
        """The summary: one row per dataset (``summary.csv``)."""
        return self.summary

    def report(self) -> str:
        """The summary table and one line of totals, as ``graphcal batch`` prints them."""
        n = len(self.outcomes)
        stopped = "" if self.interrupted_by is None else (
            f" before {signal_name(self.interrupted_by)} stopped the batch ({n - self.n_finished} not run)")
        return (format_summary(self.summary) + f"{n - self.n_failed} of {n} dataset(s) converged{stopped} in "
                f"{self.seconds:.1f} s ({self.runner}); results and summary.csv/summary.parquet in {self.out_dir}\n")

    @property
    def exit_code(self) -> int:
        """0 when every dataset converged, 1 otherwise; 128 + the signal's number when a signal stopped it."""
        if self.interrupted_by is not None:
            return 128 + int(self.interrupted_by)
        return 0 if self.n_failed == 0 else 1


class BatchInterrupted(KeyboardInterrupt):
    """:func:`run_batch` stopped by SIGINT or SIGTERM, after writing what finished and the summary.

    ``result`` is the batch as written: the datasets not run have status
    ``interrupted``, ``result.interrupted_by`` is the signal and
    ``result.exit_code`` 128 + its number (130 for SIGINT, 143 for SIGTERM).
    """

    def __init__(self, result: BatchResult) -> None:
        super().__init__(result.interruption)
        self.result = result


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
    return tuple(DatasetEntry(i, d, n) for i, (d, n) in enumerate(zip(datasets, names, strict=True))), tuple(skipped)


# ------------------------------------------------------------------ runners
class _Progress:
    """The batch's bar (:func:`graphcal.progress.progress`), created by :meth:`start` after the workers are forked.

    ``enabled`` None shows it only when stderr is a terminal (or
    ``GRAPHCAL_PROGRESS=1``), so CI logs stay quiet.
    """

    def __init__(self, total: int, enabled: bool | None) -> None:
        self.total, self.enabled, self.failed = total, progress_enabled(enabled), 0
        self.bar: Any = None

    def start(self) -> None:
        if self.bar is None and self.enabled:
            self.bar = progress("batch", total=self.total, unit="dataset", enabled=True, delay=0)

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
    progress.start()
    with threadpool_limits(1):
        for e in entries:
            done(e.index, solve_one(e.dataset, options.solve, options.exclude_outliers))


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
    reached); a dataset's own failure is recorded in its outcome. Raises
    :class:`BatchInterrupted` when SIGINT or SIGTERM stopped it, after
    writing the summary (the datasets not run marked ``interrupted``).
    """
    out_dir = Path(out_dir)
    entries, skipped = batch_entries(specs)
    if out_dir.exists() and not out_dir.is_dir():
        raise GraphcalError(f"{out_dir}: {param('out_dir')} exists and is not a directory")
    if not out_dir.parent.is_dir():
        raise GraphcalError(f"{out_dir}: {param('out_dir')} parent directory {out_dir.parent} does not exist")
    try:
        out_dir.mkdir(exist_ok=True)
    except OSError as exc:
        raise GraphcalError(f"{out_dir}: cannot make the {param('out_dir')} directory "
                            f"({exc.strerror or type(exc).__name__})") from None
    check_writable_directory(out_dir, f"{out_dir}: the {param('out_dir')} directory")
    with _out_dir_lock(out_dir):
        return _run_locked(entries, skipped, out_dir, options)


def _run_locked(entries, skipped, out_dir: Path, options: BatchOptions) -> BatchResult:
    """:func:`run_batch` with the output directory locked."""
    outcomes: list[SolveOutcome | None] = [None] * len(entries)
    progress = _Progress(len(entries), options.progress)
    interrupts = Interrupts()
    stamp = provenance(options.command)  # one for the whole batch: results of one dataset stay identical

    def done(index: int, outcome: SolveOutcome) -> None:
        if outcomes[index] is not None:  # delivered again while the batch stops
            return
        with interrupts.held():  # on disk and recorded, or neither
            write_outcome(out_dir, entries[index].name, outcome, stamp)
            outcomes[index] = outcome
            progress.update(outcome)

    if options.scheduler is not None:
        runner = f"dask distributed ({options.scheduler})"
    elif options.jobs > 1 and len(entries) > 1:
        runner = f"{min(options.jobs, len(entries))} processes ({resolve_start_method(options.start_method)})"
    else:
        runner = "sequential (this process)"
    start = time.perf_counter()
    with interrupts.installed():
        try:
            if options.scheduler is not None:
                from graphcal.batch.cluster import run_dask  # noqa: PLC0415 - dask's imports only with a scheduler

                run_dask(entries, options, done, progress)
            elif options.jobs > 1 and len(entries) > 1:
                runner = run_processes(entries, options, done, progress, interrupts)
            else:
                _run_sequential(entries, options, done, progress)
        except KeyboardInterrupt:  # SIGINT or SIGTERM (not through our handler: SIGINT); the workers are gone
            interrupts.signum = interrupts.signum or signal.SIGINT
        finally:
            interrupts.finishing = True  # a signal from here on is noted, and reported once the summary is written
            progress.close()
        seconds = time.perf_counter() - start
        missing = [e.dataset for e, o in zip(entries, outcomes, strict=True) if o is None]
        if missing and interrupts.signum is None:  # pragma: no cover - every runner reports every task
            raise GraphcalError(f"the batch lost {len(missing)} dataset(s): {', '.join(missing)}")
        name = signal_name(interrupts.signum or signal.SIGINT)
        final = tuple(o if o is not None else not_run(e.dataset, name) for e, o in zip(entries, outcomes, strict=True))
        for e, o in zip(entries, outcomes, strict=True):
            if o is None:  # no earlier run's result beside a summary that says this one was not run
                write_outcome(out_dir, e.name, final[e.index], stamp)
        summary = summary_table(entries, final)
        write_summary(out_dir, summary)
    result = BatchResult(entries, final, summary, out_dir, seconds, skipped, runner, interrupts.signum)
    if interrupts.signum is not None:
        raise BatchInterrupted(result)
    return result


# ------------------------------------------------------------------ outputs
def write_outcome(out_dir: Path, name: str, outcome: SolveOutcome, stamp: Mapping[str, Any] | None = None) -> None:
    """``<name>.json`` and ``<name>.md`` of a solved dataset, as one set.

    A dataset that failed this time has none: an earlier run's result of
    the same name is removed, so that no outdated calibration stands beside
    a summary that says the dataset failed; but one lost with a worker that
    died (``outcome.keep_earlier``: it was not solved at all) keeps it.
    ``stamp`` is the JSON's ``provenance`` (:func:`graphcal.protocol.provenance`).
    """
    if outcome.keep_earlier:
        return
    outputs = {}
    if outcome.result is not None:
        outputs[out_dir / f"{name}.json"] = json_text(outcome.result, stamp)
    if outcome.report is not None:
        outputs[out_dir / f"{name}.md"] = outcome.report
    write_outputs(outputs)
    for stale in (out_dir / f"{name}.json", out_dir / f"{name}.md"):
        if stale not in outputs:
            with contextlib.suppress(FileNotFoundError):
                stale.unlink()


#: The lock file that keeps a second batch out of an output directory.
LOCK_NAME = ".graphcal-batch.lock"


@contextlib.contextmanager
def _out_dir_lock(out_dir: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``out_dir`` for the batch; refuse when another batch holds it."""
    fd = os.open(out_dir / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise GraphcalError(f"{out_dir}: another graphcal batch is writing this {param('out_dir')} directory; wait "
                                "for it or give another one") from None
        yield
    finally:
        os.close(fd)
