"""A default fixed set chosen from the data, for models that have none (URDF chains).

A URDF chain has six origin parameters per joint, far more than the data can
identify: translations of the base are the fixture centre's, rotations of the
base turn the fixtures, a rotation about a joint axis is the next joint's, and
so on. The chain's default fixed set is therefore chosen from the dataset's
own poses, at the nominal model, by the identifiability analysis
(:func:`graphcal.estimation.identifiability.analyse`): columns of the
whitened, column-scaled Jacobian are admitted in a fixed order of preference
and a parameter whose column lies in the span of those already admitted (or
whose std given them exceeds the physical threshold) is fixed, with its
dependency as the reason (``joint_1_z ~ fixture0_z``).

The order of preference, so which member of a dependent group is kept:

1. the fixture centres (they are what a base-frame error looks like to the data),
2. the robot's parameters from the base to the tip, per joint ``x, y, z, roll,
   pitch, yaw``, then the tool offset,
3. the rod length last (the scale; fixed or measured in practice).
"""

from __future__ import annotations

import numpy as np

from graphcal.estimation.identifiability import analyse


def choose_fixed(jacobian: np.ndarray, names: tuple[str, ...], robot_names: tuple[str, ...]
                 ) -> tuple[tuple[str, ...], dict[str, str]]:
    """The robot parameters to fix, in model order, and why (name -> reason).

    ``jacobian`` is the whitened Jacobian (rows x ``len(names)``) with every
    robot parameter of ``robot_names`` free; only robot parameters are ever
    chosen (a fixture coordinate or the rod the data cannot see stays a
    rank problem to report, not a constant to invent).
    """
    ident = analyse(jacobian, names, preferred_fixed=("rod_length",))
    fixed = tuple(n for n in robot_names if n in ident.non_identifiable)
    return fixed, {n: ident.reasons[n] for n in fixed}


def describe_chosen(reasons: dict[str, str]) -> str:
    """One line for the report: ``joint_1_x ~ fixture0_x; joint_1_yaw ~ ...``, each reason's tie."""
    return "; ".join(reason.split("): ", 1)[-1] if "): " in reason else f"{name}: {reason}"
                     for name, reason in reasons.items())
