"""Parkour terrain: configuration, tile generators, the box-built Terrain, its HeightGrid, the curriculum."""
from envs.terrain.config import (
    column_types,
    TERRAIN_TYPES,
    GapCfg,
    HurdleCfg,
    LevelRange,
    ObstacleCfg,
    TerrainCfg,
    check_proportions,
)
from envs.terrain.curriculum import initial_tiles, update_rows
from envs.terrain.height_grid import HeightGrid
from envs.terrain.layout import BOX_STYLE, TileLayout
from envs.terrain.terrain import Terrain
from envs.terrain.tiles import TILE_FUNCTIONS, tile_function

if set(TILE_FUNCTIONS) != set(TERRAIN_TYPES):
    raise ImportError(f"config.TERRAIN_TYPES {TERRAIN_TYPES} must list the registry types {list(TILE_FUNCTIONS)}")

__all__ = [
    "TERRAIN_TYPES", "GapCfg", "HurdleCfg", "LevelRange", "ObstacleCfg", "TerrainCfg", "check_proportions",
    "initial_tiles", "update_rows", "HeightGrid", "BOX_STYLE", "TileLayout", "Terrain", "column_types",
    "TILE_FUNCTIONS", "tile_function",
]
