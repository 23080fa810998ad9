"""Using a calibration on a controller that keeps its nominal model: programs rewritten for the real robot.

Most controllers cannot take new kinematic parameters. The calibrated model
can still be used: every target of a program is rewritten so that the real
robot (the calibrated model) puts its tool where the nominal model would
have put it.

- A joint target ``q`` (RAPID ``jointtarget``, or a row of the program CSV)
  meant the nominal tool pose ``T = F_nom(q)``; it becomes
  ``q' = IK_cal(T)``, started from ``q`` (the same configuration).
- A Cartesian target ``T`` (RAPID ``robtarget``: mm and a quaternion
  ``[w, x, y, z]`` in the base frame, ``wobj0``, of the model's tool frame)
  is reached by the controller at ``q = IK_nom(T)`` in the configuration its
  ``cf1, cf4, cf6`` (quadrants of joints 1, 4, 6) select; the real robot would
  then be at ``F_cal(q)``. It becomes ``T' = F_nom(IK_cal(T))``: the controller
  moves to ``IK_nom(T') = IK_cal(T)``, where the real tool is at ``T``.

The inverse kinematics is damped least squares on the full tool pose
(:func:`graphcal.robot.ik.pose_ik`). A target whose compensated joints leave
the joint limits, whose IK does not converge, or (robtargets) whose
configuration is ambiguous given ``cf1, cf4, cf6`` is left as it was and
listed, never dropped. SI units inside; the RAPID text keeps its own (deg, mm).
"""

from __future__ import annotations

import html
import math
import re
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from graphcal.data.export import Calibration, calibration_name
from graphcal.data.results import check_usable
from graphcal.data.tables import shown
from graphcal.errors import GraphcalWarning
from graphcal.io import json_number, read_text
from graphcal.lazy import pandas as pd
from graphcal.program.options import ProgramError
from graphcal.program.program import load_program
from graphcal.program.rapid import _NUM
from graphcal.program.stations import is_station_csv
from graphcal.protocol import Reportable
from graphcal.robot.ik import pose_ik
from graphcal.robot.kinematics import forward
from graphcal.robot.model import RobotModel
from graphcal.units import JOINT_ANGLE, POSITION

_LIST = r"\[([^\[\]]*)\]"
_JOINT_RE = re.compile(rf"((?:CONST|PERS|VAR)\s+jointtarget\s+([A-Za-z]\w*)\s*:=\s*\[\s*)"
                       rf"{_LIST}(\s*,\s*{_LIST}\s*\]\s*;)",
                       re.IGNORECASE)
_ROB_RE = re.compile(rf"((?:CONST|PERS|VAR)\s+robtarget\s+([A-Za-z]\w*)\s*:=\s*\[\s*){_LIST}(\s*,\s*){_LIST}"
                     rf"(\s*,\s*){_LIST}(\s*,\s*{_LIST}\s*\]\s*;)", re.IGNORECASE)
#: a compensated pose reproduces the nominal one to this (m, and rad times 0.5 m)
POSE_TOLERANCE = 1e-9


#: a compensated joint that moves by more than this (rad) marks its target as near a singularity
LARGE_JOINT_CHANGE = math.radians(1.0)
#: :meth:`Compensation.report` names this many of them, then counts the rest
LIST_LARGE = 5


