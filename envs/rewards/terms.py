"""The paper's reward table (appendix "Reward Functions") as a registry of small batched functions.

Each term maps `RewardInputs` to an UNSCALED value of shape (N,); the sign and size come from the weight
(`RobotCfg.reward_weights`, applied by `envs.rewards.compute`). Where the paper's formula is garbled or
ambiguous, the docstring says which reading is implemented and why.
"""
from __future__ import annotations

from typing import Callable

import torch

from envs.rewards.air_time import feet_in_contact
from envs.rewards.inputs import RewardInputs

RewardFn = Callable[[RewardInputs], torch.Tensor]

REWARDS: dict[str, RewardFn] = {}


def reward(name: str) -> Callable[[RewardFn], RewardFn]:
    """Register `fn` under `name` (the key used in the reward-weight configuration)."""

    def register(fn: RewardFn) -> RewardFn:
        if name in REWARDS:
            raise ValueError(f"reward term '{name}' is registered twice")
        REWARDS[name] = fn
        return fn

    return register


def _sq_sum(x: torch.Tensor) -> torch.Tensor:
    return torch.sum(torch.square(x), dim=-1)


def _lateral_axis(yaw: torch.Tensor) -> torch.Tensor:
    """(N,) yaw -> (N, 2) world xy unit vector of the base-yaw frame's y axis."""
    return torch.stack([-torch.sin(yaw), torch.cos(yaw)], dim=-1)


def _below_min_distance(dist: torch.Tensor, d_min: float) -> torch.Tensor:
    """The paper writes (dist - d_min) with a positive weight; taken as min(dist - d_min, 0), a penalty
    only when closer than d_min (otherwise spreading the feet without bound would pay)."""
    return torch.clamp(dist - d_min, max=0.0)


# ---------------------------------------------------------------- task rewards

@reward("tracking_goal_vel")
def tracking_goal_vel(s: RewardInputs) -> torch.Tensor:
    """min(<d, v_xy>, v_c) / max(v_c, floor): the world-xy base velocity PROJECTED on the unit goal
    direction d (Extreme Parkour), which rewards progress towards the goal; the paper's table writes the
    speed |v_xy|, which would also pay for walking sideways or away. The denominator's floor
    (`params.goal_vel_command_floor`, 0.1 m/s) keeps the term bounded as v_c -> 0 and defines it there:
    at v_c = 0 it is min(<d, v_xy>, 0) / floor (0 when not moving away from the goal, negative when
    moving away); for v_c >= floor it is exactly Extreme Parkour's term (1 at or above the command)."""
    progress = torch.sum(s.goal_dir * s.base_lin_vel_world[:, :2], dim=-1)
    return torch.minimum(progress, s.command_vel) / torch.clamp(s.command_vel, min=s.params.goal_vel_command_floor)


@reward("tracking_yaw")
def tracking_yaw(s: RewardInputs) -> torch.Tensor:
    """exp(-|delta_yaw|), delta_yaw = wrapped heading error to the next goal: Extreme Parkour's form of
    the paper's garbled formula (which exponentiates the goal direction vector itself)."""
    return torch.exp(-torch.abs(s.delta_yaw))


@reward("collision")
def collision(s: RewardInputs) -> torch.Tensor:
    """Number of C_l^e bodies other than the feet whose net contact force exceeds
    `params.collision_force_threshold` (0.1 N); feet touch the ground by design."""
    over = torch.linalg.vector_norm(s.contact_forces, dim=-1) > s.params.collision_force_threshold
    return torch.sum(over & ~s.foot_body_mask, dim=-1).to(torch.float32)


@reward("termination")
def termination(s: RewardInputs) -> torch.Tensor:
    """1 on the step a robot fails (fall, roll/pitch, gap), else 0: legged_gym's `termination` term. Not in
    the paper's table (our addition, cfg/robot/*.yaml says why): without it a robot that lunges towards
    the goal collects goal-velocity reward until it hits the ground, a local optimum that held the
    episode length at ~1.5 s on flat ground."""
    if s.terminated is None:
        raise ValueError("the termination reward term needs RewardInputs.terminated (N,) bool")
    return s.terminated.to(torch.float32)


