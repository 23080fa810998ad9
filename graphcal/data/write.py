"""The one writer of the dataset contract: a :class:`~graphcal.data.dataset.Dataset` as a directory.

:func:`write_dataset` writes ``experiment.toml`` (the dataset's experiment
mapping, as TOML) and ``poses.csv`` (:func:`poses_text`) into a new
directory that appears under its name only when complete
(:func:`graphcal.io.atomic_directory`: all or none). Numbers are written as
``repr`` of the float, the shortest text that reads back as the same float,
so :func:`~graphcal.data.dataset.load_dataset` of the directory gives the
dataset's arrays bit for bit. The columns: ``q1..qn`` (the readings),
``fixture`` with several fixtures, ``tau1..taun`` when the dataset has
torques, ``dq1..dqn`` when it has velocities, then its other columns as
text; an experiment's needed columns
(:meth:`graphcal.data.experiment.Experiment.columns`, which the recording
store asks of a client's header) come first, in this order.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np
import tomli_w

from graphcal.data.dataset import Dataset
from graphcal.data.experiment import EXPERIMENT, POSES
from graphcal.errors import GraphcalError
from graphcal.io import atomic_directory

#: Characters that make a CSV cell need quotes (the reader would split or end the row at them).
_SPECIAL = (",", '"', "\r", "\n")


def csv_cell(text: str) -> str:
    """``text`` as one CSV cell: quoted (quotes doubled) when it holds a comma, a quote or a line break."""
    if any(c in text for c in _SPECIAL):
        return '"' + text.replace('"', '""') + '"'
    return text


def csv_line(cells: Iterable[str]) -> str:
    """One CSV record (its cells joined by commas), with its line end."""
    return ",".join(csv_cell(c) for c in cells) + "\n"


def experiment_text(experiment: Mapping, comment: str | None = None) -> str:
    """experiment.toml's text: ``comment`` (each line after a ``#``), then the tables as TOML."""
    head = "".join(f"# {line}\n" for line in comment.splitlines()) if comment else ""
    try:
        return head + tomli_w.dumps(dict(experiment))
    except TypeError as exc:
        raise GraphcalError(f"experiment: cannot be written as TOML ({exc})") from None


def poses_columns(dataset: Dataset) -> list[str]:
    """The header :func:`poses_text` writes."""
    n = dataset.robot.n_joints
    header = [f"q{i + 1}" for i in range(n)] + (["fixture"] if len(dataset.fixtures) > 1 else [])
    if dataset.e is not None:
        header += [f"e{j + 1}" for j in range(dataset.e.shape[1])]
    if dataset.torques is not None:
        header += [f"tau{i + 1}" for i in range(n)]
    if dataset.velocities is not None:
        header += [f"dq{i + 1}" for i in range(n)]
    return header + list(dataset.extra_text)


def poses_text(dataset: Dataset) -> str:
    """poses.csv's text: the header, then one row per pose (readings, not the compliance-corrected ``q``)."""
    blocks: list[list[str]] = [[repr(float(v)) for v in row] for row in dataset.q_measured]
    if len(dataset.fixtures) > 1:
        for row, fid in zip(blocks, dataset.fixture_id, strict=True):
            row.append(str(int(fid)))
    for values in (dataset.e, dataset.torques, dataset.velocities):
        if values is not None:
            for row, v in zip(blocks, np.asarray(values), strict=True):
                row += [repr(float(x)) for x in v]
    extra = list(dataset.extra_text.values())
    lines = [csv_line(poses_columns(dataset))]
    for k, row in enumerate(blocks):
        lines.append(csv_line([*row, *(cells[k] for cells in extra)]))
    return "".join(lines)


def write_dataset(dataset: Dataset, path: Path | str, *, overwrite: bool = False, inputs: Iterable[Path | str] = (),
                  comment: str | None = None, files: Mapping[str, str | bytes | Path] | None = None) -> Path:
    """Write ``dataset`` as the directory ``path``, all or none; returns ``path``.

    ``path`` may not be, hold or lie inside any of ``inputs`` (the files the dataset was made from); an
    existing one is replaced only with ``overwrite`` and only when it is a dataset (holds experiment.toml).
    ``comment`` heads experiment.toml; ``files`` are more files to put beside the dataset (name -> text or
    bytes; a :class:`~pathlib.Path` is copied), such as a simulation's truth or the robot file the
    experiment names.
    """
    path = Path(path)
    extra = dict(files or {})
    clash = [name for name in extra if name in (EXPERIMENT, POSES)]
    if clash:
        raise GraphcalError(f"{path}: files: '{clash[0]}' is one of the dataset's own files")
    toml = experiment_text(dataset.experiment, comment)
    with atomic_directory(path, overwrite=overwrite, inputs=inputs, marker=EXPERIMENT) as tmp:
        (tmp / EXPERIMENT).write_text(toml)
        (tmp / POSES).write_text(poses_text(dataset))
        for name, content in extra.items():
            target = tmp / name
            if isinstance(content, Path):
                shutil.copyfile(content, target)
            elif isinstance(content, bytes):
                target.write_bytes(content)
            else:
                target.write_text(content)
    return path