@dataclass(frozen=True, eq=False)
class Compensation(Reportable):
    """A program rewritten for the calibrated robot.

    ``names`` and ``kinds`` (``"jointtarget"``, ``"robtarget"`` or ``"program"``) per target;
    ``original`` and ``compensated`` (N, n) rad, the joints the controller will command before and after;
    ``shift`` (N,) m: how far the compensation moves the nominal model's tool (what it corrects);
    ``left`` the targets left as they were, with why; ``text`` the rewritten file.
    """

    source: str
    result: str
    names: tuple[str, ...]
    kinds: tuple[str, ...]
    original: np.ndarray
    compensated: np.ndarray
    shift: np.ndarray
    left: tuple[tuple[str, str], ...]
    text: str

    @property
    def n_compensated(self) -> int:
        return len(self.names) - len(self.left)

    def large_changes(self, limit: float | None = None) -> list[tuple[str, int, float]]:
        """The compensated targets where a joint moves by more than ``limit`` rad (default
        :data:`LARGE_JOINT_CHANGE`), largest first: ``(name, joint (1-based), change rad)``, each at its largest
        joint. A calibration moves the tool by millimetres: a joint that turns by a degree or more to follow
        it is near a singularity, where the same tool pose is reached by very different joints."""
        limit = LARGE_JOINT_CHANGE if limit is None else limit
        left = {m for m, _ in self.left}
        dq = np.abs(self.compensated - self.original)
        found = [(name, int(np.argmax(row)) + 1, float(row.max())) for name, row in zip(self.names, dq, strict=True)
                 if name not in left and row.max() > limit]
        return sorted(found, key=lambda item: -item[2])

    def table(self) -> pd.DataFrame:
        """One row per target: ``kind``, ``compensated`` (bool), ``shift`` (m), ``dq1..dqn`` (rad)."""
        left = {name for name, _ in self.left}
        data = {"kind": list(self.kinds), "compensated": [n not in left for n in self.names], "shift": self.shift}
        diff = self.compensated - self.original
        data.update({f"dq{j + 1}": diff[:, j] for j in range(diff.shape[1])})
        return pd.DataFrame(data, index=pd.Index(list(self.names), name="target"))

    def report(self) -> str:
        ok = np.array([n not in {m for m, _ in self.left} for n in self.names])
        shift = self.shift[ok] if ok.any() else np.zeros(1)
        dq = np.abs(self.compensated - self.original)[ok] if ok.any() else np.zeros((1, 1))
        counts = ", ".join(f"{self.kinds.count(k)} {k}" for k in dict.fromkeys(self.kinds))
        lines = [f"[[Compensation]] {self.source} for the calibration {self.result}",
                 f"    targets            = {len(self.names)} ({counts}); {self.n_compensated} compensated, "
                 f"{len(self.left)} left as they were",
                 f"    tool shift         = mean {shift.mean() * 1e3:.4f} mm, max {shift.max() * 1e3:.4f} mm "
                 "(the nominal model's tool, compensated against original target: the error the calibration "
                 "removes)",
                 f"    joint change       = max {np.degrees(dq.max()):.5f} deg",
                 "    orientation        = matched through the calibrated model, whose parameters the ball-bar "
                 "does not see (the ball's position is all it measures) are the nominal ones: the tool's "
                 "orientation is compensated only as far as those are right"]
        large = self.large_changes()
        if large:
            shown_ = ", ".join(f"{name} joint {j} {math.degrees(v):.2f} deg" for name, j, v in large[:LIST_LARGE])
            more = f", and {len(large) - LIST_LARGE} more" if len(large) > LIST_LARGE else ""
            lines.append(f"    NEAR A SINGULARITY = {len(large)} target(s) move a joint by more than "
                         f"{math.degrees(LARGE_JOINT_CHANGE):g} deg: {shown_}{more}; check them before running")
        lines += [f"    left as it was     = {name}: {why}" for name, why in self.left]
        return "\n".join(lines) + "\n"

    def _repr_html_(self) -> str:
        return f"<pre>{html.escape(self.report())}</pre>\n{self.table().to_html(max_rows=20)}"

    def to_json(self) -> dict:
        """The summary, then every target (``per_target``: name, kind, joints before and after in rad, shift in
        m); the rewritten program itself is its own file."""
        return {"source": self.source, "result": self.result, "targets": len(self.names),
                "compensated": self.n_compensated, "left": [{"target": n, "reason": w} for n, w in self.left],
                "shift_mean": json_number(float(self.shift.mean())), "shift_max": json_number(float(self.shift.max())),
                "large_joint_changes": [{"target": n, "joint": j, "change": v} for n, j, v in self.large_changes()],
                "per_target": {"names": list(self.names), "kinds": list(self.kinds),
                               "original": [[json_number(float(v)) for v in row] for row in self.original],
                               "compensated": [[json_number(float(v)) for v in row] for row in self.compensated],
                               "shift": [json_number(float(v)) for v in self.shift]}}

    @classmethod
    def from_json(cls, data: dict) -> Compensation:
        """The compensation :meth:`to_json` wrote (its report and table as they were; ``text``, the rewritten
        program, is the file written beside it, not in the JSON: empty here)."""
        try:
            per = data["per_target"]
            n = len(per["names"])

            def joints(rows: list) -> np.ndarray:
                return np.array([[math.nan if v is None else float(v) for v in row] for row in rows],
                                dtype=float).reshape(n, -1)
            return cls(source=str(data["source"]), result=str(data["result"]), names=tuple(per["names"]),
                       kinds=tuple(per["kinds"]), original=joints(per["original"]),
                       compensated=joints(per["compensated"]),
                       shift=np.array([math.nan if v is None else float(v) for v in per["shift"]], dtype=float),
                       left=tuple((str(e["target"]), str(e["reason"])) for e in data["left"]), text="")
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ProgramError(f"not the JSON of graphcal compensate ({type(exc).__name__}: {exc})") from None


