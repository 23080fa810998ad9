"""One ball-bar program over several stations of an external positioner, and the moves between the stations.

At every station the positioner holds the gimbal still and the robot runs
that station's own program, planned about the gimbal's nominal centre there
(:class:`~graphcal.program.program.Program`). Between two stations the move
is planned like the moves between two passes
(:mod:`graphcal.program.docking`):

1. *retract*: at the end dock of station k the tool lets the ball-bar go and
   backs off the docked ball along its own axis (the positioner's readings
   still those of station k);
2. the positioner moves to station k + 1 while the robot holds its last
   retract pose (a target of that pose with the new readings: a move of the
   external axes alone);
3. the robot moves to station k + 1's start dock backed off and *approaches*
   it (``approach`` targets), where it takes the ball-bar again.

Every jointtarget carries the positioner's readings of its moment
(``e1, e2`` in the CSV, the external axes in RAPID). The move is checked in
the cell like the rest of the program: the retract with the gimbal at the
station it leaves, the joint move and the approach with the gimbal where the
positioner has put it (the rod in the next station's dock), so the robot's
pose while the positioner moves is checked against the gimbal at both ends;
and the positioner's sweep between them with the robot holding, the rod
left in its dock and the stand carried with the gimbal
(:mod:`graphcal.program.station_moves`).

The program CSV (:meth:`StationProgram.csv`, read by
:func:`load_station_program`) is a program CSV with the columns ``station``,
``e1 .. em`` (rad) added, a ``# positioner``, ``# gimbal`` and one
``# station K = E1, E2`` line per station, each station's own set-up lines
prefixed ``# station K:``; the targets of the moves between stations have
``target`` -1. SI units: m, rad.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from graphcal.cell.check import DEFAULT_STEP
from graphcal.cell.description import load_cell
from graphcal.errors import param
from graphcal.io import atomic_write, read_text
from graphcal.lazy import pandas as pd
from graphcal.program.collision import check_program
from graphcal.program.docking import backed_off
from graphcal.program.options import ProgramError, ProgramOptions
from graphcal.program.program import Program, load_program
from graphcal.program.rapid import rapid_module
from graphcal.program.rapid_record import recording_module
from graphcal.program.recording import RecordOptions, experiment_toml
from graphcal.program.station_moves import StationMove, checked_move
from graphcal.program.tracking import Unreachable
from graphcal.protocol import Reportable
from graphcal.robot.files import looks_like_path
from graphcal.robot.positioner import Positioner, load_positioner

if TYPE_CHECKING:  # pragma: no cover

    from graphcal.cell.check import CollisionCheck
    from graphcal.cell.description import Cell
    from graphcal.robot.model import RobotModel

#: how far (m) a station's program may be from the gimbal's nominal centre at its station
CENTRE_TOLERANCE = 1e-6
#: how far (rad) a row's ``e`` may be from its station's readings in a station program CSV
READING_TOLERANCE = 1e-9
#: most stations a station program CSV holds
MAX_STATIONS = 1000


@dataclass(frozen=True, eq=False)
class StationProgram(Reportable):
    """A program over the ``stations`` (K, m) rad of ``positioner`` (a built-in name or a positioner TOML
    path), the gimbal at ``gimbal`` (m, its last frame): one :class:`Program` per station, in order, and the
    K - 1 moves between them."""

    positioner: str
    gimbal: tuple[float, float, float]
    stations: np.ndarray
    programs: tuple[Program, ...]
    moves: tuple[StationMove, ...] = ()

    def __post_init__(self) -> None:
        stations = np.atleast_2d(np.asarray(self.stations, dtype=float))
        object.__setattr__(self, "stations", stations)
        object.__setattr__(self, "gimbal", tuple(float(v) for v in self.gimbal))
        object.__setattr__(self, "programs", tuple(self.programs))
        object.__setattr__(self, "moves", tuple(self.moves))
        if len(self.programs) != stations.shape[0] or not self.programs:
            raise ProgramError(f"a station program needs one program per station; got {len(self.programs)} for "
                               f"{stations.shape[0]} station(s)")
        if self.moves and len(self.moves) != len(self.programs) - 1:
            raise ProgramError(f"a station program over {len(self.programs)} stations has {len(self.programs) - 1} "
                               f"moves between them; got {len(self.moves)}")
        if stations.shape[1] > 6:
            raise ProgramError(f"a positioner has at most six axes (a jointtarget's external axes); got "
                               f"{stations.shape[1]}")

    # ------------------------------------------------------------ basics
    @property
    def n_stations(self) -> int:
        return len(self.programs)

    @property
    def robot(self) -> str:
        return self.programs[0].robot

    @property
    def rod_length(self) -> float:
        return self.programs[0].rod_length

    @property
    def n_recorded(self) -> int:
        return sum(p.n_recorded for p in self.programs)

    @property
    def n_planned(self) -> int:
        return sum(p.n_planned for p in self.programs)

    @property
    def unreachable(self) -> tuple[Unreachable, ...]:
        """Every station's targets left out, each reason naming its station."""
        return tuple(replace(u, reason=f"station {k}: {u.reason}") for k, p in enumerate(self.programs)
                     for u in p.unreachable)

    @property
    def n_targets(self) -> int:
        return len(self._rows()[0])

    def centres(self) -> np.ndarray:
        """The gimbal's nominal centre (K, 3) m at every station, in the robot's base frame."""
        return load_positioner(self.positioner).fixture_points(self.stations, self.gimbal).centre

    @property
    def clean(self) -> bool:
        """Whether every station's program and every move between stations checked clear (unchecked: clear)."""
        return all(p.collision is None or p.collision.clean for p in self.programs) and all(
            m.clean for m in self.moves)

    # ------------------------------------------------------------ rows
    def _rows(self) -> tuple:
        """Every target in the order run: joints (N, n), kinds, spiral, target (-1 on the moves between
        stations), wrist, pass (counted over the whole program), station, readings ``e`` (N, m), and the
        comments before some rows ``{row: text}``."""
        joints, kinds, spiral, target, wrist, passes, station, e = [], [], [], [], [], [], [], []
        notes: dict[int, str] = {}
        offset = 0
        for k, program in enumerate(self.programs):
            if k and self.moves:
                move = self.moves[k - 1]
                prev = self.programs[k - 1]
                pieces = [(move.retract, "retract", prev.wrist[-1], self.stations[k - 1]),
                          (move.retract[-1:], "retract", prev.wrist[-1], self.stations[k]),
                          (move.approach, "approach", program.wrist[0], self.stations[k])]
                for part, (rows, kind, w, reading) in enumerate(pieces):
                    if part == 1:
                        readings = ", ".join(f"e{j + 1} = {math.degrees(v):.6f} deg"
                                             for j, v in enumerate(self.stations[k]))
                        notes[len(joints)] = (f"station {k}: the positioner moves to {readings}; the robot holds "
                                              "its pose clear of the ball-bar")
                    for row in rows:
                        joints.append(row)
                        kinds.append(kind)
                        spiral.append(-1)
                        target.append(-1)
                        wrist.append(int(w))
                        passes.append(offset)
                        station.append(k)
                        e.append(reading)
            elif k:
                notes[len(joints)] = f"station {k}"
            for row, kind, sp, tg, w, ps in zip(program.joints, program.kinds, program.spiral, program.target,
                                                program.wrist, program.passes, strict=True):
                joints.append(row)
                kinds.append(kind)
                spiral.append(int(sp))
                target.append(int(tg))
                wrist.append(int(w))
                passes.append(offset + int(ps))
                station.append(k)
                e.append(self.stations[k])
            offset += program.n_passes
        return (np.array(joints), tuple(kinds), np.array(spiral), np.array(target), np.array(wrist),
                np.array(passes), np.array(station), np.array(e), notes)

    def readings(self) -> tuple[np.ndarray, np.ndarray]:
        """Per target in the order run (as :meth:`combined`'s), its station (N,) and the positioner's readings
        ``e`` (N, m) rad."""
        rows = self._rows()
        return rows[6], rows[7]

    def combined(self) -> Program:
        """The whole run as one :class:`Program` (station 0's fixture; every station's spirals numbered on,
        targets in run order): what the RAPID module runs."""
        joints, kinds, spiral, _, wrist, passes, station, _, _ = self._rows()
        shift = np.cumsum([0] + [p.n_spirals for p in self.programs])[station]
        first = self.programs[0]
        return replace(first, joints=joints, kinds=kinds, spiral=np.where(spiral >= 0, spiral + shift, -1),
                       target=np.arange(len(kinds)), n_planned=len(kinds),
                       unreachable=self.unreachable, wrist=wrist, passes=passes, path=None, collision=None,
                       prediction_note=(), wrist_note="", pass_note="", choice_note="")

    # ------------------------------------------------------------ protocol
    def report(self) -> str:
        """Each station's program report, then the moves between stations and their clearance."""
        pos = load_positioner(self.positioner)
        lines = [f"program over {self.n_stations} station(s) of positioner {pos.name} (gimbal "
                 f"[{', '.join(f'{v:.4f}' for v in self.gimbal)}] m in its last frame): {self.n_recorded} recorded "
                 f"poses, {self.n_targets} targets"]
        for k, (program, centre) in enumerate(zip(self.programs, self.centres(), strict=True)):
            readings = ", ".join(f"e{j + 1} {math.degrees(v):.3f} deg" for j, v in enumerate(self.stations[k]))
            lines.append(f"station {k} ({readings}; the gimbal at [{', '.join(f'{v:.4f}' for v in centre)}] m):")
            lines += [f"  {line}" for line in program.report().splitlines()]
            if program.collision is not None:
                lines += [f"  {line}" for line in program.collision.report().splitlines()]
        for k, move in enumerate(self.moves):
            lines.append(f"move station {k} -> {k + 1}: {len(move.retract)} retract target(s) at station {k}, the "
                         f"positioner moves with the robot still, {len(move.approach)} approach target(s) at "
                         f"station {k + 1}")
            for what, check in move.checks():
                closest = min(check.closest, key=lambda c: c.distance)
                lines.append(f"  {what}: smallest clearance {closest.distance * 1e3:.1f} mm ({closest.first} vs "
                             f"{closest.second}){'' if check.clean else f', {len(check.collisions)} collision(s)'}")
                lines += [f"    {c.describe(check.labels[c.where])}" for c in check.collisions]
        return "\n".join(lines) + "\n"

    def table(self) -> pd.DataFrame:
        """One row per target in the order run (the moves between stations included): ``station``, ``kind``,
        ``spiral``, ``target`` (-1 on the moves), ``wrist``, ``pass`` (counted over the whole program),
        ``q1 .. qn`` and ``e1 .. em`` (rad)."""
        joints, kinds, spiral, target, wrist, passes, station, e, _ = self._rows()
        columns = {"station": station, "kind": list(kinds), "spiral": spiral, "target": target, "wrist": wrist,
                   "pass": passes, **{f"q{i + 1}": joints[:, i] for i in range(joints.shape[1])},
                   **{f"e{j + 1}": e[:, j] for j in range(e.shape[1])}}
        return pd.DataFrame(columns)

    # ------------------------------------------------------------ export
    def rapid(self, module: str = "GraphcalBallbar") -> str:
        """The RAPID module: every jointtarget with the positioner's readings of its moment in its first
        external axes (degrees; the others 9E9)."""
        joints, *_, e, notes = self._rows()
        pos = load_positioner(self.positioner)
        stations = "; ".join(f"station {k}: " + ", ".join(f"e{j + 1} = {math.degrees(v):.6f} deg"
                                                           for j, v in enumerate(s))
                             for k, s in enumerate(self.stations))
        return rapid_module(self.combined(), module, external=e, notes=notes, leave=self._leave_texts(),
                            external_note=f"external axes: positioner {pos.name}, {self.n_stations} station(s) "
                                          f"({stations})")

    def recording(self, options: RecordOptions, module: str = "GraphcalBallbar") -> str:
        """The RAPID module that records itself (:func:`~graphcal.program.rapid_record.recording_module`): every
        recorded pose sends its joints and the controller's external axes, the positioner's readings
        (``e1..em``, rad); at the end dock before each station change the operator is told the positioner
        moves next."""
        *_, e, notes = self._rows()
        leave = {k - 1: text for k, text in self._leave_texts().items()}  # said at the dock left
        return recording_module(self.combined(), options, module, external=e, notes=notes, leave=leave)

    def _leave_texts(self) -> dict[int, str]:
        """``{row: text}``: at the first row of every station after the first, what the operator is told as
        the ball-bar is left in its dock."""
        station = self._rows()[6]
        return {int(k) + 1: f"graphcal: leave the ball-bar in its dock; station {int(station[k + 1])} next"
                for k in np.flatnonzero(station[1:] != station[:-1])}

    def experiment(self, noise: float | Sequence[float], options: RecordOptions, positioner_noise: float = 0.0,
                   held: tuple[tuple[str, ...], Mapping[str, str]] | None = None) -> str:
        """The experiment.toml to start ``graphcal record`` with (:func:`~graphcal.program.recording.experiment_toml`):
        the gimbal point on the positioner, the rows carrying its readings, ``positioner_noise`` (rad) its
        encoders' noise, ``held`` the positioner's held set and the ties of those the stations cannot identify
        (:func:`graphcal.studies.planning.station_held`)."""
        return experiment_toml(self.programs[0], noise, options,
                               positioner=(self.positioner, self.gimbal, positioner_noise), positioner_held=held)

    def csv(self) -> str:
        """The program CSV: a program CSV (:meth:`Program.csv`) with ``station`` and ``e1 .. em`` (rad)."""
        joints, kinds, spiral, target, wrist, passes, station, e, _ = self._rows()
        # each station's passes counted from 0, as its own program's (the moves to it belong to its first)
        passes = passes - np.cumsum([0] + [p.n_passes for p in self.programs])[station]
        first = self.programs[0]
        n, m = joints.shape[1], self.stations.shape[1]
        lines = ["# graphcal ball-bar program over positioner stations (joints and readings in rad)",
                 f"# robot = {first.robot}",
                 *[f"# {k} = {v}" for k, v in first.links.items()],
                 f"# rod_length = {first.rod_length!r}",
                 *([f"# tool = {', '.join(repr(v) for v in first.tool)}"] if first.tool is not None else []),
                 f"# positioner = {self.positioner}",
                 f"# gimbal = {', '.join(repr(v) for v in self.gimbal)}",
                 f"# stations = {self.n_stations}",
                 *[f"# station {k} = {', '.join(repr(float(v)) for v in s)}" for k, s in enumerate(self.stations)]]
        if self.n_stations == 1:
            lines.append(f"# fixture = {', '.join(repr(v) for v in first.fixture)}")
        for k, program in enumerate(self.programs):
            own = [ln for ln in program.csv().splitlines() if ln.startswith("#")][1:]
            skip = ("# robot =", "# tip =", "# base =", "# rod_length =", "# tool =")
            lines += [f"# station {k}: {ln[2:]}" for ln in own if not ln.startswith(skip)]
        lines.append(",".join([f"q{i + 1}" for i in range(n)] + ["kind", "spiral", "target", "wrist", "pass",
                                                                  "station"] + [f"e{j + 1}" for j in range(m)]))
        for row, kind, sp, tg, w, ps, st, ee in zip(joints, kinds, spiral, target, wrist, passes, station, e,
                                                    strict=True):
            lines.append(",".join([repr(float(v)) for v in row] + [kind, str(int(sp)), str(int(tg)), str(int(w)),
                                                                    str(int(ps)), str(int(st))]
                                  + [repr(float(v)) for v in ee]))
        return "\n".join(lines) + "\n"

    def write_csv(self, path: Path | str) -> Path:
        return atomic_write(path, self.csv())

    def write_rapid(self, path: Path | str, module: str = "GraphcalBallbar") -> Path:
        return atomic_write(path, self.rapid(module))


