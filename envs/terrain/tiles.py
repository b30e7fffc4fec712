"""Registry of terrain types: each a small function that lays out one tile.

Signature: `fn(rng, level, origin, cfg) -> TileLayout` with `rng` a numpy Generator private to the tile,
`level` the terrain level TL in [0, 1], `origin` the tile's (x_min, y_min) corner in world coordinates,
and `cfg` the TerrainCfg. The course runs along +x through the tile's centre line: the spawn point is
`start_margin` from the tile's start, goal k sits `(k + 1) * goal_spacing` further on, and feature k lies
between goal k - 1 (or the spawn point) and goal k, at a `feature_position` fraction of that segment, on
the straight line between them. So every goal comes after its feature, on plain floor.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from envs.terrain.config import TerrainCfg
from envs.terrain.layout import TileLayout

TileFn = Callable[[np.random.Generator, float, tuple[float, float], TerrainCfg], TileLayout]


def _course(rng: np.random.Generator, origin: tuple[float, float], cfg: TerrainCfg):
    """Spawn point, goals and the feature centre of each goal segment."""
    x0, y0 = origin
    centre_y = y0 + cfg.tile_width / 2
    spawn = np.array([x0 + cfg.start_margin, centre_y, 0.0])
    goal_x = spawn[0] + cfg.goal_spacing * np.arange(1, cfg.num_goals + 1)
    goal_y = centre_y + rng.uniform(-cfg.goal_lateral_jitter, cfg.goal_lateral_jitter, cfg.num_goals)
    goals = np.stack([goal_x, goal_y], axis=1)
    previous = np.vstack([spawn[None, :2], goals[:-1]])
    fraction = rng.uniform(*cfg.feature_position, size=cfg.num_goals)
    feature_xy = previous + fraction[:, None] * (goals - previous)
    return spawn, goals, feature_xy


def flat_tile(rng, level, origin, cfg) -> TileLayout:
    """Plain floor: goals only (warm-up and learning checks)."""
    spawn, goals, _ = _course(rng, origin, cfg)
    return TileLayout(goals=goals, spawn=spawn)


def gap_tile(rng, level, origin, cfg) -> TileLayout:
    """Pits across the full tile width, all over one pit-floor slab at the tile's sampled depth.

    One slab under the whole tile (hidden below the floor boxes elsewhere) serves every gap of the tile,
    so the depth is drawn once per tile: 1 geom instead of num_goals, as every static geom costs
    collision time in every step.
    """
    spawn, goals, feature_xy = _course(rng, origin, cfg)
    tile = TileLayout(goals=goals, spawn=spawn)
    for cx, _ in feature_xy:
        width = cfg.gap.width.sample(rng, level)
        tile.gaps.append((cx - width / 2, cx + width / 2))
    depth = cfg.gap.depth.sample(rng, level)
    half_h = (cfg.floor_thickness - depth) / 2  # from the floor boxes' bottom up to -depth
    tile.add_box(
        "pit",
        (origin[0] + cfg.tile_length / 2, origin[1] + cfg.tile_width / 2, -depth - half_h),
        (cfg.tile_length / 2, cfg.tile_width / 2, half_h),
    )
    return tile


def hurdle_tile(rng, level, origin, cfg) -> TileLayout:
    """Thin bars standing on the floor across the course line."""
    spawn, goals, feature_xy = _course(rng, origin, cfg)
    tile = TileLayout(goals=goals, spawn=spawn)
    for cx, cy in feature_xy:
        height = cfg.hurdle.height.sample(rng, level)
        thickness = cfg.hurdle.thickness.sample(rng, level)
        width = cfg.hurdle.width.sample(rng, level)
        tile.add_box("hurdle", (cx, cy, height / 2), (thickness / 2, width / 2, height / 2))
    return tile


def obstacle_tile(rng, level, origin, cfg) -> TileLayout:
    """Tall walls centred on the line between goals, to be walked around (too high to step over)."""
    spawn, goals, feature_xy = _course(rng, origin, cfg)
    tile = TileLayout(goals=goals, spawn=spawn)
    for cx, cy in feature_xy:
        length = cfg.obstacle.length.sample(rng, level)
        thickness = cfg.obstacle.thickness.sample(rng, level)
        height = cfg.obstacle.height.sample(rng, level)
        tile.add_box("obstacle", (cx, cy, height / 2), (thickness / 2, length / 2, height / 2))
    return tile


TILE_FUNCTIONS: dict[str, TileFn] = {
    "flat": flat_tile,
    "gap": gap_tile,
    "hurdle": hurdle_tile,
    "obstacle": obstacle_tile,
}


def tile_function(name: str) -> TileFn:
    if name not in TILE_FUNCTIONS:
        raise KeyError(f"unknown terrain type '{name}'; valid types: {list(TILE_FUNCTIONS)}")
    return TILE_FUNCTIONS[name]