def compensate_joints(nominal: RobotModel, calibrated: RobotModel, q: np.ndarray, margin: float = 0.0
                      ) -> tuple[np.ndarray, list[str]]:
    """``q'`` (N, n) rad with ``F_cal(q') = F_nom(q)`` for joints ``q`` (N, n); per target "" or why it is left
    as it was (then ``q'`` is ``q``)."""
    q = np.asarray(q, dtype=float)
    target = forward(nominal, q)
    out, ok = pose_ik(calibrated, target[:, :3, 3], target[:, :3, :3], q, tol=POSE_TOLERANCE)
    inside = calibrated.within_limits(out, tol=-margin)
    why = ["" if good and lim else "the IK of the calibrated model does not converge" if not good else
           "the compensated joints leave the joint limits" for good, lim in zip(ok, inside, strict=True)]
    out[~(ok & inside)] = q[~(ok & inside)]
    return out, why


def _quadrant(angle: np.ndarray) -> np.ndarray:
    return np.floor(np.asarray(angle) / (math.pi / 2)).astype(int)


def _nominal_ik(nominal: RobotModel, pose: np.ndarray, conf: tuple[int, int, int], seeds: int = 96
                ) -> tuple[np.ndarray | None, str]:
    """The nominal IK solution of one tool pose (4, 4) in the configuration ``cf1, cf4, cf6``, or (None, why)."""
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(nominal.lower), np.asarray(nominal.upper)
    start = rng.uniform(np.maximum(lo, -math.pi), np.minimum(hi, math.pi), (seeds, nominal.n_joints))
    for col, cf in zip((0, 3, 5), conf, strict=True):  # half the seeds in the quadrants asked for
        start[: seeds // 2, col] = (cf + rng.uniform(0.05, 0.95, seeds // 2)) * math.pi / 2
    q, ok = pose_ik(nominal, np.repeat(pose[None, :3, 3], seeds, 0), np.repeat(pose[None, :3, :3], seeds, 0),
                    np.clip(start, lo, hi), tol=POSE_TOLERANCE)
    match = ok & nominal.within_limits(q) & np.all(_quadrant(q[:, [0, 3, 5]]) == np.asarray(conf), axis=1)
    if not match.any():
        return None, f"no nominal IK solution in the configuration cf1, cf4, cf6 = {list(conf)}"
    found = q[match]
    distinct = [found[0]]
    for row in found[1:]:
        if all(np.abs(row - d).max() > 1e-6 for d in distinct):
            distinct.append(row)
    if len(distinct) > 1:
        return None, (f"{len(distinct)} nominal IK solutions share cf1, cf4, cf6 = {list(conf)} (cfx, which would "
                      "tell them apart, depends on the robot type); compensate it as a jointtarget")
    return distinct[0], ""


def _numbers(text: str, n: int, what: str) -> list[float]:
    items = [v.strip() for v in text.split(",")]
    if len(items) != n or not all(re.fullmatch(_NUM, v) for v in items):
        raise ProgramError(f"{what}: expected {n} numbers, got '{shown(text.strip())}'")
    values = [float(v) for v in items]
    if not all(math.isfinite(v) for v in values):
        raise ProgramError(f"{what}: expected {n} finite numbers, got '{shown(text.strip())}'")
    return values


#: Largest |cf1|, |cf4|, |cf6| of a robtarget: the quadrant of a joint that turns at most 4 turns each way.
MAX_QUADRANT = 16
#: A robtarget's quaternion must have unit norm to this (RAPID's own tolerance is tighter).
QUATERNION_TOLERANCE = 1e-2


def _joint_degrees(values: list[float], n: int, what: str) -> np.ndarray:
    """A jointtarget's first ``n`` axes (deg) in rad (1, n), each a plausible joint angle."""
    q = np.radians(values[:n])
    for j, (deg, rad) in enumerate(zip(values, q, strict=True)):
        if JOINT_ANGLE.problem(rad, "") is not None:
            raise ProgramError(f"{what}: axis {j + 1} {deg:.6g} deg is not a plausible joint angle "
                               f"({JOINT_ANGLE.reason})")
    return q[None]


def _robtarget(m: re.Match, what: str) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int]]:
    """A robtarget's position (3,) m (from mm), quaternion [w, x, y, z] and cf1, cf4, cf6, each checked."""
    trans = np.asarray(_numbers(m.group(3), 3, what)) * 1e-3
    for axis, value in zip("xyz", trans, strict=True):
        POSITION.check(value, f"{what}: {axis}", ProgramError)
    quat = np.asarray(_numbers(m.group(5), 4, what))
    if abs(float(np.linalg.norm(quat)) - 1.0) > QUATERNION_TOLERANCE:
        raise ProgramError(f"{what}: the orientation [{', '.join(f'{v:.6g}' for v in quat)}] is not a unit quaternion "
                           f"(norm {np.linalg.norm(quat):.6g})")
    conf = _numbers(m.group(7), 4, what)[:3]
    if not all(v == int(v) and abs(v) <= MAX_QUADRANT for v in conf):
        raise ProgramError(f"{what}: cf1, cf4, cf6 must be quadrant numbers (integers up to {MAX_QUADRANT}), got "
                           f"{', '.join(f'{v:g}' for v in conf)}")
    return trans, quat, tuple(int(v) for v in conf)  # type: ignore[return-value]