def station_centres(positioner: Positioner, stations: np.ndarray, gimbal: Sequence[float],
                    where: str | None = None) -> np.ndarray:
    """The gimbal's nominal centres (K, 3) m at ``stations`` (K, m) rad, each station checked inside the limits;
    ``where`` names the stations in a refusal (None: the parameter ``stations``)."""
    where = param("stations") if where is None else where
    stations = np.atleast_2d(np.asarray(stations, dtype=float))
    if stations.shape[1] != positioner.n_joints:
        raise ProgramError(f"{where}: positioner '{positioner.name}' takes {positioner.n_joints} reading(s) per "
                           f"station (rad); got {stations.shape[1]}")
    inside = positioner.in_limits(stations)
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0])
        limits = ", ".join(f"e{j + 1} {lo:g} .. {hi:g}"
                           for j, (lo, hi) in enumerate(zip(positioner.lower, positioner.upper, strict=True)))
        raise ProgramError(f"{where}: station {k} {stations[k].tolist()} rad is outside the limits of positioner "
                           f"'{positioner.name}' ({limits} rad)")
    return positioner.fixture_points(stations, gimbal).centre


def join_stations(programs: Sequence[Program], positioner: str, stations: Sequence[Sequence[float]],
                  gimbal: Sequence[float], model: RobotModel | None = None,
                  options: ProgramOptions = ProgramOptions(), cell: Cell | Path | str | None = None
                  ) -> StationProgram:
    """The station programs (one per station, in order, each planned about the gimbal's nominal centre there)
    joined by the planned moves between stations, each checked in ``cell`` (None: the default cell).

    A station's end or start dock that the tool cannot back off from is refused (:class:`ProgramError`
    naming the station and why)."""
    pos = load_positioner(positioner)
    stations = np.atleast_2d(np.asarray(stations, dtype=float))
    centres = station_centres(pos, stations, gimbal)
    if len(programs) != len(stations):
        raise ProgramError(f"{param('stations')}: give one station per program; got {len(stations)} for "
                           f"{len(programs)} program(s)")
    for k, (program, centre) in enumerate(zip(programs, centres, strict=True)):
        off = float(np.linalg.norm(np.asarray(program.fixture) - centre))
        if off > CENTRE_TOLERANCE:
            raise ProgramError(f"station {k}: its program's fixture is {off * 1e3:.3f} mm from the gimbal's nominal "
                               "centre there; plan it for its station")
    cell = load_cell(cell)
    model = programs[0].model() if model is None else model
    moves = []
    for k in range(1, len(programs)):
        end, start = programs[k - 1].joints[-1], programs[k].joints[0]
        if programs[k - 1].kinds[-1] != "dock" or programs[k].kinds[0] != "dock":
            raise ProgramError(f"station {k - 1} -> {k}: a station's program must end and start at its dock")
        retract, why_r = backed_off(model, end, options)
        approach, why_a = backed_off(model, start, options)
        if retract is None or approach is None:
            which, why = (f"the end dock of station {k - 1}", why_r) if retract is None else (
                f"the start dock of station {k}", why_a)
            raise ProgramError(f"station {k - 1} -> {k}: {which}: {why}; the robot cannot move clear of the "
                               "ball-bar while the positioner moves (other stations, or another dock direction)")
        moves.append(checked_move(programs, centres, k, retract, approach[::-1], model, cell,
                                  sweep=(pos, stations, gimbal)))
    return StationProgram(positioner=positioner, gimbal=tuple(gimbal), stations=stations, programs=tuple(programs),
                          moves=tuple(moves))


