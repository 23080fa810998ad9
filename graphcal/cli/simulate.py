"""``graphcal simulate``: a shadow robot on the ball-bar, at random poses or running a program."""

from __future__ import annotations

import argparse
from pathlib import Path

from graphcal.cli.args import (
    add_robot_flags,
    errors_spec,
    floats,
    names,
    non_negative,
    point,
    positive,
    robot_links,
    seed,
    spec_files,
)
from graphcal.errors import GraphcalError


def _noise(args: argparse.Namespace) -> float | tuple[float, ...]:
    return args.noise[0] if len(args.noise) == 1 else tuple(args.noise)


def _noise_text(sim) -> str:
    return ", ".join(f"{v * 1e6:g}" for v in sorted(set(sim.noise_sigma.tolist())))


def cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from graphcal.data.dataset import EXPERIMENT
    from graphcal.io import check_output_directory
    from graphcal.simulation.shadow import SimulationSpec, errors_from_spec, simulate

    inputs = [*(args.program or ()), *spec_files(args.robot), *spec_files(args.inertials or ""),
              *(spec_files(args.positioner) if args.positioner else [])]
    check_output_directory(args.outdir, inputs, overwrite=args.overwrite, marker=EXPERIMENT)
    held = _station_csvs(args)
    if args.positioner is None and (args.station or args.gimbal or (args.positioner_noise and held is None)):
        raise GraphcalError("--station, --gimbal and --positioner-noise are for a gimbal on --positioner")
    if args.program:
        if args.positioner is not None or held is not None:
            return _simulate_station_programs(args, inputs, held)
        return _simulate_program(args, inputs)
    if args.stream is not None:
        raise GraphcalError("--stream sends a program's recorded poses: give the program with --program")
    errors = errors_from_spec(args.errors)
    positioner = {}
    if args.positioner is not None:
        own = None if errors is None else {k: v for k, v in errors.items() if k.startswith("pos_")}
        errors = None if errors is None else {k: v for k, v in errors.items() if not k.startswith("pos_")}
        positioner = dict(positioner=args.positioner, stations=tuple(args.station) if args.station else None,
                          positioner_errors=own, positioner_noise=args.positioner_noise or 0.0,
                          **({"gimbal": args.gimbal} if args.gimbal else {}))
    spec = SimulationSpec(
        robot=args.robot,
        **robot_links(args),
        inertials=args.inertials,
        n_poses=args.poses,
        noise=_noise(args),
        seed=args.seed,
        errors=errors,
        **positioner,
        fixtures=tuple(args.fixture) if args.fixture else None,
        rod_length=args.rod_length,
        rod_length_known=args.rod_known,
        fixed=args.fixed,
        distance_sigma=args.distance_sigma,
        gravity=args.gravity,
        torque_noise=args.torque_noise,
        friction=args.friction, joint_speed=args.joint_speed,
        fixture_kind="socket" if args.sockets else "sphere",
        seat_sigma=args.seat_sigma, quantum=args.quantum,
    )
    sim = simulate(spec)
    sim.write(args.outdir, overwrite=args.overwrite, inputs=inputs)
    where = (f"{len(sim.fixtures)} socket(s), seating error {args.seat_sigma:g} m per axis" if args.sockets
             else f"{len(sim.fixtures)} fixture(s), rod {sim.rod_length} m")
    if sim.stations is not None:
        where += (f", the gimbal carried by {sim.stations.nominal.name} to {len(sim.stations.counts)} stations "
                  "(readings e" + ", e".join(str(j + 1) for j in range(sim.stations.nominal.n_joints)) + ")")
    off = "ball offset from the socket centre" if args.sockets else "sphere residual"
    print(
        f"wrote {args.outdir}: {sim.q_true.shape[0]} poses of a shadow {sim.nominal.name} on {where}, "
        f"noise {_noise_text(sim)} urad, max {off} before noise {np.max(np.abs(sim.sphere_residual)):.1e} m"
    )
    return 0


def _station_csvs(args: argparse.Namespace):
    """The ``--program`` files as one :class:`~graphcal.program.stations.StationProgram` when they are programs
    over positioner stations (:func:`graphcal.cli.plan.station_programs`), else None."""
    if not args.program:
        return None
    from graphcal.cli.plan import station_programs

    return station_programs(args, args.program, "--program")


