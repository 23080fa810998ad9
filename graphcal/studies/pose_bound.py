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

import copy
import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from graphcal.cell.check import clear_poses
from graphcal.cell.description import Cell
from graphcal.errors import GraphcalError
from graphcal.program.configurations import turnable
from graphcal.program.options import ProgramError, ProgramOptions
from graphcal.program.program import Program
from graphcal.program.scatter import pass_docks, reachable_poses, scatter_program, tour_order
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


def reachable_bound(model: RobotModel, fixture: Sequence[float], rod_length: float, poses: int,
                    targets: Mapping[str, float], noise: float = 1e-4, cardan_limit: float = 0.65,
                    n_draws: int = 200_000, seed: int = 0) -> PoseBound:
    """The ``poses`` of the reachable poses (:func:`reachable_poses`) with the smallest largest std / target.

    ``targets``: std to reach per name (m or rad): robot parameters, which are the free set of the
    prediction, and ``fixture0_x/y/z``. A tenth of the budget is drawn at random first, as
    :func:`graphcal.studies.pose_choice.choose_recorded` spreads its first tenth.
    """
    chooser = PoseChooser.drawn(model, fixture, rod_length, poses, targets, noise, n_draws, cardan_limit, seed)
    return chooser.bound(chooser.choose(poses, chooser.first(poses, seed)))


