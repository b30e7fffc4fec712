"""Obstacles dropped in front of a robot (the paper's late obstacle) and a perceived heightmap that differs
from the physical one: what the physics, the critic and the actor each see, and when."""
from __future__ import annotations

import pytest
import torch

import robots
from envs.config import LateObstacleCfg
from envs.parkour_env import ParkourEnv
from test_env import P, quiet_cfg, zeros


@pytest.fixture(scope="module")
def g1():
    return robots.load("g1")


def test_late_obstacle_is_physical_at_once_and_perceived_after_the_lag(g1):
    lag_steps = 5
    cfg = quiet_cfg(late_obstacle=LateObstacleCfg(perception_lag_s=lag_steps * 0.02, default_distance_ahead=0.6))
    env = ParkourEnv(cfg, g1, num_envs=2, seed=0)
    env.set_eval_mode(level=0.0, terrain_type="flat")
    env.drop_obstacle([0])
    top = 1.6  # the scene's default box: 1.6 m tall, standing on the floor (z = 0)
    # the point 0.6 m straight ahead: actor index ix = (0.6 + 0.35) / 0.05 = 19, iy = 7 of 15;
    # critic index ix = (0.6 + 0.4) / 0.05 = 20, iy = 10 of 21
    actor_idx, critic_idx = 19 * 15 + 7, 20 * 21 + 10
    for step in range(lag_steps + 1):
        obs, _, dones, _ = env.step(zeros(env))
        assert not dones.any()
        z = env.base_pos[:, 2]
        critic_h = obs["critic"][:, P + 3 + critic_idx]
        actor_h = obs["heightmap"][:, actor_idx]
        assert critic_h[0].item() == pytest.approx(top - z[0].item(), abs=1e-4)  # physical: at once
        assert critic_h[1].item() == pytest.approx(-z[1].item(), abs=1e-4)  # the other robot: bare floor
        if step + 1 < lag_steps:
            assert actor_h[0].item() == pytest.approx(-z[0].item(), abs=1e-4)  # not perceived yet
        else:
            assert actor_h[0].item() == pytest.approx(top - z[0].item(), abs=1e-4)
    # the box is in the physics too: robot 0's sim has it 0.6 m ahead, robot 1's is parked below ground
    mocap = env.scene.obstacle_mocap_id
    assert env.backend.mocap_pos[0, mocap, 2] == pytest.approx(0.8)
    assert env.backend.mocap_pos[1, mocap, 2] < -10


def test_single_sampling_matches_a_separately_sampled_perceived_map(g1):
    cfg = quiet_cfg(late_obstacle=LateObstacleCfg(perception_lag_s=0.0, default_distance_ahead=0.5))
    shared, separate = ParkourEnv(cfg, g1, num_envs=2, seed=3), ParkourEnv(cfg, g1, num_envs=2, seed=3)
    separate.set_perceived_grid(separate.physical_grid.copy())
    for env in (shared, separate):
        env.set_eval_mode(level=1.0, terrain_type="hurdle")
        env.drop_obstacle([1])
    for _ in range(3):
        a, *_ = shared.step(zeros(shared))
        b, *_ = separate.step(zeros(separate))
        assert torch.allclose(a["heightmap"], b["heightmap"], atol=1e-5)


def test_perceived_map_may_differ_from_the_physical_one(g1):
    env = ParkourEnv(quiet_cfg(), g1, num_envs=1, seed=0)
    env.set_eval_mode(level=0.0, terrain_type="flat")
    stale = env.physical_grid.copy()
    stale.heights += 0.5  # the robot believes the ground is 0.5 m higher everywhere
    env.set_perceived_grid(stale)
    obs, *_ = env.step(zeros(env))
    z = env.base_pos[0, 2].item()
    assert obs["heightmap"][0, 0].item() == pytest.approx(0.5 - z, abs=1e-4)
    assert obs["critic"][0, P + 3].item() == pytest.approx(-z, abs=1e-4)  # the critic sees the real floor
    assert env.base_height[0].item() == pytest.approx(z, abs=1e-4)  # physics and terminations too


def test_dropped_obstacle_of_a_given_size_is_in_that_robots_physics(g1):
    env = ParkourEnv(quiet_cfg(), g1, num_envs=2, seed=0)
    env.set_eval_mode(level=0.0, terrain_type="flat")
    env.drop_obstacle([0], distance_ahead=0.35, size=(0.2, 1.0, 1.2))  # its near face 0.25 m ahead
    g = env.scene.obstacle_geom_id
    assert env.backend.model_field("geom_size")[0, g].tolist() == pytest.approx([0.1, 0.5, 0.6])
    assert env.backend.model_field("geom_size")[1, g].tolist() == pytest.approx(list(env.scene.obstacle_half_size))

    def touches(sim):
        d = env.backend.get_data(sim)
        return any(g in (c.geom1, c.geom2) for c in d.contact[:d.ncon])

    obs, *_ = env.step(zeros(env))
    assert touches(0) and not touches(1)  # the forward-bent arms reach 0.25 m ahead
    ahead = 14 * 21 + 10  # critic point 0.3 m straight ahead ((0.3 + 0.4) / 0.05 = 14): inside the box
    assert obs["critic"][0, P + 3 + ahead].item() == pytest.approx(1.2 - env.base_pos[0, 2].item(), abs=1e-4)
    with pytest.raises(ValueError, match="3 positive"):
        env.drop_obstacle([1], size=(0.2, -1.0, 1.0))


def test_obstacle_size_follows_each_drop(g1):
    env = ParkourEnv(quiet_cfg(), g1, num_envs=1, seed=0)
    env.set_eval_mode(level=0.0, terrain_type="flat")
    g = env.scene.obstacle_geom_id
    env.drop_obstacle([0], distance_ahead=2.0, size=(0.2, 0.4, 0.3))
    assert env.backend.model_field("geom_size")[0, g].tolist() == pytest.approx([0.1, 0.2, 0.15])
    env.reset_idx([0])
    env.drop_obstacle([0], distance_ahead=2.0)  # no size: back to the scene's box, in physics and heights
    default = list(env.scene.obstacle_half_size)
    assert env.backend.model_field("geom_size")[0, g].tolist() == pytest.approx(default)
    assert env.obstacles.half[0].tolist() == pytest.approx(default)
