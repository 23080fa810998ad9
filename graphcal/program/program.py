"""Ball-bar programs (thesis 4.2, Figs 4.4-4.6): the :class:`Program`, :func:`make_program`, the program CSV.

A program is what the robot runs while its tool ball is tied to the fixture
by the rod: joint targets of the nominal robot, all on the ball-bar sphere
(centre = fixture, radius = rod length). It is made in three steps, one
module each:

1. **Targets** (:func:`graphcal.program.spirals.plan_targets`): dock,
   spirals joined by transport paths on the sphere, dock, with a schedule
   of the tool's tilt from the rod and of the last joint's roll.
2. **Inverse kinematics** of the nominal model along them
   (:func:`graphcal.program.follow.track_path`), on one arm configuration
   inside the joint limits; :func:`graphcal.program.passes.solve_path` makes the :class:`Program`.
   Targets that cannot be reached are left out and listed in
   :attr:`Program.unreachable`, in the CSV and RAPID headers and, counted
   by cause, on the command line, never dropped silently. A program whose
   dock is unreachable cannot be completed (:attr:`Program.incomplete`);
   the command line refuses it.
3. **Export**: :meth:`Program.rapid` writes a RAPID module
   (:mod:`graphcal.program.rapid`, whose
   :func:`~graphcal.program.rapid.parse_rapid` reads it back);
   :meth:`Program.csv` writes the same program in radians (columns
   ``q1..q6, kind, spiral, target``, with the set-up in ``#`` header
   lines); :func:`load_program` reads it.

:func:`make_program` does all three. The shadow robot (nominal plus errors)
runs a program in :func:`graphcal.simulation.program_run.simulate_program`;
only the spiral targets are recorded poses.

SI units throughout (m, rad); degrees only in the RAPID text.
"""

from __future__ import annotations

import html
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from graphcal.data.dataset import limit_violation
from graphcal.errors import GraphcalError
from graphcal.io import atomic_write, read_text
from graphcal.lazy import pandas as pd
from graphcal.program.options import ProgramError
from graphcal.program.rapid import rapid_module
from graphcal.program.spirals import FREE_KINDS, KINDS, TargetPath
from graphcal.program.tracking import Unreachable, excursion, tool_tilts
from graphcal.protocol import Reportable
from graphcal.robot.kinematics import tool_positions
from graphcal.robot.model import RobotModel

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.cell.check import CollisionCheck
from graphcal.robot.files import has_urdf_suffix, load_robot
from graphcal.units import JOINT_ANGLE, LINK, POSITION, ROD


