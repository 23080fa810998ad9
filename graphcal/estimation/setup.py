"""The set-up of an identification, decided once before any graph is built: :class:`Setup`.

A set-up says what is estimated and how (the :class:`~graphcal.estimation.layout.Layout`), which
robot parameters are held fixed and why (:class:`FixedParameter`), every prior and how it is
enforced (:class:`Prior`, :class:`RodSetup`), and the noise model (:class:`NoiseSetup`).
:func:`settle` makes it from a dataset, the options and, for a chain whose fixed set is chosen from
the data (:func:`chooses_from_data`), that choice; :func:`graphcal.estimation.graph.decide_setup`
makes the choice first. The graph stage (:func:`graphcal.estimation.problem.build`) only builds what
a set-up says.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.errors import GraphcalError, SolveError, param
from graphcal.estimation.free_set import ChosenFixed
from graphcal.estimation.layout import Layout, spring_name
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.outliers import equivalent_threshold
from graphcal.estimation.priors import WEAK_PRIOR_SIGMA, check_prior, uses_weak_priors, weak_priors
from graphcal.estimation.seating import SEATING_START
from graphcal.robot.model import RobotModel, default_fixed, is_angle
from graphcal.robot.positioner import is_positioner_name


@dataclass(frozen=True)
class FixedParameter:
    """A robot parameter held exactly at nominal (a constant of the factors), and why.

    ``source``: ``"options"`` (the options' whole fixed set), ``"dataset"`` (its ``[identification]``),
    ``"data"`` (chosen from the poses, :mod:`graphcal.estimation.free_set`; ``reason`` its dependency),
    ``"default"`` (the robot's default fixed set) or ``"fix"`` (added by ``SolveOptions.fix``).
    """

    name: str
    source: str
    reason: str = ""

    #: how the graph enforces it
    enforced = "a constant of the factors (not a graph variable), held exactly at nominal; no prior"


@dataclass(frozen=True)
class Prior:
    """A prior factor on one state column: ``kind`` ``"parameter"`` (the dataset's or the options'),
    ``"spring"`` (a spring constant's ``spring_constant_sigma``) or ``"weak"`` (toward nominal,
    :mod:`graphcal.estimation.priors`: not used to judge identifiability). Value and sigma in m, rad or
    rad/(N m)."""

    name: str
    value: float
    sigma: float
    kind: str

    @property
    def enforced(self) -> str:
        """How the graph enforces it."""
        return ("a prior factor on its state column, not used to judge identifiability" if self.kind == "weak"
                else "a prior factor on its state column")


@dataclass(frozen=True)
class RodSetup:
    """The rod length: a variable (``free``) with a prior of ``sigma`` m (None: no prior), or the constant
    ``value`` m; ``source`` ``"dataset"`` (its rod settings) or ``"options"`` (``SolveOptions.rod``)."""

    free: bool
    value: float
    sigma: float | None
    source: str


@dataclass(frozen=True)
class NoiseSetup:
    """The noise model: ``kind`` ``"propagated"`` or ``"isotropic"`` (``isotropic_sigma`` m), the scale of
    every pose's std (``scale``, None: not scaled), the socket seating error ``socket_sigma`` m per axis
    (before the scale) and whether the solve estimates it (``seating_estimated``)."""

    kind: str
    isotropic_sigma: float | None
    scale: float | None
    socket_sigma: float
    seating_estimated: bool


@dataclass(frozen=True, eq=False)
class Setup:
    """Everything decided before the graph is built (see the module docstring).

    ``dataset`` holds the poses fitted (``excluded_rows`` left out); ``options`` are the options the graph
    is built with (an estimated seating error starts at :data:`SEATING_START`); ``priors`` are the prior
    factors on the state in graph order (rod prior and fixture distances aside: :attr:`rod`,
    ``dataset.fixture_distances``).
    """

    dataset: Dataset
    model: RobotModel
    options: SolveOptions
    layout: Layout
    fixed: tuple[FixedParameter, ...]
    priors: tuple[Prior, ...]
    rod: RodSetup
    noise: NoiseSetup
    excluded_rows: tuple[int, ...]
    springs: tuple[int, ...]
    scale_fixed_by: tuple[str, ...]
    #: per pose of ``dataset``, whether it is on a socket fixture
    on_socket: np.ndarray
    chosen: ChosenFixed | None = None
    #: the positioner's parameters held at nominal (``source`` ``"default"``: its default fixed set; ``"data"``:
    #: the data cannot identify it, ``reason`` its dependency)
    positioner_fixed: tuple[FixedParameter, ...] = ()

    @property
    def has_sphere(self) -> bool:
        return bool(np.any(~self.on_socket))

    @property
    def has_socket(self) -> bool:
        return bool(np.any(self.on_socket))

    @property
    def user_priors(self) -> tuple[Prior, ...]:
        """The dataset's and the options' parameter priors, and the spring constants' (not the weak ones)."""
        return tuple(p for p in self.priors if p.kind != "weak")

    def with_noise(self, *, scale: float | None = None, socket_sigma: float | None = None) -> "Setup":
        """This set-up with another noise scale or seating error (the fixed set and priors stay)."""
        options = self.options
        if scale is not None:
            options = replace(options, noise_scale=scale)
        if socket_sigma is not None:
            options = replace(options, socket_sigma=socket_sigma)
        return replace(self, options=options, noise=replace(self.noise, scale=options.noise_scale,
                                                            socket_sigma=options.socket_sigma))

    def descriptions(self) -> dict[str, str]:
        """How each part of the problem is set up, in words, for the report."""
        return describe(self)


def with_seating_start(options: SolveOptions) -> SolveOptions:
    """``options`` with a seating error to estimate started at :data:`SEATING_START`."""
    return replace(options, socket_sigma=SEATING_START) if options.socket_sigma is None else options


def chooses_from_data(model: RobotModel, dataset: Dataset, options: SolveOptions) -> bool:
    """Whether the fixed set is chosen from the data (:mod:`graphcal.estimation.free_set`): a URDF chain
    without a fixed set in its robot file, the dataset or the options."""
    return model.chain.fixed_from_data and dataset.fixed is None and options.fixed is None


def check_names(model: RobotModel, options: SolveOptions) -> None:
    """Refuse a fixed, fix or free name the model does not have (a positioner's ``pos_`` names are checked
    against the dataset's positioner when the set-up is settled)."""
    for what, names in (("fix", options.fix), ("free", options.free), ("fixed", options.fixed or ())):
        try:
            model.check_names([n for n in names if not is_positioner_name(n)])
        except GraphcalError as exc:
            raise SolveError(f"--{what}: {exc}") from None


def without_excluded_rows(dataset: Dataset, options: SolveOptions) -> tuple[Dataset, tuple[int, ...]]:
    """The dataset without ``options.exclude_rows`` (poses.csv rows), and the rows left out."""
    if not options.exclude_rows:
        return dataset, ()
    unknown = sorted(set(options.exclude_rows) - set(dataset.rows.tolist()))
    if unknown:
        raise SolveError(f"{dataset.path}: cannot exclude row(s) {unknown}: poses.csv has no such row")
    keep = ~np.isin(dataset.rows, options.exclude_rows)
    return dataset.subset(keep), tuple(int(r) for r in dataset.rows[~keep])


def all_priors(dataset: Dataset, options: SolveOptions) -> list[tuple[str, float, float]]:
    """``(name, value, sigma)`` of every parameter prior: the dataset's, then the options'; each checked."""
    priors = [(p.name, p.value, p.sigma) for p in dataset.priors] + list(options.priors)
    for prior in priors:
        check_prior(*prior)
    return priors


def fixed_parameters(model: RobotModel, dataset: Dataset, options: SolveOptions,
                     chosen: ChosenFixed | None) -> tuple[FixedParameter, ...]:
    """The fixed set: override, else ``[identification]``, else chosen from the data, else the default;
    then +fix -free; a parameter with a prior is never fixed."""
    check_names(model, options)
    if options.fixed is not None:
        base, source = options.fixed, "options"
    elif dataset.fixed is not None:
        base, source = dataset.fixed, "dataset"
    elif chooses_from_data(model, dataset, options):
        if chosen is None:
            raise SolveError(f"{dataset.path}: the fixed set of this chain is chosen from the data: "
                             "decide the set-up with graphcal.estimation.graph.decide_setup")
        base, source = chosen.fixed, "data"
    else:
        base, source = default_fixed(model), "default"
    prior_names = {p[0] for p in all_priors(dataset, options)}
    for name in prior_names:
        if name in options.fix or (options.fixed is not None and name in options.fixed):
            raise SolveError(f"parameter '{name}' has a prior but is held fixed; free it or drop the prior")
    reasons = chosen.reasons if chosen is not None and source == "data" else {}
    return tuple(
        FixedParameter(n, source if n in base else "fix", reasons.get(n, "") if n in base else "")
        for n in model.parameter_names
        if (n in base or n in options.fix) and n not in options.free and n not in prior_names
    )


def compliance_joints(model: RobotModel, dataset: Dataset, options: SolveOptions) -> tuple[int, ...]:
    """0-based joints whose spring constants are estimated (``options.compliance``)."""
    if not options.compliance:
        return ()
    if dataset.dynamics is None or dataset.torques is None:
        raise SolveError(
            f"{dataset.path}: estimating spring constants needs a [dynamics] block and torque columns "
            f"tau1..tau{model.n_joints}, or the robot's link masses (decide the set-up with "
            "graphcal.estimation.graph.decide_setup)"
        )
    valid = [spring_name(j) for j in range(model.n_joints)]
    for name in options.compliance:
        if name not in valid:
            raise SolveError(f"{param('compliance')}: unknown spring constant '{name}' (use {', '.join(valid)})")
    return tuple(j for j in range(model.n_joints) if spring_name(j) in options.compliance)


def rod_setup(dataset: Dataset, options: SolveOptions, has_sphere: bool, value: float) -> RodSetup:
    """Whether the rod length is a variable, the sigma (m) of its prior (None: no prior), its start ``value``."""
    rod_sigma = dataset.rod_length_sigma if dataset.rod_length_known and options.rod == "auto" and has_sphere else None
    source = "dataset" if options.rod == "auto" else "options"
    if not has_sphere:
        return RodSetup(False, value, rod_sigma, source)
    if options.rod == "auto":
        return RodSetup((not dataset.rod_length_known) or rod_sigma is not None, value, rod_sigma, source)
    return RodSetup(options.rod == "free", value, rod_sigma, source)


def scale_fixed_by(model: RobotModel, dataset: Dataset, layout: Layout, priors, has_sphere: bool = True) -> list[str]:
    """What fixes the global scale (thesis 3.4); empty when nothing does.

    The sphere constraint is homogeneous in every length (links, fixture
    centres, rod), so some length must be known: the rod, a fixture
    distance, a prior on a non-zero length, or a fixed non-zero length
    other than ``d1`` (which the fixture's height absorbs).
    """
    reasons = []
    if has_sphere and (not layout.rod_free or (dataset.rod_length_known and dataset.rod_length_sigma is not None)):
        reasons.append("the rod length")
    if dataset.fixture_distances:
        reasons.append("fixture distance(s)")
    for name, value, _ in priors:
        if not is_angle(name) and abs(value) > 0:
            reasons.append(f"the prior on {name}")
    for name in layout.fixed:
        if name != "d1" and not is_angle(name) and abs(model.value(name)) > 1e-9:
            reasons.append(f"fixed {name}")
    return reasons


def refuse_scale_free(dataset: Dataset, has_sphere: bool) -> SolveError:
    return SolveError(
        f"{dataset.path}: nothing fixes the scale: "
        + ("the rod length is unknown and " if has_sphere else "")
        + "the constraints are unchanged when every length grows together (thesis 3.4); fix it one of "
        "three ways: (1) measure the rod (rod_length_known = true, with rod_length_sigma), "
        "(2) measure the distance between two fixture positions ([[fixture_distance]]), or "
        "(3) give a known link length ([[parameter_prior]] name = \"a2\", value, sigma; or "
        f"{param('priors')} a2=VALUE:SIGMA)"
    )


def settle(dataset: Dataset, options: SolveOptions, model: RobotModel, *, excluded: tuple[int, ...] = (),
           chosen: ChosenFixed | None = None, check_scale: bool = True, rod_length: float | None = None,
           seating_estimated: bool = False, positioner_chosen: Mapping[str, str] | None = None) -> Setup:
    """The set-up of ``dataset`` (its excluded rows already out, ``excluded`` naming them) under ``options``
    (their seating error filled in, :func:`with_seating_start`) at the starting ``model``.

    ``chosen``: the data-chosen fixed set when :func:`chooses_from_data`. ``check_scale`` False skips the
    refusal of scale-free problems (identifiability studies want to see the scale direction).
    ``rod_length`` (m) overrides the starting rod length; ``seating_estimated``: the solve estimates the
    socket seating error (the options gave none). ``positioner_chosen``: the positioner parameters the data
    cannot identify (name -> the dependency), held at nominal beside its default fixed set unless
    ``options.free`` names them (:func:`graphcal.estimation.graph.positioner_data_fixed`).
    """
    kinds = {f.id: f.kind for f in dataset.fixtures}
    on_socket = np.array([kinds[int(f)] == "socket" for f in dataset.fixture_id], dtype=bool)
    has_sphere = bool(np.any(~on_socket))
    fixed = fixed_parameters(model, dataset, options, chosen)
    fixed_names = tuple(f.name for f in fixed)
    free = tuple(n for n in model.parameter_names if n not in fixed_names)
    springs = compliance_joints(model, dataset, options)
    rod = rod_setup(dataset, options, has_sphere, dataset.rod_length if rod_length is None else float(rod_length))
    pos_fixed: tuple[FixedParameter, ...] = ()
    pos_free: tuple[str, ...] = ()
    if dataset.positioner is None:
        named = [n for n in (*options.fix, *options.free) if is_positioner_name(n)]
        if named:
            raise SolveError(f"{dataset.path}: {named[0]} names a positioner parameter, and the dataset has no "
                             "[positioner]")
    if dataset.positioner is not None:
        given = options.positioner_fixed
        pos = dataset.positioner
        for what, names in (("positioner_fixed", given or ()), ("fix", options.fix), ("free", options.free)):
            try:
                pos.check_names([n for n in names if is_positioner_name(n)])
            except GraphcalError as exc:
                raise SolveError(f"{what if what == 'positioner_fixed' else param(what)}: {exc}") from None
        base = pos.default_fixed() if given is None else tuple(given)
        data = {n: r for n, r in (positioner_chosen or {}).items() if n not in base} if given is None else {}
        held = (set(base) | set(data) | {n for n in options.fix if is_positioner_name(n)}) - set(options.free)

        def held_as(n: str) -> FixedParameter:
            if n in base:
                return FixedParameter(n, "default" if given is None else "options",
                                      pos.fixed_reason(n) if given is None else "")
            if n in data:
                return FixedParameter(n, "data", data[n])
            return FixedParameter(n, "fix")

        pos_fixed = tuple(held_as(n) for n in pos.parameter_names if n in held)
        pos_free = tuple(n for n in dataset.positioner.parameter_names if n not in held)
    layout = Layout(free=free, fixed=fixed_names, fixture_ids=dataset.fixture_ids, rod_free=rod.free,
                    compliance=tuple(spring_name(j) for j in springs), positioner=pos_free)
    priors = all_priors(dataset, options)
    scale = scale_fixed_by(model, dataset, layout, priors, has_sphere)
    if check_scale and not scale:
        raise refuse_scale_free(dataset, has_sphere)
    entries = [Prior(n, v, s, "parameter") for n, v, s in priors]
    if springs:
        sk = dataset.dynamics.spring_constant_sigma
        entries += [Prior(spring_name(j), dataset.dynamics.spring_constant[j], sk[j], "spring")
                    for j in springs if sk[j] > 0]
    if uses_weak_priors(dataset.robot, options.weak_priors):
        entries += [Prior(n, v, s, "weak") for n, v, s in weak_priors(dataset.robot, free, [p.name for p in entries])]
    noise = NoiseSetup(options.noise, options.isotropic_sigma, options.noise_scale, options.socket_sigma,
                       seating_estimated=seating_estimated and bool(np.any(on_socket)) and options.noise != "isotropic")
    return Setup(dataset=dataset, model=model, options=options, layout=layout, fixed=fixed, priors=tuple(entries),
                 rod=rod, noise=noise, excluded_rows=excluded, springs=springs, scale_fixed_by=tuple(scale),
                 on_socket=on_socket,
                 chosen=chosen if chooses_from_data(dataset.robot, dataset, options) else None,
                 positioner_fixed=pos_fixed)


def describe(setup: Setup) -> dict[str, str]:
    """How each part of the problem is set up, in words, for the report (:meth:`Setup.descriptions`)."""
    dataset, options, layout, rod = setup.dataset, setup.options, setup.layout, setup.rod
    has_sphere = setup.has_sphere
    k = options.robust_threshold
    out = {
        "robust": (
            "none (plain least squares)" if options.robust == "none"
            else f"{options.robust.capitalize()} M-estimator, threshold {k:g} per-pose sigma"
            + (f" ({equivalent_threshold(k, 3):.3g} on a socket pose's 3-D norm, the chi quantile of the same tail)"
               if setup.has_socket else "")
        ),
        "scale": ", ".join(setup.scale_fixed_by) or "nothing",
        "priors": "; ".join(f"{p.name} = {p.value:.9g} +/- {p.sigma:.3g}" for p in setup.user_priors) or "none",
        "weak_priors": (
            f"toward nominal on the free robot parameters without a prior: lengths +/- "
            f"{WEAK_PRIOR_SIGMA['length'] * 1e3:g} mm, angles +/- {WEAK_PRIOR_SIGMA['angle'] * 1e3:g} mrad; "
            "not used to judge identifiability"
            if uses_weak_priors(dataset.robot, options.weak_priors)
            else "none (a URDF chain: weak priors on its redundant origin parameters cost held-out accuracy)"
            if options.weak_priors
            else "none (weak_priors off)"
        ),
        "excluded": ", ".join(map(str, setup.excluded_rows)) or "none",
        "fixed": "constants of the factors (not graph variables), held exactly at nominal; no prior",
        "noise": (
            f"isotropic, {options.isotropic_sigma:.3g} m per pose (user's choice)"
            if options.noise == "isotropic"
            else "per pose, joint noise propagated through the joint Jacobian at the current parameters"
            + (" incl. stiffness-correction variance" if dataset.dynamics is not None else "")
            + ("; socket poses: full 3x3 covariance plus "
               f"{options.socket_sigma * (options.noise_scale or 1.0) * 1e6:.0f} um seating error per axis"
               if setup.has_socket else "")
            + (f"; scaled by {options.noise_scale:.4g} from the data (robust scale of the whitened residuals)"
               if options.noise_scale not in (None, 1.0) else "")
        ),
        "rod": (
            "no sphere fixtures (socket poses only)"
            if not has_sphere
            else f"prior {dataset.rod_length:.6f} m +/- {rod.sigma * 1e6:.1f} um (measured)"
            if rod.sigma is not None
            else "estimated, no prior"
            + (" (rod_length_known = false)" if not dataset.rod_length_known else " (user's choice)")
            if layout.rod_free
            else f"held fixed at {rod.value:.6f} m"
            + (" (known, no sigma given)" if options.rod == "auto" else " (user's choice)")
        ),
    }
    if setup.chosen is not None:
        out["chosen_fixed"] = setup.chosen.describe()
    if dataset.positioner is not None:
        carried = ", ".join(map(str, dataset.positioner_fixtures))
        by_reason: dict[str, list[str]] = {}
        for f in setup.positioner_fixed:
            by_reason.setdefault(f.reason, []).append(f.name)
        held = "; ".join(", ".join(names) + (f" ({reason})" if reason else "") for reason, names in by_reason.items())
        out["positioner"] = (f"{dataset.positioner.name} ({dataset.positioner.n_joints} axes, readings "
                             f"{', '.join(dataset.positioner.joint_columns)}) carries fixture {carried}, whose "
                             f"coordinates are in its last frame; estimated: {', '.join(layout.positioner) or 'none'}; "
                             f"held at nominal: {held or 'none'}")
    return out