def check_station_program(held: StationProgram, cell: Cell | Path | str | None = None,
                          model: RobotModel | None = None, step: float = DEFAULT_STEP
                          ) -> tuple[tuple[CollisionCheck, ...], tuple[StationMove, ...]]:
    """Every station's program (:func:`~graphcal.program.collision.check_program`) and every move between
    stations the program holds (:attr:`StationProgram.moves`, as read from its CSV) checked in ``cell``."""
    cell = load_cell(cell)
    model = held.programs[0].model() if model is None else model
    checks = tuple(check_program(p, cell, model, step=step) for p in held.programs)
    centres = held.centres()
    pos = load_positioner(held.positioner)
    moves = tuple(checked_move(held.programs, centres, k + 1, m.retract, m.approach, model, cell, step,
                               sweep=(pos, held.stations, held.gimbal))
                  for k, m in enumerate(held.moves))
    return checks, moves


# ------------------------------------------------------------------ CSV in
_STATION_RE = re.compile(r"^#\s*station\s+(\d+)\s*(=|:)(.*)$")


def is_station_csv(path: Path | str, text: str | None = None) -> bool:
    """Whether the program CSV ``path`` (or ``text``) is a program over positioner stations (``# positioner``)."""
    if text is None and not Path(path).is_file():  # what reads it says it is not there
        return False
    text = read_text(Path(path), ProgramError) if text is None else text
    return any(re.match(r"^#\s*positioner\s*=", line.strip()) for line in text.splitlines()
               if line.startswith("#"))


