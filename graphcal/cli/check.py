"""``graphcal check-program``: is a program's motion free of collisions in its cell."""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

from graphcal.cli.args import add_robot_flags, point, robot_links


def add_cell_flag(p: argparse.ArgumentParser) -> None:
    """``--cell cell.toml``: the robot's cell (default: the floor and the fixture's stand)."""
    p.add_argument("--cell", type=Path, metavar="CELL.toml",
                   help="the cell: floor, boxes, cylinders, the stand, rod, ball and tool radii, m (docs/cell.md; "
                        "default: the floor at z = 0 and the fixture's stand)")


def cmd_check_program(args: argparse.Namespace) -> int:
    """Exit 0 when nothing collides, 1 when anything does (each target and move listed), 2 on bad input."""
    from graphcal.cell.description import load_cell
    from graphcal.program.collision import check_program
    from graphcal.program.program import load_program
    from graphcal.robot.files import load_robot

    cell = load_cell(args.cell)
    from graphcal.program.stations import is_station_csv

    if is_station_csv(args.program):
        return _check_station_program(args, cell)
    program = load_program(args.program, robot=args.robot, fixture=args.fixture, rod_length=args.rod_length)
    model = load_robot(program.robot, **(robot_links(args) or program.links))
    if program.tool is not None:  # the CSV's '# tool' line: the ball and tool where the program has them
        model = replace(model, tool=program.tool)
    if model.n_joints != program.joints.shape[1]:
        from graphcal.program.options import ProgramError

        raise ProgramError(f"{args.program}: {program.joints.shape[1]} joint columns, robot '{program.robot}' has "
                           f"{model.n_joints} joints")
    check = check_program(program, cell, model, step=math.radians(args.step))
    print(check.report(), end="")
    return 0 if check.clean else 1


def _check_station_program(args: argparse.Namespace, cell) -> int:
    """``check-program S.csv`` of a program over positioner stations: every station's program with the gimbal
    where the positioner puts it, and every move between stations; exit 1 when anything collides."""
    from graphcal.errors import GraphcalError
    from graphcal.program.stations import check_station_program, load_station_program

    given = [f for f, v in (("--robot", args.robot), ("--fixture", args.fixture), ("--rod-length", args.rod_length))
             if v is not None]
    if given:
        raise GraphcalError(f"{', '.join(given)}: {args.program} is a program over positioner stations; its robot, "
                            "rod and the gimbal at every station come from its header lines")
    held = load_station_program(args.program)
    model = held.programs[0].model()
    checks, moves = check_station_program(held, cell, model, step=math.radians(args.step))
    for k, check in enumerate(checks):
        print(f"station {k}:")
        print("".join(f"  {line}\n" for line in check.report().splitlines()), end="")
    for k, move in enumerate(moves):
        for what, check in move.checks():
            closest = min(check.closest, key=lambda c: c.distance)
            print(f"move station {k} -> {k + 1}, {what}: smallest clearance {closest.distance * 1e3:.1f} mm "
                  f"({closest.first} vs {closest.second})"
                  + ("" if check.clean else f", {len(check.collisions)} collision(s)"))
            print("".join(f"  {c.describe(check.labels[c.where])}\n" for c in check.collisions), end="")
    clean = all(c.clean for c in checks) and all(m.clean for m in moves)
    return 0 if clean else 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``check-program`` to the sub-commands."""
    p = sub.add_parser(
        "check-program", help="check a program's targets and the moves between them for collisions",
        description="Every target of a program CSV and the straight joint-space moves between them (sampled at "
                    "--step degrees of the largest joint's travel) are checked: the robot's links (capsules of the "
                    "robot file's link_radius), tool and ball against the cell, the rod and each other. Exit 1 "
                    "when anything collides, naming the target, the bodies and the distance. SI units: m, rad.",
    )
    p.add_argument("program", type=Path, metavar="PROGRAM.csv")
    add_robot_flags(p, None)
    p.add_argument("--fixture", type=point, metavar="X,Y,Z",
                   help="fixture (gimbal) centre in m, base frame (default: the CSV's '# fixture' line)")
    p.add_argument("--rod-length", type=float, metavar="L",
                   help="rod length in m, ball centre to gimbal centre (default: the CSV's '# rod_length' line)")
    add_cell_flag(p)
    p.add_argument("--step", type=float, default=1.0, metavar="DEG",
                   help="sample the moves every DEG degrees of the largest joint's travel (default 1)")
    p.set_defaults(func=cmd_check_program)
