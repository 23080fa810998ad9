"""The protocol every graphcal result object speaks.

- ``report() -> str``: the plain-text report (lmfit's ``fit_report`` in spirit);
- ``table() -> pandas.DataFrame``: the numbers behind it, one row per item;
- ``_repr_html_() -> str``: how a notebook shows it (the report, then the table);
- ``to_json() -> dict`` and ``write_json(path)``: where the result has a file form
  (strict JSON: no NaN, written atomically);
- ``from_json(data)`` (a classmethod): the result back from its file form, reporting,
  tabling and writing as the original did.

:class:`Reportable` gives ``_repr_html_`` and ``write_json`` from the other
three; a result class defines ``report``, ``table`` and, where it has a file
form, ``to_json`` and ``from_json``. :func:`plain` and :func:`dataclass_from`
turn dataclass fields into JSON data and back, by their type annotations.
"""

from __future__ import annotations

import dataclasses
import html
import json
import math
import os
import platform
import shlex
import types
import typing
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence, TypeVar

import numpy as np

from graphcal.errors import GraphcalError
from graphcal.io import atomic_write
from graphcal.version import __version__

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd


class Reportable:
    """Mixin: ``_repr_html_`` and ``write_json`` from ``report``, ``table`` and ``to_json``."""

    def report(self) -> str:
        """The plain-text report."""
        raise NotImplementedError

    def table(self) -> pd.DataFrame:
        """The numbers of the report as a DataFrame."""
        raise NotImplementedError

    def to_json(self) -> dict[str, Any]:
        """The result as JSON data (SI units)."""
        raise NotImplementedError(f"{type(self).__name__} has no file form")

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Any:
        """The result :meth:`to_json` wrote as ``data``."""
        raise NotImplementedError(f"{cls.__name__} has no file form")

    def json_text(self, provenance: Mapping[str, Any] | None = None) -> str:
        """:meth:`to_json` as strict JSON text (no NaN), as :meth:`write_json` writes it.

        ``provenance`` (see :func:`provenance`) is added as the last key,
        ``"provenance"``: everything before it depends only on the inputs.
        """
        return json_text(self.to_json(), provenance)

    def write_json(self, path: Path | str, provenance: Mapping[str, Any] | None = None) -> Path:
        """Write :meth:`to_json` to ``path`` as strict JSON, atomically, with its ``provenance``.

        ``provenance`` defaults to :func:`provenance` with no command line
        (the library was called directly).
        """
        return atomic_write(path, self.json_text(provenance if provenance is not None else _provenance()))

    def _repr_html_(self) -> str:
        return f"<pre>{html.escape(self.report())}</pre>\n{self.table().to_html()}"


def json_text(data: Mapping[str, Any], provenance: Mapping[str, Any] | None = None) -> str:
    """``data`` as strict JSON text (indent 2, no NaN), with ``provenance`` as its last key when given."""
    if provenance is not None:
        data = {**{k: v for k, v in data.items() if k != "provenance"}, "provenance": dict(provenance)}
    return json.dumps(data, indent=2, allow_nan=False) + "\n"


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def _provenance() -> dict[str, Any]:
    return provenance()


def provenance(command: Sequence[str] | None = None) -> dict[str, Any]:
    """Where a file came from: graphcal's version, the command line, the time, the software under it.

    ``{"graphcal": "0.1.0", "command": "graphcal solve ds --json r.json",
    "created": "2026-12-15T01:02:03Z", "python": "3.11.7", "gtsam": "4.3...",
    "numpy": "..."}``. ``created`` is UTC to the second, or
    ``SOURCE_DATE_EPOCH`` when that is set (for byte-reproducible files).
    Every graphcal JSON file the command line writes carries it as its
    last key, ``"provenance"``; it is the only part of the file that
    changes between two runs of one command on one input.
    """
    epoch = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    when = datetime.now(timezone.utc)
    if epoch:
        try:
            if not (epoch.isascii() and epoch.isdigit()):
                raise ValueError(epoch)
            when = datetime.fromtimestamp(int(epoch), timezone.utc)
        except (ValueError, OverflowError, OSError):
            raise GraphcalError(f"SOURCE_DATE_EPOCH={epoch!r}: not a Unix time in whole seconds (unset it, or give "
                                "one such as 1767225600)") from None
    return {
        "graphcal": __version__,
        "command": shlex.join(command) if command is not None else None,
        "created": when.strftime("%Y-%m-%dT%H:%M:%SZ"),
        "python": platform.python_version(),
        "gtsam": _version("gtsam"),
        "numpy": _version("numpy"),
    }


# ------------------------------------------------------- fields <-> JSON data
def plain(value: Any) -> Any:
    """``value`` as JSON data: arrays and tuples as lists, dataclasses as objects of their fields,
    a float that is not finite as None."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


_T = TypeVar("_T")


def _typed(hint: Any, value: Any) -> Any:
    """JSON data ``value`` as the annotated type ``hint`` (the inverse of :func:`plain`)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        return _typed(options[0], value) if len(options) == 1 else value
    if hint is float:
        return math.nan if value is None else float(value)
    if hint is int:
        return int(value)
    if hint is np.ndarray:  # integers stay integers (row numbers, target ids)
        array = np.array(_nan_lists(value))
        return array if array.dtype.kind in "iub" else array.astype(float)
    if dataclasses.is_dataclass(hint):
        return dataclass_from(hint, value)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_typed(args[0], v) for v in value)
        return tuple(_typed(a, v) for a, v in zip(args, value, strict=True)) if args else tuple(value)
    if origin in (dict, Mapping, typing.Mapping) or (isinstance(origin, type) and issubclass(origin, Mapping)):
        key, item = args if args else (Any, Any)
        return {(int(k) if key is int else k): _typed(item, v) for k, v in value.items()}
    if origin is list:
        return [_typed(args[0], v) for v in value] if args else list(value)
    return value


def _nan_lists(value: Any) -> Any:
    if isinstance(value, list):
        return [_nan_lists(v) for v in value]
    return math.nan if value is None else value


def dataclass_from(cls: type[_T], data: Mapping[str, Any], **given: Any) -> _T:
    """An instance of the dataclass ``cls`` from the JSON data of its fields (:func:`plain`), each converted by its
    annotation; a field ``data`` lacks keeps its default, and ``given`` fields are used as they are."""
    hints = typing.get_type_hints(cls)
    values = dict(given)
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if f.name not in values and f.name in data:
            values[f.name] = _typed(hints[f.name], data[f.name])
    return cls(**values)
