"""The terrain-row curriculum and evaluation mode: which episodes move a robot's level, and how
evaluation fixes the level and course type and records each episode from its own reset."""
from __future__ import annotations

import numpy as np
import pytest
import torch

import robots
from envs.commands import CommandsCfg
from envs.parkour_env import ParkourEnv
from test_env import FIXED_LENGTH, quiet_cfg, zeros


@pytest.fixture(scope="module")
def g1():
    return robots.load("g1")


def test_curriculum_moves_robots_that_reach_no_goal_down(g1):
    # 2.5 s at v_c = 1 m/s allow the first goal (~2 m away); standing still reaches none
    commands = CommandsCfg(lin_vel_range=(1.0, 1.0), episode_time_slack=0.0)
    env = ParkourEnv(quiet_cfg(episode_length_s=2.5, commands=commands), g1, num_envs=8, seed=0)
    assert set(env.terrain_rows.tolist()) == {0, 1}  # initial rows drawn from [0, max_init_level = 1]
    ended = torch.zeros(8, dtype=torch.bool)
    for _ in range(env.max_episode_length):
        _, _, dones, _ = env.step(zeros(env))
        ended |= dones.bool()
    assert ended.all()
    # every episode ended (time-out or fall) with 0 of the 1 allowed goal (< move_down_completion 0.25):
    # one row down, not below 0
    assert env.terrain_rows.tolist() == [0] * 8


def test_a_reset_of_a_fresh_episode_does_not_move_the_curriculum(g1):
    # seed 0 puts some of the 8 robots on row 1 (rows drawn from [0, max_init_level = 1]); an episode
    # of zero steps says nothing about the robot, so resetting it again keeps every row
    env = ParkourEnv(quiet_cfg(), g1, num_envs=8, seed=0)
    rows = env.terrain_rows.clone()
    assert 1 in rows.tolist()
    env.reset()
    env.reset_idx(torch.arange(8))
    assert torch.equal(env.terrain_rows, rows)
    env.step(zeros(env))  # one step, 0 of 8 goals (< 0.25): now a reset moves row 1 down to 0
    env.reset()
    assert env.terrain_rows.tolist() == [0] * 8


def test_eval_mode_fixes_level_and_type_and_records_episodes(g1):
    env = ParkourEnv(quiet_cfg(episode_length_s=0.1, commands=FIXED_LENGTH), g1, num_envs=3, seed=0)
    env.set_eval_mode(level=1.0, terrain_type="hurdle")
    hurdle_col = env.terrain.col_types.index("hurdle")
    for _ in range(10):  # two time-outs per robot; no curriculum move
        env.step(zeros(env))
        assert env.terrain_rows.tolist() == [1, 1, 1] and env.terrain_cols.tolist() == [hurdle_col] * 3
    rec = env.pop_episode_metrics()
    assert len(rec["env_id"]) == 6 and rec["time_out"].all() and not rec["fell"].any()
    assert rec["episode_steps"].tolist() == [5] * 6 and (rec["terrain_level"] == 1.0).all()
    assert len(env.pop_episode_metrics()["env_id"]) == 0


def test_eval_episodes_start_counting_at_the_eval_reset(g1):
    # 3 training steps, then evaluation: the first recorded episode is the 5 steps (0.1 s at 50 Hz)
    # after set_eval_mode's reset, not 3 + 5 steps carried over from the interrupted training episode
    env = ParkourEnv(quiet_cfg(episode_length_s=0.1, commands=FIXED_LENGTH), g1, num_envs=2, seed=0)
    for _ in range(3):
        env.step(zeros(env))
    env.set_eval_mode(level=1.0, terrain_type="flat")
    rewards = torch.zeros(2)
    for _ in range(5):
        _, rew, dones, _ = env.step(zeros(env))
        rewards += rew
    assert dones.tolist() == [1, 1]
    rec = env.pop_episode_metrics()
    assert rec["episode_steps"].tolist() == [5, 5]
    assert np.allclose(rec["episode_reward"], rewards.numpy(), atol=1e-6)


def test_an_episode_started_part_way_is_not_judged_by_the_curriculum(g1):
    # rsl-rl's init_at_random_ep_len: an episode that starts one step before its limit times out at once;
    # it had no time to reach a goal, so it must not move its robot down a level
    env = ParkourEnv(quiet_cfg(), g1, num_envs=4, seed=0)
    env.terrain_rows[:] = 1
    env.episode_length_buf[:] = env.episode_limit - 1
    _, _, dones, extras = env.step(zeros(env))
    assert dones.tolist() == [1, 1, 1, 1] and extras["time_outs"].all()
    assert env.terrain_rows.tolist() == [1, 1, 1, 1]
