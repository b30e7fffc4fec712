"""Velocity and return estimators: they learn on a fixed batch, and stay separate from the policy gradient."""
from __future__ import annotations

import copy

import pytest
import torch

from fake_env import FakeParkourEnv
from rsl_rl.algorithms import PPO
from vbcom.config import PolicyCfg, TrainCfg, learning_dict
from vbcom.runner import VBComRunner

SMALL = dict(actor_hidden_dims=[64, 64], critic_hidden_dims=[64, 64], terrain_encoder_dims=[32, 16],
             velocity_estimator_dims=[64, 32], return_estimator_dims=[64, 64])


def _runner_with_rollout(policy_type="vision", precision="float32", seed=0, estimator_lr=1e-3) -> VBComRunner:
    torch.manual_seed(seed)
    env = FakeParkourEnv(num_envs=32, seed=seed)
    train = TrainCfg(num_steps_per_env=16, precision=precision)
    train.estimators.velocity_learning_rate = estimator_lr
    train.estimators.return_learning_rate = estimator_lr
    resolved = learning_dict(train, PolicyCfg(type=policy_type, **SMALL), robot="fake", num_envs=32)
    runner = VBComRunner(env, resolved, log_dir=None)
    alg = runner.alg
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(train.num_steps_per_env):
            actions = alg.act(obs)
            obs, rew, dones, extras = env.step(actions)
            alg.process_env_step(obs, rew, dones, extras)
        alg.compute_returns(obs)
    return runner


def _params(module):
    return [p.detach().clone() for p in module.parameters()]


def _changed(before, module):
    return any(not torch.equal(b, p.detach()) for b, p in zip(before, module.parameters()))


@pytest.mark.parametrize("precision", ["float32", "bf16"])
def test_estimator_losses_fall_on_a_fixed_batch(precision):
    # the same stored rollout over and over: both regressions must make clear progress
    alg = _runner_with_rollout(precision=precision, estimator_lr=3e-3).alg
    first = alg.update_estimators()
    for _ in range(11):
        last = alg.update_estimators()
    assert last["velocity_estimator"] < 0.7 * first["velocity_estimator"]
    assert last["return_estimator"] < 0.9 * first["return_estimator"]


def test_velocity_targets_are_the_env_values_before_reset():
    runner = _runner_with_rollout()
    env, alg = runner.env, runner.alg
    # rerun one step by hand: the stored target is the velocity the env reported, also at resets
    alg.storage.clear()
    obs = env.get_observations()
    env.episode_length_buf[:] = env.max_episode_length - 1  # every env times out on this step
    with torch.inference_mode():
        actions = alg.act(obs)
        obs, rew, dones, extras = env.step(actions)
        alg.process_env_step(obs, rew, dones, extras)
    assert dones.all()
    torch.testing.assert_close(alg.velocity_targets[0], extras["next_base_lin_vel"])
    assert not torch.allclose(extras["next_base_lin_vel"], env.velocity)  # the env has reset since


def test_estimators_and_policy_do_not_share_gradients():
    alg = _runner_with_rollout().alg
    core = alg.actor.core
    policy_modules = [core.mlp, core.terrain_encoder, alg.critic]
    before_policy = [_params(m) for m in policy_modules]
    before_std = alg.actor.distribution.std_param.detach().clone()
    before_velocity = _params(core.velocity_estimator)
    alg.update_estimators()
    assert not any(_changed(b, m) for b, m in zip(before_policy, policy_modules))
    assert torch.equal(before_std, alg.actor.distribution.std_param.detach())
    assert _changed(before_velocity, core.velocity_estimator)
    # the PPO step alone (rsl-rl's update) leaves both estimators untouched
    before_velocity = _params(core.velocity_estimator)
    before_return = _params(alg.return_estimator)
    PPO.update(alg)
    assert not _changed(before_velocity, core.velocity_estimator)
    assert not _changed(before_return, alg.return_estimator)
    assert _changed(before_policy[0], core.mlp)


def test_ppo_optimizer_holds_no_estimator_parameter():
    alg = _runner_with_rollout(policy_type="blind").alg
    ppo_ids = {id(p) for g in alg.optimizer.param_groups for p in g["params"]}
    velocity_ids = {id(p) for p in alg.actor.velocity_parameters()}
    return_ids = {id(p) for p in alg.return_estimator.parameters()}
    assert ppo_ids.isdisjoint(velocity_ids) and ppo_ids.isdisjoint(return_ids)
    # everything else of actor and critic is optimised by PPO
    expected = {id(p) for p in alg.actor.parameters()} - velocity_ids | {id(p) for p in alg.critic.parameters()}
    assert ppo_ids == expected


def test_reported_losses_are_means_over_all_minibatches():
    # with zero learning rates every minibatch sees the same weights; equal-sized minibatches that
    # partition the rollout then average to the full-batch mean squared error
    alg = _runner_with_rollout(estimator_lr=0.0).alg
    history = alg.storage.observations["proprio_history"].flatten(0, 1)
    with torch.no_grad():
        velocity_mse = (alg.actor.estimate_velocity(history) - alg.velocity_targets.flatten(0, 1)).pow(2).mean()
        return_mse = (alg.return_estimator(history) - alg.return_targets.flatten(0, 1)).pow(2).mean()
    losses = alg.update_estimators()
    assert losses["velocity_estimator"] == pytest.approx(velocity_mse.item(), rel=1e-4)
    assert losses["return_estimator"] == pytest.approx(return_mse.item(), rel=1e-4)


def test_bf16_update_keeps_output_layers_in_float32():
    # under bf16 autocast the hidden layers run in bf16, the action mean / value / return layers in float32
    alg = _runner_with_rollout(precision="bf16").alg
    obs = alg.storage.observations.flatten(0, 1)[:64]
    with torch.no_grad():
        exact = alg.actor(obs), alg.critic(obs), alg.return_estimator(obs["proprio_history"])
        with torch.autocast("cpu", dtype=torch.bfloat16):
            mixed = (alg.actor(obs), alg.critic(obs), alg.return_estimator.forward_fp32_head(obs["proprio_history"]),
                     alg.actor.estimate_velocity(obs["proprio_history"]))
            bf16_mean = alg.actor.core(obs["proprio"], obs["proprio_history"], obs["heightmap"])
    assert bf16_mean.dtype == torch.bfloat16  # what plain autocast would give the distribution
    assert all(t.dtype == torch.float32 for t in mixed)
    for a, b in zip(exact, mixed):
        torch.testing.assert_close(b, a, rtol=0.05, atol=0.05)
