"""Where the shadow robot goes: true joint configurations with its ball on a sphere or in a socket.

The nominal robot is commanded toward random targets (numerical IK from seeds turned toward each target);
the shadow robot then makes the least joint motion that puts its own ball on the sphere (or in the socket).
"""

from __future__ import annotations

import math

import numpy as np

from graphcal.errors import GraphcalError
from graphcal.robot.ik import position_ik, project_to_sphere
from graphcal.robot.kinematics import tool_positions
from graphcal.robot.model import RobotModel


def _sphere_targets(rng: np.random.Generator, centre: np.ndarray, radius: float, cap: float, m: int) -> np.ndarray:
    """m points uniformly on the cap of half angle ``cap`` (rad) around +z."""
    cos_t = rng.uniform(math.cos(cap), 1.0, m)
    sin_t = np.sqrt(1.0 - cos_t**2)
    phi = rng.uniform(-math.pi, math.pi, m)
    dirs = np.column_stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t])
    return centre + radius * dirs


def ik_seeds_toward(model: RobotModel, rng: np.random.Generator, targets: np.ndarray) -> np.ndarray:
    """IK starting joints, one per target (m, 3): the base turned toward the target, the other
    joints uniform in the middle 60 % of their ranges."""
    lo, hi = np.asarray(model.lower), np.asarray(model.upper)
    mid, half = model.sampling_range()
    q = mid + half * rng.uniform(-0.6, 0.6, (targets.shape[0], model.n_joints))
    q[:, 0] = np.clip(np.arctan2(targets[:, 1], targets[:, 0]) - model.theta[0], lo[0], hi[0])
    return q


def reach_sphere(
    nominal: RobotModel,
    true: RobotModel,
    centre: np.ndarray,
    radius: float,
    n: int,
    rng: np.random.Generator,
    cap: float,
    margin: float,
) -> tuple[np.ndarray, np.ndarray]:
    """n true joint configurations of the shadow robot on one sphere.

    Returns ``(q_true (n, joints), residual (n,))``. Raises GraphcalError when
    the sphere is mostly out of reach.
    """
    found: list[np.ndarray] = []
    total = 0
    attempts = 0
    lo = np.asarray(nominal.lower) + margin
    hi = np.asarray(nominal.upper) - margin
    while total < n and attempts < 20:
        attempts += 1
        m = max(64, 3 * (n - total))
        targets = _sphere_targets(rng, centre, radius, cap, m)
        q, ok = position_ik(nominal, targets, ik_seeds_toward(nominal, rng, targets))
        q, on_sphere = project_to_sphere(true, q, centre, radius)
        ok &= on_sphere & np.all((q >= lo) & (q <= hi), axis=1)
        found.append(q[ok])
        total += int(ok.sum())
    if total < n:
        raise GraphcalError(
            f"only {total} of {n} poses on the sphere (centre {list(np.round(centre, 4))} m, "
            f"rod {radius} m) are reachable inside the joint limits of {nominal.name}; "
            "move the fixture or shorten the rod"
        )
    q_true = np.concatenate(found)[:n]
    residual = np.linalg.norm(tool_positions(true, q_true) - centre, axis=1) - radius
    return q_true, residual


def reach_socket(nominal: RobotModel, true: RobotModel, centre: np.ndarray, n: int, rng: np.random.Generator,
                 margin: float, seat: float) -> tuple[np.ndarray, np.ndarray]:
    """n true joint configurations of the shadow robot with its ball in the socket at ``centre`` (m), each
    from a random start (so in a spread of orientations), the ball off the centre by N(0, ``seat``) m per
    axis. Returns ``(q_true (n, joints), distance of the ball from the centre (n,) m)``."""
    found: list[np.ndarray] = []
    lo, hi = np.asarray(nominal.lower) + margin, np.asarray(nominal.upper) - margin
    mid, half = nominal.sampling_range()  # continuous joints: one turn either way
    for _ in range(20):
        m = max(64, 3 * (n - sum(len(f) for f in found)))
        targets = centre + rng.normal(0.0, seat, (m, 3)) if seat > 0 else np.broadcast_to(centre, (m, 3))
        seeds = mid + half * rng.uniform(-0.8, 0.8, (m, nominal.n_joints))
        q, ok = position_ik(true, targets, seeds, tol=1e-12)
        found.append(q[ok & np.all((q >= lo) & (q <= hi), axis=1)])
        if sum(len(f) for f in found) >= n:
            break
    q_true = np.concatenate(found)[:n]
    if len(q_true) < n:
        raise GraphcalError(f"only {len(q_true)} of {n} poses put the ball in the socket at "
                            f"{list(np.round(centre, 4))} m inside the joint limits of {nominal.name}; move the socket")
    return q_true, np.linalg.norm(tool_positions(true, q_true) - centre, axis=1)
