"""Argument types and the flags shared by several commands.

Each type turns one command-line string into SI values or raises
``argparse.ArgumentTypeError`` with a one-line message naming the flag.
Only the standard library and the option dataclasses are imported here:
building the parser must stay cheap (no GTSAM, pandas or matplotlib).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import NoReturn

from graphcal.estimation.options import SolveOptions

_SOLVE_DEFAULTS = SolveOptions()


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line (and exits 2), like every other error."""

    def error(self, message: str) -> NoReturn:  # type: ignore[override]
        self.exit(2, f"graphcal: error: {self.prog}: {message} (see {self.prog} --help)\n")


def floats(text: str, n: int | None = None, what: str = "value") -> tuple[float, ...]:
    """Comma-separated finite numbers (``n`` of them when given)."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} must be comma-separated numbers, got '{text}'") from None
    if n is not None and len(values) != n:
        raise argparse.ArgumentTypeError(f"{what} needs {n} numbers, got '{text}'")
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{what} must be finite, got '{text}'")
    return values


def joint_noise(text: str, flag: str = "--noise") -> tuple[float, ...]:
    """``--noise``: one joint noise std or one per joint, rad, each plausible (:data:`graphcal.units.JOINT_NOISE`)."""
    from graphcal.units import JOINT_NOISE

    values = floats(text, None, flag)
    for j, value in enumerate(values):
        found = JOINT_NOISE.problem(value, flag if len(values) == 1 else f"{flag}[{j + 1}]")
        if found is not None:
            raise argparse.ArgumentTypeError(found)
    return values


def non_negative(text: str) -> float:
    """A finite number >= 0 (a std in SI units)."""
    value = floats(text, 1)[0]
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be zero or positive, got '{text}'")
    return value


def non_negative_floats(text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers >= 0."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got '{text}'") from None
    if not all(math.isfinite(v) and v >= 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected non-negative numbers, got '{text}'")
    return values


def fraction(text: str) -> float:
    """A number strictly between 0 and 1 (``--band``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--band takes a fraction between 0 and 1, got '{text}'") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"--band takes a fraction between 0 and 1, got '{text}'")
    return value


def _whole_number(text: str, least: int, message: str) -> int:
    """An integer >= ``least``; anything else raises ``message`` (with the text given)."""
    try:
        value = int(text)
    except ValueError:
        value = least - 1
    if value < least:
        raise argparse.ArgumentTypeError(message.format(text=text))
    return value


def seed(text: str) -> int:
    """A random seed: an integer >= 0."""
    return _whole_number(text, 0, "a seed is a whole number, zero or more; got '{text}'")


def positive(text: str) -> float:
    """A finite number > 0 (a std or a length in SI units)."""
    value = floats(text, 1)[0]
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got '{text}'")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (a count that may be zero)."""
    return _whole_number(text, 0, "expected a whole number >= 0, got '{text}'")


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _whole_number(text, 1, "must be a positive integer, got '{text}'")


def positive_ints(text: str) -> tuple[int, ...]:
    """Comma-separated integers >= 1 (``--train-size 1,4``)."""
    parts = [t.strip() for t in text.split(",")]
    return tuple(_whole_number(t, 1, f"takes comma-separated whole numbers, 1 or more; got '{text}'") for t in parts)


def point(text: str) -> tuple[float, float, float]:
    """``X,Y,Z``: three finite numbers, m."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected X,Y,Z (three finite numbers, m), got '{text}'")
    return values  # type: ignore[return-value]


def names(text: str) -> tuple[str, ...]:
    """Comma-separated parameter names."""
    return tuple(n.strip() for n in text.split(",") if n.strip())


def prior(text: str) -> tuple[str, float, float]:
    """``NAME=VALUE:SIGMA`` -> (name, value, sigma)."""
    name, sep, rest = text.partition("=")
    value, sep2, sigma = rest.partition(":")
    try:
        out = (name.strip(), float(value), float(sigma))
    except ValueError:
        out = None
    if not sep or not sep2 or out is None or not out[2] > 0 or not all(map(math.isfinite, out[1:])):
        raise argparse.ArgumentTypeError(f"--prior takes NAME=VALUE:SIGMA, finite, with a positive SIGMA; got '{text}'")
    return out


def rows(text: str) -> tuple[int, ...]:
    """Comma-separated ``poses.csv`` row numbers."""
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"rows must be comma-separated integers, got '{text}'") from None


def errors_spec(text: str) -> str | dict[str, float]:
    """``random``, ``none``, ``thesis-4.1``, ``thesis-5.2`` or ``name=value,...`` (m, rad)."""
    if text in ("random", "none", "thesis-4.1", "thesis-5.2"):
        return text
    out = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(
                f"--errors takes random, none, thesis-4.1, thesis-5.2 or NAME=VALUE,... (m, rad); got '{item}'"
            )
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--errors: '{value}' is not a number") from None
    return out


def dataset_files(spec: str) -> list[Path]:
    """The files of a dataset that a command reads (``experiment.toml``, ``poses.csv``, and the robot TOML
    its experiment names, if any): never an output."""
    from graphcal.data.dataset import EXPERIMENT, POSES, resolve_dataset
    from graphcal.data.tables import read_toml
    from graphcal.errors import GraphcalError
    from graphcal.robot.files import looks_like_path

    root = resolve_dataset(spec)
    files = [root / EXPERIMENT, root / POSES]
    try:
        robot = read_toml(root / EXPERIMENT).get("robot")
    except GraphcalError:  # the loader names what is wrong with the file, once the command reads it
        return files
    if isinstance(robot, str) and looks_like_path(robot):
        files += spec_files(robot if Path(robot).is_absolute() else root / robot)
    return files


def spec_files(spec: str | Path) -> list[Path]:
    """The file a robot or model spec names (a robot TOML, a result JSON): never an output; [] for a built-in name."""
    path = Path(spec)
    return [path] if path.is_file() else []


def add_robot_flags(p: argparse.ArgumentParser, default: str | None) -> None:
    """``--robot`` (a built-in name, robot TOML or URDF) with a URDF's ``--tip`` and ``--base`` links."""
    p.add_argument("--robot", default=default,
                   help="built-in model name, robot TOML or URDF path" + (f" (default {default})" if default else ""))
    p.add_argument("--tip", metavar="LINK", help="a URDF robot's tip link: the link whose origin is the ball centre")
    p.add_argument("--base", metavar="LINK", help="a URDF robot's base link (default: the URDF's root link)")


def robot_links(args: argparse.Namespace) -> dict[str, str]:
    """``{"tip": ..., "base": ...}`` as given on the command line (for ``load_robot``)."""
    return {k: v for k in ("tip", "base") if (v := getattr(args, k, None)) is not None}


def add_solve_flags(p: argparse.ArgumentParser) -> None:
    """Flags shared by the commands that run an identification (defaults from :class:`SolveOptions`)."""
    d = _SOLVE_DEFAULTS
    p.add_argument("--fix", type=names, help="also hold these parameters fixed (comma-separated names)")
    p.add_argument("--free", type=names, help="estimate these parameters although fixed by default")
    p.add_argument(
        "--isotropic-noise", type=float, metavar="SIGMA",
        help="use one residual std SIGMA (m) for every pose instead of the propagated joint noise",
    )
    p.add_argument(
        "--socket-sigma", type=non_negative, default=d.socket_sigma, metavar="SIGMA",
        help="seating error of the ball in a socket fixture, m per axis, added to the joint noise "
             "(default: estimated from the residuals, inlier reduced chi-square 1)",
    )
    p.add_argument(
        "--covariance-scale", choices=("auto", "always", "never"), default=d.covariance_scale,
        help="scale the covariance by the reduced chi-square: auto (when it exceeds 1), always, never",
    )
    p.add_argument("--max-iterations", type=int, default=d.max_iterations,
                   help=f"LM iteration limit (default {d.max_iterations})")
    p.add_argument("--robust", choices=("huber", "cauchy", "none"), default=d.robust,
                   help="M-estimator against docking slips: huber (default), cauchy, none (plain least squares)")
    p.add_argument("--robust-threshold", type=float, default=d.robust_threshold,
                   help=f"robust threshold in per-pose sigmas (default {d.robust_threshold:g})")
    p.add_argument("--prior", type=prior, action="append", metavar="NAME=VALUE:SIGMA",
                   help="a measured parameter, e.g. a2=0.36:1e-5 (m or rad); repeatable")
    p.add_argument("--exclude-rows", type=rows, metavar="ROWS", help="leave these poses.csv rows out (comma-separated)")
    p.add_argument("--compliance", type=names, metavar="NAMES", nargs="?", const=("all",),
                   help="estimate these spring constants with the geometry, e.g. spring2,spring3 (torques from "
                        "[dynamics], else from the robot's link masses); alone (after the dataset) or all: every "
                        "joint the data can see")
    p.add_argument("--inertials", metavar="NAME|FILE",
                   help="a URDF robot's link masses for --compliance from a built-in robot, robot TOML or URDF, "
                        "matched by link name")
    p.add_argument("--exclude-outliers", action="store_true",
                   help="solve, then refit without the outliers (the poses the noise model does not explain; listed "
                        "as excluded)")


def inertials_spec(spec: str | None) -> str | None:
    """``--inertials`` as recorded: a file as its absolute path (a result is read from anywhere), a name as it is."""
    from graphcal.robot.files import looks_like_path

    return str(Path(spec).resolve()) if spec is not None and looks_like_path(spec) and Path(spec).exists() else spec


def solve_options(args: argparse.Namespace) -> SolveOptions:
    """SolveOptions from the flags of :func:`add_solve_flags`."""
    return SolveOptions(
        fix=args.fix or (),
        free=args.free or (),
        noise="isotropic" if args.isotropic_noise is not None else "propagated",
        isotropic_sigma=args.isotropic_noise,
        max_iterations=args.max_iterations,
        covariance_scale=args.covariance_scale,
        robust=args.robust,
        robust_threshold=args.robust_threshold,
        priors=tuple(args.prior or ()),
        exclude_rows=tuple(args.exclude_rows or ()),
        compliance=tuple(args.compliance or ()),
        inertials=inertials_spec(getattr(args, "inertials", None)),
        socket_sigma=args.socket_sigma,
    )


def changed_solve_flags(args: argparse.Namespace) -> list[str]:
    """The :func:`add_solve_flags` flags given a value other than their default, as ``--flag`` names."""
    parser = argparse.ArgumentParser(add_help=False)
    add_solve_flags(parser)
    defaults = vars(parser.parse_args([]))
    return ["--" + k.replace("_", "-") for k, v in sorted(defaults.items()) if getattr(args, k, v) != v]

