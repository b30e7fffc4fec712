"""Goal-reaching commands (Extreme Parkour style): c_t = [delta_yaw_1, delta_yaw_2, v_c].

Each robot follows the goals of its own course tile. The heading errors to the current goal and the
one after it are wrapped to [-pi, pi], so nothing assumes that courses run along +x. A goal counts as
reached once the robot has stayed within `goal_radius` of it for `goal_hold_s` in a row; the course is
complete once the last goal is reached (`goal_idx == num_goals`), which the environment ends as a
success.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass
class CommandsCfg:
    """Goal-reaching command settings (values: cfg/env/base.yaml)."""

    # Forward speed command v_c range in m/s (the paper's table: [0, 1]); sampled uniformly at reset.
    lin_vel_range: tuple[float, float] = (0.0, 1.0)
    # Yaw-rate command range in rad/s (the paper's table); kept for policies that use a yaw command,
    # the goal-reaching command c_t itself carries heading errors, not a yaw rate.
    yaw_rate_range: tuple[float, float] = (-0.5, 0.5)
    # A goal is reached within this horizontal distance in m (Extreme Parkour: 0.2 m) ...
    goal_radius: float = 0.2
    # ... held for this long in s (Extreme Parkour: 0.1 s, i.e. 5 policy steps at 50 Hz).
    goal_hold_s: float = 0.1
    # Resample v_c every this many seconds; 0 keeps one speed per episode.
    resampling_time_s: float = 0.0

    def __post_init__(self) -> None:
        lo, hi = self.lin_vel_range
        if not (0.0 <= lo <= hi):
            raise ValueError(f"commands.lin_vel_range must satisfy 0 <= low <= high, got {self.lin_vel_range}")
        if self.yaw_rate_range[0] > self.yaw_rate_range[1]:
            raise ValueError(f"commands.yaw_rate_range must be (low, high), got {self.yaw_rate_range}")
        if self.goal_radius <= 0.0:
            raise ValueError(f"commands.goal_radius must be positive, got {self.goal_radius}")
        if self.goal_hold_s < 0.0:
            raise ValueError(f"commands.goal_hold_s must be >= 0, got {self.goal_hold_s}")
        if self.resampling_time_s < 0.0:
            raise ValueError(f"commands.resampling_time_s must be >= 0, got {self.resampling_time_s}")


def wrap_to_pi(angle: torch.Tensor) -> torch.Tensor:
    """Wrap angles (rad) to [-pi, pi)."""
    return torch.remainder(angle + math.pi, 2.0 * math.pi) - math.pi


def heading_error(base_xy: torch.Tensor, base_yaw: torch.Tensor, target_xy: torch.Tensor) -> torch.Tensor:
    """Signed yaw (rad, wrapped) the robot must turn to face `target_xy`; positive = turn left (CCW)."""
    d = target_xy - base_xy
    return wrap_to_pi(torch.atan2(d[:, 1], d[:, 0]) - base_yaw)


class GoalCommands:
    """Per-robot course goals, goal index, hold timer and speed command, all as (N, ...) tensors."""

    def __init__(self, cfg: CommandsCfg, num_envs: int, num_goals: int, dt: float, device, generator: torch.Generator):
        if num_goals < 1:
            raise ValueError(f"a course needs at least one goal, got num_goals={num_goals}")
        self.cfg = cfg
        self.num_envs = num_envs
        self.num_goals = num_goals
        self.dt = dt
        self.device = torch.device(device)
        self.generator = generator
        # Policy steps the robot must stay inside the radius; at least one (the step it arrives).
        self.hold_steps = max(1, int(math.ceil(cfg.goal_hold_s / dt - 1e-6)))
        self.resample_steps = int(round(cfg.resampling_time_s / dt)) if cfg.resampling_time_s > 0 else 0
        self.goals = torch.zeros(num_envs, num_goals, 2, device=self.device)
        self.goal_idx = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.hold_count = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.lin_vel = torch.zeros(num_envs, device=self.device)
        self.command = torch.zeros(num_envs, 3, device=self.device)  # [dyaw1, dyaw2, v_c]
        self.target_dir = torch.zeros(num_envs, 2, device=self.device)  # unit vector to the current goal
        self._steps_since_resample = torch.zeros(num_envs, dtype=torch.long, device=self.device)

    # ------------------------------------------------------------------ reset
    def reset(self, env_ids: torch.Tensor, goals_xy: torch.Tensor) -> None:
        """Give robots `env_ids` the course `goals_xy` (n, num_goals, 2) and a fresh speed command."""
        if goals_xy.shape != (len(env_ids), self.num_goals, 2):
            raise ValueError(f"goals_xy must be ({len(env_ids)}, {self.num_goals}, 2), got {tuple(goals_xy.shape)}")
        self.goals[env_ids] = goals_xy.to(self.device, torch.float32)
        self.goal_idx[env_ids] = 0
        self.hold_count[env_ids] = 0
        self._steps_since_resample[env_ids] = 0
        self.lin_vel[env_ids] = self._sample_speed(len(env_ids))

    def _sample_speed(self, n: int) -> torch.Tensor:
        lo, hi = self.cfg.lin_vel_range
        u = torch.rand(n, generator=self.generator, device=self.device)
        return lo + (hi - lo) * u

    # ----------------------------------------------------------------- update
    def update(self, base_xy: torch.Tensor, base_yaw: torch.Tensor) -> torch.Tensor:
        """Advance the goal index of robots that held the current goal; returns (N,) bool: reached now."""
        current = self.current_goal()
        inside = torch.linalg.vector_norm(base_xy - current, dim=1) < self.cfg.goal_radius
        active = self.goal_idx < self.num_goals
        self.hold_count = torch.where(inside & active, self.hold_count + 1, torch.zeros_like(self.hold_count))
        reached = self.hold_count >= self.hold_steps
        self.goal_idx = self.goal_idx + reached.long()
        self.hold_count = torch.where(reached, torch.zeros_like(self.hold_count), self.hold_count)
        if self.resample_steps:
            self._steps_since_resample += 1
            due = self._steps_since_resample >= self.resample_steps
            if bool(due.any()):
                ids = due.nonzero(as_tuple=False).flatten()
                self.lin_vel[ids] = self._sample_speed(len(ids))
                self._steps_since_resample[ids] = 0
        self.compute(base_xy, base_yaw)
        return reached

    def compute(self, base_xy: torch.Tensor, base_yaw: torch.Tensor) -> torch.Tensor:
        """Refresh c_t and the unit direction to the current goal from the robots' poses."""
        current = self.current_goal()
        following = self._goal_at(self.goal_idx + 1)
        self.command[:, 0] = heading_error(base_xy, base_yaw, current)
        self.command[:, 1] = heading_error(base_xy, base_yaw, following)
        self.command[:, 2] = self.lin_vel
        d = current - base_xy
        self.target_dir = d / torch.linalg.vector_norm(d, dim=1, keepdim=True).clamp_min(1e-6)
        return self.command

    # ----------------------------------------------------------------- queries
    def _goal_at(self, idx: torch.Tensor) -> torch.Tensor:
        """Goal `idx` of each robot; past the last goal, the last one."""
        idx = idx.clamp(max=self.num_goals - 1)
        return self.goals[torch.arange(self.num_envs, device=self.device), idx]

    def current_goal(self) -> torch.Tensor:
        return self._goal_at(self.goal_idx)

    def course_complete(self) -> torch.Tensor:
        """(N,) bool: the last goal has been reached."""
        return self.goal_idx >= self.num_goals

    def goals_fraction(self) -> torch.Tensor:
        """(N,) fraction of the course's goals reached so far."""
        return self.goal_idx.float() / self.num_goals
