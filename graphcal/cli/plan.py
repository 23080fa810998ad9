"""``graphcal plan``: the uncertainty a program will give, before the robot moves."""

from __future__ import annotations

import argparse
from pathlib import Path

from graphcal.cli.args import (
    add_solve_flags,
    floats,
    joint_noise,
    non_negative,
    non_negative_int,
    point,
    positive_int,
    solve_options,
    spec_files,
)
from graphcal.cli.check import add_cell_flag
from graphcal.cli.output import stamp, write
from graphcal.errors import GraphcalError
from graphcal.io import check_outputs


def cmd_plan(args: argparse.Namespace) -> int:
    from graphcal.studies.planning import predict

    check_outputs({"--json": args.json}, inputs=list(args.programs))
    held = station_programs(args, args.programs)
    if held is not None:  # the programs name their positioner, stations and gimbal
        args.positioner, args.gimbal = held.positioner, held.gimbal
        args.station = [tuple(r) for r in held.stations.tolist()]
    programs: list = [str(p) for p in args.programs] if held is None else list(held.programs)
    if args.tool is not None and held is not None:
        from dataclasses import replace

        programs = [replace(p, tool=tuple(args.tool)) for p in programs]
    elif args.tool is not None:
        from dataclasses import replace

        from graphcal.program.program import load_program

        programs = [replace(load_program(p), tool=tuple(args.tool)) for p in programs]
    given = [f for f, v in (("--station", args.station), ("--gimbal", args.gimbal),
                            ("--positioner-noise", args.positioner_noise)) if v is not None]
    if args.positioner is None and given:
        raise GraphcalError(f"{', '.join(given)}: for programs on --positioner")
    if args.positioner is not None and (args.station is None or args.gimbal is None):
        raise GraphcalError("--positioner: give each program's --station (in order) and the --gimbal")
    positioner = {} if args.positioner is None else dict(
        positioner=args.positioner, stations=[tuple(s) for s in args.station], gimbal=tuple(args.gimbal),
        positioner_noise=args.positioner_noise or 0.0)
    prediction = predict(programs, noise=noise_value(args.noise), options=solve_options(args),
                         rod_length_sigma=args.rod_length_sigma, **positioner)
    print(prediction.report(), end="")
    if args.json is not None:
        write({args.json: prediction.json_text(stamp(args))})
    return 0


def station_programs(args: argparse.Namespace, paths: list, flag: str = ""):
    """The program files ``paths`` as one :class:`~graphcal.program.stations.StationProgram` when they are
    programs over positioner stations (``graphcal program --positioner``), else None; refused in one line when
    they mix with plain programs, with one another's positioner or gimbal, or with ``--positioner``,
    ``--station`` or ``--gimbal``. ``flag``: the flag that gives the files, named before them in messages."""
    from graphcal.program.stations import is_station_csv, merge_station_programs

    named = f"{flag} " if flag else ""
    kinds = [is_station_csv(p) for p in paths]
    if not any(kinds):
        return None
    if not all(kinds):
        raise GraphcalError(f"{named}{paths[kinds.index(False)]} is a plain program and "
                            f"{paths[kinds.index(True)]} one over positioner stations: give either kind alone")
    if args.positioner is not None or args.station or args.gimbal:
        raise GraphcalError(f"{named}{paths[0]} names its positioner, stations and gimbal: leave out "
                            "--positioner, --station and --gimbal")
    return merge_station_programs(paths)


def noise_value(values: list[float] | tuple[float, ...]) -> float | tuple[float, ...]:
    """``--noise``: one value for every joint, or one per joint (rad)."""
    return values[0] if len(values) == 1 else tuple(values)


def add_noise_flag(p: argparse.ArgumentParser) -> None:
    """``--noise``: the joint noise the recording will have (read with :func:`noise_value`)."""
    p.add_argument("--noise", type=joint_noise, default=[1e-4], metavar="SIGMA",
                   help="joint (encoder) noise std, rad: one value or one per joint (default 1e-4)")


