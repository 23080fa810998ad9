"""Pictures of the robot, the ball-bar sphere and a program (thesis Figs 4.4-4.6).

Every function builds a fresh :class:`matplotlib.figure.Figure` with its own
Agg canvas (nothing touches :mod:`matplotlib.pyplot`), or draws on an axes
it is given. Inputs and axes are SI: positions in m, angles in rad; every
axis label names its unit.

- :func:`robot_figure`: the robot as a stick figure at one pose, with the
  sphere when a fixture is given;
- :func:`program_figure`: a program: the robot at a pose on the sphere with
  the spirals, transport paths and dock; one spiral close up with the tool
  axis along it (Fig. 4.4); the joints along the program against their
  limits; the tool tilt from the rod against the cardan limit.

The stick figure joins, for every standard-DH joint i, the origin of frame
i-1, the point ``d_i`` along its z axis, and the origin of frame i (``a_i``
along the new x axis), so offsets look like the links they are; frames
come from :func:`graphcal.robot.kinematics.link_frames`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from graphcal.figures import figure_png, new_figure
from graphcal.io import atomic_write
from graphcal.robot.kinematics import forward, link_frames
from graphcal.robot.positioner import load_positioner

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from graphcal.program.program import Program
    from graphcal.program.stations import StationProgram
    from graphcal.robot.model import RobotModel

#: Colours: one per spiral (cycled), transport, dock, robot, unreachable targets.
SPIRAL_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink",
                  "tab:olive", "tab:cyan")
TRANSPORT_COLOUR = "0.45"
DOCK_COLOUR = "black"
ROBOT_COLOUR = "tab:red"
UNREACHABLE_COLOUR = "red"


def save_png(fig: Figure, path: Path | str, dpi: float | None = None) -> Path:
    """Write the figure to ``path`` as PNG, atomically."""
    return atomic_write(path, figure_png(fig, dpi))


# ------------------------------------------------------------------ geometry
def stick_points(model: "RobotModel", q: np.ndarray) -> np.ndarray:
    """Corner points of the stick figure at one pose, (K, 3) in m, base frame.

    Base origin, then per joint the point ``d_i`` along the previous z axis
    (standard DH) and the joint's frame origin, then the tool point.

    Parameters
    ----------
    model : RobotModel
    q : (n_joints,) array, rad
    """
    q = np.asarray(q, dtype=float).reshape(1, -1)
    frames = link_frames(model, q)[0]
    points = [np.zeros(3)]
    previous = np.eye(4)
    for i in range(model.n_joints):
        if model.convention[i] == "dh":
            points.append(previous[:3, 3] + model.d[i] * previous[:3, 2])
        points.append(frames[i, :3, 3])
        previous = frames[i]
    points.append(forward(model, q)[0, :3, 3])
    return np.array(points)


def _set_equal(ax: "Axes", points: np.ndarray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-3) * 1.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))


def _label3d(ax: "Axes") -> None:
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


# --------------------------------------------------------------- drawing
def draw_robot(ax: "Axes", model: "RobotModel", q: np.ndarray, colour: str = ROBOT_COLOUR,
               label: str | None = "robot") -> np.ndarray:
    """Draw the stick figure at pose ``q`` (rad) on a 3-D axes; returns its points (K, 3) m."""
    pts = stick_points(model, q)
    ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-", color=colour, lw=3, solid_capstyle="round", label=label)
    ax.plot(pts[:-1, 0], pts[:-1, 1], pts[:-1, 2], "o", color="k", ms=3)
    ax.plot([pts[-1, 0]], [pts[-1, 1]], [pts[-1, 2]], "o", color=colour, ms=7, mec="k")  # the tool ball
    ax.plot([0], [0], [0], "s", color="k", ms=8)
    return pts


def draw_sphere(ax: "Axes", centre: Sequence[float], radius: float, colour: str = "0.6") -> np.ndarray:
    """Draw the ball-bar sphere (wireframe) and its centre; returns sample points (K, 3) m."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(0, np.pi, 13))
    c = np.asarray(centre, dtype=float)
    x = c[0] + radius * np.cos(u) * np.sin(v)
    y = c[1] + radius * np.sin(u) * np.sin(v)
    z = c[2] + radius * np.cos(v)
    ax.plot_wireframe(x, y, z, color=colour, lw=0.4, alpha=0.5)
    ax.plot([c[0]], [c[1]], [c[2]], "k+", ms=10, mew=2, label="fixture")
    return np.column_stack([x.ravel(), y.ravel(), z.ravel()])


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """Runs [start, end) where ``mask`` is True."""
    runs, start = [], None
    for k, m in enumerate(list(mask) + [False]):
        if m and start is None:
            start = k
        elif not m and start is not None:
            runs.append((start, k))
            start = None
    return runs


