"""What a recording program needs, whatever its language: the options, the docks' roles, the experiment.

A recording program (:mod:`graphcal.program.rapid_record` for ABB,
:mod:`graphcal.program.urscript` for UR) runs the targets of a
:class:`~graphcal.program.program.Program` and, at every recorded target,
sends the measured joints to ``graphcal record``
(:mod:`graphcal.record.server`) over its line protocol: the header
(:func:`header`), answered ``ready N``; then one row per pose, answered
``ok N``, ``identified N`` or ``error: REASON``. The experiment the server
is started with is written beside the program (:func:`experiment_toml`),
so that the header the robot sends is the one the server's experiment
asks for.

The ball-bar is held between two docks: it is taken at a dock whose next
target is on the sphere (a *take* dock) and left at the dock that ends the
pass (a *leave* dock, :func:`dock_roles`). Targets of any other kind
(transport, and kinds such as a retract or an approach beside a dock) are
plain moves. SI units (m, rad, s, kg).
"""

from __future__ import annotations

import ipaddress
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from graphcal.program.options import ProgramError
from graphcal.robot.files import looks_like_path
from graphcal.robot.kinematics import tool_positions

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.program.program import Program

#: seconds the robot waits at a recorded target, after the move's ``fine`` stop, before it reads its joints
SETTLE = 0.5
#: percent of soft servo on every axis while the ball-bar is held (thesis Table 5.4: 80 % gave the constant rod)
SOFTNESS = 80.0
#: kg, the load declared for the ball and its holder when none is given
TOOL_MASS = 0.5
#: seconds the robot waits for each reply of the server before it counts the connection lost
REPLY_TIMEOUT = 30.0
#: the kinds of target between a take dock and a leave dock: the ball-bar is held there
HELD = ("spiral", "transport")
#: what a name in a robot language may be: a letter, then letters, digits or _, 32 characters at most
NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,31}")


@dataclass(frozen=True)
class RecordOptions:
    """How a recording program talks to ``graphcal record`` and treats the ball-bar.

    ``host``/``port``: the server's IPv4 address and port, as the robot
    reaches it; ``settle`` s waited at every recorded target before the
    joints are read; ``softness`` percent of soft servo (0-100) on every axis
    while the ball-bar is held; ``tool_mass`` kg of the ball and its holder
    (the tool's load, its centre of gravity at the ball); ``tool_changer``:
    the (output, input) signals of a tool changer that locks the ball-bar on
    (signal names in RAPID, port numbers 0-7 in URScript), None for an
    operator who takes and leaves it, the program stopped;
    ``reply_timeout`` s waited for each reply; ``torques``: send the motor
    torques too (``tau1..taun``, the experiment's ``[dynamics]``).
    """

    host: str
    port: int
    settle: float = SETTLE
    softness: float = SOFTNESS
    tool_mass: float = TOOL_MASS
    tool_changer: tuple[str, str] | None = None
    reply_timeout: float = REPLY_TIMEOUT
    torques: bool = False

    def __post_init__(self) -> None:
        try:
            ip = ipaddress.ip_address(self.host)
        except ValueError:
            ip = None
        if ip is None or ip.version != 4:
            raise ProgramError(f"record: '{self.host}' is not an IPv4 address (the robot connects to the address "
                               "of the machine running graphcal record, e.g. 192.168.125.10:5005)")
        if isinstance(self.port, bool) or not isinstance(self.port, int) or not 1 <= self.port <= 65535:
            raise ProgramError(f"record: port {self.port!r} must be a whole number 1-65535")
        for name, value, low, high, unit in (("settle", self.settle, 0.0, 60.0, "s"),
                                              ("softness", self.softness, 0.0, 100.0, "%"),
                                              ("reply_timeout", self.reply_timeout, 1.0, 3600.0, "s")):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and low <= value <= high):
                raise ProgramError(f"{name} must be a number from {low:g} to {high:g} {unit}; got {value!r}")
        if isinstance(self.tool_mass, bool) or not isinstance(self.tool_mass, (int, float)) or not (
                math.isfinite(self.tool_mass) and 0.0 < self.tool_mass <= 100.0):
            raise ProgramError(f"tool_mass must be a positive mass in kg, at most 100; got {self.tool_mass!r}")
        if self.tool_changer is not None and len(self.tool_changer) != 2:
            raise ProgramError(f"tool_changer must be two signals (output, input); got {self.tool_changer!r}")

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"


