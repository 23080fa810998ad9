"""Fuzzing every reader: a damaged file is read or refused with one GraphcalError line, never anything else.

Each reader gets a few hundred damaged copies of a good file (fixed seeds:
``derandomize``): the byte, line and cell damages of
:func:`tests.test_damage.apply_damage`, and, for TOML and JSON, a value
anywhere in the document replaced by one of another shape (a table where a
number is expected, a list of the wrong length, an integer beyond a float,
1e300, NaN). The promise: the reader returns, or raises a GraphcalError of
one line; no other exception. A reader added to graphcal gets a test here.
"""

from __future__ import annotations

import copy
import json
import math
import shutil
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from graphcal.errors import GraphcalError

from .test_damage import apply_damage, damages

ROOT = Path(__file__).resolve().parent
BUILTIN = ROOT.parent / "graphcal" / "robot" / "builtin"
URDF = ROOT / "data" / "mukca" / "urdf"
SOCKETS = ROOT / "data" / "mukca" / "panda_2"
BUNDLED = ROOT.parent / "datasets" / "irb140_table52"

#: Values of other shapes than the ones a file holds.
SHAPES = (
    10**400, 10**30, 2**63, -(2**63) - 1, 1e300, -1e300, math.inf, -math.inf, math.nan, 0, -1, 0.0, 1e-300, 250,
    57.3, 9e9, "", "x", "1e-4", True, [], [1.0], [1.0, 2.0], [0.0, 0.0, 0.0], [1, 2, 3, 4, 5, 6, 7], [[1.0]],
    [1.0, "x"], {}, {"a": 1}, {"noise_sigma": 1e-4}, [{"a": 1}], [{}],
)
#: One reshaping: which slot of the document (modulo their number), which value of :data:`SHAPES`, and
#: whether the slot is a top-level one (the keys readers look at first).
reshape = st.tuples(st.integers(0, 2**31), st.integers(0, len(SHAPES) - 1), st.booleans())


def _slots(node, depth: int = 0, out=None):
    """Every (container, key) of a parsed TOML or JSON document down to depth 5, in document order."""
    out = [] if out is None else out
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        out.append((node, key))
        if depth < 5:
            _slots(value, depth + 1, out)
    return out


def reshaped(data: bytes, fmt: str, changes) -> bytes:
    """``data`` (TOML or JSON) with each change of ``changes`` (from :data:`reshape`) made."""
    doc = tomllib.loads(data.decode()) if fmt == "toml" else json.loads(data)
    for a, value, top in changes:
        slots = [s for s in _slots(doc) if not top or s[0] is doc] or _slots(doc)
        if slots:
            node, key = slots[a % len(slots)]
            node[key] = copy.deepcopy(SHAPES[value])
    if fmt == "toml":
        return tomli_w.dumps(doc).encode()
    return json.dumps(doc).encode()  # NaN and Infinity as Python writes them: the reader must refuse them


def damaged(data: bytes, fmt: str, damage_list, changes) -> bytes:
    """``data`` reshaped (TOML, JSON) when ``changes`` are given, else damaged by ``damage_list``."""
    if changes and fmt in ("toml", "json"):
        return reshaped(data, fmt, changes)
    for kind, a, b, text, raw in damage_list:
        data = apply_damage(data, kind, a, b, text, raw, fmt)
    return data


