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

In both files, messages count rows as in ``poses.csv`` (:mod:`graphcal.data.tables`):
row R is the R-th data row (blank lines are skipped and not counted), and
the message gives its file line beside it. Every malformed input raises
:class:`~graphcal.errors.DatasetError` with a one-line message naming the
file, and the row and column where there is one.

Angles in degrees are refused (:func:`~graphcal.data.tables.degrees_hint`):
a clamping sweep whose motor position spans more than one motor turn
(:data:`CLAMPED_SPAN`, 2 pi rad) while the tool is clamped, or a friction
velocity beyond :data:`MAX_MOTOR_SPEED` (2000 rad/s, about 19,000 rpm:
faster than a robot's servo motors run), is read as degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from graphcal.data.tables import Table, degrees_hint, read_table, readonly
from graphcal.errors import DatasetError
from graphcal.io import atomic_write

CLAMPING_COLUMNS = ("joint", "motor_position", "motor_torque")
FRICTION_COLUMNS = ("joint", "velocity", "torque")
#: Largest motor travel (rad) of one joint's clamping sweep: the tool is clamped, so more than a
#: motor turn is a file in degrees (a sweep of +-0.2 rad is 23 "rad" in degrees).
CLAMPED_SPAN = 2 * math.pi
#: Fastest motor speed (rad/s, motor side) a friction file may hold: about 19,000 rpm, beyond the
#: servo motors of robot arms (3,000-6,000 rpm); a sweep to 300 rad/s is 17,000 "rad/s" in degrees.
MAX_MOTOR_SPEED = 2000.0
#: Largest joint number a file may name (a robot arm has a handful).
MAX_JOINT = 99


def _read_table(path: Path | str, required: Sequence[str], optional: Sequence[str], kind: str
                ) -> tuple[Table, dict[str, np.ndarray]]:
    """Read a numeric CSV table: the table and its named columns as float arrays.

    ``kind`` names the file in messages ("clamping", "friction"). Raises
    :class:`DatasetError` naming file, row and column on any problem.
    """
    path = Path(path)
    needs = ", ".join(required)
    if not path.is_file():
        raise DatasetError(f"{path}: {kind} file not found")
    table = read_table(path, f"a {kind} file needs a header row {needs} and one row per sample")
    missing = [c for c in required if c not in table.header]
    if missing:
        raise table.missing(missing[0], f"a {kind} file needs columns {needs}")
    names = [*required, *(c for c in optional if c in table.header)]
    out = dict(zip(names, table.numeric(names).T, strict=True))
    joint = out["joint"]
    bad = (joint != np.round(joint)) | (joint < 1) | (joint > MAX_JOINT)
    if bad.any():
        k = int(np.argmax(bad))
        raise DatasetError(f"{table.where(k, 'joint')}: '{table.cell(k, 'joint')}' is not a joint number "
                           f"(a 1-based integer up to {MAX_JOINT})")
    return table, out


def _check_clamped_span(table: Table, joint: np.ndarray, position: np.ndarray) -> None:
    """Refuse a joint whose motor moves more than :data:`CLAMPED_SPAN` while clamped: degrees, not rad."""
    for j in np.unique(joint):
        idx = np.flatnonzero(joint == j)
        with np.errstate(over="ignore", invalid="ignore"):  # 1e308 - -1e308: inf, refused below
            span = float(np.max(position[idx]) - np.min(position[idx]))
            far = np.abs(position[idx] - np.median(position[idx]))
        hint = degrees_hint(span, CLAMPED_SPAN, f"joint {int(j)}'s motor_position spans {span:.6g} rad, more "
                            f"than a motor turn ({CLAMPED_SPAN:.4g} rad) with the tool clamped")
        if hint:
            k = int(idx[np.argmax(far)])
            raise DatasetError(f"{table.where(k, 'motor_position')}: {hint}")


def _check_motor_speed(table: Table, velocity: np.ndarray) -> None:
    """Refuse a velocity beyond :data:`MAX_MOTOR_SPEED`: a file in degrees per second."""
    k = int(np.argmax(np.abs(velocity)))
    v = float(velocity[k])
    hint = degrees_hint(v, MAX_MOTOR_SPEED, f"velocity {v:.6g} rad/s is faster than a robot motor runs "
                        f"({MAX_MOTOR_SPEED:g} rad/s, {MAX_MOTOR_SPEED * 30 / math.pi:,.0f} rpm)", unit="rad/s")
    if hint:
        raise DatasetError(f"{table.where(k, 'velocity')}: {hint}")


def _csv_text(header: Sequence[str], columns: Sequence[np.ndarray]) -> str:
    """CSV text with ints as ints and floats in their shortest round-trip form."""
    lines = [",".join(header)]
    for values in zip(*columns, strict=True):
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
        Data row of each sample in the file, from 1 (blank lines not counted).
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
        Data row of each sample in the file, from 1 (blank lines not counted).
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
    table, cols = _read_table(path, CLAMPING_COLUMNS, ("time",), "clamping")
    _check_clamped_span(table, cols["joint"], cols["motor_position"])
    return ClampingData(
        path=table.path,
        joint=readonly(cols["joint"].astype(int)),
        position=readonly(cols["motor_position"]),
        torque=readonly(cols["motor_torque"]),
        time=readonly(cols["time"]) if "time" in cols else None,
        rows=readonly(table.rows),
    )


def load_friction(path: Path | str) -> FrictionData:
    """Read and validate a friction CSV file (format in the module docstring)."""
    table, cols = _read_table(path, FRICTION_COLUMNS, (), "friction")
    _check_motor_speed(table, cols["velocity"])
    return FrictionData(
        path=table.path,
        joint=readonly(cols["joint"].astype(int)),
        velocity=readonly(cols["velocity"]),
        torque=readonly(cols["torque"]),
        rows=readonly(table.rows),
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
