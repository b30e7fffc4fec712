"""Terrain curriculum (legged_gym style): rows move with each robot's progress, columns never change.

A robot whose episode ended after completing at least `move_up_completion` of its course moves one row
up; one that completed less than `move_down_completion` moves one row down (not below row 0); others
stay. A robot that moves up from the top row is re-sampled to a uniformly random row, so that solved
robots keep visiting every level instead of piling up at the top.
"""
from __future__ import annotations

import numpy as np
import torch

from envs.terrain.config import TerrainCfg


def _draw_device(generator: torch.Generator | None, fallback) -> torch.device:
    """Random draws must happen on the generator's own device."""
    return generator.device if generator is not None else torch.device(fallback)


def update_rows(rows: torch.Tensor, completion: torch.Tensor, cfg: TerrainCfg,
                generator: torch.Generator | None = None) -> torch.Tensor:
    """New rows (N,) long for robots at `rows` (N,) whose episodes ended with `completion` (N,) in [0, 1]."""
    if rows.shape != completion.shape:
        raise ValueError(f"rows {tuple(rows.shape)} and completion {tuple(completion.shape)} must have the same shape")
    up = completion >= cfg.move_up_completion
    down = (completion < cfg.move_down_completion) & ~up
    new_rows = rows.long() + up.long() - down.long()
    solved = new_rows >= cfg.num_rows
    random_rows = torch.randint(0, cfg.num_rows, rows.shape, generator=generator,
                                device=_draw_device(generator, rows.device)).to(rows.device)
    return torch.where(solved, random_rows, new_rows.clamp(min=0))


def initial_tiles(num_envs: int, cfg: TerrainCfg, generator: torch.Generator | None = None,
                  device: torch.device | str = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
    """Rows drawn uniformly from [0, max_init_level]; columns spread evenly so types follow the proportions."""
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    rows = torch.randint(0, cfg.max_init_level + 1, (num_envs,), generator=generator,
                         device=_draw_device(generator, device)).to(device)
    cols = (torch.arange(num_envs) * cfg.num_cols // num_envs).to(device)
    return rows, cols


def nearest_row(row_levels, level: float) -> int:
    """The row whose terrain level (`row_levels`, one per row) is nearest `level` (the lower row on a tie)."""
    return int(np.argmin(np.abs(np.asarray(row_levels, dtype=float) - float(level))))
