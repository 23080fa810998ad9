"""A calibration result's file form reads back: from_json(to_json()) reports as the result did; old files load."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from graphcal.data.dataset import load_dataset
from graphcal.errors import GraphcalError
from graphcal.estimation.evaluate import with_poses
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.result import CalibrationResult
from graphcal.estimation.result_json import RESULT_FORMAT
from graphcal.estimation.solve import solve
from graphcal.simulation.shadow import SimulationSpec, simulate

DATA = Path(__file__).parent / "data"
#: A result JSON written by graphcal solve --json before result_format existed, and its text report.
V1 = DATA / "result_v1_irb140_table52.json"
V1_REPORT = DATA / "result_v1_irb140_table52.txt"
#: The text-report lines a format-1 file cannot reproduce: it did not record these facts.
V1_UNRECORDED = ("iterations ", "final step ", "covariance ")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Results of different shapes: the bundled dataset, a refit without outliers with a free rod, estimated
    spring constants, a URDF chain on sockets (its seating error estimated)."""
    out = {"bundled": solve(load_dataset("irb140_table52"))}
    tmp = tmp_path_factory.mktemp("results")
    sim = simulate(SimulationSpec(robot="irb140", n_poses=150, seed=4, rod_length_known=False,
                                  fixtures=((0.35, -0.3, 0.2), (0.35, 0.3, 0.2)), distance_sigma=1e-5))
    ds = load_dataset(sim.write(tmp / "two"))
    out["refit"] = solve(ds, SolveOptions(noise_scale=1.0), refit_outliers=True)
    grav = simulate(SimulationSpec(robot="irb140", n_poses=120, seed=5, gravity=True, torque_noise=0.0))
    out["compliance"] = solve(load_dataset(grav.write(tmp / "grav")), SolveOptions(compliance=("spring2",)))
    out["grav_dir"] = tmp / "grav"
    urdf = simulate(SimulationSpec(robot=str(DATA / "mukca" / "urdf" / "iiwa14.urdf"), tip="ball_link", n_poses=150,
                                   seed=2, fixture_kind="socket", fixtures=((0.5, 0.1, 0.4), (0.45, -0.2, 0.5)),
                                   rod_length=0.15))
    out["urdf_socket"] = solve(load_dataset(urdf.write(tmp / "urdf")))
    return out


def _same(a, b, name: str) -> None:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)
    elif isinstance(a, (float, tuple)):  # NaN equals NaN here, also inside a tuple
        assert type(a) is type(b), name
        np.testing.assert_equal(a, b, err_msg=name)
    else:
        assert a == b, name


@pytest.mark.parametrize("kind", ["bundled", "refit", "compliance", "urdf_socket"])
def test_from_json_of_to_json_is_the_result(results, kind):
    r = results[kind]
    back = CalibrationResult.from_json(json.loads(r.json_text()))
    for f in fields(CalibrationResult):
        if f.name == "rank":
            for g in ("names", "singular_values", "rank", "tolerance", "condition_number", "zero_columns",
                      "groups", "directions"):
                _same(getattr(r.rank, g), getattr(back.rank, g), f"rank.{g}")
        elif f.name in ("fixture_guess", "descriptions", "spring_nominal", "spring_prior_sigma", "prior_sigma"):
            assert dict(getattr(back, f.name)) == dict(getattr(r, f.name)), f.name
        elif f.name == "diagnostics":  # dataclasses of numbers, a NaN std among them: compared as written
            assert back.diagnostics.to_json() == r.diagnostics.to_json()
        elif f.name == "nominal_spec":  # how the reading named the nominal: a robot path is located, made absolute
            located = Path(r.dataset_path) / r.nominal_spec
            assert back.nominal_spec == (str(located.resolve()) if located.is_file() else r.nominal_spec)
        else:
            _same(getattr(r, f.name), getattr(back, f.name), f.name)
    assert back.report() == r.report()
    assert back.report(fmt="markdown") == r.report(fmt="markdown")
    assert back.table().equals(r.table())
    assert back.outlier_list == r.outlier_list
    assert back.json_text() == r.json_text()
    assert back._repr_html_() == r._repr_html_()


def test_the_round_trip_covers_refits_springs_a_free_rod_and_a_urdf_socket_result(results):
    assert results["refit"].refit and results["refit"].layout.rod_free
    assert results["urdf_socket"].nominal.is_urdf and results["urdf_socket"].seating is not None
    assert results["compliance"].layout.compliance == ("spring2",)
    assert json.loads(results["bundled"].json_text())["result_format"] == RESULT_FORMAT


