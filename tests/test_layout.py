"""The architecture stays as drawn in the README: cheap command-line start, small modules, a public API, a complete
wheel."""

from __future__ import annotations

import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import graphcal

ROOT = Path(__file__).resolve().parents[1]
#: Lines a module may have.
MAX_MODULE_LINES = 600
HEAVY = ("gtsam", "pandas", "matplotlib", "scipy", "pyarrow", "factors")


def test_building_the_parser_loads_no_heavy_module():
    code = (
        "import sys\n"
        "from graphcal.cli import build_parser\n"
        "build_parser().format_help()\n"
        f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "", f"building the parser imported: {proc.stdout.strip()}"


def test_help_runs_and_lists_every_command():
    proc = subprocess.run([sys.executable, "-m", "graphcal", "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    for command in ("info", "solve", "report", "identifiability", "sensitivity", "simulate", "program", "clamping",
                    "friction", "simulate-clamping", "simulate-friction", "import-sockets", "crossval", "verify",
                    "simulate-verification", "batch", "fleet", "export"):
        assert re.search(rf"^    {re.escape(command)}(\s|$)", proc.stdout, re.M), command


def test_no_module_over_the_size_limit():
    sizes = {p.relative_to(ROOT).as_posix(): len(p.read_text().splitlines())
             for top in ("graphcal", "factors") for p in (ROOT / top).rglob("*.py")
             if "bundled" not in p.parts}
    assert len(sizes) > 30
    too_big = {name: n for name, n in sizes.items() if n > MAX_MODULE_LINES}
    assert not too_big, f"modules over {MAX_MODULE_LINES} lines: {too_big}"


def test_import_graphcal_is_cheap_and_every_public_name_resolves():
    proc = subprocess.run(
        [sys.executable, "-c", f"import sys, graphcal; print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"],
        capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == "", proc.stdout + proc.stderr
    assert len(graphcal.__all__) >= 20
    for name in graphcal.__all__:
        assert getattr(graphcal, name) is not None, name
    assert callable(graphcal.solve) and callable(graphcal.load_dataset)
    with pytest.raises(AttributeError):
        graphcal.no_such_name  # noqa: B018


def test_the_wheel_holds_every_subpackage_and_data_file(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(tmp_path),
                           str(ROOT)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (wheel,) = tmp_path.glob("graphcal-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    packages = [p.parent.relative_to(ROOT).as_posix() for top in ("graphcal", "factors")
                for p in (ROOT / top).rglob("__init__.py") if "bundled" not in p.parts]
    assert {"graphcal", "graphcal/cli", "graphcal/estimation", "factors"} <= set(packages)
    missing = [f"{pkg}/__init__.py" for pkg in packages if f"{pkg}/__init__.py" not in names]
    assert not missing, f"packages missing from the wheel: {missing}"
    modules = [p.relative_to(ROOT).as_posix() for top in ("graphcal", "factors") for p in (ROOT / top).rglob("*.py")
               if "bundled" not in p.parts]
    assert not [m for m in modules if m not in names]
    robots = [f"graphcal/robot/builtin/{p.name}" for p in (ROOT / "graphcal/robot/builtin").glob("*.toml")]
    bundled = [f"graphcal/bundled/{p.relative_to(ROOT / 'datasets').as_posix()}"
               for p in (ROOT / "datasets").glob("*/*") if p.suffix in (".toml", ".csv", ".json")]
    assert robots and bundled
    assert not [f for f in robots + bundled if f not in names]


#: One forbidden import per contract in pyproject.toml: (file, import line, contract name it must break).
FORBIDDEN = [
    ("graphcal/robot/model.py", "import graphcal.estimation.solve", "Stages form one-way layers"),
    ("graphcal/estimation/fit_report.py", "from graphcal.estimation.result import CalibrationResult",
     "Sibling modules inside each stage have no import cycles"),
    ("factors/sphere.py", "import pandas", "factors knows no robot"),
    ("graphcal/data/tables.py", "import argparse", "argparse only in graphcal.cli"),
    ("graphcal/report/document.py", "import gtsam", "gtsam and factors only behind graphcal.estimation"),
    ("graphcal/studies/crossval.py", "import matplotlib.pyplot", "matplotlib only in graphcal.figures"),
    # the leaf modules a list of forbidden importers once left out: the protected contract holds them too
    ("graphcal/progress.py", "import gtsam", "gtsam and factors only behind graphcal.estimation"),
    ("graphcal/lazy.py", "import factors.sphere", "gtsam and factors only behind graphcal.estimation"),
    ("graphcal/robot/model.py", "from graphcal import solve", "No stage imports the root package"),
    ("graphcal/report/document.py", "import graphcal", "No stage imports the root package"),
]


def _lint_imports(root: Path) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("lint-imports")
    return subprocess.run([str(exe)], cwd=root, capture_output=True, text=True, timeout=120,
                          env={"PATH": str(exe.parent), "PYTHONPATH": str(root), "HOME": str(root)})


@pytest.fixture(scope="module")
def tree_copy(tmp_path_factory) -> Path:
    import shutil

    root = tmp_path_factory.mktemp("tree")
    for name in ("graphcal", "factors"):
        shutil.copytree(ROOT / name, root / name, symlinks=True, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", root / "pyproject.toml")
    proc = _lint_imports(root)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return root


@pytest.mark.parametrize(("path", "line", "contract"), FORBIDDEN, ids=[c for _, _, c in FORBIDDEN])
def test_each_contract_fails_on_a_forbidden_import(tree_copy, path, line, contract):
    target = tree_copy / path
    original = target.read_text()
    key = "from __future__ import annotations\n"
    assert key in original
    target.write_text(original.replace(key, key + line + "\n", 1))
    try:
        proc = _lint_imports(tree_copy)
    finally:
        target.write_text(original)
    assert proc.returncode != 0
    broken = [ln for ln in proc.stdout.splitlines() if ln.endswith("BROKEN")]
    assert any(contract in ln for ln in broken), proc.stdout


def test_the_vendored_dataset_contract_matches_the_shared_one():
    """docs/dataset-format.md is the project's copy of the fixed contract; beside ../shared it must be identical."""
    ours = ROOT / "docs" / "dataset-format.md"
    assert "poses.csv" in ours.read_text() and "experiment.toml" in ours.read_text()
    shared = ROOT.parent / "shared" / "dataset-format.md"
    if not shared.is_file():
        pytest.skip("no ../shared beside the repository (a user's clone): nothing to compare with")
    assert ours.read_bytes() == shared.read_bytes(), "docs/dataset-format.md differs from ../shared/dataset-format.md"


@pytest.mark.parametrize("argv",
                         [["solve", "irb140_table52", "--json", "r.json"], ["simulate", "sim", "--poses", "50"]],
                         ids=["solve", "simulate"])
def test_solve_and_simulate_import_no_module_they_do_not_need(argv, tmp_path):
    """`graphcal solve DS --json OUT` and `graphcal simulate` import neither pandas, matplotlib nor scipy
    (issue 16: each costs start-up time and memory; scipy alone about 30 MiB)."""
    code = (
        "import sys\n"
        "from graphcal.cli import main\n"
        f"code = main({argv!r})\n"
        "print(code, ' '.join(m for m in ('pandas', 'matplotlib', 'scipy', 'pyarrow') if m in sys.modules))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "0", proc.stdout.strip().splitlines()[-1]


#: the only modules that import by a name in a string (the root package's lazy names, the lazy stand-ins)
STRING_IMPORTERS = {"graphcal/__init__.py", "graphcal/lazy.py"}


def test_no_module_imports_by_a_string():
    """An import written as a string (``importlib.import_module``, ``__import__``, ``LazyModule(...)``) is one
    the import contracts cannot see: only the root package's lazy names and graphcal.lazy's stand-ins do it."""
    import ast

    found = []
    for path in sorted((ROOT / "graphcal").rglob("*.py")):
        name = str(path.relative_to(ROOT))
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call):
                f = node.func
                called = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                if called in ("import_module", "__import__", "LazyModule") and name not in STRING_IMPORTERS:
                    found.append(f"{name}:{node.lineno}: {called}")
    assert not found, found


def test_every_subpackage_docstring_names_its_modules():
    """A new module is named in its subpackage's docstring, so the map a reader opens first stays true."""
    import ast

    stale = {}
    for init in sorted((ROOT / "graphcal").glob("*/__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        missing = [p.stem for p in sorted(init.parent.glob("*.py"))
                   if p.stem != "__init__" and not re.search(rf"``{p.stem}``", doc)]
        if missing:
            stale[init.parent.name] = missing
    assert not stale, f"subpackage docstrings that do not name their modules: {stale}"
