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
   inside the joint limits; :func:`solve_path` makes the :class:`Program`.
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
from typing import Sequence

import numpy as np
import pandas as pd

from graphcal.io import atomic_write
from graphcal.program.options import ProgramError, ProgramOptions
from graphcal.program.rapid import rapid_module
from graphcal.program.spirals import KINDS, TargetPath, _unit, plan_targets
from graphcal.program.follow import track_path
from graphcal.program.tracking import Unreachable, excursion
from graphcal.protocol import Reportable
from graphcal.robot.kinematics import forward, link_frames, tool_positions
from graphcal.robot.model import RobotModel
from graphcal.robot.files import load_robot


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

    def __post_init__(self) -> None:
        q = np.asarray(self.joints, dtype=float)
        if q.ndim != 2 or q.shape[0] == 0:
            raise ProgramError(f"a program needs (N, n_joints) joints with N >= 1, got shape {q.shape}")
        object.__setattr__(self, "joints", q)
        object.__setattr__(self, "spiral", np.asarray(self.spiral, dtype=int))
        object.__setattr__(self, "target", np.asarray(self.target, dtype=int))
        object.__setattr__(self, "fixture", tuple(float(v) for v in self.fixture))
        if not (len(self.kinds) == q.shape[0] == self.spiral.size == self.target.size):
            raise ProgramError("program joints, kinds, spiral and target have different lengths")
        bad = sorted(set(self.kinds) - set(KINDS))
        if bad:
            raise ProgramError(f"unknown target kind '{bad[0]}' (use {', '.join(KINDS)})")
        wrist = np.zeros(q.shape[0], dtype=int) if self.wrist is None else np.asarray(self.wrist, dtype=int)
        if wrist.shape != (q.shape[0],) or not np.isin(wrist, (0, 1)).all():
            raise ProgramError("program wrist configurations must be 0 or 1, one per target")
        object.__setattr__(self, "wrist", wrist)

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
        """The nominal robot model the program was made for."""
        return load_robot(self.robot)

    def sphere_error(self, model: RobotModel | None = None) -> np.ndarray:
        """``||p(q) - c|| - l`` (N,) in m of ``model``'s tool ball (default: nominal) at every target."""
        model = self.model() if model is None else model
        return np.linalg.norm(tool_positions(model, self.joints) - np.asarray(self.fixture), axis=1) - self.rod_length

    def tool_tilt(self, model: RobotModel | None = None) -> np.ndarray:
        """Angle (N,) rad between the tool z axis and the rod (ball -> fixture) at every target."""
        model = self.model() if model is None else model
        frames = link_frames(model, self.joints)
        rod = _unit(np.asarray(self.fixture) - tool_positions(model, self.joints))
        return np.arccos(np.clip(np.sum(frames[:, -1, :3, 2] * rod, axis=1), -1.0, 1.0))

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
        err = np.abs(self.sphere_error(model))
        lost_recorded = self.n_planned_recorded - self.n_recorded
        lines = [
            f"program for {self.robot}: fixture [{', '.join(f'{v:.4f}' for v in self.fixture)}] m, "
            f"rod {self.rod_length:.4f} m",
            f"  recorded poses: {self.n_recorded} of {self.n_planned_recorded} planned spiral targets kept"
            + (f", {lost_recorded} left out (causes below)" if lost_recorded else ""),
            f"  {self.n_targets} of {self.n_planned} planned targets exported: {counts['spiral']} spiral "
            f"(recorded) in {self.n_spirals} spirals, {counts['transport']} transport, {counts['dock']} dock",
            f"  nominal tool ball on the sphere to {err.max():.1e} m; joints inside the limits: "
            f"{'yes' if model.within_limits(self.joints).all() else 'NO'}",
        ]
        if self.n_targets > 1:
            pass_of = np.concatenate([[True], self.wrist[1:] == self.wrist[:-1]])  # the flip at the dock is no move
            off = excursion(model, self.joints, np.asarray(self.fixture), self.rod_length)[pass_of[1:]]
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
        return "\n".join(lines) + "\n"

    def _wrist_lines(self) -> list[str]:
        """Which wrist configuration each spiral uses (and why only one, when both were asked for)."""
        lines = []
        for config, label in ((0, "as planned"), (1, "flipped: q4 +/- 180 deg, -q5, q6 +/- 180 deg")):
            sel = (self.wrist == config) & (self.spiral >= 0)
            if sel.any():
                q5 = np.degrees(self.joints[sel, 4])
                lines.append(f"  wrist {label}: spirals {_ranges(sorted(set((self.spiral[sel] + 1).tolist())))}, "
                             f"q5 {q5.min():.0f} .. {q5.max():.0f} deg")
        if self.wrist.any():
            lines.append("  between the two passes the robot leaves the ball-bar in its dock, flips its wrist "
                         "(the same flange pose) and takes it again (a Stop in the RAPID module)")
        if self.wrist_note:
            lines.append(f"  one wrist configuration only: {self.wrist_note}")
        return lines

    def table(self) -> pd.DataFrame:
        """One row per exported target, in the order the robot runs them.

        Index ``index`` (0 .. N-1, the program order). Columns: ``kind``,
        ``spiral`` (-1 for transport and dock), ``target`` (index in the
        planned path), ``recorded`` (bool), ``wrist`` (0 as planned, 1 flipped), ``q1 .. qn`` (rad),
        ``sphere_error`` (m, :meth:`sphere_error` of the nominal robot) and
        ``tool_tilt`` (rad, :meth:`tool_tilt`).
        """
        model = self.model()
        columns = {"kind": list(self.kinds), "spiral": self.spiral, "target": self.target, "recorded": self.recorded,
                   "wrist": self.wrist}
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
            f"# fixture = {', '.join(repr(v) for v in self.fixture)}",
            f"# rod_length = {self.rod_length!r}",
            f"# planned = {self.n_planned}",
            f"# unreachable = {len(self.unreachable)}",
        ]
        lines += [f"# unreachable {u}" for u in self.unreachable]
        if self.wrist_note:
            lines.append(f"# wrist_note = {self.wrist_note}")
        lines.append(",".join([f"q{i + 1}" for i in range(n)] + ["kind", "spiral", "target", "wrist"]))
        for row, kind, sp, tg, w in zip(self.joints, self.kinds, self.spiral, self.target, self.wrist):
            lines.append(",".join([repr(float(v)) for v in row] + [kind, str(int(sp)), str(int(tg)), str(int(w))]))
        return "\n".join(lines) + "\n"

    def write_rapid(self, path: Path | str, module: str = "GraphcalBallbar") -> Path:
        """Write :meth:`rapid` to ``path`` atomically."""
        return atomic_write(path, self.rapid(module))

    def write_csv(self, path: Path | str) -> Path:
        """Write :meth:`csv` to ``path`` atomically."""
        return atomic_write(path, self.csv())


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


