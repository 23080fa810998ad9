"""graphcal: kinematic robot calibration with a double ball-bar, as a GTSAM factor graph."""

from graphcal.errors import DatasetError, GraphcalError, ModelError, SolveError
from graphcal.robot.kinematics import forward, jacobians, joint_jacobian, parameter_jacobian, tool_positions
from graphcal.robot.model import RobotModel, builtin_robots, load_robot

__version__ = "0.1.0"

__all__ = [
    "DatasetError",
    "GraphcalError",
    "ModelError",
    "RobotModel",
    "SolveError",
    "builtin_robots",
    "forward",
    "jacobians",
    "joint_jacobian",
    "load_robot",
    "parameter_jacobian",
    "tool_positions",
]
