"""Per-episode evaluation metrics (the paper's table): goals, collisions, falls, reach steps, velocity.

Accumulated per robot every step (vectorised) and, when an episode ends, turned into one record per
ended episode. Records are kept only while `recording` is on (play/evaluation), so training does not
grow a list forever; the training log reads the same numbers for the ended episodes of each step.

Definitions:
- goals_reached: goals of the course reached (0..num_goals); goals_fraction = goals_reached / num_goals
- collision_steps: steps on which any non-foot C_l^e body touched something (force > threshold);
  collision_ratio = collision_steps / episode_steps (the paper's "Collision Steps (%)" / 100)
- fell: the episode ended by a failure termination (fall, roll, pitch, gap, unstable simulation)
- success: the course was completed; time_out: the episode ran out of time
- reach_steps: the step (1-based, within the episode) on which the last goal reached so far was
  reached; 0 when no goal was reached. For a completed course it is the steps needed for all goals.
- mean_velocity: mean horizontal base speed over the episode, m/s
- episode_reward: the sum of the env's rewards over the episode
"""
from __future__ import annotations

import numpy as np
import torch

METRIC_NAMES = ("env_id", "row", "col", "terrain_level", "goals_reached", "goals_fraction", "collision_steps",
                "collision_ratio", "episode_steps", "fell", "success", "time_out", "reach_steps", "mean_velocity",
                "episode_reward")


class EpisodeMetrics:
    def __init__(self, num_envs: int, device):
        self.num_envs = num_envs
        self.device = torch.device(device)
        z = lambda dtype=torch.float32: torch.zeros(num_envs, dtype=dtype, device=self.device)  # noqa: E731
        self.steps = z(torch.long)
        self.collision_steps = z(torch.long)
        self.speed_sum = z()
        self.reward_sum = z()
        self.reach_steps = z(torch.long)
        self.recording = False
        self._records: list[dict[str, np.ndarray]] = []

    def step(self, rewards: torch.Tensor, collided: torch.Tensor, speed_xy: torch.Tensor, reached: torch.Tensor) -> None:
        """Add one policy step for every robot; `reached` (N,) bool: a goal was reached on this step."""
        self.steps += 1
        self.collision_steps += collided.long()
        self.speed_sum += speed_xy
        self.reward_sum += rewards
        self.reach_steps = torch.where(reached, self.steps, self.reach_steps)

    def finish(self, ids: torch.Tensor, *, goals_reached: torch.Tensor, num_goals: int, fell: torch.Tensor,
               success: torch.Tensor, time_out: torch.Tensor, row: torch.Tensor, col: torch.Tensor,
               terrain_level: torch.Tensor) -> dict[str, torch.Tensor]:
        """Close the episodes of robots `ids` (values indexed by ids already) and return their metrics."""
        steps = self.steps[ids].clamp(min=1)
        out = {
            "env_id": ids,
            "row": row,
            "col": col,
            "terrain_level": terrain_level,
            "goals_reached": goals_reached,
            "goals_fraction": goals_reached.float() / num_goals,
            "collision_steps": self.collision_steps[ids],
            "collision_ratio": self.collision_steps[ids].float() / steps,
            "episode_steps": self.steps[ids],
            "fell": fell,
            "success": success,
            "time_out": time_out,
            "reach_steps": self.reach_steps[ids],
            "mean_velocity": self.speed_sum[ids] / steps,
            "episode_reward": self.reward_sum[ids],
        }
        if self.recording and len(ids) > 0:
            self._records.append({k: v.detach().cpu().numpy().copy() for k, v in out.items()})
        self.clear(ids)
        return out

    def clear(self, ids: torch.Tensor) -> None:
        """Start empty accumulators for robots `ids` (every episode start, also a reset that did not
        come from a finished episode, e.g. `env.reset()` when evaluation begins)."""
        self.steps[ids] = 0
        self.collision_steps[ids] = 0
        self.speed_sum[ids] = 0.0
        self.reward_sum[ids] = 0.0
        self.reach_steps[ids] = 0

    def pop(self) -> dict[str, np.ndarray]:
        """All episodes recorded since the last pop, as arrays of one entry per episode."""
        if not self._records:
            return {k: np.zeros(0) for k in METRIC_NAMES}
        out = {k: np.concatenate([r[k] for r in self._records]) for k in METRIC_NAMES}
        self._records.clear()
        return out