@dataclass(frozen=True, eq=False)
class Program(Reportable):
    """Joint targets of a ball-bar program, in the order the robot runs them.

    Attributes
    ----------
    robot : str
        Robot spec (built-in name or TOML path) the joints are for.
    fixture : (3,) tuple, m
        Fixture (sphere) centre the program was made for.
    rod_length : float, m
        Rod length (sphere radius) the program was made for.
    joints : (N, n) array, rad
        Joint targets of the nominal model.
    kinds : tuple of str, length N
        ``"dock"``, ``"transport"`` or ``"spiral"`` per target.
    spiral : (N,) int array
        Spiral index per target (0-based), -1 for transport and dock.
    target : (N,) int array
        Index of each target in the planned path (gaps are unreachable targets).
    n_planned : int
        Number of planned targets.
    unreachable : tuple of Unreachable
        Planned targets left out, with the reason.
    path : TargetPath or None
        The planned targets (for plots); None for a program read from CSV.
    """

    robot: str
    fixture: tuple[float, float, float]
    rod_length: float
    joints: np.ndarray
    kinds: tuple[str, ...]
    spiral: np.ndarray
    target: np.ndarray
    n_planned: int
    unreachable: tuple[Unreachable, ...] = ()
    path: TargetPath | None = None
    #: per target the wrist configuration: 0 as the IK planned it, 1 flipped (``q4 +/- pi, -q5, q6 +/- pi``)
    wrist: np.ndarray | None = None
    #: why the program runs its spirals in one wrist configuration only, when asked for both ("" otherwise)
    wrist_note: str = ""
    #: per target the pass (0-based): between passes the robot leaves the ball-bar in its dock, changes its
    #: configuration and takes it again; None: a new pass wherever the wrist configuration changes
    passes: np.ndarray | None = None
    #: why the spirals are split into passes, and which were left out ("" when they run in one pass)
    pass_note: str = ""
    #: how the recorded targets were chosen among the planned spiral targets ("" when all are recorded)
    choice_note: str = ""
    #: the ball centre in the last link's frame (m) the program was planned for; None: the robot file's ``tool``
    tool: tuple[float, float, float] | None = None
    #: what the planner predicted for the program (report lines, also in the CSV header); () when nothing
    prediction_note: tuple[str, ...] = ()
    #: a URDF robot's tip link (the ball) and base link (None: the URDF's root); None for other robots
    tip: str | None = None
    base: str | None = None
    #: its collision check in the cell it was planned for (:func:`graphcal.program.collision.avoid_collisions`,
    #: which re-planned it); None when it was not checked
    collision: CollisionCheck | None = None

    def __post_init__(self) -> None:
        q = np.asarray(self.joints, dtype=float)
        if q.ndim != 2 or q.shape[0] == 0:
            raise ProgramError(f"a program needs (N, n_joints) joints with N >= 1, got shape {q.shape}")
        object.__setattr__(self, "joints", q)
        object.__setattr__(self, "spiral", np.asarray(self.spiral, dtype=int))
        object.__setattr__(self, "target", np.asarray(self.target, dtype=int))
        object.__setattr__(self, "fixture", tuple(float(v) for v in self.fixture))
        if self.tool is not None:
            tool = tuple(float(v) for v in self.tool)
            if len(tool) != 3 or not all(math.isfinite(v) for v in tool):
                raise ProgramError(f"a program's tool must be three finite numbers X, Y, Z (m), got {self.tool}")
            object.__setattr__(self, "tool", tool)
        object.__setattr__(self, "prediction_note", tuple(self.prediction_note))
        if not (len(self.kinds) == q.shape[0] == self.spiral.size == self.target.size):
            raise ProgramError("program joints, kinds, spiral and target have different lengths")
        bad = sorted(set(self.kinds) - set(KINDS))
        if bad:
            raise ProgramError(f"unknown target kind '{bad[0]}' (use {', '.join(KINDS)})")
        wrist = np.zeros(q.shape[0], dtype=int) if self.wrist is None else np.asarray(self.wrist, dtype=int)
        if wrist.shape != (q.shape[0],) or not np.isin(wrist, (0, 1)).all():
            raise ProgramError("program wrist configurations must be 0 or 1, one per target")
        object.__setattr__(self, "wrist", wrist)
        changes = np.concatenate([[0], np.cumsum(wrist[1:] != wrist[:-1])])
        passes = changes if self.passes is None else np.asarray(self.passes, dtype=int)
        if passes.shape != (q.shape[0],) or (passes.size and (passes[0] != 0 or np.any(np.diff(passes) < 0)
                                                              or np.any(np.diff(passes) > 1))):
            raise ProgramError("program passes must count up from 0 in steps of 1, one per target")
        free = np.array([k in FREE_KINDS for k in self.kinds], dtype=bool)
        if np.any((wrist[1:] != wrist[:-1]) & (passes[1:] == passes[:-1]) & ~(free[1:] & free[:-1])):
            raise ProgramError("the wrist configuration changes inside a pass (it may change only at the dock, "
                               "between the tool's retract from the docked ball and its approach to the next)")
        object.__setattr__(self, "passes", passes)

    # ------------------------------------------------------------ basics
    @property
    def n_targets(self) -> int:
        """Number of exported joint targets."""
        return int(self.joints.shape[0])

    @property
    def recorded(self) -> np.ndarray:
        """(N,) bool mask of the targets that are recorded poses (the spiral targets)."""
        return np.array([k == "spiral" for k in self.kinds])

    @property
    def free(self) -> np.ndarray:
        """(N,) bool mask of the targets where the ball-bar is left in its dock (the tool's retract from it and
        approach to the next dock, off the sphere)."""
        return np.array([k in FREE_KINDS for k in self.kinds], dtype=bool)

    @property
    def n_passes(self) -> int:
        """Number of dock-to-dock passes (the ball-bar is left in its dock and taken again between them)."""
        return int(self.passes[-1]) + 1

    @property
    def pass_starts(self) -> np.ndarray:
        """(N,) bool: the targets where a new pass begins (the first target of every pass after the first)."""
        return np.concatenate([[False], self.passes[1:] != self.passes[:-1]])

    @property
    def n_spirals(self) -> int:
        return int(self.spiral.max() + 1) if (self.spiral >= 0).any() else 0

    @property
    def n_recorded(self) -> int:
        """Number of recorded poses (spiral targets) in the program."""
        return self.kinds.count("spiral")

    @property
    def n_planned_recorded(self) -> int:
        """Number of planned spiral targets: the recorded ones plus those left out."""
        return self.n_recorded + sum(u.kind == "spiral" for u in self.unreachable)

    @property
    def incomplete(self) -> str:
        """Why the robot cannot run the program from its dock back to its dock ("" when it can).

        The ball-bar is attached and released at the dock, so a program
        whose first or last planned target (the dock) is unreachable would
        start, or leave the robot, somewhere on the sphere with the rod
        attached. Targets left out between the docks are harmless: the
        move between the kept targets around them is checked like any other.
        """
        lost = {u.target: u for u in self.unreachable}
        problems = []
        if self.n_targets and int(self.target[0]) != 0:
            reason = f" ({lost[0].reason})" if 0 in lost else ""
            problems.append(f"the start dock (target 0) is unreachable{reason}, so the program would start at "
                            f"target {int(self.target[0])} ({self.kinds[0]})")
        end = self.n_planned - 1
        if self.n_targets and int(self.target[-1]) != end:
            reason = f" ({lost[end].reason})" if end in lost else ""
            problems.append(f"the end dock (target {end}) is unreachable{reason}, so the robot would stop at "
                            f"target {int(self.target[-1])} ({self.kinds[-1]}) with the rod attached")
        if not problems:
            return ""
        return ("the program cannot be completed: " + "; ".join(problems)
                + ". Move the fixture, or choose other spiral or dock directions")

    def model(self) -> RobotModel:
        """The nominal robot model the program was made for (with its :attr:`tool`, when it has one)."""
        model = load_robot(self.robot, **self.links)
        return model if self.tool is None else replace(model, tool=self.tool)

    @property
    def links(self) -> dict[str, str]:
        """``{"tip": ..., "base": ...}`` of a URDF robot's program, as given (for ``load_robot``)."""
        return {k: v for k, v in (("tip", self.tip), ("base", self.base)) if v is not None}

    def sphere_error(self, model: RobotModel | None = None) -> np.ndarray:
        """``||p(q) - c|| - l`` (N,) in m of ``model``'s tool ball (default: nominal) at every target."""
        model = self.model() if model is None else model
        return np.linalg.norm(tool_positions(model, self.joints) - np.asarray(self.fixture), axis=1) - self.rod_length

    def tool_tilt(self, model: RobotModel | None = None) -> np.ndarray:
        """Angle (N,) rad between the tool z axis and the rod (ball -> fixture) at every target."""
        return tool_tilts(self.model() if model is None else model, self.joints, self.fixture)

    # ------------------------------------------------------------ protocol
    def report(self) -> str:
        """A few lines: recorded poses planned and kept, targets per kind, targets left out counted by cause.

        Each target left out is listed with its reason when there are at
        most :data:`LIST_UNREACHABLE` of them; beyond that they are counted
        by cause with their target ranges (every reason is in the CSV and
        RAPID headers). A program that cannot be completed says why last.
        """
        counts = {k: self.kinds.count(k) for k in KINDS}
        model = self.model()
        err = np.abs(self.sphere_error(model))[~self.free]
        lost_recorded = self.n_planned_recorded - self.n_recorded
        lines = [
            f"program for {self.robot}: fixture [{', '.join(f'{v:.4f}' for v in self.fixture)}] m, "
            f"rod {self.rod_length:.4f} m, tool [{', '.join(f'{v:.4f}' for v in model.tool)}] m (ball centre in the "
            f"last link's frame{'' if self.tool is not None else FILE_TOOL})",
            f"  recorded poses: {self.n_recorded} of {self.n_planned_recorded} planned spiral targets kept"
            + (f", {lost_recorded} left out (causes below)" if lost_recorded else ""),
            f"  {self.n_targets} of {self.n_planned} planned targets exported: {counts['spiral']} spiral "
            f"(recorded) in {self.n_spirals} spirals, {counts['transport']} transport, {counts['dock']} dock"
            + (f", {counts['retract']} retract and {counts['approach']} approach (off the sphere, the ball-bar in "
               "its dock)" if self.free.any() else ""),
            f"  nominal tool ball on the sphere to {err.max():.1e} m; joints inside the limits: "
            f"{'yes' if model.within_limits(self.joints).all() else 'NO'}",
        ]
        if self.n_targets > 1:
            # the change of configuration at the dock, and the tool's moves off the docked ball, are no moves on
            # the sphere
            within = ~self.pass_starts[1:] & ~self.free[1:] & ~self.free[:-1]
            off = excursion(model, self.joints, np.asarray(self.fixture), self.rod_length)[within]
            lines.append(f"  largest excursion of the ball off the sphere between targets (joint-space "
                         f"midpoint): {off.max():.1e} m")
        lines += self._wrist_lines()
        if self.unreachable:
            lines.append(f"  {len(self.unreachable)} unreachable target(s) left out, by cause:")
            lines += [f"    {line}" for line in _by_cause(self.unreachable)]
            if len(self.unreachable) <= LIST_UNREACHABLE:
                lines += [f"    {u}" for u in self.unreachable]
        else:
            lines.append("  unreachable targets: none")
        if self.incomplete:
            lines.append(f"  NOT COMPLETE: {self.incomplete}")
        lines += [f"  {line}" for line in self.prediction_note]
        return "\n".join(lines) + "\n"

    def _wrist_lines(self) -> list[str]:
        """Which wrist configuration each spiral uses (and why only one, when both were asked for)."""
        lines = []
        n = self.joints.shape[1]  # the wrist joint is the one before the last (q5 of a six-axis arm)
        other = "flipped: q4 +/- 180 deg, -q5, q6 +/- 180 deg" if n == 6 else "the other configuration"
        for config, label in ((0, "as planned"), (1, other)):
            sel = (self.wrist == config) & (self.spiral >= 0)
            if sel.any():
                qw = np.degrees(self.joints[sel, n - 2])
                lines.append(f"  wrist {label}: spirals {_ranges(sorted(set(self.spiral[sel].tolist())))}, "
                             f"q{n - 1} {qw.min():.0f} .. {qw.max():.0f} deg")
        if self.n_passes > 1:
            flip = " (or flips its wrist: the same flange pose)" if self.wrist.any() else ""
            lines.append(f"  {self.n_passes} passes from the dock back to the dock: between two passes the robot "
                         f"leaves the ball-bar in its dock, changes its configuration{flip} and takes it again "
                         "(a Stop in the RAPID module)")
        if self.wrist_note:
            lines.append(f"  {'one wrist configuration only' if not self.wrist.any() else 'wrist'}: "
                         f"{self.wrist_note}")
        if self.pass_note:
            lines.append(f"  passes: {self.pass_note}")
        if self.choice_note:
            lines.append(f"  recorded targets: {self.choice_note}")
        return lines

    def table(self) -> pd.DataFrame:
        """One row per exported target, in the order the robot runs them.

        Index ``index`` (0 .. N-1, the program order). Columns: ``kind``,
        ``spiral`` (-1 for transport and dock), ``target`` (index in the
        planned path), ``recorded`` (bool), ``wrist`` (0 as planned, 1 flipped), ``pass`` (0-based),
        ``q1 .. qn`` (rad),
        ``sphere_error`` (m, :meth:`sphere_error` of the nominal robot) and
        ``tool_tilt`` (rad, :meth:`tool_tilt`).
        """
        model = self.model()
        columns = {"kind": list(self.kinds), "spiral": self.spiral, "target": self.target, "recorded": self.recorded,
                   "wrist": self.wrist, "pass": self.passes}
        columns.update({f"q{j + 1}": self.joints[:, j] for j in range(self.joints.shape[1])})
        columns.update(sphere_error=self.sphere_error(model), tool_tilt=self.tool_tilt(model))
        return pd.DataFrame(columns, index=pd.RangeIndex(self.n_targets, name="index"))

    def _repr_html_(self) -> str:
        """The report, then the first and last rows of the table (a program has hundreds of targets)."""
        return f"<pre>{html.escape(self.report())}</pre>\n{self.table().to_html(max_rows=20)}"

    # ------------------------------------------------------------ export
    def rapid(self, module: str = "GraphcalBallbar", speed: str = "v50", transport_speed: str = "v100",
              tool: str = "tool0") -> str:
        """The program as a RAPID module (:func:`graphcal.program.rapid.rapid_module`).

        One ``CONST jointtarget`` per target (axes in degrees, printed to
        1e-6 deg; external axes 9E9), and a ``PROC main()`` that runs
        ``MoveAbsJ`` through them in order: recorded spiral targets and
        the dock at ``speed`` with zone ``fine`` (the robot stops there),
        transport targets at ``transport_speed`` with zone ``z5``.
        """
        return rapid_module(self, module, speed, transport_speed, tool)

    def csv(self) -> str:
        """The program as CSV: ``#`` set-up lines, then ``q1..qn`` (rad), ``kind``, ``spiral``, ``target``."""
        n = self.joints.shape[1]
        lines = [
            "# graphcal ball-bar program (joints in rad)",
            f"# robot = {self.robot}",
            *[f"# {k} = {v}" for k, v in self.links.items()],
            f"# fixture = {', '.join(repr(v) for v in self.fixture)}",
            f"# rod_length = {self.rod_length!r}",
            *([f"# tool = {', '.join(repr(v) for v in self.tool)}"] if self.tool is not None else []),
            f"# planned = {self.n_planned}",
            f"# unreachable = {len(self.unreachable)}",
        ]
        lines += [f"# unreachable {u}" for u in self.unreachable]
        if self.wrist_note:
            lines.append(f"# wrist_note = {self.wrist_note}")
        for key in ("pass_note", "choice_note"):
            if getattr(self, key):
                lines.append(f"# {key} = {getattr(self, key)}")
        lines += [f"# prediction: {line}" for line in self.prediction_note]
        lines.append(",".join([f"q{i + 1}" for i in range(n)] + ["kind", "spiral", "target", "wrist", "pass"]))
        for row, kind, sp, tg, w, ps in zip(self.joints, self.kinds, self.spiral, self.target, self.wrist,
                                            self.passes, strict=True):
            lines.append(",".join([repr(float(v)) for v in row]
                                  + [kind, str(int(sp)), str(int(tg)), str(int(w)), str(int(ps))]))
        return "\n".join(lines) + "\n"

    def write_rapid(self, path: Path | str, module: str = "GraphcalBallbar") -> Path:
        """Write :meth:`rapid` to ``path`` atomically."""
        return atomic_write(path, self.rapid(module))

    def write_csv(self, path: Path | str) -> Path:
        """Write :meth:`csv` to ``path`` atomically."""
        return atomic_write(path, self.csv())


