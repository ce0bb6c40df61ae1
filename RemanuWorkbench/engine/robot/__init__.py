"""Robot stage: robot models (resources/robots/<name>/robot.json + URDF), forward and inverse
kinematics, KUKA Status/Turn, and the simulation of a repair program (reach, joint limits, joint
speeds, cycle time). Units: mm, degrees, seconds; poses in robot base coordinates unless named.
"""
from .kinematics import (configuration, forward, forward_many, inverse, inverse_many, inverse_tcp,
                         joint_margin_deg, joint_margins_deg, status_turn, tcp_pose, turn_variants,
                         within_limits, wrist_centre_many)
from .model import OpwParameters, RobotModel, UrdfJoint, bundled_robots, load_robot
from .simulate import PassMotion, Simulation, simulate

__all__ = [
    "OpwParameters", "PassMotion", "RobotModel", "Simulation", "UrdfJoint", "bundled_robots",
    "configuration", "forward", "forward_many", "inverse", "inverse_many", "inverse_tcp",
    "joint_margin_deg", "joint_margins_deg", "load_robot", "simulate", "status_turn", "tcp_pose",
    "turn_variants", "within_limits", "wrist_centre_many",
]
