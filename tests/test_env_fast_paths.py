"""The env's fast per-step paths give the same numbers as the plain definitions they replace."""
from __future__ import annotations

import math

import pytest
import torch

import robots
from envs.config import load_env_cfg
from envs.parkour_env import ParkourEnv
from envs.perception.noises import NOISES
from envs.sensors import HeightmapCfg, HeightScanner
from envs.terrain import HeightGrid


def _reference_surface(grid: HeightGrid, scanner: HeightScanner, pos: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """The definition, written out: rotate the pattern by yaw, translate to the base, nearest cell
    floor((x - origin) / resolution + 0.5) clamped to the grid, 2-D indexing."""
    lx, ly = scanner.local_points[:, 0], scanner.local_points[:, 1]
    c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    wx = pos[:, 0:1] + c * lx - s * ly
    wy = pos[:, 1:2] + s * lx + c * ly
    ix = torch.floor((wx - grid.origin[0]) / grid.resolution + 0.5).long().clamp(0, grid.shape[0] - 1)
    iy = torch.floor((wy - grid.origin[1]) / grid.resolution + 0.5).long().clamp(0, grid.shape[1] - 1)
    return grid.heights[ix, iy]


def _random_grid(gen: torch.Generator) -> HeightGrid:
    return HeightGrid(torch.rand(90, 70, generator=gen), origin=(-1.0, 2.0), resolution=0.05)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_fused_scan_equals_the_definition_on_random_poses(dtype):
    gen = torch.Generator().manual_seed(0)
    grid = _random_grid(gen)
    scanner = HeightScanner.from_cfg(HeightmapCfg().critic)
    n = 300
    # poses over the grid and beyond its edges (clamped reads), a third of them exactly on cell
    # boundaries of the base point, some exactly axis-aligned: where rounding could flip a cell
    pos = torch.rand(n, 3, generator=gen, dtype=dtype) * torch.tensor([5.5, 4.5, 1.0], dtype=dtype) \
        + torch.tensor([-1.5, 1.5, 0.2], dtype=dtype)
    pos[:100, :2] = torch.round(pos[:100, :2] / 0.05) * 0.05 + 0.025
    yaw = torch.rand(n, generator=gen, dtype=dtype) * 2 * math.pi - math.pi
    yaw[:40] = 0.0
    yaw[40:60] = math.pi / 2
    expected = _reference_surface(grid, scanner, pos, yaw)
    assert torch.equal(scanner.surface(grid, pos, yaw), expected)
    assert torch.equal(scanner.scan(grid, pos, yaw), expected - pos[:, 2:3])
    assert torch.equal(grid.sample(scanner.world_points(pos, yaw)), expected)


def test_scan_results_are_fresh_tensors_and_follow_the_batch_size():
    """The scanner reuses its working buffers; what it returns must not change on the next call."""
    gen = torch.Generator().manual_seed(1)
    grid = _random_grid(gen)
    scanner = HeightScanner.from_cfg(HeightmapCfg().actor)
    pos_a, yaw_a = torch.tensor([[0.5, 3.0, 0.7]] * 4), torch.zeros(4)
    first = scanner.scan(grid, pos_a, yaw_a)
    kept = first.clone()
    scanner.scan(grid, pos_a + 0.3, yaw_a + 1.0)
    assert torch.equal(first, kept)
    pos_b = torch.tensor([[1.0, 3.5, 0.7]] * 7)
    assert torch.equal(scanner.scan(grid, pos_b, torch.zeros(7)),
                       _reference_surface(grid, scanner, pos_b, torch.zeros(7)) - 0.7)


def test_grid_sample_is_nearest_cell_at_boundaries_and_nan_reads_a_cell():
    heights = torch.arange(12, dtype=torch.float32).view(4, 3)  # value = 3 * ix + iy
    grid = HeightGrid(heights, origin=(0.0, 0.0), resolution=1.0)
    # x = 0.5 is the boundary between cells 0 and 1: floor(0.5 + 0.5) = 1; x = 1.4999 stays in cell 1
    xy = torch.tensor([[0.5, 0.0], [1.4999, 0.5], [2.5, 1.5], [3.6, -0.6]])
    assert grid.sample(xy).tolist() == [3.0, 4.0, 11.0, 9.0]
    nan = grid.sample(torch.tensor([[float("nan"), 1.0]]))
    assert nan.shape == (1,) and bool(torch.isfinite(nan).all())


def test_gaussian_noise_equals_heights_plus_level_times_scale_times_draw():
    gen = torch.Generator().manual_seed(3)
    heights = torch.rand(5, 12, generator=gen)
    level = torch.tensor([0.0, 0.1, 0.5, 1.0, 0.3])
    draw = torch.randn(heights.shape, generator=torch.Generator().manual_seed(9))
    expected = heights + level[:, None] * 0.8 * draw
    got = NOISES["gaussian"](heights, level, (3, 4), torch.Generator().manual_seed(9), scale=0.8)
    torch.testing.assert_close(got, expected, rtol=0, atol=1e-6)
    assert torch.equal(got[0], heights[0])  # level 0: the map unchanged


@pytest.fixture(scope="module")
def env():
    cfg = load_env_cfg(overrides={"terrain": {"num_rows": 2, "num_cols": 4, "max_init_level": 1}})
    return ParkourEnv(cfg, robots.load("g1"), 6, "cpu", seed=5)


def test_actor_block_holds_the_actor_pattern_cells_of_the_critic_map(env):
    a, c = env.actor_scanner, env.critic_scanner
    assert env._actor_block is not None  # the default patterns: the actor's is a rectangle of the critic's
    values = torch.arange(3 * c.num_points, dtype=torch.float32).view(3, c.num_points)
    picked = env._pick_actor_cells(values)
    # the critic point nearest each actor point, found from the coordinates
    nearest = torch.cdist(a.local_points.double(), c.local_points.double()).argmin(dim=1)
    assert torch.equal(picked, values[:, nearest])


def test_step_observations_match_a_fresh_computation_of_commands_and_heights(env):
    gen = torch.Generator().manual_seed(2)
    for _ in range(3):
        obs, _, dones, _ = env.step(torch.randn(env.num_envs, env.num_actions, generator=gen) * 0.3)
    p = env.obs_builder.frame_dim
    critic = obs["critic"]
    # c_t: the first 3 columns of the noise-free frame (scale 1), recomputed from the current poses
    command = env.commands.compute(env.base_pos[:, :2], env.base_yaw).clone()
    torch.testing.assert_close(critic[:, :3], command, rtol=0, atol=0)
    # critic heightmap: the definition at the base pose, minus base height, clipped
    expected = _reference_surface(env.physical_grid, env.critic_scanner, env.base_pos, env.base_yaw)
    expected = (expected - env.base_pos[:, 2:3]).clamp(-env.cfg.observations.clip_heights,
                                                       env.cfg.observations.clip_heights)
    assert torch.equal(critic[:, p + 3:], expected)
