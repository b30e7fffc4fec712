"""Speed-command curriculum: the range it draws from, when it moves on, and that a resumed run keeps it."""
from __future__ import annotations

import dataclasses

import pytest
import torch

import robots
from envs.command_curriculum import CommandCurriculum, CommandCurriculumCfg
from envs.commands import CommandsCfg, GoalCommands
from envs.config import EnvCfg
from envs.observations import ObservationsCfg, ProprioNoiseCfg
from envs.parkour_env import ParkourEnv
from envs.perception.config import PerceptionCfg
from envs.sim_config import DomainRandCfg
from envs.terrain.config import TerrainCfg
from robots.configclass import ConfigError
from vbcom.config import compose
from vbcom.evaluation.protocol import EvalCfg
from vbcom.evaluation.runner import eval_env_cfg

DT = 0.02


def curriculum(**cfg) -> CommandCurriculum:
    c = CommandCurriculumCfg(enabled=True, **cfg)
    return CommandCurriculum(c, final_range=(0.5, 1.0), dt=DT)


def test_range_moves_linearly_from_start_to_the_final_range():
    c = curriculum(start_range=(0.2, 0.5), step=0.25, threshold=0.5, window_s=DT)  # every step is a window
    assert c.range == pytest.approx((0.2, 0.5))
    expected = [(0.275, 0.625), (0.35, 0.75), (0.425, 0.875), (0.5, 1.0), (0.5, 1.0)]
    for lo_hi in expected:
        c.step(torch.tensor([0.9, 0.6]))
        assert c.range == pytest.approx(lo_hi)
    assert c.progress == 1.0 and c.advances == 4  # never past the final range
    assert c.lowest == pytest.approx(0.2)


def test_moves_only_at_the_end_of_a_window_on_the_episodes_that_ended_in_it():
    c = curriculum(step=0.1, threshold=0.5, window_s=5 * DT)  # 5 policy steps
    # four steps: one good episode ends, nothing is judged yet
    assert not any(c.step(t) for t in [torch.tensor([0.8]), torch.zeros(0), torch.zeros(0), torch.zeros(0)])
    assert c.progress == 0.0
    # fifth step: two poor episodes end; the window's mean is (0.8 + 0.2 + 0.2) / 3 = 0.4 < 0.5
    assert not c.step(torch.tensor([0.2, 0.2]))
    assert c.last_tracking == pytest.approx(0.4)
    assert c.progress == 0.0
    # the next window starts empty: (0.6 + 0.5) / 2 = 0.55 >= 0.5 moves on at its fifth step
    moved = [c.step(t) for t in [torch.tensor([0.6]), torch.zeros(0), torch.zeros(0), torch.zeros(0),
                                 torch.tensor([0.5])]]
    assert moved == [False, False, False, False, True]
    assert c.progress == pytest.approx(0.1) and c.last_tracking == pytest.approx(0.55)
    # a window in which no episode ended is not judged
    for _ in range(5):
        assert not c.step(torch.zeros(0))
    assert c.progress == pytest.approx(0.1)


def test_only_the_judged_episodes_count():
    c = curriculum(step=0.1, threshold=0.5, window_s=2 * DT)
    assert not c.step(torch.tensor([0.9, 0.1]), judged=torch.tensor([True, False]))
    assert c.step(torch.tensor([0.2, 0.6]), judged=torch.tensor([False, True]))
    assert c.last_tracking == pytest.approx((0.9 + 0.6) / 2) and c.progress == pytest.approx(0.1)
    # a window whose ended episodes are all unjudged is not judged
    c.step(torch.tensor([0.9]), judged=torch.tensor([False]))
    assert not c.step(torch.zeros(0))
    assert c.last_tracking == pytest.approx(0.75) and c.progress == pytest.approx(0.1)


def test_state_round_trip_and_bad_values():
    c = curriculum()
    c.load_state_dict({"progress": 0.3, "advances": 3})
    d = curriculum()
    d.load_state_dict(c.state_dict())
    assert d.range == pytest.approx((0.2 + 0.3 * 0.3, 0.5 + 0.3 * 0.5))
    with pytest.raises(ValueError, match="progress must be in"):
        d.load_state_dict({"progress": 1.5})
    for bad, match in [({"threshold": 0.0}, "threshold"), ({"step": 0.0}, "step"), ({"window_s": 0.0}, "window_s"),
                       ({"start_range": (0.6, 0.4)}, "start_range")]:
        with pytest.raises(ValueError, match=match):
            CommandCurriculumCfg(enabled=True, **bad)
    with pytest.raises(ValueError, match="start_range low end must be > 0"):
        CommandsCfg(curriculum=CommandCurriculumCfg(enabled=True, start_range=(0.0, 0.5)))


def test_goal_commands_draw_from_the_curriculum_range():
    cfg = CommandsCfg(lin_vel_range=(0.5, 1.0), curriculum=CommandCurriculumCfg(enabled=True, start_range=(0.2, 0.3)))
    cmds = GoalCommands(cfg, 200, 2, DT, "cpu", torch.Generator().manual_seed(0))
    goals = torch.tensor([[[1.0, 0.0], [2.0, 0.0]]]).expand(200, 2, 2)
    cmds.reset(torch.arange(200), goals)
    assert 0.2 <= float(cmds.lin_vel.min()) and float(cmds.lin_vel.max()) <= 0.3
    assert cmds.lowest_speed == pytest.approx(0.2)
    cmds.curriculum.load_state_dict({"progress": 1.0})
    cmds.reset(torch.arange(200), goals)
    assert 0.5 <= float(cmds.lin_vel.min()) and float(cmds.lin_vel.max()) <= 1.0
    assert float(cmds.lin_vel.max()) > 0.9  # the whole final range, not just its low end


