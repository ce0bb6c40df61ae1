"""Robot stage: robot models (resources/robots/<name>/robot.json, with a URDF, a typed chain or
OPW parameters alone), forward and inverse kinematics, KUKA Status/Turn, and the simulation of a
repair program (reach, joint limits, joint speeds, the motion between the points, collisions and
clearance against the cell, cycle time, placement advice), with an independent numerical check.
Units: mm, degrees, seconds; poses in robot base coordinates unless named.
"""
from .collision import CollisionScene, Obstacle, check_motion, collision_scene, plate_environment
from .kinematics import (configuration, forward, forward_many, inverse, inverse_many, inverse_tcp,
                         joint_margin_deg, joint_margins_deg, link_poses_many, status_turn, tcp_pose,
                         turn_variants, within_limits, wrist_centre_many)
from .model import LinkShape, OpwParameters, RobotModel, TorchShape, UrdfJoint, bundled_robots, load_robot
from .numeric_ik import solve_flange, verify_program
from .placement import PlacementAdvice, placement_advice
from .simulate import PassMotion, Simulation, simulate

__all__ = [
    "CollisionScene", "LinkShape", "Obstacle", "OpwParameters", "PassMotion", "PlacementAdvice",
    "RobotModel", "Simulation", "TorchShape", "UrdfJoint", "bundled_robots", "check_motion",
    "collision_scene", "configuration", "forward", "forward_many", "inverse", "inverse_many",
    "inverse_tcp", "joint_margin_deg", "joint_margins_deg", "link_poses_many", "load_robot",
    "placement_advice", "plate_environment", "simulate", "solve_flange", "status_turn", "tcp_pose",
    "turn_variants", "verify_program", "within_limits", "wrist_centre_many",
]