#: how :meth:`Program.report` says the tool is the robot file's
FILE_TOOL = ", the robot file's"
#: :meth:`Program.report` lists every target left out, with its reason, up to this many.
LIST_UNREACHABLE = 12


def _ranges(values: Sequence[int]) -> str:
    """Sorted integers as ranges: ``[3, 4, 5, 9]`` -> ``"3-5, 9"``."""
    out: list[str] = []
    values = sorted(values)
    start = prev = values[0]
    for v in [*values[1:], None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return ", ".join(out)


def _by_cause(unreachable: Sequence[Unreachable]) -> list[str]:
    """One line per cause: how many targets of each kind it left out, and their planned indices."""
    groups: dict[str, list[Unreachable]] = {}
    for u in unreachable:
        groups.setdefault(u.cause, []).append(u)
    lines = []
    for cause, items in sorted(groups.items(), key=lambda item: -len(item[1])):
        kinds = [f"{n} {k}" for k in KINDS[::-1] if (n := sum(u.kind == k for u in items))]
        lines.append(f"{len(items)} {cause} ({', '.join(kinds)}): targets {_ranges([u.target for u in items])}")
    return lines


# ------------------------------------------------------------------ CSV in
_UNREACHABLE_RE = re.compile(r"^target (\d+) \((?:spiral (\d+)|(dock|transport))\): (.*)$")


def _read_program_csv(path: Path, text: str | None = None,
                      ) -> tuple[dict[str, str], list[Unreachable], list[str], list[list[str]]]:
    """The ``#`` set-up lines, the unreachable targets, the header and the rows of a program CSV (the file
    ``path``, or ``text`` when given, ``path`` then naming it in messages).

    Each row's cells are followed by its line number in the file.
    """
    meta: dict = {}  # key -> value; "prediction" -> its lines
    unreachable: list[Unreachable] = []
    rows: list[list[str]] = []
    header: list[str] | None = None
    for number, raw in enumerate((read_text(path, ProgramError) if text is None else text).splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line[1:].strip()
            if body.startswith("prediction:"):
                meta.setdefault("prediction", []).append(body[len("prediction:"):].removeprefix(" "))
            elif body.startswith("unreachable target"):
                m = _UNREACHABLE_RE.match(body[len("unreachable "):])
                if m:
                    sp = int(m.group(2)) if m.group(2) is not None else -1
                    unreachable.append(Unreachable(int(m.group(1)), m.group(3) or "spiral", sp, m.group(4)))
            elif "=" in body:
                key, _, value = body.partition("=")
                meta[key.strip()] = value.strip()
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            header = cells
            continue
        if len(cells) != len(header):
            raise ProgramError(f"{path}: line {number}: {len(cells)} columns, the header has {len(header)}")
        rows.append(cells + [str(number)])
    if header is None or not rows:
        raise ProgramError(f"{path}: no program rows (expected a header q1..q6,kind,spiral,target and targets)")
    return meta, unreachable, header, rows


#: Largest spiral, target, wrist or pass number a program CSV holds (an int64 holds it; a real program has
#: thousands of targets).
MAX_INDEX = 1e12


def _index(text: str) -> int:
    """A program CSV's integer cell; ValueError for one that is not an integer or beyond :data:`MAX_INDEX`."""
    value = int(text)
    if abs(value) > MAX_INDEX:
        raise ValueError(text)
    return value


def load_program(path: Path | str, *, robot: str | None = None, fixture: Sequence[float] | None = None,
                 rod_length: float | None = None, text: str | None = None) -> Program:
    """Read a program CSV written by :meth:`Program.csv` (joints in rad).

    ``robot``, ``fixture`` (m) and ``rod_length`` (m), when given, replace
    the CSV's set-up lines (a program written elsewhere may have none).
    ``text``, when given, is the CSV itself (held in another file), ``path`` naming it in messages.
    Raises :class:`ProgramError` naming the file, line and column of anything malformed.
    """
    path = Path(path)
    if text is None and not path.is_file():
        raise ProgramError(f"{path}: program file not found")
    meta, unreachable, header, rows = _read_program_csv(path, text)
    if meta.get("stations", "1") != "1" and "positioner" in meta:
        raise ProgramError(f"{path}: a program over {meta['stations']} stations of positioner {meta['positioner']}: "
                           "read it with load_station_program (graphcal simulate, plan and check-program take it "
                           "whole)")
    for key, value in (("robot", robot), ("fixture", fixture), ("rod_length", rod_length)):
        if value is not None:
            meta[key] = (str(value) if key == "robot" else ", ".join(repr(float(v)) for v in value)
                         if key == "fixture" else repr(float(value)))
    qcols = [c for c in header if re.fullmatch(r"q\d+", c)]
    for col in ("kind",):
        if col not in header:
            raise ProgramError(f"{path}: missing column '{col}'")
    for key in ("robot", "fixture", "rod_length"):
        if key not in meta:
            raise ProgramError(f"{path}: missing header line '# {key} = ...' (or give {key})")
    q, kinds, spiral, target, wrist, passes = _program_rows(path, header, qcols, rows)
    try:
        fixture = tuple(float(v) for v in meta["fixture"].split(","))
        rod = float(meta["rod_length"])
        planned = _index(meta.get("planned", str(len(rows))))
    except ValueError:
        raise ProgramError(f"{path}: malformed fixture, rod_length or planned header line") from None
    if len(fixture) != 3:
        raise ProgramError(f"{path}: '# fixture = X, Y, Z' needs three numbers (m)")
    tool = _checked_header(path, meta, rod, fixture, q, rows, qcols)
    program = Program(robot=meta["robot"], fixture=fixture, rod_length=rod, joints=q, kinds=tuple(kinds),
                      spiral=np.array(spiral), target=np.array(target), n_planned=planned,
                      unreachable=tuple(unreachable), wrist=np.array(wrist), wrist_note=meta.get("wrist_note", ""),
                      passes=np.array(passes) if passes else None, pass_note=meta.get("pass_note", ""),
                      choice_note=meta.get("choice_note", ""), tool=tool,
                      prediction_note=tuple(meta.get("prediction", ())),
                      **{k: meta[k] for k in ("tip", "base") if k in meta and has_urdf_suffix(meta["robot"])})
    try:
        model = program.model()
    except GraphcalError:  # a robot that cannot be loaded is refused by what uses it (compensate takes its own)
        return program
    found = limit_violation(q, model, file="a program CSV")
    if found is not None:
        r, j, why = found
        raise ProgramError(f"{path}: line {rows[r][-1]}, column '{qcols[j]}': {why}")
    return program


def _program_rows(path: Path, header: list[str], qcols: list[str], rows: list) -> tuple:
    """The program CSV's rows: joints (N, n) rad, kinds, spiral, target and wrist indices, pass indices
    (empty without a ``pass`` column); each cell checked, an error naming its line and column."""
    q = np.empty((len(rows), len(qcols)))
    kinds, spiral, target, wrist, passes = [], [], [], [], []
    for r, cells in enumerate(rows):
        line = cells[-1]
        for j, col in enumerate(qcols):
            try:
                q[r, j] = float(cells[header.index(col)])
            except ValueError:
                raise ProgramError(f"{path}: line {line}, column '{col}': not a number") from None
            if not math.isfinite(q[r, j]):
                raise ProgramError(f"{path}: line {line}, column '{col}': not finite")
        kind = cells[header.index("kind")]
        if kind not in KINDS:
            raise ProgramError(f"{path}: line {line}, column 'kind': '{kind}' is not one of {', '.join(KINDS)}")
        kinds.append(kind)
        try:
            spiral.append(_index(cells[header.index("spiral")]) if "spiral" in header else -1)
            target.append(_index(cells[header.index("target")]) if "target" in header else r)
            wrist.append(_index(cells[header.index("wrist")]) if "wrist" in header else 0)
            if "pass" in header:
                passes.append(_index(cells[header.index("pass")]))
        except ValueError:
            raise ProgramError(f"{path}: line {line}: 'spiral', 'target', 'wrist' and 'pass' must be integers "
                               f"(below {MAX_INDEX:.0e})") from None
    return q, kinds, spiral, target, wrist, passes


def _checked_header(path: Path, meta: dict, rod: float, fixture: tuple, q: np.ndarray, rows: list, qcols: list
                    ) -> tuple[float, float, float] | None:
    """The program CSV's rod, fixture and joints checked against the plausibility table; its tool (m) or None."""
    for found in (ROD.problem(rod, "rod_length"),
                  *(POSITION.problem(v, f"fixture {c}") for c, v in zip("xyz", fixture, strict=True))):
        if found is not None:
            raise ProgramError(f"{path}: '# {found.split(' ', 1)[0]} = ...' line: {found}")
    big = np.abs(q) > JOINT_ANGLE.high
    if big.any():
        r, j = (int(v) for v in np.argwhere(big)[0])
        raise ProgramError(f"{path}: line {rows[r][-1]}, column '{qcols[j]}': "
                           f"{JOINT_ANGLE.problem(q[r, j], 'joint angle')}; a program CSV is in rad")
    tool = None
    if "tool" in meta:
        try:
            tool = tuple(float(v) for v in meta["tool"].split(","))
        except ValueError:
            raise ProgramError(f"{path}: malformed tool header line (# tool = X, Y, Z, m)") from None
        if len(tool) != 3 or not all(math.isfinite(v) for v in tool):
            raise ProgramError(f"{path}: '# tool = X, Y, Z' needs three finite numbers (m)")
        for c, v in zip("xyz", tool, strict=True):
            found = LINK.problem(v, f"tool {c}")
            if found is not None:
                raise ProgramError(f"{path}: '# tool = ...' line: {found}")
    return tool
