"""Heavy libraries imported on first use: the solve path builds no table and pays no pandas import.

``from graphcal.lazy import pandas as pd`` binds a stand-in; the first
attribute access (``pd.DataFrame``) imports pandas (about 0.3 s with
pyarrow) and every later one is the real module's attribute. A module
whose every use of pandas builds a table (``table()``, a summary, a CSV
reader of its own) imports pandas directly; the modules on the path of
``graphcal solve`` (the dataset loader, the result) use this.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any


class LazyModule:
    """A module imported when one of its attributes is first used."""

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attr: str) -> Any:
        if self._module is None:
            self._module = importlib.import_module(self._name)
        return getattr(self._module, attr)

    def __repr__(self) -> str:
        state = "imported" if self._module is not None else "not imported yet"
        return f"<lazy module '{self._name}' ({state})>"


#: pandas, imported on first use.
pandas = LazyModule("pandas")

#: scipy.linalg (the pivoted QR of the identifiability analysis), imported on first use.
scipy_linalg = LazyModule("scipy.linalg")

#: scipy.spatial.transform (rotation vectors of the pose IK), imported on first use: the solve path reaches
#: graphcal.robot.ik (the data-chosen fixed set) without needing it, and scipy costs it about 30 MiB.
scipy_transform = LazyModule("scipy.spatial.transform")

#: the solve (and with it GTSAM), imported when a prediction first solves: ``graphcal program`` predicts a
#: program of a robot with a default fixed set without it (:func:`graphcal.studies.program_plan.linear_prediction`).
estimation_solve = LazyModule("graphcal.estimation.solve")
#: the solve's set-up decision (imports GTSAM), for the planning that predicts through the solve
estimation_graph = LazyModule("graphcal.estimation.graph")

#: urdf_parser_py's modules (and with them lxml), imported when a URDF is read.
urdf_parser = LazyModule("urdf_parser_py.urdf")
urdf_xml_reflection = LazyModule("urdf_parser_py.xml_reflection")

#: matplotlib's Figure and its Agg canvas (graphcal.figures), imported when the first figure is drawn.
matplotlib_figure = LazyModule("matplotlib.figure")
matplotlib_agg = LazyModule("matplotlib.backends.backend_agg")
