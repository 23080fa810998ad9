"""Plain helpers for tests (importable, unlike conftest fixtures)."""

import numpy as np


def random_joints(model, n: int, seed: int = 0) -> np.ndarray:
    """n joint vectors uniformly inside the model's limits, rad."""
    rng = np.random.default_rng(seed)
    return rng.uniform(model.lower, model.upper, (n, model.n_joints))


def set_cell(csv, row: int, column: str, value: str) -> None:
    """Overwrite one cell of a CSV file: data row ``row`` (counted from 1), column named ``column``."""
    lines = csv.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[row].split(",")
    cells[header.index(column)] = value
    lines[row] = ",".join(cells)
    csv.write_text("\n".join(lines) + "\n")


def one_line_error(capsys, argv, *needles: str) -> str:
    """Run ``graphcal ARGV`` in-process: exit status 2 and exactly one stderr line holding every needle."""
    from graphcal.cli import main

    try:
        code = main([str(a) for a in argv])
    except SystemExit as stop:  # argparse's own errors exit through SystemExit(2)
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err and "internal error" not in err, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


DH = ("a", "alpha", "d", "theta")


def raw_and_filtered(filtered):
    """A copy of the simulated dataset directory ``filtered`` beside it, named ``raw``, without its
    ``[friction]`` block (eq. 5.1 on the raw torques): ``(filtered, raw)``."""
    import shutil

    raw = filtered.parent / "raw"
    shutil.copytree(filtered, raw)
    text = (raw / "experiment.toml").read_text()
    (raw / "experiment.toml").write_text(text[: text.index("[friction]")])
    return filtered, raw


def dh_z_scores(directory) -> dict:
    """Solve the simulated dataset ``directory``; each DH parameter's (estimate - truth) / std, by name."""
    import json

    from graphcal.data.dataset import load_dataset
    from graphcal.estimation.solve import solve

    truth = np.array(json.loads((directory / "truth.json").read_text())["dh"])
    result = solve(load_dataset(directory))
    z = {}
    for name, est, std in zip(result.names, result.estimates, result.stddev, strict=True):
        kind = max((k for k in DH if name.startswith(k) and name[len(k):].isdigit()), key=len, default=None)
        if kind is not None:
            z[name] = (est - truth[int(name[len(kind):]) - 1, DH.index(kind)]) / std
    return z
