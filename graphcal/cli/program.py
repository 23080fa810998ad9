"""``graphcal program``: plan a measurement program (thesis 4.2) and write RAPID, CSV and a picture."""

from __future__ import annotations

import argparse
from pathlib import Path

from graphcal.cli.args import add_robot_flags, floats, non_negative, point, robot_links, spec_files
from graphcal.cli.check import add_cell_flag
from graphcal.cli.output import write
from graphcal.cli.plan import add_prediction_flags
from graphcal.io import check_outputs
from graphcal.program.options import (
    BOTH_WRISTS_SPACING,
    DEFAULT_POSES,
    FAVOURED,
    POOL_FACTOR,
    WRIST_MODES,
    ProgramError,
    ProgramOptions,
    SpiralOptions,
)

#: flags that shape a spiral program (``--pattern spirals``; any of them given implies it), with their defaults
SPIRAL_FLAGS: dict[str, object] = {
    "spiral": None, "radius": SpiralOptions.radius, "density": SpiralOptions.density, "spacing": None,
    "wrist": "both", "favour": FAVOURED, "record_all": False, "one_pass": False,
    "orientation_limit": SpiralOptions.orientation_limit, "orientation_rate": SpiralOptions.orientation_rate,
    "roll_limit": ProgramOptions.roll_limit, "roll_rate": ProgramOptions.roll_rate,
}


def _given(args: argparse.Namespace) -> list[str]:
    """The spiral flags given on the command line (their value is not the None the parser stores)."""
    return [f"--{dest.replace('_', '-')}" for dest in SPIRAL_FLAGS if getattr(args, dest) not in (None, False)]


def pattern(args: argparse.Namespace) -> str:
    """``--pattern``, or ``spirals`` when a spiral flag is given, else ``scattered``; a scattered program with a
    spiral flag is refused."""
    given = _given(args)
    if args.pattern == "scattered" and given:
        raise ProgramError(f"{', '.join(given)} shape(s) a spiral program; give --pattern spirals or leave "
                           f"{'it' if len(given) == 1 else 'them'} out")
    return args.pattern or ("spirals" if given else "scattered")


def spiral_plan(args: argparse.Namespace):
    """The spiral flags as a :class:`~graphcal.studies.spiral_plan.SpiralPlan` (each flag not given: its
    default)."""
    from graphcal.studies.spiral_plan import SpiralPlan

    values = {d: (SPIRAL_FLAGS[d] if getattr(args, d) is None else getattr(args, d)) for d in SPIRAL_FLAGS}
    spirals = values.pop("spiral")
    return SpiralPlan(directions=tuple(tuple(d) for d in spirals) if spirals else None, **values)


def cmd_program(args: argparse.Namespace) -> int:
    """``graphcal program``: plan, solve, report, write RAPID/CSV/plot.

    Exit 0; 2 (nothing written) when the program cannot be completed (its
    start or end dock is unreachable), or with ``--strict`` when any target
    is unreachable.
    """
    from graphcal.cli.plan import noise_value
    from graphcal.robot.files import load_robot
    from graphcal.robot.geometry import default_setup

    recording = _recording(args)  # before any planning: a bad address or option writes nothing
    stations = _stations(args)  # the positioner's stations: their readings, the gimbal's centres there
    experiment = None
    if recording is not None:
        experiment = args.experiment or (args.rapid or args.urscript).with_name("experiment.toml")
    check_outputs({"--rapid": args.rapid, "--urscript": args.urscript, "--experiment": experiment, "--csv": args.csv,
                   "--plot": args.plot}, inputs=[*spec_files(args.robot), args.cell,
                                                 *(spec_files(args.positioner) if args.positioner else [])])
    model = load_robot(args.robot, **robot_links(args))
    _, rod0 = default_setup(model)
    rod = args.rod_length if args.rod_length is not None else rod0
    kind = pattern(args)
    options = ProgramOptions(dock=args.dock, limit_margin=args.limit_margin, max_joint_step=args.max_joint_step,
                             cardan_limit=args.cardan_limit)
    if stations is not None:
        return _station_program(args, model, rod, kind, options, stations, recording, experiment)
    cell = _cell(args, rod)  # refused before any planning
    from graphcal.studies.program_plan import plan_program

    plan = spiral_plan(args)
    program = plan_program(model if robot_links(args) else args.robot, args.fixture, args.rod_length,
                           poses=args.poses, pattern=kind, spirals=plan, tool=args.tool,
                           noise=noise_value(args.noise), options=options, cell=cell)
    collision = program.collision
    print(program.report(), end="")
    if collision is not None:
        print(collision.report(), end="")
    if kind == "spirals" and args.poses is not None and not plan.choosing:
        print(f"--poses {args.poses}: {program.n_planned_recorded} spiral targets planned "
              f"(at most {plan.options(options, args.poses, program.rod_length).spiral.spacing * 1e3:.1f} mm "
              f"apart along each spiral), {program.n_recorded} kept as recorded poses")
    # before writing anything: no files on failure
    if program.incomplete:
        raise ProgramError(f"{program.incomplete} (--fixture, --spiral, --dock); nothing written")
    if collision is not None and not collision.clean:
        raise ProgramError(f"the program collides at {len(collision.collisions)} target(s) or move(s) (listed above) "
                           "and leaving them out cannot make it clear (--fixture, --spiral, --cell); nothing written")
    _refuse_unreachable(args, program)
    if args.predict:
        from graphcal.studies.planning import predict

        print(predict(program, noise=noise_value(args.noise), rod_length_sigma=args.rod_length_sigma).report(), end="")
    return _written(program, *_program_files(args, program, recording, experiment))