def load_station_program(path: Path | str) -> StationProgram:
    """Read a program CSV written by :meth:`StationProgram.csv`; :class:`ProgramError` naming the file, line and
    column of anything malformed. Every station's targets are read as a program of their own
    (:func:`~graphcal.program.program.load_program`, the file's line numbers in its messages)."""
    path = Path(path)
    if not path.is_file():
        raise ProgramError(f"{path}: program file not found")
    lines = read_text(path, ProgramError).splitlines()
    meta, readings, own, header_at = _station_header(path, lines)
    spec, gimbal, stations = _station_set_up(path, meta, readings)
    pos = load_positioner(spec)
    centres = station_centres(pos, stations, gimbal, where=f"{path}: the '# station K = ...' lines")
    belongs, between = _station_rows(path, lines, header_at, pos, stations)
    common = [(n, raw) for n, raw in enumerate(lines[:header_at]) if raw.strip().startswith("#")
              and _STATION_RE.match(raw.strip()) is None
              and not re.match(r"^#\s*(positioner|gimbal|stations|fixture)\s*=", raw.strip())]
    programs = []
    for k, rows in enumerate(belongs):
        if not rows:
            raise ProgramError(f"{path}: station {k} has no targets")
        text = [""] * len(lines)  # the file's own line numbers in every message
        for n, raw in common + own.get(k, []):
            text[n] = raw
        for n in (header_at, *rows):
            text[n] = lines[n]
        program = load_program(path, text="\n".join(text),
                               fixture=None if any(raw.startswith("# fixture") for _, raw in own.get(k, []))
                               else centres[k])
        off = float(np.linalg.norm(np.asarray(program.fixture) - centres[k]))
        if off > CENTRE_TOLERANCE:
            raise ProgramError(f"{path}: station {k}: its '# station {k}: fixture' is {off * 1e3:.3f} mm from the "
                               "gimbal's nominal centre at its readings")
        programs.append(program)
    return StationProgram(positioner=spec, gimbal=gimbal, stations=stations, programs=tuple(programs),
                          moves=_moves(path, lines, header_at, between, stations))


