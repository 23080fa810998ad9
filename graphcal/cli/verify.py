"""``graphcal verify``, ``simulate-verification`` and ``export``: check a calibration, hand it to a controller."""

from __future__ import annotations

import argparse
from pathlib import Path

from graphcal.cli.args import dataset_files, point, seed, spec_files
from graphcal.cli.output import stamp, write
from graphcal.io import check_outputs
from graphcal.simulation.options import DEFAULT_POSES


def cmd_verify(args: argparse.Namespace) -> int:
    """``graphcal verify MODEL_OR_RESULT VERIFICATION.csv``: Tables 5.5-5.7, AP, plots."""
    from graphcal.figures import figure_png
    from graphcal.verification.data import is_result_spec, load_models, load_verification
    from graphcal.verification.verify import verify

    frame_files = [Path(v) for v in (args.base_frame, args.tool_offset, args.tool_rotation)
                   if v and v.endswith(".toml")]
    check_outputs({"--plot": args.plot, "--json": args.json},
                  inputs=[args.verification, *spec_files(args.model), *frame_files])
    if is_result_spec(args.model):
        from graphcal.estimation.result import CalibrationResult

        models = load_models(CalibrationResult.read(args.model, nominal=args.nominal))
    else:
        models = load_models(args.model, nominal=args.nominal)
    data = load_verification(args.verification)
    dynamics, source = _dynamics(args.dynamics, models)
    result = verify(models, data, fit_tool_offset=args.fit_tool_offset, compliance=args.compliance,
                    base_frame=_frame_arg(args.base_frame, "base_frame", 6) if args.base_frame else None,
                    tool_offset=_frame_arg(args.tool_offset, "tool_offset", 3) if args.tool_offset else None,
                    tool_rotation=_frame_arg(args.tool_rotation, "tool_rotation", 3) if args.tool_rotation else None,
                    dynamics=dynamics, dynamics_source=source)
    print(result.report(), end="")
    outputs = {}
    if args.plot is not None:
        from graphcal.report.result_figures import verification_figure

        outputs[args.plot] = figure_png(verification_figure(result))
    if args.json is not None:
        outputs[args.json] = result.json_text(stamp(args))
    write(outputs)
    return 0


def _dynamics(value: str | None, models):
    """``--dynamics``: a dataset directory's [dynamics] block, ``model`` for the models' own spring constants;
    by default a result's dataset's block when it has one. Returns (Dynamics or None, the dataset named)."""
    from graphcal.verification.data import load_dynamics

    if value == "model":
        return None, ""
    directory = value if value is not None else models.dataset
    if directory is None:
        return None, ""
    return load_dynamics(directory), str(directory)


def _frame_arg(value: str, key: str, n: int) -> tuple[float, ...]:
    """``--base-frame``/``--tool-offset``: n comma-separated numbers, or a TOML file with ``key = [...]``."""
    from graphcal.data.tables import read_toml
    from graphcal.errors import GraphcalError

    flag = "--" + key.replace("_", "-")
    if value.endswith(".toml"):
        config = read_toml(Path(value), f"{flag} FILE.toml needs '{key} = [...]'")
        if key not in config:
            raise GraphcalError(f"{value}: no '{key} = [...]' ({n} numbers, m and rad)")
        numbers = config[key]
    else:
        numbers = value.split(",")
    try:
        out = tuple(float(v) for v in numbers)
    except (TypeError, ValueError, OverflowError):
        raise GraphcalError(f"{flag}: '{value}' is not {n} finite numbers") from None
    if len(out) != n:
        raise GraphcalError(f"{flag}: {n} numbers needed, got {len(out)}")
    return out


