"""The types of a result file's ``solution`` block (:mod:`graphcal.estimation.result_json`), checked before use.

A damaged or hand-edited block is refused with one line naming the file and the entry (``solution: poses:
'rows' must be a list of row numbers``), never an exception from deep inside a report. The summary above the
block is checked by :func:`graphcal.data.results.check_result`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Mapping

from graphcal.data.tables import shown
from graphcal.errors import GraphcalError

#: Integers a result file may hold in a row number, a fixture id or a count (numpy's int64, with room).
MAX_INT = 2**62

Check = Callable[[Any], bool]


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and abs(v) < 1e300


def _number_or_null(v: Any) -> bool:
    return v is None or _number(v)


def _positive_or_null(v: Any) -> bool:
    return v is None or (_number(v) and v > 0)


def _integer(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and abs(v) < MAX_INT


def _string(v: Any) -> bool:
    return isinstance(v, str)


def _bool(v: Any) -> bool:
    return isinstance(v, bool)


def _list(check: Check, size: int | None = None) -> Check:
    return lambda v: isinstance(v, list) and (size is None or len(v) == size) and all(check(x) for x in v)


def _or_null(check: Check) -> Check:
    return lambda v: v is None or check(v)


def _map(check: Check) -> Check:
    return lambda v: isinstance(v, dict) and all(isinstance(k, str) and check(x) for k, x in v.items())


def _dim(v: Any) -> bool:
    return v in (1, 3) and not isinstance(v, bool)


def _prior(v: Any) -> bool:
    return isinstance(v, list) and len(v) == 3 and _string(v[0]) and _number(v[1]) and _number(v[2])


_NAMES = _list(_string)
#: Each entry of the block and its type, with the words a message uses.
SOLUTION: dict[str, tuple[Check, str]] = {
    "names": (_NAMES, "a list of names"),
    "estimates": (_list(_number_or_null), "a list of numbers"),
    "initial": (_list(_number_or_null), "a list of numbers"),
    "covariance": (_list(_list(_number_or_null)), "a list of rows of numbers"),
    "layout": (lambda v: isinstance(v, dict), "an object"),
    "rod_length_nominal": (_number, "a number (m)"),
    "poses": (_or_null(lambda v: isinstance(v, dict)), "an object or null"),
    "final_step": (_number_or_null, "a number or null"),
    "refit": (_bool, "true or false"),
    "rank": (_or_null(lambda v: isinstance(v, dict)), "an object or null"),
    "descriptions": (_map(_string), "an object of texts"),
    "spring_nominal": (_map(_number), "an object of numbers"),
    "spring_prior_sigma": (_map(_positive_or_null), "an object of positive numbers"),
    "prior_sigma": (_map(_positive_or_null), "an object of positive numbers (m, rad)"),
    "weak_prior_names": (_NAMES, "a list of names"),
    "seating": (_or_null(lambda v: isinstance(v, list) and len(v) == 3 and _number(v[0]) and _number_or_null(v[1])
                         and _bool(v[2])), "null or [sigma, std, estimated]"),
    "nominal_model": (_or_null(lambda v: isinstance(v, dict)), "an object or null"),
    "options": (lambda v: isinstance(v, dict), "an object"),
}
LAYOUT: dict[str, tuple[Check, str]] = {
    "free": (_NAMES, "a list of names"), "fixed": (_NAMES, "a list of names"),
    "fixture_ids": (_list(_integer), "a list of fixture ids"), "rod_free": (_bool, "true or false"),
    "compliance": (_NAMES, "a list of names"),
}
POSES: dict[str, tuple[Check, str]] = {
    "rows": (_list(_integer), "a list of row numbers"), "fixture": (_list(_integer), "a list of fixture ids"),
    "residual": (_list(_number_or_null), "a list of numbers (m)"),
    "sigma": (_list(_number_or_null), "a list of numbers (m)"),
    "z": (_or_null(_list(_number_or_null)), "a list of numbers or null"),
    "dim": (_or_null(_list(_dim)), "a list of 1 (sphere) and 3 (socket), or null"),
}
RANK: dict[str, tuple[Check, str]] = {
    "names": (_NAMES, "a list of names"), "singular_values": (_list(_number_or_null), "a list of numbers"),
    "rank": (_integer, "an integer"), "tolerance": (_number, "a number"),
    "condition_number": (_number_or_null, "a number or null"), "zero_columns": (_NAMES, "a list of names"),
    "groups": (_list(_NAMES), "a list of lists of names"),
    "directions": (_list(_map(_number_or_null)), "a list of objects of numbers"),
}
#: The options as given to the solve (``solution.options``): :class:`graphcal.estimation.options.SolveOptions`.
OPTIONS: dict[str, tuple[Check, str]] = {
    "fixed": (_or_null(_NAMES), "a list of names or null"), "fix": (_NAMES, "a list of names"),
    "free": (_NAMES, "a list of names"), "noise": (_string, "a string"),
    "isotropic_sigma": (_number_or_null, "a number or null"), "max_iterations": (_integer, "an integer"),
    "relative_tolerance": (_number, "a number"), "covariance_scale": (_string, "a string"),
    "rank_tolerance": (_number, "a number"), "rod": (_string, "a string"), "robust": (_string, "a string"),
    "robust_threshold": (_number, "a number"), "priors": (_list(_prior), "a list of [name, value, sigma]"),
    "exclude_rows": (_list(_integer), "a list of row numbers"), "compliance": (_NAMES, "a list of names"),
    "inertials": (_or_null(_string), "a string or null"),
    "noise_scale": (_number_or_null, "a number or null"), "socket_sigma": (_number_or_null, "a number or null"),
    "weak_priors": (_bool, "true or false"),
}


def _check(block: Mapping[str, Any], types: Mapping[str, tuple[Check, str]], where: str, path: Path,
           required: bool = True) -> None:
    for key, (check, text) in types.items():
        if key not in block:
            if required:
                raise GraphcalError(f"{path}: {where}has no '{key}' (not as graphcal solve writes its result JSON)")
            continue
        if not check(block[key]):
            raise GraphcalError(f"{path}: {where}'{key}' must be {text}, got {shown(repr(block[key]), 60)} "
                                "(not as graphcal solve writes its result JSON)")


def check_solution(solution: Any, path: Path) -> None:
    """Raise :class:`GraphcalError` naming the first entry of a ``solution`` block of the wrong type."""
    if not isinstance(solution, dict):
        raise GraphcalError(f"{path}: 'solution' must be an object (not as graphcal solve writes its result JSON)")
    _check(solution, SOLUTION, "solution: ", path)
    _check(solution["layout"], LAYOUT, "solution: layout: ", path)
    if solution["poses"] is not None:
        _check(solution["poses"], POSES, "solution: poses: ", path)
    if solution["rank"] is not None:
        _check(solution["rank"], RANK, "solution: rank: ", path)
    _check(solution["options"], OPTIONS, "solution: options: ", path, required=False)
