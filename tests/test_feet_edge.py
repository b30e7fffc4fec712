"""The `feet_edge` reward's inputs: the terrain's edge band and the env's per-sole-point flags."""
from __future__ import annotations

import dataclasses

import pytest
import torch

import robots
from envs.parkour_env import ParkourEnv
from envs.terrain.edges import edge_grid
from envs.terrain.height_grid import HeightGrid
from test_env import _over_first_gap, quiet_cfg, zeros


def _pit_grid() -> HeightGrid:
    """10 x 3 cells of 5 cm: floor at 0 with a pit (-1.5 m) in rows 4 and 5, a 2 cm bump at row 8."""
    h = torch.zeros(10, 3)
    h[4:6, :] = -1.5
    h[8, 1] = 0.02
    return HeightGrid(h, (0.0, 0.0), 0.05)


def test_edge_band_marks_both_sides_of_a_step_and_grows_by_the_width():
    # width 0: the pairs across each step only (rows 3|4 and 5|6); the 2 cm bump is below min_step
    band = edge_grid(_pit_grid(), min_step=0.05, width=0.0).heights
    assert band[:, 0].tolist() == [0, 0, 0, 1, 1, 1, 1, 0, 0, 0]
    assert torch.equal(band[:, 0], band[:, 2])
    # width 5 cm = 1 cell: one more row on each side
    band = edge_grid(_pit_grid(), min_step=0.05, width=0.05).heights
    assert band[:, 1].tolist() == [0, 0, 1, 1, 1, 1, 1, 1, 0, 0]
    # a lower threshold makes the bump an edge too, in x and in y
    band = edge_grid(_pit_grid(), min_step=0.01, width=0.0).heights
    assert band[8].tolist() == [1, 1, 1] and band[7, 1] == 1 and band[9, 1] == 1 and band[7, 0] == 0


@pytest.mark.parametrize("min_step,width,message", [(0.0, 0.05, "min_step must be > 0"),
                                                     (0.05, -0.01, "width must be >= 0")])
def test_edge_band_rejects_bad_sizes(min_step, width, message):
    with pytest.raises(ValueError, match=message):
        edge_grid(_pit_grid(), min_step=min_step, width=width)


def _first_lip(env) -> tuple[float, float]:
    """World x of the near lip of robot 0's first pit, and the course's centre line y."""
    y = float(_over_first_gap(env)[0, 1])
    row = int(env.terrain_rows[0])
    xs = torch.arange(row * 18.0, (row + 1) * 18.0, 0.01)
    heights = env.physical_grid.sample(torch.stack([xs, torch.full_like(xs, y)], dim=-1))
    return float(xs[heights < -1.0][0]), y


@pytest.mark.parametrize("offset,on_edge", [(-0.03, True), (-1.0, False)])
def test_standing_at_a_gaps_lip_costs_the_weight_per_foot(offset, on_edge):
    g1 = robots.load("g1")
    robot = dataclasses.replace(g1, reward_weights={**g1.reward_weights, "feet_edge": -2.0})
    env = ParkourEnv(quiet_cfg(), robot, num_envs=1, seed=0)
    env.set_eval_mode(level=1.0, terrain_type="gap")
    lip, y = _first_lip(env)
    env.place_robots([0], torch.tensor([[lip + offset, y]]), torch.tensor([0.0]))  # facing the pit
    per_step = []
    for _ in range(8):
        before = float(env.episode_sums["feet_edge"][0])
        env.step(zeros(env))
        down = int((env.contact_forces[0, env._feet_in_collision, 2] > 1.0).sum())
        per_step.append((float(env.episode_sums["feet_edge"][0]) - before, down))
    assert any(down == 2 for _, down in per_step), "the robot never stood on both feet"
    for paid, down in per_step:  # -2 x dt 0.02 per foot on the ground at the lip, nothing 1 m back
        assert paid == pytest.approx(-2.0 * 0.02 * down if on_edge else 0.0, abs=1e-6)


def test_without_the_term_the_env_computes_no_edge_band():
    env = ParkourEnv(quiet_cfg(), robots.load("g1"), num_envs=1, seed=0)
    assert env.edge_band is None and env._feet_sole_on_edge() is None
    assert "feet_edge" not in env.episode_sums
