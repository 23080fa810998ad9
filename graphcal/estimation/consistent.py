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


def exact_dataset(dataset: Dataset, truth: RobotModel, centres: dict[int, np.ndarray], rod: float) -> Dataset:
    """The dataset's poses moved (least joint motion) onto the truth's spheres (or into its
    sockets): noise-free readings."""
    q = np.array(dataset.q)
    kinds = {f.id: f.kind for f in dataset.fixtures}
    for fid, c in centres.items():
        sel = dataset.fixture_id == fid
        if kinds[fid] == "socket":  # the ball exactly in the socket
            q[sel], ok = position_ik(truth, np.broadcast_to(c, (int(sel.sum()), 3)), q[sel], tol=1e-12)
        else:
            q[sel], ok = project_to_sphere(truth, q[sel], c, rod)
        if not ok.all():
            raise SolveError(f"{dataset.path}: could not place {int((~ok).sum())} poses on the sphere")

    return replace(dataset, q=readonly(q), q_measured=readonly(q), dynamics=None, torques=None)