def _refuse_unreachable(args: argparse.Namespace, planned) -> None:
    """With ``--strict``, refuse a program (or one over stations) with unreachable targets: nothing written."""
    if planned.unreachable and args.strict:
        raise ProgramError(f"{len(planned.unreachable)} of {planned.n_planned} planned target(s) unreachable "
                           "(--strict); nothing written")


def _written(planned, outputs: dict, notes: dict) -> int:
    """Write the program's files, then say how many planned targets were left out."""
    write(outputs, notes)
    if planned.unreachable:
        print(f"{len(planned.unreachable)} of {planned.n_planned} planned targets unreachable and left out "
              "(counted by cause above; each with its reason in the CSV and RAPID headers)")
    return 0


def _station_program(args: argparse.Namespace, model, rod: float, kind: str, options, stations, recording,
                     experiment) -> int:
    """``graphcal program --positioner P --station E ... --gimbal X,Y,Z``: one program per station, planned
    about the gimbal's nominal centre there, joined by the planned moves between stations; refused (nothing
    written) when a station's program cannot be completed, anything collides, or with ``--strict`` a target
    is unreachable."""
    from graphcal.cell.check import check_setup
    from graphcal.cell.description import load_cell
    from graphcal.cli.plan import noise_value
    from graphcal.program.stations import join_stations
    from graphcal.studies.program_plan import plan_program

    readings, centres = stations
    cell = load_cell(args.cell)
    for centre in centres:  # every station's gimbal checked against the cell before any planning
        check_setup(cell, centre, rod)
    plan = spiral_plan(args)
    programs = [plan_program(model if robot_links(args) else args.robot, tuple(centre), args.rod_length,
                             poses=args.poses, pattern=kind, spirals=plan, tool=args.tool,
                             noise=noise_value(args.noise), options=options, cell=cell) for centre in centres]
    for k, program in enumerate(programs):
        if program.incomplete:
            print(program.report(), end="")
            raise ProgramError(f"station {k}: {program.incomplete} (--station, --gimbal, --spiral, --dock); nothing "
                               "written")
    joined = join_stations(programs, args.positioner, readings, args.gimbal, model=programs[0].model(),
                           options=options, cell=cell)
    print(joined.report(), end="")
    for k, program in enumerate(programs):
        if program.collision is not None and not program.collision.clean:
            raise ProgramError(f"station {k}: the program collides at {len(program.collision.collisions)} target(s) "
                               "or move(s) (listed above) and leaving them out cannot make it clear (--station, "
                               "--gimbal, --spiral, --cell); nothing written")
    for k, move in enumerate(joined.moves):
        if not move.clean:
            what, check = next((w, c) for w, c in move.checks() if not c.clean)
            worst = min(check.collisions, key=lambda c: c.distance)
            raise ProgramError(f"the move from station {k} to station {k + 1} collides, {what}: "
                               f"{worst.describe(check.labels[worst.where])} (all listed above) (--station, "
                               "--cell); nothing written")
    _refuse_unreachable(args, joined)
    if args.predict:
        from graphcal.studies.planning import predict

        print(predict(list(programs), noise=noise_value(args.noise), rod_length_sigma=args.rod_length_sigma,
                      positioner=args.positioner, stations=readings, gimbal=args.gimbal,
                      positioner_noise=args.positioner_noise or 0.0).report(), end="")
    return _written(joined, *_station_files(args, joined, recording, experiment))