@pytest.fixture(scope="module")
def g1():
    return robots.load("g1")


def env_cfg(**commands) -> EnvCfg:
    return EnvCfg(terrain=TerrainCfg(num_rows=2, num_cols=4, max_init_level=1),
                  observations=ObservationsCfg(noise=ProprioNoiseCfg(enabled=False)),
                  perception=PerceptionCfg(mode="none"), domain_rand=DomainRandCfg(push_robots=False),
                  commands=CommandsCfg(**commands), episode_length_s=0.1)


def test_env_judges_each_window_on_the_goal_velocity_tracking_of_its_episodes(g1):
    # fixed 5-step episodes and a 5-step window: every robot's episode ends on the window's last step
    curr = CommandCurriculumCfg(enabled=True, start_range=(0.2, 0.5), window_s=0.1, threshold=0.5, judge_on="all")
    env = ParkourEnv(env_cfg(episode_time_slack=0.0, curriculum=curr), g1, num_envs=4, seed=0)
    assert env.max_episode_length == 5
    for _ in range(5):
        _, _, dones, extras = env.step(torch.zeros(env.num_envs, env.num_actions))
    assert dones.all()
    # tracking = the episode's goal-velocity reward / (weight x dt x steps), here from the logged episode
    # reward (sum / episode_length_s, legged_gym's), G1's weight 2.0 and the 5 steps
    log = extras["log"]
    expected = float(log["Episode_Reward/tracking_goal_vel"]) * 0.1 / (2.0 * DT * 5)
    assert float(log["Parkour/goal_vel_tracking"]) == pytest.approx(expected, abs=1e-5)
    curve = env.commands.curriculum
    assert curve.last_tracking == pytest.approx(expected, abs=1e-5)
    # robots that hold the default pose from rest do not make the commanded progress
    assert expected < 0.5 and curve.progress == 0.0
    assert float(log["Parkour/command_lin_vel_max"]) == pytest.approx(0.5)


def test_judge_on_flat_judges_only_the_episodes_on_flat_courses(g1, monkeypatch):
    curr = CommandCurriculumCfg(enabled=True, window_s=0.1, threshold=0.5)  # judge_on: flat (the default)
    env = ParkourEnv(env_cfg(episode_time_slack=0.0, curriculum=curr), g1, num_envs=8, seed=0)
    # known per-robot tracking: robot i tracked i / 10
    monkeypatch.setattr(env, "_episode_tracking", lambda ids, steps: ids.float() / 10)
    for _ in range(5):
        _, _, dones, extras = env.step(torch.zeros(env.num_envs, env.num_actions))
    assert dones.all()
    types = [env.terrain.col_types[int(c)] for c in env.terrain_cols]
    on_flat = [i for i, t in enumerate(types) if t == "flat"]
    assert on_flat and len(on_flat) < 8  # the spread puts some robots on flat courses, not all
    assert env.commands.curriculum.last_tracking == pytest.approx(sum(on_flat) / 10 / len(on_flat))
    assert float(extras["log"]["Parkour/goal_vel_tracking"]) == pytest.approx(sum(range(8)) / 10 / 8)
    judged = float(extras["log"]["Parkour/command_curriculum_tracking"])
    assert judged == pytest.approx(sum(on_flat) / 10 / len(on_flat))
    # no flat courses: one clear error naming the way out
    no_flat = dataclasses.replace(env_cfg(curriculum=curr), terrain=TerrainCfg(
        num_rows=2, num_cols=3, max_init_level=1, terrain_proportions={"gap": 0.5, "hurdle": 0.5, "obstacle": 0.0,
                                                                        "flat": 0.0}))
    with pytest.raises(ValueError, match="judge_on: flat needs flat courses.*judge_on: all"):
        ParkourEnv(no_flat, g1, num_envs=2, seed=0)
    with pytest.raises(ValueError, match="judge_on 'some' is not one of"):
        CommandCurriculumCfg(enabled=True, judge_on="some")


def test_env_curriculum_needs_the_goal_velocity_reward(g1):
    weights = dict(g1.reward_weights, tracking_goal_vel=0.0)
    robot = dataclasses.replace(g1, reward_weights=weights)
    curr = CommandCurriculumCfg(enabled=True)
    with pytest.raises(ValueError, match="tracking_goal_vel weight 0"):
        ParkourEnv(env_cfg(curriculum=curr), robot, num_envs=2, seed=0)


def test_longest_episode_follows_the_slowest_command_of_either_range(g1):
    fixed = ParkourEnv(env_cfg(), g1, num_envs=2, seed=0)
    slow = ParkourEnv(env_cfg(curriculum=CommandCurriculumCfg(enabled=True, start_range=(0.25, 0.5))), g1,
                      num_envs=2, seed=0)
    # the walk time of the longest course scales with 1 / v_c: 0.5 / 0.25 = 2x (plus the same goal holds)
    holds = fixed.commands.hold_steps * fixed.commands.num_goals
    assert (slow.max_episode_length - holds) == pytest.approx(2 * (fixed.max_episode_length - holds), abs=2)


def test_evaluation_switches_the_curriculum_off_and_yaml_keys_are_checked():
    resolved = compose("g1", "vision", "flat", overrides=["env.commands.curriculum.enabled=true"])
    env = eval_env_cfg(resolved, EvalCfg())
    assert env.commands.curriculum.enabled is False
    assert env.commands.lin_vel_range == (0.75, 0.75)
    from vbcom.config import experiment_from_dict
    assert experiment_from_dict(resolved).env.commands.curriculum.enabled is True
    with pytest.raises(ConfigError, match="did you mean 'threshold'"):
        compose("g1", "vision", "flat", overrides=["env.commands.curriculum.treshold=0.5"])