# ---------------------------------------------------------------- regularisation rewards

@reward("lin_vel_z")
def lin_vel_z(s: RewardInputs) -> torch.Tensor:
    """v_z^2 of the base, base frame."""
    return torch.square(s.base_lin_vel[:, 2])


@reward("ang_vel_xy")
def ang_vel_xy(s: RewardInputs) -> torch.Tensor:
    """|omega_xy|^2: base roll and pitch rates, base frame."""
    return _sq_sum(s.base_ang_vel[:, :2])


@reward("orientation")
def orientation(s: RewardInputs) -> torch.Tensor:
    """g_x^2 + g_y^2 of the gravity direction in the base frame (0 when upright)."""
    return _sq_sum(s.projected_gravity[:, :2])


@reward("dof_acc")
def dof_acc(s: RewardInputs) -> torch.Tensor:
    """|qdd|^2 over the actuated joints."""
    return _sq_sum(s.joint_acc)


@reward("dof_vel")
def dof_vel(s: RewardInputs) -> torch.Tensor:
    """|qd|^2 over the actuated joints."""
    return _sq_sum(s.joint_vel)


@reward("torques")
def torques(s: RewardInputs) -> torch.Tensor:
    """|tau / kp|^2 (the paper's normalisation: torque in units of the PD stiffness, i.e. radians of
    position error, so stiff and soft joints weigh alike)."""
    return _sq_sum(s.torques / s.kp)


@reward("action_rate")
def action_rate(s: RewardInputs) -> torch.Tensor:
    """|a_t - a_{t-1}|^2."""
    return _sq_sum(s.actions - s.last_actions)


@reward("dof_pos_limits")
def dof_pos_limits(s: RewardInputs) -> torch.Tensor:
    """sum_j relu(q - q_max) + relu(q_min - q), against the (soft) limits the env passes."""
    lower, upper = s.joint_pos_limits[:, 0], s.joint_pos_limits[:, 1]
    return torch.sum(torch.relu(s.joint_pos - upper) + torch.relu(lower - s.joint_pos), dim=-1)


@reward("dof_vel_limits")
def dof_vel_limits(s: RewardInputs) -> torch.Tensor:
    """sum_j relu(|qd| - qd_max) (the paper's RELU; legged_gym additionally clips each joint at 1,
    which is not in the paper and is not done here)."""
    return torch.sum(torch.relu(torch.abs(s.joint_vel) - s.joint_vel_limits), dim=-1)


@reward("torque_limits")
def torque_limits(s: RewardInputs) -> torch.Tensor:
    """sum_j relu(|tau| - tau_max) against the soft torque limits the env passes."""
    return torch.sum(torch.relu(torch.abs(s.torques) - s.torque_limits), dim=-1)


# ---------------------------------------------------------------- motion style rewards

@reward("base_height")
def base_height(s: RewardInputs) -> torch.Tensor:
    """(h - h_target)^2, h = pelvis height above the terrain under it; over a gap the env reads the
    floor level there, not the pit floor (the robot crosses at floor level)."""
    return torch.square(s.base_height - s.base_height_target)


@reward("feet_air_time")
def feet_air_time(s: RewardInputs) -> torch.Tensor:
    """sum_feet (t_air - target) * 1{first contact} (legged_gym; target `params.air_time_target` 0.5 s),
    t_air being the flight time ending at this touchdown. As in legged_gym it is zero while the speed
    command is below `params.air_time_min_command` (0.1 m/s), so a robot told to stand is not paid to step."""
    per_foot = (s.feet_air_time - s.params.air_time_target) * s.first_contact
    moving = s.command_vel >= s.params.air_time_min_command
    return torch.sum(per_foot, dim=-1) * moving