def _moves(path: Path, lines: list[str], header_at: int, between: list[list[int]], stations: np.ndarray
           ) -> tuple[StationMove, ...]:
    """The moves between stations a station program CSV holds (``target`` -1 rows before each station after
    the first: retract targets at the station left, the same pose at the next, approach targets); () when it
    holds none."""
    if not any(between):
        return ()
    columns = [c.strip() for c in lines[header_at].split(",")]
    q_cols = [k for k, c in enumerate(columns) if re.fullmatch(r"q\d+", c)]
    moves = []
    for k in range(1, len(stations)):
        rows = [[c.strip() for c in lines[n].split(",")] for n in between[k]]
        kinds = [r[columns.index("kind")] for r in rows]
        try:
            q = np.array([[float(r[j]) for j in q_cols] for r in rows]).reshape(len(rows), len(q_cols))
        except ValueError:
            raise ProgramError(f"{path}: station {k}: a move's joints are not numbers (rad)") from None
        n_retract = kinds.count("retract") - 1  # the last retract pose again, the positioner at the next station
        if n_retract < 1 or "approach" not in kinds or kinds != ["retract"] * (n_retract + 1) + ["approach"] * (
                len(kinds) - n_retract - 1) or not np.all(np.isfinite(q)):
            raise ProgramError(f"{path}: station {k}: the move to it must be retract targets, the last of them "
                               "again at the new station, then approach targets (rows with target -1)")
        moves.append(StationMove(retract=q[:n_retract], approach=q[n_retract + 1:]))
    return tuple(moves)


