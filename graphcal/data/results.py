"""Reading a result JSON (the contract ``graphcal solve --json`` writes).

One reader for every command that takes a result: it is under
``CalibrationResult.read`` (``report``, its ``--resolve``, ``fleet``,
``export``, ``verify`` and ``compensate``; the stages below or beside the
estimation take the result read, as a :class:`graphcal.data.export.Calibration`).
Each error is one line naming the file.

graphcal writes strict JSON (no NaN or Infinity, every number a finite
double), so the reader refuses anything else, and checks the type of every
entry of the contract it finds (:data:`TOP_LEVEL`, :data:`OPTIONS`, the
``parameters``, ``fixtures`` and ``rod_length`` entries) before a command
uses it: a damaged or hand-edited result names the entry that is wrong
instead of failing somewhere inside the command. Entries the contract does
not name are kept unchecked. A UTF-8 byte-order mark is tolerated.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from graphcal.data.tables import read_text, shown
from graphcal.errors import GraphcalError, GraphcalWarning, param

#: Longest integer literal (digits) read: 309 digits is already beyond a double.
MAX_INT_DIGITS = 309


class _NotFinite(ValueError):
    """A number a result JSON cannot hold (NaN, Infinity, beyond a double)."""

    def __init__(self, token: str) -> None:
        super().__init__(token)
        self.token = token


def _parse_constant(token: str) -> float:
    raise _NotFinite(token)


def _parse_float(token: str) -> float:
    value = float(token)
    if not math.isfinite(value):
        raise _NotFinite(token)
    return value


def _parse_int(token: str) -> int:
    digits = token.lstrip("-")
    if len(digits) > MAX_INT_DIGITS or abs(int(token)) >= 2**1024:  # beyond a double
        raise _NotFinite(token)
    return int(token)


# ------------------------------------------------------------------ types
def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _integer(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _list_of(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda v: isinstance(v, list) and all(check(x) for x in v)


def _or_null(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda v: v is None or check(v)


def _string(v: Any) -> bool:
    return isinstance(v, str)


def _prior(v: Any) -> bool:
    return isinstance(v, list) and len(v) == 3 and _string(v[0]) and _number(v[1]) and _number(v[2])


_TYPES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "string": (_string, "a string"),
    "object": (lambda v: isinstance(v, dict), "an object"),
    "list": (lambda v: isinstance(v, list), "a list"),
    "number": (_number, "a number"),
    "number?": (_or_null(_number), "a number or null"),
    "integer": (_integer, "an integer"),
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "names": (_list_of(_string), "a list of names"),
    "rows": (_list_of(_integer), "a list of row numbers"),
    "priors": (_list_of(_prior), "a list of [name, value, sigma]"),
    "point": (lambda v: isinstance(v, list) and len(v) == 3 and all(_number(x) for x in v), "[x, y, z] in m"),
}

#: Top-level entries of the contract and their types.
TOP_LEVEL = {
    "robot": "string", "dataset": "string", "dataset_path": "string", "dataset_sha256": "string",
    "status": "string", "converged": "bool", "n_poses": "integer", "residual_rms": "number",
    "options": "object", "parameters": "object", "model": "object", "fixtures": "object",
    "rod_length": "object", "spring_constants": "object", "dh": "list",
}
#: The ``options`` entries (:func:`graphcal.estimation.options.options_to_json`) and their types.
OPTIONS = {
    "fixed": "names", "noise": "string", "isotropic_sigma": "number?", "max_iterations": "integer",
    "relative_tolerance": "number", "covariance_scale": "string", "rank_tolerance": "number", "rod": "string",
    "robust": "string", "robust_threshold": "number", "priors": "priors", "exclude_rows": "rows",
    "compliance": "names", "noise_scale": "number?", "socket_sigma": "number?", "weak_priors": "bool",
}
#: Each ``parameters`` (and ``spring_constants``) entry and the ``rod_length`` entry.
ESTIMATE = {"nominal": "number", "estimate": "number", "stddev": "number?", "fixed": "bool"}
#: Each ``fixtures`` entry.
FIXTURE = {"centre": "point"}


def _check_entries(path: Path, block: Mapping[str, Any], types: Mapping[str, str], where: str,
                   required: Sequence[str] = ()) -> None:
    for key in required:
        if key not in block:
            raise GraphcalError(f"{path}: {where} has no '{key}' (not the result JSON graphcal solve writes)")
    for key, kind in types.items():
        if key in block:
            check, text = _TYPES[kind]
            if not check(block[key]):
                raise GraphcalError(f"{path}: {where}'{key}' must be {text}, got {shown(json.dumps(block[key]))} "
                                    "(not the result JSON graphcal solve writes)")


def check_result(data: Mapping[str, Any], path: Path) -> None:
    """Raise :class:`GraphcalError` naming the first entry of the contract with the wrong type."""
    _check_entries(path, data, TOP_LEVEL, "")
    if "options" in data:
        _check_entries(path, data["options"], OPTIONS, "options: ")
    for block in ("parameters", "spring_constants"):
        for name, entry in data.get(block, {}).items():
            if not isinstance(entry, dict):
                raise GraphcalError(f"{path}: {block}: '{shown(name)}' must be an object with 'estimate'")
            _check_entries(path, entry, ESTIMATE, f"{block}: {shown(name)}: ",
                           required=("estimate",) if block == "parameters" else ())
    if "rod_length" in data:
        _check_entries(path, data["rod_length"], ESTIMATE, "rod_length: ", required=("estimate",))
    for fid, entry in data.get("fixtures", {}).items():
        if not fid.lstrip("-").isdigit() or len(fid) > 12 or not isinstance(entry, dict):
            raise GraphcalError(f"{path}: fixtures: '{shown(fid)}' must be a fixture id holding an object "
                                "with 'centre'")
        _check_entries(path, entry, FIXTURE, f"fixtures: {fid}: ", required=("centre",))


def read_result_json(path: Path | str, required: Sequence[str] = (), what: str = "") -> dict[str, Any]:
    """Parse a result JSON into a dict; one-line :class:`GraphcalError` when it is missing or malformed.

    Parameters
    ----------
    path : the JSON file.
    required : top-level keys it must have (a ``graphcal solve --json`` result has them all).
    what : added to the not-found message (e.g. how to make the file).

    Every number must be finite and every entry of the contract of its type
    (:func:`check_result`).
    """
    path = Path(path)
    if not path.is_file():
        raise GraphcalError(f"{path}: result JSON not found{what}")
    text = read_text(path)
    try:
        data = json.loads(text, parse_constant=_parse_constant, parse_float=_parse_float, parse_int=_parse_int)
    except json.JSONDecodeError as exc:
        raise GraphcalError(f"{path}: JSON syntax error at line {exc.lineno}, column {exc.colno}: {exc.msg} "
                            "(not the result JSON graphcal solve writes)") from None
    except _NotFinite as exc:
        at = text.find(exc.token)
        line = text.count("\n", 0, at) + 1 if at >= 0 else None
        raise GraphcalError(f"{path}: {'' if line is None else f'line {line}: '}'{shown(exc.token)}' is not a "
                            "finite number (a result JSON holds finite numbers only)") from None
    except (ValueError, RecursionError) as exc:  # e.g. nesting too deep for the parser
        raise GraphcalError(f"{path}: not a readable JSON file ({type(exc).__name__}: "
                            f"{shown(str(exc), None)})") from None
    if not isinstance(data, dict):
        raise GraphcalError(f"{path}: a result JSON is an object with 'robot' and 'model' (as graphcal "
                            "solve writes it)")
    missing = [k for k in required if k not in data]
    if missing:
        raise GraphcalError(f"{path}: not a graphcal result JSON (no {', '.join(missing)}); "
                            "graphcal solve writes one")
    check_result(data, path)
    return data


def check_usable(cal: Any, where: str, force: bool = False) -> None:
    """Refuse to use a calibration (a read result: ``status``, ``message``, ``converged``,
    ``generalisation``) whose solve did not converge; warn when its generalisation check is not ``ok``.

    A solve that stopped at its iteration limit, stalled or was rank-deficient leaves estimates where LM
    stopped (often the nominal start itself): writing them as a calibration would call the nominal model
    calibrated. ``force`` uses them anyway (with a warning). ``where`` names the calibration (its file).
    """
    if not cal.converged:
        message = str(cal.message).strip()
        text = f"{where}: the solve did not converge ({cal.status}{': ' + message if message else ''})"
        if not force:
            raise GraphcalError(f"{text}; its estimates are not a calibration ({param('force')} to use them anyway)")
        warnings.warn(GraphcalWarning(f"{text}; its estimates used anyway, as forced"), stacklevel=2)
    check = cal.generalisation
    if check.verdict != "ok":
        reasons = "; ".join(str(r) for r in check.reasons)
        warnings.warn(GraphcalWarning(f"{where}: generalisation {check.verdict}" + (f": {reasons}" if reasons else "")),
                      stacklevel=2)