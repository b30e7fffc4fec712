"""Parkour terrain: features measured from the height grid, goals, MuJoCo agreement, curriculum, bad input.

The measurements scan the physical HeightGrid along each course (not the generator's records), so they
check what a robot would actually meet. Tolerances of one cell (0.05 m) cover where a box face falls
between cell centres.
"""
from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
import torch

from envs.terrain import HeightGrid, Terrain, TerrainCfg, column_types, initial_tiles, update_rows
from robots.configclass import ConfigError, from_dict, from_yaml

RES = 0.05
FLOOR_EPS = 1e-5


@pytest.fixture(scope="module")
def terrain() -> Terrain:
    # three rows -> levels 0, 0.5, 1; one column per type
    cfg = TerrainCfg(
        num_rows=3, num_cols=4, terrain_proportions={"flat": 0.25, "gap": 0.25, "hurdle": 0.25, "obstacle": 0.25},
        border=1.0, max_init_level=0, seed=7,
    )
    return Terrain(cfg)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index runs where mask is true."""
    padded = np.concatenate([[False], mask, [False]]).astype(int)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[0::2], edges[1::2]))


def _tile_cells(terrain: Terrain, row: int, col: int):
    """Index slices and cell-centre coordinates of the cells inside one tile."""
    grid = terrain.height_grid
    (x0, y0), cfg = terrain.tile_origins[row, col], terrain.cfg
    xs, ys = grid.cell_centres_x(), grid.cell_centres_y()
    ix = np.flatnonzero((xs > x0) & (xs < x0 + cfg.tile_length))
    iy = np.flatnonzero((ys > y0) & (ys < y0 + cfg.tile_width))
    return ix, iy, xs, ys


def _profile_along_course(terrain: Terrain, row: int, col: int):
    """Heights, x and cell indices along the course's centre line (the goals' line: no lateral jitter here)."""
    grid = terrain.height_grid
    ix, _, xs, ys = _tile_cells(terrain, row, col)
    iy = int(np.argmin(np.abs(ys - terrain.goals[row, col, 0, 1])))
    return grid.heights[ix, iy].numpy(), xs[ix], iy


def _lateral_extent(terrain: Terrain, row: int, col: int, x: float, iy_centre: int, above: float) -> float:
    grid = terrain.height_grid
    ix = int(np.argmin(np.abs(grid.cell_centres_x() - x)))
    _, iy, _, _ = _tile_cells(terrain, row, col)
    column = grid.heights[ix, iy].numpy() > above
    (start, end), = [(s, e) for s, e in _runs(column) if iy[s] <= iy_centre < iy[e - 1] + 1]
    return (end - start) * RES


@pytest.mark.parametrize("row", [0, 1, 2])
def test_gap_widths_and_depths_from_the_grid(terrain, row):
    col, level = terrain.col_types.index("gap"), row / 2
    heights, xs, _ = _profile_along_course(terrain, row, col)
    runs = _runs(heights < -1.0)
    assert len(runs) == 8
    lo, hi = 0.1 + 0.5 * level, 0.2 + 0.6 * level  # the paper's gap-width curriculum
    _, iy, _, _ = _tile_cells(terrain, row, col)
    for start, end in runs:
        assert lo - RES <= (end - start) * RES <= hi + RES
        depth = -heights[start:end].min()
        assert 1.5 - FLOOR_EPS <= depth <= 1.8 + FLOOR_EPS
        assert np.allclose(heights[start:end], -depth)  # flat pit floor
        # the pit spans the whole course width: no way around it
        ix_mid = int(np.argmin(np.abs(terrain.height_grid.cell_centres_x() - xs[(start + end) // 2])))
        assert (terrain.height_grid.heights[ix_mid, iy] < -1.0).all()
    floor = np.ones_like(heights, dtype=bool)
    for start, end in runs:
        floor[start:end] = False
    assert np.abs(heights[floor]).max() < FLOOR_EPS  # the rest of the line is floor at z = 0


@pytest.mark.parametrize("row", [0, 1, 2])
def test_hurdle_heights_thickness_and_width_from_the_grid(terrain, row):
    col, level = terrain.col_types.index("hurdle"), row / 2
    heights, xs, iy_centre = _profile_along_course(terrain, row, col)
    runs = _runs(heights > 0.01)
    assert len(runs) == 8
    for start, end in runs:
        top = heights[start:end].max()
        assert 0.1 + 0.1 * level - FLOOR_EPS <= top <= 0.2 + 0.2 * level + FLOOR_EPS
        assert np.allclose(heights[start:end], top)
        assert 0.1 - RES <= (end - start) * RES <= 0.2 + RES
        width = _lateral_extent(terrain, row, col, xs[(start + end) // 2], iy_centre, above=0.01)
        assert 0.8 - RES <= width <= 1.0 + RES


@pytest.mark.parametrize("row", [0, 1, 2])
def test_obstacle_walls_from_the_grid(terrain, row):
    col, level = terrain.col_types.index("obstacle"), row / 2
    heights, xs, iy_centre = _profile_along_course(terrain, row, col)
    runs = _runs(heights > 0.01)
    assert len(runs) == 8  # every wall stands on the straight course line
    for start, end in runs:
        top = heights[start:end].max()
        assert 1.4 - FLOOR_EPS <= top <= 1.8 + FLOOR_EPS
        assert 0.2 - RES <= (end - start) * RES <= 0.4 + RES
        length = _lateral_extent(terrain, row, col, xs[(start + end) // 2], iy_centre, above=1.0)
        assert 0.1 + 0.1 * level - RES <= length <= 0.2 + 0.2 * level + RES


def test_flat_tiles_are_plain_floor(terrain):
    col = terrain.col_types.index("flat")
    for row in range(terrain.num_rows):
        ix, iy, _, _ = _tile_cells(terrain, row, col)
        assert np.abs(terrain.height_grid.heights[np.ix_(ix, iy)].numpy()).max() < FLOOR_EPS


def _reachable_from(passable: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """4-connected flood fill of `passable` cells from `start`."""
    reached = np.zeros_like(passable)
    reached[start] = True
    while True:
        grown = reached.copy()
        grown[1:] |= reached[:-1]
        grown[:-1] |= reached[1:]
        grown[:, 1:] |= reached[:, :-1]
        grown[:, :-1] |= reached[:, 1:]
        grown &= passable
        if (grown == reached).all():
            return reached
        reached = grown


def _cell(grid: HeightGrid, xy) -> tuple[int, int]:
    return (int(np.floor((xy[0] - grid.origin[0]) / grid.resolution + 0.5)),
            int(np.floor((xy[1] - grid.origin[1]) / grid.resolution + 0.5)))


def test_goals_are_on_floor_in_order_each_after_one_feature_and_reachable(terrain):
    grid = terrain.height_grid
    heights = grid.heights.numpy()
    assert terrain.goals.shape == (3, 4, 8, 2)
    for row in range(terrain.num_rows):
        for col, kind in enumerate(terrain.col_types):
            goals, spawn = terrain.goals[row, col], terrain.spawn_points[row, col]
            assert np.all(np.diff(goals[:, 0]) > 0)  # in order along the course
            # each goal and spawn point: a 0.2 m disc (the reach radius) of plain floor
            for xy in np.vstack([spawn[None, :2], goals]):
                disc = np.linspace(-0.2, 0.2, 9)
                pts = torch.tensor([[xy[0] + dx, xy[1] + dy] for dx in disc for dy in disc if dx**2 + dy**2 <= 0.04])
                assert grid.sample(pts).abs().max().item() < FLOOR_EPS
            # exactly one feature on the straight segment from the previous goal (or spawn) to each goal
            starts = np.vstack([spawn[None, :2], goals[:-1]])
            for a, b in zip(starts, goals):
                line = torch.tensor(a + np.linspace(0.0, 1.0, 400)[:, None] * (b - a))
                features = _runs(grid.sample(line).abs().numpy() > 0.01)
                assert len(features) == (0 if kind == "flat" else 1)
            # walls block, gaps and hurdles count as crossable: every goal is connected to the spawn point
            ix, iy, _, _ = _tile_cells(terrain, row, col)
            passable = np.zeros(heights.shape, dtype=bool)
            passable[np.ix_(ix, iy)] = heights[np.ix_(ix, iy)] < 1.0
            reached = _reachable_from(passable, _cell(grid, spawn))
            assert all(reached[_cell(grid, g)] for g in goals)


def test_reachability_check_detects_a_blocking_wall(terrain):
    # control for the check above: a wall across the whole obstacle tile cuts the later goals off
    grid = terrain.height_grid.copy()
    row, col = 2, terrain.col_types.index("obstacle")
    (x0, y0), cfg = terrain.tile_origins[row, col], terrain.cfg
    wall_x = terrain.goals[row, col, 3, 0] + 0.5
    grid.add_box((wall_x, y0 + cfg.tile_width / 2, 0.8), (0.1, cfg.tile_width / 2, 0.8))
    heights = grid.heights.numpy()
    ix, iy, _, _ = _tile_cells(terrain, row, col)
    passable = np.zeros(heights.shape, dtype=bool)
    passable[np.ix_(ix, iy)] = heights[np.ix_(ix, iy)] < 1.0
    reached = _reachable_from(passable, _cell(grid, terrain.spawn_points[row, col]))
    flags = [bool(reached[_cell(grid, g)]) for g in terrain.goals[row, col]]
    assert flags == [True] * 4 + [False] * 4


def test_boxes_in_mujoco_agree_with_the_height_grid(terrain):
    spec = mujoco.MjSpec()
    assert terrain.add_to_spec(spec) == len(terrain.boxes)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert model.ngeom == len(terrain.boxes)
    assert set(model.geom_contype) == {1} and set(model.geom_conaffinity) == {2}
    np.testing.assert_allclose(model.geom_friction, np.tile(terrain.cfg.friction, (model.ngeom, 1)))
    kinds = terrain.box_kinds
    for kind in ("floor", "pit", "hurdle", "obstacle"):  # one colour per kind
        assert len({tuple(c) for c in model.geom_rgba[kinds == kind]}) == 1

    rng = np.random.default_rng(0)
    (x_min, x_max), (y_min, y_max) = terrain.extent
    uniform = rng.uniform([x_min, y_min], [x_max, y_max], size=(150, 2))
    features = terrain.boxes[kinds != "floor"]
    picks = features[rng.integers(0, len(features), 150)]
    on_features = picks[:, :2] + rng.uniform(-1, 1, (150, 2)) * picks[:, 3:5]
    grid, geomid, top = terrain.height_grid, np.zeros(1, dtype=np.int32), 3.0
    exact = 0
    for x, y in np.vstack([uniform, on_features]):
        dist = mujoco.mj_ray(model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), None, True, -1, geomid)
        assert dist >= 0.0, f"ray at ({x:.3f}, {y:.3f}) hit nothing"
        hit_z = top - dist
        ix, iy = _cell(grid, (x, y))
        block = grid.heights[max(ix - 1, 0) : ix + 2, max(iy - 1, 0) : iy + 2].numpy()
        assert np.abs(block - hit_z).min() < 1e-4  # within one cell of the ray's xy
        exact += abs(grid.heights[ix, iy].item() - hit_z) < 1e-4
    assert exact >= 0.9 * 300  # and almost always in the nearest cell itself


def test_same_seed_same_terrain_other_seed_differs(terrain):
    again = Terrain(terrain.cfg)
    np.testing.assert_array_equal(again.boxes, terrain.boxes)
    np.testing.assert_array_equal(again.goals, terrain.goals)
    torch.testing.assert_close(again.height_grid.heights, terrain.height_grid.heights)
    other = Terrain(terrain.cfg, seed=8)
    assert other.boxes.shape == terrain.boxes.shape and not np.array_equal(other.boxes, terrain.boxes)


def test_floor_is_merged_into_few_boxes(terrain):
    # 4 border boxes, one floor box per run between the 3 x 8 gaps of the gap column (25), one for the
    # flat column (column 0) and one shared by the neighbouring hurdle and obstacle columns (merged)
    assert terrain.col_types == ["flat", "gap", "hurdle", "obstacle"]
    assert (terrain.box_kinds == "floor").sum() == 4 + 25 + 1 + 1
    assert (terrain.box_kinds == "pit").sum() == 3  # one pit-floor slab per gap tile
    assert (terrain.box_kinds == "hurdle").sum() == 24 and (terrain.box_kinds == "obstacle").sum() == 24


def test_yaml_configs_load_and_build(repo_root):
    parkour = from_yaml(TerrainCfg, repo_root / "cfg/terrain/parkour.yaml")
    assert column_types(parkour).count("gap") == 3 and column_types(parkour).count("flat") == 1
    flat = from_yaml(TerrainCfg, repo_root / "cfg/terrain/flat.yaml")
    small = Terrain(dataclasses.replace(flat, num_rows=2, max_init_level=1))
    assert set(small.box_kinds) == {"floor"} and small.goals.shape == (2, 4, 8, 2)


@pytest.mark.parametrize(
    "proportions, problem",
    [
        ({"gap": 0.5, "stairs": 0.5}, "unknown terrain type"),
        ({"gap": 1.2, "flat": -0.2}, "negative"),
        ({"gap": 0.5, "hurdle": 0.3}, "sum to 0.8"),
    ],
)
def test_invalid_proportions_name_the_problem_and_the_valid_types(proportions, problem):
    with pytest.raises(ConfigError) as err:
        from_dict(TerrainCfg, {"terrain_proportions": proportions}, "test.yaml")
    message = str(err.value)
    assert problem in message and "test.yaml" in message
    assert all(name in message for name in ("flat", "gap", "hurdle", "obstacle"))


def test_proportions_that_leave_a_type_without_a_column_are_rejected():
    with pytest.raises(ValueError, match="give no column to"):
        TerrainCfg(num_cols=4, max_init_level=0, terrain_proportions={"gap": 0.9, "flat": 0.1})


def test_curriculum_moves_rows_by_completion():
    cfg = TerrainCfg(num_rows=5, num_cols=4, max_init_level=2,
                     terrain_proportions={"gap": 0.25, "hurdle": 0.25, "obstacle": 0.25, "flat": 0.25})
    rows = torch.tensor([2, 2, 2, 2, 2, 0, 0])
    done = torch.tensor([0.9, 0.75, 0.5, 0.25, 0.1, 0.0, 0.8])
    # up (>= 0.75), up at the threshold, stay, stay at the down threshold, down, stay at row 0, up
    assert update_rows(rows, done, cfg).tolist() == [3, 3, 2, 2, 1, 0, 1]
    # robots that solve the top row are re-sampled over all rows
    top = update_rows(torch.full((400,), 4), torch.ones(400), cfg, generator=torch.Generator().manual_seed(0))
    assert top.min() >= 0 and top.max() <= 4 and len(set(top.tolist())) == 5
    # failing at the top moves down; in between stays
    assert update_rows(torch.tensor([4, 4]), torch.tensor([0.0, 0.5]), cfg).tolist() == [3, 4]


def test_initial_tiles_respect_max_init_level_and_spread_columns():
    cfg = TerrainCfg(num_rows=5, num_cols=4, max_init_level=2,
                     terrain_proportions={"gap": 0.25, "hurdle": 0.25, "obstacle": 0.25, "flat": 0.25})
    rows, cols = initial_tiles(8, cfg, generator=torch.Generator().manual_seed(0))
    assert rows.min() >= 0 and rows.max() <= 2
    assert cols.tolist() == [0, 0, 1, 1, 2, 2, 3, 3]


@pytest.mark.parametrize(
    "data, problem",
    [
        ({"gap": {"width": {"low": [0.3, 0.0], "high": [0.2, 0.0]}}}, "bounds must satisfy"),
        ({"tile_length": 8.0}, "cannot fit a feature"),
        ({"max_init_level": 10}, "max_init_level must be in"),
        ({"resolution": 0.1}, "resolution must be in"),
        ({"move_up_completion": 0.2, "move_down_completion": 0.5}, "move_down_completion"),
        ({"floor_thickness": 1.0}, "must exceed the deepest gap"),
    ],
)
def test_inconsistent_terrain_configs_are_rejected(data, problem):
    with pytest.raises(ConfigError, match=problem):
        from_dict(TerrainCfg, data, "terrain.yaml")