def read_or_refuse(read, *args) -> str:
    """Run ``read(*args)``: "read" when it returns, "refused" for a one-line GraphcalError; anything else fails."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy's overflow warnings in the arithmetic of a value accepted
            read(*args)
    except GraphcalError as exc:
        message = str(exc)
        assert message and "\n" not in message and "Traceback" not in message, message
        event("refused")
        return "refused"
    event("read")
    return "read"


def _settings(n: int):
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


changes_or_none = st.none() | st.lists(reshape, min_size=1, max_size=3)


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> dict[str, Path]:
    """One good file of every kind a reader takes."""
    from graphcal.cli import main
    from graphcal.program.options import ProgramOptions, SpiralOptions
    from graphcal.program.passes import make_program

    root = tmp_path_factory.mktemp("good")
    files = {name: BUILTIN / f"{name}.toml" for name in ("irb140", "iiwa14", "panda")}
    files["urdf"] = URDF / "panda.urdf"
    files["experiment.toml"] = BUNDLED / "experiment.toml"
    files["poses.csv"] = BUNDLED / "poses.csv"
    program = make_program("irb140", (0.35, -0.3, 0.2), 0.25, ProgramOptions(spiral=SpiralOptions(spacing=0.1)))
    files["program"] = program.write_csv(root / "p.csv")
    head = program.rapid().splitlines(keepends=True)
    keep = [line for line in head if "jointtarget jt" not in line and "MoveAbsJ" not in line]
    targets = [line for line in head if "jointtarget jt" in line][:3]
    moves = [line for line in head if "MoveAbsJ" in line][:3]
    robtarget = ("    PERS robtarget rt0:=[[450.0,0.0,400.0],[0.0,0.0,1.0,0.0],[0,0,0,0],"
                 "[9E9,9E9,9E9,9E9,9E9,9E9]];\n")
    module = keep[:1] + targets + [robtarget] + keep[1:]
    at = next(i for i, line in enumerate(module) if "PROC main" in line) + 1
    (root / "p.mod").write_text("".join(module[:at] + moves + module[at:]))
    files["rapid"] = root / "p.mod"
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(30, 3))
    directions[:, 2] = np.abs(directions[:, 2])
    points = (0.4, 0.1, 0.3) + 0.25 * directions / np.linalg.norm(directions, axis=1)[:, None]
    np.savetxt(root / "tracker.csv", points + rng.normal(0, 2e-5, points.shape), delimiter=",", header="px,py,pz",
               comments="")
    files["tracker"] = root / "tracker.csv"
    from .test_base_frame import _tracker_points, _write_tracker

    _write_tracker(root / "base_tracker.csv", *_tracker_points(1, 30)[2:])  # with the joint readings
    files["base_tracker"] = root / "base_tracker.csv"
    files["sockets"] = SOCKETS / "high" / "hole_0.csv"
    assert main(["simulate", str(root / "ds"), "--poses", "60", "--seed", "2"]) == 0
    assert main(["solve", str(root / "ds"), "--json", str(root / "r.json")]) == 0
    assert main(["simulate-verification", str(root / "m.csv"), "--truth", str(root / "ds"), "--poses", "12"]) == 0
    files["result"], files["verification"] = root / "r.json", root / "m.csv"
    (root / "cell.toml").write_text(CELL)
    files["cell"] = root / "cell.toml"
    return files


#: a cell file with every part (docs/cell.md)
CELL = """floor = 0.0
margin = 0.001

[stand]
radius = 0.03

[rod]
radius = 0.008

[ball]
radius = 0.0125

[tool]
radius = 0.02

[[box]]
name = "table"
min = [0.3, -0.6, 0.0]
max = [0.9, -0.3, 0.4]