def record_options(address: str, **options) -> RecordOptions:
    """RecordOptions from ``HOST:PORT`` (an IPv4 address: the robot has no name service) and the other options."""
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ProgramError(f"record: '{address}' is not HOST:PORT, e.g. 192.168.125.10:5005 (the address of the "
                           "machine running graphcal record, as the robot reaches it)")
    return RecordOptions(host=host, port=int(port), **options)


def header(program: Program, torques: bool = False, external: int = 0) -> tuple[str, ...]:
    """The ``poses.csv`` header the robot sends: ``q1..qn`` (one fixture), ``e1..em`` with ``external`` axes (a
    positioner's readings), then ``tau1..taun`` with ``torques``."""
    n = program.joints.shape[1]
    return (tuple(f"q{i + 1}" for i in range(n)) + tuple(f"e{j + 1}" for j in range(external))
            + (tuple(f"tau{i + 1}" for i in range(n)) if torques else ()))


def dock_roles(kinds: Sequence[str], passes: Sequence[int]) -> dict[int, str]:
    """``{index: "take" | "leave"}`` for the docks where the ball-bar is taken or left.

    A dock whose next target is held (:data:`HELD`) in the same pass takes
    the ball-bar; a dock reached with it held, whose next target is not held
    or belongs to another pass (or which ends the program), leaves it. A
    recorded target outside a take-to-leave stretch, or a program that ends
    with the ball-bar held, is refused.
    """
    roles: dict[int, str] = {}
    held = False
    n = len(kinds)
    for k, kind in enumerate(kinds):
        ahead = kinds[k + 1] if k + 1 < n else None
        same = k + 1 < n and passes[k + 1] == passes[k]
        if kind == "dock":
            if held and (ahead not in HELD or not same):
                roles[k], held = "leave", False
            elif not held and ahead in HELD and same:
                roles[k], held = "take", True
        elif kind == "spiral" and not held:
            raise ProgramError(f"target {k} is recorded but the ball-bar is not held there (no dock before it in "
                               "its pass)")
    if held:
        raise ProgramError("the program ends with the ball-bar held: its last target is not a dock")
    return roles


def softening_targets(program: Program, roles: dict[int, str]) -> dict[int, int]:
    """``{leave dock: take dock}``: where each pass was softened, to harden it there again.

    The leave dock is the take dock's point on the sphere, but its joints
    may differ (the roll of the last joint): the robot moves back to the take
    dock's joints before it hardens. That move is refused if the nominal
    ball leaves the dock point by more than 0.5 mm on the way (the controller
    interpolates the joints).
    """
    model = program.model()
    out: dict[int, int] = {}
    take = None
    for k in sorted(roles):
        if roles[k] == "take":
            take = k
            continue
        assert take is not None
        out[k] = take
        q0, q1 = program.joints[k], program.joints[take]
        if np.allclose(q0, q1, atol=1e-9):
            continue
        t = np.linspace(0.0, 1.0, 33)[:, None]
        ball = tool_positions(model, q0 + t * (q1 - q0))
        moved = float(np.max(np.linalg.norm(ball - ball[0], axis=1)))
        if moved > 5e-4:
            raise ProgramError(f"target {k} (a dock): the move back to the joints where the pass was softened "
                               f"(target {take}) takes the ball {moved * 1e3:.1f} mm off the dock; the soft "
                               "servo must end where it began")
    return out