def cmd_simulate_verification(args: argparse.Namespace) -> int:
    """``graphcal simulate-verification OUT.csv --truth DATASET_DIR``."""
    from graphcal.simulation.verification import VerificationSpec, load_truth, simulate_verification

    out = Path(args.out)
    check_outputs({"output": out, "output's truth": out.with_name(out.stem + ".truth.json")},
                  inputs=[*dataset_files(str(args.truth)), *(Path(args.truth) / f for f in ("truth.json",
                                                                                        "truth_poses.csv"))],
                  replace_existing=args.overwrite)
    truth = load_truth(args.truth)
    spec = VerificationSpec(
        path=args.path, n_poses=args.poses, noise_position=args.noise_position,
        noise_orientation=args.noise_orientation, repeats=args.repeats, seed=args.seed,
        joint_noise=args.joint_noise, orientation=args.orientation, centre=args.centre, side=args.side,
        marker_offset=args.marker_offset or (0.0, 0.0, 0.0),
    )
    sim = simulate_verification(truth, spec)
    out, truth_path = sim.write(args.out)
    n = sim.q_command.shape[0] // spec.repeats
    print(f"wrote {out}: {spec.path} path of {n} poses x {spec.repeats} visit(s) of the shadow "
          f"{truth.nominal.name} from {truth.path}, noise {spec.noise_position * 1e6:g} um"
          + (f", {spec.noise_orientation * 1e3:g} mrad" if spec.orientation else "")
          + (", gravity deflection" if sim.gravity else "") + f"; true frames in {truth_path}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """``graphcal export RESULT.json``: robot TOML, URDF, table of changes."""
    from graphcal.data.export import (
        changes_table,
        export_summary,
        exported_model,
        fixed_parameters,
        parameter_stddev,
        robot_toml,
        urdf,
    )
    from graphcal.data.results import check_usable
    from graphcal.estimation.result import CalibrationResult

    flags = {"--toml": args.toml, "--urdf": args.urdf, "--changes": args.changes}
    check_outputs(flags, inputs=[args.result])  # before any work
    cal = CalibrationResult.read(args.result, nominal=args.nominal)
    check_usable(cal, str(args.result), args.force)
    # and the files the result names, once they are known: the nominal robot, the URDF it writes back
    read = [cal.nominal_spec, cal.calibrated.urdf[0] if cal.calibrated.urdf else None]
    check_outputs(flags, inputs=[args.result, *(f for spec in read if spec for f in spec_files(spec))])
    model = exported_model(cal)
    table = changes_table(cal.nominal, model, parameter_stddev(cal), fixed_parameters(cal), source=export_summary(cal))
    if args.toml is None and args.urdf is None and args.changes is None:
        print(table, end="")
        return 0
    outputs, notes = {}, {}
    if args.toml is not None:
        outputs[args.toml] = robot_toml(cal)
        notes[args.toml] = f"robot TOML of {model.name} (loads with robot = \"{args.toml}\")"
    if args.urdf is not None:
        outputs[args.urdf] = urdf(model, source=export_summary(cal))
        notes[args.urdf] = (f"the URDF {model.urdf[0]} with the calibrated joint origins" if model.chain.kind == "urdf"
                            else f"URDF, {model.n_joints} revolute joints and a fixed ball joint")
    if args.changes is not None:
        outputs[args.changes] = table
        notes[args.changes] = f"changes against nominal {cal.nominal.name}"
    write(outputs, notes)
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    """``graphcal rod-check`` / ``fixed-point-check TRACKER.csv``: thesis Table 5.4, Fig. 5.8; exit 1 on a
    change (a step or drift in time, or structure with the pose), 0 when constant."""
    from graphcal.verification.constancy import fixed_point, rod_constancy

    check_outputs({"--json": args.json}, inputs=[args.tracker])
    check = (rod_constancy if args.command == "rod-check" else fixed_point)(args.tracker, band=args.band,
                                                                          noise=args.noise)
    print(check.report(), end="")
    if args.json is not None:
        write({args.json: check.json_text(stamp(args))})
    return 1 if check.changed else 0


def cmd_compensate(args: argparse.Namespace) -> int:
    """``graphcal compensate PROGRAM RESULT.json OUT``: the program rewritten for the calibrated robot."""
    from graphcal.estimation.result import CalibrationResult
    from graphcal.program.compensate import compensate

    check_outputs({"OUT": args.out, "--json": args.json}, inputs=[args.program, args.result])
    result = compensate(args.program, CalibrationResult.read(args.result, nominal=args.nominal), force=args.force)
    print(result.report(), end="")
    outputs = {args.out: result.text}
    if args.json is not None:
        outputs[args.json] = result.json_text(stamp(args))
    write(outputs, {args.out: f"{result.n_compensated} of {len(result.names)} targets compensated"})
    return 0


def register_compensate(sub: argparse._SubParsersAction) -> None:
    """Add ``compensate``."""
    p = sub.add_parser(
        "compensate", help="rewrite a program so that the calibrated robot reaches what the nominal one meant",
        description="For a controller that keeps its nominal model: every jointtarget and robtarget of a RAPID "
                    "module (one declaration per line; robtargets in wobj0 of the model's tool frame), or every "
                    "target of a program CSV, rewritten so that the calibrated robot's tool is where the nominal "
                    "model's would have been. Targets that cannot be compensated inside the joint limits are "
                    "left as they were and listed. SI units inside; RAPID keeps deg and mm.")
    p.add_argument("program", type=Path, metavar="PROGRAM", help="RAPID module (.mod) or program CSV")
    p.add_argument("result", type=Path, metavar="RESULT.json", help="result JSON from graphcal solve --json")
    p.add_argument("out", type=Path, metavar="OUT", help="the compensated program (same format)")
    p.add_argument("--nominal", metavar="NAME", help="the controller's nominal robot (default: the result's)")
    p.add_argument("--json", type=Path, metavar="OUT.json", help="write the summary as JSON")
    p.add_argument("--force", action="store_true", help="use a result whose solve did not converge")
    p.set_defaults(func=cmd_compensate)


def register_checks(sub: argparse._SubParsersAction) -> None:
    """Add ``rod-check`` and ``fixed-point-check`` (the thesis's checks of the ball-bar, 5.4)."""
    for name, what in (("rod-check", "a point on the cardan joint: is the rod length constant? (thesis Table 5.4: "
                                     "sphere fit, residuals, the fraction within the band)"),
                       ("fixed-point-check", "a point on the gimbal: does the fixed point stay still? (thesis "
                                             "Fig. 5.8: deviations from the mean)")):
        p = sub.add_parser(name, help=f"tracker points of {what.split(':')[0]}",
                           description=f"Tracker points of {what}. "
                           "SI units: m.")
        p.add_argument("tracker", type=Path, metavar="TRACKER.csv", help="CSV with px, py, pz (m) per measurement")
        p.add_argument("--band", type=float, default=90e-6, metavar="M",
                       help="tolerance band, m (default 9e-05: the thesis's Nikon K600)")
        p.add_argument("--noise", type=float, metavar="M",
                       help="the tracker's noise std, m (default: estimated from the successive differences of the "
                            "points, in the order recorded); the verdict tests for change beyond it, and the "
                            "command exits 1 when it finds one")
        p.add_argument("--json", type=Path, metavar="OUT", help="write the numbers as JSON (SI units)")
        p.set_defaults(func=cmd_check)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``verify``, ``export`` and ``simulate-verification`` to the sub-commands."""
    p = sub.add_parser("verify", help="errors of the nominal and the calibrated model against measured poses "
                                      "(thesis Tables 5.5-5.7, ISO 9283 AP)")
    p.add_argument("model", metavar="MODEL_OR_RESULT",
                   help="result JSON of graphcal solve --json, or a robot TOML / built-in name")
    p.add_argument("verification", type=Path, metavar="VERIFICATION.csv",
                   help="CSV: q1..qn (rad), px, py, pz (m)[, gx, gy, gz (rad)][, target][, tau1..taun]")
    p.add_argument("--nominal", metavar="NAME", help="nominal robot to compare with (built-in name or TOML path)")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="write Figs 5.11-5.13-style plots here")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the numbers as JSON (SI units)")
    p.add_argument("--fit-tool-offset", action="store_true",
                   help="fit a constant marker offset in the tool frame jointly with the base frame")
    p.add_argument("--base-frame", metavar="X,Y,Z,RX,RY,RZ",
                   help="a measured base frame (measurement frame <- robot base: m, rotation vector rad; or a "
                        "TOML file with base_frame = [...]) used for every model instead of its best fit (thesis 5.5)")
    p.add_argument("--tool-offset", metavar="X,Y,Z",
                   help="the measured point in the tool frame, m (a measured TCP; or a TOML file with "
                        "tool_offset = [...]), used instead of zero")
    p.add_argument("--tool-rotation", metavar="RX,RY,RZ",
                   help="the measured TCP rotation: the measured (marker) frame in the tool frame as a rotation "
                        "vector, rad (or a TOML file with tool_rotation = [...]), used instead of fitting it")
    p.add_argument("--compliance", action=argparse.BooleanOptionalAction, default=True,
                   help="correct the joints with the file's tau1..taun (eq. 5.1) when it has them (default on)")
    p.add_argument("--dynamics", metavar="DATASET_DIR",
                   help="correct the joints with this dataset's [dynamics] block, filtering its [friction] out of "
                        "the torques first (the file's dq1..dqn, approach1..approachn), as the solve's loader does "
                        "(default: a result's own dataset when it has [dynamics]; 'model': the models' spring "
                        "constants, no friction filter)")
    p.set_defaults(func=cmd_verify)
    register_checks(sub)
    register_compensate(sub)

    p = sub.add_parser("export", help="write a calibrated model as robot TOML, URDF, or a table of changes")
    p.add_argument("result", type=Path, metavar="RESULT.json", help="result JSON from graphcal solve --json")
    p.add_argument("--toml", type=Path, metavar="OUT.toml", help="robot TOML that loads back as robot = \"OUT.toml\"")
    p.add_argument("--urdf", type=Path, metavar="OUT.urdf", help="URDF with joint origins from the DH table")
    p.add_argument("--changes", type=Path, metavar="OUT.txt", help="plain-text table of changes against nominal")
    p.add_argument("--nominal", metavar="NAME",
                   help="nominal robot (built-in name or TOML path) instead of the result's")
    p.add_argument("--force", action="store_true", help="export a result whose solve did not converge")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("simulate-verification",
                       help="write a simulated verification CSV of a simulated dataset's shadow robot")
    p.add_argument("out", type=Path, metavar="OUTFILE.csv")
    p.add_argument("--truth", type=Path, required=True, metavar="DATASET_DIR",
                   help="dataset directory written by graphcal simulate (its truth.json is the shadow robot)")
    p.add_argument("--path", choices=tuple(DEFAULT_POSES), default="square",
                   help="square (thesis Fig. 5.10, default) or random poses")
    p.add_argument("--poses", type=int, help="poses along the path (default 40 square, 50 random)")
    p.add_argument("--noise-position", type=float, default=20e-6, metavar="M",
                   help="measurement noise std per axis, m (default 2e-05)")
    p.add_argument("--noise-orientation", type=float, default=1e-4, metavar="RAD",
                   help="orientation measurement noise std per axis, rad (default 1e-04)")
    p.add_argument("--orientation", action=argparse.BooleanOptionalAction, default=True,
                   help="write measured orientations gx, gy, gz (default on)")
    p.add_argument("--repeats", type=int, default=1, metavar="K", help="visits of the whole path (default 1)")
    p.add_argument("--joint-noise", type=float, default=0.0, metavar="RAD",
                   help="the arm's unseen repeatability per visit, rad (default 0)")
    p.add_argument("--centre", type=point, metavar="X,Y,Z", help="square centre, m (default scaled to the robot)")
    p.add_argument("--side", type=float, metavar="M", help="square side, m (default scaled to the robot)")
    p.add_argument("--marker-offset", type=point, metavar="X,Y,Z",
                   help="measured point in the tool frame, m (default: the tool point)")
    p.add_argument("--seed", type=seed, default=1, help="random seed (default 1)")
    p.add_argument("--overwrite", action="store_true", help="replace OUTFILE.csv and its .truth.json if they exist")
    p.set_defaults(func=cmd_simulate_verification)