def _station_files(args: argparse.Namespace, joined, recording, experiment) -> tuple[dict, dict]:
    """The files ``graphcal program --positioner`` writes (path -> text or bytes) and the note beside each."""
    outputs, notes = {}, {}
    where = f"{joined.n_stations} station(s) of positioner {args.positioner}"
    if recording is not None:
        from graphcal.cli.plan import noise_value
        from graphcal.studies.planning import station_held

        held = station_held(list(joined.programs), joined.positioner, joined.stations, joined.gimbal,
                            args.positioner_noise or 0.0)
        outputs[experiment] = joined.experiment(noise_value(args.noise), recording, args.positioner_noise or 0.0,
                                                held)
        notes[experiment] = (f"the experiment to start graphcal record with (--listen {recording.address}, the "
                             "address the robot connects to), the gimbal on the positioner")
        outputs[args.rapid] = joined.recording(recording, args.module)
        notes[args.rapid] = (f"RAPID module {args.module}, {joined.n_targets} jointtargets (deg) over {where}, "
                             f"{joined.n_recorded} poses sent with the positioner's readings to {recording.address}")
    elif args.rapid is not None:
        outputs[args.rapid] = joined.rapid(args.module)
        notes[args.rapid] = (f"RAPID module {args.module}, {joined.n_targets} jointtargets (deg) over {where}, "
                             "the positioner's readings in the external axes")
    if args.csv is not None:
        outputs[args.csv] = joined.csv()
        notes[args.csv] = f"{joined.n_targets} targets (rad) over {where}, with station and e columns"
    if args.plot is not None:
        from graphcal.figures import figure_png
        from graphcal.report.robot_plots import station_program_figure

        outputs[args.plot] = figure_png(station_program_figure(joined))
        notes[args.plot] = f"the program over {where}"
    return outputs, notes


def _program_files(args: argparse.Namespace, program, recording, experiment) -> tuple[dict, dict]:
    """The files ``graphcal program`` writes (path -> text or bytes) and the note beside each path."""
    from graphcal.cli.plan import noise_value

    outputs, notes = {}, {}
    if recording is not None:
        from graphcal.program.recording import experiment_toml

        outputs[experiment] = experiment_toml(program, noise_value(args.noise), recording)
        notes[experiment] = (f"the experiment to start graphcal record with (--listen {recording.address}, the "
                             "address the robot connects to)")
    if args.rapid is not None and recording is not None:
        from graphcal.program.rapid_record import recording_module

        outputs[args.rapid] = recording_module(program, recording, args.module)
        notes[args.rapid] = (f"RAPID module {args.module}, {program.n_targets} jointtargets (deg), "
                             f"{program.n_recorded} poses sent to {recording.address}")
    elif args.rapid is not None:
        outputs[args.rapid] = program.rapid(args.module)
        notes[args.rapid] = f"RAPID module {args.module}, {program.n_targets} jointtargets (deg)"
    if args.urscript is not None:
        from graphcal.program.urscript import urscript_program

        outputs[args.urscript] = urscript_program(program, recording)
        notes[args.urscript] = (f"URScript program, {program.n_targets} joint targets, {program.n_recorded} poses sent "
                                f"to {recording.address}")
    if args.csv is not None:
        outputs[args.csv] = program.csv()
        notes[args.csv] = f"{program.n_targets} targets (rad)"
    if args.plot is not None:
        from graphcal.figures import figure_png
        from graphcal.report.robot_plots import program_figure

        outputs[args.plot] = figure_png(program_figure(program))
    return outputs, notes


