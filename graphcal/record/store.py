"""The dataset a recording grows: ``OUTDIR/experiment.toml`` and ``OUTDIR/poses.csv``, never left invalid.

Every pose accepted is appended as one CSV line, flushed and ``fsync``-ed
before it is acknowledged, so a pose answered ``ok`` survives a crash of the
server or of the machine. The rule for what is accepted is the loader's
(:func:`graphcal.data.dataset.load_dataset`): the experiment is checked by
the loader's own code (:meth:`graphcal.data.experiment.Experiment.from_mapping`)
before anything is written; a header or a row is
stored only if ``poses.csv`` with it appended reads back, cell for cell and
row for row, as the loader reads it (no quotes, no line break inside a row,
the numbers the loader parses, joint limits, a positioner's limits, fixture ids); the pose count a
resumed recording answers is the loader's own row count. A server killed
mid-write can leave a last line without its line end (never acknowledged);
:class:`PoseStore` keeps it when it is a complete row and cuts it off
otherwise, and says which. The files inside ``OUTDIR`` are never symbolic
links. SI units (rad, N m).

What the store shares with the dataset writer (:func:`graphcal.data.write.write_dataset`,
which writes whole datasets at once): the columns an experiment needs
(:meth:`~graphcal.data.experiment.Experiment.columns`), which the client's header must hold, and the
experiment's checks. What it does not: it appends rows one by one (the
writer writes a directory all or none), keeps the client's header and cells
as sent (after checking they read back as sent), and stores the given
experiment.toml byte for byte, its comments kept.
"""

from __future__ import annotations

import csv
import io
import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from graphcal.data.dataset import EXPERIMENT, LIMIT_TOLERANCE, POSES, Experiment, limit_violation
from graphcal.data.tables import Table, decode_text, parse_floats, read_table, read_toml, shown
from graphcal.errors import DatasetError, GraphcalError, param
from graphcal.io import atomic_write
from graphcal.robot.files import looks_like_path
from graphcal.robot.model import RobotModel

#: The files a recording writes into ``OUTDIR`` besides the dataset: the solve of the poses stored.
RESULTS = ("result.json", "result.md")


class RecordError(DatasetError):
    """A recording cannot start, or resume, as asked."""


