"""The cell around the robot: floor, boxes, cylinders, the fixture's stand, the rod, the ball and the tool.

A cell file (``--cell cell.toml``) is TOML, every length in metres, in the
robot's base frame (z up)::

    floor = 0.0               # z of the floor (false: no floor)
    margin = 0.0              # a clearance below this counts as a collision

    [stand]                   # the fixture's stand: a vertical cylinder from the floor to the gimbal centre
    radius = 0.03             # 0: no stand

    [rod]                     # the ball-bar's rod: a capsule from the ball centre to the gimbal centre
    radius = 0.008

    [ball]                    # the tool ball: a sphere about the tool point
    radius = 0.0125

    [tool]                    # the tool: a capsule from the flange to the ball centre
    radius = 0.02

    [[box]]                   # an axis-aligned box, any number of them
    name = "table"
    min = [0.3, -0.6, 0.0]
    max = [0.9, -0.3, 0.4]

    [[cylinder]]              # a vertical cylinder, any number of them
    name = "pillar"
    centre = [-0.4, 0.4]      # x, y of its axis
    radius = 0.1
    z = [0.0, 2.0]            # bottom and top

Every key is optional; :data:`DEFAULT_CELL` is what a missing file or key
gives. A misspelt key is refused with the right name, and so is a length
that cannot be metres in a robot cell (a box given in mm).
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from graphcal.errors import GraphcalError
from graphcal.io import read_text
from graphcal.units import as_float


class CellError(GraphcalError):
    """A cell file is missing or malformed, or the set-up does not fit in the cell."""


#: No cell coordinate or size may exceed this, m: a larger number is a length given in mm.
LARGEST_LENGTH = 20.0


@dataclass(frozen=True)
class Box:
    """An axis-aligned box from ``lower`` to ``upper`` (x, y, z), m, base frame."""

    name: str
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder: axis through ``centre`` (x, y), ``radius``, from ``bottom`` to ``top`` (z), m."""

    name: str
    centre: tuple[float, float]
    radius: float
    bottom: float
    top: float