def solve_path(model: RobotModel, path: TargetPath, options: ProgramOptions = ProgramOptions(),
               robot: str | None = None) -> Program:
    """IK of the nominal ``model`` for every planned target, in order, on one arm configuration.

    Each target is warm-started from the previous solution (plus a linear
    predictor from the two before); the first reachable target starts from
    ``options.start`` or from the best of a batch of seeds. Targets that
    fail (see :mod:`graphcal.program.tracking`) are reported in
    :attr:`Program.unreachable` and left out.

    Parameters
    ----------
    model : RobotModel (the nominal robot)
    path : TargetPath
    options : ProgramOptions (limit margin, joint step, start, tolerance)
    robot : robot spec stored in the program (default ``model.name``)

    Returns
    -------
    Program
    """
    tracked = track_path(model, path, options)
    idx = tracked.target
    return Program(
        robot=robot or model.name, fixture=tuple(path.centre), rod_length=path.rod_length, joints=tracked.joints,
        kinds=tuple(path.kinds[i] for i in idx), spiral=path.spiral[idx], target=idx, n_planned=path.n_targets,
        unreachable=tracked.unreachable, path=path,
    )


def first_complete_program(model: RobotModel, centres: Sequence[Sequence[float]], rod_length: float,
                           options: ProgramOptions = ProgramOptions(), robot: str | None = None,
                           ) -> tuple[Program, list[tuple[tuple[float, ...], str]]]:
    """The program of the first fixture centre in ``centres`` (m) whose program can be completed.

    Returns that program and the centres tried before it with why each
    failed (``Program.incomplete``). When none completes, the first
    centre's program is returned (with its ``incomplete`` reason) and every
    centre is listed.
    """
    tried: list[tuple[tuple[float, ...], str]] = []
    first = None
    for centre in centres:
        program = with_both_wrists(solve_path(model, plan_targets(tuple(centre), rod_length, options), options,
                                              robot=robot), model, options)
        if not program.incomplete:
            return program, tried
        first = first or program
        tried.append((tuple(float(c) for c in centre), program.incomplete))
    if first is None:
        raise ProgramError("no fixture centre to plan a program for")
    return first, tried


def make_program(robot: str | RobotModel, fixture: Sequence[float], rod_length: float,
                 options: ProgramOptions = ProgramOptions()) -> Program:
    """Plan the targets and solve the IK: the whole program for a robot, fixture and rod.

    Parameters
    ----------
    robot : built-in robot name, robot TOML path, or a RobotModel
    fixture : (3,) fixture centre, m, base frame
    rod_length : rod length (sphere radius), m
    options : ProgramOptions
    """
    model = robot if isinstance(robot, RobotModel) else load_robot(robot)
    spec = robot if isinstance(robot, str) else model.name
    return with_both_wrists(solve_path(model, plan_targets(fixture, rod_length, options), options, robot=spec),
                            model, options)


