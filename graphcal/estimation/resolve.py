"""Re-solving a result file: the dataset and options it records, checked against its estimates.

``graphcal report RESULT.json --resolve`` solves the result's dataset again with the result's own options
(its resolved fixed set) and checks that it gives the estimates the file records: a reproducibility
check. A dataset changed since (its sha256, or estimates that no longer agree) is refused with one line
saying so. The file is read as :meth:`CalibrationResult.read` reads it, like every reader of a result.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from graphcal.data.dataset import Dataset
from graphcal.errors import GraphcalError
from graphcal.estimation.diagnostics import Held
from graphcal.estimation.evaluate import result_dataset
from graphcal.estimation.result import CalibrationResult
from graphcal.estimation.solve import solve

#: Relative (and absolute, m or rad) tolerance for "the re-solve gives the JSON's estimates".
MATCH_RTOL = 1e-9
MATCH_ATOL = 1e-15
#: ... or within this fraction of the std: the same optimum reached along another LM path.
MATCH_STD = 1e-3


def resolve_result_json(path: Path | str) -> tuple[CalibrationResult, Dataset]:
    """Re-solve the dataset of a ``graphcal solve --json`` result with its recorded options.

    Returns the new result and the dataset. Raises :class:`GraphcalError`
    when the file is not a result JSON, its dataset cannot be loaded, or the
    dataset changed since the result was written (:func:`check_same_estimates`).
    """
    path = Path(path)
    recorded = CalibrationResult.read(path)
    dataset = result_dataset(recorded, path)
    # the fixed set as resolved by the first solve: nothing is chosen again
    options = replace(recorded.options, fixed=tuple(recorded.layout.fixed), fix=(), free=())
    result = solve(dataset, options)
    if not result.status.ok:
        raise GraphcalError(f"{path}: the dataset changed since this result was written: {result.message}")
    check_same_estimates(result, recorded, path)
    return _with_recorded_reasons(result, recorded), dataset


def _with_recorded_reasons(result: CalibrationResult, recorded: CalibrationResult) -> CalibrationResult:
    """The re-solve holds the recorded fixed set as given; the reasons the first solve had for it (a fixed set
    chosen from the data, parameters held at nominal) come back from the recorded result."""
    if recorded.descriptions.get("chosen_fixed") and not result.descriptions.get("chosen_fixed"):
        result = replace(result,
                         descriptions={**result.descriptions, "chosen_fixed": recorded.descriptions["chosen_fixed"]})
    held = recorded.diagnostics.held
    if held is not None and held.names and result.diagnostics.held is None:
        result = replace(result, diagnostics=replace(result.diagnostics, held=Held(tuple(held.names), recorded=True)))
    return result


def check_same_estimates(result: CalibrationResult, recorded: CalibrationResult, path: Path) -> None:
    """Raise unless re-solving gave the estimates of the ``recorded`` result (read from ``path``).

    Estimates agree when they are within :data:`MATCH_RTOL` relative,
    :data:`MATCH_ATOL` absolute (m or rad) or :data:`MATCH_STD` of their std
    of each other (LM may converge to the same optimum along another path,
    e.g. after a noise-scale pass).
    """
    table = result.table()
    for name, row in recorded.table().iterrows():
        if name not in table.index:
            raise GraphcalError(f"{path}: the dataset changed since this result was written: "
                                f"re-solving {result.dataset_path} has no parameter '{name}'")
        old = float(row["estimate"])
        new = float(table.loc[name, "estimate"])
        std = float(table.loc[name, "stddev"])
        if not math.isclose(new, old, rel_tol=MATCH_RTOL, abs_tol=max(MATCH_ATOL, MATCH_STD * std)):
            rel = abs(new - old) / max(abs(old), abs(new))
            raise GraphcalError(
                f"{path}: the dataset changed since this result was written: re-solving {result.dataset_path} "
                f"gives {name} = {new:.12g}, the JSON has {old:.12g} (relative difference {rel:.2g} > "
                f"{MATCH_RTOL:g}, more than {MATCH_STD:g} std); solve it again and write the result JSON anew"
            )