def _stations(args: argparse.Namespace):
    """``--positioner`` at the ``--station``s with the gimbal at ``--gimbal``: (the readings (K, m) rad, the
    gimbal's nominal centres there (K, 3) m), or None without ``--positioner``."""
    given = [f for f, v in (("--station", args.station), ("--gimbal", args.gimbal),
                            ("--positioner-noise", args.positioner_noise)) if v is not None]
    if args.positioner is None:
        if given:
            raise ProgramError(f"{', '.join(given)}: for a gimbal on --positioner")
        return None
    import numpy as np

    from graphcal.program.stations import station_centres
    from graphcal.robot.positioner import load_positioner

    if args.station is None or args.gimbal is None or args.fixture is not None:
        raise ProgramError("--positioner: give each --station E1,E2 (rad; repeat for several) and --gimbal X,Y,Z "
                           "(m, in its last frame), not --fixture (the gimbal's centre at each station is computed)")
    if args.urscript is not None:
        raise ProgramError("--urscript with --positioner: a UR controller drives no external axes, so a URScript "
                           "program can neither move the positioner nor send its readings; write the RAPID module "
                           "(--rapid)")
    pos = load_positioner(args.positioner)
    for station in args.station:
        if len(station) != pos.n_joints or not pos.in_limits(np.asarray(station)).all():
            raise ProgramError(f"--station {','.join(map(str, station))}: positioner '{pos.name}' takes "
                               f"{pos.n_joints} reading(s) in rad inside its limits")
    readings = np.array(args.station, dtype=float)
    return readings, station_centres(pos, readings, args.gimbal)


#: the flags that shape a recording program; each needs --record
RECORD_FLAGS = ("settle", "softness", "tool_mass", "tool_changer", "experiment", "torques")


def _recording(args: argparse.Namespace):
    """``--record`` and its options as :class:`~graphcal.program.recording.RecordOptions` (None without it)."""
    from graphcal.program.recording import SETTLE, SOFTNESS, TOOL_MASS, record_options

    given = [f"--{d.replace('_', '-')}" for d in RECORD_FLAGS if getattr(args, d) is not None]
    if args.record is None:
        if given or args.urscript is not None:
            flags = given + (["--urscript"] if args.urscript is not None else [])
            raise ProgramError(f"{', '.join(flags)}: for a program that records itself; give --record HOST:PORT "
                               "(the address of graphcal record)")
        return None
    if args.rapid is None and args.urscript is None:
        raise ProgramError("--record writes a program that records itself: give --rapid OUT.mod or "
                           "--urscript OUT.script")
    if args.tool is not None:
        raise ProgramError("--tool with --record: the experiment written for the server names the robot file, whose "
                           "tool the solve uses; give a robot TOML file with that tool instead")
    if args.softness is not None and args.rapid is None:
        raise ProgramError("--softness: the soft servo of an ABB controller (SoftAct, with --rapid); a UR robot has "
                           "none")
    if args.torques and args.rapid is None:
        raise ProgramError("--torques: the motor torques of an ABB controller (GetMotorTorque, with --rapid); "
                           "URScript reports none by axis")
    changer = None
    if args.tool_changer is not None:
        changer = tuple(s.strip() for s in args.tool_changer.split(","))
        if len(changer) != 2 or not all(changer):
            raise ProgramError(f"--tool-changer {args.tool_changer}: give OUT,IN (the output that locks the "
                               "ball-bar on, the input that says it is locked)")
    return record_options(args.record, settle=SETTLE if args.settle is None else args.settle,
                          softness=SOFTNESS if args.softness is None else args.softness,
                          tool_mass=TOOL_MASS if args.tool_mass is None else args.tool_mass, tool_changer=changer,
                          torques=bool(args.torques))


