"""Regenerate the bundled datasets: ``python datasets/regenerate.py [NAME ...]`` (default: all).

Each bundled dataset is a shadow-robot simulation (graphcal.simulate) with
a fixed seed, so this script reproduces the committed files exactly.
"""

from __future__ import annotations

import sys
from pathlib import Path

from graphcal.simulation.shadow import THESIS_TABLE_5_2, THESIS_TABLE_5_2_FIXTURE, SimulationSpec, simulate

HERE = Path(__file__).resolve().parent

BUNDLED = {
    # IRB140 with the errors the thesis identified on the real robot (Table 5.2),
    # the fixture guess off by Table 5.2's fixture deviation, 100 urad encoder noise.
    "irb140_table52": SimulationSpec(
        robot="irb140",
        n_poses=400,
        noise=1e-4,
        seed=52,
        errors=THESIS_TABLE_5_2,
        fixture_guess_offset=THESIS_TABLE_5_2_FIXTURE,
    ),
    # IRB 6640 with random errors (seeded), its gimbal on the built-in two-axis positioner moved to a
    # 3 x 4 grid of tilt and turn stations (20 poses each), the positioner off nominal by random
    # errors of 1 mm and 2 mrad; 100 urad encoder noise on the robot's and the positioner's joints.
    "irb6640_positioner": SimulationSpec(
        robot="irb6640",
        n_poses=240,
        noise=1e-4,
        seed=6640,
        positioner="positioner2",
        positioner_noise=1e-4,
    ),
}


def main(names: list[str]) -> None:
    for name, spec in BUNDLED.items():
        if names and name not in names:
            continue
        simulate(spec).write(HERE / name, overwrite=True)
        print(f"wrote {HERE / name}")


if __name__ == "__main__":
    main(sys.argv[1:])