def add_prediction_flags(p: argparse.ArgumentParser) -> None:
    """``--noise`` and ``--rod-length-sigma``: what the recording will have."""
    add_noise_flag(p)
    p.add_argument("--rod-length-sigma", type=float, metavar="M",
                   help="the measured rod length's std, m (default: known exactly)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``plan`` to the sub-commands."""
    p = sub.add_parser(
        "plan", help="predict the std of every free parameter from program CSVs, before measuring",
        description="The stds, condition number and observability indices a solve of the program(s) will give, "
                    "from the programs' nominal poses and the joint noise alone: nothing is measured. One program "
                    "CSV (graphcal program --csv) per fixture. SI units: m, rad.",
    )
    p.add_argument("programs", nargs="+", type=Path, metavar="PROGRAM.csv")
    p.add_argument("--tool", type=point, metavar="X,Y,Z",
                   help="the ball centre in the last link's frame the programs' joints are for, m (default: the "
                        "CSV's '# tool' line, which graphcal program --tool writes, else the robot file's tool)")
    add_prediction_flags(p)
    p.add_argument("--positioner", metavar="NAME_OR_TOML",
                   help="the programs are one per station of this positioner (graphcal program --positioner): "
                        "predict the robot's and the positioner's stds together")
    p.add_argument("--station", type=lambda t: floats(t, None, "--station"), action="append", metavar="E1,E2",
                   help="with --positioner: each program's station, rad, in the programs' order (repeat)")
    p.add_argument("--gimbal", type=point, metavar="X,Y,Z", help="with --positioner: the gimbal point in its last "
                   "frame, m")
    p.add_argument("--positioner-noise", type=non_negative, metavar="SIGMA",
                   help="with --positioner: its encoder noise std the recording will have, rad (default 0)")
    p.add_argument("--json", type=Path, metavar="OUT.json", help="write the prediction as JSON")
    add_solve_flags(p)
    p.set_defaults(func=cmd_plan)
    register_setup(sub)


def cmd_setup(args: argparse.Namespace) -> int:
    from graphcal.cell.description import load_cell
    from graphcal.studies.setup_search import search_setup

    cell = load_cell(args.cell)  # a bad cell file stops the search before it starts
    csvs = _setup_csvs(args.csv, args.fixtures)
    check_outputs({**{f"--csv ({k})": c for k, c in enumerate(csvs)}, "--json": args.json},
                  inputs=[*spec_files(args.robot), args.cell])
    lo, hi = args.box[:3], args.box[3:]
    found = search_setup(args.robot, (lo, hi), args.rod_length, args.poses, noise=noise_value(args.noise),
                         n_fixtures=args.fixtures, steps=args.steps, turns=tuple(args.turns),
                         against_thesis=not args.no_reference, refine=_refine(args), scatter=not args.no_scatter,
                         jobs=args.jobs, cell=cell)
    print(found.report(), end="")
    if not found.clean:
        n = sum(len(check.collisions) for check in found.checks)
        raise GraphcalError(f"the best program(s) collide at {n} target(s) or move(s) (listed above); nothing written "
                            "(a smaller --box, --cell)")
    outputs, notes = {}, {}
    for k, (path, program) in enumerate(zip(csvs, found.programs, strict=True)):
        outputs[path] = program.csv()
        notes[path] = f"the best program{'' if len(csvs) == 1 else f' for fixture {k}'} (rad)"
    if args.json is not None:
        outputs[args.json] = found.json_text(stamp(args))
    write(outputs, notes)
    return 0


def _refine(args: argparse.Namespace) -> int:
    """``--refine``: 1 by default, 0 without the thesis comparison (the re-planning is chosen against it)."""
    if args.refine is None:
        return 0 if args.no_reference else 1
    if args.refine > 0 and args.no_reference:
        raise GraphcalError("--refine re-plans against the thesis example; it cannot go with --no-reference")
    return args.refine


def _setup_csvs(csv: Path | None, fixtures: int) -> list[Path]:
    """``--csv OUT.csv``: the best program's file, or with two fixtures ``OUT_0.csv`` and ``OUT_1.csv``."""
    if csv is None:
        return []
    return [csv] if fixtures == 1 else [csv.with_name(f"{csv.stem}_{k}{csv.suffix}") for k in range(fixtures)]


def register_setup(sub: argparse._SubParsersAction) -> None:
    """Add ``setup`` to the sub-commands."""
    p = sub.add_parser(
        "setup", help="search fixture positions in a box for the best predicted uncertainty, write the best program",
        description="Plans a program (both wrist configurations where the robot allows) at every point of a grid "
                    "over the box where a fixture can stand, predicts what each identifies (graphcal plan) and ranks "
                    "them by D-optimality (the mean log std of the free robot parameters). The best are planned "
                    "again denser, recording the targets with the smallest worst std ratio against the thesis "
                    "example set-up at the same budget, and the report gives every std's ratio to the example's and "
                    "whether every wrist std is 3x smaller and none larger. Every program compared after the grid is "
                    "checked for collisions in the cell (--cell; re-planned where that clears it) and one that checks "
                    "clean is preferred; the report ends with the kept program's smallest clearance per pass, and a "
                    "search whose programs all collide writes nothing (exit 2). SI units: m, rad.",
    )
    p.add_argument("--robot", default="irb140", help="built-in model name or robot TOML path (default irb140)")
    p.add_argument("--box", type=lambda s: floats(s, 6, "--box"), required=True, metavar="X0,Y0,Z0,X1,Y1,Z1",
                   help="lower and upper corner of the box where a fixture can stand, m, base frame")
    p.add_argument("--rod-length", type=float, required=True, metavar="L", help="rod length, m")
    p.add_argument("--poses", type=int, default=400, help="recorded poses in all (default 400)")
    p.add_argument("--fixtures", type=int, choices=(1, 2), default=1, help="fixtures to place (default 1)")
    p.add_argument("--steps", type=int, default=3, help="grid points per axis of the box (default 3)")
    p.add_argument("--turns", type=floats, default=[0.0, 45.0, -45.0], metavar="DEG,...",
                   help="turns of the spiral pattern about the base z axis to try at every position, deg "
                        "(default 0,45,-45)")
    p.add_argument("--refine", type=non_negative_int, default=None, metavar="K",
                   help="re-plan the K best positions with 16 spirals over the cap within 100 deg of vertical "
                        "(about 30 s each for an IRB 140) and keep one where its worst std ratio against the "
                        "thesis example is smaller (default 1; 0: the default pattern only; with --fixtures 2 the "
                        "best pair is re-planned)")
    p.add_argument("--no-reference", action="store_true",
                   help="do not compare with the thesis example set-up (one fixture at the robot's default "
                        "position, one wrist configuration, the same budget); the targets are then chosen for "
                        "alpha5 and theta4")
    p.add_argument("--jobs", type=positive_int, default=1, metavar="N",
                   help="plan the candidates in N worker processes on this machine (default 1: in this process); "
                        "the result is the same")
    p.add_argument("--no-scatter", action="store_true",
                   help="spiral programs only: do not also plan a scattered program (poses drawn over the whole "
                        "sphere and the cardan's range, chosen for the wrist goal, joined by moves on the sphere; "
                        "about 15 s each for an IRB 140) at the best positions (one fixture, against the example)")
    add_noise_flag(p)
    p.add_argument("--csv", type=Path, metavar="OUT.csv", help="write the best program (one per fixture) here")
    p.add_argument("--json", type=Path, metavar="OUT.json", help="write every candidate and the best prediction")
    add_cell_flag(p)
    p.set_defaults(func=cmd_setup)
