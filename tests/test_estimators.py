"""Velocity and return estimators: they learn on a fixed batch, and stay separate from the policy gradient."""
from __future__ import annotations

import copy

import pytest
import torch

from fake_env import FakeParkourEnv
from rsl_rl.algorithms import PPO
from vbcom.config import PolicyCfg, TrainCfg, learning_dict
from vbcom.networks import VELOCITY_ESTIMATE
from vbcom.ppo import resolve_update_threads, torch_threads
from vbcom.runner import VBComRunner

SMALL = dict(actor_hidden_dims=[64, 64], critic_hidden_dims=[64, 64], terrain_encoder_dims=[32, 16],
             velocity_estimator_dims=[64, 32], return_estimator_dims=[64, 64])


def _runner_with_rollout(policy_type="vision", precision="float32", seed=0, estimator_lr=1e-3) -> VBComRunner:
    torch.manual_seed(seed)
    env = FakeParkourEnv(num_envs=32, seed=seed)
    train = TrainCfg(num_steps_per_env=16, precision=precision)
    train.estimators.velocity_learning_rate = estimator_lr
    train.estimators.return_learning_rate = estimator_lr
    train.estimators.switch_period = 5  # carried windows: steps 0..10 of the 16-step rollout are complete
    resolved = learning_dict(train, PolicyCfg(type=policy_type, **SMALL), robot="fake", num_envs=32)
    runner = VBComRunner(env, resolved, log_dir=None)
    _collect(runner.alg, env, train.num_steps_per_env)
    return runner


def _collect(alg, env, steps: int) -> None:
    """One rollout of `steps` steps into the algorithm's storage, then its returns (the runner's loop)."""
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(steps):
            obs, rew, dones, extras = env.step(alg.act(obs))
            alg.process_env_step(obs, rew, dones, extras)
        alg.compute_returns(obs)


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
        return_history, return_targets = alg.return_batch()
        assert return_history.shape[0] == 11 * 32
        return_mse = (alg.return_estimator(return_history) - return_targets).pow(2).mean()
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


# --- the rollout's velocity estimate, reused by the PPO update ------------------------------------------
def test_stored_velocity_estimates_are_the_estimator_on_the_stored_history():
    alg = _runner_with_rollout().alg
    history = alg.storage.observations["proprio_history"]
    with torch.no_grad():
        recomputed = alg.actor.core.velocity_estimator(history.flatten(0, 1)).view_as(alg.velocity_estimates)
    torch.testing.assert_close(alg.velocity_estimates, recomputed, rtol=1e-6, atol=1e-6)
    assert alg.velocity_estimates.abs().sum() > 0  # one per step and env, not the zero initial buffer


def test_actor_uses_a_given_velocity_estimate_instead_of_recomputing_it():
    alg = _runner_with_rollout().alg
    obs = alg.storage.observations[0]
    with torch.no_grad():
        own = alg.actor(obs)
        velocity = alg.actor.core.velocity_estimator(obs["proprio_history"])
        given_same = alg.actor(obs.copy().set(VELOCITY_ESTIMATE, velocity))
        given_other = alg.actor(obs.copy().set(VELOCITY_ESTIMATE, velocity + 1.0))
    torch.testing.assert_close(given_same, own, rtol=0, atol=0)
    assert (given_other - own).abs().max() > 1e-3


def test_update_sees_the_behaviour_policy_although_the_estimator_moved():
    # after the estimator epochs the recomputed estimate differs; with the stored one the actor's
    # log-probabilities of the stored actions are still those of the rollout (PPO ratio 1)
    alg = _runner_with_rollout(estimator_lr=1e-2).alg
    alg.update_estimators()
    st = alg.storage
    obs = st.observations.flatten(0, 1)
    actions, old_log_prob = st.actions.flatten(0, 1), st.actions_log_prob.flatten(0, 1).squeeze(-1)
    with torch.no_grad():
        alg.actor(obs.copy().set(VELOCITY_ESTIMATE, alg.velocity_estimates.flatten(0, 1)), stochastic_output=True)
        with_stored = alg.actor.get_output_log_prob(actions)
        alg.actor(obs, stochastic_output=True)
        recomputed = alg.actor.get_output_log_prob(actions)
    torch.testing.assert_close(with_stored, old_log_prob, rtol=1e-5, atol=1e-4)
    assert (recomputed - old_log_prob).abs().max() > 1e-3