def _station_header(path: Path, lines: list[str]) -> tuple[dict, dict, dict, int]:
    """A station program CSV's ``#`` lines: the set-up ``{key: value}``, each station's readings text, each
    station's own lines (line index, the line without its prefix), and the index of the table's header line."""
    meta: dict[str, str] = {}
    readings: dict[int, str] = {}
    own: dict[int, list[tuple[int, str]]] = {}
    for number, raw in enumerate(lines):
        line = raw.strip()
        if not line:
            continue
        if not line.startswith("#"):
            return meta, readings, own, number
        m = _STATION_RE.match(line)
        if m is not None and m.group(2) == "=":
            readings[int(m.group(1))] = m.group(3).strip()
        elif m is not None:
            own.setdefault(int(m.group(1)), []).append((number, "# " + m.group(3).strip()))
        else:
            key, sep, value = line[1:].partition("=")
            if sep:
                meta[key.strip()] = value.strip()
    raise ProgramError(f"{path}: no program rows")


def _station_set_up(path: Path, meta: dict, readings: dict) -> tuple[str, tuple, np.ndarray]:
    """The positioner (its spec, a file relative to the program's), the gimbal (m) and the stations (K, m) rad
    of a station program CSV's header lines."""
    for key in ("positioner", "gimbal", "stations"):
        if key not in meta:
            raise ProgramError(f"{path}: missing header line '# {key} = ...' of a program over positioner stations")
    try:
        count = int(meta["stations"])
        gimbal = tuple(float(v) for v in meta["gimbal"].split(","))
    except ValueError:
        raise ProgramError(f"{path}: malformed '# stations' or '# gimbal' header line") from None
    if len(gimbal) != 3 or not all(math.isfinite(v) for v in gimbal):
        raise ProgramError(f"{path}: '# gimbal = X, Y, Z' needs three finite numbers (m)")
    if not 1 <= count <= MAX_STATIONS or sorted(readings) != list(range(count)):
        raise ProgramError(f"{path}: '# stations = {meta['stations']}' needs one '# station K = E1, E2' line for "
                           f"each K from 0 to {max(count - 1, 0)} (at most {MAX_STATIONS} stations)")
    try:
        stations = np.array([[float(v) for v in readings[k].split(",")] for k in range(count)])
    except ValueError:
        raise ProgramError(f"{path}: a '# station K = ...' line holds something that is not a number (rad), or "
                           "the stations hold different numbers of readings") from None
    if not np.all(np.isfinite(stations)):
        raise ProgramError(f"{path}: a '# station K = ...' line holds a reading that is not finite")
    spec = meta["positioner"]
    if looks_like_path(spec) and not Path(spec).is_absolute():  # a positioner file beside the program
        spec = str(path.parent / spec)
    return spec, gimbal, stations


