"""`RewardInputs`: the per-step state every reward term reads, filled by the environment.

All tensors are float32 and batch-first (N robots) unless noted; A = actions (joints in action order),
B = C_l^e collision bodies (feet included), K = sole points per foot. One snapshot per policy step, taken
after the physics of that step. `validate()` checks every shape once so a mis-filled field fails with its
name instead of broadcasting silently into a wrong reward.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import torch

from envs.rewards.params import RewardParamsCfg


@dataclass
class RewardInputs:
    base_lin_vel: torch.Tensor  # (N, 3) m/s, base linear velocity in the base frame
    base_lin_vel_world: torch.Tensor  # (N, 3) m/s, base linear velocity in the world frame
    base_ang_vel: torch.Tensor  # (N, 3) rad/s, base angular velocity in the base frame
    projected_gravity: torch.Tensor  # (N, 3) unit gravity direction in the base frame ((0, 0, -1) upright)
    base_height: torch.Tensor  # (N,) m, pelvis height above the terrain under it (a pit reads as the floor)
    base_yaw: torch.Tensor  # (N,) rad, base heading in the world frame (defines the lateral axis)
    joint_pos: torch.Tensor  # (N, A) rad
    joint_vel: torch.Tensor  # (N, A) rad/s
    joint_acc: torch.Tensor  # (N, A) rad/s^2 (e.g. (qd_t - qd_{t-1}) / policy dt)
    torques: torch.Tensor  # (N, A) N m, applied actuator torques
    actions: torch.Tensor  # (N, A) policy action a_t (unscaled, as the policy output it)
    last_actions: torch.Tensor  # (N, A) policy action a_{t-1}
    default_joint_pos: torch.Tensor  # (A,) rad, q0
    kp: torch.Tensor  # (A,) N m/rad, PD stiffness
    joint_pos_limits: torch.Tensor  # (A, 2) rad, [min, max], soft limits chosen by the env
    joint_vel_limits: torch.Tensor  # (A,) rad/s, soft speed limits (magnitude)
    torque_limits: torch.Tensor  # (A,) N m, soft torque limits (magnitude)
    goal_dir: torch.Tensor  # (N, 2) unit xy vector, world frame, from the robot to its next goal
    delta_yaw: torch.Tensor  # (N,) rad, heading error to the next goal, wrapped to [-pi, pi]
    command_vel: torch.Tensor  # (N,) m/s, speed command v_c
    contact_forces: torch.Tensor  # (N, B, 3) N, world-frame net contact force on each C_l^e body
    foot_body_mask: torch.Tensor  # (B,) bool, True where a C_l^e body is a foot (excluded from collision)
    feet_contact_forces: torch.Tensor  # (N, 2, 3) N, world-frame net contact force, [left, right] foot
    feet_air_time: torch.Tensor  # (N, 2) s, air time so far incl. this step (pre-reset value, FeetAirTime)
    first_contact: torch.Tensor  # (N, 2) bool, foot touched down this step after being airborne
    feet_pos: torch.Tensor  # (N, 2, 3) m, world-frame foot body positions [left, right]
    knee_pos: torch.Tensor  # (N, 2, 3) m, world-frame knee body positions [left, right]
    feet_sole_z: torch.Tensor  # (N, 2, K) m, world-frame heights of K sole points per foot
    arm_joint_ids: torch.Tensor  # (n_arm,) int64 action indices of arm joints
    hip_joint_ids: torch.Tensor  # (n_hip,) int64 action indices of hip joints
    waist_joint_ids: torch.Tensor  # (n_waist,) int64 action indices of waist joints (may be empty)
    base_height_target: float  # m, h_target (RobotCfg.base_height_target)
    min_feet_distance: float  # m, d_min for the feet/knee distance terms (RobotCfg.min_feet_distance)
    # (N,) bool, the step ends the episode as a failure (fall, roll/pitch, gap; not a time-out or a finished
    # course); None only for callers that weight no `termination` term (the env always fills it)
    terminated: torch.Tensor | None = None
    # (N, 2, K) bool, sole point k of foot f lies over a terrain edge cell (envs/terrain/edges.py); None
    # unless a `feet_edge` term is weighted (the env computes it only then)
    feet_sole_on_edge: torch.Tensor | None = None
    params: RewardParamsCfg = field(default_factory=RewardParamsCfg)  # thresholds; RewardComputer sets its own

    def validate(self) -> None:
        """Raise ValueError naming every field whose shape or dtype does not fit the others."""
        n = self.base_lin_vel.shape[0] if self.base_lin_vel.ndim >= 1 else -1
        a = self.default_joint_pos.shape[0] if self.default_joint_pos.ndim == 1 else -1
        b = self.foot_body_mask.shape[0] if self.foot_body_mask.ndim == 1 else -1
        k = self.feet_sole_z.shape[-1] if self.feet_sole_z.ndim == 3 else -1
        sizes = {"N": n, "A": a, "B": b, "K": k}
        problems = []
        for name, pattern in _SHAPES.items():
            value = getattr(self, name)
            if not isinstance(value, torch.Tensor):
                problems.append(f"{name}: expected a torch.Tensor, got {type(value).__name__}")
                continue
            expected = tuple(sizes[d] if isinstance(d, str) else d for d in pattern)
            if tuple(value.shape) != expected:
                shown = "(" + ", ".join(str(d) for d in pattern) + ("," if len(pattern) == 1 else "") + ")"
                problems.append(f"{name}: expected shape {shown} = {expected}, got {tuple(value.shape)}")
            want = _DTYPES.get(name, torch.float32)
            if value.dtype != want:
                problems.append(f"{name}: expected dtype {want}, got {value.dtype}")
        for name in ("arm_joint_ids", "hip_joint_ids", "waist_joint_ids"):
            ids = getattr(self, name)
            if not isinstance(ids, torch.Tensor) or ids.ndim != 1 or ids.dtype != torch.int64:
                problems.append(f"{name}: expected a 1-D int64 tensor of action indices")
            elif ids.numel() and (int(ids.min()) < 0 or int(ids.max()) >= a):
                problems.append(f"{name}: indices must be in [0, {a}), got {ids.tolist()}")
        t = self.terminated
        if t is not None and (not isinstance(t, torch.Tensor) or tuple(t.shape) != (n,) or t.dtype != torch.bool):
            problems.append(f"terminated: expected a (N,) = ({n},) bool tensor or None, got "
                            f"{tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__}")
        e = self.feet_sole_on_edge
        if e is not None and (not isinstance(e, torch.Tensor) or tuple(e.shape) != (n, 2, k) or e.dtype != torch.bool):
            problems.append(f"feet_sole_on_edge: expected a (N, 2, K) = ({n}, 2, {k}) bool tensor or None, got "
                            f"{tuple(e.shape) if isinstance(e, torch.Tensor) else type(e).__name__}")
        for name in ("base_height_target", "min_feet_distance"):
            if not isinstance(getattr(self, name), (int, float)):
                problems.append(f"{name}: expected a float, got {type(getattr(self, name)).__name__}")
        if not isinstance(self.params, RewardParamsCfg):
            problems.append(f"params: expected RewardParamsCfg, got {type(self.params).__name__}")
        if problems:
            raise ValueError("invalid RewardInputs:\n  " + "\n  ".join(problems))

    def with_params(self, params: RewardParamsCfg) -> "RewardInputs":
        """A shallow copy (tensors shared) that carries `params`."""
        return dataclasses.replace(self, params=params)


# Expected shape of every tensor field, in the symbols of the module docstring.
_SHAPES: dict[str, tuple] = {
    "base_lin_vel": ("N", 3),
    "base_lin_vel_world": ("N", 3),
    "base_ang_vel": ("N", 3),
    "projected_gravity": ("N", 3),
    "base_height": ("N",),
    "base_yaw": ("N",),
    "joint_pos": ("N", "A"),
    "joint_vel": ("N", "A"),
    "joint_acc": ("N", "A"),
    "torques": ("N", "A"),
    "actions": ("N", "A"),
    "last_actions": ("N", "A"),
    "default_joint_pos": ("A",),
    "kp": ("A",),
    "joint_pos_limits": ("A", 2),
    "joint_vel_limits": ("A",),
    "torque_limits": ("A",),
    "goal_dir": ("N", 2),
    "delta_yaw": ("N",),
    "command_vel": ("N",),
    "contact_forces": ("N", "B", 3),
    "foot_body_mask": ("B",),
    "feet_contact_forces": ("N", 2, 3),
    "feet_air_time": ("N", 2),
    "first_contact": ("N", 2),
    "feet_pos": ("N", 2, 3),
    "knee_pos": ("N", 2, 3),
    "feet_sole_z": ("N", 2, "K"),
}

_DTYPES: dict[str, torch.dtype] = {"foot_body_mask": torch.bool, "first_contact": torch.bool}
