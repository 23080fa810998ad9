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
