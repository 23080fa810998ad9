"""What any poses could identify at a set-up: the best recorded poses of many random reachable ones.

A program's spirals are one way to visit the sphere a fixture and rod give. To know how far a
better program could go, :func:`reachable_bound` draws random joint positions, moves each onto the
sphere (:func:`graphcal.robot.ik.project_to_sphere`), keeps those a ball-bar can take (inside the joint
limits less a margin, the tool's tilt from the rod inside the cardan limit, the ball above the floor,
the arm configuration of the programs), and chooses the ``poses`` of them with the smallest largest
std / target, the same greedy rank-one choice the programs' recorded targets get
(:func:`graphcal.studies.pose_choice.greedy_choice`). The poses need not form a path, so the result
bounds what a program of ``poses`` poses can reach there (as far as the greedy choice finds it), not
what one does. SI units: m, rad.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from graphcal.errors import GraphcalError
from graphcal.program.tracking import _arm_sign
from graphcal.robot.ik import project_to_sphere
from graphcal.robot.kinematics import link_frames, tool_positions
from graphcal.robot.model import RobotModel
from graphcal.studies.pose_choice import greedy_choice, sphere_rows


@dataclass(frozen=True)
class PoseBound:
    """The chosen poses of :func:`reachable_bound` and what they predict."""

    joints: np.ndarray  #: (poses, n) rad, the chosen poses
    pool: int  #: the reachable poses they were chosen from
    std: Mapping[str, float]  #: predicted std per target name (m or rad)
    ratio: Mapping[str, float]  #: std / target per target name

    @property
    def worst(self) -> tuple[str, float]:
        """The name with the largest std / target, and that ratio."""
        name = max(self.ratio, key=self.ratio.__getitem__)
        return name, float(self.ratio[name])


def reachable_poses(model: RobotModel, fixture: Sequence[float], rod_length: float, n_draws: int,
                    cardan_limit: float, seed: int = 0, limit_margin: float = 0.02, floor: float = 0.05,
                    arm_sign: float = 1.0) -> np.ndarray:
    """Joint positions (M, n) rad on the sphere of ``rod_length`` m about ``fixture`` from ``n_draws``
    uniform random draws inside the joint limits: those that converge onto it within the limits less
    ``limit_margin`` rad, with the tool z axis within ``cardan_limit`` rad of the rod (ball -> fixture),
    the ball above ``floor`` m and the arm configuration ``arm_sign`` (:func:`graphcal.program.tracking._arm_sign`)."""
    rng = np.random.default_rng(seed)
    lower, upper = np.asarray(model.lower), np.asarray(model.upper)
    q = lower + (upper - lower) * rng.random((n_draws, model.n_joints))
    q, on = project_to_sphere(model, q, np.asarray(fixture, dtype=float), rod_length)
    keep = on & np.all((q >= lower + limit_margin) & (q <= upper - limit_margin), axis=1)
    q = q[keep]
    ball = tool_positions(model, q)
    rod = np.asarray(fixture, dtype=float) - ball
    rod /= np.linalg.norm(rod, axis=1)[:, None]
    tilt = np.arccos(np.clip(np.sum(link_frames(model, q)[:, -1, :3, 2] * rod, axis=1), -1.0, 1.0))
    return q[(tilt <= cardan_limit) & (ball[:, 2] > floor) & (_arm_sign(model, q) == arm_sign)]


def reachable_bound(model: RobotModel, fixture: Sequence[float], rod_length: float, poses: int,
                    targets: Mapping[str, float], noise: float = 1e-4, cardan_limit: float = 0.65,
                    n_draws: int = 200_000, seed: int = 0) -> PoseBound:
    """The ``poses`` of the reachable poses (:func:`reachable_poses`) with the smallest largest std / target.

    ``targets``: std to reach per name (m or rad): robot parameters, which are the free set of the
    prediction, and ``fixture0_x/y/z``. A tenth of the budget is drawn at random first, as
    :func:`graphcal.studies.pose_choice.choose_recorded` spreads its first tenth.
    """
    names = [n for n in targets if not n.startswith("fixture")]
    q = reachable_poses(model, fixture, rod_length, n_draws, cardan_limit, seed)
    if q.shape[0] < poses:
        raise GraphcalError(f"only {q.shape[0]} of {n_draws} random poses are reachable at fixture {list(fixture)} m "
                            f"(rod {rod_length} m, cardan limit {cardan_limit} rad); {poses} asked for")
    rows = sphere_rows(model, q, fixture, names, noise)
    columns = names + [f"fixture0_{a}" for a in "xyz"]
    goal = np.array([targets.get(c, np.inf) for c in columns])
    wanted = [i for i, g in enumerate(goal) if np.isfinite(g)]
    first = np.random.default_rng(seed + 1).choice(q.shape[0], max(poses // 10, len(columns)), replace=False)
    chosen = greedy_choice(rows, poses, wanted, np.where(np.isfinite(goal), goal, 1.0) ** -2.0, first)
    std = np.sqrt(np.diag(np.linalg.inv(rows[chosen].T @ rows[chosen])))
    return PoseBound(joints=q[chosen], pool=int(q.shape[0]),
                     std={c: float(std[i]) for i, c in enumerate(columns)},
                     ratio={columns[i]: float(std[i] / goal[i]) for i in wanted})