def _simulate_station_programs(args: argparse.Namespace, inputs: list[Path], held=None) -> int:
    """``graphcal simulate OUTDIR --program P1.csv ... --positioner P --station E ... --gimbal X,Y,Z``, or the
    programs over positioner stations ``held`` (their positioner, stations and gimbal)."""
    from graphcal.simulation.shadow import errors_from_spec
    from graphcal.simulation.station_run import simulate_station_programs

    if held is not None:
        args.positioner, args.gimbal = held.positioner, held.gimbal
        args.station = [tuple(s) for s in held.stations.tolist()]
        args.program = list(held.programs)
    if args.station is None or args.gimbal is None:
        raise GraphcalError("--positioner with --program: give each program's --station (in order) and the --gimbal "
                            "they were planned for")
    for flag, given in (("--fixture", args.fixture), ("--distance-sigma", args.distance_sigma),
                        ("--sockets", args.sockets), ("--seat-sigma", args.seat_sigma)):
        if given:
            raise GraphcalError(f"{flag}: not with --positioner and --program (the positioner places the gimbal)")
    for flag, given in (("--gravity", args.gravity), ("--friction", args.friction),
                        ("--torque-noise", args.torque_noise), ("--inertials", args.inertials)):
        if given:
            raise GraphcalError(f"{flag}: the station programs' simulation has no joint dynamics; leave it out")
    address = None
    if args.stream is not None:  # before any work: a bad address writes nothing
        from graphcal.record.server import parse_address

        address = parse_address(args.stream, allow_remote=True)
    errors = errors_from_spec(args.errors)
    own = None if errors is None else {k: v for k, v in errors.items() if k.startswith("pos_")}
    robot = None if errors is None else {k: v for k, v in errors.items() if not k.startswith("pos_")}
    sim = simulate_station_programs(args.program, args.positioner, [tuple(s) for s in args.station], args.gimbal,
                                    errors=robot, positioner_errors=own, noise=_noise(args),
                                    positioner_noise=args.positioner_noise or 0.0, seed=args.seed,
                                    rod_length=args.rod_length, rod_length_known=args.rod_known, fixed=args.fixed,
                                    quantum=args.quantum)
    if address is not None:  # first: a server that cannot be reached leaves no OUTDIR
        from graphcal.record.client import stream_csv

        stored, refused = stream_csv(sim.poses_csv(), *address, rate=args.rate)
        print(f"streamed to {address[0]}:{address[1]}: the server holds {stored} of the {sim.q_true.shape[0]} "
              "poses, each with the positioner's readings (it stops early once it answers 'identified')"
              + (f"; {len(refused)} refused, the first: {refused[0]}" if refused else ""))
    sim.write(args.outdir, overwrite=args.overwrite, inputs=inputs)
    print(f"wrote {args.outdir}: {sim.q_true.shape[0]} recorded spiral poses of a shadow {sim.nominal.name} from "
          f"{len(args.program)} station program(s) on {sim.stations.nominal.name}; rod {sim.rod_length} m, noise "
          f"{_noise_text(sim)} urad")
    return 0