def _station_rows(path: Path, lines: list[str], header_at: int, pos: Positioner, stations: np.ndarray
                  ) -> tuple[list[list[int]], list[list[int]]]:
    """Per station the indices of its targets' lines, and of the lines of the move to it (``target`` -1),
    each row's station and readings checked."""
    columns = [c.strip() for c in lines[header_at].split(",")]
    e_cols = [f"e{j + 1}" for j in range(pos.n_joints)]
    missing = [c for c in ("station", "target", *e_cols) if c not in columns]
    if missing:
        raise ProgramError(f"{path}: missing column(s) {', '.join(repr(c) for c in missing)}")
    belongs: list[list[int]] = [[] for _ in stations]
    between: list[list[int]] = [[] for _ in stations]
    for number in range(header_at + 1, len(lines)):
        if not lines[number].strip() or lines[number].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in lines[number].split(",")]
        if len(cells) != len(columns):
            raise ProgramError(f"{path}: line {number + 1}: {len(cells)} columns, the header has {len(columns)}")
        try:
            k, target = int(cells[columns.index("station")]), int(cells[columns.index("target")])
            e = [float(cells[columns.index(c)]) for c in e_cols]
        except ValueError:
            raise ProgramError(f"{path}: line {number + 1}: 'station' and 'target' must be integers and "
                               f"{', '.join(e_cols)} numbers (rad)") from None
        if not 0 <= k < len(stations):
            raise ProgramError(f"{path}: line {number + 1}, column 'station': {k} is not one of the "
                               f"{len(stations)} stations")
        if target < 0:  # a move between stations: its readings are the station left or the one reached
            between[k].append(number)
            continue
        far = [c for c, v, s in zip(e_cols, e, stations[k], strict=True) if not abs(v - s) <= READING_TOLERANCE]
        if far:
            raise ProgramError(f"{path}: line {number + 1}, column '{far[0]}': the readings of a station's target "
                               f"must be its station's ({stations[k].tolist()} rad)")
        belongs[k].append(number)
    return belongs, between


def merge_station_programs(paths: Sequence[Path | str]) -> StationProgram:
    """The programs over positioner stations in ``paths`` (:func:`load_station_program`) as one, their stations
    in order (the moves between them not kept); they must name the same positioner and gimbal."""
    loaded = [load_station_program(p) for p in paths]
    first = loaded[0]
    for path, other in zip(paths[1:], loaded[1:], strict=True):
        a, b = load_positioner(other.positioner), load_positioner(first.positioner)
        if (a.dh, a.placement) != (b.dh, b.placement) or not np.allclose(
                other.gimbal, first.gimbal, rtol=0.0, atol=CENTRE_TOLERANCE):
            raise ProgramError(f"{path}: its positioner {other.positioner} and gimbal {list(other.gimbal)} m are not "
                               f"{paths[0]}'s ({first.positioner}, {list(first.gimbal)} m)")
    return StationProgram(positioner=first.positioner, gimbal=first.gimbal,
                          stations=np.vstack([sp.stations for sp in loaded]),
                          programs=tuple(p for sp in loaded for p in sp.programs))