class PoseChooser:
    """The greedy choice among pool poses ``q`` for the smallest largest std / target."""

    def __init__(self, model: RobotModel, q: np.ndarray, fixture: Sequence[float], targets: Mapping[str, float],
                 noise: float) -> None:
        names = [n for n in targets if not n.startswith("fixture")]
        self.q = q
        self.rows = sphere_rows(model, q, fixture, names, noise)
        self.columns = names + [f"fixture0_{a}" for a in "xyz"]
        self.goal = np.array([targets.get(c, np.inf) for c in self.columns])
        self.wanted = [i for i, g in enumerate(self.goal) if np.isfinite(g)]

    @classmethod
    def drawn(cls, model: RobotModel, fixture: Sequence[float], rod_length: float, poses: int,
              targets: Mapping[str, float], noise: float, n_draws: int, cardan_limit: float, seed: int,
              limit_margin: float = 0.02, cell: Cell | None = None, clearance: float = 0.0) -> "PoseChooser":
        """The choice among :func:`reachable_poses` of ``n_draws`` draws (with a ``cell``, those more than
        ``clearance`` m beyond its margin clear of it, of the rod and of the robot's own links); a budget the
        pool or the unknowns cannot meet is refused."""
        q = reachable_poses(model, fixture, rod_length, n_draws, cardan_limit, seed, limit_margin)
        if cell is not None:
            q = clear_poses(model, q, fixture, cell, clearance)
        if q.shape[0] < poses:
            clear = "" if cell is None else f", clear of the cell by {clearance * 1e3:g} mm"
            raise GraphcalError(f"only {q.shape[0]} of {n_draws} random poses are reachable at fixture "
                                f"{list(fixture)} m (rod {rod_length} m, cardan limit {cardan_limit} rad{clear}); "
                                f"{poses} asked for")
        chooser = cls(model, q, fixture, targets, noise)
        if poses < len(chooser.columns):
            raise GraphcalError(f"{poses} poses cannot identify {len(chooser.columns)} unknowns "
                                f"({', '.join(chooser.columns)}); ask for at least {len(chooser.columns)}")
        return chooser

    def aimed(self, goal: np.ndarray) -> "PoseChooser":
        """The same pool and rows, choosing against ``goal`` (one std per column, m or rad; inf: not wanted)."""
        out = copy.copy(self)
        out.goal = np.asarray(goal, dtype=float)
        out.wanted = [i for i, g in enumerate(out.goal) if np.isfinite(g)]
        return out

    def condition(self, chosen: np.ndarray) -> float:
        """The scaled condition number of the rows ``chosen`` (every column scaled to unit norm)."""
        rows = self.rows[chosen]
        s = np.linalg.svd(rows / np.linalg.norm(rows, axis=0), compute_uv=False)
        return float(s[0] / s[-1]) if s[-1] > 0 else math.inf

    def first(self, poses: int, seed: int, allowed: np.ndarray | None = None) -> np.ndarray:
        """A tenth of the budget drawn at random (at least the columns' count, at most ``poses``) among ``allowed``."""
        pool = np.flatnonzero(np.ones(self.q.shape[0], dtype=bool) if allowed is None else allowed)
        size = min(max(poses // 10, len(self.columns)), poses, pool.size)
        return np.random.default_rng(seed + 1).choice(pool, size, replace=False)

    def choose(self, poses: int, seed: np.ndarray, allowed: np.ndarray | None = None) -> np.ndarray:
        """Indices into the pool: ``seed``, then the best additions among ``allowed`` (default all)."""
        rows = self.rows if allowed is None else np.where(allowed[:, None], self.rows, 0.0)
        return greedy_choice(rows, poses, self.wanted, np.where(np.isfinite(self.goal), self.goal, 1.0) ** -2.0, seed)

    def bound(self, chosen: np.ndarray) -> PoseBound:
        rows = self.rows[chosen]
        std = np.sqrt(np.diag(np.linalg.inv(rows.T @ rows)))
        return PoseBound(joints=self.q[chosen], pool=int(self.q.shape[0]),
                         std={c: float(std[i]) for i, c in enumerate(self.columns)},
                         ratio={self.columns[i]: float(std[i] / self.goal[i]) for i in self.wanted})


#: the recorded poses of :func:`scattered_choice` keep this much (rad) inside the cardan limit, so that the moves
#: between them, which tilt the tool on the way, can stay inside it
TILT_HEADROOM = 0.03
#: rounds of :func:`scattered_choice`: a program planned through the chosen poses, the poses it could not
#: reach replaced by the next best the pool has
ROUNDS = 6


def scattered_choice(model: RobotModel, robot: str, fixture: Sequence[float], rod_length: float, poses: int,
                     targets: Mapping[str, float], noise: float = 1e-4, options: ProgramOptions = ProgramOptions(),
                     n_draws: int = 200_000, seed: int = 0, clearance: float = 0.0) -> Program:
    """A scattered program (:func:`graphcal.program.scatter.scatter_program`) recording ``poses`` poses chosen
    from the reachable ones for the smallest largest std / target: the bound's choice (:func:`reachable_bound`),
    planned; the poses the program cannot reach are replaced by the best others, the ones it reached kept, for
    up to :data:`ROUNDS` rounds. The program with the smallest largest std / target is returned.

    With ``options.cell`` the pool keeps the poses more than ``clearance`` (m) beyond the cell's margin clear
    of the cell, the rod and the robot's own links, and the program's moves are planned clear of them."""
    chooser = PoseChooser.drawn(model, fixture, rod_length, poses, targets, noise, n_draws,
                                options.tilt_limit - TILT_HEADROOM, seed, options.limit_margin, options.cell,
                                clearance)
    return planned_choice(chooser, model, robot, fixture, rod_length, poses, options, seed,
                          f"({n_draws} drawn) for the smallest largest std / target")


def planned_choice(chooser: "PoseChooser", model: RobotModel, robot: str, fixture: Sequence[float], rod_length: float,
                   poses: int, options: ProgramOptions, seed: int, aim: str,
                   chosen: np.ndarray | None = None) -> Program:
    """:func:`scattered_choice`'s rounds among ``chooser``'s pool, from ``chosen`` (default: its own first choice);
    ``aim`` ends the program's choice note (how the poses were drawn and chosen)."""
    q = chooser.q
    allowed = np.ones(q.shape[0], dtype=bool)
    if chosen is None:
        chosen = chooser.choose(poses, chooser.first(poses, seed))
    best: tuple[float, Program] | None = None
    why = ""
    memo: dict = {}  # the moves solved, for the rounds after
    order = docks = None  # the rounds after the first replay the tour before, the new poses inserted (most moves known)
    for round_ in range(ROUNDS):
        note = (f"{poses} poses chosen from {q.shape[0]} random reachable ones {aim}, in {round_ + 1} round(s) "
                "of planning")
        try:
            program = scatter_program(model, robot, fixture, rod_length, q[chosen], options, note, memo, order, docks)
        except ProgramError as exc:  # no dock for these poses: other poses may have one
            program, why = None, str(exc)
        kept = np.zeros(len(chosen), dtype=bool) if program is None else _kept(q[chosen], program, model)
        if program is not None and not program.incomplete and kept.sum() > len(chooser.columns):
            worst = chooser.bound(chosen[kept]).worst[1]
            if best is None or worst < best[0]:
                best = (worst, program)
        if kept.all():
            break
        allowed[chosen[~kept]] = False  # not reachable in a tour: the next best instead
        if allowed.sum() < poses:
            break
        seed_rows = chosen[kept] if kept.any() else chooser.first(poses, seed + round_ + 1, allowed)
        chosen = chooser.choose(poses, seed_rows, allowed)
        replay = program is not None and kept.any()
        order, docks = (tour_order(model, program, q[chosen]), pass_docks(program)) if replay else (None, None)
    if best is None:
        raise GraphcalError(f"no scattered program at fixture {list(fixture)} m records enough poses to identify "
                            f"the parameters{': ' + why if why else ''}")
    return best[1]


def _kept(chosen: np.ndarray, program: Program, model: RobotModel) -> np.ndarray:
    """Which rows of ``chosen`` (K, n) the program records: a recorded target with the same joints, the
    :func:`graphcal.program.configurations.turnable` ones to whole turns (the program may turn them by 2 pi k)."""
    recorded = program.joints[program.recorded]
    if not recorded.size:
        return np.zeros(len(chosen), dtype=bool)
    diff = chosen[:, None, :] - recorded[None]
    turn = list(turnable(model))
    diff[..., turn] = np.remainder(diff[..., turn] + math.pi, 2 * math.pi) - math.pi
    return np.abs(diff).max(axis=2).min(axis=1) < 1e-12
