"""HeightGrid sampling and the yaw-aligned HeightScanner, on hand-built grids with known answers."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from envs.sensors import HeightmapCfg, HeightScanner, yaw_from_quat
from envs.terrain import HeightGrid

BASE_Z = 0.75
HURDLE_TOP = 0.3


def _grid_with_hurdle(center_xy, half_xy) -> HeightGrid:
    """Flat floor at z=0 over x, y in [-2, 4] x [-2, 4], cell centres on multiples of 0.05, plus one hurdle."""
    grid = HeightGrid(torch.zeros(121, 121), origin=(-2.0, -2.0), resolution=0.05)
    grid.add_box((*center_xy, HURDLE_TOP / 2), (*half_xy, HURDLE_TOP / 2))
    return grid


def _actor_scanner() -> HeightScanner:
    return HeightScanner.from_cfg(HeightmapCfg().actor)


def test_patterns_have_the_papers_extent_and_x_major_order():
    actor = _actor_scanner()
    critic = HeightScanner.from_cfg(HeightmapCfg().critic)
    # forward -0.35..0.85 at 0.05 -> 25 points, lateral -0.35..0.35 -> 15; critic 1.6 m x 1.0 m -> 33 x 21
    assert (actor.nx, actor.ny, actor.num_points) == (25, 15, 375)
    assert (critic.nx, critic.ny, critic.num_points) == (33, 21, 693)
    ix, iy = 3, 11
    point = actor.local_points[ix * actor.ny + iy]
    assert point.tolist() == pytest.approx([-0.35 + 0.05 * ix, -0.35 + 0.05 * iy], abs=1e-6)
    assert critic.local_points[-1].tolist() == pytest.approx([1.2, 0.5], abs=1e-6)


def test_hurdle_ahead_appears_at_its_distance_and_height():
    # hurdle faces at x = 1.525 and 1.625 -> covers cell centres x = 1.55, 1.60; robot at x = 1.0 facing +x,
    # so the hurdle is 0.525 m ahead and shows at forward 0.55 and 0.60 m: ix = (0.55 + 0.35) / 0.05 = 18, 19
    grid = _grid_with_hurdle((1.575, 0.0), (0.05, 0.475))
    scanner = _actor_scanner()
    heights = scanner.scan(grid, torch.tensor([[1.0, 0.0, BASE_Z]]), torch.tensor([0.0]))
    expected = torch.full((25, 15), -BASE_Z)
    expected[18:20, :] = HURDLE_TOP - BASE_Z
    torch.testing.assert_close(heights.view(25, 15), expected)


def test_hurdle_ahead_of_a_robot_yawed_90_degrees():
    # the same scene turned by 90 degrees: hurdle across x at y in [1.525, 1.625], robot at (0, 1) facing +y
    grid = _grid_with_hurdle((0.0, 1.575), (0.475, 0.05))
    heights = _actor_scanner().scan(grid, torch.tensor([[0.0, 1.0, BASE_Z]]), torch.tensor([math.pi / 2]))
    expected = torch.full((25, 15), -BASE_Z)
    expected[18:20, :] = HURDLE_TOP - BASE_Z
    torch.testing.assert_close(heights.view(25, 15), expected)


def test_lateral_axis_points_to_the_robots_left():
    # robot at (1.8, 0) facing +y: its left is world -x, so the hurdle cells x = 1.55, 1.60 lie at
    # lateral 0.25 and 0.20 m (iy = 12, 11); the hurdle spans world y = fx in [-0.45, 0.45] -> ix 0..16
    grid = _grid_with_hurdle((1.575, 0.0), (0.05, 0.475))
    heights = _actor_scanner().scan(grid, torch.tensor([[1.8, 0.0, BASE_Z]]), torch.tensor([math.pi / 2]))
    expected = torch.full((25, 15), -BASE_Z)
    expected[0:17, 11:13] = HURDLE_TOP - BASE_Z
    torch.testing.assert_close(heights.view(25, 15), expected)


def test_batch_of_poses_matches_single_scans_and_exposes_world_points():
    grid = _grid_with_hurdle((1.575, 0.0), (0.05, 0.475))
    scanner = _actor_scanner()
    pos = torch.tensor([[1.0, 0.0, BASE_Z], [0.3, -0.4, 0.9], [1.8, 0.0, BASE_Z]])
    yaw = torch.tensor([0.0, 0.4, math.pi / 2])
    heights, points = scanner.scan(grid, pos, yaw, return_points=True)
    assert heights.shape == (3, 375) and points.shape == (3, 375, 2)
    for i in range(3):
        torch.testing.assert_close(heights[i], scanner.scan(grid, pos[i : i + 1], yaw[i : i + 1])[0])
    # the point at forward 0.85, lateral 0 of robot 1 lies 0.85 m along its heading
    far = points[1, 24 * 15 + 7]
    torch.testing.assert_close(far, torch.tensor([0.3 + 0.85 * math.cos(0.4), -0.4 + 0.85 * math.sin(0.4)]))


def test_yaw_from_quat_ignores_pitch_and_roll():
    yaw, pitch, roll = 0.7, 0.3, -0.2
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.array([roll, pitch, yaw]), "XYZ")  # extrinsic x, y, z: yaw applied last
    assert yaw_from_quat(torch.tensor(quat[None], dtype=torch.float64)).item() == pytest.approx(yaw, abs=1e-9)


def test_grid_sampling_is_nearest_cell_and_clamps_outside_to_the_edge():
    heights = torch.arange(12, dtype=torch.float32).view(4, 3)  # value = 3 * ix + iy
    grid = HeightGrid(heights, origin=(10.0, 20.0), resolution=0.5)
    xy = torch.tensor([[10.0, 20.0], [10.74, 20.26], [10.76, 20.24], [-100.0, 20.5], [100.0, 100.0]])
    # (10.74, 20.26) -> cell (1, 1) = 4; (10.76, 20.24) -> (2, 0) = 6; far outside -> nearest edge cell
    assert grid.sample(xy).tolist() == [0.0, 4.0, 6.0, 1.0, 11.0]
    assert grid.sample(xy.view(5, 1, 2)).shape == (5, 1)


def test_grid_copy_is_independent_and_add_box_keeps_the_highest_top():
    grid = HeightGrid(torch.zeros(10, 10), origin=(0.0, 0.0), resolution=0.1)
    copy = grid.copy()
    grid.add_box((0.45, 0.45, 0.5), (0.2, 0.2, 0.5))  # top 1.0 over cell centres 0.3..0.6
    grid.add_box((0.45, 0.45, 0.1), (0.2, 0.2, 0.1))  # lower box inside: must not lower the top
    assert float(copy.heights.abs().max()) == 0.0
    covered = grid.heights > 0.5
    assert covered.sum().item() == 16 and covered[3:7, 3:7].all()
    assert grid.heights.max().item() == pytest.approx(1.0)


def test_bad_inputs_are_rejected_with_the_reason():
    with pytest.raises(ValueError, match="whole number of spacings"):
        HeightScanner((-0.35, 0.85), (-0.35, 0.35), 0.07)
    grid = HeightGrid(torch.zeros(3, 3), (0.0, 0.0), 0.1)
    with pytest.raises(ValueError, match="last dimension of 2"):
        grid.sample(torch.zeros(4, 3))
    with pytest.raises(ValueError, match=r"base_pos must be \(N, 3\)"):
        _actor_scanner().scan(grid, torch.zeros(2, 2), torch.zeros(2))


def test_zero_noise_in_the_env_reads_the_flat_floor_not_a_wall():
    # standing on flat ground the clean map and the sensor-off map must agree: both are the floor
    import dataclasses

    import robots
    from envs.config import EnvCfg
    from envs.parkour_env import ParkourEnv
    from envs.perception.config import PerceptionCfg
    from envs.terrain.config import TerrainCfg

    def env_with(perception):
        cfg = dataclasses.replace(EnvCfg(terrain=TerrainCfg(num_rows=2, num_cols=4, max_init_level=1)),
                                  perception=perception)
        env = ParkourEnv(cfg, robots.load("g1"), num_envs=2, seed=0)
        env.set_eval_mode(level=0.0, terrain_type="flat")
        return env

    clean = env_with(PerceptionCfg(mode="none")).get_observations()["heightmap"]
    off = env_with(PerceptionCfg(mode="eval", eval_noise="zero", eval_level=1.0)).get_observations()["heightmap"]
    assert float(clean.max()) < -0.6  # flat ground ~0.75 m below the pelvis
    assert torch.allclose(off, clean, atol=1e-4)
