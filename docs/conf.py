"""Sphinx configuration of graphcal's documentation site: python -m sphinx -W -b html docs docs/_build/html

Offline: no intersphinx inventories are fetched; references to numpy, pandas, GTSAM and the standard
library are not resolved (``nitpick_ignore_regex``), graphcal's own are and must be. The notebooks are
copied from ../notebooks and executed at build time (myst-nb); a failing cell fails the build.
"""

from __future__ import annotations

import pkgutil
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import factors  # noqa: E402
import graphcal  # noqa: E402

project = "graphcal"
author = "graphcal developers"
copyright = "2026, graphcal developers"  # noqa: A001 - Sphinx's name
version = release = graphcal.__version__

extensions = [
    "myst_nb",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinxarg.ext",
]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "**.ipynb_checkpoints", "examples/*.py"]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# the notebooks, executed as they are (stored without outputs); a cell that raises fails the build
nb_execution_mode = "force"
nb_execution_timeout = 180
nb_execution_raise_on_error = True
nb_execution_show_tb = True

autosummary_generate = True
templates_path = ["_templates"]
autodoc_default_options = {"members": True, "show-inheritance": False}
autodoc_typehints = "none"  # numpydoc's Parameters sections say the types and units
numpydoc_show_class_members = False
numpydoc_validation_checks: set[str] = set()  # tests/test_docs_site.py: every public name has a docstring

nitpicky = True
# the vendored contract's JSON examples carry // comments, which the JSON lexer refuses: shown unhighlighted
suppress_warnings = ["misc.highlighting_failure"]
nitpick_ignore_regex = [
    (r"py:.*", r"(np|numpy|pd|pandas|gtsam|scipy|matplotlib|Figure|Path|pathlib)\b.*"),
    (r"py:.*", r"(array|ndarray|array-like|optional|callable|sequence|mapping|iterable|dict|list|tuple|str|int|"
               r"float|bool|None|object|bytes|type|Any|Mapping|Sequence|Iterable|Callable|Literal)\b.*"),
    (r"py:.*", r"\(?\d.*"),  # shapes such as (N, 3)
    (r"py:.*", r".*\b(m|rad|N m|deg|mm|um|mrad|rad/s|urad)\b.*"),  # units in type fields
    # Docstrings name graphcal's internal modules and helpers (graphcal.estimation.priors, track_ik, ...):
    # the site documents the public API (graphcal.__all__) and the factors package, so those names show as
    # code. A reference to a public name that does not resolve still fails the build.
    (r"py:.*", r"graphcal\.(batch|cell|cli|data|dynamics|estimation|program|report|robot|simulation|studies|"
               r"verification|protocol|io|units|figures|lazy|progress|errors)\..*"),
    (r"py:.*", r"_?[a-z][a-z0-9_]*|_?[A-Z][A-Z0-9_]+|_?[A-Z][A-Za-z0-9]*"),  # bare names of internals
]

html_theme = "pydata_sphinx_theme"
html_title = f"graphcal {release}"
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
html_static_path: list[str] = []


def _write_api_index() -> None:
    """api/index.rst from ``graphcal.__all__`` and the factors modules: no public name can be left out."""
    names = [n for n in graphcal.__all__ if not n.startswith("_")]
    modules = sorted(f"factors.{m.name}" for m in pkgutil.iter_modules(factors.__path__))
    text = ["API reference", "=============", "",
            "Everything ``import graphcal`` offers (``graphcal.__all__``), and the GTSAM factors of the",
            "``factors`` package. Units and array shapes are in each docstring.", "",
            ".. currentmodule:: graphcal", "", ".. autosummary::", "   :toctree: generated", "",
            *[f"   {n}" for n in names], "", "The recording client", "--------------------", "",
            "For a controller bridge that streams joint readings to ``graphcal record``.", "",
            ".. currentmodule:: graphcal.record", "", ".. autosummary::", "   :toctree: generated", "",
            "   Client", "", "The factors package", "-------------------", "",
            ".. currentmodule:: factors", "",
            ".. autosummary::", "   :toctree: generated", "",
            *[f"   {m.split('.')[1]}" for m in modules], ""]
    target = HERE / "api" / "index.rst"
    target.parent.mkdir(exist_ok=True)
    if not target.is_file() or target.read_text() != "\n".join(text):
        target.write_text("\n".join(text))


_write_api_index()


def _copy_notebooks(app) -> None:
    """The notebooks live in ../notebooks (the tests run them there); the site renders copies."""
    target = HERE / "examples"
    target.mkdir(exist_ok=True)
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        shutil.copy2(nb, target / nb.name)


def setup(app) -> None:
    app.connect("builder-inited", _copy_notebooks)