def test_a_result_file_of_format_1_still_loads():
    data = json.loads(V1.read_text())
    assert "result_format" not in data and "solution" not in data
    old = CalibrationResult.read(V1)
    assert not old.has_poses and old.n_poses == data["n_poses"] and old.residual_rms == data["residual_rms"]
    table = old.table()
    for name, entry in data["parameters"].items():
        assert table.loc[name, "estimate"] == entry["estimate"] and bool(table.loc[name, "fixed"]) == entry["fixed"]
    ref = results_report = with_poses(old, load_dataset("irb140_table52")).report().splitlines()
    # the built-in robot file has declared Hayati's beta2 since the file was written: the file does not
    # list it, so it was held at nominal; its row and its place in the fixed list are all that is new
    assert "    beta2:                   0 rad  (fixed)" in ref
    assert old.layout.fixed[-1] == "beta2" and "beta2" not in data["parameters"]
    # the generalisation line came after the format-1 report was written
    ref = results_report = [line.replace(", beta2", "") for line in ref
                            if not line.startswith("    beta2:") and not line.strip().startswith("generalisation ")]
    expected = V1_REPORT.read_text().splitlines()
    assert len(ref) == len(expected)
    differ = [e.strip() for e, g in zip(expected, results_report, strict=True) if e != g]
    assert len(differ) == len(V1_UNRECORDED) and all(d.startswith(V1_UNRECORDED) for d in differ), differ


def test_a_newer_result_format_is_refused_in_one_line(results, tmp_path):
    data = json.loads(results["bundled"].json_text())
    data["result_format"] = RESULT_FORMAT + 1
    path = tmp_path / "new.json"
    path.write_text(json.dumps(data))
    with pytest.raises(GraphcalError, match="newer than this graphcal reads"):
        CalibrationResult.read(path)


