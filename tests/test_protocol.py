"""Every result object speaks one protocol: report() -> str, table() -> DataFrame, _repr_html_(), JSON where it has a
file form."""

from __future__ import annotations

import importlib
import inspect
import json
import pkgutil

import pandas as pd
import pytest

import graphcal
from graphcal.protocol import Reportable
from graphcal.simulation.shadow import SimulationSpec, simulate
from graphcal.studies.dynamics_comparison import dynamics_comparison
from graphcal.studies.sensitivity import sensitivity

#: Classes with a report() that are results (everything in graphcal that has one).
RESULT_CLASSES = {"CalibrationResult", "Identifiability", "Sensitivity", "DynamicsComparison", "CrossValidation",
                  "Table42", "Verification", "Program", "ClampingResult", "FrictionResult", "FleetReport",
                  "BatchResult", "Prediction", "SetupSearch", "RodConstancy", "FixedPoint", "Compensation",
                  "CollisionCheck", "BaseFrame", "ComplianceComparison", "StationProgram"}


def _classes_with_report():
    found = {}
    for info in pkgutil.walk_packages(graphcal.__path__, "graphcal."):
        if info.name.startswith(("graphcal.cli", "graphcal.bundled")) or info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if (inspect.isclass(obj) and obj.__module__ == module.__name__ and obj is not Reportable
                    and callable(vars(obj).get("report"))):
                found[name] = obj
    return found


#: Results with a file form that does not read back (none: a class that writes JSON reads it back).
NOT_READ_BACK: set[str] = set()


def test_every_result_with_a_file_form_reads_back():
    """A class that writes JSON (its own to_json) has its own from_json (tests/test_result_file.py checks each)."""
    found = _classes_with_report()
    writes = {name for name, cls in found.items() if "to_json" in vars(cls)}
    reads = {name for name, cls in found.items() if "from_json" in vars(cls)}
    assert writes - reads == NOT_READ_BACK
    assert reads <= writes
    assert {"CalibrationResult", "Identifiability", "Sensitivity", "Prediction", "Verification", "RodConstancy",
            "FixedPoint", "Compensation", "SetupSearch"} <= reads


def test_every_class_with_a_report_is_a_reportable_result():
    found = _classes_with_report()
    assert set(found) == RESULT_CLASSES
    for name, cls in found.items():
        assert issubclass(cls, Reportable), name
        assert callable(getattr(cls, "table")) and not isinstance(inspect.getattr_static(cls, "table"), property), name


@pytest.fixture(scope="module")
def gravity_dataset(tmp_path_factory):
    sim = simulate(SimulationSpec(robot="irb140", n_poses=120, seed=5, gravity=True, torque_noise=0.0))
    return graphcal.load_dataset(sim.write(tmp_path_factory.mktemp("protocol") / "ds"))


def _check(result, tmp_path, has_json: bool) -> None:
    text = result.report()
    assert isinstance(text, str) and text.strip()
    table = result.table()
    assert isinstance(table, pd.DataFrame) and len(table) > 0
    page = result._repr_html_()
    assert "<table" in page
    if has_json:
        path = result.write_json(tmp_path / f"{type(result).__name__}.json")
        written = json.loads(path.read_text())
        assert written.pop("provenance")["command"] is None  # the library, not the command line, wrote it
        assert written == json.loads(json.dumps(result.to_json()))
        if "from_json" in vars(type(result)):
            assert type(result).from_json(written).report() == text


def test_calibration_identifiability_sensitivity_comparison(gravity_dataset, tmp_path):
    result = graphcal.solve(gravity_dataset)
    _check(result, tmp_path, has_json=True)
    assert set(result.table().columns) >= {"nominal", "estimate", "stddev", "fixed"}
    ident = graphcal.identifiability(gravity_dataset)
    _check(ident, tmp_path, has_json=True)
    assert ident.table()["identifiable"].sum() == len(ident.identifiable)
    sens = sensitivity(gravity_dataset, "d1", error=0.01)
    _check(sens, tmp_path, has_json=True)
    assert sens.table().loc["d1", "mark"] == "e"
    comparison = dynamics_comparison(gravity_dataset)
    _check(comparison, tmp_path, has_json=False)


def test_a_prediction_speaks_the_protocol(tmp_path):
    program = graphcal.make_program("irb140", (0.35, -0.3, 0.2), 0.25)
    prediction = graphcal.predict(program, noise=1e-4)
    _check(prediction, tmp_path, has_json=True)
    assert set(prediction.table().columns) == {"std", "unit", "std_um_or_mrad"}
    found = graphcal.search_setup("irb140", ((0.25, -0.35, 0.2), (0.25, -0.3, 0.2)), 0.25, 200, steps=2,
                                  turns=(0.0,), refine=0)
    _check(found, tmp_path, has_json=True)
    back = type(found).from_json(json.loads(found.json_text()))  # its programs and checks too
    assert back.json_text() == found.json_text() and [p.csv() for p in back.programs] == [
        p.csv() for p in found.programs] and back.clean == found.clean


def test_a_collision_check_speaks_the_protocol(tmp_path):
    from graphcal.cell.description import load_cell
    from graphcal.cli import main
    from graphcal.program.collision import check_program
    from graphcal.program.program import load_program

    csv = tmp_path / "p.csv"
    assert main(["program", "--pattern", "spirals", "--robot", "irb140", "--fixture", "0.35,-0.3,0.2",
                              "--rod-length", "0.25", "--record-all", "--wrist", "one", "--csv", str(csv)]) == 0
    program = load_program(csv)
    check = check_program(program, load_cell(None), program.model())
    _check(check, tmp_path, has_json=False)
    closest = check.table().query("kind == 'closest'")
    assert len(closest) == program.n_passes and closest["distance_m"].min() == check.clearance
