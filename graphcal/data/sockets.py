"""Import socket-calibration recordings (the MUKCa layout) as a graphcal dataset.

The layout: one sub-directory per board placement, each with ``hole_0.csv``
and ``hole_1.csv``, headerless CSV of joint angles in rad, one row per pose
with the tool ball seated in that socket; the two sockets of a board are a
known distance apart. The dataset gets one ``socket`` fixture per placement
and socket (ids ``2 p`` and ``2 p + 1`` for placement ``p`` in sorted
order, ``group`` = the placement's name) with its centre guessed from the
nominal kinematics, and a ``[[fixture_distance]]`` between the two sockets
of each placement.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from graphcal.data.dataset import EXPERIMENT, Dataset, in_degrees, limit_violation, widened_limits
from graphcal.data.tables import read_text
from graphcal.data.write import write_dataset
from graphcal.errors import DatasetError, param
from graphcal.io import check_output_directory
from graphcal.robot.files import load_robot, looks_like_path
from graphcal.robot.geometry import unit_hint
from graphcal.robot.kinematics import tool_positions
from graphcal.units import JOINT_NOISE

HOLES = ("hole_0.csv", "hole_1.csv")


@dataclass(frozen=True)
class Placement:
    """One board placement: its name and the joint readings (n, joints) rad of each socket."""

    name: str
    holes: tuple[np.ndarray, np.ndarray]


def read_joint_csv(path: Path, n_joints: int) -> np.ndarray:
    """A headerless CSV of joint angles (rad), (n, n_joints); errors name file, row and column."""
    text = read_text(path)
    try:
        table = pd.read_csv(io.StringIO(text), header=None, dtype=str, skip_blank_lines=True, keep_default_na=False)
    except pd.errors.EmptyDataError:
        raise DatasetError(f"{path}: empty file; expected rows of {n_joints} joint angles in rad") from None
    except pd.errors.ParserError as exc:
        raise DatasetError(f"{path}: not a CSV of joint angles: {str(exc).splitlines()[0]}") from None
    if table.shape[1] != n_joints:
        raise DatasetError(f"{path}: has {table.shape[1]} columns; the robot has {n_joints} joints")
    values = table.apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(values)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        # headerless: data row r+1 is file line r+1, so report it as 'line'
        raise DatasetError(f"{path}: line {r + 1}, column {c + 1}: '{table.iat[r, c]}' is not a finite number")
    return values


def read_placements(root: Path, n_joints: int) -> list[Placement]:
    """Every sub-directory of ``root`` holding both hole files, in sorted order."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a directory of board placements")
    out = []
    for sub in sorted(p for p in root.iterdir() if p.is_dir()):
        files = [sub / h for h in HOLES]
        present = [f.is_file() for f in files]
        if not any(present):
            continue
        if not all(present):
            missing = [f.name for f, ok in zip(files, present, strict=True) if not ok]
            raise DatasetError(f"{sub}: has {', '.join(f.name for f, ok in zip(files, present, strict=True) if ok)} "
                               f"but not {', '.join(missing)}")
        out.append(Placement(sub.name, tuple(read_joint_csv(f, n_joints) for f in files)))  # type: ignore[arg-type]
    if not out:
        raise DatasetError(f"{root}: no sub-directory holds {HOLES[0]} and {HOLES[1]}")
    return out


