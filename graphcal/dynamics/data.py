"""The clamping and friction files (thesis 3.6, eq. 3.6): reading, validating, writing.

Everything is on the **motor side**: motor position (rad), motor velocity
(rad/s), motor torque (N m). The fits are in :mod:`graphcal.dynamics.clamping`
and :mod:`graphcal.dynamics.friction`.

Clamping file (CSV, header row, one row per sample, columns in any order;
other columns are ignored; one file may hold several joints)::

    joint,time,motor_position,motor_torque
    1,0.00,0.0000123,0.0312
    1,0.01,0.0021004,0.0298
    ...

=================== ======== ===========================================
column              required meaning
=================== ======== ===========================================
``joint``           yes      joint number, 1-based integer
``motor_position``  yes      motor position, rad (motor side)
``motor_torque``    yes      motor torque, N m
``time``            no       sample time, s (kept, not used by the fit)
=================== ======== ===========================================

Friction file (CSV, as above)::

    joint,velocity,torque
    2,0.5,0.612
    2,-0.5,-0.598
    ...

=============== ======== ============================================
column          required meaning
=============== ======== ============================================
``joint``       yes      joint number, 1-based integer
``velocity``    yes      motor velocity, rad/s (motor side)
``torque``      yes      motor torque, N m
=============== ======== ============================================

In both files, messages count rows as in ``poses.csv``: row R is on file
line R + 1 (line 1 is the header); blank lines are skipped. Every malformed input raises
:class:`~graphcal.errors.DatasetError` with a one-line message naming the
file, and the row and column where there is one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from graphcal.data.tables import numeric_columns, read_table, readonly
from graphcal.errors import DatasetError, where
from graphcal.io import atomic_write

CLAMPING_COLUMNS = ("joint", "motor_position", "motor_torque")
FRICTION_COLUMNS = ("joint", "velocity", "torque")


def _read_table(path: Path | str, required: Sequence[str], optional: Sequence[str], kind: str
                ) -> tuple[Path, dict[str, np.ndarray], np.ndarray]:
    """Read a numeric CSV table: the named columns as float arrays, and the data rows.

    ``kind`` names the file in messages ("clamping", "friction"). Raises
    :class:`DatasetError` naming file, row and column on any problem.
    """
    path = Path(path)
    needs = ", ".join(required)
    if not path.is_file():
        raise DatasetError(f"{path}: {kind} file not found")
    header, body, rows = read_table(path, f"a {kind} file needs a header row {needs} and one row per sample")
    missing = [c for c in required if c not in header]
    if missing:
        raise DatasetError(
            f"{where(path, column=missing[0])}: missing from the header (line 1); "
            f"a {kind} file needs columns {needs}"
        )
    names = [*required, *(c for c in optional if c in header)]
    out = dict(zip(names, numeric_columns(path, header, body, rows, names).T))
    joint = out["joint"]
    bad = (joint != np.round(joint)) | (joint < 1)
    if bad.any():
        k = int(np.argmax(bad))
        raise DatasetError(
            f"{where(path, rows[k], 'joint')}: '{body[k][header.index('joint')].strip()}' "
            "is not a joint number (a 1-based integer)"
        )
    return path, out, rows


def _csv_text(header: Sequence[str], columns: Sequence[np.ndarray]) -> str:
    """CSV text with ints as ints and floats in their shortest round-trip form."""
    lines = [",".join(header)]
    for values in zip(*columns):
        lines.append(",".join(str(int(v)) if isinstance(v, (int, np.integer)) else repr(float(v)) for v in values))
    return "\n".join(lines) + "\n"


class _JointSamples:
    """What clamping and friction samples share: a ``joint`` array (N,) of 1-based joint numbers."""

    joint: np.ndarray

    @property
    def joints(self) -> tuple[int, ...]:
        """The joint numbers present, ascending."""
        return tuple(int(j) for j in np.unique(self.joint))


@dataclass(frozen=True, eq=False)
class ClampingData(_JointSamples):
    """Samples of a clamping experiment, motor side. All arrays (N,).

    Attributes
    ----------
    path : Path or None
        The file the samples came from.
    joint : (N,) int array
        1-based joint number of each sample.
    position : (N,) array, rad
        Motor position.
    torque : (N,) array, N m
        Motor torque.
    time : (N,) array, s, or None
        Sample times when the file has a ``time`` column.
    rows : (N,) int array
        Data row of each sample in the file (row R is file line R + 1).
    """

    path: Path | None
    joint: np.ndarray
    position: np.ndarray
    torque: np.ndarray
    time: np.ndarray | None
    rows: np.ndarray

    def write(self, path: Path | str) -> Path:
        """Write the samples as a clamping CSV file, atomically."""
        header = ["joint"] + (["time"] if self.time is not None else []) + ["motor_position", "motor_torque"]
        cols = [self.joint] + ([self.time] if self.time is not None else []) + [self.position, self.torque]
        return atomic_write(path, _csv_text(header, cols))


@dataclass(frozen=True, eq=False)
class FrictionData(_JointSamples):
    """Samples of a friction experiment, motor side. All arrays (N,).

    Attributes
    ----------
    path : Path or None
        The file the samples came from.
    joint : (N,) int array
        1-based joint number of each sample.
    velocity : (N,) array, rad/s
        Motor velocity.
    torque : (N,) array, N m
        Motor torque.
    rows : (N,) int array
        Data row of each sample in the file (row R is file line R + 1).
    """

    path: Path | None
    joint: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray
    rows: np.ndarray

    def write(self, path: Path | str) -> Path:
        """Write the samples as a friction CSV file, atomically."""
        return atomic_write(path, _csv_text(FRICTION_COLUMNS, [self.joint, self.velocity, self.torque]))


def load_clamping(path: Path | str) -> ClampingData:
    """Read and validate a clamping CSV file (format in the module docstring)."""
    path, cols, rows = _read_table(path, CLAMPING_COLUMNS, ("time",), "clamping")
    return ClampingData(
        path=path,
        joint=readonly(cols["joint"].astype(int)),
        position=readonly(cols["motor_position"]),
        torque=readonly(cols["motor_torque"]),
        time=readonly(cols["time"]) if "time" in cols else None,
        rows=readonly(rows),
    )


def load_friction(path: Path | str) -> FrictionData:
    """Read and validate a friction CSV file (format in the module docstring)."""
    path, cols, rows = _read_table(path, FRICTION_COLUMNS, (), "friction")
    return FrictionData(
        path=path,
        joint=readonly(cols["joint"].astype(int)),
        velocity=readonly(cols["velocity"]),
        torque=readonly(cols["torque"]),
        rows=readonly(rows),
    )


def source_name(data: ClampingData | FrictionData, kind: str) -> str:
    """How messages and reports name the samples: their file, else ``<{kind} data>``."""
    return str(data.path) if data.path is not None else f"<{kind} data>"


def per_joint(data: ClampingData | FrictionData, kind: str) -> list[tuple[int, np.ndarray, str]]:
    """(joint, sample mask, source name) for every joint of the samples, in ascending order.

    The loop shared by :func:`~graphcal.dynamics.clamping.fit_clamping` and
    :func:`~graphcal.dynamics.friction.fit_friction`; ``kind`` ("clamping",
    "friction") names samples that have no file.
    """
    name = source_name(data, kind)
    return [(j, data.joint == j, name) for j in data.joints]
