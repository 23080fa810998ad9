"""Matplotlib is imported when a figure is drawn, never when a module is imported."""

from __future__ import annotations

import pkgutil
import subprocess
import sys

import graphcal

#: Imports every module named on the command line in turn; prints the first after which matplotlib is loaded.
_PROBE = """
import importlib, sys
for name in sys.argv[1:]:
    importlib.import_module(name)
    if "matplotlib" in sys.modules:
        print(name)
        break
"""


def _modules() -> list[str]:
    return sorted(info.name for info in pkgutil.walk_packages(graphcal.__path__, "graphcal.")
                  if not info.name.startswith("graphcal.bundled") and not info.name.endswith("__main__"))


def _first_to_load_matplotlib(names: list[str]) -> str:
    run = subprocess.run([sys.executable, "-c", _PROBE, *names], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    return run.stdout.strip()


def test_no_module_imports_matplotlib_until_it_draws():
    names = _modules()
    assert ({"graphcal.dynamics.friction", "graphcal.figures", "graphcal.report.plots", "graphcal.batch.fleet"}
            <= set(names))
    assert _first_to_load_matplotlib(names) == ""


def test_drawing_a_figure_imports_matplotlib():
    # the probe can see matplotlib: drawing the first figure loads it
    probe = "import sys\nfrom graphcal.figures import new_figure\nnew_figure(1, 1)\nprint('matplotlib' in sys.modules)"
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert run.stdout.strip() == "True", run.stderr[-2000:]
