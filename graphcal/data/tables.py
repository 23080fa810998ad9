"""Reading the CSV tables graphcal takes (poses, clamping, friction and verification samples).

One reader for all of them, so every table gets the same checks and the
same one-line messages naming file, row and column.

Row numbers: row R is the R-th data row of the file, counted from 1 (the
header is not a row, blank lines are not rows), so a blank line does not
shift the rows after it: row R of a table is the R-th entry of
``pandas.read_csv(path)``. Messages give the file line beside it, as the
file has it ("row 5 (line 7)" when a blank line comes before row 5); a
row is on line R + 1 only when the header is on line 1 and no blank line
precedes the row.

Tolerated, because spreadsheets write them: a UTF-8 byte-order mark, CRLF
line ends, blank lines (also before the header), spaces around a cell.
Refused with a hint: a semicolon- or tab-separated file (graphcal reads
comma-separated CSV), text that is not UTF-8.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graphcal.errors import DatasetError
from graphcal.io import decode_utf8
from graphcal.io import read_text as read_file_text
from graphcal.units import Plausible

#: Longest cell text a message quotes in full.
SHOWN_CHARS = 40


def shown(text: str, limit: int | None = SHOWN_CHARS) -> str:
    """Text as a message quotes it: control characters escaped (a message stays one line), cut at ``limit``."""
    if not text.isprintable():
        text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    if limit is not None and len(text) > limit:
        text = f"{text[:limit - 10]}...({len(text)} characters)"
    return text


def located(path: Path | str, row: int | None = None, line: int | None = None, column: str | None = None) -> str:
    """The location prefix ``file[: row R (line L)][, column 'C']`` of a message.

    ``row`` is the data row (from 1, blank lines not counted), ``line`` its
    line in the file (the one location format of every message).
    """
    parts = []
    if row is not None:
        parts.append(f"row {row}" + (f" (line {line})" if line is not None else ""))
    if column is not None:
        parts.append(f"column '{column}'")
    return f"{path}: {', '.join(parts)}" if parts else str(path)


def decode_text(path: Path, data: bytes) -> str:
    """``data`` (a file's bytes) as text (:func:`graphcal.io.decode_utf8`); a byte that is not UTF-8 is a
    :class:`DatasetError` naming its line, column and byte offset."""
    return decode_utf8(data, path, DatasetError)


def read_text(path: Path) -> str:
    """A text file's content (:func:`graphcal.io.read_text`); a file that cannot be read is one line naming it."""
    return read_file_text(path, DatasetError)


def quoted(value: object) -> str:
    """A value (of a TOML or JSON file) as a message quotes it: its repr, :func:`shown`."""
    return shown(repr(value))


def _separator_hint(fields: Sequence[str]) -> str:
    """'; looks semicolon-separated ...' when a one-field line holds semicolons or tabs, else ''."""
    if len(fields) != 1:
        return ""
    for sep, name in ((";", "semicolon"), ("\t", "tab")):
        if sep in fields[0]:
            return (f"; looks {name}-separated: graphcal reads comma-separated CSV (a comma between cells, a dot "
                    "for decimals)")
    return ""


@dataclass(frozen=True, eq=False)
class Table:
    """A CSV table as text: its header, data rows, and where each row is in the file.

    ``rows[k]`` is the data row number of ``body[k]`` (1..N) and ``lines[k]``
    its line in the file (the line it starts on); ``header_line`` is the
    header's line.
    """

    path: Path
    header: list[str]
    body: list[list[str]]
    rows: np.ndarray
    lines: np.ndarray
    header_line: int = 1

    def where(self, k: int | None = None, column: str | None = None) -> str:
        """Location of data row index ``k`` (0-based; None: no row) and ``column``."""
        if k is None:
            return located(self.path, column=column)
        return located(self.path, int(self.rows[k]), int(self.lines[k]), column)

    def cell(self, k: int, column: str) -> str:
        """The text of row index ``k``, ``column``, stripped and quotable (:func:`shown`)."""
        return shown(self.body[k][self.header.index(column)].strip())

    def missing(self, column: str, needs: str) -> DatasetError:
        """The error for a required ``column`` not in the header; ``needs`` says what the file needs."""
        return DatasetError(f"{self.where(column=column)}: missing from the header (line {self.header_line}); {needs}")

    def check_plausible(self, values: np.ndarray, names: Sequence[str], quantity: Plausible, fix: str = "") -> None:
        """Refuse the first cell of ``values`` (N, len(names), the named columns) that ``quantity`` finds
        implausible (:mod:`graphcal.units`), naming its row and column; ``fix`` is added when the value
        looks written in the other unit (a file in mm)."""
        bad = ~quantity.plausible(values)
        if bad.any():
            k, c = (int(v) for v in np.argwhere(bad)[0])
            value = float(values[k, c])
            found = quantity.problem(value, names[c])
            raise DatasetError(f"{self.where(k, names[c])}: {found}" + (f"; {fix}" if fix and quantity.mistaken(value)
                                                                         else ""))

    def numeric(self, names: Sequence[str]) -> np.ndarray:
        """The named columns as a finite float array (N, len(names)); the first bad cell is named."""
        return numeric_columns(self, names)


def read_table(path: Path, expect: str, allow_empty: bool = False) -> Table:
    """Read a CSV table (as text): header, data rows and their row and line numbers.

    ``expect`` completes the message for an empty file ("a header row q1..q6
    and one row per pose"). Checks: file present, UTF-8, CSV syntax, a header,
    comma-separated, no duplicate column, at least one row (unless ``allow_empty``:
    the caller checks its columns first, then the rows), every row as wide as the header.
    """
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    text = read_text(path)
    reader = csv.reader(io.StringIO(text, newline=""))
    header: list[str] | None = None
    header_line = 0
    body: list[list[str]] = []
    lines: list[int] = []
    previous = 0
    try:
        for fields in reader:
            start, previous = previous + 1, reader.line_num
            if not fields or all(not c.strip() for c in fields):
                continue
            if header is None:
                header, header_line = fields, start
                continue
            body.append(fields)
            lines.append(start)
    except csv.Error as exc:
        raise DatasetError(f"{path}: CSV syntax error at line {reader.line_num}: {exc}") from None
    if header is None:
        raise DatasetError(f"{path}: empty file; expected {expect}")
    header = [h.strip() for h in header]
    hint = _separator_hint(header)
    if hint:
        raise DatasetError(f"{path}: line {header_line}: the header '{shown(header[0])}' is one column{hint}")
    seen: set[str] = set()
    for h in header:
        if not h:
            raise DatasetError(f"{path}: line {header_line}: an empty column name in the header")
        if h in seen:
            raise DatasetError(f"{path}: duplicate column '{shown(h)}' in the header")
        seen.add(h)
    if not body and not allow_empty:
        raise DatasetError(f"{path}: the table has a header but no data rows")
    table = Table(path=path, header=header, body=body, rows=np.arange(1, len(body) + 1),
                  lines=np.asarray(lines, dtype=int), header_line=header_line)
    width = len(header)
    for k, fields in enumerate(body):
        if len(fields) != width:
            raise DatasetError(f"{table.where(k)}: has {len(fields)} fields, the header has {width}"
                               f"{_separator_hint(fields)}")
    return table


def _float_or_nan(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def parse_floats(cells: Sequence[str]) -> np.ndarray:
    """Decimal numbers as floats (N,), NaN where a cell is not one (empty, text, ``1_000``, non-ASCII digits).

    numpy parses the whole column in one call; only a column with a bad
    cell is parsed again cell by cell. Python's ``float`` would also take
    ``1_000`` and full-width digits: a CSV number has neither.
    """
    try:
        values = np.array(cells, dtype=float)
    except ValueError:
        values = np.array([_float_or_nan(c) for c in cells], dtype=float)
    joined = "".join(cells)
    if "_" in joined or not joined.isascii():
        values[[k for k, c in enumerate(cells) if "_" in c or not c.isascii()]] = math.nan
    return values.reshape(len(cells))


def numeric_columns(table: Table, names: Sequence[str]) -> np.ndarray:
    """The named columns of ``table`` as a finite float array (N, len(names)); the first bad cell is named."""
    out = np.empty((len(table.body), len(names)))
    for c, name in enumerate(names):
        j = table.header.index(name)
        text = [r[j].strip() for r in table.body]
        values = parse_floats(text)
        bad = ~np.isfinite(values)
        if bad.any():
            k = int(np.argmax(bad))
            raise DatasetError(f"{table.where(k, name)}: '{shown(text[k])}' is not a finite number")
        out[:, c] = values
    return out


def degrees_hint(value: float, limit: float, what: str, file: str = "the file", unit: str = "rad") -> str | None:
    """The likely unit mistake of an angle (``unit`` rad) or angular velocity (rad/s) beyond ``limit``.

    The one wording of a degrees-for-radians mistake, for every file kind (as
    :func:`graphcal.robot.geometry.unit_hint` is for mm-for-m): None when
    ``|value| <= limit``, else ``"WHAT: looks like degrees; FILE must be in UNIT
    (...)"``; a value beyond ``limit`` even as degrees is called implausible.
    ``what`` states the value and why it cannot be one in ``unit``.
    """
    if not abs(value) > limit:
        return None
    if not abs(math.radians(value)) <= limit:  # no unit mistake either: a bad value
        return f"{what}: not a plausible value in {unit}, nor in degrees"
    return (f"{what}: looks like degrees; {file} must be in {unit} "
            f"(read as degrees it would be {math.radians(value):.4g} {unit})")


def readonly(a: np.ndarray) -> np.ndarray:
    """A contiguous, read-only copy-or-view of ``a``."""
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def read_toml(path: Path, needed: str = "") -> dict[str, Any]:
    """A TOML file's tables; a missing file, a syntax error or an over-long integer is one DatasetError line.

    ``needed`` says, for a missing file, what needs it (e.g. "a dataset directory needs experiment.toml").
    """
    if not path.is_file():
        raise DatasetError(f"{path}: file not found" + (f" ({needed})" if needed else ""))
    text = read_text(path)  # a byte-order mark (Notepad writes one) is dropped
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DatasetError(f"{path}: TOML syntax error: {shown(str(exc), None)}") from None
    except ValueError:  # tomllib's int() of more than 4300 digits
        raise DatasetError(f"{path}: an integer too long to read (more than 4300 digits)") from None


def fingerprint(*paths: Path) -> str:
    """SHA-256 over the files' bytes: a result records it to tell if its dataset changed."""
    digest = hashlib.sha256()
    for path in paths:
        digest.update(path.read_bytes())
    return digest.hexdigest()