def _imported(tmp_path: Path, *argv: str) -> str:
    """The ``-X importtime`` log of ``python -m graphcal ARGV`` (which must succeed)."""
    run = subprocess.run([sys.executable, "-X", "importtime", "-m", "graphcal", *argv], capture_output=True,
                         text=True, cwd=tmp_path, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    return run.stderr


def test_report_of_a_result_file_does_not_solve(results, tmp_path):
    path = results["bundled"].write_json(tmp_path / "r.json")
    log = _imported(tmp_path, "report", str(path), "--markdown", str(tmp_path / "r.md"))
    modules = {line.rsplit("|", 1)[-1].strip() for line in log.splitlines() if line.startswith("import time:")}
    assert "graphcal.studies.linearised" in modules  # the log lists graphcal's modules
    assert "graphcal.estimation.solve" not in modules and "graphcal.estimation.lm" not in modules
    again = _imported(tmp_path, "report", str(path), "--resolve")
    assert "graphcal.estimation.solve" in again  # the reproducibility check does solve


def test_solve_report_is_the_markdown_of_graphcal_report(tmp_path, capsys):
    from graphcal.cli import main

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    assert main(["solve", "irb140_table52", "--json", str(tmp_path / "r.json"),
                 "--report", str(tmp_path / "a" / "out.md")]) == 0
    assert main(["report", str(tmp_path / "r.json"), "--markdown", str(tmp_path / "b" / "out.md")]) == 0
    capsys.readouterr()
    a = {p.name: p.read_bytes() for p in (tmp_path / "a").iterdir()}
    b = {p.name: p.read_bytes() for p in (tmp_path / "b").iterdir()}
    assert sorted(a) == ["out.md", "out_correlation.png", "out_residual_histogram.png", "out_residual_index.png",
                         "out_sphere.png"]
    assert a == b
    assert "## Identifiability" in a["out.md"].decode()


def test_the_report_of_a_solve_with_spring_constants(results, tmp_path, capsys):
    """The identifiability section analyses the geometry: the poses it linearises at carry no torques."""
    from graphcal.cli import main

    md = tmp_path / "r.md"
    assert main(["solve", str(results["grav_dir"]), "--compliance", "spring2", "--report", str(md)]) == 0
    capsys.readouterr()
    assert "## Identifiability" in md.read_text() and "spring2" in md.read_text()


# ------------------------------------------------------------ every other result with a file form
def _reads_back(result) -> None:
    """``type(result).from_json`` of its JSON text reports, tables and writes as ``result`` does."""
    back = type(result).from_json(json.loads(result.json_text()))
    assert back.json_text() == result.json_text()
    assert back.report() == result.report()
    assert back.table().equals(result.table())


def test_studies_read_back(results):
    import graphcal
    from graphcal.studies.identifiability import dataset_identifiability
    from graphcal.studies.planning import predict
    from graphcal.studies.sensitivity import sensitivity

    ds = load_dataset("irb140_table52")
    _reads_back(dataset_identifiability(ds))
    _reads_back(dataset_identifiability(ds, at="solution", result=results["bundled"]))
    _reads_back(sensitivity(ds, "d1", error=0.01))
    _reads_back(predict(graphcal.make_program("irb140", (0.35, -0.3, 0.2), 0.25), noise=1e-4))


def test_verification_and_tracker_checks_read_back(tmp_path):
    from graphcal.simulation.verification import VerificationSpec, load_truth, simulate_verification
    from graphcal.verification.constancy import fixed_point, rod_constancy
    from graphcal.verification.data import load_models, load_verification
    from graphcal.verification.verify import verify

    sim = simulate(SimulationSpec(robot="irb140", n_poses=200, seed=3))
    ds_dir = sim.write(tmp_path / "ds")
    json_path = solve(load_dataset(ds_dir)).write_json(tmp_path / "r.json")
    vsim = simulate_verification(load_truth(ds_dir), VerificationSpec(path="random", n_poses=12, repeats=3, seed=8))
    csv_path, _ = vsim.write(tmp_path / "v.csv")
    _reads_back(verify(load_models(CalibrationResult.read(json_path)), load_verification(csv_path)))
    rng = np.random.default_rng(2)
    direction = rng.normal(size=(300, 3))
    points = np.array([0.4, 0.0, 0.2]) + 0.25 * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    _reads_back(rod_constancy(points + rng.normal(0.0, 5e-6, points.shape)))
    _reads_back(fixed_point(np.array([0.45, 0.1, 0.15]) + rng.normal(0.0, 15e-6, (100, 3))))


def test_a_friction_fit_reads_back(tmp_path):
    from graphcal.dynamics.friction import fit_friction
    from graphcal.simulation.dynamics import DEFAULT_FRICTION, simulate_friction

    samples = simulate_friction(DEFAULT_FRICTION, np.random.default_rng(1))
    _reads_back(fit_friction(samples))
    _reads_back(fit_friction(samples.write(tmp_path / "friction.csv")))


def test_a_cross_validation_reads_back(tmp_path):
    from graphcal.data.sockets import import_sockets
    from graphcal.studies.crossval import crossval, fixture_groups, restrict

    ds = load_dataset(import_sockets(DATA / "mukca" / "panda_2", tmp_path / "panda"))
    groups = fixture_groups(ds)
    two = restrict(ds, groups["mid_left"] + groups["mid_right"] + groups["high"])
    _reads_back(crossval(two, (1,), SolveOptions(noise="isotropic", isotropic_sigma=3e-4, robust="cauchy")))


def test_report_of_a_result_whose_dataset_is_gone_is_one_line(tmp_path, capsys):
    import shutil

    from graphcal.data.dataset import resolve_dataset

    from .helpers import one_line_error

    ds_dir = Path(shutil.copytree(resolve_dataset("irb140_table52"), tmp_path / "ds"))
    path = solve(load_dataset(ds_dir)).write_json(tmp_path / "r.json")
    shutil.rmtree(ds_dir)
    one_line_error(capsys, ["report", path, "--html", tmp_path / "r.html"], str(path), "cannot load its dataset")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]
    assert CalibrationResult.read(path).report().startswith("[[Calibration]]")  # the file alone still reads


