"""Pure geometry, kinematics and safety maths of a 3-DOF CTS. No I/O here."""

from .errors import CtsCoreError, KinematicsError, LimitError
from .geometry import TTP_GEOMETRY, CtsGeometry
from .kinematics import Movers, Nodes, Pose, forward, inverse, jacobian, nodes
from .limits import Range, Workspace, check_movers
from .rig import AXIS_NAMES, Axes, AxisConfig, PotCalibration, Rig, solve_movers, solve_pose

__all__ = [
    "AXIS_NAMES",
    "TTP_GEOMETRY",
    "Axes",
    "AxisConfig",
    "CtsCoreError",
    "CtsGeometry",
    "KinematicsError",
    "LimitError",
    "Movers",
    "Nodes",
    "Pose",
    "PotCalibration",
    "Range",
    "Rig",
    "Workspace",
    "check_movers",
    "forward",
    "inverse",
    "jacobian",
    "nodes",
    "solve_movers",
    "solve_pose",
]