@reward("feet_edge")
def feet_edge(s: RewardInputs) -> torch.Tensor:
    """sum_feet 1{foot in contact and a sole point over a terrain edge} (Extreme Parkour's `feet_edge`; not
    in the paper's table, weight 0 unless set): a dense signal to put the feet clear of a gap's lip or a
    hurdle's foot, where the episode would otherwise only end, steps later, in a fall."""
    if s.feet_sole_on_edge is None:
        raise ValueError("the feet_edge reward needs RewardInputs.feet_sole_on_edge (the env fills it when "
                         "the term has a non-zero weight)")
    contact = feet_in_contact(s.feet_contact_forces, s.params.feet_contact_force_threshold)
    return torch.sum(contact & s.feet_sole_on_edge.any(dim=-1), dim=-1).to(torch.float32)


@reward("feet_stumble")
def feet_stumble(s: RewardInputs) -> torch.Tensor:
    """sum_feet 1{|f_xy| > ratio |f_z|} (paper: a sum with ratio 3; legged_gym uses any() with 5):
    a foot pushed mostly sideways is hitting a vertical face."""
    f = s.feet_contact_forces
    horizontal = torch.linalg.vector_norm(f[..., :2], dim=-1)
    stumbling = horizontal > s.params.stumble_force_ratio * torch.abs(f[..., 2])
    return torch.sum(stumbling, dim=-1).to(torch.float32)


def _joint_deviation(s: RewardInputs, ids: torch.Tensor) -> torch.Tensor:
    return _sq_sum(s.joint_pos[:, ids] - s.default_joint_pos[ids])


@reward("arm_joint_deviation")
def arm_joint_deviation(s: RewardInputs) -> torch.Tensor:
    """sum over arm joints of (q - q0)^2."""
    return _joint_deviation(s, s.arm_joint_ids)


@reward("hip_joint_deviation")
def hip_joint_deviation(s: RewardInputs) -> torch.Tensor:
    """sum over hip joints of (q - q0)^2 (which hip joints: `RobotCfg.hip_joints`)."""
    return _joint_deviation(s, s.hip_joint_ids)


@reward("waist_joint_deviation")
def waist_joint_deviation(s: RewardInputs) -> torch.Tensor:
    """sum over waist joints of (q - q0)^2; 0 for a robot without waist actions (G1: waist locked)."""
    return _joint_deviation(s, s.waist_joint_ids)


@reward("feet_distance")
def feet_distance(s: RewardInputs) -> torch.Tensor:
    """min(|p_left - p_right|_xy - d_min, 0): world-xy distance between the feet (the paper's formula
    subtracts the left foot from itself, a typo), a penalty only below d_min (see _below_min_distance)."""
    dist = torch.linalg.vector_norm(s.feet_pos[:, 0, :2] - s.feet_pos[:, 1, :2], dim=-1)
    return _below_min_distance(dist, s.min_feet_distance)


def _lateral_distance(s: RewardInputs, pos: torch.Tensor) -> torch.Tensor:
    """|<p_left - p_right, y_base>| with y_base the lateral axis of the base's yaw frame."""
    delta = pos[:, 0, :2] - pos[:, 1, :2]
    return torch.abs(torch.sum(delta * _lateral_axis(s.base_yaw), dim=-1))


@reward("feet_lateral_distance")
def feet_lateral_distance(s: RewardInputs) -> torch.Tensor:
    """min(lateral feet distance - d_min, 0), lateral = along the base-yaw frame's y axis."""
    return _below_min_distance(_lateral_distance(s, s.feet_pos), s.min_feet_distance)


@reward("knee_lateral_distance")
def knee_lateral_distance(s: RewardInputs) -> torch.Tensor:
    """min(lateral knee distance - d_min, 0), lateral = along the base-yaw frame's y axis; the paper
    uses the same d_min for feet and knees."""
    return _below_min_distance(_lateral_distance(s, s.knee_pos), s.min_feet_distance)


@reward("feet_ground_parallel")
def feet_ground_parallel(s: RewardInputs) -> torch.Tensor:
    """sum_feet Var(z of the foot's K sole points), population variance (divide by K): 0 for a sole
    parallel to the horizontal, growing with heel/toe or edge tilt."""
    return torch.sum(torch.var(s.feet_sole_z, dim=-1, correction=0), dim=-1)
