"""RAPID modules of a ball-bar program (ABB controllers): writing and reading back.

:func:`rapid_module` writes a program as a RAPID module (``MODULE ...
ENDMODULE``): one ``CONST jointtarget`` per target in degrees (printed to
1e-6 deg) with the external axes 9E9, and a ``PROC main()`` that runs
``MoveAbsJ`` through them in order; recorded spiral targets and the dock use
zone ``fine``, transport targets ``z5``. :func:`parse_rapid` reads the joint
targets back in ``MoveAbsJ`` order. graphcal's joint angles are exported as
they are, i.e. the models are taken to use the controller's axis angles and
signs. Degrees only in the RAPID text; rad everywhere else. The module that
also records every pose to ``graphcal record`` is
:mod:`graphcal.program.rapid_record`'s.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from graphcal.program.options import ProgramError

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.program.program import Program

#: External axes of a jointtarget when the robot has none.
RAPID_NO_AXIS = "9E9"


def _no_negative_zero(value: float, digits: int) -> float:
    """``value`` rounded to ``digits`` decimals, with -0.0 printed as 0.0."""
    r = round(float(value), digits)
    return 0.0 if r == 0.0 else r


# ------------------------------------------------------------------ RAPID out
def target_names(program: Program) -> list[str]:
    """The jointtargets' names, ``jt0001``... (at least four digits), one per target."""
    width = max(4, len(str(program.n_targets)))
    return [f"jt{k + 1:0{width}d}" for k in range(program.n_targets)]


def set_up_comment(program: Program) -> str:
    """The module's comment line naming the robot, the fixture and the rod (m)."""
    return (f"    ! robot {program.robot}; fixture [{', '.join(f'{v:.6f}' for v in program.fixture)}] m; "
            f"rod {program.rod_length:.6f} m")


def external_axes(external: Sequence[float] | None) -> str:
    """A jointtarget's ``extjoint`` part: the external axes ``external`` (rad, at most six; a positioner's
    readings) in degrees to 1e-6 deg, the others 9E9."""
    values = [] if external is None else [f"{_no_negative_zero(v, 6):.6f}" for v in np.degrees(external)]
    if len(values) > 6:
        raise ProgramError(f"a jointtarget has six external axes; got {len(values)}")
    return ",".join(values + [RAPID_NO_AXIS] * (6 - len(values)))


def target_declarations(program: Program, names: list[str], external: Sequence[float] | None = None) -> list[str]:
    """The module's comment lines on the targets left out, then one ``CONST jointtarget`` per target (axes in
    degrees to 1e-6 deg, external axes ``external`` rad in degrees, else 9E9; ``external`` (m,) for every
    target, or (N, m) one row per target)."""
    lines = []
    if program.unreachable:
        lines.append(f"    ! {len(program.unreachable)} planned target(s) unreachable and left out:")
        lines += [f"    !   {u}" for u in program.unreachable]
    per_target = external is not None and np.ndim(external) == 2
    if per_target and len(external) != program.n_targets:
        raise ProgramError(f"external axes: {len(external)} rows for {program.n_targets} targets")
    ext = [external_axes(row) for row in external] if per_target else [external_axes(external)] * program.n_targets
    for name, row, axes_e in zip(names, np.degrees(program.joints), ext, strict=True):
        axes = ",".join(f"{_no_negative_zero(v, 6):.6f}" for v in row)
        lines.append(f"    CONST jointtarget {name}:=[[{axes}],[{axes_e}]];")
    return lines


