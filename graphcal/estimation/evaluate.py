"""A result read from a file, evaluated on its dataset: the per-pose residuals at its estimates, no solve.

A result file of ``result_format`` 1 holds the estimates but not every
pose's residual and sigma; :func:`with_poses` builds the result's problem
on its dataset (its own options and fixed set, so nothing is chosen again),
puts the recorded estimates in and reads the residuals, sigmas, whitened
sizes and the rank there. No optimiser runs: the estimates stay the file's.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from graphcal.data.dataset import Dataset, load_dataset
from graphcal.errors import GraphcalError
from graphcal.estimation.graph import build_problem, values_from_vector
from graphcal.estimation.rank import analyse_rank
from graphcal.estimation.result import CalibrationResult


def with_poses(result: CalibrationResult, dataset: Dataset) -> CalibrationResult:
    """``result`` with its per-pose residuals, sigmas, rank and set-up descriptions evaluated on ``dataset``
    at its estimates; a result that has them is returned as it is."""
    if result.has_poses:
        return result
    options = replace(result.problem_options, fixed=tuple(result.layout.fixed))
    problem = build_problem(dataset, options, check_scale=False)
    if problem.layout.estimated_names != result.names:
        raise GraphcalError(f"{dataset.path}: the dataset's problem estimates "
                            f"{', '.join(problem.layout.estimated_names)}; the result has {', '.join(result.names)}: "
                            "not the dataset it was solved from")
    values = values_from_vector(problem, result.estimates)
    residuals, z = problem.pose_residuals(values)
    jac, _ = problem.whitened_jacobian(values, robust=True, weak=False)
    return replace(
        result,
        residuals=residuals, pose_z=z, sigmas=problem.sigmas_at(values),
        pose_dims=np.where(np.isin(np.arange(problem.n_poses), problem.socket_index), 3, 1),
        rows=np.asarray(problem.dataset.rows), fixture_id=np.asarray(problem.dataset.fixture_id),
        rod_length_nominal=dataset.rod_length,
        rank=analyse_rank(jac, result.names, result.options.rank_tolerance),
        descriptions={**problem.descriptions, **result.descriptions},
        recorded={},
    )


def dataset_location(recorded: Any, result_path: Path) -> Any:
    """The recorded ``dataset_path``; a relative one (older results) is tried from here, then beside the result."""
    if not isinstance(recorded, str) or not recorded or Path(recorded).is_absolute() or Path(recorded).is_dir():
        return recorded
    beside = result_path.parent / recorded
    return str(beside) if beside.is_dir() else recorded


def result_dataset(result: CalibrationResult, path: Path | str) -> Dataset:
    """The dataset the result read from ``path`` was solved from, refused when its files changed since."""
    path = Path(path)
    try:
        dataset = load_dataset(dataset_location(result.dataset_path, path))
    except GraphcalError as exc:
        raise GraphcalError(f"{path}: cannot load its dataset: {exc}") from None
    if result.dataset_fingerprint and dataset.fingerprint != result.dataset_fingerprint:
        raise GraphcalError(f"{path}: the dataset changed since this result was written: the files of "
                            f"{dataset.path} no longer match its sha256; solve it again and write the result JSON anew")
    if result.has_poses:
        by_row = dict(zip(np.asarray(dataset.rows).tolist(), np.asarray(dataset.fixture_id).tolist(), strict=True))
        wrong = [(int(r), int(f)) for r, f in zip(result.rows, result.fixture_id, strict=True)
                 if by_row.get(int(r)) != int(f)]
        if wrong or len(set(result.rows.tolist())) != result.rows.size:
            row, fixture = wrong[0] if wrong else (None, None)
            what = (f"row {row} on fixture {fixture}: the dataset has " +
                    ("no such row" if by_row.get(row) is None else f"it on fixture {by_row[row]}")
                    if wrong else "a row is listed twice")
            raise GraphcalError(f"{path}: solution: poses do not match the dataset {dataset.path} ({what}); "
                                "not as graphcal solve writes it")
    return dataset