def _differences(a: Any, b: Any, where: str = "") -> list[str]:
    """Keys (dotted) whose values differ between two parsed TOML documents."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            out += _differences(a.get(key), b.get(key), f"{where}.{key}" if where else key)
        return out
    return [] if a == b else [where or "(the whole file)"]


def _refuse_links(directory: Path, names: list[str]) -> None:
    """Refuse a symbolic link at any of ``names`` (paths inside ``directory``) or at a folder on the way there:
    the store would write through it, outside ``directory``."""
    for name in names:
        path = directory
        for part in Path(name).parts:
            path = path / part
            if path.is_symlink():
                raise RecordError(f"{path}: is a symbolic link; graphcal record writes only its own files inside "
                                  "OUTDIR: remove the link or give another OUTDIR")


def _open_nofollow(path: Path, flags: int) -> int:
    """``os.open`` that refuses a symbolic link at ``path``; an OSError becomes a RecordError naming the file."""
    try:
        return os.open(path, flags | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0), 0o666)
    except OSError as exc:
        raise RecordError(f"{path}: cannot open it ({exc.strerror or exc})") from None


def _header_of(text: str) -> tuple[str, ...] | None:
    """The header as the loader reads it from ``text`` (its first record with a non-blank cell), or None."""
    for fields in csv.reader(io.StringIO(text, newline="")):
        if fields and any(c.strip() for c in fields):
            return tuple(c.strip() for c in fields)
    return None


@dataclass
class PoseStore:
    """``OUTDIR`` as a growing dataset: the stored experiment, the robot, the header, the pose count."""

    directory: Path
    experiment: Experiment
    robot: RobotModel
    fixture_ids: tuple[int, ...]
    needs: tuple[str, ...]
    header: tuple[str, ...] | None = None
    n_poses: int = 0
    note: str = ""
    #: the poses stored before this store opened (:meth:`pose_arrays`; empty when there are none)
    stored_poses: dict[str, np.ndarray | None] = field(default_factory=dict)
    #: the numbers of the last pose :meth:`append` stored, by column
    last_values: dict[str, float] = field(default_factory=dict)

    @classmethod
    def open(cls, directory: Path | str, experiment: Path | str) -> "PoseStore":
        """Start or resume the recording in ``directory`` with ``experiment`` (an experiment.toml).

        The experiment is refused, before anything is written, with the message the loader gives for it. A
        directory holding another experiment is refused with the keys that differ; a robot file named by a
        relative path is copied beside the stored experiment, as the dataset contract reads it.
        """
        directory, experiment = Path(directory), Path(experiment)
        if directory.exists() and not directory.is_dir():
            raise RecordError(f"{directory}: exists and is not a directory; OUTDIR is the dataset directory to grow")
        config = read_toml(experiment, f"graphcal record needs {param('experiment')} experiment.toml")
        stored = directory / EXPERIMENT
        robot_spec = config.get("robot")
        relative = isinstance(robot_spec, str) and looks_like_path(robot_spec) and not Path(robot_spec).is_absolute()
        if relative and ".." in Path(robot_spec).parts:
            raise RecordError(f"{experiment}: robot = '{robot_spec}' lies outside the experiment's directory; put "
                              "the robot file beside it or give an absolute path")
        if directory.is_dir():
            _refuse_links(directory, [EXPERIMENT, POSES, *RESULTS, *([robot_spec] if relative else [])])
        resuming = stored.is_file()
        if resuming:
            differ = _differences(read_toml(stored), config)
            if differ:
                raise RecordError(f"{experiment}: differs from the experiment {stored} is recording with "
                                  f"({', '.join(differ[:5])}); give that one, or another OUTDIR")
        base = directory if resuming else experiment.parent
        try:  # the loader's checks, its messages naming the experiment given
            setup = Experiment.from_mapping(config, source=experiment, base_dir=base)
        except GraphcalError as exc:
            raise RecordError(str(exc)) from None
        robot, ids = setup.robot, setup.fixture_ids
        if not resuming:
            try:
                directory.mkdir(parents=True, exist_ok=True)
                if relative and not (directory / robot_spec).exists():
                    (directory / robot_spec).parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(experiment.parent / robot_spec, directory / robot_spec)
            except OSError as exc:
                raise RecordError(f"{directory}: cannot create the recording there ({exc.strerror or exc})") from None
            atomic_write(stored, experiment.read_bytes())
        store = cls(directory=directory, experiment=setup, robot=robot, fixture_ids=ids, needs=setup.columns())
        store._resume()
        return store

    def pose_arrays(self, columns: Mapping[str, np.ndarray]) -> dict[str, np.ndarray | None]:
        """Parsed columns (name -> (k,) array) as the poses :class:`~graphcal.estimation.live.LiveEstimator`
        takes: ``q`` (k, n) rad, ``fixture_id``, ``torques`` (k, n) N m, ``velocities`` (k, n) rad/s (None:
        not recorded)."""
        n = self.robot.n_joints

        def block(prefix: str) -> np.ndarray | None:
            names = [f"{prefix}{i + 1}" for i in range(n)]
            return np.column_stack([columns[c] for c in names]) if all(c in columns for c in names) else None

        pos = self.experiment.positioner
        e = None if pos is None else np.column_stack([columns[c] for c in pos.joint_columns])
        return {"q": block("q"), "fixture_id": columns.get("fixture"), "torques": block("tau"),
                "velocities": block("dq"), **({} if pos is None else {"e": e})}

    @property
    def last_pose(self) -> dict[str, np.ndarray | None]:
        """The last pose :meth:`append` stored, as :meth:`pose_arrays` gives it."""
        return self.pose_arrays({k: np.array([v]) for k, v in self.last_values.items()})

    @property
    def poses_path(self) -> Path:
        return self.directory / POSES

    def _resume(self) -> None:
        """Read the stored header and count the poses as the loader does; a last line without its line end is
        kept when it is a complete row, else cut off (never acknowledged). A file the loader cannot read, or
        whose rows the store would not have accepted, is refused."""
        path = self.poses_path
        if not path.is_file():
            return
        fd = _open_nofollow(path, os.O_RDWR)
        try:
            with os.fdopen(os.dup(fd), "rb") as f:
                data = f.read()
            text = decode_text(path, data)
            end = max(text.rfind("\n"), text.rfind("\r")) + 1
            tail = text[end:]
            if tail:
                text = text[:end]
                self.header = _header_of(text)
                try:
                    kept = self.header is not None and bool(self.check(tail))
                except RecordError:
                    kept = False
                if kept:
                    os.lseek(fd, 0, os.SEEK_END)
                    os.write(fd, b"\n")
                    text += tail + "\n"
                    self.note = (f"kept the last row of {path}: complete but without its line end (the server "
                                 "stopped before acknowledging it)")
                else:
                    cut = len(data) - len(tail.encode("utf-8"))
                    os.ftruncate(fd, cut)
                    self.note = (f"cut off a partial last line of {path} ({len(data) - cut} bytes, never "
                                 "acknowledged)")
                os.fsync(fd)
        finally:
            os.close(fd)
        try:
            table = read_table(path, "a header row q1,...,q6 and one row per pose", allow_empty=True)
            self._check_header(tuple(table.header))
            self.header = tuple(table.header)
            self._check_table(table)
            if list(csv.reader(io.StringIO(text + "x\n", newline="")))[-1:] != [["x"]]:
                raise RecordError(f"{path}: ends inside a quoted cell, so a row appended would join it")
        except DatasetError as exc:
            raise RecordError(f"{exc}; the recording cannot resume on it: repair {path.name} or give another "
                              "OUTDIR") from None
        self.n_poses = len(table.body)

    def _check_header(self, header: tuple[str, ...]) -> None:
        """A header the loader reads as these names, with every column the experiment needs."""
        for name in header:
            if not name:
                raise RecordError("the header has an empty column name")
            if '"' in name or not name.isprintable():
                raise RecordError(f"the header's column name '{shown(name)}' holds a quote or a control character; "
                                  "poses.csv names are plain text")
        if len(set(header)) != len(header):
            raise RecordError("the header names a column twice")
        missing = [c for c in self.needs if c not in header]
        if missing:
            raise RecordError(f"the header lacks {', '.join(missing)} (the experiment needs them)")

    def _check_table(self, table: Table) -> None:
        """The loader's checks of the rows of a stored ``poses.csv``: numbers, joint limits, fixture ids."""
        columns = sorted(self.parsed, key=table.header.index)
        values = table.numeric(columns)
        self.stored_poses = self.pose_arrays({c: values[:, i] for i, c in enumerate(columns)})
        q = values[:, [columns.index(f"q{i + 1}") for i in range(self.robot.n_joints)]]
        found = limit_violation(q, self.robot)
        if found is not None:
            raise RecordError(f"{table.where(found[0], f'q{found[1] + 1}')}: {found[2]}")
        if "fixture" in columns:
            bad = ~np.isin(values[:, columns.index("fixture")], list(self.fixture_ids))
            if bad.any():
                k = int(np.argmax(bad))
                raise RecordError(f"{table.where(k, 'fixture')}: fixture id {table.cell(k, 'fixture')} is not one "
                                  f"of the experiment's fixture ids {list(self.fixture_ids)}")

    def start(self, header_line: str) -> None:
        """Accept a client's header: the stored one when resuming, else one with every column it needs."""
        header = tuple(c.strip() for c in header_line.split(","))
        if self.header is not None:
            if header != self.header:
                raise RecordError(f"the header differs from {self.poses_path}'s ({shown(','.join(self.header))})")
            return
        self._check_header(header)
        self._append(",".join(header) + "\n")
        self.header = header

    def check(self, line: str) -> str:
        """``line`` as it will be stored, or RecordError with the reason (nothing is written)."""
        return self._parse(line)[0]

    def _parse(self, line: str) -> tuple[str, dict[str, float]]:
        """``line`` as it will be stored and its numbers by column (:meth:`check`'s rule).

        The row is read as the loader reads it: a quote would start a quoted cell, a CR ends the row; the
        cells the loader parses as numbers are parsed as it parses them, then the joint limits and the
        fixture id; every other cell is kept as text.
        """
        assert self.header is not None
        if '"' in line:
            raise RecordError("a quoted cell: poses.csv rows are plain comma-separated values")
        if "\r" in line or "\n" in line:
            raise RecordError("a line break (CR or LF) inside the row: the loader would end the row there")
        try:
            line.encode("utf-8")
        except UnicodeEncodeError:
            raise RecordError("not UTF-8 text") from None
        cells = [c.strip() for c in line.split(",")]
        if len(cells) != len(self.header):
            raise RecordError(f"{len(cells)} columns, the header has {len(self.header)}")
        values = {}
        for name, cell in zip(self.header, cells, strict=True):
            if name not in self.parsed:
                continue
            value = float(parse_floats([cell])[0])  # as the loader reads them (no 1_0, no non-ASCII digits)
            if math.isnan(value) and cell.lower() not in ("nan", "+nan", "-nan"):
                raise RecordError(f"column '{name}': '{shown(cell)}' is not a number")
            if not math.isfinite(value):
                raise RecordError(f"column '{name}': '{shown(cell)}' is not finite")
            values[name] = value
        q = np.array([[values[f"q{i + 1}"] for i in range(self.robot.n_joints)]])
        found = limit_violation(q, self.robot)
        if found is not None:
            raise RecordError(f"column 'q{found[1] + 1}': {found[2].split(' (')[0]}")
        pos = self.experiment.positioner
        if pos is not None:  # its readings inside its limits, as the loader checks them
            for j, name in enumerate(pos.joint_columns):
                if not pos.lower[j] - LIMIT_TOLERANCE <= values[name] <= pos.upper[j] + LIMIT_TOLERANCE:
                    raise RecordError(f"column '{name}': {values[name]:.6g} rad is outside positioner joint "
                                      f"{name}'s limits [{math.degrees(pos.lower[j]):.1f}, "
                                      f"{math.degrees(pos.upper[j]):.1f}] deg")
        if "fixture" in values:
            fid = values["fixture"]
            if fid != int(fid) or int(fid) not in self.fixture_ids:
                raise RecordError(f"column 'fixture': {shown(cells[self.header.index('fixture')])} is not one of "
                                  f"the experiment's fixture ids {list(self.fixture_ids)}")
        return ",".join(cells) + "\n", values

    @property
    def parsed(self) -> set[str]:
        """The columns the dataset loader reads as numbers: those the experiment needs, a ``fixture`` column
        whenever there is one, and ``tau1..taun`` whenever all of them are there."""
        assert self.header is not None
        n = self.robot.n_joints
        taus = {f"tau{i + 1}" for i in range(n)}
        return set(self.needs) | ({"fixture"} & set(self.header)) | (taus if taus <= set(self.header) else set())

    def append(self, line: str) -> int:
        """Check and store one pose, on disk (fsync) before this returns; the new pose count."""
        text, values = self._parse(line)
        self._append(text)
        self.last_values = values
        self.n_poses += 1
        return self.n_poses

    def _append(self, text: str) -> None:
        """Append, flush and fsync; on a write error (a full disk) the file is cut back to where it was."""
        data = text.encode("utf-8")
        fd = _open_nofollow(self.poses_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        try:
            size = os.fstat(fd).st_size
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(fd, view):]
                os.fsync(fd)
            except OSError as exc:
                try:
                    os.ftruncate(fd, size)
                    os.fsync(fd)
                except OSError:
                    pass
                raise RecordError(f"not stored: writing {self.poses_path} failed ({exc.strerror or exc})") from None
        finally:
            os.close(fd)