def rapid_module(program: Program, module: str = "GraphcalBallbar", speed: str = "v50",
                 transport_speed: str = "v100", tool: str = "tool0", external: Sequence[float] | None = None,
                 external_note: str = "", notes: dict[int, str] | None = None,
                 leave: dict[int, str] | None = None) -> str:
    """The program as a RAPID module (:meth:`graphcal.program.program.Program.rapid`).

    One ``CONST jointtarget`` per target (axes in degrees, printed to
    1e-6 deg; external axes 9E9, or ``external``, rad, in degrees: a
    positioner's station, or (N, m) per target; ``external_note`` a comment naming it; ``notes`` comments
    before some targets' moves, by index; ``leave``: what the operator is told where a pass begins, by
    index), and a ``PROC main()`` that runs
    ``MoveAbsJ`` through them in order: recorded spiral targets and
    the dock at ``speed`` with zone ``fine`` (the robot stops there),
    transport targets at ``transport_speed`` with zone ``z5``. Between two passes the operator leaves the
    ball-bar in its dock (a ``Stop``) before the tool backs off it, and takes it again (a ``Stop``) once the
    tool has approached the next dock.
    """
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,31}", module):
        raise ProgramError(f"RAPID module name '{module}' must be a letter then up to 31 letters, digits or _")
    names = target_names(program)
    lines = [
        f"MODULE {module}",
        "    ! Double ball-bar calibration program, generated by graphcal.",
        set_up_comment(program),
        f"    ! {program.n_targets} joint targets (deg): {program.kinds.count('spiral')} spiral (record), "
        f"{program.kinds.count('transport')} transport, {program.kinds.count('dock')} dock",
        *([f"    ! {external_note}"] if external_note else []),
        *target_declarations(program, names, external),
    ]
    lines += ["", "    PROC main()"]
    previous = None
    wrist, starts, free = program.wrist, program.pass_starts, program.free
    take_at = -1  # the dock where the ball-bar is taken again, after the tool's approach to it
    for k, (name, kind, spiral) in enumerate(zip(names, program.kinds, program.spiral, strict=True)):
        label = f"spiral {spiral}" if kind == "spiral" else kind
        if notes and k in notes:
            lines.append(f"        ! {notes[k]}")
        if starts[k]:  # at the dock: leave the ball-bar, change the configuration, take it again
            take_at = next((j for j in range(k, program.n_targets) if not free[j]), k)
            if leave and k in leave:
                lines += [f"        ! pass {int(program.passes[k]) + 1}", f'        TPWrite "{leave[k]}";']
            elif wrist[take_at] != wrist[k - 1]:
                lines += ["        ! the other wrist configuration: the same flange pose, joint 5 mirrored",
                          '        TPWrite "graphcal: leave the ball-bar in its dock; the wrist flips next";']
            else:
                lines += [f"        ! pass {int(program.passes[k]) + 1}: the next spirals start from the dock afresh",
                          '        TPWrite "graphcal: leave the ball-bar in its dock; the arm changes '
                          'configuration next";']
            lines.append("        Stop;")
            previous = label if take_at == k else None
        if k == take_at:
            lines += [f"        MoveAbsJ {name}, {speed}, fine, {tool};",
                      '        TPWrite "graphcal: take the ball-bar again, then continue";',
                      "        Stop;"]
            previous = label
            continue
        if label != previous:
            lines.append(f"        ! {label}")
            previous = label
        if kind == "spiral":
            lines.append(f"        MoveAbsJ {name}, {speed}, fine, {tool};")
        elif kind == "dock":
            lines.append(f"        MoveAbsJ {name}, {speed}, fine, {tool};")
        else:
            lines.append(f"        MoveAbsJ {name}, {transport_speed}, z5, {tool};")
    lines += ["    ENDPROC", "ENDMODULE", ""]
    return "\n".join(lines)


# ------------------------------------------------------------------- RAPID in
@dataclass(frozen=True, eq=False)
class RapidProgram:
    """A parsed RAPID module: the joint targets in the order ``MoveAbsJ`` visits them.

    ``joints`` (N, 6) in rad, ``names`` the jointtarget names, ``external``
    (N, 6) the external axes as written (9E9 for none).
    """

    module: str
    names: tuple[str, ...]
    joints: np.ndarray
    external: np.ndarray


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_CONST_RE = re.compile(
    r"CONST\s+jointtarget\s+([A-Za-z][A-Za-z0-9_]*)\s*:=\s*\[\s*\[([^\]]*)\]\s*,\s*\[([^\]]*)\]\s*\]\s*;",
    re.IGNORECASE,
)
_MOVE_RE = re.compile(r"^\s*MoveAbsJ\s+([A-Za-z][A-Za-z0-9_]*)", re.IGNORECASE)


def _numbers(text: str, what: str) -> list[float]:
    items = [v.strip() for v in text.split(",")]
    if len(items) != 6 or not all(re.fullmatch(_NUM, v) for v in items):
        raise ProgramError(f"{what}: expected 6 numbers, got '{text.strip()}'")
    return [float(v) for v in items]


def parse_rapid(text: str, origin: str = "<RAPID>") -> RapidProgram:
    """Read the joint targets back from a RAPID module written by :meth:`Program.rapid`.

    Parameters
    ----------
    text : the module's text
    origin : name of the file, for messages

    Returns
    -------
    RapidProgram with joints in rad, in ``MoveAbsJ`` order.
    """
    lines = [ln.split("!", 1)[0] for ln in text.splitlines()]
    head = re.match(r"\s*MODULE\s+([A-Za-z][A-Za-z0-9_]*)", "\n".join(lines))
    if head is None or not re.search(r"^\s*ENDMODULE\s*$", "\n".join(lines), re.MULTILINE):
        raise ProgramError(f"{origin}: not a RAPID module (MODULE name ... ENDMODULE)")
    targets: dict[str, tuple[list[float], list[float]]] = {}
    order: list[str] = []
    for number, line in enumerate(lines, start=1):
        if "jointtarget" in line.lower():
            m = _CONST_RE.search(line)
            if m is None:
                raise ProgramError(f"{origin}: line {number}: malformed jointtarget")
            what = f"{origin}: line {number}: jointtarget {m.group(1)}"
            targets[m.group(1)] = (_numbers(m.group(2), what), _numbers(m.group(3), what))
            continue
        m = _MOVE_RE.match(line)
        if m is not None:
            if m.group(1) not in targets:
                raise ProgramError(f"{origin}: line {number}: MoveAbsJ to undeclared jointtarget {m.group(1)}")
            order.append(m.group(1))
    if not order:
        raise ProgramError(f"{origin}: no MoveAbsJ instructions")
    return RapidProgram(
        module=head.group(1),
        names=tuple(order),
        joints=np.radians(np.array([targets[n][0] for n in order])),
        external=np.array([targets[n][1] for n in order]),
    )