def leave_text(program: Program, roles: dict[int, str], k: int) -> str:
    """What the operator is told at leave dock ``k``: why the ball-bar is left (the next pass, or the end)."""
    later = [j for j in sorted(roles) if j > k and roles[j] == "take"]
    if not later:
        return "graphcal: the program ends: leave the ball-bar in its dock"
    if program.wrist[later[0]] != program.wrist[k]:
        return "graphcal: leave the ball-bar in its dock; the wrist flips next"
    return "graphcal: leave the ball-bar in its dock; the arm changes configuration next"


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def experiment_toml(program: Program, noise: float | Sequence[float], options: RecordOptions,
                    positioner: tuple[str, Sequence[float], float] | None = None,
                    positioner_held: tuple[tuple[str, ...], Mapping[str, str]] | None = None) -> str:
    """The ``experiment.toml`` to start ``graphcal record`` with for this program.

    The robot as the program names it (a robot file by its absolute path),
    the programmed rod length (held fixed) and fixture centre (a guess the
    solve refines), and the joint noise the program was planned for; with
    ``options.torques`` the ``[dynamics]`` block of the robot's spring
    constants and gear ratios (the rows then carry the motor torques). A
    program planned for another tool than its robot file's is refused: the
    experiment names the robot file, whose tool the solve would use. With ``positioner`` (its spec, a built-in
    name or a positioner file, the gimbal point in its last frame, m, and its encoders' noise, rad) the gimbal
    on that positioner: the ``[positioner]`` block, the fixture the gimbal point (a guess the solve refines),
    the rows carrying its readings ``e1..em``; ``positioner_held`` (its whole held set and, for those the
    stations cannot identify, each one's tie) its ``fixed`` list, so that the live estimate and the solve
    hold what the stations cannot place.
    """
    if program.tool is not None:
        raise ProgramError(f"the program is planned for tool {list(program.tool)} m, not its robot file's: the "
                           "experiment names the robot file; give a robot TOML file with that tool instead")
    robot = program.robot
    if looks_like_path(robot):
        robot = str(Path(robot).resolve())
    noise_values = [float(v) for v in np.atleast_1d(np.asarray(noise, dtype=float))]
    sigma = repr(noise_values[0]) if len(set(noise_values)) == 1 else "[" + ", ".join(map(repr, noise_values)) + "]"
    lines = [
        "# The experiment of a recording program written by graphcal program: start the server with",
        f"#   graphcal record OUTDIR --listen {options.address} --experiment THIS_FILE",
        "# (the listen address is the one the robot connects to; a non-loopback one also needs --allow-remote).",
        f"robot = {_toml_string(robot)}",
        "",
        "[ballbar]",
        f"rod_length = {program.rod_length!r}  # m, as given to graphcal program: put the measured length here",
        "rod_length_known = true",
        "",
        "[joints]",
        f"noise_sigma = {sigma}  # rad",
        "",
        "[[fixture]]",
        "id = 0",
        f"centre = [{', '.join(repr(float(v)) for v in program.fixture)}]  # m, the programmed centre: a guess",
        "",
    ]
    if positioner is not None:
        spec, gimbal, sigma = positioner
        spec = str(Path(spec).resolve()) if looks_like_path(spec) else spec
        lines[-2] = (f"centre = [{', '.join(repr(float(v)) for v in gimbal)}]  # m, the gimbal point in the "
                     "positioner's last frame: a guess")
        lines += ["[positioner]  # the gimbal on it: every row carries its readings e1.. (rad)",
                  f"model = {_toml_string(spec)}",
                  *([f"noise_sigma = {float(sigma)!r}  # rad, its encoders"] if sigma else [])]
        if positioner_held is not None and positioner_held[1]:
            held, ties = positioner_held
            lines += [f"# held at nominal: its default fixed set and what the stations cannot identify "
                      f"({'; '.join(r.rpartition(': ')[2] for r in ties.values())})",
                      f"fixed = [{', '.join(_toml_string(n) for n in held)}]"]
        lines.append("")
    if options.torques:
        model = program.model()
        if model.spring_constant is None or model.gear_ratio is None:
            raise ProgramError(f"torques: robot '{program.robot}' has no spring constants or gear ratios for the "
                               "experiment's [dynamics] block")
        lines += ["[dynamics]  # the rows carry the motor torques: the readings are corrected for joint compliance",
                  f"spring_constant = [{', '.join(repr(float(v)) for v in model.spring_constant)}]  # rad/(N m)",
                  f"gear_ratio = [{', '.join(repr(float(v)) for v in model.gear_ratio)}]", ""]
    return "\n".join(lines)
