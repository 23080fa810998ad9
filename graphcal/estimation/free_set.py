"""A default fixed set chosen from the data, for models that have none (URDF chains).

A URDF chain has six origin parameters per joint, far more than the data can
identify: translations of the base are the fixture centre's, rotations of the
base turn the fixtures, a rotation about a joint axis is the next joint's, and
so on. The chain's default fixed set is therefore chosen from the dataset's
own poses by the identifiability analysis
(:func:`graphcal.estimation.identifiability.analyse`): columns of the
whitened, column-scaled Jacobian are admitted in a fixed order of preference,
and a parameter whose column lies in the span of those already admitted is
fixed, with its dependency as the reason (``joint_1_z ~ fixture0_z``).
Only exact dependencies fix a parameter: one the data see weakly stays free
(its std says how weakly; a URDF chain takes no weak priors toward nominal,
:func:`graphcal.estimation.priors.uses_weak_priors`, whichever its fixed set,
so that re-solving a result with its recorded fixed set gives the same numbers).

The order of preference, so which member of a dependent group is kept:

1. the fixture centres (they are what a base-frame error looks like to the data),
2. the robot's parameters from the base to the tip, per joint ``x, y, z, roll,
   pitch, yaw``, then the tool offset,
3. the last joint's origin rotation about its own axis (:func:`graphcal.robot.model.own_axis_rotations`):
   it is that joint's zero offset, which turns the tool offset about the axis
   and so trades with it; held, the tool offset takes the ball's place and the
   exported flange keeps its nominal orientation, as a DH robot holds its last
   ``theta``,
4. the rod length last (the scale; fixed or measured in practice).

Dependencies are judged where the poses meet their constraints
(:func:`graphcal.estimation.consistent.exact_dataset`), so that exact
symmetries are exactly null rather than blurred by the readings' noise, and at
the nominal geometry, which gives the fixed set. Then, at a generic geometry
near it (every origin parameter moved by about 1 mm or 1 mrad), each fixed
parameter whose column is independent there of the free ones (and of those
already taken back) is *tied at nominal* instead (a ball on a joint axis,
exactly parallel or orthogonal axes, an origin rotation at pitch +/-90 deg):
free by default where the data identify it away from nominal and held there
otherwise, as a robot file's ``free_if_identified``
(:func:`graphcal.estimation.solve.solve`).

Last, a free robot parameter the poses see only below the noise is fixed too
(:func:`below_noise`): one whose std given all the other free parameters, at
the nominal geometry, exceeds :data:`BELOW_NOISE_LENGTH` or
:data:`BELOW_NOISE_ANGLE`, that is, an error of that size moves the data by
less than their noise once the others have taken up what they can. Such a
parameter (an origin seen only through a ball a fraction of a millimetre off
a joint axis) adds nothing the data can tell from nominal and ruins the
problem's conditioning. The limits are ten times the identifiability
analysis's (:data:`graphcal.estimation.identifiability.DEFAULT_THRESHOLD_LENGTH`,
which flags a weakly seen parameter in the report): a parameter seen to a
few millimetres still takes up a real error of that size, which held at
nominal would bias the others. The worst is fixed first and the others
judged again without it, so that a group of parameters that trade with each
other gives up only as many as it must.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.errors import GraphcalError
from graphcal.estimation.consistent import exact_dataset
from graphcal.estimation.identifiability import (
    DEFAULT_THRESHOLD_ANGLE,
    DEFAULT_THRESHOLD_LENGTH,
    analyse,
    keep_priority,
)
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.rank import analyse_rank
from graphcal.robot.model import RobotModel, is_angle, own_axis_rotations

#: the generic geometry: every origin parameter moved by this much (m or rad, alternating sign), seeded
GENERIC_STEP = 1e-3
GENERIC_SEED = 20261215
#: the solve's own rank tolerance: a chosen free set is of full rank as the solve judges it
RANK_TOLERANCE = SolveOptions().rank_tolerance
#: a free robot parameter whose std given the others is above these (m, rad) is seen below the noise: fixed
BELOW_NOISE_LENGTH = 10 * DEFAULT_THRESHOLD_LENGTH
BELOW_NOISE_ANGLE = 10 * DEFAULT_THRESHOLD_ANGLE


@dataclass(frozen=True)
class ChosenFixed:
    """A data-chosen fixed set: ``fixed`` (dependent at any geometry, or seen below the noise),
    ``tied_at_nominal`` (dependent at the nominal geometry only) and the reason for each (name -> the
    analysis's reason)."""

    fixed: tuple[str, ...]
    tied_at_nominal: tuple[str, ...]
    reasons: dict[str, str]

    def describe(self) -> str:
        """One line for the report: each fixed parameter's tie, then the tied-at-nominal ones."""
        def tie(name: str) -> str:
            reason = self.reasons[name]
            return reason.split("): ", 1)[-1] if "): " in reason else f"{name}: {reason}"

        text = "; ".join(tie(n) for n in self.fixed)
        if self.tied_at_nominal:
            text += ("; tied at the nominal geometry only (free where the data identify them away from it): "
                     + "; ".join(tie(n) for n in self.tied_at_nominal))
        return text


def choose_fixed(jacobian: np.ndarray, names: tuple[str, ...], robot_names: tuple[str, ...],
                 tolerance: float = RANK_TOLERANCE,
                 last: tuple[str, ...] = ()) -> tuple[tuple[str, ...], dict[str, str]]:
    """The robot parameters whose columns depend exactly on those preferred to them, in model order, and why.

    ``jacobian`` is the whitened Jacobian (rows x ``len(names)``) with every
    robot parameter of ``robot_names`` free; only robot parameters are ever
    chosen (a fixture coordinate or the rod the data cannot see stays a
    rank problem to report, not a constant to invent). ``last`` are the
    robot parameters least preferred (after the tool offset).
    """
    preferred_fixed = (*last, "rod_length")
    ident = analyse(jacobian, names, preferred_fixed=preferred_fixed, threshold_length=math.inf,
                    threshold_angle=math.inf, tolerance=tolerance)
    fixed = [n for n in robot_names if n in ident.non_identifiable]
    reasons = {n: ident.reasons[n] for n in fixed}
    order = keep_priority(names, preferred_fixed)
    # Column by column each admitted one may be independent while together they are not (columns a
    # hair apart, as an origin rotation near pitch +/-90 deg makes): judged as the solve judges its rank
    # (the singular values), each remaining group gives up its least preferred robot parameter.
    while True:
        free = [i for i, n in enumerate(names) if n not in fixed]
        rank = analyse_rank(jacobian[:, free], [names[i] for i in free], tolerance)
        if rank.full_rank:
            break
        for group in rank.groups or (rank.zero_columns,):
            robot = [n for n in group if n in robot_names]
            if not robot:
                return tuple(n for n in robot_names if n in fixed), reasons  # not the robot's: for the solve to report
            name = max(robot, key=order.index)
            fixed.append(name)
            reasons[name] = ("nearly dependent (scaled singular value "
                             f"{rank.singular_values[-1] / rank.singular_values[0]:.1e}): {name} ~ "
                             f"{', '.join(n for n in group if n != name)}")
    return tuple(n for n in robot_names if n in fixed), reasons


def generic_model(model: RobotModel) -> RobotModel:
    """``model`` with every joint parameter moved by :data:`GENERIC_STEP` (seeded signs): a geometry with
    none of the nominal's special alignments."""
    signs = np.random.default_rng(GENERIC_SEED).choice([-1.0, 1.0], len(model.joint_parameter_names))
    return model.with_errors({n: s * GENERIC_STEP for n, s in zip(model.joint_parameter_names, signs, strict=True)})


def _independent_given(jacobian: np.ndarray, names: tuple[str, ...], dependent: tuple[str, ...],
                       tolerance: float) -> tuple[str, ...]:
    """The members of ``dependent`` (in order) that the free set of ``jacobian`` (at the generic geometry)
    takes back while it stays of full rank there, as the solve judges rank."""
    admitted: list[str] = []
    for name in dependent:
        keep = [n for n in names if n not in dependent or n in admitted or n == name]
        if analyse_rank(jacobian[:, [names.index(n) for n in keep]], keep, tolerance).full_rank:
            admitted.append(name)
    return tuple(admitted)


def study_options(options: SolveOptions) -> SolveOptions:
    """The options the Jacobians of :func:`choose_from_data` are taken with: every robot parameter free, no
    prior of the options', no weak prior, the noise model unscaled (the excluded rows are already out), and
    no spring constant: the fixed set is the geometry's, and the poses it is judged at are moved onto their
    constraints without the dataset's torques (:func:`study_points`)."""
    return replace(options, fixed=(), fix=(), free=(), priors=(), weak_priors=False, noise_scale=None,
                   socket_sigma=None, exclude_rows=(), compliance=())


def study_points(dataset: Dataset) -> list[tuple[Dataset, RobotModel]]:
    """Where :func:`choose_from_data` judges dependencies: (poses, model) at the nominal geometry, then at the
    generic one (:func:`generic_model`), each with the poses moved onto their constraints."""
    nominal = dataset.robot
    centres = {f.id: np.asarray(f.centre, dtype=float) for f in dataset.fixtures}
    points = []
    for model in (nominal, generic_model(nominal)):
        try:  # judged where the poses meet the constraints: exact symmetries are exactly null there
            at = exact_dataset(dataset, model, centres, dataset.rod_length)
        except GraphcalError:  # poses the robot cannot place: the readings as they are
            at = dataset
        points.append((at, model))
    return points


def choose_from_data(dataset: Dataset, options: SolveOptions,
                     jacobians: Sequence[tuple[np.ndarray, tuple[str, ...]]]) -> ChosenFixed:
    """The fixed set of ``dataset``'s robot chosen from its poses (see the module docstring).

    ``jacobians``: the whitened Jacobian and its column names at each of :func:`study_points`, taken with
    :func:`study_options` (:func:`graphcal.estimation.graph.data_fixed` builds them).
    """
    nominal = dataset.robot
    (jac, names), (generic, _) = jacobians
    last = own_axis_rotations(nominal, nominal.n_joints - 1)
    at_nominal, reasons = choose_fixed(jac, names, nominal.parameter_names, options.rank_tolerance, last)
    tied = _independent_given(generic, names, at_nominal, options.rank_tolerance)
    weak = below_noise(jac, names, nominal.parameter_names, at_nominal)
    reasons.update(weak)
    fixed = tuple(n for n in nominal.parameter_names if (n in at_nominal and n not in tied) or n in weak)
    return ChosenFixed(fixed=fixed, tied_at_nominal=tied, reasons=reasons)


def below_noise(jacobian: np.ndarray, names: tuple[str, ...], robot_names: tuple[str, ...],
                fixed: Sequence[str], threshold_length: float = BELOW_NOISE_LENGTH,
                threshold_angle: float = BELOW_NOISE_ANGLE) -> dict[str, str]:
    """The robot parameters of ``robot_names`` the whitened ``jacobian`` sees only below the noise, and why.

    With ``fixed`` held, the free robot parameter whose std given all the other free columns is the largest
    multiple of its threshold (m or rad) is fixed while that multiple is above 1, the stds judged again after
    each. Columns other than the robot's (the fixtures, the rod) stay free and are never chosen.
    """
    held = set(fixed)
    out: dict[str, str] = {}
    while True:
        free = [i for i, n in enumerate(names) if n not in held]
        cols = jacobian[:, free]
        norms = np.linalg.norm(cols, axis=0)
        norms = np.where(norms > 0, norms, 1.0)
        _, sv, vt = np.linalg.svd(cols / norms, full_matrices=False)
        with np.errstate(divide="ignore"):
            std = np.sqrt(np.sum((vt / sv[:, None]) ** 2, axis=0)) / norms  # the covariance's diagonal
        ratio = {names[i]: float(s / (threshold_angle if is_angle(names[i]) else threshold_length))
                 for i, s in zip(free, std, strict=True) if names[i] in robot_names}
        if not ratio:
            return out
        worst = max(ratio, key=ratio.__getitem__)
        if ratio[worst] <= 1.0:
            return out
        limit = threshold_angle if is_angle(worst) else threshold_length
        unit = "mrad" if is_angle(worst) else "mm"
        out[worst] = (f"seen below the noise: std {ratio[worst] * limit * 1e3:.3g} {unit} given the other free "
                      f"parameters exceeds {limit * 1e3:g} {unit} at these poses")
        held.add(worst)
