"""Training-log entries of the episodes that ended on one step, per terrain type and per failure cause.

Why: the mean goals and fall rate over every course hide *where* and *how* robots fail. G1 vision at
TL 0 reached 87 % of the goals on flat courses and 8 % on gaps; in training nearly every gap episode
failed, by a roll or a low pelvis and never by the pit termination (docs/training_log.md,
2026-12-17 early). These entries show that on the curve.

Entries (each a mean over the ended episodes it names; a type or cause with no ended episode this step
is left out, so TensorBoard does not draw zeros that were never measured):
- `Parkour/goals_reached_<type>`: goals fraction of the episodes on `<type>` courses
- `Parkour/fall_rate_<type>`: share of those episodes that ended by a failure
- `Parkour/fail_share_<cause>`: share of all ended episodes ended by that failure termination
  (`envs.terminations.FAILURES`: fall, roll, pitch, gap; several can fire on one step)

and, every step, over all robots (not only the ended ones, which over-represent the failing):
- `Parkour/terrain_level_<type>`: mean terrain level TL of the robots on `<type>` courses. The mean
  `Parkour/terrain_level` of G1 vision sat at 0.18-0.20 for thousands of iterations; this shows which
  type holds it there (a type whose robots all fail stays on the lowest rows).
"""
from __future__ import annotations

import torch


def per_type_entries(type_ids: torch.Tensor, type_names: list[str], goals_fraction: torch.Tensor,
                     fell: torch.Tensor) -> dict[str, torch.Tensor]:
    """`type_ids` (E,) index into `type_names` for E ended episodes -> goals and fall rate per type."""
    counts = torch.bincount(type_ids, minlength=len(type_names))
    goals = torch.zeros(len(counts), device=goals_fraction.device).index_add_(0, type_ids, goals_fraction)
    falls = torch.zeros(len(counts), device=goals_fraction.device).index_add_(0, type_ids, fell.float())
    out = {}
    for t, count in enumerate(counts.tolist()):  # one host read (the counts) for all types
        if count:
            out[f"Parkour/goals_reached_{type_names[t]}"] = goals[t] / count
            out[f"Parkour/fall_rate_{type_names[t]}"] = falls[t] / count
    return out


def failure_cause_entries(parts: dict[str, torch.Tensor], done_ids: torch.Tensor) -> dict[str, torch.Tensor]:
    """`parts` {cause: (N,) bool} of this step, `done_ids` the E ended episodes -> share of E per cause."""
    return {f"Parkour/fail_share_{name}": mask[done_ids].float().mean() for name, mask in parts.items()}


def level_per_type_entries(type_ids: torch.Tensor, type_names: list[str], levels: torch.Tensor) -> dict[str, torch.Tensor]:
    """`type_ids` (N,) index into `type_names` for all N robots, `levels` (N,) their TL -> mean TL per type."""
    counts = torch.bincount(type_ids, minlength=len(type_names))
    sums = torch.zeros(len(counts), device=levels.device).index_add_(0, type_ids, levels.float())
    return {f"Parkour/terrain_level_{type_names[t]}": sums[t] / count
            for t, count in enumerate(counts.tolist()) if count}
