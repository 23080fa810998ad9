"""The file form of a :class:`~graphcal.estimation.result.CalibrationResult`: writing it, reading it back.

:func:`result_to_json` writes the contract of ``docs/dataset-format.md``;
from ``result_format`` 2 on it ends with a ``solution`` block holding what
the contract's summary leaves out (the estimated names in covariance order,
the start values, the full covariance, every pose's residual and sigma, the
layout, the rank analysis, the set-up's descriptions, the nominal model).
:func:`result_fields` is its inverse: the keyword arguments that rebuild the
result, so that ``CalibrationResult.from_json(r.to_json())`` reports, tables
and writes exactly as ``r`` does.

A file without ``result_format`` (written before the ``solution`` block
existed) still loads: estimates, std, correlations, options, status and the
fixed set come from its summary, the start values are the nominal ones, and
it holds no per-pose residuals (:attr:`CalibrationResult.has_poses` False;
:func:`graphcal.estimation.evaluate.with_poses` computes them from the
dataset at the recorded estimates, without solving).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from dataclasses import fields as dc_fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from graphcal.data.export import nominal_and_calibrated
from graphcal.data.results import read_result_json
from graphcal.errors import GraphcalError, ModelError
from graphcal.estimation.diagnostics import Diagnostics, Held, Tied
from graphcal.estimation.heldout import HeldOutPrediction
from graphcal.estimation.layout import Layout, fixture_names
from graphcal.estimation.options import OUTLIER_THRESHOLD, SolveOptions, options_from_json, options_to_json
from graphcal.estimation.outliers import threshold
from graphcal.estimation.rank import RankAnalysis
from graphcal.estimation.result_schema import check_solution
from graphcal.io import json_number
from graphcal.robot.files import robot_from_dict
from graphcal.robot.positioner import positioner_from_dict

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.estimation.result import CalibrationResult

#: The version of the result file :func:`result_to_json` writes; files without ``result_format`` are version 1.
RESULT_FORMAT = 4

#: Description keys the version-1 summary records (key in ``descriptions`` -> where in the JSON).
_V1_DESCRIPTIONS = (("fixed", "fixed_parameters_enforced_as"), ("robust", "robust"), ("scale", "scale_fixed_by"))


def _numbers(values: Any) -> list[float | None]:
    return [json_number(v) for v in np.asarray(values, dtype=float).ravel()]


def _array(values: Any, dtype: type = float) -> np.ndarray:
    """A JSON list back as an array; null (a NaN or infinity written as JSON null) becomes NaN."""
    if dtype is float:
        return np.array([math.nan if v is None else v for v in values], dtype=float)
    return np.asarray(values, dtype=dtype)


def _finite_dict(model_dict: Any) -> bool:
    """Whether the nominal model's plain data holds only finite numbers (strict JSON can hold it)."""
    if isinstance(model_dict, Mapping):
        return all(_finite_dict(v) for v in model_dict.values())
    if isinstance(model_dict, (list, tuple)):
        return all(_finite_dict(v) for v in model_dict)
    return not isinstance(model_dict, float) or math.isfinite(model_dict)


def _solution(r: CalibrationResult) -> dict[str, Any]:
    """The ``solution`` block: everything the summary above it leaves out, in full."""
    rank = r.rank
    nominal = r.nominal.to_dict()
    return {
        "names": list(r.names),
        "estimates": _numbers(r.estimates),
        "initial": _numbers(r.initial),
        "covariance": [_numbers(row) for row in np.atleast_2d(r.covariance)] if r.covariance.size else [],
        "layout": {"free": list(r.layout.free), "fixed": list(r.layout.fixed),
                   "fixture_ids": [int(f) for f in r.layout.fixture_ids], "rod_free": bool(r.layout.rod_free),
                   "compliance": list(r.layout.compliance),
                   **({"positioner": list(r.layout.positioner)} if r.layout.positioner else {})},
        "rod_length_nominal": r.rod_length_nominal,
        "poses": {
            "rows": [int(v) for v in r.rows], "fixture": [int(v) for v in r.fixture_id],
            "residual": _numbers(r.residuals), "sigma": _numbers(r.sigmas),
            "z": None if r.pose_z is None else _numbers(r.pose_z),
            "dim": None if r.pose_dims is None else [int(v) for v in r.pose_dims],
        },
        "final_step": json_number(r.final_step),
        "refit": bool(r.refit),
        "rank": None if rank is None else {
            "names": list(rank.names), "singular_values": _numbers(rank.singular_values), "rank": int(rank.rank),
            "tolerance": rank.tolerance, "condition_number": json_number(rank.condition_number),
            "zero_columns": list(rank.zero_columns), "groups": [list(g) for g in rank.groups],
            "directions": [{k: json_number(v) for k, v in d.items()} for d in rank.directions],
        },
        "descriptions": dict(r.descriptions),
        "spring_nominal": dict(r.spring_nominal),
        "spring_prior_sigma": dict(r.spring_prior_sigma),
        "prior_sigma": {k: json_number(v) for k, v in r.prior_sigma.items()},
        "weak_prior_names": list(r.weak_prior_names),
        # [sigma m, its std m (null when not finite), whether it was estimated]
        "seating": None if r.seating is None else [r.seating[0], json_number(r.seating[1]), r.seating[1] is not None],
        "nominal_model": nominal if _finite_dict(nominal) else None,
        "options": _plain(asdict(r.options)),
    }


def _plain(value: Any) -> Any:
    """Tuples as lists (JSON data)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _tuples(value: Any) -> Any:
    """Lists as tuples (the frozen options' fields)."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def _options(data: Mapping[str, Any], solution: Mapping[str, Any]) -> SolveOptions:
    """The options as the solve was given them (the ``solution`` block), else as the summary records them."""
    given = solution.get("options")
    if isinstance(given, Mapping):
        names = {f.name for f in dc_fields(SolveOptions)}
        return SolveOptions(**{k: _tuples(v) for k, v in given.items() if k in names})
    return options_from_json(data["options"])


def result_to_json(r: CalibrationResult) -> dict[str, Any]:
    """The result in the contract of ``docs/dataset-format.md``, then ``result_format`` and ``solution``."""
    table = r.parameter_rows()
    outliers = r.outlier_list
    params = {}
    for name in r.nominal.parameter_names:
        row = table[name]
        params[name] = {"nominal": float(row["nominal"]), "estimate": float(row["estimate"]),
                        "stddev": json_number(row["stddev"]), "fixed": bool(row["fixed"])}
    fixtures = {
        str(fid): {"centre": r.fixture_centre(fid).tolist(), "stddev": [json_number(v) for v in r.fixture_stddev(fid)],
                   "guess": list(r.fixture_guess[fid])}
        for fid in r.layout.fixture_ids
    }
    out: dict[str, Any] = {"robot": r.robot_spec}
    if r.positioner is not None:  # its parameters as the robot's, the fixtures' coordinates in its last frame
        out["positioner"] = {
            "name": r.positioner.name, "fixtures": [int(f) for f in r.positioner_fixtures],
            "parameters": {n: {"nominal": float(table[n]["nominal"]), "estimate": float(table[n]["estimate"]),
                               "stddev": json_number(table[n]["stddev"]), "fixed": bool(table[n]["fixed"])}
                           for n in r.positioner.parameter_names},
            "model": r.positioner.to_dict(),
            # the identified positioner, a positioner file's tables (graphcal.robot.positioner.positioner_from_dict)
            "identified_model": r.positioner_identified.to_dict(),
        }
    if r.nominal.is_standard_six_axis and r.identified.is_standard_six_axis:  # a freed beta is in 'model' only
        out["dh"] = r.identified.dh.tolist()
        out["dh_nominal"] = r.nominal.dh.tolist()
    d = r.descriptions
    tied, held = r.diagnostics.tied, r.diagnostics.held
    out.update({
        "parameters": params,
        "rod_length": {"estimate": r.rod_length, "stddev": json_number(r.rod_length_std),
                       "fixed": not r.layout.rod_free},
        "fixtures": fixtures,
        "residual_rms": r.residual_rms,
        "iterations": r.iterations,
        "converged": r.converged,
        "identifiability": {
            "rank": r.rank.rank if r.rank else None,
            "n_params": len(r.names),
            "condition_number": json_number(r.rank.condition_number) if r.rank else None,
            "non_identifiable": list(r.non_identifiable()),
            "groups": [list(g) for g in r.rank.groups] if r.rank else [],
            "fixed": list(r.layout.fixed),
            "tied_at_nominal": tied.tie if tied else "",
            **({"fixed_from_data": d["chosen_fixed"]} if d.get("chosen_fixed") else {}),
            "identified_away_from_nominal": list(tied.identified) if tied else [],
            "held_at_nominal": list(held.names) if held else [],
            "priors": {n: {k: json_number(v) if isinstance(v, float) else v for k, v in info.items()}
                       for n, info in r.prior_shares().items()},
        },
        "model": r.identified.model_block(),
        **({"socket_seating": {"sigma": r.seating[0], "stddev": json_number(r.seating[1]),
                               "estimated": r.seating[1] is not None}} if r.seating else {}),
        "status": r.status.value,
        "message": r.message,
        "dataset": r.dataset_name,
        "dataset_path": r.dataset_path,
        "dataset_sha256": r.dataset_fingerprint,
        "options": options_to_json(r.options, r.layout.fixed),
        "n_poses": r.n_poses,
        "residual_max": r.residual_max,
        "chi2": json_number(r.chi2),
        "dof": r.dof,
        "reduced_chi2": json_number(r.reduced_chi2),
        "covariance_scaled": r.covariance_scaled,
        "covariance_scale": json_number(r.covariance_scale),
        "initial_error": json_number(r.initial_error),
        "final_error": json_number(r.final_error),
        "fixed_parameters_enforced_as": d.get("fixed", ""),
        "robust": d.get("robust", ""),
        "scale_fixed_by": d.get("scale", ""),
        "outlier_threshold": float(np.min(r.outlier_thresholds)) if r.rows.size else OUTLIER_THRESHOLD,
        "outlier_thresholds": {("sphere" if dim == 1 else "socket"): threshold(r.rows.size, int(dim))
                               for dim in np.unique(r.dims)},
        "outliers_expected_by_chance": r.outliers_expected,
        "n_outliers": len(outliers),
        "outliers": [{"row": int(o.row), "fixture": int(o.fixture), "residual": float(o.residual),
                      "sigma": float(o.sigma), "z": float(o.z)} for o in outliers],
        "excluded_rows": list(r.excluded_rows),
        "spring_constants": r.spring_constants(),
        "reduced_chi2_inliers": json_number(r.reduced_chi2_inliers),
        "correlation": {"names": list(r.names),
                        "matrix": [[json_number(v) for v in row] for row in r.correlation_matrix]},
        "diagnostics": r.diagnostics.to_json(),
        "checks": {"generalisation": r.generalisation.to_json()},
        **({"predicted_held_out": r.held_out.to_json()} if r.held_out is not None else {}),
        "result_format": RESULT_FORMAT,
        "solution": _solution(r),
    })
    return out


# ------------------------------------------------------------------ reading
def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


def _v1_layout(data: Mapping[str, Any], parameter_names: tuple[str, ...]) -> Layout:
    params = data["parameters"]
    fixed = tuple(data.get("options", {}).get("fixed") or [n for n in parameter_names if params[n].get("fixed")])
    # a parameter the file does not list (a Hayati beta its robot file declared later) was held at nominal
    fixed += tuple(n for n in parameter_names if n not in params and n not in fixed)
    return Layout(free=tuple(n for n in parameter_names if n not in fixed), fixed=fixed,
                  fixture_ids=tuple(sorted(int(f) for f in data.get("fixtures", {}))),
                  rod_free=not bool(data.get("rod_length", {}).get("fixed", True)),
                  compliance=tuple(data.get("spring_constants", {})))


def _v1_solution(data: Mapping[str, Any], layout: Layout) -> dict[str, Any]:
    """What a version-1 file's summary gives of the ``solution`` block (no poses, nominal start values)."""
    names = layout.estimated_names
    params, springs, fixtures = data["parameters"], data.get("spring_constants", {}), data.get("fixtures", {})
    est, std, init = {}, {}, {}
    for n in layout.free:
        est[n], std[n], init[n] = params[n]["estimate"], params[n].get("stddev"), params[n].get("nominal")
    for n in layout.compliance:
        est[n], std[n], init[n] = springs[n]["estimate"], springs[n].get("stddev"), springs[n].get("nominal")
    for fid in layout.fixture_ids:
        f = fixtures[str(fid)]
        for k, n in enumerate(fixture_names(fid)):
            est[n], std[n] = f["centre"][k], (f.get("stddev") or [None] * 3)[k]
            init[n] = (f.get("guess") or f["centre"])[k]
    if layout.rod_free:
        est["rod_length"], std["rod_length"] = data["rod_length"]["estimate"], data["rod_length"].get("stddev")
        init["rod_length"] = data["rod_length"]["estimate"]
    sd = np.array([_float(std[n]) for n in names])
    corr = np.eye(len(names))
    recorded = data.get("correlation") or {}
    if list(recorded.get("names") or []) == list(names):
        corr = np.array([[_float(v) for v in row] for row in recorded["matrix"]], dtype=float).reshape(len(names), -1)
    ident = data.get("identifiability") or {}
    descriptions = {key: data[where] for key, where in _V1_DESCRIPTIONS if data.get(where)}
    if ident.get("tied_at_nominal"):
        descriptions["tied_at_nominal"] = ident["tied_at_nominal"]
    if ident.get("fixed_from_data"):
        descriptions["chosen_fixed"] = ident["fixed_from_data"]
    for key, where in (("identified_away", "identified_away_from_nominal"), ("held_at_nominal", "held_at_nominal")):
        if ident.get(where):
            descriptions[key] = ", ".join(ident[where])
    seating = data.get("socket_seating")
    return {
        "names": list(names), "estimates": [est[n] for n in names], "initial": [init[n] for n in names],
        "covariance": (corr * np.outer(sd, sd)).tolist(), "layout": None,
        "rod_length_nominal": data["rod_length"].get("nominal", data["rod_length"]["estimate"]),
        "poses": None, "final_step": None, "refit": False, "rank": None, "descriptions": descriptions,
        "spring_nominal": {n: springs[n]["nominal"] for n in layout.compliance},
        "spring_prior_sigma": {n: springs[n]["prior_sigma"] for n in layout.compliance
                               if springs[n].get("prior_sigma")},
        "prior_sigma": {n: p["prior_sigma"] for n, p in (ident.get("priors") or {}).items() if "prior_sigma" in p},
        "weak_prior_names": [n for n, p in (ident.get("priors") or {}).items() if p.get("weak")],
        "seating": None if not seating else [seating["sigma"], seating.get("stddev"), bool(seating.get("estimated"))],
        "nominal_model": None,
    }


def _rank(block: Mapping[str, Any] | None) -> RankAnalysis | None:
    if block is None:
        return None
    return RankAnalysis(names=tuple(block["names"]), singular_values=_array(block["singular_values"]),
                        rank=int(block["rank"]), tolerance=float(block["tolerance"]),
                        condition_number=_float(block["condition_number"]) if block["condition_number"] is not None
                        else math.inf, zero_columns=tuple(block["zero_columns"]),
                        groups=tuple(tuple(g) for g in block["groups"]),
                        directions=tuple({k: _float(v) for k, v in d.items()} for d in block["directions"]))


def result_fields(data: Mapping[str, Any], path: Path | str | None = None, nominal: str | None = None,
                  ) -> dict[str, Any]:
    """The keyword arguments of :class:`CalibrationResult` that the result JSON ``data`` records.

    ``path`` (the file, for messages and for finding a relative robot file) may be None for data in memory.
    ``nominal`` (a built-in name or robot path) replaces the nominal robot the file names, checked to be the one
    it was solved from.
    Raises :class:`GraphcalError` naming the file and the entry when the data are not a result JSON.
    """
    where = Path(path) if path is not None else Path("<result JSON>")
    fmt = data.get("result_format", 1)
    if not isinstance(fmt, int) or isinstance(fmt, bool) or fmt < 1:
        raise GraphcalError(f"{where}: 'result_format' must be a positive integer, got {fmt!r}")
    if fmt > RESULT_FORMAT:
        raise GraphcalError(f"{where}: result_format {fmt} is newer than this graphcal reads ({RESULT_FORMAT}); "
                            "update graphcal")
    try:
        return _fields(data, where, fmt, nominal, source="" if path is None else str(path))
    except GraphcalError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise GraphcalError(f"{where}: malformed result JSON ({type(exc).__name__}: {exc}); "
                            "not as graphcal solve writes its result JSON") from None


def _fields(data: Mapping[str, Any], where: Path, fmt: int, nominal_spec: str | None, source: str,
            ) -> dict[str, Any]:
    solution = data.get("solution") if fmt >= 2 else None
    if fmt >= 2:
        check_solution(solution, where)
    given = None
    if solution and solution.get("nominal_model"):
        try:
            given = robot_from_dict(solution["nominal_model"], f"{where}: solution: nominal_model")
        except ModelError as exc:
            raise GraphcalError(str(exc)) from None
    nominal, identified, spec = nominal_and_calibrated(data, where, nominal_spec, nominal_model=given, springs=False)
    if solution is None:
        solution = _v1_solution(data, _v1_layout(data, nominal.parameter_names))
    lay = solution["layout"]
    layout = (_v1_layout(data, nominal.parameter_names) if lay is None else
              Layout(free=tuple(lay["free"]), fixed=tuple(lay["fixed"]), fixture_ids=tuple(lay["fixture_ids"]),
                     rod_free=bool(lay["rod_free"]), compliance=tuple(lay["compliance"]),
                     positioner=tuple(lay.get("positioner", ()))))
    if tuple(solution["names"]) != layout.estimated_names:
        raise GraphcalError(f"{where}: solution: 'names' do not follow its layout (not as graphcal solve writes it)")
    _check_summary(data, solution, layout, where)
    _check_lengths(solution, where)
    poses = solution["poses"]
    n = len(layout.estimated_names)
    cov = np.array([[_float(v) for v in row] for row in solution["covariance"]], dtype=float).reshape(n, n)
    recorded = {"n_poses": data.get("n_poses"), "residual_rms": data.get("residual_rms"),
                "residual_max": data.get("residual_max")}
    empty_i = np.zeros(0, dtype=int)
    return dict(
        dataset_name=data.get("dataset", ""),
        dataset_path=data.get("dataset_path", ""),
        dataset_fingerprint=data.get("dataset_sha256", ""),
        robot_spec=data["robot"],
        nominal_spec=spec,
        source=source,
        nominal=nominal,
        identified=identified,
        layout=layout,
        options=_options(data, solution),
        estimates=_array(solution["estimates"]),
        initial=_array(solution["initial"]),
        covariance=cov,
        covariance_scale=_float(data.get("covariance_scale", 1.0)),
        fixture_guess={int(fid): tuple(float(v) for v in (f.get("guess") or f["centre"]))
                       for fid, f in data.get("fixtures", {}).items()},
        rod_length=float(data["rod_length"]["estimate"]),
        rod_length_nominal=float(solution["rod_length_nominal"]),
        residuals=np.zeros(0) if poses is None else _array(poses["residual"]),
        sigmas=np.zeros(0) if poses is None else _array(poses["sigma"]),
        rows=empty_i if poses is None else _array(poses["rows"], int),
        fixture_id=empty_i if poses is None else _array(poses["fixture"], int),
        pose_z=None if poses is None or poses["z"] is None else _array(poses["z"]),
        pose_dims=None if poses is None or poses["dim"] is None else _array(poses["dim"], int),
        status=data["status"],
        message=data.get("message", ""),
        iterations=int(data.get("iterations", 0)),
        initial_error=_float(data.get("initial_error")),
        final_error=_float(data.get("final_error")),
        chi2=_float(data.get("chi2")),
        dof=int(data.get("dof", 0)),
        final_step=_float(solution["final_step"]),
        rank=_rank(solution["rank"]),
        descriptions=dict(solution["descriptions"]),
        excluded_rows=tuple(int(v) for v in data.get("excluded_rows", [])),
        refit=bool(solution["refit"]),
        reduced_chi2_inliers=_float(data.get("reduced_chi2_inliers")),
        spring_nominal={k: float(v) for k, v in solution["spring_nominal"].items()},
        spring_prior_sigma={k: float(v) for k, v in solution["spring_prior_sigma"].items()},
        prior_sigma={k: _float(v) for k, v in solution["prior_sigma"].items()},
        weak_prior_names=tuple(solution["weak_prior_names"]),
        seating=_seating(solution["seating"]),
        recorded={} if poses is not None else {k: v for k, v in recorded.items() if v is not None},
        diagnostics=_diagnostics(data),
        **_positioner(data, where),
        held_out=HeldOutPrediction.from_json(data.get("predicted_held_out")),
    )


def _positioner(data: Mapping[str, Any], where: Path) -> dict[str, Any]:
    """The result's positioner (nominal) and the fixtures it carries, from its ``positioner`` block."""
    block = data.get("positioner")
    if block is None:
        return {}
    try:
        pos = positioner_from_dict(block["model"], f"{where}: positioner: model")
    except ModelError as exc:
        raise GraphcalError(str(exc)) from None
    return {"positioner": pos, "positioner_fixtures": tuple(int(f) for f in block["fixtures"])}


def _diagnostics(data: Mapping[str, Any]) -> Diagnostics:
    """The solve's diagnostics as the file records them; a file written before they were (no ``diagnostics``
    block) gives its tie and held parameters from its ``identifiability`` block, the rest unknown."""
    if isinstance(data.get("diagnostics"), Mapping):
        return Diagnostics.from_json(data["diagnostics"])
    ident = data.get("identifiability") or {}
    tied = (Tied(tie=str(ident["tied_at_nominal"]), groups=(),
                 identified=tuple(ident.get("identified_away_from_nominal") or ()))
            if ident.get("tied_at_nominal") else None)
    held = Held(tuple(ident["held_at_nominal"]), recorded=True) if ident.get("held_at_nominal") else None
    return Diagnostics(tied=tied, held=held)


def _seating(block: Any) -> tuple[float, float | None] | None:
    """The seating error and its std: an estimated one written with a null std has a NaN std."""
    if block is None:
        return None
    estimated = bool(block[2]) if len(block) > 2 else block[1] is not None
    return float(block[0]), (_float(block[1]) if estimated else None)


def _check_lengths(solution: Mapping[str, Any], where: Path) -> None:
    """Refuse a ``solution`` block whose lists do not match: one estimate and start value per name, one entry
    per pose in every per-pose list."""
    n = len(solution["names"])
    for key in ("estimates", "initial"):
        if len(solution[key]) != n:
            raise GraphcalError(f"{where}: solution: '{key}' has {len(solution[key])} entries for {n} names "
                                "(not as graphcal solve writes it)")
    poses = solution["poses"]
    if poses is not None:
        sizes = {key: len(poses[key]) for key in ("rows", "fixture", "residual", "sigma", "z", "dim")
                 if poses.get(key) is not None}
        if len(set(sizes.values())) > 1:
            listed = ", ".join(f"{k} {v}" for k, v in sizes.items())
            raise GraphcalError(f"{where}: solution: poses: the per-pose lists differ in length ({listed}); "
                                "not as graphcal solve writes it")


def _check_summary(data: Mapping[str, Any], solution: Mapping[str, Any], layout: Layout, where: Path) -> None:
    """Refuse a file whose summary estimates are not its ``solution`` block's (a hand-edited result)."""
    summary = {n: data["parameters"][n]["estimate"] for n in layout.free}
    summary.update({n: data.get("spring_constants", {})[n]["estimate"] for n in layout.compliance})
    for fid in layout.fixture_ids:
        summary.update(zip(fixture_names(fid), data["fixtures"][str(fid)]["centre"], strict=True))
    if layout.rod_free:
        summary["rod_length"] = data["rod_length"]["estimate"]
    for name, value in zip(solution["names"], solution["estimates"], strict=True):
        if name in summary and value is not None and float(summary[name]) != float(value):
            raise GraphcalError(f"{where}: the estimate of {name} is {float(summary[name]):.12g} in the summary and "
                                f"{float(value):.12g} in the solution block: the file was edited since graphcal "
                                "wrote it; solve it again and write the result JSON anew")


def read_result_fields(path: Path | str, what: str = "", nominal: str | None = None) -> dict[str, Any]:
    """:func:`result_fields` of the result JSON file ``path`` (checked by
    :func:`graphcal.data.results.read_result_json`; ``what`` is added to its not-found message; ``nominal`` as in
    :func:`result_fields`)."""
    return result_fields(read_result_json(path, required=("robot", "parameters", "options", "status"), what=what), path,
                         nominal)