def test_update_feeds_the_stored_estimates_and_leaves_the_storage_groups_unchanged():
    alg = _runner_with_rollout().alg
    seen = []
    forward = alg.actor.forward

    def recording_forward(obs, *args, **kwargs):
        seen.append((VELOCITY_ESTIMATE in obs.keys(), "proprio_history" in obs.keys()))
        return forward(obs, *args, **kwargs)

    alg.actor.forward = recording_forward
    groups = set(alg.storage.observations.keys())
    alg.update()
    num_updates = alg.num_learning_epochs * alg.num_mini_batches
    assert seen == [(True, False)] * num_updates  # the stored estimate, not the 690-wide history
    assert set(alg.storage.observations.keys()) == groups == {"proprio", "proprio_history", "heightmap", "critic"}


def test_update_moves_every_normaliser_by_the_rollout():
    torch.manual_seed(0)
    env = FakeParkourEnv(num_envs=16)
    train = TrainCfg(num_steps_per_env=4)
    policy = PolicyCfg(obs_normalization=True, **SMALL)
    alg = VBComRunner(env, learning_dict(train, policy, robot="fake", num_envs=16), log_dir=None).alg
    _collect(alg, env, 4)
    history = alg.storage.observations["proprio_history"].flatten(0, 1).clone()
    alg.update()
    core = alg.actor.core
    for normalizer in (core.proprio_normalizer, core.heightmap_normalizer, core.velocity_estimator.normalizer,
                       alg.return_estimator.normalizer):
        assert normalizer.count.item() == 4 * 16
    # the estimators' normalisers saw the stored history: its mean is the batch mean
    torch.testing.assert_close(core.velocity_estimator.normalizer.mean, history.mean(0))
    torch.testing.assert_close(alg.return_estimator.normalizer.mean, history.mean(0))


def test_process_env_step_without_act_is_refused():
    runner = _runner_with_rollout()
    alg, env = runner.alg, runner.env
    alg.storage.clear()
    obs, rew, dones, extras = env.step(torch.zeros(env.num_envs, env.num_actions))
    with pytest.raises(RuntimeError, match="without a preceding act"):
        alg.process_env_step(obs, rew, dones, extras)


# --- torch threads: all cores for the update, the env's setting for collection ---------------------------
@pytest.fixture
def restore_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def test_update_runs_on_update_threads_and_restores_the_collection_setting(restore_threads):
    torch.manual_seed(0)
    env = FakeParkourEnv(num_envs=16)
    train = TrainCfg(num_steps_per_env=4, update_threads=3)
    runner = VBComRunner(env, learning_dict(train, PolicyCfg(**SMALL), robot="fake", num_envs=16), log_dir=None)
    alg = runner.alg
    during = []
    estimators = alg.update_estimators
    alg.update_estimators = lambda: (during.append(torch.get_num_threads()), estimators())[1]
    torch.set_num_threads(1)  # what the env sets for collection
    _collect(alg, env, 4)
    alg.update()
    assert during == [3]
    assert torch.get_num_threads() == 1


def test_threads_are_restored_when_the_block_fails(restore_threads):
    torch.set_num_threads(1)
    with pytest.raises(ZeroDivisionError):
        with torch_threads(2):
            assert torch.get_num_threads() == 2
            1 / 0
    assert torch.get_num_threads() == 1


def test_update_threads_zero_means_the_process_cores_shared_among_local_processes(monkeypatch):
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: {0, 1, 2, 3, 4, 5})
    monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
    assert resolve_update_threads(0) == 6
    monkeypatch.setenv("LOCAL_WORLD_SIZE", "4")
    assert resolve_update_threads(0) == 1  # 6 cores // 4 processes
    monkeypatch.setenv("LOCAL_WORLD_SIZE", "8")
    assert resolve_update_threads(0) == 1  # never 0
    assert resolve_update_threads(5) == 5
    with pytest.raises(ValueError, match="update_threads"):
        resolve_update_threads(-1)
    with pytest.raises(ValueError, match="train.update_threads: got -2"):
        TrainCfg(update_threads=-2)


def _one_update(epochs: int, mini_batches: int) -> dict:
    runner = _runner_with_rollout()
    alg = runner.alg
    alg.num_learning_epochs, alg.num_mini_batches = epochs, mini_batches
    return alg.update()


def test_update_reports_the_kl_of_its_first_step_as_zero():
    # one epoch of one minibatch: the only KL is measured before any step, against the behaviour policy
    losses = _one_update(epochs=1, mini_batches=1)
    assert losses["kl_mean"] == pytest.approx(0.0, abs=1e-6)
    assert losses["kl_max"] == pytest.approx(0.0, abs=1e-6)


def test_update_reports_the_kl_after_a_step_as_the_mean_and_max_over_minibatches():
    # two epochs of one minibatch: KLs (0, d) with d > 0 after the first step, so max = 2 x mean = d
    losses = _one_update(epochs=2, mini_batches=1)
    assert losses["kl_max"] > 1e-6
    assert losses["kl_mean"] == pytest.approx(losses["kl_max"] / 2, rel=1e-5)
