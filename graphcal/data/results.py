"""Reading a result JSON (the contract ``graphcal solve --json`` writes).

One reader for every command that takes a result: ``report`` (re-solves
it), ``export`` and ``verify`` (take its model), ``fleet`` (reads a batch's
results). Each error is one line naming the file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

from graphcal.errors import GraphcalError


def read_result_json(path: Path | str, required: Sequence[str] = (), what: str = "") -> dict[str, Any]:
    """Parse a result JSON into a dict; one-line :class:`GraphcalError` when it is missing or malformed.

    Parameters
    ----------
    path : the JSON file.
    required : top-level keys it must have (a ``graphcal solve --json`` result has them all).
    what : added to the not-found message (e.g. how to make the file).
    """
    path = Path(path)
    if not path.is_file():
        raise GraphcalError(f"{path}: result JSON not found{what}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise GraphcalError(f"{path}: not a UTF-8 text file") from None
    except OSError as exc:
        raise GraphcalError(f"{path}: cannot read the result JSON ({type(exc).__name__}: {exc})") from None
    except json.JSONDecodeError as exc:
        raise GraphcalError(f"{path}: JSON syntax error at line {exc.lineno}, column {exc.colno}: {exc.msg} "
                            "(not a result JSON of graphcal solve --json)") from None
    if not isinstance(data, dict):
        raise GraphcalError(f"{path}: a result JSON is an object with 'robot' and 'model' (from graphcal solve --json)")
    missing = [k for k in required if k not in data]
    if missing:
        raise GraphcalError(f"{path}: not a graphcal result JSON (no {', '.join(missing)}); "
                            "write one with graphcal solve DATASET --json OUT.json")
    return data