def flipped_wrist(model: RobotModel, joints: np.ndarray, margin: float) -> tuple[np.ndarray | None, str]:
    """``joints`` (N, 6) rad in the other wrist configuration, ``q4 +/- pi, -q5, q6 +/- pi``, with the signs
    that keep every target inside the limits less ``margin``; (None, why) when no signs do.

    For a spherical wrist (joints 4-6 meeting in one point) the flange pose, so the ball and the tool
    axis, is the same in both configurations.
    """
    tried = []
    for s4 in (math.pi, -math.pi):
        for s6 in (math.pi, -math.pi):
            flipped = np.array(joints, dtype=float)
            flipped[:, 3] += s4
            flipped[:, 4] *= -1.0
            flipped[:, 5] += s6
            inside = model.within_limits(flipped, tol=-margin)
            if inside.all():
                return flipped, ""
            tried.append(int((~inside).sum()))
    return None, (f"the flipped wrist leaves the joint limits at {min(tried)} of {len(joints)} targets "
                  "whichever way joints 4 and 6 turn")


def with_both_wrists(program: Program, model: RobotModel, options: ProgramOptions) -> Program:
    """``program`` run twice, the second time with the wrist flipped (``ProgramOptions.wrist == "both"``):
    the same spirals, transport paths and docks, target indices and spirals numbered on after the first pass.
    The program itself when asked for one configuration, when it cannot be completed, or (with the reason
    in ``wrist_note``) when the flip leaves the limits or the wrist is not spherical."""
    if options.wrist != "both" or program.incomplete or model.n_joints != 6:
        return program
    flipped, why = flipped_wrist(model, program.joints, options.limit_margin)
    if flipped is None:
        return replace(program, wrist_note=why)
    moved = float(np.max(np.abs(forward(model, flipped) - forward(model, program.joints))))
    if moved > 1e-9:  # the identity holds for a spherical wrist with joint 4-5 and 5-6 axes at right angles
        return replace(program, wrist_note=f"the flipped wrist moves the flange by up to {moved:.1e} (m or rad): "
                                           "the wrist is not spherical")
    n, k = program.n_planned, program.n_spirals
    shifted = tuple(replace(u, target=u.target + n, spiral=u.spiral + k if u.spiral >= 0 else -1)
                    for u in program.unreachable)
    return replace(
        program, joints=np.vstack([program.joints, flipped]), kinds=program.kinds * 2,
        spiral=np.concatenate([program.spiral, np.where(program.spiral >= 0, program.spiral + k, -1)]),
        target=np.concatenate([program.target, program.target + n]), n_planned=2 * n,
        unreachable=program.unreachable + shifted, path=None,
        wrist=np.concatenate([np.zeros(program.n_targets, int), np.ones(program.n_targets, int)]),
    )


# ------------------------------------------------------------------ CSV in
_UNREACHABLE_RE = re.compile(r"^target (\d+) \((?:spiral (\d+)|(dock|transport))\): (.*)$")


def _read_program_csv(path: Path) -> tuple[dict[str, str], list[Unreachable], list[str], list[list[str]]]:
    """The ``#`` set-up lines, the unreachable targets, the header and the rows of a program CSV.

    Each row's cells are followed by its line number in the file.
    """
    meta: dict[str, str] = {}
    unreachable: list[Unreachable] = []
    rows: list[list[str]] = []
    header: list[str] | None = None
    for number, raw in enumerate(path.read_text().splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line[1:].strip()
            if body.startswith("unreachable target"):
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


def load_program(path: Path | str) -> Program:
    """Read a program CSV written by :meth:`Program.csv` (joints in rad).

    Raises :class:`ProgramError` naming the file, line and column of anything malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise ProgramError(f"{path}: program file not found")
    meta, unreachable, header, rows = _read_program_csv(path)
    qcols = [c for c in header if re.fullmatch(r"q\d+", c)]
    for col in ("kind",):
        if col not in header:
            raise ProgramError(f"{path}: missing column '{col}'")
    for key in ("robot", "fixture", "rod_length"):
        if key not in meta:
            raise ProgramError(f"{path}: missing header line '# {key} = ...'")
    q = np.empty((len(rows), len(qcols)))
    kinds, spiral, target, wrist = [], [], [], []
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
            spiral.append(int(cells[header.index("spiral")]) if "spiral" in header else -1)
            target.append(int(cells[header.index("target")]) if "target" in header else r)
            wrist.append(int(cells[header.index("wrist")]) if "wrist" in header else 0)
        except ValueError:
            raise ProgramError(f"{path}: line {line}: 'spiral', 'target' and 'wrist' must be integers") from None
    try:
        fixture = tuple(float(v) for v in meta["fixture"].split(","))
        rod = float(meta["rod_length"])
        planned = int(meta.get("planned", len(rows)))
    except ValueError:
        raise ProgramError(f"{path}: malformed fixture, rod_length or planned header line") from None
    if len(fixture) != 3:
        raise ProgramError(f"{path}: '# fixture = X, Y, Z' needs three numbers (m)")
    return Program(robot=meta["robot"], fixture=fixture, rod_length=rod, joints=q, kinds=tuple(kinds),
                   spiral=np.array(spiral), target=np.array(target), n_planned=planned,
                   unreachable=tuple(unreachable), wrist=np.array(wrist), wrist_note=meta.get("wrist_note", ""))
