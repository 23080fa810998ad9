"""Weak priors toward nominal, and what the data determined against what a prior did.

Every free robot parameter without a prior of its own gets a weak prior
toward its nominal value (``SolveOptions.weak_priors``, on by default):
:data:`WEAK_PRIOR_SIGMA` per kind, 10 mm on lengths and 50 mrad on angles,
far wider than any manufacturing error the data have to find. Where the data
determine a parameter (the usual case: stds of um and urad) the prior changes
nothing measurable (an estimate moves by ``(std / prior)^2`` of its
deviation from nominal, 1e-6 at 10 um). Where the data barely see it (a
parameter tied at the nominal geometry and only weakly determined away from
it, such as a Panda's ``d6`` when the ball is a fraction of a millimetre off
the joint-7 axis), the prior keeps it from drifting to where noise puts it.

Weak priors never decide identifiability: the rank checks use the data
(and the user's priors) alone, so a parameter the data cannot see is still
refused with its dependency named. The ratio of a parameter's posterior std
to its prior std says which determined it: near 0 the data, near 1 the
prior (:func:`prior_shares`).
"""

from __future__ import annotations

from typing import Iterable, Mapping

from graphcal.errors import SolveError
from graphcal.robot.model import RobotModel, is_angle
from graphcal.units import ANGLE, LINK, POSITION, ROD

#: The weak prior's std per kind of parameter: lengths in m, angles in rad.
WEAK_PRIOR_SIGMA = {"length": 0.01, "angle": 0.05}

#: A posterior/prior std ratio at or above this means the prior carries more information than the data
#: (posterior variance 1 / (1/s_data^2 + 1/s_prior^2): the two are equal at 1/sqrt(2) = 0.707).
PRIOR_DOMINATES = 0.7


def uses_weak_priors(model: RobotModel, weak_priors_option: bool) -> bool:
    """Whether a solve puts weak priors on every free robot parameter (``SolveOptions.weak_priors``).

    Not for a URDF chain: its free set is chosen from the data to be exactly independent, in a redundant
    parametrisation (six origin numbers per joint) where a prior toward nominal on each free one is a
    different, arbitrary prior on the geometry. Measured on the MUKCa panda_2 recordings (held-out
    consistency trained on one placement, mean / median): 763 / 552 um with them, 722 / 526 um
    without, the modified-DH Panda with them 716 / 526 um. Weak priors still go on the parameters tied at
    nominal while the solve looks for them away from it.
    """
    return weak_priors_option and not model.chain.redundant


def weak_sigma(name: str) -> float:
    """The weak prior's std of parameter ``name`` (m or rad)."""
    return WEAK_PRIOR_SIGMA["angle" if is_angle(name) else "length"]


def weak_priors(model: RobotModel, free: Iterable[str], held: Iterable[str]) -> list[tuple[str, float, float]]:
    """``(name, nominal, sigma)`` for every parameter of ``free`` not in ``held`` (those with a prior)."""
    held = set(held)
    return [(n, model.value(n), weak_sigma(n)) for n in free if n not in held]


def prior_shares(stddev: Mapping[str, float], prior_sigma: Mapping[str, float], weak: Iterable[str]
                 ) -> dict[str, dict[str, float | bool | str]]:
    """Per parameter with a prior: its std, the prior's, their ratio and what determined it.

    ``determined_by`` is ``"data"`` below :data:`PRIOR_DOMINATES` and ``"prior"`` from it on.
    """
    weak = set(weak)
    out: dict[str, dict[str, float | bool | str]] = {}
    for name, sigma in prior_sigma.items():
        std = float(stddev[name])
        ratio = std / sigma
        out[name] = {"stddev": std, "prior_sigma": float(sigma), "ratio": ratio, "weak": name in weak,
                     "determined_by": "prior" if ratio >= PRIOR_DOMINATES else "data"}
    return out


#: The finest std a prior can have (m or rad): below it no measurement of a robot can reach, and the
#: prior's weight 1/sigma^2 swamps every other factor of the graph.
FINEST_PRIOR_SIGMA = 1e-9


def check_prior(name: str, value: float, sigma: float) -> None:
    """Refuse a parameter prior whose value no robot cell can have (:mod:`graphcal.units`: a length in mm, an
    angle in degrees) or whose sigma is finer than :data:`FINEST_PRIOR_SIGMA`; spring constants are not checked."""
    if name.startswith("spring"):
        return
    table = (ANGLE if is_angle(name) else POSITION if name.startswith("fixture")
             else ROD if name == "rod_length" else LINK)
    table.check(value, f"prior on {name}: value", SolveError)
    if not sigma >= FINEST_PRIOR_SIGMA:
        raise SolveError(f"prior on {name}: sigma {sigma:g} {table.unit} is finer than any measurement "
                         f"(at least {FINEST_PRIOR_SIGMA:g} {table.unit})")
