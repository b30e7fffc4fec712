"""Goal-reaching commands (Extreme Parkour style): c_t = [delta_yaw_1, delta_yaw_2, v_c].

Each robot follows the goals of its own course tile. The heading errors to the current goal and the
one after it are wrapped to [-pi, pi], so nothing assumes that courses run along +x. A goal counts as
reached once the robot has stayed within `goal_radius` of it for `goal_hold_s` in a row; the course is
complete once the last goal is reached (`goal_idx == num_goals`), which the environment ends as a
success.

Every goal is reachable in time for every command drawn: each robot's episode lasts
`episode_time_s` = max(EnvCfg.episode_length_s, episode_time_slack * course length / v_c + the goals' hold
times), the course length measured from the spawn point through all goals. (With the paper's fixed 20 s and
v_c ~ U[0, 1], a perfect tracker reached the 8th goal, 16 m away, only for v_c >= 0.79.) The curriculum
judges a robot on the goals the command allowed in that time (`completion`), as Extreme Parkour compares the
distance walked with the commanded distance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from envs.command_curriculum import CommandCurriculum, CommandCurriculumCfg


@dataclass
class CommandsCfg:
    """Goal-reaching command settings (values: cfg/env/base.yaml)."""

    # Forward speed command v_c range in m/s, sampled uniformly at reset. The paper's table gives [0, 1];
    # v_c -> 0 can never finish a course, so the low end is 0.5 (cfg/env/base.yaml says why).
    lin_vel_range: tuple[float, float] = (0.5, 1.0)
    # Yaw-rate command range in rad/s (the paper's table); kept for policies that use a yaw command,
    # the goal-reaching command c_t itself carries heading errors, not a yaw rate.
    yaw_rate_range: tuple[float, float] = (-0.5, 0.5)
    # A goal is reached within this horizontal distance in m (Extreme Parkour: 0.2 m) ...
    goal_radius: float = 0.2
    # ... held for this long in s (Extreme Parkour: 0.1 s, i.e. 5 policy steps at 50 Hz).
    goal_hold_s: float = 0.1
    # Resample v_c every this many seconds; 0 keeps one speed per episode.
    resampling_time_s: float = 0.0
    # Each episode lasts at least slack * course length / v_c (+ the hold times): time to reach every goal
    # at the commanded speed with 25 % to spare (turns, obstacles). 0 = every episode lasts episode_length_s.
    episode_time_slack: float = 1.25
    # Speed-command curriculum (envs/command_curriculum.py): off by default, v_c ~ U(lin_vel_range).
    curriculum: CommandCurriculumCfg = field(default_factory=CommandCurriculumCfg)

    def __post_init__(self) -> None:
        lo, hi = self.lin_vel_range
        if not (0.0 <= lo <= hi):
            raise ValueError(f"commands.lin_vel_range must satisfy 0 <= low <= high, got {self.lin_vel_range}")
        if self.episode_time_slack < 0.0:
            raise ValueError(f"commands.episode_time_slack must be >= 0 (0 = fixed episode length), "
                             f"got {self.episode_time_slack}")
        if self.episode_time_slack > 0.0 and lo <= 0.0:
            raise ValueError(f"commands.lin_vel_range low end must be > 0 when episode_time_slack > 0 "
                             f"(v_c = 0 never reaches a goal), got {self.lin_vel_range}; set a positive low "
                             f"end or episode_time_slack: 0")
        if self.curriculum.enabled and self.episode_time_slack > 0.0 and self.curriculum.start_range[0] <= 0.0:
            raise ValueError(f"commands.curriculum.start_range low end must be > 0 when episode_time_slack > 0 "
                             f"(v_c = 0 never reaches a goal), got {self.curriculum.start_range}")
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
        # distance along the course from the start to each goal (spawn -> g0 -> g1 ...), m
        self.course_dist = torch.zeros(num_envs, num_goals, device=self.device)
        # the speed-command curriculum, or None: v_c ~ U(cfg.lin_vel_range)
        self.curriculum = CommandCurriculum(cfg.curriculum, cfg.lin_vel_range, dt) if cfg.curriculum.enabled else None

    @property
    def speed_range(self) -> tuple[float, float]:
        """The v_c range drawn from now: the curriculum's, or lin_vel_range."""
        return self.curriculum.range if self.curriculum is not None else tuple(self.cfg.lin_vel_range)

    @property
    def lowest_speed(self) -> float:
        """The slowest v_c this env can ever draw (sets the longest episode)."""
        return self.curriculum.lowest if self.curriculum is not None else float(self.cfg.lin_vel_range[0])

    # ------------------------------------------------------------------ reset
    def reset(self, env_ids: torch.Tensor, goals_xy: torch.Tensor, start_xy: torch.Tensor | None = None) -> None:
        """Give robots `env_ids` the course `goals_xy` (n, num_goals, 2), starting at `start_xy` (n, 2)
        (default: the first goal), and a fresh speed command."""
        if goals_xy.shape != (len(env_ids), self.num_goals, 2):
            raise ValueError(f"goals_xy must be ({len(env_ids)}, {self.num_goals}, 2), got {tuple(goals_xy.shape)}")
        goals_xy = goals_xy.to(self.device, torch.float32)
        start = goals_xy[:, 0] if start_xy is None else start_xy.to(self.device, torch.float32).reshape(-1, 2)
        legs = torch.linalg.vector_norm(torch.diff(torch.cat([start[:, None], goals_xy], dim=1), dim=1), dim=-1)
        self.course_dist[env_ids] = torch.cumsum(legs, dim=1)
        self.goals[env_ids] = goals_xy
        self.goal_idx[env_ids] = 0
        self.hold_count[env_ids] = 0
        self._steps_since_resample[env_ids] = 0
        self.lin_vel[env_ids] = self._sample_speed(len(env_ids))

    def slowest_command(self, env_ids: torch.Tensor) -> torch.Tensor:
        """(n,) the lowest v_c robots `env_ids` can get this episode: their own, or with resampling the
        range's low end (a later draw may be slower)."""
        if self.resample_steps:
            return torch.full((len(env_ids),), float(self.speed_range[0]), device=self.device)
        return self.lin_vel[env_ids]

    def episode_steps(self, env_ids: torch.Tensor, min_steps: int) -> torch.Tensor:
        """(n,) long policy steps of the episodes just reset: at least `min_steps`, and long enough to walk
        the whole course at the slowest command with `episode_time_slack` to spare plus every goal's hold."""
        slack = self.cfg.episode_time_slack
        base = torch.full((len(env_ids),), int(min_steps), dtype=torch.long, device=self.device)
        if slack == 0.0:
            return base
        walk_s = slack * self.course_dist[env_ids, -1] / self.slowest_command(env_ids)
        needed = torch.ceil(walk_s / self.dt - 1e-6).long() + self.hold_steps * self.num_goals
        return torch.maximum(base, needed)

    def allowed_goals(self, env_ids: torch.Tensor, limit_steps: torch.Tensor) -> torch.Tensor:
        """(n,) long: the goals whose course distance (plus their holds) the command covers in `limit_steps`."""
        time_s = limit_steps.float() * self.dt
        reach = self.slowest_command(env_ids)[:, None] * (
            time_s[:, None] - self.hold_steps * self.dt * torch.arange(1, self.num_goals + 1, device=self.device))
        return (self.course_dist[env_ids] <= reach + 1e-4).sum(dim=1)

    def completion(self, env_ids: torch.Tensor, limit_steps: torch.Tensor) -> torch.Tensor:
        """(n,) goals reached / goals the command allowed in an episode that had `limit_steps` to run;
        NaN where it allowed none (an episode cut short before it could reach a goal is not judged)."""
        allowed = self.allowed_goals(env_ids, limit_steps).float()
        done = (self.goal_idx[env_ids].float() / allowed.clamp(min=1.0)).clamp(max=1.0)
        return torch.where(allowed > 0, done, torch.full_like(done, float("nan")))

    def _sample_speed(self, n: int) -> torch.Tensor:
        lo, hi = self.speed_range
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
