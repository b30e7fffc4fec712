"""Episode terminations as small named functions (registry `FAILURES`), plus time-out and success.

Failures end an episode with no bootstrapping; a time-out ends it WITH bootstrapping (reported as
`time_outs`); a completed course (the last goal reached) is a success, counted on its own: neither a
failure nor a fall. A gap fall is detected against the floor (the tile's spawn height), not against the
terrain under the base, since inside a gap that terrain is the pit floor far below.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch


@dataclass
class TerminationCfg:
    """Termination thresholds (values: cfg/env/base.yaml)."""

    # fall: base (pelvis) closer than this to the course's floor level, m. G1 stands at ~0.73 m and H1
    # at ~1.0 m; a humanoid on its knees or back is below 0.3 m. Measured against the floor, not the
    # terrain under the base: over a 0.4 m hurdle (the top level) a standing G1 pelvis is only ~0.35 m
    # above the bar, so any crouch while stepping over would count as a fall.
    min_base_height: float = 0.3
    max_roll: float = 1.0  # rad (~57 deg): beyond this a humanoid does not recover
    max_pitch: float = 1.0  # rad
    # into a gap: base more than this below the floor level (a pit is 1.5-1.8 m deep), m
    gap_fall_depth: float = 0.3

    def __post_init__(self) -> None:
        for name in ("min_base_height", "max_roll", "max_pitch", "gap_fall_depth"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"termination.{name} must be positive, got {getattr(self, name)}")


@dataclass
class TerminationInputs:
    base_pos: torch.Tensor  # (N, 3) world
    base_height: torch.Tensor  # (N,) m above the (physical) terrain under the base
    roll: torch.Tensor  # (N,) rad
    pitch: torch.Tensor  # (N,) rad
    floor_z: torch.Tensor  # (N,) m, the course's floor level (its spawn height)


TerminationFn = Callable[[TerminationInputs, TerminationCfg], torch.Tensor]
FAILURES: dict[str, TerminationFn] = {}


def failure(name: str):
    def register(fn: TerminationFn) -> TerminationFn:
        if name in FAILURES:
            raise ValueError(f"termination '{name}' is registered twice")
        FAILURES[name] = fn
        return fn
    return register


@failure("fall")
def fall(s: TerminationInputs, cfg: TerminationCfg) -> torch.Tensor:
    """Base below `min_base_height` above the floor level; over a pit the `gap` termination decides."""
    z = s.base_pos[:, 2]
    over_pit = z - s.base_height < s.floor_z - cfg.gap_fall_depth  # the terrain under the base is a pit floor
    return (z - s.floor_z < cfg.min_base_height) & ~over_pit


@failure("roll")
def roll_limit(s: TerminationInputs, cfg: TerminationCfg) -> torch.Tensor:
    return torch.abs(s.roll) > cfg.max_roll


@failure("pitch")
def pitch_limit(s: TerminationInputs, cfg: TerminationCfg) -> torch.Tensor:
    return torch.abs(s.pitch) > cfg.max_pitch


@failure("gap")
def into_gap(s: TerminationInputs, cfg: TerminationCfg) -> torch.Tensor:
    """Base more than `gap_fall_depth` below the floor: it dropped into a pit."""
    return s.base_pos[:, 2] < s.floor_z - cfg.gap_fall_depth


def compute_failures(s: TerminationInputs, cfg: TerminationCfg) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """-> (any failure (N,) bool, {name: (N,) bool})."""
    parts = {name: fn(s, cfg) for name, fn in FAILURES.items()}
    any_failure = torch.zeros_like(s.base_height, dtype=torch.bool)
    for mask in parts.values():
        any_failure |= mask
    return any_failure, parts


def time_out(episode_length: torch.Tensor, max_episode_length: int | torch.Tensor) -> torch.Tensor:
    """Episode reached its length limit, one for all or (N,) per robot (bootstrapped, not a failure)."""
    return episode_length >= max_episode_length


def course_complete(goal_idx: torch.Tensor, num_goals: int) -> torch.Tensor:
    """The last goal of the course has been reached: a success."""
    return goal_idx >= num_goals


def roll_pitch_from_quat(quat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(N, 4) MuJoCo (w, x, y, z) -> roll, pitch (rad), ZYX Euler convention."""
    w, x, y, z = quat.unbind(-1)
    roll = torch.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = torch.asin(torch.clamp(2.0 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch
