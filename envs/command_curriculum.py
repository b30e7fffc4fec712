"""Speed-command curriculum (legged_gym's `commands.curriculum`, for goal-reaching commands).

Why: a policy that has learnt to stand facing the goal earns the yaw reward in full and a shuffle forward
earns little of the goal-velocity reward at v_c in [0.5, 1.0] (min(<d, v>, v_c) / v_c: 0.1 m/s of progress
is 10-20 % of it). At slow commands the same shuffle earns 2-5x more, so the signal that pays for moving
is denser there. G1 vision from iteration 2,300, 200 iterations each (docs/training_log.md, the
slow-command pair): v_c in [0.2, 0.5] raised the mean speed from 0.215 to 0.291 m/s and the goals from 1.9 % to
4.5 % of a course.

How: v_c is drawn from a range that moves from `start_range` to the configured `lin_vel_range` in steps
of `step` (a fraction of the way). Every `window_s` of simulated time the episodes that ended in the
window (on flat courses, `judge_on: flat`: on a gap or hurdle the terrain, not the speed, limits the
progress while the robot cannot cross it yet) are judged on their goal-velocity tracking, the episode
mean of min(<d, v>, v_c) / v_c (1 = the commanded progress on every step); at or above `threshold` the
range moves one step on. It never moves back (as legged_gym's). The progress is part of the env's
curriculum state, which checkpoints carry, so a resumed run continues where it stopped.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch


JUDGE_ON = ("flat", "all")


@dataclass
class CommandCurriculumCfg:
    """Values and reasons: cfg/env/base.yaml (`commands.curriculum`)."""

    enabled: bool = False
    # the v_c range of progress 0, m/s; each bound moves linearly to commands.lin_vel_range's at progress 1
    start_range: tuple[float, float] = (0.2, 0.5)
    # mean goal-velocity tracking (in [0, 1]) of the episodes ended in a window at which the range moves on
    threshold: float = 0.5
    # progress per move, a fraction of the way from start_range to lin_vel_range (in (0, 1])
    step: float = 0.1
    # simulated seconds per judgement (legged_gym: one episode length)
    window_s: float = 20.0
    # which ended episodes are judged: "flat" (those on flat courses, where only the gait limits the
    # tracking; the terrain curriculum judges the challenges) or "all"
    judge_on: str = "flat"

    def __post_init__(self) -> None:
        lo, hi = self.start_range
        if not 0.0 <= lo <= hi:
            raise ValueError(f"commands.curriculum.start_range must satisfy 0 <= low <= high, got {self.start_range}")
        if not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"commands.curriculum.threshold must be in (0, 1], got {self.threshold}")
        if not 0.0 < self.step <= 1.0:
            raise ValueError(f"commands.curriculum.step must be in (0, 1], got {self.step}")
        if self.judge_on not in JUDGE_ON:
            raise ValueError(f"commands.curriculum.judge_on {self.judge_on!r} is not one of {list(JUDGE_ON)}")
        if not self.window_s > 0.0:
            raise ValueError(f"commands.curriculum.window_s must be > 0 s, got {self.window_s}")


class CommandCurriculum:
    """The current v_c range and the window's tracking record."""

    def __init__(self, cfg: CommandCurriculumCfg, final_range: tuple[float, float], dt: float):
        self.cfg = cfg
        self.final_range = (float(final_range[0]), float(final_range[1]))
        self.window_steps = max(1, int(math.ceil(cfg.window_s / dt - 1e-6)))
        self.progress = 0.0
        self.advances = 0
        self._steps = 0
        self._sum = 0.0
        self._count = 0
        self.last_tracking = float("nan")  # mean tracking of the last judged window

    @property
    def range(self) -> tuple[float, float]:
        """The v_c range drawn from now."""
        (s_lo, s_hi), (f_lo, f_hi), p = self.cfg.start_range, self.final_range, self.progress
        return s_lo + p * (f_lo - s_lo), s_hi + p * (f_hi - s_hi)

    @property
    def lowest(self) -> float:
        """The slowest v_c any progress draws (sets the longest episode)."""
        return min(self.cfg.start_range[0], self.final_range[0])

    def step(self, ended_tracking: torch.Tensor, judged: torch.Tensor | None = None) -> bool:
        """One policy step: `ended_tracking` (k,) the tracking of the episodes that ended on it, `judged`
        (k,) bool which of them count (default: all). The window's sums stay on the tensors' device
        until its last step (no host sync per step on a GPU). Returns True when the range moved on."""
        if ended_tracking.numel():
            if judged is None:
                self._sum = self._sum + ended_tracking.sum()
                self._count = self._count + ended_tracking.numel()
            else:
                self._sum = self._sum + torch.where(judged, ended_tracking, 0.0).sum()
                self._count = self._count + judged.sum()
        self._steps += 1
        if self._steps < self.window_steps:
            return False
        moved = False
        if int(self._count):
            self.last_tracking = float(self._sum) / int(self._count)
            if self.last_tracking >= self.cfg.threshold and self.progress < 1.0:
                self.progress = min(1.0, self.progress + self.cfg.step)
                self.advances += 1
                moved = True
        self._steps, self._sum, self._count = 0, 0.0, 0
        return moved

    def state_dict(self) -> dict:
        return {"progress": self.progress, "advances": self.advances}

    def load_state_dict(self, state: dict) -> None:
        progress = float(state["progress"])
        if not 0.0 <= progress <= 1.0:
            raise ValueError(f"command curriculum progress must be in [0, 1], got {progress}")
        self.progress = progress
        self.advances = int(state.get("advances", 0))
