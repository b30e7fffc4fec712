"""Regularisation curriculum: the regularisation terms weighted by a scale that grows to 1 (the paper's weights).

Why: the reward clip (`reward_clip: regularisation`, envs/rewards/params.py) floors the regularisation sum
at -0.5 x the step's positive task reward. A policy whose penalties lie far below the floor feels none of
them: a penalty it halves still sits on the floor, so no gradient asks for smaller ones. The G1 runs
before this curriculum had 100 % of their steps floored from iteration ~400 on, and vision 6,475's
deterministic actions changed by |a_t - a_{t-1}|^2 = 30 per step (ankle pitch targets jumping 0.7 rad in
20 ms; docs/training_log.md, 2026-12-16 night). Hwangbo et al. (2019) weight the cost terms by a
curriculum factor that grows to 1 for the same reason: a fresh policy cannot satisfy the full costs and
learns nothing from them.

How: the regularisation sum is multiplied by `scale` before the clip (the task terms never are). Every
`window_s` of simulated time the share of the window's steps whose scaled regularisation lies below the
floor (-regularisation_floor x the positive task reward: the steps the `regularisation` clip floors; with
`reward_clip: none` the same test, nothing floored) is judged; at or below `target_below_floor_share` the
scale grows by `growth` (capped at 1). It never shrinks, as legged_gym's curricula never move back. The
scale is part of the env's curriculum state, which checkpoints carry, so a resumed run continues where it
stopped; a run resumed from a checkpoint without it starts at `initial_scale`. The per-term episode logs
stay at the full weights; `Parkour/regularisation_scale` logs the scale.

`pin_scale` holds the scale at one value, also over a saved one: VB-Com compares the return estimates of two
separately trained policies, and each estimate is in its run's reward units, so two runs whose curricula
stopped at different scales (the G1 vision and blind files shipped 2026-12-20: 0.25 and 0.21) estimate on
different yardsticks (all else equal, the one with the lighter penalties looks better). Pinning both runs at
one scale for their last iterations puts them on one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass
class RegularisationCurriculumCfg:
    """Values: cfg/env/base.yaml (`rewards.regularisation_curriculum`); reasons: this module's docstring."""

    enabled: bool = False
    # the scale a run without a saved scale starts at, in (0, 1]
    initial_scale: float = 0.05
    # the scale grows while at most this share of the window's steps lies below the clip's floor, in [0, 1)
    target_below_floor_share: float = 0.25
    # factor per move (> 1)
    growth: float = 1.1
    # simulated seconds per judgement
    window_s: float = 5.0
    # hold the scale here (in (0, 1]; replaces a resumed run's saved scale, never grows); null: the curriculum
    pin_scale: float | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.initial_scale <= 1.0:
            raise ValueError(f"rewards.regularisation_curriculum.initial_scale must be in (0, 1], "
                             f"got {self.initial_scale}")
        if not 0.0 <= self.target_below_floor_share < 1.0:
            raise ValueError(f"rewards.regularisation_curriculum.target_below_floor_share must be in [0, 1), "
                             f"got {self.target_below_floor_share}")
        if not self.growth > 1.0:
            raise ValueError(f"rewards.regularisation_curriculum.growth must be > 1, got {self.growth}")
        if not self.window_s > 0.0:
            raise ValueError(f"rewards.regularisation_curriculum.window_s must be > 0 s, got {self.window_s}")
        if self.pin_scale is not None and not 0.0 < self.pin_scale <= 1.0:
            raise ValueError(f"rewards.regularisation_curriculum.pin_scale must be in (0, 1] or null, "
                             f"got {self.pin_scale}")


class RegularisationCurriculum:
    """The current scale and the window's below-floor record."""

    def __init__(self, cfg: RegularisationCurriculumCfg, dt: float):
        self.cfg = cfg
        self.window_steps = max(1, int(math.ceil(cfg.window_s / dt - 1e-6)))
        self.scale = float(cfg.initial_scale if cfg.pin_scale is None else cfg.pin_scale)
        self.advances = 0
        self._steps = 0
        self._below: torch.Tensor | float = 0.0
        self.last_share = float("nan")  # below-floor share of the last judged window

    def step(self, below_floor: torch.Tensor) -> bool:
        """One policy step: `below_floor` (N,) bool, which robots' regularisation lies below the floor. The sum
        stays on the tensor's device until the window's last step. Returns True when the scale grew."""
        self._below = self._below + below_floor.float().mean()
        self._steps += 1
        if self._steps < self.window_steps:
            return False
        self.last_share = float(self._below) / self._steps
        self._steps, self._below = 0, 0.0
        if self.cfg.pin_scale is not None:
            return False
        if self.last_share <= self.cfg.target_below_floor_share and self.scale < 1.0:
            self.scale = min(1.0, self.scale * self.cfg.growth)
            self.advances += 1
            return True
        return False

    def state_dict(self) -> dict:
        return {"scale": self.scale, "advances": self.advances}

    def load_state_dict(self, state: dict) -> str | None:
        """Restore a saved scale; under `pin_scale` the pin wins, and the returned note says what it replaced."""
        scale = float(state["scale"])
        if not 0.0 < scale <= 1.0:
            raise ValueError(f"regularisation curriculum scale must be in (0, 1], got {scale}")
        self.advances = int(state.get("advances", 0))
        if self.cfg.pin_scale is not None:
            return f"regularisation scale pinned at {self.scale:g} (the checkpoint's: {scale:g})"
        self.scale = scale
        return None
