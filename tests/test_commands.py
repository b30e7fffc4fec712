"""Goal-reaching commands: wrapped heading errors, goal hold, course completion."""
from __future__ import annotations

import math

import pytest
import torch

from envs.commands import CommandsCfg, GoalCommands, heading_error, wrap_to_pi


def make(num_envs=1, num_goals=8, **cfg):
    c = CommandsCfg(**cfg)
    return GoalCommands(c, num_envs, num_goals, dt=0.02, device="cpu", generator=torch.Generator().manual_seed(0))


def test_wrap_to_pi_range():
    a = torch.tensor([0.0, 3 * math.pi / 2, -3 * math.pi / 2, 7.0, -7.0])
    w = wrap_to_pi(a)
    expected = torch.tensor([0.0, -math.pi / 2, math.pi / 2, 7.0 - 2 * math.pi, -7.0 + 2 * math.pi])
    assert torch.allclose(w, expected, atol=1e-6)
    assert bool(((w >= -math.pi) & (w <= math.pi)).all())


def test_heading_error_wraps_for_robot_yawed_near_pi():
    # Robot at the origin facing yaw = 3.0 rad (almost -x). The goal lies in world direction
    # -3.0 rad (behind the world origin, slightly towards -y). Unwrapped, atan2 - yaw = -6.0 rad;
    # the true turn is +0.2832 rad (2 pi - 6), a small turn to the left.
    yaw = torch.tensor([3.0])
    goal = torch.tensor([[math.cos(-3.0), math.sin(-3.0)]]) * 2.0
    err = heading_error(torch.zeros(1, 2), yaw, goal)
    assert err.item() == pytest.approx(2 * math.pi - 6.0, abs=1e-5)


