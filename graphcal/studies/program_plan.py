"""The default program: recorded poses chosen for every free parameter, planned, and what it will identify.

:func:`plan_program` is what ``graphcal program`` runs unless spirals are asked for. At a set-up (robot,
tool, fixture, rod) it

1. draws the poses a ball-bar can take there (:func:`graphcal.program.scatter.reachable_poses`: random joint
   positions moved onto the sphere, inside the joint limits less the margin, the tool within the cardan limit
   less :data:`graphcal.studies.pose_bound.TILT_HEADROOM`, the ball above the floor, the robot facing the
   fixture, in a wrist configuration a pass can dock in: :func:`graphcal.program.scatter.docked`), the *pool*;
2. predicts ``poses`` of them drawn at random (the *random reference*: what a program of random poses would
   give; its stds are the scale of every parameter, so the choice weighs none by its unit or name; at least
   :data:`MIN_RANDOM` poses);
3. builds the *reachable-pose bound*: the ``poses`` pool poses with the smallest largest std / reference std
   (the greedy rank-one choice of :class:`graphcal.studies.pose_bound.PoseChooser`). They need not form a
   path, so their stds are what a program of that many poses can reach at the set-up (as far as the greedy
   choice finds it);
4. plans those poses as a scattered program (one pass per wrist configuration from the dock through a tour
   back to the dock, :func:`graphcal.studies.pose_bound.planned_choice`), replacing the poses no move reaches
   by the next best of the pool;
5. predicts the program (:func:`linear_prediction`: :func:`graphcal.studies.planning.predict`'s linearised
   problem in numpy, without the solve and GTSAM where the robot's default fixed set applies) and keeps the
   prediction's summary in
   :attr:`Program.prediction_note`: the scaled condition number, every std against the bound and against the
   random reference, and, for a tool other than the robot file's, how the tool changes the bound.

SI units: m, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from graphcal.cell.check import clear_poses
from graphcal.cell.description import Cell, load_cell
from graphcal.errors import GraphcalError, param
from graphcal.estimation.identifiability import observability
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.priors import uses_weak_priors, weak_sigma
from graphcal.estimation.rank import analyse_rank
from graphcal.program.collision import avoid_collisions
from graphcal.program.options import DEFAULT_POSES, ProgramError, ProgramOptions
from graphcal.program.program import Program
from graphcal.program.scatter import dock_direction, docked, reachable_poses
from graphcal.robot.files import load_robot
from graphcal.robot.geometry import default_fixture_candidates, default_setup
from graphcal.robot.model import RobotModel, default_fixed, is_angle
from graphcal.studies.planning import Prediction, predict
from graphcal.studies.pose_bound import TILT_HEADROOM, PoseBound, PoseChooser, planned_choice
from graphcal.studies.pose_choice import sphere_rows
from graphcal.studies.spiral_plan import SpiralPlan, plan_spirals
from graphcal.units import JOINT_NOISE, LINK, POSITION, ROD

#: random joint positions drawn for the pool (most never reach the sphere within the limits and the cardan)
DEFAULT_DRAWS = 200_000
#: the fewest random poses predicted for the reference: below it, this many, their stds scaled by
#: ``sqrt(MIN_RANDOM / poses)`` (the stds of random poses fall as one over the root of their number)
MIN_RANDOM = 100


@dataclass(frozen=True)
class Reference:
    """The pool at a set-up, its random reference and its reachable-pose bound (:func:`reachable_reference`)."""

    chooser: PoseChooser  #: the greedy choice over the pool, against the random reference's stds
    chosen: np.ndarray  #: pool indices of the bound's poses
    bound: PoseBound  #: the bound's stds
    random: Prediction  #: the prediction of ``poses`` random pool poses
    draws: int  #: random joint positions drawn for the pool
    aimed: PoseChooser  #: the choice the program starts from: against the blended goal (:func:`aimed_choice`)
    aimed_chosen: np.ndarray  #: pool indices of its poses
    blend: float  #: its weight of the conditioning goal (:data:`BLENDS`)
    condition: float  #: the scaled condition number of its poses
    dock: tuple[float, float, float] | None = None  #: the dock's direction from the fixture (None: straight up)


def reachable_reference(model: RobotModel, spec: str, fixture: Sequence[float], rod_length: float, poses: int,
                        noise: float | Sequence[float] = 1e-4, options: ProgramOptions = ProgramOptions(),
                        n_draws: int = DEFAULT_DRAWS, seed: int = 0,
                        tool: Sequence[float] | None = None, cell: Cell | None = None,
                        aim: bool = True) -> Reference:
    """The pool of reachable poses at the set-up, the prediction of ``poses`` random ones and the bound.

    ``model`` is the robot with ``tool`` (None: the robot file's, ``spec``). The free parameters are the
    default solve's; the bound's stds cover them and the fixture centre. With a ``cell`` the pool keeps the
    poses at least :data:`POOL_CLEARANCE` clear of it, of the rod and of the robot's own links
    (:func:`graphcal.cell.check.clearances`): the bound is that of the poses the cell lets the robot take.
    ``aim`` False leaves out the program's own choice (:func:`aimed_choice`): ``aimed`` is then the bound's.
    """
    pool = reachable_poses(model, fixture, rod_length, n_draws, options.tilt_limit - TILT_HEADROOM, seed,
                           options.limit_margin)
    if cell is not None:
        pool = clear_poses(model, pool, fixture, cell, POOL_CLEARANCE)
    reached = pool.shape[0]
    dock = dock_direction(model, fixture, rod_length, pool, options)
    options = replace(options, dock=dock)
    pool = pool[docked(model, fixture, rod_length, pool, options)]  # a wrist configuration without a dock: no pass
    if pool.shape[0] < max(poses, MIN_RANDOM):
        undocked = (f" ({reached - pool.shape[0]} more in a wrist configuration with no dock pose inside the joint "
                    "limits and the cardan limit)" if reached > pool.shape[0] else "")
        raise GraphcalError(f"only {pool.shape[0]} of {n_draws} random poses are reachable at fixture "
                            f"{list(fixture)} m (rod {rod_length} m, cardan limit {options.tilt_limit:g} rad less "
                            f"{TILT_HEADROOM:g}){undocked}; "
                            f"{max(poses, MIN_RANDOM)} needed")
    n_random = max(poses, MIN_RANDOM)
    pick = np.sort(np.random.default_rng(seed + 2).choice(pool.shape[0], n_random, replace=False))
    links = _spec(model, model)[1]  # a URDF chain's tip and base: the spec alone does not load it
    random = linear_prediction(_poses_program(spec, fixture, rod_length, pool[pick], tool, links), noise)
    if n_random > poses:
        scale = math.sqrt(n_random / poses)
        random = replace(random, n_poses=poses, std={n: s * scale for n, s in random.std.items()})
    targets = {n: s for n, s in random.std.items() if n != "rod_length" and math.isfinite(s) and s > 0}
    chooser = PoseChooser(model, pool, fixture, targets, _scalar(noise))
    if poses < len(chooser.columns):
        raise GraphcalError(f"{poses} poses cannot identify {len(chooser.columns)} unknowns "
                            f"({', '.join(chooser.columns)}); ask for at least {len(chooser.columns)}")
    first = chooser.first(poses, seed)
    chosen = chooser.choose(poses, first)
    aimed, aimed_chosen, blend, condition = (aimed_choice(chooser, poses, first, chosen) if aim
                                             else (chooser, chosen, 0.0, chooser.condition(chosen)))
    return Reference(chooser=chooser, chosen=chosen, bound=chooser.bound(chosen), random=random, draws=n_draws,
                     aimed=aimed, aimed_chosen=aimed_chosen, blend=blend, condition=condition, dock=dock)


#: the clearance (m) beyond the cell's margin a pool pose keeps: room for the moves between the recorded poses,
#: which pass closer than the poses themselves
POOL_CLEARANCE = 0.005

#: weights ``t`` of the conditioning goal tried in turn by :func:`aimed_choice`
BLENDS = tuple(k / 20 for k in range(11))
#: the scaled condition number :func:`aimed_choice` aims under (Schroer's 100 is the textbook ideal; 600 is
#: where graphcal's rank check calls a problem unusable)
CONDITION_AIM = 175.0


def aimed_choice(chooser: PoseChooser, poses: int, first: np.ndarray,
                 chosen: np.ndarray) -> tuple[PoseChooser, np.ndarray, float, float]:
    """The choice the program records: the bound's own (``chosen``) when its scaled condition number is under
    :data:`CONDITION_AIM`, else the first of :data:`BLENDS` whose choice is. The goal of blend ``t`` is
    ``g_j = r_j^(1 - t) (1 / n_j)^t`` (each factor over its geometric mean), ``r_j`` the random reference's
    std and ``n_j`` the root mean square of column j over the pool: minimising the largest ``std_j n_j`` is
    minimising the largest std of the column-scaled problem, whose conditioning the scaled condition number
    measures, at some cost in the largest std / bound. Returns the chooser, its poses, ``t`` and the
    condition number (the last blend's when none is under the aim)."""
    condition = chooser.condition(chosen)
    if condition <= CONDITION_AIM:
        return chooser, chosen, 0.0, condition
    random = np.where(np.isfinite(chooser.goal), chooser.goal, np.nan)
    norm = 1.0 / np.sqrt(np.mean(chooser.rows ** 2, axis=0))
    r, n = random / np.exp(np.nanmean(np.log(random))), norm / np.exp(np.mean(np.log(norm)))
    for t in BLENDS[1:]:
        aimed = chooser.aimed(np.where(np.isfinite(random), r ** (1 - t) * n ** t, np.inf))
        chosen = aimed.choose(poses, first)
        condition = aimed.condition(chosen)
        if condition <= CONDITION_AIM:
            break
    return aimed, chosen, t, condition


def plan_program(robot: str | RobotModel, fixture: Sequence[float] | None = None, rod: float | None = None, *,
                 poses: int | None = None, pattern: str = "scattered", spirals: SpiralPlan = SpiralPlan(),
                 tool: Sequence[float] | None = None, noise: float | Sequence[float] = 1e-4,
                 options: ProgramOptions = ProgramOptions(), n_draws: int = DEFAULT_DRAWS, seed: int = 0,
                 compare_tool: bool = True, cell: Cell | Path | str | None = None) -> Program:
    """The measurement program at a set-up, planned, checked in the cell and re-planned about its collisions.

    ``pattern`` ``"scattered"`` (the default): ``poses`` (default :data:`graphcal.program.options.DEFAULT_POSES`) poses
    chosen for every free parameter, with their prediction (:func:`scattered`); ``"spirals"``: the spiral program of
    thesis 4.2 shaped by ``spirals`` (:func:`graphcal.studies.spiral_plan.plan_spirals`; ``poses`` recorded targets
    chosen unless ``spirals`` records every one; ``tool`` is the robot file's). Either is then checked in ``cell`` with
    the moves between its passes planned, and re-planned about its collisions
    (:func:`graphcal.program.collision.avoid_collisions`): ``Program.collision`` is that check (None for a
    program that cannot be completed, ``Program.incomplete`` saying why). This is ``graphcal program``.
    """
    if pattern not in ("scattered", "spirals"):
        raise ProgramError(f"pattern must be 'scattered' or 'spirals', got '{pattern}'")
    cell = load_cell(cell)
    if pattern == "spirals":
        if tool is not None:
            raise ProgramError(f"{param('tool')} is for the scattered program (pattern 'scattered'); spiral programs "
                               "use the robot file's tool")
        model = robot if isinstance(robot, RobotModel) else load_robot(robot)
        spec, _ = _spec(robot, model)
        rod = default_setup(model)[1] if rod is None else float(rod)
        program, options = plan_spirals(model, spec, fixture, rod, spirals, options, poses, noise)
        ref = tried = None
    else:
        program, ref, tried = scattered(robot, fixture, rod, poses=DEFAULT_POSES if poses is None else poses,
                                        tool=tool, noise=noise, options=options, n_draws=n_draws, seed=seed,
                                        cell=cell)
    if program.incomplete:
        return program
    program, check = avoid_collisions(program, cell, None, options)
    program = replace(program, collision=check)
    if ref is not None:
        program = _predicted(program, ref, tried, robot, tool, noise, options, n_draws, seed, compare_tool, cell)
    return program


def scattered(robot: str | RobotModel, fixture: Sequence[float] | None = None, rod: float | None = None, *,
              poses: int = DEFAULT_POSES, tool: Sequence[float] | None = None,
              noise: float | Sequence[float] = 1e-4, options: ProgramOptions = ProgramOptions(),
              n_draws: int = DEFAULT_DRAWS, seed: int = 0, cell: Cell | Path | str | None = None,
              ) -> tuple[Program, Reference, list[tuple[Sequence[float], str]]]:
    """A program recording ``poses`` poses chosen for every free parameter (the module's steps 1-4), its
    reference, and the default centres tried before it (each with why it gave none).

    Parameters
    ----------
    robot : built-in name, robot TOML path or RobotModel (DH, MDH or a URDF chain)
    fixture : (3,) m, base frame; None: the first of the robot's default centres
        (:func:`graphcal.robot.geometry.default_fixture_candidates`) where a program can be planned
    rod : rod length, m; None: :func:`graphcal.robot.geometry.default_setup`'s
    poses : recorded poses
    tool : the ball centre in the last link's frame, m (where the ball sits beyond the flange on its dock or
        tool changer); None: the robot file's ``tool``
    noise : joint noise std, rad (one value or one per joint), for the choice and the prediction
    options : limits, cardan limit, joint step and excursion of the moves (``directions`` and the spiral shape
        are not used)
    n_draws, seed : random joint positions drawn for the pool, and the seed of the draw
    compare_tool : with a ``tool`` other than the robot file's, also build the bound at the file's tool and
        report how the tool changes every std
    cell : the cell (:func:`graphcal.cell.description.load_cell`: a Cell, a cell.toml path, or None for the
        default cell, the floor at z = 0 and the fixture's stand); the pool keeps only the poses clear of it

    Returns
    -------
    the Program (not yet checked in the cell nor predicted: :func:`plan_program` does both), its
    :class:`Reference` and the default centres tried
    """
    model = robot if isinstance(robot, RobotModel) else load_robot(robot)
    spec, links = _spec(robot, model)
    cell = load_cell(cell)
    options = replace(options, cell=cell)
    if poses < 1:
        raise ProgramError(f"poses must be at least 1, got {poses}")
    sigma = np.asarray(noise, dtype=float)
    if sigma.ndim > 1 or sigma.size not in (1, model.n_joints) or not np.all(np.isfinite(sigma) & (sigma > 0)):
        raise ProgramError(f"noise must be one positive std (rad) or one per joint ({model.n_joints}), got "
                           f"{sigma.tolist()}: the choice weighs every pose by it")
    for value in sigma.ravel():
        JOINT_NOISE.check(float(value), "noise", ProgramError)
    if np.any(np.asarray(model.lower) + options.limit_margin >= np.asarray(model.upper) - options.limit_margin):
        raise ProgramError(f"limit_margin {options.limit_margin} rad leaves no joint range on {model.name}")
    file_model = model
    if tool is not None:
        tool = tuple(float(v) for v in tool)
        if len(tool) != 3 or not all(math.isfinite(v) for v in tool):
            raise ProgramError(f"tool must be three finite numbers X, Y, Z (m), got {list(tool)}")
        for c, v in zip("xyz", tool, strict=True):
            LINK.check(v, f"tool {c}", ProgramError)
        model = replace(model, tool=tool)
    _, rod0 = default_setup(file_model)
    rod = rod0 if rod is None else float(rod)
    ROD.check(rod, "rod_length", ProgramError)
    if fixture is not None:
        for c, v in zip("xyz", fixture, strict=True):
            POSITION.check(float(v), f"fixture {c}", ProgramError)
    centres = [tuple(float(v) for v in fixture)] if fixture is not None else default_fixture_candidates(file_model)
    tried: list[tuple[Sequence[float], str]] = []
    for centre in centres:
        try:
            ref = reachable_reference(model, spec, centre, rod, poses, noise, options, n_draws, seed, tool, cell)
            aim = (f"({n_draws} drawn) for the smallest largest std / the std of {poses} random ones (every free "
                   "parameter)" + (f", blended {ref.blend:g} with one over the column norms for a scaled condition "
                                   f"number under {CONDITION_AIM:g} (the bound's poses give "
                                   f"{ref.chooser.condition(ref.chosen):.0f})"
                                   if ref.blend else ""))
            program = planned_choice(ref.aimed, model, spec, centre, rod, poses, replace(options, dock=ref.dock),
                                     seed, aim, ref.aimed_chosen)
        except GraphcalError as exc:
            if fixture is not None:
                raise
            tried.append((centre, str(exc)))
            continue
        break
    else:
        raise ProgramError("no default fixture centre gives a program: " + "; ".join(
            f"({', '.join(f'{c:g}' for c in centre)}) m: {why}" for centre, why in tried) + " (give a fixture)")
    return replace(program, tool=tool, **links), ref, tried


def _predicted(program: Program, ref: Reference, tried: list, robot: str | RobotModel, tool, noise, options,
               n_draws: int, seed: int, compare_tool: bool, cell: Cell) -> Program:
    """``program`` (as checked and re-planned) with its prediction against ``ref`` (the module's step 5) and
    the default centres ``tried`` before its fixture named in its ``choice_note``."""
    lines = prediction_lines(linear_prediction(program, noise), ref)
    file_model = robot if isinstance(robot, RobotModel) else load_robot(robot)
    if compare_tool and tool is not None and tuple(tool) != tuple(file_model.tool):
        spec, _ = _spec(robot, file_model)
        other = reachable_reference(file_model, spec, program.fixture, program.rod_length, ref.bound.joints.shape[0],
                                    noise, replace(options, cell=cell), n_draws, seed, cell=cell,
                                    aim=False)  # only its bound is compared
        lines.append(tool_line(tool, file_model.tool, ref.bound, other.bound))
    note = program.choice_note
    if tried:
        note += ("; default fixture: " + "; ".join(f"({', '.join(f'{c:g}' for c in centre)}) m gave none"
                                                   for centre, _ in tried)
                 + f", used ({', '.join(f'{c:g}' for c in program.fixture)}) m")
    return replace(program, prediction_note=tuple(lines), choice_note=note)


def linear_prediction(program: Program, noise: float | Sequence[float]) -> Prediction:
    """:func:`graphcal.studies.planning.predict` of ``program`` at joint noise ``noise`` (rad) and the default
    solve options, without the solve where its fixed set is the robot's default: the same linearised problem
    in numpy (the whitened sphere rows of :func:`graphcal.studies.pose_choice.sphere_rows`, the weak priors
    toward nominal on the free robot parameters, the rank check of the rows alone,
    :func:`graphcal.estimation.rank.analyse_rank`), the solve's stds to rounding. Where the fixed set
    is chosen from the data (a URDF chain without one) or the rows do not determine the free parameters (the
    solve then holds some of them), :func:`graphcal.studies.planning.predict`."""
    model = program.model()
    if model.chain.fixed_from_data:
        return predict(program, noise=noise)
    base = set(default_fixed(model))
    fixed = tuple(n for n in model.parameter_names if n in base)
    free = [n for n in model.parameter_names if n not in base]
    names = free + [f"fixture0_{a}" for a in "xyz"]
    sigma = np.broadcast_to(np.asarray(noise, dtype=float), (model.n_joints,))
    rows = sphere_rows(model, program.joints[program.recorded], program.fixture, free, sigma)
    rank = analyse_rank(rows, names)
    info = rows.T @ rows
    if uses_weak_priors(model, SolveOptions().weak_priors):
        info[np.arange(len(free)), np.arange(len(free))] += [weak_sigma(n) ** -2 for n in free]
    if not rank.full_rank:  # tied at the nominal geometry (a Panda's last links): the solve decides what it holds
        return predict(program, noise=noise)
    std = np.sqrt(np.diag(np.linalg.inv(info)))
    return Prediction(robot=program.robot, n_poses=int(rows.shape[0]), noise=tuple(float(v) for v in sigma),
                      std={n: float(v) for n, v in zip(names, std, strict=True)}, rank=rank.rank,
                      n_params=rank.n_params, condition_number=rank.condition_number,
                      observability=observability(rank.singular_values, rows.shape[0]), fixed=fixed)


def prediction_lines(prediction: Prediction, ref: Reference) -> list[str]:
    """The program's prediction against the bound and the random reference, a few report lines."""
    bound, random = ref.bound.std, ref.random.std
    names = [n for n in bound if n in prediction.std]
    to_bound = {n: prediction.std[n] / bound[n] for n in names}
    to_random = {n: prediction.std[n] / random[n] for n in names if n in random}
    noise = ", ".join(f"{v * 1e6:g}" for v in sorted(set(prediction.noise)))
    worst = max(to_bound, key=to_bound.__getitem__)
    worst_random = max(to_random, key=to_random.__getitem__)
    n = ref.bound.joints.shape[0]
    return [
        f"prediction ({prediction.n_poses} recorded poses, joint noise {noise} urad): scaled condition number "
        f"{prediction.condition_number:.0f}, rank {prediction.rank} of {prediction.n_params}",
        f"  std / reachable-pose bound (the best {n} of {ref.bound.pool} reachable poses, not joined by moves): "
        f"worst {to_bound[worst]:.2f} ({worst}), median {float(np.median(list(to_bound.values()))):.2f}",
        f"  std / {n} random reachable poses' std: worst {to_random[worst_random]:.2f} ({worst_random}), median "
        f"{float(np.median(list(to_random.values()))):.2f}",
        "  std (bound) in um or mrad: " + ", ".join(f"{name} {_shown(name, prediction.std[name])} "
                                                   f"({_shown(name, bound[name])})" for name in names),
    ]


def tool_line(tool: Sequence[float], file_tool: Sequence[float], with_tool: PoseBound, without: PoseBound) -> str:
    """How the tool changes the bound's stds: the ratio per name, this tool's over the robot file's."""
    ratios = {n: with_tool.std[n] / without.std[n] for n in with_tool.std if n in without.std}
    return (f"  tool [{', '.join(f'{v:g}' for v in tool)}] m against the robot file's "
            f"[{', '.join(f'{v:g}' for v in file_tool)}] m, bound std ratio (this tool / the file's): "
            + ", ".join(f"{n} {r:.2f}" for n, r in ratios.items()))


def _shown(name: str, std: float) -> str:
    return f"{std * (1e3 if is_angle(name) else 1e6):.3g}"


def _spec(robot: str | RobotModel, model: RobotModel) -> tuple[str, dict[str, str]]:
    """The robot spec a program names, and its URDF tip and base links: the name or path given, else the
    model's name; a URDF chain's file (and links) however it was given."""
    if model.chain.urdf_source is not None:
        path, base, tip = model.chain.urdf_source
        return path, {k: v for k, v in (("tip", tip), ("base", base)) if v}
    return (robot if isinstance(robot, str) else model.name), {}


def _scalar(noise: float | Sequence[float]) -> float | np.ndarray:
    return float(noise) if np.ndim(noise) == 0 else np.asarray(noise, dtype=float)


def _poses_program(spec: str, fixture: Sequence[float], rod_length: float, q: np.ndarray,
                   tool: Sequence[float] | None, links: dict[str, str] | None = None) -> Program:
    """Poses ``q`` as a program that records every one of them (not a path: for predicting only)."""
    n = q.shape[0]
    return Program(robot=spec, fixture=tuple(fixture), rod_length=rod_length, joints=q, kinds=("spiral",) * n,
                   spiral=np.zeros(n, dtype=int), target=np.arange(n), n_planned=n,
                   tool=None if tool is None else tuple(tool), **(links or {}))
