"""A finished course is bootstrapped like a time-out: its value target keeps gamma * V(s), unlike a fall."""
from __future__ import annotations

import dataclasses

import pytest
import torch

import robots
from envs.config import EnvCfg
from envs.observations import ObservationsCfg, ProprioNoiseCfg
from envs.parkour_env import ParkourEnv
from envs.perception.config import PerceptionCfg
from envs.sim_config import DomainRandCfg
from envs.terrain.config import TerrainCfg
from vbcom.config import PolicyCfg, TrainCfg, learning_dict
from vbcom.runner import VBComRunner

SMALL = dict(actor_hidden_dims=[32, 32], critic_hidden_dims=[32, 32], terrain_encoder_dims=[16, 8],
             velocity_estimator_dims=[32, 16], return_estimator_dims=[32, 32])


def test_value_target_at_a_success_step_is_the_bootstrap():
    cfg = dataclasses.replace(
        EnvCfg(terrain=TerrainCfg(num_rows=2, num_cols=4, max_init_level=1)),
        observations=ObservationsCfg(noise=ProprioNoiseCfg(enabled=False)), perception=PerceptionCfg(mode="none"),
        domain_rand=DomainRandCfg(push_robots=False))
    env = ParkourEnv(cfg, robots.load("g1"), num_envs=2, seed=0)
    env.set_eval_mode(level=0.0, terrain_type="flat")
    env.commands.goal_idx[0] = env.commands.num_goals - 1  # robot 0 stands at its last goal
    env.place_robots([0], env.commands.goals[0, -1].view(1, 2), torch.tensor([0.0]))
    torch.manual_seed(0)
    train = TrainCfg(num_steps_per_env=5, precision="float32")
    runner = VBComRunner(env, learning_dict(train, PolicyCfg(type="vision", **SMALL), robot="g1", num_envs=2))
    alg = runner.alg
    obs = env.get_observations()
    with torch.inference_mode():
        for step in range(5):  # the 0.1 s hold: the course is complete on the 5th step
            alg.act(obs)
            obs, rew, dones, extras = env.step(torch.zeros(2, env.num_actions))  # stand still
            alg.process_env_step(obs, rew, dones, extras)
        alg.compute_returns(obs)
    assert extras["success"].tolist() == [True, False] and dones.tolist() == [1, 0]
    st = alg.storage
    value = float(st.values[4, 0])
    assert abs(value) > 1e-4  # an untrained critic's value: the bootstrap is visible
    # rsl-rl bootstraps a time-out with gamma * V of the state the step was taken from; a done step's
    # GAE return is then exactly its (bootstrapped) reward
    expected = float(rew[0]) + 0.99 * value
    assert float(st.returns[4, 0]) == pytest.approx(expected, rel=1e-5, abs=1e-6)
    assert float(alg.raw_rewards[4, 0]) == pytest.approx(float(rew[0]))
