"""Random damage to every input file of the commands keeps the promise (issue 15).

Each example copies undamaged inputs (made once per module), damages one of
them (lines deleted, duplicated or swapped, a truncation, a cell replaced by
odd text, random bytes, a BOM, CRLF line ends, another separator, a TOML
key or value changed, a JSON key dropped or its value replaced) and runs
the command in-process. The promise: exit status 0 or 2 (1 where a command
says so: a solve or fit that did not converge, with its outputs complete),
at most one line on stderr (a Python warning counts as a line: it would be
printed there), no traceback, no internal error, no output file (nor a
temporary one) when the command fails, and no input file changed.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import tempfile
import tomllib
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from graphcal.cli import main

from .helpers import set_cell

BUNDLED = Path(__file__).resolve().parents[1] / "datasets" / "irb140_table52"

# ------------------------------------------------------------------ damage
#: Cell texts worth trying besides random text.
ODD_TEXTS = (
    "", " ", "NaN", "nan", "inf", "-inf", "Infinity", "1e308", "-1e308", "1e999", "-0", "0", "-1", "1e-320",
    "abc", "9" * 400, "9" * 5000, "é", "∞", "１２", "0x10", "1_0", "1,5", '"', "'", "true", "null", "[]", "{}",
    "[1, 2]",
    "\x00", "\ufeff", "q1", "#", "=",
)

KINDS = (
    "delete_line", "duplicate_line", "swap_lines", "blank_line", "truncate", "cell", "key", "drop",
    "insert_bytes", "bom", "crlf", "semicolons", "tabs",
)

#: One damage: (kind, a, b, text, raw bytes); a and b pick the line, cell, key or byte.
damage = st.tuples(
    st.sampled_from(KINDS),
    st.integers(0, 2**31),
    st.integers(0, 2**31),
    st.sampled_from(ODD_TEXTS) | st.text(max_size=10),
    st.binary(min_size=1, max_size=8),
)
damages = st.lists(damage, min_size=1, max_size=2)


def _json_slots(node, depth: int = 0, out=None):
    """Every (container, key) of a parsed JSON document down to depth 4, in document order."""
    out = [] if out is None else out
    if depth > 4:
        return out
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        out.append((node, key))
        _json_slots(value, depth + 1, out)
    return out


def _json_value(text: str):
    try:
        return json.loads(text)
    except ValueError:
        return text


def _damage_json(data: bytes, kind: str, a: int, b: int, text: str) -> bytes | None:
    """A structural damage of a JSON document, or None when it does not parse (any more)."""
    try:
        doc = json.loads(data)
    except ValueError:
        return None
    slots = _json_slots(doc)
    if not slots:
        return None
    # Half the time one of the top-level keys, which the readers look at; else anywhere.
    top = [s for s in slots if s[0] is doc]
    node, key = top[a % len(top)] if b % 2 == 0 else slots[a % len(slots)]
    if kind == "drop":
        del node[key]
    elif kind == "key" and isinstance(node, dict):
        node[text] = node.pop(key)
    else:
        node[key] = _json_value(text)
    return json.dumps(doc, indent=2).encode()


def apply_damage(data: bytes, kind: str, a: int, b: int, text: str, raw: bytes, fmt: str) -> bytes:
    """``data`` (a file's bytes, format ``fmt``: csv, toml or json) with one damage done."""
    lines = data.split(b"\n")
    i, j = a % len(lines), b % len(lines)
    cell = text.encode("utf-8", "surrogatepass")
    if kind == "delete_line":
        del lines[i]
    elif kind == "duplicate_line":
        lines.insert(i, lines[i])
    elif kind == "swap_lines":
        lines[i], lines[j] = lines[j], lines[i]
    elif kind == "blank_line":
        lines.insert(i, b"")
    elif kind == "truncate":
        return data[: a % (len(data) + 1)]
    elif kind == "insert_bytes":
        k = a % (len(data) + 1)
        return data[:k] + raw + data[k:]
    elif kind == "bom":
        return b"\xef\xbb\xbf" + data
    elif kind == "crlf":
        return data.replace(b"\n", b"\r\n")
    elif kind == "semicolons":
        return data.replace(b",", b";")
    elif kind == "tabs":
        return data.replace(b",", b"\t")
    elif fmt == "json":
        out = _damage_json(data, kind, a, b, text)
        if out is not None:
            return out
        lines[i] = cell  # not JSON any more: damage the line instead
    elif fmt == "toml":
        assigned = [k for k, line in enumerate(lines) if b"=" in line and not line.lstrip().startswith(b"#")]
        if not assigned or kind == "drop":
            del lines[i]
        else:
            k = assigned[a % len(assigned)]
            key, _, value = lines[k].partition(b"=")
            if kind == "key":
                lines[k] = cell + b" =" + value
            elif b % 3 == 0:  # as written: the text may be no TOML value at all
                lines[k] = key + b"= " + cell
            else:  # as a TOML string, or a number when it is one
                try:
                    number = float(text)
                    lines[k] = key + b"= " + (cell if math.isfinite(number) else b"nan")
                except ValueError:
                    lines[k] = key + b"= " + json.dumps(text).encode()
    else:  # csv
        if kind == "drop":  # a column
            rows = [line.split(b",") for line in lines]
            width = len(rows[0])
            c = b % max(width, 1)
            lines = [b",".join(r[:c] + r[c + 1:]) if len(r) == width else b",".join(r) for r in rows]
        else:
            row = 0 if kind == "key" else i
            cells = lines[row].split(b",")
            cells[b % len(cells)] = cell
            lines[row] = b",".join(cells)
    return b"\n".join(lines)


# ------------------------------------------------------------------ inputs
@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> dict[str, Path]:
    """Undamaged inputs, made once: a dataset, clamping, friction and verification CSVs, a result JSON."""
    root = tmp_path_factory.mktemp("pristine")
    ds = root / "ds"
    ds.mkdir()
    for name in ("experiment.toml", "poses.csv", "truth.json"):
        shutil.copyfile(BUNDLED / name, ds / name)
    files = {"ds": ds, "clamping": root / "clamp.csv", "friction": root / "friction.csv",
             "verification": root / "verify.csv", "result": root / "result.json"}
    for argv in (["simulate-clamping", files["clamping"]], ["simulate-friction", files["friction"]],
                 ["simulate-verification", files["verification"], "--truth", ds, "--poses", "12"],
                 ["solve", ds, "--json", files["result"]]):
        assert main([str(a) for a in argv]) == 0, argv
    (ds / "truth.json").unlink()  # the solve's inputs only
    return files


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("damaged")


def _digests(*roots: Path) -> dict[Path, str]:
    out = {}
    for root in roots:
        for p in sorted(root.rglob("*")) if root.is_dir() else [root]:
            if p.is_file():
                out[p] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _complete(path: Path) -> None:
    """An output the command wrote is whole: it parses as its format."""
    data = path.read_bytes()
    assert data, path
    if path.suffix == ".json":
        json.loads(data)
    elif path.suffix == ".toml":
        tomllib.loads(data.decode())
    else:
        data.decode()


def check_promise(capsys, argv: list, inputs: list[Path], out_dir: Path, output: Path,
                  also_exit_1: bool) -> tuple[int, list[str]]:
    """Run ``graphcal ARGV`` in-process and assert the promise; returns the exit status and stderr lines."""
    before = _digests(*inputs)
    capsys.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            code = main([str(a) for a in argv])
        except SystemExit as stop:  # argparse's own errors
            code = stop.code
    err = capsys.readouterr().err
    lines = err.strip().splitlines() + [f"{w.category.__name__}: {w.message}" for w in caught]
    allowed = (0, 1, 2) if also_exit_1 else (0, 2)
    assert code in allowed, (code, err)
    assert len(lines) <= 1, lines
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        assert not any(out_dir.iterdir()), (err, sorted(p.name for p in out_dir.iterdir()))
    else:
        _complete(output)
    assert _digests(*inputs) == before, "an input file changed"
    return code, lines


def _copy_inputs(pristine: dict[str, Path], case: Path) -> tuple[Path, dict[str, Path]]:
    """Fresh copies of every input under ``case``: the dataset directory and ``{input name: path}``."""
    ds = case / "ds"
    shutil.copytree(pristine["ds"], ds)
    copies = {"poses.csv": ds / "poses.csv", "experiment.toml": ds / "experiment.toml"}
    for key in ("clamping", "friction", "verification", "result"):
        copies[key] = case / pristine[key].name
        shutil.copyfile(pristine[key], copies[key])
    return ds, copies


def _run_damaged(capsys, workdir: Path, pristine: dict[str, Path], command: str, target: str,
                 damage_list: list) -> tuple[int, list[str]]:
    """Copy the inputs of ``command``, damage ``target`` with each damage, run, check the promise."""
    case = Path(tempfile.mkdtemp(dir=workdir))
    try:
        out_dir = case / "out"
        out_dir.mkdir()
        ds, copies = _copy_inputs(pristine, case)
        path = copies[target]
        fmt = {"csv": "csv", "toml": "toml", "json": "json"}[path.suffix[1:]]
        data = path.read_bytes()
        for kind, a, b, text, raw in damage_list:
            data = apply_damage(data, kind, a, b, text, raw, fmt)
        path.write_bytes(data)
        r, out = copies["result"], None
        if command == "solve":
            out = out_dir / "result.json"
            argv, inputs = ["solve", ds, "--json", out], [ds]
        elif command == "clamping":
            out = out_dir / "dynamics.toml"
            argv, inputs = ["clamping", path, "--toml", out], [path]
        elif command == "friction":
            out = out_dir / "friction.json"
            argv, inputs = ["friction", path, "--json", out], [path]
        elif command == "verify":
            out = out_dir / "verify.json"
            argv, inputs = ["verify", r, copies["verification"], "--json", out], [r, copies["verification"]]
        elif command == "report":  # re-solves the pristine dataset the result names
            out = out_dir / "report.md"
            argv, inputs = ["report", r, "--markdown", out], [r, pristine["ds"]]
        else:
            out = out_dir / "robot.toml"
            argv, inputs = ["export", r, "--toml", out], [r]
        code, lines = check_promise(capsys, argv, inputs, out_dir, out,
                                    also_exit_1=command in ("solve", "friction", "report"))
        event(f"exit {code}")  # --hypothesis-show-statistics: how many damaged inputs were still accepted
        return code, lines
    finally:
        shutil.rmtree(case, ignore_errors=True)


def _settings(n: int):
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


# ------------------------------------------------------------------- tests
@_settings(100)
@given(target=st.sampled_from(["poses.csv", "experiment.toml"]), damage_list=damages)
@example(target="experiment.toml", damage_list=[("bom", 0, 0, "", b"\x00")])
@example(target="experiment.toml", damage_list=[("cell", 0, 0, "9" * 5000, b"\x00")])  # robot = 99...9
@example(target="poses.csv", damage_list=[("semicolons", 0, 0, "", b"\x00"), ("blank_line", 0, 0, "", b"\x00")])
def test_damaged_dataset_solve(capsys, workdir, pristine, target, damage_list):
    _run_damaged(capsys, workdir, pristine, "solve", target, damage_list)


@_settings(60)
@given(damage_list=damages)
@example(damage_list=[("cell", 5, 3, "0.5\x1c1", b"\x00")])  # a control character in motor_torque
def test_damaged_clamping_file(capsys, workdir, pristine, damage_list):
    _run_damaged(capsys, workdir, pristine, "clamping", "clamping", damage_list)


@_settings(50)
@given(damage_list=damages)
def test_damaged_friction_file(capsys, workdir, pristine, damage_list):
    _run_damaged(capsys, workdir, pristine, "friction", "friction", damage_list)


@_settings(80)
@given(target=st.sampled_from(["verification", "result"]), damage_list=damages)
def test_damaged_verification(capsys, workdir, pristine, target, damage_list):
    _run_damaged(capsys, workdir, pristine, "verify", target, damage_list)


@_settings(20)
@given(damage_list=damages)
@example(damage_list=[("delete_line", 5555991, 0, "", b"\x00")])  # a per-pose list one entry short
def test_damaged_result_report(capsys, workdir, pristine, damage_list):
    _run_damaged(capsys, workdir, pristine, "report", "result", damage_list)


@_settings(80)
@given(damage_list=damages)
@example(damage_list=[("bom", 0, 0, "", b"\x00")])
def test_damaged_result_export(capsys, workdir, pristine, damage_list):
    _run_damaged(capsys, workdir, pristine, "export", "result", damage_list)


# ------------------------------------------------------- found defects, pinned
def _json_edit(edit):
    def apply(path: Path) -> None:
        doc = json.loads(path.read_text())
        edit(doc)
        path.write_text(json.dumps(doc, indent=2))
    return apply


def _replace(old: str, new: str):
    def apply(path: Path) -> None:
        text = path.read_text()
        assert old in text, old
        path.write_text(text.replace(old, new, 1))
    return apply


def _raw_json(edit, literal: str):
    """``edit`` puts a marker where ``literal``, JSON that json.dumps does not write, goes."""
    def apply(path: Path) -> None:
        doc = json.loads(path.read_text())
        edit(doc, "@@")
        path.write_text(json.dumps(doc, indent=2).replace('"@@"', literal))
    return apply


def _cell(row: int, column: str, value: str):
    def apply(path: Path) -> None:
        set_cell(path, row, column, value)
    return apply


#: (id, command, damaged input, edit, fragments of the one-line error): each an internal error, a
#: Python warning or a message broken over two lines before the fix.
FOUND = [
    ("result-fixed-not-names", "report", "result",
     _json_edit(lambda doc: doc["options"]["fixed"].__setitem__(0, -1e308)),
     ["result.json", "options: 'fixed' must be a list of names"]),
    ("result-huge-integer", "report", "result",
     _raw_json(lambda doc, m: doc["parameters"]["a2"].__setitem__("estimate", m), "9" * 400),
     ["result.json", "line ", "is not a finite number"]),
    ("result-5000-digit-integer", "export", "result",
     _raw_json(lambda doc, m: doc.__setitem__("n_poses", m), "9" * 5000),
     ["result.json", "is not a finite number"]),
    ("result-infinity", "report", "result",
     _raw_json(lambda doc, m: doc["options"].__setitem__("max_iterations", m), "Infinity"),
     ["result.json", "'Infinity' is not a finite number"]),
    ("result-parameters-not-an-object", "export", "result", _json_edit(lambda doc: doc.__setitem__("parameters", 5)),
     ["result.json", "'parameters' must be an object"]),
    ("result-parameter-not-an-object", "report", "result",
     _json_edit(lambda doc: doc["parameters"].__setitem__("a2", [1])),
     ["result.json", "parameters: 'a2' must be an object"]),
    ("result-options-priors", "report", "result",
     _json_edit(lambda doc: doc["options"].__setitem__("priors", [["a2", "x", 1]])),
     ["result.json", "options: 'priors' must be a list of [name, value, sigma]"]),
    ("control-character-in-a-cell", "clamping", "clamping", _cell(5, "motor_torque", "0.5\x1c1"),
     ["clamp.csv", "row 5 (line 6), column 'motor_torque'", "'0.5\\x1c1' is not a finite number"]),
    ("toml-5000-digit-integer", "solve", "experiment.toml", _replace("noise_sigma = 0.0001",
                                                                    "noise_sigma = " + "9" * 5000),
     ["experiment.toml", "integer too long"]),
    ("verification-target-overflow", "verify", "verification", _cell(3, "target", "1e300"),
     ["verify.csv", "row 3 (line 4), column 'target'", "not an integer target id"]),
    ("verification-position-overflow", "verify", "verification", _cell(2, "px", "1e308"),
     ["verify.csv", "row 2 (line 3), column 'px'", "not a measured position"]),
]


@pytest.mark.parametrize(("command", "target", "edit", "fragments"), [f[1:] for f in FOUND],
                         ids=[f[0] for f in FOUND])
def test_found_defects_are_one_line_errors(capsys, tmp_path, pristine, command, target, edit, fragments):
    case = tmp_path / "case"
    case.mkdir()
    out_dir = case / "out"
    out_dir.mkdir()
    ds, copies = _copy_inputs(pristine, case)
    edit(copies[target])
    r = copies["result"]
    out = out_dir / ("out.toml" if command in ("clamping", "export") else "out.json")
    argv = {"solve": ["solve", ds, "--json", out], "clamping": ["clamping", copies["clamping"], "--toml", out],
            "verify": ["verify", r, copies["verification"], "--json", out],
            "report": ["report", r, "--markdown", out_dir / "r.md"], "export": ["export", r, "--toml", out]}[command]
    code, lines = check_promise(capsys, argv, [ds, *copies.values()], out_dir, out, also_exit_1=False)
    assert code == 2 and lines
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
