"""A dataset moved onto its constraints: where structural identifiability is judged.

Linearised at noisy readings, an exact symmetry (a base rotation against the
socket centres, the global scale) shows as a direction the residuals' noise
happens to make weakly observable. Moving every pose onto the model's sphere
(or into its socket) by the least joint motion first makes those directions
exactly null, while the poses, and so their noise model, stay the dataset's.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.data.tables import readonly
from graphcal.errors import SolveError
from graphcal.robot.ik import position_ik, project_to_sphere
from graphcal.robot.model import RobotModel
from graphcal.robot.positioner import Positioner


def exact_dataset(dataset: Dataset, truth: RobotModel, centres: dict[int, np.ndarray], rod: float,
                  positioner: Positioner | None = None) -> Dataset:
    """The dataset's poses moved (least joint motion) onto the truth's spheres (or into its
    sockets): noise-free readings. A fixture the dataset's positioner carries has its centre (in the
    positioner's last frame) carried to each pose's readings by ``positioner`` (default the dataset's)."""
    q = np.array(dataset.q)
    kinds = {f.id: f.kind for f in dataset.fixtures}
    positioner = dataset.positioner if positioner is None else positioner
    for fid, c in centres.items():
        sel = dataset.fixture_id == fid
        if positioner is not None and fid in dataset.positioner_fixtures:
            c = positioner.fixture_points(dataset.e[sel], c).centre
        if kinds[fid] == "socket":  # the ball exactly in the socket
            q[sel], ok = position_ik(truth, np.broadcast_to(c, (int(sel.sum()), 3)), q[sel], tol=1e-12)
        else:
            q[sel], ok = project_to_sphere(truth, q[sel], c, rod)
        if not ok.all():
            raise SolveError(f"{dataset.path}: could not place {int((~ok).sum())} poses on the sphere")

    return replace(dataset, q=readonly(q), q_measured=readonly(q), dynamics=None, torques=None)
