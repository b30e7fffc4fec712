"""A vision run started from a blind policy (train.py --policy vision --init-from BLIND.pt): the new perceptive
actor must act exactly as the blind one on every heightmap, and still be able to learn to read the map."""
from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from test_source_weights import git_blob
from vbcom.checkpoint import check_init_source, load_checkpoint
from vbcom.networks import ActorCore, ObsDims, VBComActor
from vbcom.vision_init import unfold_into_vision

DIMS = ObsDims(proprio=7, proprio_history=21, heightmap=12, critic=30, num_actions=4)


def _actor(uses_heightmap: bool, obs_normalization: bool = True) -> VBComActor:
    core = ActorCore(DIMS, [16, 8], [8], [10, 6], uses_heightmap, "elu", obs_normalization)
    return VBComActor(core, DIMS.num_actions, init_noise_std=0.4)


def _obs(n: int, heightmap: torch.Tensor | None = None) -> TensorDict:
    torch.manual_seed(1)  # the same proprioception on every call, so both actors see one state
    data = {"proprio": torch.randn(n, DIMS.proprio), "proprio_history": torch.randn(n, DIMS.proprio_history)}
    if heightmap is not None:
        data["heightmap"] = heightmap
    return TensorDict(data, batch_size=[n])


def test_unfolded_vision_actor_acts_as_the_blind_actor_on_any_map_and_can_learn_the_map():
    torch.manual_seed(0)
    blind = _actor(False)
    blind.core.proprio_normalizer.train()  # non-trivial statistics, so a normaliser left out would show
    blind.core.proprio_normalizer(torch.randn(64, DIMS.proprio) * 2.0 + 1.0)
    blind.eval()
    vision = _actor(True)
    ckpt = {"actor_state_dict": blind.state_dict(), "meta": {"policy_type": "blind"}}
    vision.load_state_dict(unfold_into_vision(ckpt, vision.state_dict()), strict=True)
    vision.eval()
    n = 16
    with torch.no_grad():
        want = blind(_obs(n))
        for heightmap in (torch.zeros(n, DIMS.heightmap), torch.rand(n, DIMS.heightmap) * 2 - 1):
            torch.testing.assert_close(vision(_obs(n, heightmap)), want, rtol=1e-5, atol=1e-5)
    assert torch.equal(vision.distribution.std_param, blind.distribution.std_param)
    # the map's weights are zero but their gradient is not: PPO can teach the actor to read the map
    first = vision.core.mlp[0]  # rsl-rl MLP: a Sequential, the first Linear first
    vision(_obs(n, torch.rand(n, DIMS.heightmap))).sum().backward()
    map_columns = slice(first.weight.shape[1] - 6, None)  # the latent (6) is the last block of the input
    assert torch.count_nonzero(first.weight[:, map_columns]) == 0
    assert first.weight.grad[:, map_columns].abs().max() > 0


def test_unfold_refuses_a_perceptive_source():
    vision = _actor(True)
    ckpt = {"actor_state_dict": vision.state_dict(), "meta": {"policy_type": "vision"}}
    with pytest.raises(ValueError, match="policy type 'vision' already has a terrain encoder"):
        unfold_into_vision(ckpt, vision.state_dict())


def test_vision_run_accepts_a_blind_source():
    for source in ("vision", "noisy", "blind"):
        check_init_source({"meta": {"robot": "g1", "policy_type": source}}, "g1", "vision")


def test_runner_init_from_a_blind_run_unfolds_and_records_it(tmp_path):
    from test_training import assert_critic_and_return_estimator_copied, make_runner

    blind = make_runner(policy="blind", log_dir=tmp_path / "b")
    blind.learn(1)
    ckpt_path = blind.last_checkpoint()
    vision = make_runner(log_dir=tmp_path / "v", seed=1)
    src = vision.init_from(ckpt_path)
    assert src == {"path": str(ckpt_path), "policy_type": "blind", "iterations": 1, "blob": git_blob(ckpt_path)}
    assert vision.current_learning_iteration == 0
    source = load_checkpoint(ckpt_path)
    assert_critic_and_return_estimator_copied(vision, source)  # the same observations: copied as they are
    obs = vision.env.get_observations()
    with torch.no_grad():
        got = vision.alg.actor(obs)
        want = blind.alg.actor(TensorDict({"proprio": obs["proprio"], "proprio_history": obs["proprio_history"]},
                                          batch_size=obs.batch_size))
    torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-4)
    vision.learn(1)  # and it trains on from there
    assert load_checkpoint(vision.last_checkpoint())["meta"]["init_from"] == src
