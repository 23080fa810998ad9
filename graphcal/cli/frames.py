"""``graphcal base-frame``: the robot's base frame measured with a tracker, as the thesis measured it (5.5)."""

from __future__ import annotations

import argparse
from pathlib import Path

from graphcal.cli.args import add_robot_flags, positive, robot_links, spec_files
from graphcal.cli.output import stamp, write
from graphcal.io import check_outputs


def cmd_base_frame(args: argparse.Namespace) -> int:
    """``graphcal base-frame TRACKER.csv OUT.toml``: the joint fit with the joint readings, else circles of joints
    1 and 2 and axes from linear moves."""
    from graphcal.robot.files import load_robot
    from graphcal.verification.base_frame import measure_base_frame

    check_outputs({"OUT.toml": args.out, "--json": args.json}, inputs=[args.tracker, *spec_files(args.robot)])
    frame = measure_base_frame(args.tracker, load_robot(args.robot, **robot_links(args)), height=args.height,
                               method=args.method)
    print(frame.report(), end="")
    outputs = {args.out: frame.toml()}
    if args.json is not None:
        outputs[args.json] = frame.json_text(stamp(args))
    write(outputs, {args.out: "the base frame graphcal verify --base-frame reads"})
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``base-frame``."""
    p = sub.add_parser(
        "base-frame", help="measure the robot's base frame with a tracker (thesis 5.5) for graphcal verify",
        description="The robot's base frame in the tracker's frame, as the thesis measured it (5.5): circle fits of "
                    "a marker on link 1 while joint 1 turns and on link 2 while joint 2 turns (the axes), the origin"
                    " on axis 1 the nominal height below axis 2, the axes from linear moves of the tool along base "
                    "x, y (and z). With the robot's joint readings q1..qn (rad) on every row, all points of joints 1"
                    " and 2 are fitted at once with the nominal kinematics instead (the joints method; the lines "
                    "optional, their directions added), and the frame's standard deviations are written too. "
                    "TRACKER.csv has a header row motion,px,py,pz (optionally q1..qn) and one row per measurement in"
                    " the order recorded; motion is joint1, joint2, x, y or z (z optional). SI units: m, rad.")
    p.add_argument("tracker", type=Path, metavar="TRACKER.csv",
                   help="CSV with motion, px, py, pz (m), optionally q1..qn (rad)")
    p.add_argument("out", type=Path, metavar="OUT.toml",
                   help="the base frame as base_frame = [x, y, z, rx, ry, rz] (m, rad), for verify --base-frame")
    add_robot_flags(p, "irb140")
    p.add_argument("--height", type=positive, metavar="M",
                   help="height of axis 2 above the base origin along axis 1, m (default: the robot's nominal, "
                        "0.352 on the IRB 140)")
    p.add_argument("--method", choices=("auto", "joints", "circles"), default="auto",
                   help="joints: one least-squares fit of the joint1 and joint2 points with the joint readings "
                        "q1..qn; circles: the thesis's circle and line fits; auto (default): joints when the file "
                        "has q1..qn")
    p.add_argument("--json", type=Path, metavar="OUT.json", help="write the fits as JSON (SI units)")
    p.set_defaults(func=cmd_base_frame)