def draw_program(ax: "Axes", program: "Program", model: "RobotModel | None" = None) -> np.ndarray:
    """Draw a program's tool-ball path: spirals (one colour each), transport (dashed), dock, unreachable.

    Returns the tool points (N, 3), m, of the nominal model at the exported targets.
    """
    model = program.model() if model is None else model
    frames = forward(model, program.joints)
    pts = frames[:, :3, 3]
    ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "--", color=TRANSPORT_COLOUR, lw=0.8, label="transport")
    for s in range(program.n_spirals):
        sel = program.spiral == s
        colour = SPIRAL_COLOURS[s % len(SPIRAL_COLOURS)]
        for a, b in _segments(sel):
            ax.plot(pts[a:b, 0], pts[a:b, 1], pts[a:b, 2], "-", color=colour, lw=1.2,
                    label=f"spiral {s}" if a == np.flatnonzero(sel)[0] else None)
        ax.plot(pts[sel, 0], pts[sel, 1], pts[sel, 2], ".", color=colour, ms=2)
    dock = np.array([k == "dock" for k in program.kinds])
    ax.plot(pts[dock, 0], pts[dock, 1], pts[dock, 2], "D", color=DOCK_COLOUR, ms=6, label="dock")
    if program.path is not None and program.unreachable:
        bad = program.path.positions[[u.target for u in program.unreachable]]
        ax.plot(bad[:, 0], bad[:, 1], bad[:, 2], "x", color=UNREACHABLE_COLOUR, ms=5,
                label=f"unreachable ({len(bad)})")
    return pts


def draw_tool_axes(ax: "Axes", program: "Program", spiral: int = 0, every: int = 2, length: float | None = None,
                   model: "RobotModel | None" = None) -> None:
    """Draw the tool z axis (arrows, ``length`` m) at every ``every``-th target of one spiral."""
    model = program.model() if model is None else model
    sel = np.flatnonzero(program.spiral == spiral)[::every]
    if sel.size == 0:
        return
    frames = forward(model, program.joints[sel])
    p, z = frames[:, :3, 3], frames[:, :3, 2]
    length = 0.25 * program.rod_length if length is None else length
    # Arrows end at the ball: they show the tool pointing in, towards the fixture.
    tail = p - length * z
    ax.quiver(tail[:, 0], tail[:, 1], tail[:, 2], z[:, 0], z[:, 1], z[:, 2], length=length, normalize=True,
              color="tab:red", lw=0.8, arrow_length_ratio=0.25, label="tool z axis")


# --------------------------------------------------------------- figures
def robot_figure(model: "RobotModel", q: np.ndarray, fixture: Sequence[float] | None = None,
                 rod_length: float | None = None, title: str | None = None) -> Figure:
    """The robot as a stick figure at pose ``q`` (rad).

    With ``fixture`` (3,) m and ``rod_length`` m the ball-bar sphere is drawn too.
    """
    fig = new_figure(6.0, 6.0)
    ax = fig.add_subplot(projection="3d")
    pts = [draw_robot(ax, model, q)]
    if fixture is not None and rod_length is not None:
        pts.append(draw_sphere(ax, fixture, rod_length))
    _set_equal(ax, np.vstack(pts))
    _label3d(ax)
    ax.set_title(title or f"{model.name} at q = [{', '.join(f'{v:.2f}' for v in np.ravel(q))}] rad")
    ax.legend(loc="upper left", fontsize=8)
    return fig