@dataclass(frozen=True)
class Cell:
    """The robot's cell and the ball-bar's parts, m (see the module docstring for the file format).

    Attributes
    ----------
    floor : float or None
        z of the floor, base frame (None: no floor).
    margin : float
        Clearance below which two bodies count as colliding, m.
    stand_radius, rod_radius, ball_radius, tool_radius : float
        The fixture's stand (0: none), the rod, the ball and the tool (flange to ball), m.
    boxes, cylinders : tuples of Box and Cylinder
        The obstacles.
    origin : str
        The file the cell was read from (or ``<default cell>``), for messages.
    """

    floor: float | None = 0.0
    margin: float = 0.0
    stand_radius: float = 0.03
    rod_radius: float = 0.008
    ball_radius: float = 0.0125
    tool_radius: float = 0.02
    boxes: tuple[Box, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    origin: str = field(default="<default cell>", compare=False)


#: The cell without a file: the floor at z = 0 of the base frame, the fixture's stand, rod, ball and tool.
DEFAULT_CELL = Cell()

_TOP_KEYS = ("floor", "margin", "stand", "rod", "ball", "tool", "box", "cylinder")
_PART_KEYS = ("radius",)
_BOX_KEYS = ("name", "min", "max")
_CYLINDER_KEYS = ("name", "centre", "radius", "z")


def _refuse_unknown(table: Mapping[str, Any], known: tuple[str, ...], where: str, origin: str) -> None:
    """A key not in ``known`` is refused, naming the closest known key."""
    for key in table:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
            hint = f"; did you mean '{close[0]}'?" if close else f" (known: {', '.join(known)})"
            raise CellError(f"{origin}: unknown key '{key}' in {where}{hint}")


def _length(value: Any, what: str, origin: str, *, non_negative: bool = False) -> float:
    """A finite length in m (``non_negative``: >= 0); a number too large for metres is named as mm."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CellError(f"{origin}: {what} must be a number (m), got {value!r}")
    value = as_float(value)  # an integer beyond a float is infinite, refused next
    if not math.isfinite(value):
        raise CellError(f"{origin}: {what} must be finite, got {value}")
    if non_negative and value < 0:
        raise CellError(f"{origin}: {what} {value:g} m is negative; a size is zero or positive")
    if abs(value) > LARGEST_LENGTH:
        raise CellError(f"{origin}: {what} {value:g} m is beyond {LARGEST_LENGTH:g} m: cell lengths are in metres "
                        f"(in mm it would be {value / 1000:g} m)")
    return value


def _lengths(value: Any, n: int, what: str, origin: str) -> tuple[float, ...]:
    """A list of ``n`` lengths, m."""
    if not isinstance(value, list) or len(value) != n:
        raise CellError(f"{origin}: {what} must be a list of {n} numbers (m), got {value!r}")
    return tuple(_length(v, f"{what}[{k}]", origin) for k, v in enumerate(value))


def _part_radius(data: Mapping[str, Any], key: str, default: float, origin: str) -> float:
    """``[key] radius``: the radius of the stand, rod, ball or tool, m."""
    table = data.get(key, {})
    if not isinstance(table, dict):
        raise CellError(f"{origin}: '{key}' must be a table ([{key}] with radius = ...)")
    _refuse_unknown(table, _PART_KEYS, f"[{key}]", origin)
    return _length(table.get("radius", default), f"[{key}] radius", origin, non_negative=True)


def _name(item: Mapping[str, Any], kind: str, k: int, origin: str) -> str:
    name = item.get("name", f"{kind} {k + 1}")
    if not isinstance(name, str) or not name:
        raise CellError(f"{origin}: [[{kind}]] {k + 1}: 'name' must be a non-empty string")
    return name


def _boxes(data: Mapping[str, Any], origin: str) -> tuple[Box, ...]:
    boxes = []
    for k, item in enumerate(_tables(data, "box", origin)):
        _refuse_unknown(item, _BOX_KEYS, f"[[box]] {k + 1}", origin)
        name = _name(item, "box", k, origin)
        for key in ("min", "max"):
            if key not in item:
                raise CellError(f"{origin}: box '{name}' needs '{key}' = [x, y, z] (m)")
        lo = _lengths(item["min"], 3, f"box '{name}' min", origin)
        hi = _lengths(item["max"], 3, f"box '{name}' max", origin)
        for axis, a, b in zip("xyz", lo, hi, strict=True):
            if not a < b:
                raise CellError(f"{origin}: box '{name}': min {axis} {a:g} m is not below max {axis} {b:g} m")
        boxes.append(Box(name, lo, hi))  # type: ignore[arg-type]
    return tuple(boxes)


def _cylinders(data: Mapping[str, Any], origin: str) -> tuple[Cylinder, ...]:
    cylinders = []
    for k, item in enumerate(_tables(data, "cylinder", origin)):
        _refuse_unknown(item, _CYLINDER_KEYS, f"[[cylinder]] {k + 1}", origin)
        name = _name(item, "cylinder", k, origin)
        for key in ("centre", "radius", "z"):
            if key not in item:
                raise CellError(f"{origin}: cylinder '{name}' needs '{key}'"
                                + {"centre": " = [x, y] (m)", "radius": " (m)", "z": " = [bottom, top] (m)"}[key])
        centre = _lengths(item["centre"], 2, f"cylinder '{name}' centre", origin)
        radius = _length(item["radius"], f"cylinder '{name}' radius", origin, non_negative=True)
        bottom, top = _lengths(item["z"], 2, f"cylinder '{name}' z", origin)
        if not bottom < top:
            raise CellError(f"{origin}: cylinder '{name}': bottom z {bottom:g} m is not below top z {top:g} m")
        cylinders.append(Cylinder(name, centre, radius, bottom, top))  # type: ignore[arg-type]
    return tuple(cylinders)


def _tables(data: Mapping[str, Any], key: str, origin: str) -> list[Mapping[str, Any]]:
    items = data.get(key, [])
    if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
        raise CellError(f"{origin}: '{key}' must be an array of tables ([[{key}]])")
    return items


def cell_from_dict(data: Mapping[str, Any], origin: str) -> Cell:
    """A :class:`Cell` from parsed cell-TOML data; ``origin`` names the file in messages."""
    _refuse_unknown(data, _TOP_KEYS, "the cell file", origin)
    d = DEFAULT_CELL
    floor_value = data.get("floor", d.floor)
    floor = None if floor_value is False else _length(floor_value, "'floor'", origin)
    margin = _length(data.get("margin", d.margin), "'margin'", origin, non_negative=True)
    boxes, cylinders = _boxes(data, origin), _cylinders(data, origin)
    names = [b.name for b in boxes] + [c.name for c in cylinders]
    taken = {"floor", "stand", "rod", "ball", "tool"}
    clash = sorted({n for n in names if names.count(n) > 1 or n in taken})
    if clash:
        raise CellError(f"{origin}: obstacle name '{clash[0]}' is used twice or names a part of the set-up")
    return Cell(floor=floor, margin=margin, stand_radius=_part_radius(data, "stand", d.stand_radius, origin),
                rod_radius=_part_radius(data, "rod", d.rod_radius, origin),
                ball_radius=_part_radius(data, "ball", d.ball_radius, origin),
                tool_radius=_part_radius(data, "tool", d.tool_radius, origin),
                boxes=boxes, cylinders=cylinders, origin=origin)


def load_cell(path: "Cell | Path | str | None") -> Cell:
    """The cell described by the TOML file at ``path`` (None: :data:`DEFAULT_CELL`; a Cell: itself).

    Raises :class:`CellError` naming the file and the key for anything malformed.
    """
    if path is None:
        return DEFAULT_CELL
    if isinstance(path, Cell):
        return path
    path = Path(path)
    if not path.is_file():
        raise CellError(f"{path}: cell file not found")
    try:
        data = tomllib.loads(read_text(path, CellError))
    except tomllib.TOMLDecodeError as exc:
        raise CellError(f"{path}: TOML syntax error: {exc}") from None
    return cell_from_dict(data, str(path))