[[cylinder]]
name = "pillar"
centre = [-0.4, 0.4]
radius = 0.1
z = [0.0, 2.0]
"""


def _case(tmp_path_factory, good, name, damage_list, changes, fmt) -> Path:
    """A damaged copy of ``good[name]`` in a new directory (its name kept)."""
    case = tmp_path_factory.mktemp("case")
    path = case / good[name].name
    path.write_bytes(damaged(good[name].read_bytes(), fmt, damage_list, changes))
    return path


# ------------------------------------------------------------------ robot files
def _use_robot(path: Path, **links) -> None:
    from graphcal.robot.files import load_robot
    from graphcal.robot.geometry import default_setup
    from graphcal.robot.kinematics import tool_positions

    model = load_robot(str(path), **links)
    mid, _ = model.sampling_range()
    tool_positions(model, np.asarray(mid)[None])
    default_setup(model)


@_settings(300)
@given(robot=st.sampled_from(["irb140", "iiwa14", "panda"]), damage_list=damages, changes=changes_or_none)
def test_fuzz_robot_toml(tmp_path_factory, good, robot, damage_list, changes):
    read_or_refuse(_use_robot, _case(tmp_path_factory, good, robot, damage_list, changes, "toml"))


@_settings(200)
@given(damage_list=damages)
def test_fuzz_urdf(tmp_path_factory, good, damage_list):
    path = _case(tmp_path_factory, good, "urdf", damage_list, None, "xml")
    read_or_refuse(lambda p: _use_robot(p, tip="panda_link8"), path)


# ------------------------------------------------------------------ datasets
@_settings(300)
@given(target=st.sampled_from(["experiment.toml", "poses.csv"]), damage_list=damages, changes=changes_or_none)
def test_fuzz_dataset(tmp_path_factory, good, target, damage_list, changes):
    from graphcal.data.dataset import load_dataset

    case = tmp_path_factory.mktemp("ds")
    for name in ("experiment.toml", "poses.csv"):
        shutil.copyfile(good[name], case / name)
    fmt = "toml" if target.endswith(".toml") else "csv"
    (case / target).write_bytes(damaged(good[target].read_bytes(), fmt, damage_list, changes))
    read_or_refuse(load_dataset, case)


# ------------------------------------------------------------------ programs
@_settings(300)
@given(damage_list=damages)
def test_fuzz_program_csv(tmp_path_factory, good, damage_list):
    from graphcal.program.program import load_program

    read_or_refuse(lambda p: load_program(p).report(),
                   _case(tmp_path_factory, good, "program", damage_list, None, "csv"))


@_settings(150)
@given(damage_list=damages)
def test_fuzz_rapid(tmp_path_factory, good, damage_list):
    from graphcal.estimation.result import CalibrationResult
    from graphcal.program.compensate import compensate

    path = _case(tmp_path_factory, good, "rapid", damage_list, None, "rapid")
    read_or_refuse(lambda p: compensate(p, CalibrationResult.read(good["result"])).report(), path)


# ------------------------------------------------------------------ measurements and results
@_settings(300)
@given(check=st.sampled_from(["rod", "fixed"]), damage_list=damages)
def test_fuzz_tracker_csv(tmp_path_factory, good, check, damage_list):
    from graphcal.verification.constancy import fixed_point, rod_constancy

    path = _case(tmp_path_factory, good, "tracker", damage_list, None, "csv")
    read_or_refuse(lambda p: (rod_constancy if check == "rod" else fixed_point)(p).report(), path)


@_settings(300)
@given(damage_list=damages)
def test_fuzz_base_frame_tracker_csv(tmp_path_factory, good, damage_list):
    from graphcal.robot.files import load_robot
    from graphcal.verification.base_frame import measure_base_frame

    path = _case(tmp_path_factory, good, "base_tracker", damage_list, None, "csv")
    read_or_refuse(lambda p: measure_base_frame(p, load_robot("irb140")).report(), path)


@_settings(300)
@given(damage_list=damages)
def test_fuzz_socket_csv(tmp_path_factory, good, damage_list):
    from graphcal.data.sockets import read_joint_csv

    read_or_refuse(read_joint_csv, _case(tmp_path_factory, good, "sockets", damage_list, None, "csv"), 7)


@_settings(200)
@given(damage_list=damages, changes=changes_or_none)
def test_fuzz_result_json(tmp_path_factory, good, damage_list, changes):
    from graphcal.data.export import robot_toml
    from graphcal.estimation.result import CalibrationResult

    path = _case(tmp_path_factory, good, "result", damage_list, changes, "json")
    read_or_refuse(lambda p: robot_toml(CalibrationResult.read(p)), path)


@_settings(200)
@given(damage_list=damages, changes=changes_or_none)
def test_fuzz_result_json_read_back(tmp_path_factory, good, damage_list, changes):
    """CalibrationResult.read (its solution block, the nominal model in it) reads or refuses in one line; what it
    reads reports."""
    from graphcal.estimation.result import CalibrationResult

    path = _case(tmp_path_factory, good, "result", damage_list, changes, "json")
    read_or_refuse(lambda p: CalibrationResult.read(p).report(), path)


@_settings(300)
@given(changes=st.lists(reshape, min_size=1, max_size=3))
def test_fuzz_result_solution_block(tmp_path_factory, good, changes):
    """A value of another shape anywhere in the solution block: read and reported (text and Markdown), or
    refused in one line."""
    from graphcal.estimation.result import CalibrationResult

    doc = json.loads(good["result"].read_text())
    doc["solution"] = json.loads(reshaped(json.dumps(doc["solution"]).encode(), "json", changes))
    path = tmp_path_factory.mktemp("case") / "r.json"
    path.write_text(json.dumps(doc))

    def read(p):
        result = CalibrationResult.read(p)
        result.report(), result.report(fmt="markdown"), result._repr_html_()

    read_or_refuse(read, path)


@_settings(200)
@given(damage_list=damages)
def test_fuzz_verification_csv(tmp_path_factory, good, damage_list):
    from graphcal.estimation.result import CalibrationResult
    from graphcal.verification.data import load_models, load_verification
    from graphcal.verification.verify import verify

    models = load_models(CalibrationResult.read(good["result"]))
    path = _case(tmp_path_factory, good, "verification", damage_list, None, "csv")
    read_or_refuse(lambda p: verify(models, load_verification(p)).report(), path)


@_settings(150)
@given(damage_list=damages, changes=changes_or_none)
def test_fuzz_truth_json(tmp_path_factory, good, damage_list, changes):
    from graphcal.simulation.verification import VerificationSpec, load_truth, simulate_verification

    case = tmp_path_factory.mktemp("truth")
    shutil.copytree(good["result"].parent / "ds", case / "ds")
    truth = case / "ds" / "truth.json"
    truth.write_bytes(damaged(truth.read_bytes(), "json", damage_list, changes))
    read_or_refuse(lambda d: simulate_verification(load_truth(d), VerificationSpec(n_poses=8)), case / "ds")


# ------------------------------------------------------------------ cells
@_settings(300)
@given(damage_list=damages, changes=changes_or_none)
def test_fuzz_cell_toml(tmp_path_factory, good, damage_list, changes):
    from graphcal.cell.check import check_setup
    from graphcal.cell.description import load_cell

    read_or_refuse(lambda p: check_setup(load_cell(p), (0.35, -0.3, 0.2), 0.25),
                   _case(tmp_path_factory, good, "cell", damage_list, changes, "toml"))
