"""The batch summary: one row per dataset (``summary.csv`` and ``summary.parquet``)."""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any, Sequence

import pandas as pd

from graphcal.batch.worker import DatasetEntry, SolveOutcome
from graphcal.errors import GraphcalError, param
from graphcal.io import read_text, write_outputs

#: The summary's leading columns, then ``<parameter>_deviation`` (estimate -
#: nominal) and ``<parameter>_std`` for every robot parameter (m or rad; 0
#: for fixed ones). ``dataset`` is the output name, ``path`` the dataset as
#: solved; ``poses`` the poses used; ``residual_rms``, ``rod_length`` and
#: ``rod_length_std`` in m; ``status`` the solver's (``converged``,
#: ``max-iterations``, ``stalled``, ``rank-deficient``), ``error``, or
#: ``interrupted`` for a dataset not run because the batch was stopped
#: (SIGINT, SIGTERM) before it finished; ``error_type`` the exception's
#: class name for errors, else empty; ``message`` the solver's message, the
#: error's one line, or why it was not run.
SUMMARY_COLUMNS = (
    "dataset", "path", "robot", "poses", "status", "error_type", "message", "iterations",
    "residual_rms", "condition_number", "rod_length", "rod_length_std",
)


#: ``status`` of a dataset the batch did not finish (stopped by a signal).
INTERRUPTED = "interrupted"


def not_run(dataset: str, signal_name: str) -> SolveOutcome:
    """The outcome recorded for a dataset that had not finished when the batch was stopped by ``signal_name``."""
    return SolveOutcome(dataset, INTERRUPTED, f"not run: the batch was stopped by {signal_name} before this dataset "
                                              "finished")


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
    rows = [summary_row(e, o) for e, o in zip(entries, outcomes, strict=True)]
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
    """``summary.csv`` and ``summary.parquet`` (pyarrow), as one set: both of the same batch, or neither."""
    buffer = io.BytesIO()
    summary.to_parquet(buffer, engine="pyarrow", index=False)
    write_outputs({out_dir / "summary.csv": summary.to_csv(index=False, float_format="%.17g"),
                   out_dir / "summary.parquet": buffer.getvalue()})


def read_summary(out_dir: Path | str) -> pd.DataFrame:
    """The summary of a batch directory (``summary.parquet``, else ``summary.csv``)."""
    out_dir = Path(out_dir)
    for name, read in (("summary.parquet", lambda f: pd.read_parquet(f, engine="pyarrow")),
                       ("summary.csv", lambda f: pd.read_csv(io.StringIO(read_text(f)), keep_default_na=False,
                                                             na_values=[""]))):
        path = out_dir / name
        if path.is_file():
            try:
                return read(path)
            except GraphcalError:  # not UTF-8: the decoder's line names the byte
                raise
            except Exception as exc:  # noqa: BLE001 - pyarrow and pandas raise many kinds for a damaged file
                raise GraphcalError(f"{path}: not a readable summary ({type(exc).__name__}); "
                                    "re-run graphcal batch") from None
    raise GraphcalError(f"{out_dir}: no summary.parquet or summary.csv here (a batch writes them to its "
                        f"{param('out_dir')} directory)")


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

