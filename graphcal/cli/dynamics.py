"""``graphcal clamping``, ``friction``, ``simulate-clamping`` and ``simulate-friction`` (thesis 3.6, eq. 3.6)."""

from __future__ import annotations

import argparse
from pathlib import Path

from graphcal.cli.args import fraction, non_negative_floats, seed, spec_files
from graphcal.cli.output import stamp, write
from graphcal.dynamics.options import DEFAULT_BAND
from graphcal.errors import GraphcalError
from graphcal.io import check_outputs


def cmd_clamping(args: argparse.Namespace) -> int:
    """``graphcal clamping FILE``: per-joint k and backlash table, then the [dynamics] block."""
    from graphcal.dynamics.clamping import dynamics_toml, fit_clamping
    from graphcal.robot.files import load_robot

    check_outputs({"--toml": args.toml}, inputs=[args.file, *spec_files(args.robot or "")])
    robot = load_robot(args.robot) if args.robot else None
    result = fit_clamping(args.file, band=args.band, regress=args.regress)
    print(result.report(robot))
    block = dynamics_toml(result, robot, source=args.file)
    print(block, end="")
    if args.toml is not None:
        write({args.toml: block}, {args.toml: "the [dynamics] block"})
    return 0


def cmd_friction(args: argparse.Namespace) -> int:
    """``graphcal friction FILE``: eq. 3.6 per joint; exit 1 when a fit did not converge."""
    from graphcal.dynamics.friction import fit_friction
    from graphcal.figures import figure_png
    from graphcal.report.result_figures import friction_figure

    check_outputs({"--plot": args.plot, "--json": args.json, "--toml": args.toml}, inputs=[args.file])
    result = fit_friction(args.file)
    print(result.report(), end="")
    outputs = {}
    if args.toml is not None:
        outputs[args.toml] = result.toml()
    if args.plot is not None:
        outputs[args.plot] = figure_png(friction_figure(result))
    if args.json is not None:
        outputs[args.json] = result.json_text(stamp(args))
    write(outputs)
    return 0 if result.converged else 1


def cmd_simulate_clamping(args: argparse.Namespace) -> int:
    """``graphcal simulate-clamping OUT.csv``: a clamping file from the robot's spring constants."""
    import numpy as np

    from graphcal.robot.files import load_robot
    from graphcal.simulation.dynamics import simulate_clamping

    check_outputs({"output": args.out}, inputs=spec_files(args.robot), replace_existing=args.overwrite)
    robot = load_robot(args.robot)
    if robot.spring_constant is None:
        raise GraphcalError(f"robot '{robot.name}' has no spring constants (spring_constant per [[joint]], "
                            "rad/(N m)) to simulate with")
    n = robot.n_joints
    backlash = args.backlash if len(args.backlash) != 1 else args.backlash * n
    if len(backlash) != n:
        raise GraphcalError(f"--backlash needs one value or {n} (one per joint), got {len(backlash)}")
    data = simulate_clamping(robot.spring_constant, backlash, np.random.default_rng(args.seed), args.out)
    print(f"wrote {args.out}: clamping sweeps of {n} joints of a {robot.name}, {data.joint.size} samples; "
          f"true k [{', '.join(f'{v:g}' for v in robot.spring_constant)}] rad/(N m), backlash "
          f"[{', '.join(f'{v:g}' for v in backlash)}] rad (motor side); noise 1% of max torque, 2e-05 rad")
    return 0


def cmd_simulate_friction(args: argparse.Namespace) -> int:
    """``graphcal simulate-friction OUT.csv``: a friction file from :data:`DEFAULT_FRICTION`."""
    import numpy as np

    from graphcal.simulation.dynamics import DEFAULT_FRICTION, SIM_SPEEDS, simulate_friction

    check_outputs({"output": args.out}, replace_existing=args.overwrite)
    data = simulate_friction(DEFAULT_FRICTION, np.random.default_rng(args.seed), args.out)
    print(f"wrote {args.out}: friction sweeps of {len(DEFAULT_FRICTION)} joints at {len(SIM_SPEEDS)} speeds "
          f"({SIM_SPEEDS[0]:g}..{SIM_SPEEDS[-1]:g} rad/s), {data.joint.size} samples; true parameters:")
    for j, p in enumerate(DEFAULT_FRICTION, start=1):
        print(f"  joint {j}: " + ", ".join(f"{k} {v:g}" for k, v in p.as_dict().items()))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``clamping``, ``friction``, ``simulate-clamping`` and ``simulate-friction`` to the sub-commands."""
    p = sub.add_parser("clamping", help="spring constants and backlash from a clamping file (thesis 3.6)")
    p.add_argument("file", type=Path, metavar="FILE", help="CSV: joint, motor_position (rad), motor_torque (N m)")
    p.add_argument("--band", type=fraction, default=DEFAULT_BAND, metavar="FRACTION",
                   help="leave out torques below this fraction of each joint's largest absolute torque (default "
                        f"{DEFAULT_BAND:g})")
    p.add_argument("--regress", choices=("torque", "position"), default="torque",
                   help="regress torque on position (default: the encoder is the precise sensor) or position on torque")
    p.add_argument("--robot", metavar="NAME", help="robot model (built-in name or TOML path) for gear ratios")
    p.add_argument("--toml", type=Path, metavar="OUT", help="write the [dynamics] block here")
    p.set_defaults(func=cmd_clamping)

    p = sub.add_parser("friction", help="friction model eq. 3.6 from a velocity sweep file")
    p.add_argument("file", type=Path, metavar="FILE", help="CSV: joint, velocity (rad/s), torque (N m)")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="write Fig. 3.12-style plots here")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the parameters as JSON")
    p.add_argument("--toml", type=Path, metavar="OUT",
                   help="write the [friction] block here (experiment.toml: filtered out of the torques before eq. 5.1)")
    p.set_defaults(func=cmd_friction)

    p = sub.add_parser("simulate-clamping", help="write a simulated clamping file")
    p.add_argument("out", type=Path, metavar="OUT.csv")
    p.add_argument("--robot", default="irb140", help="robot with spring constants (default irb140)")
    p.add_argument("--backlash", type=non_negative_floats, default=(0.02,), metavar="B",
                   help="backlash in rad, motor side: one value or one per joint (default 0.02)")
    p.add_argument("--seed", type=seed, default=1, help="random seed (default 1)")
    p.add_argument("--overwrite", action="store_true", help="replace OUT.csv if it exists")
    p.set_defaults(func=cmd_simulate_clamping)

    p = sub.add_parser("simulate-friction", help="write a simulated friction file")
    p.add_argument("out", type=Path, metavar="OUT.csv")
    p.add_argument("--seed", type=seed, default=1, help="random seed (default 1)")
    p.add_argument("--overwrite", action="store_true", help="replace OUT.csv if it exists")
    p.set_defaults(func=cmd_simulate_friction)
