"""The recording store against the dataset loader, differentially: whatever the store acknowledges loads, and
the pose count it answers (``ok N``, and ``ready N`` on resume) is the loader's row count.

Rows and headers are valid ones with cells replaced by text drawn from the characters that CSV readers,
``str.strip`` and ``str.splitlines`` treat specially (quotes, CR, vertical tab, form feed, file/group/record
separators, NEL, the Unicode line and paragraph separators, NUL, a byte-order mark, non-ASCII digits).
Hypothesis runs derandomized: the same cases on every run.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.data.tables import read_table
from graphcal.errors import GraphcalError
from graphcal.record.store import PoseStore, RecordError

SPECIAL = ['"', "\r", "\n", "\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029", "\x00", "\ufeff",
           "\t", ";", ",", " ", "\x1b", "\uff11", "\u0663", "_"]
ALPHABET = st.sampled_from(SPECIAL + list("0123456789.-+eEnaif x"))
TOKENS = st.sampled_from(["", " ", "nan", "-inf", "1e400", "1_0", "0x10", "7.5", "-7.5", "1e-3", "3", "0", "1",
                          "2", "0.5", "\uff11", '"0"', "0\r", "\r0", "1,0"])
FUZZ = settings(derandomize=True, max_examples=300, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@pytest.fixture(scope="module")
def setups(tmp_path_factory):
    """Two recordings holding a few valid rows: one fixture without [dynamics] (its fixture and torque columns
    optional, read as numbers when there), and two fixtures with [dynamics] (both columns needed)."""
    root = tmp_path_factory.mktemp("fuzz")
    assert main(["simulate", str(root / "one"), "--poses", "6", "--seed", "3"]) == 0
    assert main(["simulate", str(root / "two"), "--poses", "6", "--seed", "2", "--gravity", "--fixture",
                 "0.45,0.0,0.15", "--fixture", "0.45,0.2,0.15"]) == 0
    taus = ",".join(f"tau{i}" for i in range(1, 7))
    out = {}
    for name, header in (("one", f"q1,q2,q3,q4,q5,q6,fixture,{taus},dq1,note"),
                         ("two", f"q1,q2,q3,q4,q5,q6,fixture,{taus},note,tau7")):
        sim = load_dataset(root / name)
        rows = []
        for k in range(sim.n_poses):
            cells = {f"q{i + 1}": repr(float(v)) for i, v in enumerate(sim.q_measured[k])}
            cells["fixture"] = str(int(sim.fixture_id[k]))
            tau = sim.torques[k] if sim.torques is not None else np.zeros(6)
            cells.update({f"tau{i + 1}": repr(float(v)) for i, v in enumerate(tau)})
            rows.append(",".join(cells.get(c, "x") for c in header.split(",")))
        store = PoseStore.open(root / f"rec-{name}", root / name / "experiment.toml")
        store.start(header)
        for row in rows:
            store.append(row)
        assert load_dataset(store.directory).n_poses == len(rows)
        out[name] = (store.directory, root / name / "experiment.toml", header, rows,
                     (store.directory / "poses.csv").read_bytes())
    return out


@st.composite
def mutated_rows(draw, setups_names=("one", "two")):
    name = draw(st.sampled_from(setups_names))
    k = draw(st.integers(0, 5))
    return name, k, draw(st.lists(st.tuples(st.integers(0, 16), st.one_of(TOKENS, st.text(ALPHABET, max_size=6)),
                                            st.sampled_from(["replace", "prefix", "suffix"])),
                                  min_size=1, max_size=3))


def _mutate(row: str, edits) -> str:
    cells = row.split(",")
    for where, text, how in edits:
        j = where % len(cells)
        cells[j] = {"replace": text, "prefix": text + cells[j], "suffix": cells[j] + text}[how]
    return ",".join(cells)


def _loads(directory: Path) -> int | None:
    try:
        return load_dataset(directory).n_poses
    except GraphcalError:
        return None


@FUZZ
@given(case=mutated_rows(), cut=st.integers(1, 400))
def test_an_acknowledged_row_loads_and_every_count_is_the_loaders(setups, tmp_path_factory, case, cut):
    name, k, edits = case
    directory, experiment, _, rows, base = setups[name]
    line = _mutate(rows[k], edits)
    poses = directory / "poses.csv"
    poses.write_bytes(base)
    store = PoseStore.open(directory, experiment)
    n = store.n_poses
    assert n == len(rows) == _loads(directory)
    try:
        assert store.append(line) == n + 1
        acknowledged = True
    except RecordError:
        acknowledged = False
    stored = poses.read_bytes()
    event("acknowledged" if acknowledged else "refused")
    if acknowledged:
        dataset = load_dataset(directory)  # every acknowledged row loads ...
        assert dataset.n_poses == n + 1  # ... as one more row
        cells = [c.strip() for c in line.split(",")]
        assert dataset.q_measured[-1].tolist() == [float(c) for c in cells[:6]]
        assert PoseStore.open(directory, experiment).n_poses == n + 1  # the resume's ready N
    else:
        assert stored == base  # a refused row writes nothing
    # the loader on the row as sent: a row the loader reads as one more pose is acknowledged (the store refuses
    # more only for a quote, which the loader reads as a quoted cell, or a CR or LF, which end its row)
    scratch = tmp_path_factory.getbasetemp() / f"scratch-{name}"
    if not scratch.exists():
        shutil.copytree(directory, scratch)
    (scratch / "poses.csv").write_bytes(base + line.encode("utf-8", "surrogatepass") + b"\n")
    if not any(c in line for c in '"\r\n'):
        assert (_loads(scratch) == n + 1) == acknowledged, repr(line)
    # a server killed while writing the row: any prefix of it on disk, without its line end; the resume
    # keeps it only when it is a complete row, and answers the loader's count
    if acknowledged:
        written = stored[len(base):-1]
        (scratch / "poses.csv").write_bytes(base + written[:min(cut, len(written))])
        ready = PoseStore.open(scratch, experiment).n_poses
        assert ready == _loads(scratch)
        if cut >= len(written):
            assert ready == n + 1


@FUZZ
@given(extra=st.lists(st.one_of(st.text(ALPHABET, max_size=5), st.sampled_from(["note", '"note', "no\rte", " x "])),
                      min_size=1, max_size=3))
def test_an_accepted_header_is_the_header_the_loader_reads(setups, tmp_path_factory, extra):
    directory, experiment, header, rows, _ = setups["one"]
    out = tmp_path_factory.mktemp("header")
    store = PoseStore.open(out / "rec", experiment)
    line = ",".join([*header.split(",")[:6], *extra])
    try:
        store.start(line)
    except RecordError:
        assert not (out / "rec" / "poses.csv").exists()
        return
    assert tuple(read_table(out / "rec" / "poses.csv", "", allow_empty=True).header) == store.header
    row = ",".join([*rows[0].split(",")[:6], *["x"] * (len(store.header) - 6)])
    try:
        store.append(row)
    except RecordError:  # an extra column the loader reads as numbers ('fixture', all of 'tau1'..'tau6')
        assert {"fixture", "tau1"} & set(store.header)
        return
    dataset = load_dataset(out / "rec")
    assert dataset.n_poses == 1 and set(dataset.extra_text) == set(store.header[6:])
    assert PoseStore.open(out / "rec", experiment).n_poses == 1