def test_reading_and_reporting_a_result_file_loads_no_solver(results, tmp_path):
    """CalibrationResult.read and its text report need neither GTSAM nor pandas nor matplotlib."""
    path = results["bundled"].write_json(tmp_path / "r.json")
    probe = ("import sys\nfrom graphcal.estimation.result import CalibrationResult\n"
             f"assert CalibrationResult.read({str(path)!r}).report().startswith('[[Calibration]]')\n"
             "print(sorted(m for m in ('gtsam', 'factors', 'pandas', 'matplotlib') if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == "[]"


@pytest.mark.parametrize("edit, needle", [
    (lambda poses: poses["rows"].pop(), "differ in length"),
    (lambda poses: poses["rows"].__setitem__(0, 99999), "row 99999 on fixture 0: the dataset has no such row"),
])
def test_a_result_whose_poses_do_not_match_is_one_line(results, tmp_path, capsys, edit, needle):
    from .helpers import one_line_error

    data = json.loads(results["bundled"].json_text())
    edit(data["solution"]["poses"])
    path = tmp_path / "r.json"
    path.write_text(json.dumps(data))
    one_line_error(capsys, ["report", path, "--markdown", tmp_path / "r.md"], str(path), needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_a_format_1_file_reports_and_reproduces(tmp_path, capsys):
    from graphcal.cli import main

    assert main(["report", str(V1), "--resolve", "--markdown", str(tmp_path / "r.md")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("[[Reproducibility]]") and "[[Calibration]]" in out
    assert "## Residuals" in (tmp_path / "r.md").read_text()  # its per-pose residuals evaluated on the dataset


def test_export_verify_and_compensate_read_a_format_1_file(tmp_path, capsys):
    """The three commands that take a result read it as ``CalibrationResult.read``: an old file (no solution
    block) exports the numbers it records, and verifies and compensates as the same result written today."""
    from graphcal.cli import main

    data = json.loads(V1.read_text())
    assert main(["export", str(V1), "--changes", str(tmp_path / "v1.txt"), "--toml", str(tmp_path / "v1.toml")]) == 0
    changes = (tmp_path / "v1.txt").read_text()
    assert (f"result {V1}, dataset irb140_table52, {data['n_poses']} poses, residual rms "
            f"{data['residual_rms'] * 1e6:.1f} um, status converged") in changes
    a1 = data["parameters"]["a1"]
    assert f"{(a1['estimate'] - a1['nominal']) * 1e6:+.3f} um" in changes and f"{a1['stddev'] * 1e6:.3f}" in changes
    toml = (tmp_path / "v1.toml").read_text()
    assert f"residual_rms = {data['residual_rms']!r}" in toml and 'nominal_robot = "irb140"' in toml
    # the same result in today's format: the same verification and the same compensated program
    new = tmp_path / "v2.json"
    CalibrationResult.read(V1).write_json(new)
    assert "solution" in json.loads(new.read_text()) and "solution" not in data
    truth = Path(load_dataset("irb140_table52").path)
    assert main(["simulate-verification", str(tmp_path / "m.csv"), "--truth", str(truth), "--poses", "12"]) == 0
    assert main(["program", "--robot", "irb140", "--poses", "40", "--csv", str(tmp_path / "p.csv")]) == 0
    for name, result in (("v1", V1), ("v2", new)):
        assert main(["verify", str(result), str(tmp_path / "m.csv"),
                     "--json", str(tmp_path / f"verify_{name}.json")]) == 0
        assert main(["compensate", str(tmp_path / "p.csv"), str(result), str(tmp_path / f"comp_{name}.csv")]) == 0
    capsys.readouterr()
    verified = [json.loads((tmp_path / f"verify_{n}.json").read_text()) for n in ("v1", "v2")]
    for v in verified:
        v.pop("provenance")
        v.pop("source", None)
    assert verified[0] == verified[1]
    body = [(tmp_path / f"comp_{n}.csv").read_text().splitlines()[2:] for n in ("v1", "v2")]
    assert body[0] == body[1] and len(body[0]) > 10


def test_the_library_takes_the_result_itself():
    """``load_models`` and ``compensate`` take a read result; a path to a result JSON is refused with a line
    naming ``CalibrationResult.read``."""
    from graphcal.program.compensate import compensate
    from graphcal.program.options import ProgramError
    from graphcal.verification.data import load_models

    old = CalibrationResult.read(V1)
    models = load_models(old)
    assert models.kind == "result" and models.source == str(V1) and models.nominal.name == "irb140"
    assert models.calibrated.a[0] == pytest.approx(json.loads(V1.read_text())["parameters"]["a1"]["estimate"])
    with pytest.raises(GraphcalError, match="CalibrationResult.read"):
        load_models(str(V1))
    with pytest.raises(GraphcalError, match="nominal"):
        load_models(old, nominal="irb140")
    in_memory = CalibrationResult.from_json(json.loads(V1.read_text()))
    assert in_memory.source == "" and load_models(in_memory).source == "the calibration of irb140_table52 in memory"
    with pytest.raises(ProgramError, match="CalibrationResult.read"):
        compensate("p.csv", str(V1))
