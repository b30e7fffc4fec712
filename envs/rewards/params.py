"""Reward parameters that are not weights: thresholds and soft-limit factors (embedded in the env config).

The weights live with the robot (`RobotCfg.reward_weights`, the paper's per-robot column); these numbers
are the same for every robot and shape what a term measures, so they get their own small dataclass.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch

from envs.rewards.regularisation_curriculum import RegularisationCurriculumCfg

REWARD_CLIPS = ("regularisation", "total", "none")


@dataclass
class RewardParamsCfg:
    # collision: a non-foot C_l^e body counts as colliding above this net contact force (N); paper: 0.1
    collision_force_threshold: float = 0.1
    # feet_air_time: air time (s) a step must exceed to be rewarded (legged_gym, paper: 0.5)
    air_time_target: float = 0.5
    # feet_air_time: no air-time reward while the speed command v_c is below this (m/s; legged_gym: 0.1)
    air_time_min_command: float = 0.1
    # a foot is in contact when the vertical contact force exceeds this (N; legged_gym: 1.0), see FeetAirTime
    feet_contact_force_threshold: float = 1.0
    # feet_stumble: a foot stumbles when |f_xy| > ratio * |f_z| (paper: 3)
    stumble_force_ratio: float = 3.0
    # feet_edge: a height step of more than this between neighbouring grid cells is an edge (m), and a
    # sole point within edge_width (m) of one is on the edge (Extreme Parkour marks the cells next to a step)
    edge_min_step: float = 0.05
    edge_width: float = 0.05
    # tracking_goal_vel divides by max(v_c, floor) (m/s): bounded near v_c = 0, exact for v_c >= floor
    goal_vel_command_floor: float = 0.1
    # soft joint-position limits: the middle `factor` of the hard range (legged_gym humanoids: 0.9)
    soft_joint_pos_limit_factor: float = 0.9
    # soft joint-speed limits: factor * hard limit (legged_gym: 1.0)
    soft_joint_vel_limit_factor: float = 1.0
    # soft torque limits: factor * actuator limit; below 1 because MuJoCo clips torques at the hard limit,
    # so at 1.0 the torque_limits term could never fire
    soft_torque_limit_factor: float = 0.9
    # How the summed step reward is clipped (envs/rewards/compute.py):
    #   regularisation: only the sum of the regularisation terms (every term not in task_terms) is
    #     floored, at -regularisation_floor x the step's positive task reward. The task terms always
    #     count in full: one colliding link costs less than nine, and at least (1 - floor) of the goal and
    #     yaw reward survives however large action_rate etc. get (a fresh humanoid with large action noise).
    #     Without collisions the total stays >= 0, so falling early never pays (legged_gym's reason to clip).
    #   total: legged_gym's only_positive_rewards, max(sum, 0): one G1 link in collision (-0.3 per step)
    #     already cancels the best step's 0.08, so one link and nine cost the same, and action_rate alone
    #     zeroes every step once the action std passes ~0.58.
    #   none: the plain sum.
    # Per-term episode logs stay unclipped; the share of steps whose regularisation was clipped is logged.
    reward_clip: str = "regularisation"
    regularisation_floor: float = 0.5
    # The task terms (the paper's goal velocity, yaw tracking and collision, and our termination and
    # feet_edge penalties): never clipped, nor scaled by the regularisation curriculum.
    task_terms: tuple[str, ...] = ("tracking_goal_vel", "tracking_yaw", "collision", "termination", "feet_edge")
    # the regularisation sum weighted by a scale that grows to 1 while few steps are clipped
    # (envs/rewards/regularisation_curriculum.py); off: the weights count in full from the start
    regularisation_curriculum: RegularisationCurriculumCfg = field(default_factory=RegularisationCurriculumCfg)

    def __post_init__(self) -> None:
        for name in ("soft_joint_pos_limit_factor", "soft_joint_vel_limit_factor", "soft_torque_limit_factor"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ValueError(f"RewardParamsCfg.{name} must be in (0, 1], got {value}")
        for name in ("collision_force_threshold", "feet_contact_force_threshold", "stumble_force_ratio",
                     "air_time_target", "air_time_min_command", "edge_width"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"RewardParamsCfg.{name} must be >= 0, got {getattr(self, name)}")
        if self.reward_clip not in REWARD_CLIPS:
            raise ValueError(f"RewardParamsCfg.reward_clip {self.reward_clip!r} is not one of {list(REWARD_CLIPS)}")
        if not 0.0 <= self.regularisation_floor <= 1.0:
            raise ValueError(f"RewardParamsCfg.regularisation_floor must be in [0, 1], got {self.regularisation_floor}")
        if self.edge_min_step <= 0.0:
            raise ValueError(f"RewardParamsCfg.edge_min_step must be > 0 m, got {self.edge_min_step}")
        if self.goal_vel_command_floor <= 0.0:
            raise ValueError(f"RewardParamsCfg.goal_vel_command_floor must be > 0, got {self.goal_vel_command_floor}")


def soft_joint_pos_limits(hard: torch.Tensor, factor: float) -> torch.Tensor:
    """(A, 2) [min, max] -> the middle `factor` of each range, centred on the range's midpoint."""
    if hard.ndim != 2 or hard.shape[1] != 2:
        raise ValueError(f"joint position limits must have shape (A, 2), got {tuple(hard.shape)}")
    mid = hard.mean(dim=1)
    half = 0.5 * (hard[:, 1] - hard[:, 0]) * factor
    return torch.stack([mid - half, mid + half], dim=1)


def soft_limits(hard: torch.Tensor, factor: float) -> torch.Tensor:
    """Symmetric magnitude limits (joint speed, torque), shape (A,): factor * hard."""
    if hard.ndim != 1:
        raise ValueError(f"magnitude limits must have shape (A,), got {tuple(hard.shape)}")
    return hard * factor
