"""ParkourEnv.near_feature: which robots have a gap, hurdle or obstacle within reach (the switching table's
handover timing), checked against positions found on the height grid along the course line."""
from __future__ import annotations

import pytest
import torch

import robots
from envs.parkour_env import ParkourEnv
from test_env import quiet_cfg


@pytest.fixture(scope="module")
def g1():
    return robots.load("g1")


def _course_line(env, robot: int):
    """x samples every 5 cm along robot `robot`'s course line and the surface height above its floor there."""
    row, col = int(env.terrain_rows[robot]), int(env.terrain_cols[robot])
    y = (col + 0.5) * env.cfg.terrain.tile_width
    length = env.cfg.terrain.tile_length
    xs = torch.arange(row * length, (row + 1) * length, 0.05)
    h = env.physical_grid.sample(torch.stack([xs, torch.full_like(xs, y)], dim=-1)) - env.floor_z[robot]
    return xs, y, h


def _first_feature_edge(xs, h):
    """x of the first cell of the course's first feature (more than 5 cm off the floor)."""
    off = (h.abs() > 0.05).nonzero().flatten()
    assert off.numel(), "the course has no feature"
    return float(xs[int(off[0])])


@pytest.mark.parametrize("terrain", ["gap", "hurdle"])
def test_near_feature_is_true_within_half_a_metre_of_the_first_feature_only(g1, terrain):
    env = ParkourEnv(quiet_cfg(), g1, num_envs=3, seed=0)
    env.set_eval_mode(level=1.0, terrain_type=terrain)
    xs, y, h = _course_line(env, 0)
    edge = _first_feature_edge(xs, h)
    assert not bool((h[xs < edge - 0.05].abs() > 0.05).any())  # plain floor before the edge
    # 0.3 m before the edge: within the 0.5 m reach; 0.8 m before: out of it; on the feature: at it
    points = torch.tensor([[edge - 0.3, y], [edge - 0.8, y], [edge + 0.1, y]])
    env.place_robots([0, 1, 2], points, torch.zeros(3))
    for robot in (1, 2):  # every robot on the same tile as robot 0 (one evaluation column per type here)
        assert (int(env.terrain_rows[robot]), int(env.terrain_cols[robot])) == (int(env.terrain_rows[0]),
                                                                                 int(env.terrain_cols[0]))
    assert env.near_feature().tolist() == [True, False, True]
    # a shorter reach no longer sees the feature from 0.3 m
    assert env.near_feature(reach=0.2).tolist() == [False, False, True]


def test_near_feature_rejects_bad_arguments(g1):
    env = ParkourEnv(quiet_cfg(), g1, num_envs=1, seed=0)
    with pytest.raises(ValueError, match="reach > 0"):
        env.near_feature(reach=0.0)
    with pytest.raises(ValueError, match="points >= 2"):
        env.near_feature(points=1)
