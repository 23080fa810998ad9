"""The set-up of an ``experiment.toml`` checked against what a robot cell can hold.

First against the plausibility table of :mod:`graphcal.units` (any cell:
a rod of 0.01-5 m, positions within 10 m, a joint noise an encoder can
have), then against the robot's own size
(:func:`graphcal.robot.geometry.unit_hint`); each refusal names the value
and what it would be in the unit it looks written in.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from graphcal.errors import DatasetError
from graphcal.robot.geometry import unit_hint
from graphcal.robot.model import RobotModel
from graphcal.units import JOINT_NOISE, POSITION, ROD


def check_setup(toml_path: Path, robot: RobotModel, rod_length: float, fixtures: Sequence, distances: Sequence,
               noise: Sequence[float]) -> None:
    """Refuse a rod length (m, 0: no rod), fixtures (``.id``, ``.centre`` m), fixture distances (``.between``,
    ``.distance`` m) or joint noise (rad, per joint) no cell, or no cell of ``robot``, can have."""
    values = [(ROD, rod_length, "[ballbar] rod_length")] if rod_length else []
    values += [(POSITION, c, f"[[fixture]] id {f.id}: centre {x}") for f in fixtures for x, c in zip("xyz", f.centre,
                                                                                                     strict=True)]
    values += [(ROD, d.distance, f"[[fixture_distance]] {d.between[0]}-{d.between[1]}: distance") for d in distances]
    per_joint = len(set(noise)) > 1
    values += [(JOINT_NOISE, v, "[joints] noise_sigma" + (f"[{j + 1}]" if per_joint else ""))
               for j, v in enumerate(noise)]
    for table, value, what in dict.fromkeys(values):  # a noise given once is checked once
        table.check(value, f"{toml_path}: {what}", DatasetError)
    lengths = [(rod_length, "[ballbar] rod_length")]
    lengths += [(float(np.linalg.norm(f.centre)), f"[[fixture]] id {f.id}: the centre's distance from the base")
                for f in fixtures]
    lengths += [(d.distance, f"[[fixture_distance]] {d.between[0]}-{d.between[1]}: distance") for d in distances]
    for length, what in lengths:
        hint = unit_hint(length, robot, what)
        if hint:
            raise DatasetError(f"{toml_path}: {hint}")