def test_command_carries_both_heading_errors_and_speed():
    cmds = make(num_goals=3, lin_vel_range=(0.5, 0.5))
    goals = torch.tensor([[[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]])
    cmds.reset(torch.tensor([0]), goals)
    # robot facing +y at the origin: goal 0 is 90 deg to the right, goal 1 is 45 deg to the right
    c = cmds.compute(torch.zeros(1, 2), torch.tensor([math.pi / 2]))
    assert c[0, 0].item() == pytest.approx(-math.pi / 2, abs=1e-5)
    assert c[0, 1].item() == pytest.approx(-math.pi / 4, abs=1e-5)
    assert c[0, 2].item() == pytest.approx(0.5)
    assert torch.allclose(cmds.target_dir, torch.tensor([[1.0, 0.0]]), atol=1e-6)


def test_goal_reached_only_inside_radius_after_hold():
    cmds = make(num_envs=2, num_goals=8, goal_radius=0.2, goal_hold_s=0.1)
    goals = torch.stack([torch.stack([torch.tensor([float(i + 1), 0.0]) for i in range(8)])] * 2)
    cmds.reset(torch.tensor([0, 1]), goals)
    pos = torch.tensor([[1.15, 0.0], [1.25, 0.0]])  # inside (0.15 m) and outside (0.25 m) goal 0
    yaw = torch.zeros(2)
    for _ in range(4):  # 0.1 s at dt 0.02 = 5 steps: not yet after 4
        cmds.update(pos, yaw)
    assert cmds.goal_idx.tolist() == [0, 0]
    reached = cmds.update(pos, yaw)
    assert reached.tolist() == [True, False]
    assert cmds.goal_idx.tolist() == [1, 0]
    assert cmds.goals_fraction()[0].item() == pytest.approx(1 / 8)


def test_leaving_the_radius_restarts_the_hold():
    cmds = make(goal_radius=0.2, goal_hold_s=0.1)
    goals = torch.tensor([[[float(i + 1), 0.0] for i in range(8)]])
    cmds.reset(torch.tensor([0]), goals)
    inside, outside = torch.tensor([[1.0, 0.1]]), torch.tensor([[1.0, 0.5]])
    for _ in range(4):
        cmds.update(inside, torch.zeros(1))
    cmds.update(outside, torch.zeros(1))
    for _ in range(4):
        cmds.update(inside, torch.zeros(1))
    assert cmds.goal_idx.item() == 0
    cmds.update(inside, torch.zeros(1))
    assert cmds.goal_idx.item() == 1


def test_course_complete_after_the_eighth_goal():
    cmds = make(goal_hold_s=0.0)  # reached on the first step inside
    goals = torch.tensor([[[2.0 * i, 1.0 * (i % 2)] for i in range(8)]])
    cmds.reset(torch.tensor([0]), goals)
    for i in range(8):
        assert not bool(cmds.course_complete()[0])
        cmds.update(goals[:, i], torch.zeros(1))
        assert cmds.goal_idx.item() == i + 1
    assert bool(cmds.course_complete()[0])
    assert cmds.goals_fraction().item() == pytest.approx(1.0)


def test_reset_validates_goal_shape_and_config():
    cmds = make(num_goals=8)
    with pytest.raises(ValueError, match="goals_xy"):
        cmds.reset(torch.tensor([0]), torch.zeros(1, 7, 2))
    with pytest.raises(ValueError, match="goal_radius"):
        CommandsCfg(goal_radius=0.0)
    with pytest.raises(ValueError, match="lin_vel_range"):
        CommandsCfg(lin_vel_range=(1.0, 0.5))


def test_speed_command_in_range_and_resampled_on_schedule():
    cmds = make(num_envs=64, lin_vel_range=(0.2, 0.8), resampling_time_s=0.1)  # every 5 steps
    goals = torch.zeros(64, 8, 2) + torch.tensor([5.0, 0.0])
    cmds.reset(torch.arange(64), goals)
    first = cmds.lin_vel.clone()
    assert bool(((first >= 0.2) & (first <= 0.8)).all()) and first.std() > 0.05
    for _ in range(4):
        cmds.update(torch.zeros(64, 2), torch.zeros(64))
    assert torch.equal(cmds.lin_vel, first)
    cmds.update(torch.zeros(64, 2), torch.zeros(64))
    assert not torch.equal(cmds.lin_vel, first)
    assert torch.equal(cmds.command[:, 2], cmds.lin_vel)


def _straight_course(cmds, ids, spacing=2.0):
    """Goals every `spacing` m along +x from a start at the origin."""
    n = len(ids)
    goals = torch.stack([torch.arange(1, cmds.num_goals + 1, dtype=torch.float32) * spacing,
                         torch.zeros(cmds.num_goals)], dim=-1).expand(n, -1, -1)
    cmds.reset(ids, goals, torch.zeros(n, 2))


def test_episode_is_long_enough_to_walk_the_whole_course_at_the_command():
    # 8 goals 2 m apart: 16 m; at 0.5 m/s with 25 % slack 40 s = 2000 steps, plus 8 holds of 5 steps
    cmds = make(num_envs=2, lin_vel_range=(0.5, 0.5), episode_time_slack=1.25)
    _straight_course(cmds, torch.tensor([0, 1]))
    assert cmds.course_dist[0].tolist() == pytest.approx([2.0 * k for k in range(1, 9)])
    assert cmds.episode_steps(torch.tensor([0, 1]), min_steps=1000).tolist() == [2040, 2040]
    # a fast command keeps the configured minimum length
    fast = make(lin_vel_range=(1.0, 1.0), episode_time_slack=1.0)
    _straight_course(fast, torch.tensor([0]))
    assert fast.episode_steps(torch.tensor([0]), min_steps=1000).tolist() == [1000]  # 800 + 40 < 1000
    fixed = make(lin_vel_range=(0.5, 0.5), episode_time_slack=0.0)
    _straight_course(fixed, torch.tensor([0]))
    assert fixed.episode_steps(torch.tensor([0]), min_steps=1000).tolist() == [1000]


def test_completion_counts_only_the_goals_the_command_allowed():
    # fixed 20 s at 0.5 m/s: goal k (2k m away, k holds of 0.1 s) fits when 2k <= 0.5 (20 - 0.1 k): k <= 4
    cmds = make(num_envs=2, lin_vel_range=(0.5, 0.5), episode_time_slack=0.0)
    ids = torch.tensor([0, 1])
    _straight_course(cmds, ids)
    cmds.goal_idx[:] = torch.tensor([4, 2])
    limit = torch.tensor([1000, 1000])
    assert cmds.completion(ids, limit).tolist() == pytest.approx([1.0, 0.5])
    # with the time for the whole course, completion is the fraction of all goals
    assert cmds.completion(ids, torch.tensor([2040, 2040])).tolist() == pytest.approx([0.5, 0.25])
    # an episode cut to 3 s (rsl-rl's random initial episode lengths) allowed no goal: not judged
    assert torch.isnan(cmds.completion(ids, torch.tensor([150, 150]))).all()


def test_zero_speed_command_cannot_be_combined_with_command_scaled_episodes():
    with pytest.raises(ValueError, match="lin_vel_range low end must be > 0"):
        CommandsCfg(lin_vel_range=(0.0, 1.0), episode_time_slack=1.25)
    CommandsCfg(lin_vel_range=(0.0, 1.0), episode_time_slack=0.0)  # fixed-length episodes allow v_c = 0
