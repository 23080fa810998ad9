"""The protocol every graphcal result object speaks.

- ``report() -> str``: the plain-text report (lmfit's ``fit_report`` in spirit);
- ``table() -> pandas.DataFrame``: the numbers behind it, one row per item;
- ``_repr_html_() -> str``: how a notebook shows it (the report, then the table);
- ``to_json() -> dict`` and ``write_json(path)``: where the result has a file form
  (strict JSON: no NaN, written atomically).

:class:`Reportable` gives ``_repr_html_`` and ``write_json`` from the other
three; a result class defines ``report``, ``table`` and, where it has a file
form, ``to_json``.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from graphcal.io import atomic_write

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

    def json_text(self) -> str:
        """:meth:`to_json` as strict JSON text (no NaN), as :meth:`write_json` writes it."""
        return json.dumps(self.to_json(), indent=2, allow_nan=False) + "\n"

    def write_json(self, path: Path | str) -> Path:
        """Write :meth:`to_json` to ``path`` as strict JSON, atomically."""
        return atomic_write(path, self.json_text())

    def _repr_html_(self) -> str:
        return f"<pre>{html.escape(self.report())}</pre>\n{self.table().to_html()}"