def compensate_rapid(text: str, nominal: RobotModel, calibrated: RobotModel, origin: str = "<RAPID>",
                     result: str = "") -> Compensation:
    """Every ``jointtarget`` and ``robtarget`` declaration of a RAPID module (one per line) rewritten."""
    lines = text.splitlines(keepends=True)
    names, kinds, original, compensated, left, shift = [], [], [], [], [], []
    n = nominal.n_joints
    for k, line in enumerate(lines):
        code = line.split("!", 1)[0]
        m = _JOINT_RE.search(code)
        if m is not None:
            what = f"{origin}: line {k + 1}: jointtarget {m.group(2)}"
            q = _joint_degrees(_numbers(m.group(3), 6, what), n, what)
            new, why = compensate_joints(nominal, calibrated, q)
            axes = ",".join(f"{v:.6f}" for v in np.degrees(new[0])) + "".join(
                f",{v}" for v in m.group(3).split(",")[n:])
            lines[k] = line[: m.start(3)] + axes + line[m.end(3):]
            names.append(m.group(2))
            kinds.append("jointtarget")
            original.append(q[0])
            compensated.append(new[0])
            if why[0]:
                left.append((m.group(2), why[0]))
            continue
        m = _ROB_RE.search(code)
        if m is None:
            kind = re.search(r"\b(jointtarget|robtarget)\b", code, re.IGNORECASE)
            if kind is not None and ":=" in code:  # a declaration this reader cannot take: never skipped silently
                raise ProgramError(f"{origin}: line {k + 1}: a {kind.group(1)} declaration that is not one "
                                   "line of the form NAME:=[[...],...]; nothing written")
            continue
        what = f"{origin}: line {k + 1}: robtarget {m.group(2)}"
        trans, quat, conf = _robtarget(m, what)
        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_quat([quat[1], quat[2], quat[3], quat[0]]).as_matrix()
        pose[:3, 3] = trans
        q_nom, why = _nominal_ik(nominal, pose, conf)
        names.append(m.group(2))
        kinds.append("robtarget")
        if q_nom is None:
            original.append(np.full(n, np.nan))
            compensated.append(np.full(n, np.nan))
            left.append((m.group(2), why))
            continue
        q_cal, ok = pose_ik(calibrated, pose[None, :3, 3], pose[None, :3, :3], q_nom[None], tol=POSE_TOLERANCE)
        original.append(q_nom)
        if not ok[0] or not calibrated.within_limits(q_cal)[0]:
            compensated.append(q_nom)
            left.append((m.group(2), "the IK of the calibrated model does not converge inside the joint limits"))
            continue
        if np.any(_quadrant(q_cal[0, [0, 3, 5]]) != np.asarray(conf)):
            compensated.append(q_nom)
            left.append((m.group(2), "the compensated joints cross into another quadrant of joint 1, 4 or 6"))
            continue
        compensated.append(q_cal[0])
        new = forward(nominal, q_cal)[0]
        w = Rotation.from_matrix(new[:3, :3]).as_quat()  # x, y, z, w
        w = w if np.dot([w[3], *w[:3]], quat) >= 0 else -w  # the sign of the quaternion as written
        lines[k] = (line[: m.start(3)] + ",".join(f"{v * 1e3:.4f}" for v in new[:3, 3]) + line[m.end(3): m.start(5)]
                    + ",".join(f"{v:.9f}" for v in (w[3], w[0], w[1], w[2])) + line[m.end(5):])
    if not names:
        raise ProgramError(f"{origin}: no jointtarget or robtarget declarations to compensate")
    original_q, new_q = np.array(original), np.array(compensated)
    shift = _shift(nominal, original_q, new_q)
    head = (f"    ! compensated by graphcal for the calibration {result}: {len(names) - len(left)} of {len(names)} "
            "targets; left as they were:" + "".join(f" {nm} ({why});" for nm, why in left) + "\n")
    module = next((i for i, line in enumerate(lines) if re.match(r"\s*MODULE\b", line, re.IGNORECASE)), -1)
    lines.insert(module + 1, head)
    return Compensation(source=origin, result=result, names=tuple(names), kinds=tuple(kinds), original=original_q,
                        compensated=new_q, shift=shift, left=tuple(left), text="".join(lines))