def import_sockets(
    root: Path | str,
    outdir: Path | str,
    robot: str = "panda",
    tip: str | None = None,
    base: str | None = None,
    distance: float = 0.05,
    distance_sigma: float = 1e-5,
    noise: float = 1e-4,
    overwrite: bool = False,
    inertials: str | None = None,
    limits: str = "robot",
) -> Path:
    """Write a socket dataset in the contract from a MUKCa-style directory.

    ``robot`` is a built-in name, robot TOML or URDF (with its ``tip`` and
    optionally ``base`` link). ``distance`` (m) separates the two sockets of a board, known to
    ``distance_sigma`` (m); ``noise`` (rad) is the per-joint encoder noise
    written to ``[joints] noise_sigma``. ``inertials`` (a built-in robot, robot TOML or URDF) gives a URDF
    robot its link masses by link name, written to the dataset as ``inertials``. ``limits`` "robot" refuses a
    reading outside the robot file's joint limits; "data" widens them to the readings (a warning per joint
    widened, naming the amount) and writes ``[joints] limits = "data"``, so the dataset loads the same way.
    """
    if not distance > 0 or not distance_sigma > 0 or not noise > 0:
        raise DatasetError(f"{param('distance')}, {param('distance_sigma')} and {param('noise')} must be positive")
    JOINT_NOISE.check(noise, "noise", DatasetError)
    robot_file = Path(robot) if looks_like_path(robot) else None
    check_output_directory(outdir, inputs=(root, robot_file), overwrite=overwrite, marker=EXPERIMENT)
    model = load_robot(robot, tip=tip, base=base, inertials=inertials)
    if inertials is not None and looks_like_path(inertials):  # absolute, so the dataset finds it from OUTDIR
        inertials = str(Path(inertials).resolve())
    hint = unit_hint(distance, model, param("distance"))
    if hint:
        raise DatasetError(hint)
    if looks_like_path(robot):  # a path: absolute, so the dataset finds it from OUTDIR
        robot = str(Path(robot).resolve())
    placements = read_placements(Path(root), model.n_joints)
    if limits not in ("robot", "data"):
        raise DatasetError(f"{param('limits')} must be robot (the robot file's) or data (widened to the readings), "
                           f"got {limits!r}")
    for placement in placements:
        for hole, q in zip(HOLES, placement.holes, strict=True):
            found = limit_violation(q, model)
            if found is None or (limits == "data" and not in_degrees(found[2])):
                continue
            k, j, text = found
            widen = "" if in_degrees(text) else (f"; if the robot reaches beyond its file's limits, "
                                                 f"{param('limits')} data widens them to the readings")
            raise DatasetError(f"{Path(root) / placement.name / hole}: line {k + 1}, column {j + 1}: {text}{widen}")
    if limits == "data":
        model = widened_limits(np.concatenate([q for p in placements for q in p.holes]), model,
                               f"{Path(root)}: robot {model.name}")
    fixtures, distances, rows = [], [], []
    for p, placement in enumerate(placements):
        for h, q in enumerate(placement.holes):
            fid = 2 * p + h
            centre = tool_positions(model, q).mean(axis=0)
            fixtures.append({"id": fid, "centre": centre.tolist(), "kind": "socket", "group": placement.name})
            for qk in q:
                rows.append([*map(float, qk), fid, placement.name, h])
        distances.append({"between": [2 * p, 2 * p + 1], "distance": distance, "sigma": distance_sigma})
    experiment = {
        "robot": robot,
        **{k: v for k, v in (("tip", tip), ("base", base), ("inertials", inertials)) if v is not None},
        "joints": {"noise_sigma": noise, **({"limits": "data"} if limits == "data" else {})},
        "fixture": fixtures,
        "fixture_distance": distances,
    }
    q = np.array([r[:model.n_joints] for r in rows], dtype=float).reshape(len(rows), model.n_joints)
    dataset = Dataset.from_arrays(experiment, q, [r[-3] for r in rows], source=f"{root}: the imported experiment",
                                  extra={"placement": [r[-2] for r in rows], "hole": [str(r[-1]) for r in rows]},
                                  robot=model, path=outdir)
    source = {"imported_from": str(Path(root).resolve()), "placements": [p.name for p in placements],
              "poses": {p.name: [int(h.shape[0]) for h in p.holes] for p in placements}}
    write_dataset(dataset, outdir, overwrite=overwrite, inputs=[p for p in (root, robot_file) if p is not None],
                  comment=f"Imported by graphcal import-sockets from {Path(root).resolve()}",
                  files={"import.json": json.dumps(source, indent=2) + "\n"})
    return Path(outdir)


__all__ = ["Placement", "import_sockets", "read_joint_csv", "read_placements"]
