"""The whole parkour terrain: a rows x cols grid of tiles (rows = level, columns = type) made of boxes.

World layout: tile (r, c) covers x in [r * tile_length, (r + 1) * tile_length] and y in
[c * tile_width, (c + 1) * tile_width]; a flat border of `border` metres surrounds the grid. Harder
rows lie further along +x, so a column is one long course of growing difficulty. The floor top is z = 0.

Everything is a static axis-aligned box (true vertical faces, no heightfield ramps). To keep the geom
count low the floor is merged: one box per run of floor between gaps along a column, adjacent columns
with identical runs share their boxes, the border is four boxes, and each gap tile has one pit-floor
slab under it (the floors of all its pits).
"""
from __future__ import annotations

import mujoco
import numpy as np

from envs.terrain.config import TerrainCfg, column_types
from envs.terrain.height_grid import HeightGrid
from envs.terrain.layout import BOX_STYLE
from envs.terrain.tiles import tile_function


def _floor_runs(start: float, end: float, gaps: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The x intervals of [start, end] left after removing the gaps."""
    runs, cursor = [], start
    for lo, hi in sorted(gaps):
        if lo > cursor:
            runs.append((cursor, lo))
        cursor = max(cursor, hi)
    if end > cursor:
        runs.append((cursor, end))
    return runs


class Terrain:
    """Builds every tile from the configuration and a seed (the same seed gives the identical terrain).

    Attributes (numpy unless noted):
      boxes (K, 6): centre xyz and half sizes of every static box; box_kinds (K,): BOX_STYLE keys.
      goals (rows, cols, num_goals, 2): world xy of each course's goals, in order.
      spawn_points (rows, cols, 3): world xyz of each course's start on the floor.
      tile_origins (rows, cols, 2): world xy of each tile's (x_min, y_min) corner.
      col_types: list of the type name of each column; levels (rows,): TL of each row.
      height_grid: the physical HeightGrid (torch, CPU) consistent with the boxes.
    """

    def __init__(self, cfg: TerrainCfg, seed: int | None = None):
        self.cfg = cfg
        self.seed = cfg.seed if seed is None else int(seed)
        rows, cols, goals_n = cfg.num_rows, cfg.num_cols, cfg.num_goals
        self.col_types = column_types(cfg)
        self.levels = np.array([cfg.level_of_row(r) for r in range(rows)])
        self.tile_origins = np.zeros((rows, cols, 2))
        self.goals = np.zeros((rows, cols, goals_n, 2))
        self.spawn_points = np.zeros((rows, cols, 3))

        feature_boxes, feature_kinds = [], []
        column_gaps: list[list[tuple[float, float]]] = [[] for _ in range(cols)]
        for c, kind in enumerate(self.col_types):
            make_tile = tile_function(kind)
            for r in range(rows):
                origin = (r * cfg.tile_length, c * cfg.tile_width)
                rng = np.random.default_rng([self.seed, r, c])  # per tile: independent of the grid's size
                tile = make_tile(rng, float(self.levels[r]), origin, cfg)
                self.tile_origins[r, c] = origin
                self.goals[r, c] = tile.goals
                self.spawn_points[r, c] = tile.spawn
                feature_boxes += tile.boxes
                feature_kinds += tile.kinds
                column_gaps[c] += tile.gaps

        floor_boxes = self._floor_boxes(column_gaps)
        self.boxes = np.array(floor_boxes + feature_boxes, dtype=np.float64).reshape(-1, 6)
        self.box_kinds = np.array(["floor"] * len(floor_boxes) + feature_kinds)
        self.height_grid = self._rasterise()

    @property
    def num_rows(self) -> int:
        return self.cfg.num_rows

    @property
    def num_cols(self) -> int:
        return self.cfg.num_cols

    @property
    def extent(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """World (x_min, x_max), (y_min, y_max) of the floor, border included."""
        b = self.cfg.border
        return ((-b, self.num_rows * self.cfg.tile_length + b), (-b, self.num_cols * self.cfg.tile_width + b))

    def _floor_boxes(self, column_gaps) -> list[tuple]:
        cfg = self.cfg
        length, width = self.num_rows * cfg.tile_length, cfg.tile_width
        half_t = cfg.floor_thickness / 2
        boxes = []

        def slab(x_lo, x_hi, y_lo, y_hi):
            boxes.append(((x_lo + x_hi) / 2, (y_lo + y_hi) / 2, -half_t, (x_hi - x_lo) / 2, (y_hi - y_lo) / 2, half_t))

        c = 0
        while c < self.num_cols:  # merge neighbouring columns whose floor runs are identical
            runs = _floor_runs(0.0, length, column_gaps[c])
            last = c
            while last + 1 < self.num_cols and _floor_runs(0.0, length, column_gaps[last + 1]) == runs:
                last += 1
            for x_lo, x_hi in runs:
                slab(x_lo, x_hi, c * width, (last + 1) * width)
            c = last + 1
        if cfg.border > 0.0:
            (x_min, x_max), (y_min, y_max) = self.extent
            slab(x_min, x_max, y_min, 0.0)
            slab(x_min, x_max, self.num_cols * width, y_max)
            slab(x_min, 0.0, 0.0, self.num_cols * width)
            slab(length, x_max, 0.0, self.num_cols * width)
        return boxes

    def _rasterise(self) -> HeightGrid:
        x_range, y_range = self.extent
        # cells no box covers would be bottomless; none exist, since the floor and pits tile the extent
        grid = HeightGrid.covering(x_range, y_range, self.cfg.resolution, fill=-self.cfg.floor_thickness)
        for box in self.boxes:
            grid.add_box(box[:3], box[3:])
        return grid

    def tile_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) of the tile containing each world point (clipped to the grid), for the border too."""
        xy = np.asarray(xy)
        row = np.clip(np.floor(xy[..., 0] / self.cfg.tile_length), 0, self.num_rows - 1).astype(int)
        col = np.clip(np.floor(xy[..., 1] / self.cfg.tile_width), 0, self.num_cols - 1).astype(int)
        return row, col

    def add_to_spec(self, spec: mujoco.MjSpec, prefix: str = "terrain") -> int:
        """Add every box to the worldbody as a terrain geom (contype=1, conaffinity=2); returns the count.

        Geom names are `<prefix>_<kind>_<index>`; colour and visual group come from BOX_STYLE.
        """
        for i, (box, kind) in enumerate(zip(self.boxes, self.box_kinds)):
            rgba, group = BOX_STYLE[str(kind)]
            geom = spec.worldbody.add_geom()
            geom.name = f"{prefix}_{kind}_{i}"
            geom.type = mujoco.mjtGeom.mjGEOM_BOX
            geom.pos = box[:3]
            geom.size = box[3:]
            geom.rgba = rgba
            geom.group = group
            geom.contype = 1
            geom.conaffinity = 2
            geom.friction = self.cfg.friction
        return len(self.boxes)