def _shift(nominal: RobotModel, original: np.ndarray, compensated: np.ndarray) -> np.ndarray:
    """``|p_nom(q') - p_nom(q)|`` (N,) m, zero where either is unknown."""
    good = np.all(np.isfinite(original), axis=1) & np.all(np.isfinite(compensated), axis=1)
    out = np.zeros(original.shape[0])
    if good.any():
        out[good] = np.linalg.norm(forward(nominal, compensated[good])[:, :3, 3]
                                   - forward(nominal, original[good])[:, :3, 3], axis=1)
    return out


def compensate(program: Path | str, cal: Calibration, force: bool = False) -> Compensation:
    """A RAPID module (``.mod``/``.modx``/``.prg``) or a program CSV rewritten for the calibration ``cal``
    (``CalibrationResult.read`` of a result JSON; see the module docstring). A result whose solve did not
    converge is refused unless ``force`` (:func:`graphcal.data.results.check_usable`)."""
    if isinstance(cal, (str, Path)):
        raise ProgramError(f"{cal}: a result JSON is read with CalibrationResult.read(path); pass the result")
    program, result = Path(program), calibration_name(cal)
    check_usable(cal, result, force)
    if not program.is_file():
        raise ProgramError(f"{program}: program file not found")
    if program.suffix.lower() == ".csv":
        if is_station_csv(program):  # its CSV's moves and readings would not survive a plain program's rewrite
            raise ProgramError(f"{program}: a program over positioner stations; compensate its RAPID module "
                               "instead (the positioner's external axes are kept as they are)")
        prog = load_program(program)
        new, why = compensate_joints(cal.nominal, cal.calibrated, prog.joints)
        left = tuple((f"target {int(t)} (row {i + 1})", w)
                     for i, (t, w) in enumerate(zip(prog.target, why, strict=True)) if w)
        text = replace(prog, joints=new).csv()
        note = (f"# compensated = for the calibration {result}: {len(why) - len(left)} of {len(why)} targets; "
                f"{len(left)} left as they were" + "".join(f"; {n}: {w}" for n, w in left) + "\n")
        first, _, rest = text.partition("\n")
        return _warned(Compensation(source=str(program), result=str(result),
                                    names=tuple(f"target {int(t)} (row {i + 1})" for i, t in enumerate(prog.target)),
                                    kinds=("program",) * len(why), original=prog.joints, compensated=new,
                                    shift=_shift(cal.nominal, prog.joints, new), left=left,
                                    text=f"{first}\n{note}{rest}"))
    return _warned(compensate_rapid(read_text(program, ProgramError), cal.nominal, cal.calibrated, origin=str(program),
                                    result=str(result)))


def _warned(done: Compensation) -> Compensation:
    """``done``, with a warning when a target moves a joint by more than :data:`LARGE_JOINT_CHANGE`."""
    large = done.large_changes()
    if large:
        name, joint, value = large[0]
        warnings.warn(GraphcalWarning(
            f"{done.source}: {len(large)} compensated target(s) move a joint by more than "
            f"{math.degrees(LARGE_JOINT_CHANGE):g} deg, the largest {name} joint {joint} by {math.degrees(value):.1f} "
            "deg: near a singularity (listed in the report)"), stacklevel=3)
    return done