def _simulate_program(args: argparse.Namespace, inputs: list[Path]) -> int:
    """``graphcal simulate OUTDIR --program P.csv ...``: the shadow robot runs the program(s)."""
    import numpy as np

    from graphcal.program.program import load_program
    from graphcal.simulation.program_run import simulate_program
    from graphcal.simulation.shadow import errors_from_spec

    address = None
    if args.stream is not None:  # before any work: a bad address writes nothing
        from graphcal.record.server import parse_address

        address = parse_address(args.stream, allow_remote=True)
    programs = [load_program(p) for p in args.program]
    sim = simulate_program(
        programs, errors=errors_from_spec(args.errors), noise=_noise(args), seed=args.seed,
        rod_length=args.rod_length, fixtures=tuple(args.fixture) if args.fixture else None,
        rod_length_known=args.rod_known, distance_sigma=args.distance_sigma, fixed=args.fixed,
        gravity=args.gravity, torque_noise=args.torque_noise, friction=args.friction, quantum=args.quantum,
    )
    if address is not None:  # first: a server that cannot be reached leaves no OUTDIR
        from graphcal.record.client import stream_csv

        stored, errors = stream_csv(sim.poses_csv(), *address, rate=args.rate)
        print(f"streamed to {address[0]}:{address[1]}: the server holds {stored} of the {sim.q_true.shape[0]} "
              "poses (it stops early once it answers 'identified')"
              + (f"; {len(errors)} refused, the first: {errors[0]}" if errors else ""))
    sim.write(args.outdir, overwrite=args.overwrite, inputs=inputs)
    lost = sum(len(p.unreachable) for p in programs)
    print(
        f"wrote {args.outdir}: {sim.q_true.shape[0]} recorded spiral poses of a shadow {sim.nominal.name} from "
        f"{len(programs)} program(s) ({sum(p.n_targets for p in programs)} targets, {lost} unreachable when the "
        f"program was made); rod {sim.rod_length} m, noise {_noise_text(sim)} urad, "
        f"max sphere residual before noise {np.max(np.abs(sim.sphere_residual)):.1e} m"
        + ("; at rest at every target, the torques holding stiction (approach1..approachn)"
           if sim.approach is not None else "")
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``simulate`` to the sub-commands."""
    p = sub.add_parser("simulate", help="simulate a shadow robot on the ball-bar and write a dataset")
    p.add_argument("outdir", metavar="OUTDIR", type=Path)
    add_robot_flags(p, "irb140")
    p.add_argument("--inertials", metavar="NAME|FILE",
                   help="a URDF robot's link masses from a built-in robot, robot TOML or URDF, matched by link name "
                        "(written to the dataset for --compliance)")
    p.add_argument("--poses", type=int, default=500, help="number of poses (default 500)")
    p.add_argument(
        "--noise", type=lambda t: floats(t, None, "--noise"), default=(1e-4,),
        help="encoder noise std in rad, one value or one per joint (default 1e-4)",
    )
    p.add_argument("--seed", type=seed, default=1, help="random seed (default 1)")
    p.add_argument(
        "--errors", type=errors_spec, default="random",
        help="shadow robot errors: random (default), none, thesis-4.1, thesis-5.2, or NAME=VALUE,... in m/rad",
    )
    p.add_argument("--fixture", type=point, action="append", help="fixture centre X,Y,Z in m (repeat for several)")
    p.add_argument("--rod-length", type=float, help="rod length in m (default: scaled to the robot)")
    p.add_argument(
        "--rod-known", action=argparse.BooleanOptionalAction, default=True,
        help="write rod_length_known (default: known)",
    )
    p.add_argument("--fixed", type=names, help="write [identification] fixed = NAMES (comma-separated)")
    p.add_argument("--gravity", action="store_true",
                   help="deflect the joints by gravity through the spring constants and write torques + [dynamics]")
    p.add_argument("--torque-noise", type=non_negative, default=0.0, help="motor torque noise std, N m (default 0)")
    p.add_argument("--friction", action="store_true",
                   help="with --gravity: record while moving (joint velocities dq1..dqn), the torques holding the "
                        "friction of eq. 3.6; with --program at rest at every target (dq = 0), the torques holding "
                        "stiction, the static friction with the sign of each joint's last motion (columns "
                        "approach1..approachn); writes the true [friction] block, so the loader filters it out")
    p.add_argument("--quantum", type=non_negative, default=0.0, metavar="RAD",
                   help="the encoders' resolution: readings rounded to multiples of it, written as [joints] "
                        "quantum, whose variance quantum^2/12 the noise model adds (default 0: exact; the thesis's "
                        "IRB 140: 0.01 deg, 1.745e-4 rad)")
    p.add_argument("--joint-speed", type=positive, default=0.05, metavar="RAD_S",
                   help="with --friction: each joint moves at this times U(0.2, 1), rad/s (default 0.05)")
    p.add_argument("--sockets", action="store_true",
                   help="every --fixture is a socket: the ball seated in it (point constraint, no rod)")
    p.add_argument("--seat-sigma", type=non_negative, default=0.0, metavar="SIGMA",
                   help="with --sockets: the ball's seating error in the socket, m per axis (default 0)")
    p.add_argument("--distance-sigma", type=positive, metavar="SIGMA",
                   help="with several fixtures, write the measured distance between consecutive ones, std SIGMA m")
    p.add_argument("--positioner", metavar="NAME_OR_TOML",
                   help="the gimbal on an external positioner (built-in positioner2, or a positioner TOML): "
                        "the poses are shared among its stations and poses.csv gets e1, e2")
    p.add_argument("--station", type=lambda t: floats(t, None, "--station"), action="append", metavar="E1,E2",
                   help="with --positioner: a station's readings in rad (repeat; --station=-0.5,1 for a negative "
                        "first; default a 3 x 4 grid of tilt and turn)")
    p.add_argument("--gimbal", type=point, metavar="X,Y,Z",
                   help="with --positioner: the gimbal point in its last frame, m (default 0.15,0,0.10)")
    p.add_argument("--positioner-noise", type=non_negative, metavar="SIGMA",
                   help="with --positioner: its encoder noise std, rad (default 0)")
    p.add_argument("--overwrite", action="store_true", help="replace OUTDIR if it exists")
    p.add_argument("--stream", metavar="HOST:PORT",
                   help="with --program: also send the recorded poses to a graphcal record server, as a robot would")
    p.add_argument("--rate", type=non_negative, default=0.0, metavar="HZ",
                   help="with --stream: poses per second (default 0: as fast as the server answers)")
    p.add_argument(
        "--program", type=Path, action="append", metavar="PROGRAM.csv",
        help="run this program (from graphcal program --csv) with the shadow robot instead of random poses; "
             "repeat for several fixtures. The robot and the set-up come from the program; --fixture and "
             "--rod-length then give the TRUE centre(s) and rod of the cell (default: the programmed ones); "
             "--poses and --robot are not used. Only spiral targets are recorded.",
    )
    p.set_defaults(func=cmd_simulate)
