"""An independent reference for URDF chains: every joint of the chain composed as the URDF says, fixed ones
included (no folding), one pose at a time, read with urdf_parser_py directly."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from graphcal.robot.urdf import transform


def naive_forward(path, base, tip, q):
    """Tip frames (N, 4, 4) of the chain ``base`` -> ``tip`` for joints ``q`` (N, n), composed joint by joint."""
    from urdf_parser_py.urdf import URDF as Parser

    robot = Parser.from_xml_string(Path(path).read_bytes())
    out = []
    for qk in q:
        frame, i = np.eye(4), 0
        for name in robot.get_chain(base, tip, links=False):
            joint = robot.joint_map[name]
            o = joint.origin
            frame = frame @ transform(o.xyz if o else (0, 0, 0), o.rpy if o else (0, 0, 0))
            if joint.type != "fixed":
                axis = np.asarray(joint.axis if joint.axis is not None else (1, 0, 0), float)
                axis /= np.linalg.norm(axis)
                k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
                motion = np.eye(4)
                if joint.type == "prismatic":
                    motion[:3, 3] = qk[i] * axis
                else:
                    motion[:3, :3] = np.eye(3) + np.sin(qk[i]) * k + (1 - np.cos(qk[i])) * k @ k
                frame = frame @ motion
                i += 1
        out.append(frame)
    return np.array(out)
