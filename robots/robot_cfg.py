"""`RobotCfg`: what a robot is, as the environment and the builder see it (values in cfg/robot/<name>.yaml).

Joint-indexed values (default pose, PD gains) are dicts keyed by joint name so that a YAML file reads
like a table; `default_pos_array()`, `kp_array()`, `kd_array()` give them in action order.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass(kw_only=True)
class RobotCfg:
    """One robot: model file, action joints and their PD gains, named links and the reward weights."""

    name: str  # registry name ("g1", "h1")
    mjcf: str  # model file, relative to the repository root (see `mjcf_path`)
    base_body: str = "pelvis"  # floating-base body; its free joint is `floating_base`
    imu_site: str = "imu"  # site on the base body for angular velocity and gravity
    joint_names: list[str]  # action order; qpos[7:7+A] and the actuators follow it
    default_joint_pos: dict[str, float]  # rad, the standing pose; PD target = default + scale * action
    stiffness: dict[str, float]  # PD kp, N m / rad
    damping: dict[str, float]  # PD kd, N m s / rad
    action_scale: float = 0.25  # target offset (rad) per unit action
    foot_bodies: list[str]  # [left, right]
    knee_bodies: list[str]  # [left, right] (shanks), for the knee lateral distance reward
    foot_sole_sites: list[list[str]]  # per foot: 4 sole-corner sites [front-left, front-right, back-left, back-right]
    collision_bodies: list[str]  # C_l^e: the only links that collide with the terrain (feet included)
    hip_joints: list[str]  # joints of the "hip joint deviation" reward
    arm_joints: list[str]  # joints of the "arm joint deviation" reward
    waist_joints: list[str] = field(default_factory=list)  # joints of the "waist joint deviation" reward
    base_height_target: float  # m, target of the base height reward
    min_feet_distance: float  # m, minimum lateral distance between the feet (and the knees)
    init_height: float  # m, base height at the default pose with the soles on flat ground
    reward_weights: dict[str, float]  # reward term name -> weight (the paper's column for this robot)

    def __post_init__(self) -> None:
        joints = list(self.joint_names)
        if len(set(joints)) != len(joints):
            raise ValueError(f"joint_names has duplicates: {joints}")
        for field_name in ("default_joint_pos", "stiffness", "damping"):
            keys = set(getattr(self, field_name))
            if keys != set(joints):
                missing, extra = sorted(set(joints) - keys), sorted(keys - set(joints))
                raise ValueError(f"{field_name} must have exactly one entry per joint in joint_names; "
                                 f"missing {missing}, unknown {extra}")
        for field_name in ("hip_joints", "arm_joints", "waist_joints"):
            unknown = sorted(set(getattr(self, field_name)) - set(joints))
            if unknown:
                raise ValueError(f"{field_name} names joints not in joint_names: {unknown}; valid: {joints}")
        for field_name in ("foot_bodies", "knee_bodies"):
            if len(getattr(self, field_name)) != 2:
                raise ValueError(f"{field_name} must be [left, right], got {getattr(self, field_name)}")
        if len(self.foot_sole_sites) != 2 or any(len(s) != 4 for s in self.foot_sole_sites):
            raise ValueError("foot_sole_sites must be two lists (left, right foot) of 4 site names each")
        not_colliding = sorted(set(self.foot_bodies) - set(self.collision_bodies))
        if not_colliding:
            raise ValueError(f"foot_bodies must be collision_bodies too: {not_colliding}")
        if self.action_scale <= 0:
            raise ValueError(f"action_scale must be positive, got {self.action_scale}")

    @property
    def mjcf_path(self) -> Path:
        """Absolute path of the model file."""
        return REPO_ROOT / self.mjcf

    @property
    def num_actions(self) -> int:
        return len(self.joint_names)

    def _array(self, values: dict[str, float]) -> np.ndarray:
        return np.array([values[j] for j in self.joint_names], dtype=np.float64)

    def default_pos_array(self) -> np.ndarray:
        """Default joint positions (rad), action order."""
        return self._array(self.default_joint_pos)

    def kp_array(self) -> np.ndarray:
        """PD stiffness (N m / rad), action order."""
        return self._array(self.stiffness)

    def kd_array(self) -> np.ndarray:
        """PD damping (N m s / rad), action order."""
        return self._array(self.damping)