def program_figure(program: "Program", pose: int | None = None, spiral: int = 0,
                   model: "RobotModel | None" = None) -> Figure:
    """Four panels of a program.

    Parameters
    ----------
    program : Program
    pose : index of the exported target to draw the robot at (default: the
        middle target of ``spiral``)
    spiral : the spiral shown close up with the tool axis
    model : the nominal model (default: the program's robot)
    """
    model = program.model() if model is None else model
    fig = new_figure(13.0, 10.0)
    spiral = spiral if (program.spiral == spiral).any() else int(max(program.spiral.max(), 0))
    in_spiral = np.flatnonzero(program.spiral == spiral)
    if pose is None:
        pose = int(in_spiral[in_spiral.size // 2]) if in_spiral.size else 0

    ax = fig.add_subplot(2, 2, 1, projection="3d")
    robot = draw_robot(ax, model, program.joints[pose], label=f"robot at target {pose}")
    sphere = draw_sphere(ax, program.fixture, program.rod_length)
    draw_program(ax, program, model)
    _set_equal(ax, np.vstack([robot, sphere]))
    _label3d(ax)
    ax.view_init(elev=25, azim=-60)
    ax.set_title(f"{program.robot}: {program.n_targets} targets, {program.n_spirals} spirals "
                 f"({len(program.unreachable)} unreachable)")
    ax.legend(loc="upper left", fontsize=7)

    ax = fig.add_subplot(2, 2, 2, projection="3d")
    pts = draw_program(ax, program, model)
    draw_tool_axes(ax, program, spiral, model=model)
    near = pts[in_spiral] if in_spiral.size else pts
    frames = forward(model, program.joints[in_spiral]) if in_spiral.size else None
    tails = near if frames is None else frames[:, :3, 3] - 0.25 * program.rod_length * frames[:, :3, 2]
    _set_equal(ax, np.vstack([near, tails]))
    _label3d(ax)
    ax.set_title(f"spiral {spiral}: tool z axis along the spiral (thesis Fig. 4.4)")

    ax = fig.add_subplot(2, 2, 3)
    index = np.arange(program.n_targets)
    for j in range(model.n_joints):
        line = ax.plot(index, program.joints[:, j], lw=1.0, label=f"q{j + 1}")[0]
        for lim in (model.lower[j], model.upper[j]):
            if abs(lim) < 1.2 * np.max(np.abs(program.joints)) + 0.5:
                ax.axhline(lim, color=line.get_color(), lw=0.6, ls=":")
    _shade_spirals(ax, program)
    ax.set_xlabel("target index")
    ax.set_ylabel("joint position [rad]")
    ax.set_title("joints along the program (dotted: joint limits in view)")
    ax.legend(ncol=6, fontsize=7, loc="upper right")

    ax = fig.add_subplot(2, 2, 4)
    ax.plot(index, program.tool_tilt(model), color="tab:red", lw=1.0, label="tool tilt from the rod")
    if program.path is not None:
        ax.plot(index, program.path.tilt[program.target], color="k", lw=0.6, ls="--", label="schedule")
    _shade_spirals(ax, program)
    ax.set_xlabel("target index")
    ax.set_ylabel("tilt of the tool z axis from the rod [rad]")
    ax.set_title("cardan joint: tool re-orientation along the program")
    ax.legend(fontsize=7, loc="upper right")
    return fig


def station_program_figure(held: "StationProgram", model: "RobotModel | None" = None) -> Figure:
    """Four panels of a program over positioner stations: every station's ball path and sphere (one colour
    each) with the robot at station 0's middle target; the gimbal's centres and the positioner's sweeps
    between them (straight in its joints); the robot's joints and the positioner's readings along the whole
    run, the stations shaded."""
    model = held.programs[0].model() if model is None else model
    pos = load_positioner(held.positioner)
    centres = held.centres()
    fig = new_figure(13.0, 10.0)
    colours = [SPIRAL_COLOURS[k % len(SPIRAL_COLOURS)] for k in range(held.n_stations)]

    ax = fig.add_subplot(2, 2, 1, projection="3d")
    first = held.programs[0]
    points = [draw_robot(ax, model, first.joints[first.n_targets // 2], label="robot at station 0")]
    for k, (program, colour) in enumerate(zip(held.programs, colours, strict=True)):
        pts = forward(model, program.joints)[:, :3, 3]
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-", color=colour, lw=0.9, label=f"station {k}")
        points.append(pts)
    _set_equal(ax, np.vstack(points))
    _label3d(ax)
    ax.view_init(elev=25, azim=-60)
    ax.set_title(f"{held.robot}: {held.n_stations} stations of positioner {pos.name}, {held.n_targets} targets")
    ax.legend(loc="upper left", fontsize=7)

    ax = fig.add_subplot(2, 2, 2, projection="3d")
    spheres = [draw_sphere(ax, c, held.rod_length, colour=colour) for c, colour in zip(centres, colours, strict=True)]
    for k in range(1, held.n_stations):
        e = held.stations[k - 1] + np.linspace(0.0, 1.0, 60)[:, None] * (held.stations[k] - held.stations[k - 1])
        path = pos.fixture_points(e, held.gimbal).centre
        ax.plot(path[:, 0], path[:, 1], path[:, 2], "-", color="k", lw=1.2,
                label="the positioner's sweep" if k == 1 else None)
    ax.plot(centres[:, 0], centres[:, 1], centres[:, 2], "o", color="k", ms=4)
    _set_equal(ax, np.vstack(spheres))
    _label3d(ax)
    ax.set_title("the gimbal at every station and between them")
    unique = dict(zip(*reversed(ax.get_legend_handles_labels()), strict=True))  # one "fixture" for the stations
    ax.legend(list(unique.values()), list(unique), loc="upper left", fontsize=7)

    station, readings = held.readings()
    joints = held.combined().joints
    index = np.arange(len(station))
    for col, (values, what, unit) in enumerate(((joints, "q", "joint position [rad]"),
                                                (np.degrees(readings), "e", "positioner reading [deg]"))):
        ax = fig.add_subplot(2, 2, 3 + col)
        for j in range(values.shape[1]):
            ax.plot(index, values[:, j], lw=1.0, label=f"{what}{j + 1}")
        for k, colour in enumerate(colours):
            rows = np.flatnonzero(station == k)
            ax.axvspan(rows[0] - 0.5, rows[-1] + 0.5, color=colour, alpha=0.08, lw=0)
        ax.set_xlabel("target index (the whole run; shaded: one station each, with the move to it)")
        ax.set_ylabel(unit)
        ax.legend(ncol=6, fontsize=7, loc="upper right")
    fig.axes[2].set_title("robot joints along the run")
    fig.axes[3].set_title("positioner readings along the run")
    return fig


def _shade_spirals(ax: "Axes", program: "Program") -> None:
    for s in range(program.n_spirals):
        for a, b in _segments(program.spiral == s):
            ax.axvspan(a - 0.5, b - 0.5, color=SPIRAL_COLOURS[s % len(SPIRAL_COLOURS)], alpha=0.08, lw=0)
