"""Typed configuration of the parkour terrain (values in cfg/terrain/*.yaml).

Ranges follow the paper's "Terrain Size Scales" table and its "Curriculum" appendix. A range that grows
with the terrain level TL in [0, 1] is written as `LevelRange(low=(a, b), high=(c, d))`, meaning the
sampling interval [a + b * TL, c + d * TL]; a fixed range has zero slopes. Inside the interval a value is
drawn uniformly.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

# The terrain types the registry in envs/terrain/tiles.py implements; kept here so that the configuration
# can be validated without importing the generators.
TERRAIN_TYPES = ("flat", "gap", "hurdle", "obstacle")


@dataclass
class LevelRange:
    """A sampling interval whose bounds grow linearly with the terrain level TL in [0, 1]."""

    low: tuple[float, float] = (0.0, 0.0)  # lower bound = low[0] + low[1] * TL
    high: tuple[float, float] = (0.0, 0.0)  # upper bound = high[0] + high[1] * TL

    def __post_init__(self):
        for tl in (0.0, 1.0):
            lo, hi = self.bounds(tl)
            if lo < 0.0 or hi < lo:
                raise ValueError(
                    f"LevelRange low={self.low} high={self.high} gives [{lo}, {hi}] at TL={tl}; "
                    "bounds must satisfy 0 <= low <= high for every TL in [0, 1]"
                )

    def bounds(self, level: float) -> tuple[float, float]:
        return (self.low[0] + self.low[1] * level, self.high[0] + self.high[1] * level)

    def sample(self, rng, level: float) -> float:
        lo, hi = self.bounds(level)
        return float(rng.uniform(lo, hi))


@dataclass
class GapCfg:
    """A pit across the whole course width (it cannot be walked around), to be jumped or stepped over.

    The paper's table gives gaps a "width" (0.6, 0.8) at the top level, which is the curriculum's gap
    width, and a "length" (0.6, 1.2). We read the width as the along-course extent (what the robot must
    cross; the curriculum grows it) and the length as the lateral extent; we make every gap span the full
    tile width instead of 0.6-1.2 m so that it cannot be bypassed.
    """

    width: LevelRange = field(default_factory=lambda: LevelRange(low=(0.1, 0.5), high=(0.2, 0.6)))  # along course, m
    depth: LevelRange = field(default_factory=lambda: LevelRange(low=(1.5, 0.0), high=(1.8, 0.0)))  # below the floor, m


@dataclass
class HurdleCfg:
    """A low bar across the course line to be stepped over."""

    height: LevelRange = field(default_factory=lambda: LevelRange(low=(0.1, 0.1), high=(0.2, 0.2)))  # m
    thickness: LevelRange = field(default_factory=lambda: LevelRange(low=(0.1, 0.0), high=(0.2, 0.0)))  # along course, m
    width: LevelRange = field(default_factory=lambda: LevelRange(low=(0.8, 0.0), high=(1.0, 0.0)))  # lateral, m


@dataclass
class ObstacleCfg:
    """A tall wall centred on the straight line between two goals: the robot must walk around it."""

    length: LevelRange = field(default_factory=lambda: LevelRange(low=(0.1, 0.1), high=(0.2, 0.2)))  # lateral, m
    thickness: LevelRange = field(default_factory=lambda: LevelRange(low=(0.2, 0.0), high=(0.4, 0.0)))  # along course, m
    height: LevelRange = field(default_factory=lambda: LevelRange(low=(1.4, 0.0), high=(1.8, 0.0)))  # m


@dataclass
class TerrainCfg:
    """The tile grid: rows are difficulty levels (row r has TL = r / (num_rows - 1)), columns terrain types."""

    num_rows: int = 10  # difficulty levels (legged_gym's default)
    num_cols: int = 10  # courses per level; split among the types by terrain_proportions
    # type -> fraction of the columns; fractions must be >= 0 and sum to 1 (valid types: TERRAIN_TYPES)
    terrain_proportions: dict[str, float] = field(
        default_factory=lambda: {"gap": 0.3, "hurdle": 0.3, "obstacle": 0.3, "flat": 0.1}
    )
    tile_length: float = 18.0  # m along the course (+x); Extreme Parkour's 18 m x 4 m tiles
    tile_width: float = 4.0  # m across the course
    num_goals: int = 8  # goals per course (the paper), each after one feature
    start_margin: float = 1.0  # m from the tile's start to the spawn point
    end_margin: float = 1.0  # m from the last goal to the tile's end; goal spacing = (L - start - end) / num_goals
    feature_position: tuple[float, float] = (0.4, 0.6)  # feature centre, as a fraction of its goal segment
    goal_lateral_jitter: float = 0.0  # m, uniform +-jitter of each goal across the course (0: straight courses)
    goal_clearance: float = 0.3  # m of plain floor kept between a feature and the goals on either side
    resolution: float = 0.05  # m per height-grid cell (must be <= 0.05 to resolve a 0.1 m hurdle)
    border: float = 3.0  # m of flat floor around the whole tile grid
    floor_thickness: float = 2.0  # m; floor boxes reach from z=0 down to -floor_thickness (> deepest gap)
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)  # MuJoCo sliding, torsional, rolling
    gap: GapCfg = field(default_factory=GapCfg)
    hurdle: HurdleCfg = field(default_factory=HurdleCfg)
    obstacle: ObstacleCfg = field(default_factory=ObstacleCfg)
    move_up_completion: float = 0.75  # fraction of the course's goals reached to move up a level (6 of 8)
    move_down_completion: float = 0.25  # below this fraction (fewer than 2 of 8) the robot moves down
    max_init_level: int = 4  # initial rows are drawn uniformly from [0, max_init_level]
    seed: int = 0  # terrain seed: the same seed and configuration give the identical terrain
    # course: each simulation collides only with the boxes of its own tile (+ course_margin), placed at
    # reset (physics cost independent of the terrain's size, envs/terrain/course_boxes.py); global:
    # every box of the terrain in every simulation (the old scene, kept for comparison)
    collision: Literal["course", "global"] = "course"
    course_margin: float = 1.0  # m around a robot's tile whose boxes its simulation holds (collision: course)

    def __post_init__(self):
        check_proportions(self.terrain_proportions)
        if self.num_rows < 1 or self.num_cols < 1:
            raise ValueError(f"num_rows ({self.num_rows}) and num_cols ({self.num_cols}) must be >= 1")
        if self.num_goals < 1:
            raise ValueError(f"num_goals must be >= 1, got {self.num_goals}")
        if not 0.0 < self.resolution <= 0.05:
            raise ValueError(f"resolution must be in (0, 0.05] m to resolve a 0.1 m hurdle, got {self.resolution}")
        if self.collision not in ("course", "global"):
            raise ValueError(f"collision must be one of ['course', 'global'], got {self.collision!r}")
        if self.course_margin < 0.0:
            raise ValueError(f"course_margin must be >= 0 m, got {self.course_margin}")
        if self.border < 0.0:
            raise ValueError(f"border must be >= 0, got {self.border}")
        if not 0.0 <= self.move_down_completion <= self.move_up_completion <= 1.0:
            raise ValueError(
                f"need 0 <= move_down_completion ({self.move_down_completion}) <= "
                f"move_up_completion ({self.move_up_completion}) <= 1"
            )
        if not 0 <= self.max_init_level < self.num_rows:
            raise ValueError(f"max_init_level must be in [0, num_rows - 1 = {self.num_rows - 1}], got {self.max_init_level}")
        lo, hi = self.feature_position
        if not 0.0 < lo <= hi < 1.0:
            raise ValueError(f"feature_position must satisfy 0 < low <= high < 1, got {self.feature_position}")
        deepest = self.gap.depth.bounds(1.0)[1]
        if self.floor_thickness <= max(deepest, self.gap.depth.bounds(0.0)[1]):
            raise ValueError(f"floor_thickness ({self.floor_thickness}) must exceed the deepest gap ({deepest})")
        self._check_features_fit()
        column_types(self)  # every type with a positive fraction must get a column

    @property
    def goal_spacing(self) -> float:
        return (self.tile_length - self.start_margin - self.end_margin) / self.num_goals

    def level_of_row(self, row: int) -> float:
        """Terrain level TL of a row: 0 for the first, 1 for the last (a single row is TL = 1)."""
        return 1.0 if self.num_rows == 1 else row / (self.num_rows - 1)

    def _check_features_fit(self):
        """The largest feature, wherever feature_position puts it, must leave goal_clearance to both goals."""
        s = self.goal_spacing
        if s <= 0.0:
            raise ValueError(
                f"tile_length {self.tile_length} leaves no room for {self.num_goals} goals after the margins "
                f"({self.start_margin} + {self.end_margin})"
            )
        extent = max(
            max(r.bounds(tl)[1] for tl in (0.0, 1.0))
            for r in (self.gap.width, self.hurdle.thickness, self.obstacle.thickness)
        )
        lo, hi = self.feature_position
        if lo * s - extent / 2 < self.goal_clearance or (1.0 - hi) * s - extent / 2 < self.goal_clearance:
            raise ValueError(
                f"goal spacing {s:.3f} m with feature_position {self.feature_position} cannot fit a feature of "
                f"{extent} m along the course plus goal_clearance {self.goal_clearance} m on both sides; "
                "lengthen the tile, use fewer goals or narrow feature_position"
            )
        half_span = max(r.bounds(tl)[1] for tl in (0.0, 1.0) for r in (self.hurdle.width, self.obstacle.length)) / 2
        if self.goal_lateral_jitter + max(half_span, 0.5) > self.tile_width / 2:
            raise ValueError(
                f"tile_width {self.tile_width} is too narrow for goal_lateral_jitter {self.goal_lateral_jitter}: "
                f"a goal needs 0.5 m and a feature {half_span:g} m to the tile's side"
            )


def check_proportions(proportions: dict[str, float]) -> None:
    """Raise ValueError naming the problem (and the valid types) unless `proportions` is a distribution."""
    valid = list(TERRAIN_TYPES)
    unknown = [k for k in proportions if k not in TERRAIN_TYPES]
    if unknown:
        raise ValueError(f"terrain_proportions: unknown terrain type(s) {unknown}; valid types: {valid}")
    negative = {k: v for k, v in proportions.items() if v < 0.0}
    if negative:
        raise ValueError(f"terrain_proportions: negative fraction(s) {negative}; fractions must be >= 0 (types: {valid})")
    total = sum(proportions.values())
    if abs(total - 1.0) > 1e-6:
        raise ValueError(
            f"terrain_proportions: fractions {dict(proportions)} sum to {total:g}, not 1 (valid types: {valid})"
        )


def column_types(cfg: "TerrainCfg") -> list[str]:
    """Type of each column: contiguous blocks in the order of terrain_proportions, sized by largest remainder."""
    names = [n for n, p in cfg.terrain_proportions.items() if p > 0.0]
    exact = np.array([cfg.terrain_proportions[n] * cfg.num_cols for n in names])
    counts = np.floor(exact + 1e-9).astype(int)
    remainder_order = np.argsort(-(exact - counts), kind="stable")
    for i in remainder_order[: cfg.num_cols - counts.sum()]:
        counts[i] += 1
    empty = [n for n, k in zip(names, counts) if k == 0]
    if empty:
        raise ValueError(
            f"terrain_proportions {cfg.terrain_proportions} over num_cols={cfg.num_cols} give no column to "
            f"{empty}; raise num_cols or set their fraction to 0"
        )
    return [n for n, k in zip(names, counts) for _ in range(k)]