def _cell(args: argparse.Namespace, rod: float):
    """``--cell`` read, and the fixture checked against it, before any planning."""
    from graphcal.cell.check import check_setup
    from graphcal.cell.description import load_cell

    cell = load_cell(args.cell)
    if args.fixture is not None:
        check_setup(cell, args.fixture, rod)
    return cell


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``program`` to the sub-commands."""
    d = SpiralOptions()
    p = sub.add_parser(
        "program",
        help="make a ball-bar program: poses chosen for every free parameter (or spirals), RAPID + CSV",
        description="By default (--pattern scattered) the recorded poses are chosen among random poses a ball-bar "
                    "can take at the set-up, for the smallest largest predicted std against that of as many random "
                    "ones, and joined in one pass per wrist configuration from the dock back to the dock; the "
                    "report prints the prediction: the scaled condition number and every std against the "
                    "reachable-pose bound (the best poses of the pool, not joined by moves). --pattern spirals "
                    "plans the spirals of thesis 4.2 (Figs 4.4-4.6) instead. Unreachable targets are counted by "
                    "cause, not dropped silently, and a program that cannot return to its dock is refused (exit 2). "
                    "SI units: m, rad.",
    )
    add_robot_flags(p, "irb140")
    p.add_argument("--fixture", type=point, metavar="X,Y,Z",
                   help="fixture (sphere) centre in m, base frame (default: scaled to the robot)")
    p.add_argument("--positioner", metavar="NAME_OR_TOML",
                   help="the gimbal on an external positioner (built-in positioner2, or a positioner TOML): plan one "
                        "program per --station, joined by the moves between stations (the robot backs off its "
                        "dock, the positioner moves, the robot approaches the next dock), the positioner's "
                        "readings in the RAPID jointtargets' external axes and the CSV's e1, e2 columns; every "
                        "station's program records --poses poses")
    p.add_argument("--station", type=lambda t: floats(t, None, "--station"), action="append", metavar="E1,E2",
                   help="with --positioner: a station's readings, rad (repeat for several, in the order run; "
                        "--station=-0.5,1 for a negative first)")
    p.add_argument("--gimbal", type=point, metavar="X,Y,Z",
                   help="with --positioner: the gimbal point in its last frame, m")
    p.add_argument("--positioner-noise", type=non_negative, metavar="SIGMA",
                   help="with --positioner: its encoder noise std, rad, for --predict and the experiment --record "
                        "writes ([positioner] noise_sigma; default 0)")
    p.add_argument("--rod-length", type=float, metavar="L", help="rod length in m (default: scaled to the robot)")
    p.add_argument("--tool", type=point, metavar="X,Y,Z",
                   help="the ball centre in the last link's frame, m: where the ball sits beyond the flange on its "
                        "dock or tool changer (default: the robot file's tool; the built-in robots' is 0,0,0, the "
                        "ball's centre on the flange face, except the Panda's hand). The report shows how it "
                        "changes the bound's stds against the robot file's tool; scattered programs only")
    p.add_argument("--pattern", choices=("scattered", "spirals"),
                   help="scattered (default): poses chosen for every free parameter; spirals: the spiral program "
                        "of thesis 4.2 (implied by any of the spiral flags below)")
    p.add_argument("--spiral", type=point, action="append", metavar="DX,DY,DZ",
                   help="centre direction of a spiral from the fixture, base frame; repeat for several "
                        "(default: six spirals over the top of the sphere)")
    p.add_argument("--dock", type=point, metavar="DX,DY,DZ",
                   help="direction of the dock from the fixture (default: straight up, 0,0,1)")
    p.add_argument("--radius", type=float, help=f"spiral radius, rad (default {d.radius})")
    p.add_argument("--density", type=float,
                   help=f"spiral density, revolutions (default {d.density:g})")
    p.add_argument("--spacing", type=float,
                   help="record every spiral target, this far apart, m (as --record-all; default with --record-all "
                        f"{d.spacing}, {BOTH_WRISTS_SPACING} with --wrist both)")
    p.add_argument("--wrist", choices=WRIST_MODES,
                   help="both (default): run every spiral again with the wrist flipped (q4 +/- 180 deg, -q5, "
                        "q6 +/- 180 deg) after leaving the ball-bar in its dock; one: the IK's configuration only")
    p.add_argument("--poses", type=int, metavar="N",
                   help=f"record N poses (default {DEFAULT_POSES}); spirals: chosen among {POOL_FACTOR} x N planned "
                        "spiral targets for the smallest largest predicted std of --favour (the others become "
                        "via-points), with --record-all the spacing for about N recorded targets")
    p.add_argument("--favour", type=lambda v: tuple(n.strip() for n in v.split(",") if n.strip()),
                   metavar="NAMES",
                   help=f"free parameters whose largest predicted std the recorded targets minimise "
                        f"(default {','.join(FAVOURED)}: the wrist, thesis 6.1)")
    p.add_argument("--record-all", action="store_true",
                   help="record every planned spiral target (the spacing from --spacing or --poses), none chosen")
    p.add_argument("--one-pass", action="store_true",
                   help="run the spirals of each wrist configuration in one pass from the dock back to the dock "
                        "(default: where that pass cannot return to its dock, the fewest passes that can)")
    p.add_argument("--orientation-limit", type=float,
                   help="largest scheduled tilt of the tool from the rod (cardan joint), rad "
                        f"(default {d.orientation_limit})")
    p.add_argument("--orientation-rate", type=float,
                   help=f"rate of re-orientation, rad per m of ball travel (default {d.orientation_rate})")
    p.add_argument("--cardan-limit", type=float,
                   help="tilt beyond which a target is unreachable, rad (default: orientation limit + 0.05)")
    p.add_argument("--roll-limit", type=float,
                   help=f"amplitude of the last joint's roll schedule, rad (default {ProgramOptions.roll_limit})")
    p.add_argument("--roll-rate", type=float,
                   help=f"rate of the roll schedule, rad per m (default {ProgramOptions.roll_rate})")
    p.add_argument("--limit-margin", type=float, default=ProgramOptions.limit_margin,
                   help=f"keep the joints this far inside their limits, rad (default {ProgramOptions.limit_margin})")
    p.add_argument("--max-joint-step", type=float, default=ProgramOptions.max_joint_step,
                   help=f"largest joint change between targets, rad (default {ProgramOptions.max_joint_step})")
    add_cell_flag(p)
    p.add_argument("--rapid", type=Path, metavar="OUT.mod", help="write the RAPID module here")
    p.add_argument("--module", default="GraphcalBallbar", help="RAPID module name (default GraphcalBallbar)")
    p.add_argument("--record", metavar="HOST:PORT",
                   help="write a program that records itself: at every recorded target it sends the settled joints "
                        "to graphcal record at this IPv4 address (as the robot reaches it); with --rapid and/or "
                        "--urscript, and writes the experiment.toml to start the server with")
    p.add_argument("--settle", type=float, metavar="S",
                   help="with --record: seconds to wait at a recorded target before reading the joints "
                        "(default 0.5)")
    p.add_argument("--softness", type=float, metavar="PERCENT",
                   help="with --record (RAPID): soft servo on every axis while the ball-bar is held, 0-100 "
                        "(default 80, the thesis's Table 5.4)")
    p.add_argument("--tool-mass", type=float, metavar="KG",
                   help="with --record: the load of the ball and its holder, kg, at the ball (default 0.5)")
    p.add_argument("--tool-changer", metavar="OUT,IN",
                   help="with --record: a tool changer locks the ball-bar on: the output that locks it and the "
                        "input that says it is locked (RAPID signal names; URScript digital I/O numbers 0-7); "
                        "without it the operator takes and leaves the ball-bar, the program stopped at each dock")
    p.add_argument("--torques", action="store_true", default=None,
                   help="with --record (RAPID): send the motor torques too (GetMotorTorque; tau1..tau6), and write "
                        "the robot's spring constants and gear ratios as the experiment's [dynamics] block")
    p.add_argument("--experiment", type=Path, metavar="experiment.toml",
                   help="with --record: where to write the experiment (default experiment.toml beside the program)")
    p.add_argument("--urscript", type=Path, metavar="OUT.script",
                   help="with --record: write the program as URScript for a UR robot (movej, "
                        "get_actual_joint_positions, socket_open)")
    p.add_argument("--csv", type=Path, metavar="OUT.csv", help="write the program CSV (rad) here")
    p.add_argument("--plot", type=Path, metavar="FILE.png",
                   help="draw the program: the robot at a spiral target, the sphere, spirals, transport "
                        "paths, the tool orientation along a spiral, joints and tilt along the program")
    p.add_argument("--predict", action="store_true",
                   help="print the std every free parameter will have (graphcal plan), from the program alone")
    add_prediction_flags(p)
    p.add_argument("--strict", action="store_true", help="exit with status 2 when any target is unreachable "
                   "(without it, only an unreachable dock is)")
    p.set_defaults(func=cmd_program)
