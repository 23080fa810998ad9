"""How a dataset is solved: :class:`SolveOptions` and its JSON form.

Plain data with no GTSAM in it, so that the command line can read the
defaults without loading the solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

from graphcal.errors import SolveError, param

#: M-estimators a pose's noise model can be wrapped in (``none``: plain least squares).
ROBUST_KINDS = ("huber", "cauchy", "none")

#: The least outlier threshold, in sigmas (it grows with the number of poses: graphcal.estimation.outliers).
OUTLIER_THRESHOLD = 3.0


@dataclass(frozen=True)
class SolveOptions:
    """How to set up and solve the identification.

    Attributes
    ----------
    fixed
        the whole fixed set, overriding the dataset's ``[identification]``
        and the default (None: use those).
    fix, free
        names added to / removed from the fixed set.
    noise
        ``"propagated"`` (joint noise through the joint Jacobian, the
        default) or ``"isotropic"`` (every pose ``isotropic_sigma`` m).
    covariance_scale
        ``"auto"`` scales the covariance by the reduced
        chi-square when it exceeds 1, ``"always"``, or ``"never"``.
    rank_tolerance
        relative singular value (of the column-scaled,
        whitened Jacobian) below which a direction counts as unobservable.
    rod
        ``"auto"`` follows the dataset (prior with ``rod_length_sigma``,
        fixed when known without sigma, estimated when unknown); ``"free"``
        estimates it with no prior; ``"fixed"`` holds it at the dataset's value.
    robust
        ``"huber"`` (default), ``"cauchy"`` or ``"none"``: the M-estimator
        wrapped around each pose's noise model, with its threshold at
        ``robust_threshold`` per-pose sigmas.
    priors
        extra ``(name, value, sigma)`` priors on robot parameters
        (m or rad), added to the dataset's ``[[parameter_prior]]``; a
        parameter with a prior is estimated.
    exclude_rows
        poses.csv rows left out of the fit (reported as excluded).
    noise_scale
        multiply every pose's noise std by this; None (default)
        estimates it from the data when the robust scale of the whitened
        residuals exceeds 1.5 (and the loss is robust), 1.0 never scales.
    socket_sigma
        seating error of the ball in a socket (m, per axis, isotropic),
        added to the propagated joint noise of every socket pose:
        ``Sigma = J_q Sigma_q J_q^T + socket_sigma^2 I``. A socket is not a
        perfect point: the ball's play in it and how it is pressed in move the
        centre by a tenth of a millimetre whatever the joints read. None (the
        default) estimates it from the residuals: the value at which the
        inlier reduced chi-square is 1 (:mod:`graphcal.estimation.seating`),
        reported with its std; the noise scale is then not estimated. Not used
        for sphere poses or with ``noise="isotropic"``.
    weak_priors
        weak priors toward nominal on every free robot parameter
        without a prior of its own (10 mm on lengths, 50 mrad on angles;
        :mod:`graphcal.estimation.priors`). They keep parameters the data
        barely see from drifting and never decide identifiability; the report
        says, per parameter, whether the data or the prior determined it.
    compliance
        spring constants to estimate with the geometry, named
        ``spring1..springn`` (rad/(N m), motor side; beyond the thesis). Needs
        ``[dynamics]`` and torques; a ``spring_constant_sigma`` becomes their prior. Without torque
        columns the load is the robot's gravity torque (its link masses; gear ratio 1, arm-side
        compliances, ``graphcal.estimation.gravity_load``); ``("all",)``: every joint the data see.
    inertials
        a built-in robot, robot TOML or URDF whose link masses (by link name) give a URDF robot without
        inertials its gravity torques; None: the robot's own.
    positioner_fixed
        the positioner's parameters held at nominal (``pos_...``); None: its
        default fixed set (:meth:`graphcal.robot.positioner.Positioner.default_fixed`).
    """

    fixed: tuple[str, ...] | None = None
    fix: tuple[str, ...] = ()
    free: tuple[str, ...] = ()
    noise: str = "propagated"
    isotropic_sigma: float | None = None
    max_iterations: int = 100
    relative_tolerance: float = 1e-12
    covariance_scale: str = "auto"
    rank_tolerance: float = 1e-8
    rod: str = "auto"
    robust: str = "huber"
    robust_threshold: float = 3.0
    priors: tuple[tuple[str, float, float], ...] = ()
    exclude_rows: tuple[int, ...] = ()
    compliance: tuple[str, ...] = ()
    inertials: str | None = None
    noise_scale: float | None = None
    socket_sigma: float | None = None
    weak_priors: bool = True
    positioner_fixed: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.socket_sigma is not None and not self.socket_sigma >= 0:
            raise SolveError("socket_sigma (the socket seating error, m) must be zero or positive")
        if self.noise_scale is not None and not self.noise_scale > 0:
            raise SolveError("noise_scale must be positive")
        if self.robust not in ROBUST_KINDS:
            raise SolveError(f"robust must be one of {', '.join(ROBUST_KINDS)}, got '{self.robust}'")
        if not self.robust_threshold > 0:
            raise SolveError("the robust threshold (in per-pose sigmas) must be positive")
        if self.rod not in ("auto", "free", "fixed"):
            raise SolveError(f"rod must be auto, free or fixed, got '{self.rod}'")
        if self.noise not in ("propagated", "isotropic"):
            raise SolveError(f"noise must be 'propagated' or 'isotropic', got '{self.noise}'")
        if self.noise == "isotropic" and not (self.isotropic_sigma and self.isotropic_sigma > 0):
            raise SolveError(f"noise 'isotropic' needs a positive residual std {param('isotropic_sigma')} (m)")
        if self.covariance_scale not in ("auto", "always", "never"):
            raise SolveError(f"covariance_scale must be auto, always or never, got '{self.covariance_scale}'")
        if self.max_iterations < 1:
            raise SolveError("max_iterations must be at least 1")
        both = sorted(set(self.fix) & set(self.free))
        if both:
            raise SolveError(f"{param('fix')} and {param('free')} both name {', '.join(both)}; say once whether "
                             "each is fixed")
        for name, value, sigma in self.priors:
            if not (math.isfinite(value) and math.isfinite(sigma) and sigma > 0):
                raise SolveError(f"prior on {name}: value {value:g}, sigma {sigma:g}: the value must be finite and the "
                                 "sigma finite and positive (m or rad)")
        fixed_with_prior = sorted({name for name, _, _ in self.priors} & set(self.fix))
        if fixed_with_prior:
            raise SolveError(f"{', '.join(fixed_with_prior)}: {param('fix')} holds it at nominal and a prior estimates "
                             "it; give one or the other")


def options_to_json(options: SolveOptions, fixed: Sequence[str]) -> dict:
    """The options a result was solved with, resolved (the actual fixed set), as JSON data."""
    return {
        "fixed": list(fixed),
        "noise": options.noise,
        "isotropic_sigma": options.isotropic_sigma,
        "max_iterations": options.max_iterations,
        "relative_tolerance": options.relative_tolerance,
        "covariance_scale": options.covariance_scale,
        "rank_tolerance": options.rank_tolerance,
        "rod": options.rod,
        "robust": options.robust,
        "robust_threshold": options.robust_threshold,
        "priors": [list(p) for p in options.priors],
        "exclude_rows": list(options.exclude_rows),
        "compliance": list(options.compliance),
        **({"inertials": options.inertials} if options.inertials is not None else {}),
        "noise_scale": options.noise_scale,
        "socket_sigma": options.socket_sigma,
        "weak_priors": options.weak_priors,
        **({} if options.positioner_fixed is None else {"positioner_fixed": list(options.positioner_fixed)}),
    }


def options_from_json(data: Mapping) -> SolveOptions:
    """Inverse of :func:`options_to_json`: re-solving with these reproduces the result."""
    return SolveOptions(
        fixed=tuple(data["fixed"]),
        noise=data.get("noise", "propagated"),
        isotropic_sigma=data.get("isotropic_sigma"),
        max_iterations=int(data.get("max_iterations", 100)),
        relative_tolerance=float(data.get("relative_tolerance", 1e-12)),
        covariance_scale=data.get("covariance_scale", "auto"),
        rank_tolerance=float(data.get("rank_tolerance", 1e-8)),
        rod=data.get("rod", "auto"),
        robust=data.get("robust", "huber"),
        robust_threshold=float(data.get("robust_threshold", 3.0)),
        priors=tuple((str(n), float(v), float(sd)) for n, v, sd in data.get("priors", [])),
        exclude_rows=tuple(int(r) for r in data.get("exclude_rows", [])),
        compliance=tuple(data.get("compliance", [])),
        inertials=data.get("inertials"),
        noise_scale=data.get("noise_scale"),
        socket_sigma=None if data.get("socket_sigma", 0.0) is None else float(data.get("socket_sigma", 0.0)),
        weak_priors=bool(data.get("weak_priors", False)),
        positioner_fixed=None if data.get("positioner_fixed") is None else tuple(data["positioner_fixed"]),
    )

