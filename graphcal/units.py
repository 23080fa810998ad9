"""Units: factors for reports, and the values a quantity can have in a real robot cell.

graphcal computes in SI (m, rad, N m) everywhere; only reports show mm, um,
mrad, urad and ppm, always labelled.

The plausibility table (:data:`LINK`, :data:`ROD`, :data:`POSITION`,
:data:`TRACKER`, :data:`ANGLE`, :data:`JOINT_ANGLE`, :data:`JOINT_NOISE`) is the one place that says how large a
length, a position, an angle or a joint noise can be. Every reader and every
flag checks its values against it (:meth:`Plausible.check`), so a value
written in mm where m is meant, or in degrees where rad is meant, is refused
with one line naming the quantity, the value and what it would be in the
unit it looks like, before any work is done. The bounds come from the
physics of industrial robots and their measurement, not from a dataset.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from graphcal.errors import GraphcalError

#: Metres to millimetres and to micrometres.
MM = 1e3
UM = 1e6
#: Radians to milliradians and to microradians.
MRAD = 1e3
URAD = 1e6
#: A ratio to parts per million.
PPM = 1e6


@dataclass(frozen=True)
class Plausible:
    """The magnitudes a quantity can have, in its SI ``unit``, and the unit mistake to name beyond them.

    A value is plausible when ``low <= |value| <= high`` (zero is plausible
    too unless ``positive``). Beyond ``likely`` (up to ``high``) it is
    possible but unlikely: a warning. ``mistake`` is the unit the value is
    likely written in instead and its factor to ``unit`` (mm: 1e-3 m,
    deg: pi/180 rad); ``reason`` says in a few words where the bounds come from.
    """

    quantity: str
    unit: str
    high: float
    reason: str
    mistake: tuple[str, float]
    low: float = 0.0
    positive: bool = False
    likely: float | None = None

    def plausible(self, values: float | np.ndarray) -> np.ndarray:
        """Per value (in :attr:`unit`): whether it is plausible (a bool array of ``values``' shape)."""
        v = np.asarray(values, dtype=float) if not isinstance(values, int) else np.asarray(as_float(values))
        with np.errstate(invalid="ignore"):
            size = np.abs(v)
            inside = np.isfinite(v) & (size >= self.low) & (size <= self.high)
            return inside & (v > 0) if self.positive else inside | (v == 0)

    def problem(self, value: float, what: str) -> str | None:
        """Why ``value`` (in :attr:`unit`) cannot be the ``what`` it is meant to be, or None when it can."""
        value = as_float(value)
        if self.plausible(value):
            return None
        stated = f"{what} {_number(value)} {self.unit}"
        if not math.isfinite(value):
            return f"{stated} is not a finite number"
        size = abs(value)
        if self.positive and not value > 0:
            return f"{stated} is not a plausible {self.quantity}: it must be positive ({self.reason})"
        if size < self.low:
            return f"{stated} is not a plausible {self.quantity} ({self.reason})"
        name, factor = self.mistake
        other = value * factor
        if self.mistaken(value):
            return (f"{stated} is not a plausible {self.quantity} ({self.reason}); "
                    f"in {name} it would be {_number(other)} {self.unit}")
        return f"{stated} is not a plausible {self.quantity} ({self.reason}), nor in {name}"

    def mistaken(self, value: float) -> bool:
        """Whether ``value`` is implausible as it is but plausible in the :attr:`mistake` unit."""
        size, other = abs(as_float(value)), abs(as_float(value) * self.mistake[1])
        return math.isfinite(size) and size > self.high and self.low <= other <= self.high

    def check(self, value: float, what: str, error: type[GraphcalError] = GraphcalError) -> float:
        """``value`` as a float when plausible, else ``error`` with :meth:`problem`'s line; warns when unlikely."""
        found = self.problem(value, what)
        if found is not None:
            raise error(found)
        value = as_float(value)
        if self.likely is not None and abs(value) > self.likely:
            name, factor = self.mistake
            warnings.warn(f"{what} {_number(value)} {self.unit} is an unlikely {self.quantity} ({self.reason}); "
                          f"in {name} it would be {_number(value * factor)} {self.unit}", stacklevel=2)
        return value


def as_float(value: float) -> float:
    """``value`` as a float; an integer beyond a float's range is +/- inf."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _number(value: float) -> str:
    return f"{value:.6g}"


#: A dimension of a robot or its tool: a DH a or d, a URDF joint origin, a tool or marker offset.
LINK = Plausible("length", "m", 5.0, "a length in a robot cell, a link, a tool or an offset, is at most 5 m",
                 ("mm", 1e-3))
#: A ball-bar rod, or the distance between two fixtures.
ROD = Plausible("length", "m", 5.0, "a ball-bar rod is 0.01 to 5 m", ("mm", 1e-3), low=0.01, positive=True)
#: A point in the robot's cell: a fixture centre, a base frame's origin, a tracker's measured position.
POSITION = Plausible("position", "m", 10.0, "a robot cell and the tracker measuring it are within 10 m",
                     ("mm", 1e-3))
#: A fixed angle: a DH angle, a base-frame rotation (rotation vector), a tool tilt.
ANGLE = Plausible("angle", "rad", 2.0 * math.pi, "an angle is at most a turn, 6.28 rad", ("deg", math.pi / 180))
#: A joint (encoder) noise std: from an encoder's resolution to three times the thesis's large case (N2, 1 mrad).
JOINT_NOISE = Plausible("joint noise", "rad", 3e-3, "a joint reading's noise std is 1e-9 to 3e-3 rad",
                        ("deg", math.pi / 180), low=1e-9, positive=True, likely=1e-3)
#: A revolute joint's position or limit: some wrists turn +/- 400 deg, continuous joints aside none turns 4 times.
JOINT_ANGLE = Plausible("joint angle", "rad", 8.0 * math.pi, "a revolute joint turns at most 4 turns each way, "
                        "25.1 rad", ("deg", math.pi / 180))
#: A tracker's measured position, in the tracker's frame: the tracker stands beside the robot it measures.
TRACKER = Plausible("tracker position", "m", 10.0, "a tracker measures a robot within 10 m of itself", ("mm", 1e-3))
