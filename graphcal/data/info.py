"""A plain-text summary of a dataset (``graphcal info``)."""

from __future__ import annotations

import math

import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.errors import GraphcalError
from graphcal.robot.model import default_fixed


def format_info(ds: Dataset) -> str:
    """A summary of a dataset: robot, poses per fixture, joint use, dynamics, fixed set."""
    robot = ds.robot
    lines = [f"dataset    {ds.path}", f"robot      {robot.name} ({ds.robot_spec}): {robot.description}"]
    lines.append(f"poses      {ds.n_poses}")
    counts = ds.poses_per_fixture()
    for f in ds.fixtures:
        c = ", ".join(f"{v:.4f}" for v in f.centre)
        lines.append(f"  fixture {f.id} ({f.kind}): {counts[f.id]} poses, centre guess [{c}] m")
    for fd in ds.fixture_distances:
        lines.append(
            f"  distance fixture {fd.between[0]} - {fd.between[1]}: {fd.distance:.6f} m "
            f"+/- {fd.sigma * 1e6:.1f} um"
        )
    if any(f.kind == "sphere" for f in ds.fixtures):
        state = "known" if ds.rod_length_known else "unknown, to be estimated"
        sig = f" +/- {ds.rod_length_sigma * 1e6:.1f} um" if ds.rod_length_sigma else ""
        lines.append(f"rod length {ds.rod_length:.6f} m{sig} ({state})")
    noise = ", ".join(f"{v * 1e6:.1f}" for v in ds.joint_noise)
    lines.append(f"noise      [{noise}] urad per joint")
    lines.append("joint ranges used [deg] (limits [deg], fraction of range used):")
    qmin, qmax = ds.q_measured.min(axis=0), ds.q_measured.max(axis=0)
    for i in range(robot.n_joints):
        span = robot.upper[i] - robot.lower[i]
        lines.append(
            f"  q{i + 1}: {math.degrees(qmin[i]):8.2f} .. {math.degrees(qmax[i]):8.2f}"
            f"   ({math.degrees(robot.lower[i]):7.1f} .. {math.degrees(robot.upper[i]):7.1f}, "
            f"{(qmax[i] - qmin[i]) / span:5.1%})"
        )
    pos = ds.positioner
    if pos is not None:
        place = ", ".join(f"{v:.4f}" for v in pos.placement[:3])
        lines.append(f"positioner {pos.name}: {pos.n_joints} axes at [{place}] m, carries fixture(s) "
                     f"{', '.join(map(str, ds.positioner_fixtures))} (centres in its last frame), encoder noise "
                     f"[{', '.join(f'{v * 1e6:.1f}' for v in ds.positioner_noise)}] urad")
        emin, emax = ds.e.min(axis=0), ds.e.max(axis=0)
        for j in range(pos.n_joints):
            lines.append(f"  e{j + 1}: {math.degrees(emin[j]):8.2f} .. {math.degrees(emax[j]):8.2f}"
                         f"   ({math.degrees(pos.lower[j]):7.1f} .. {math.degrees(pos.upper[j]):7.1f})")
    if ds.torques is None:
        lines.append("torques    none")
    else:
        tmax = np.abs(ds.torques).max(axis=0)
        lines.append("torques    tau1..tau{}: max |tau| [{}] N m".format(
            robot.n_joints, ", ".join(f"{v:.2f}" for v in tmax)))
    if ds.dynamics is None:
        lines.append("dynamics   no stiffness correction")
    else:
        corr = np.abs(ds.q_measured - ds.q).max(axis=0)
        lines.append(
            "dynamics   stiffness correction (eq. 5.1) applied: max |correction| [{}] urad".format(
                ", ".join(f"{v * 1e6:.1f}" for v in corr))
        )
    if ds.fixed is not None:
        lines.append(f"fixed      {', '.join(ds.fixed)} (from [identification])")
    elif robot.chain.fixed_from_data:
        lines.append("fixed      chosen from the data when solving (a URDF chain: graphcal.estimation.free_set)")
    else:
        try:
            lines.append(f"fixed      {', '.join(default_fixed(robot))} (default)")
        except GraphcalError as exc:
            lines.append(f"fixed      none set: {exc}")
    return "\n".join(lines)

