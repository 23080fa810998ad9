"""Reading the CSV tables graphcal takes (poses, clamping and friction samples).

One reader for all of them, so every table gets the same checks and the
same one-line messages naming file, row and column: row R counts data rows
from 1 and sits on file line R + 1 (line 1 is the header); blank lines are
skipped but keep the numbering.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from graphcal.errors import DatasetError, where


def read_table(path: Path, expect: str, allow_empty: bool = False) -> tuple[list[str], list[list[str]], np.ndarray]:
    """Header, data rows (as text) and their row numbers.

    ``expect`` completes the message for an empty file ("a header row q1..q6
    and one row per pose"). Checks: file present, UTF-8, CSV syntax, a header,
    no duplicate column, at least one row (unless ``allow_empty``: the caller
    checks its columns first, then the rows), every row as wide as the header.
    """
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            body: list[list[str]] = []
            rows: list[int] = []
            for fields in reader:
                if not fields or all(not c.strip() for c in fields):
                    continue
                body.append(fields)
                rows.append(reader.line_num - 1)
    except UnicodeDecodeError:
        raise DatasetError(f"{path}: not a UTF-8 text file") from None
    except csv.Error as exc:
        raise DatasetError(f"{path}: CSV syntax error: {exc}") from None
    if header is None or all(not h.strip() for h in header):
        raise DatasetError(f"{path}: empty file; expected {expect}")
    header = [h.strip() for h in header]
    seen: set[str] = set()
    for h in header:
        if h in seen:
            raise DatasetError(f"{path}: duplicate column '{h}' in the header")
        seen.add(h)
    if not body and not allow_empty:
        raise DatasetError(f"{path}: the table has a header but no data rows")
    width = len(header)
    for fields, row in zip(body, rows):
        if len(fields) != width:
            raise DatasetError(f"{where(path, row)}: has {len(fields)} fields, the header has {width}")
    return header, body, np.asarray(rows, dtype=int)


def numeric_columns(
    path: Path, header: list[str], body: list[list[str]], rows: np.ndarray, names: Sequence[str]
) -> np.ndarray:
    """The named columns as a finite float array (N, len(names)); the first bad cell is named."""
    out = np.empty((len(body), len(names)))
    for c, name in enumerate(names):
        j = header.index(name)
        text = pd.Series([r[j].strip() for r in body], dtype=object)
        values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
        bad = ~np.isfinite(values)
        if bad.any():
            k = int(np.argmax(bad))
            raise DatasetError(f"{where(path, int(rows[k]), name)}: '{text[k]}' is not a finite number")
        out[:, c] = values
    return out


def readonly(a: np.ndarray) -> np.ndarray:
    """A contiguous, read-only copy-or-view of ``a``."""
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a
