"""The thesis's rod-length interpolation (section 3.4, eqs. 3.2-3.4), kept as a comparison.

The thesis could not estimate the scale jointly. Its work-around: record
poses on two fixture positions a measured distance apart; identify each
set separately with an assumed shorter rod ``l1``, take the distance ``d1``
between the two identified fixture centres, repeat with a longer rod
``l2`` to get ``d2``, and interpolate linearly to the rod length that
reproduces the measured distance:

    l_real = (l2 - l1) / (d2 - d1) * (d_real - d1) + l1

(eq. 3.4 prints ``- l1``; the line through both points needs ``+ l1``).
The thesis measured the distance in the floor plane (eq. 3.2); graphcal
uses the full 3-D distance between the centres, as ``[[fixture_distance]]``
records it. graphcal's own method puts the distance factor in the graph
and estimates everything in one solve.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np
import pandas as pd

from graphcal.data.dataset import Dataset
from graphcal.errors import SolveError
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.result import CalibrationResult
from graphcal.estimation.solve import refit_without_outliers, solve
from graphcal.robot.model import RobotModel, is_angle


@dataclass(frozen=True)
class Interpolation:
    """The interpolation's steps and its final identification (rod held at ``rod_length``)."""

    rod_lengths: tuple[float, float]
    distances: tuple[float, float]
    measured_distance: float
    rod_length: float
    result: CalibrationResult

    def line(self) -> str:
        """The interpolation in one report line (m)."""
        return (f"[[Scale]] thesis interpolation (eqs. 3.2-3.4): rods {self.rod_lengths[0]:.6f}, "
                f"{self.rod_lengths[1]:.6f} m give fixture distances {self.distances[0]:.6f}, "
                f"{self.distances[1]:.6f} m; measured {self.measured_distance:.6f} m -> rod {self.rod_length:.6f} m")


def _fixed_rod(dataset: Dataset, rod: float) -> Dataset:
    return replace(dataset, rod_length=float(rod), rod_length_known=True, rod_length_sigma=None,
                   fixture_distances=())


def interpolate_rod_length(
    dataset: Dataset, options: SolveOptions = SolveOptions(), spread: float = 0.02, refit_outliers: bool = False
) -> Interpolation:
    """Thesis eqs. 3.2-3.4 on the first ``[[fixture_distance]]`` of ``dataset``.

    ``spread`` sets the assumed rods ``l (1 -/+ spread)`` around the dataset's
    rod length (m). ``refit_outliers``: the final identification is refitted
    without its outliers (:func:`graphcal.estimation.solve.refit_without_outliers`),
    as :func:`graphcal.estimation.solve.solve` does with it.
    """
    if not dataset.fixture_distances:
        raise SolveError(f"{dataset.path}: the interpolation method needs a [[fixture_distance]] between two fixtures")
    fd = dataset.fixture_distances[0]
    a, b = fd.between
    opts = replace(options, rod="auto")
    lengths = (dataset.rod_length * (1 - spread), dataset.rod_length * (1 + spread))
    distances = []
    for rod in lengths:
        centres = []
        for fid in (a, b):
            part = _fixed_rod(dataset.subset(dataset.fixture_id == fid), rod)
            part = replace(part, fixtures=tuple(f for f in part.fixtures if f.id == fid))
            res = solve(part, opts)
            if not res.status.ok:
                raise SolveError(f"{dataset.path}: interpolation step (fixture {fid}, rod {rod:.6f} m): {res.message}")
            centres.append(res.fixture_centre(fid))
        distances.append(float(np.linalg.norm(centres[0] - centres[1])))
    (l1, l2), (d1, d2) = lengths, distances
    if d2 == d1:
        raise SolveError(f"{dataset.path}: the fixture distance does not change with the rod length; "
                         "cannot interpolate")
    rod = (l2 - l1) / (d2 - d1) * (fd.distance - d1) + l1
    final = solve(_fixed_rod(dataset, rod), opts)
    if refit_outliers:
        final = refit_without_outliers(dataset, options, final)
    return Interpolation(lengths, (d1, d2), fd.distance, float(rod), final)


def compare_methods(
    dataset: Dataset, truth: RobotModel, rod_true: float, options: SolveOptions = SolveOptions()
) -> pd.DataFrame:
    """Rod-length error and identified-parameter error of both scale methods on one dataset.

    The dataset's rod must be unknown and a ``[[fixture_distance]]`` given.
    Columns: ``rod_length`` (m), ``rod_error_um``, ``length_rms_um`` and
    ``angle_rms_urad`` (rms over the free parameters of estimate - truth),
    ``length_max_um``.
    """
    graph = solve(dataset, options)
    interp = interpolate_rod_length(dataset, options)
    rows = []
    for method, result, rod in (("graph (distance factor)", graph, graph.rod_length),
                                ("interpolation (thesis 3.4)", interp.result, interp.rod_length)):
        rows.append({"method": method, "rod_length": rod, "rod_error_um": (rod - rod_true) * 1e6,
                     **_parameter_errors(result, truth)})
    return pd.DataFrame(rows).set_index("method")


def _parameter_errors(result: CalibrationResult, truth: RobotModel) -> Mapping[str, float]:
    lengths = [result.identified.value(n) - truth.value(n) for n in result.layout.free if not is_angle(n)]
    angles = [result.identified.value(n) - truth.value(n) for n in result.layout.free if is_angle(n)]
    return {
        "length_rms_um": float(np.sqrt(np.mean(np.square(lengths)))) * 1e6,
        "length_max_um": float(np.max(np.abs(lengths))) * 1e6,
        "angle_rms_urad": float(np.sqrt(np.mean(np.square(angles)))) * 1e6,
    }
