"""A blind run started from a perceptive policy (train.py --policy blind --init-from VISION.pt): on flat ground
the blind actor must act exactly as the perceptive one it came from."""
from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from vbcom.blind_init import flat_heightmap_value, fold_into_blind
from vbcom.checkpoint import CheckpointMismatchError, check_init_source, load_checkpoint
from vbcom.networks import ActorCore, ObsDims, VBComActor

DIMS = ObsDims(proprio=7, proprio_history=21, heightmap=12, critic=30, num_actions=4)
POLICY = {"terrain_encoder_dims": [10, 6], "activation": "elu", "actor_hidden_dims": [16, 8],
          "velocity_estimator_dims": [8]}


def _actor(uses_heightmap: bool, obs_normalization: bool) -> VBComActor:
    core = ActorCore(DIMS, POLICY["actor_hidden_dims"], POLICY["velocity_estimator_dims"],
                     POLICY["terrain_encoder_dims"], uses_heightmap, "elu", obs_normalization)
    return VBComActor(core, DIMS.num_actions, init_noise_std=0.4)


def _config(obs_normalization: bool, base_height=0.7, scale=1.0, clip=2.0) -> dict:
    return {"policy": {**POLICY, "obs_normalization": obs_normalization},
            "robot": {"base_height_target": base_height},
            "env": {"observations": {"clip_heights": clip, "scales": {"heights": scale}}}}


@pytest.mark.parametrize("base_height, scale, clip, expected", [(0.728, 1.0, 2.0, -0.728), (0.7, 5.0, 2.0, -2.0),
                                                                 (1.0, 0.5, 2.0, -0.5)])
def test_flat_heightmap_is_minus_the_base_height_scaled_and_clipped(base_height, scale, clip, expected):
    assert flat_heightmap_value(_config(False, base_height, scale, clip)) == pytest.approx(expected)


@pytest.mark.parametrize("obs_normalization", [False, True])
def test_folded_blind_actor_acts_as_the_vision_actor_on_flat_ground(obs_normalization):
    torch.manual_seed(0)
    vision = _actor(True, obs_normalization)
    if obs_normalization:  # non-trivial statistics, so a normaliser left out of the fold would show
        vision.core.heightmap_normalizer.train()
        vision.core.heightmap_normalizer(torch.randn(64, DIMS.heightmap) * 0.3 - 0.6)
        vision.core.proprio_normalizer.train()
        vision.core.proprio_normalizer(torch.randn(64, DIMS.proprio) * 2.0 + 1.0)
    vision.eval()
    ckpt = {"actor_state_dict": vision.state_dict(), "config": _config(obs_normalization),
            "meta": {"obs_dims": DIMS.as_dict()}}
    blind = _actor(False, obs_normalization)
    blind.load_state_dict(fold_into_blind(ckpt), strict=True)
    blind.eval()
    n = 32
    proprio, history = torch.randn(n, DIMS.proprio), torch.randn(n, DIMS.proprio_history)
    flat = torch.full((n, DIMS.heightmap), -0.7)  # -base_height_target x scale 1
    with torch.no_grad():
        want = vision(TensorDict({"proprio": proprio, "proprio_history": history, "heightmap": flat}, batch_size=[n]))
        got = blind(TensorDict({"proprio": proprio, "proprio_history": history}, batch_size=[n]))
        # on another map the vision actor acts differently: the test can tell the latent apart
        rough = vision(TensorDict({"proprio": proprio, "proprio_history": history,
                                   "heightmap": flat + torch.rand(n, DIMS.heightmap)}, batch_size=[n]))
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    assert (rough - want).abs().max() > 1e-3
    assert torch.equal(blind.distribution.std_param, vision.distribution.std_param)


def test_blind_run_accepts_perceptive_sources_and_nothing_else():
    for source in ("vision", "noisy", "blind"):
        check_init_source({"meta": {"robot": "g1", "policy_type": source}}, "g1", "blind")
    with pytest.raises(CheckpointMismatchError, match=r"policy type 'blind', expected one of \['noisy', 'vision'\]"):
        check_init_source({"meta": {"robot": "g1", "policy_type": "blind"}}, "g1", "noisy")


def test_runner_init_from_a_vision_run_folds_and_records_it(tmp_path):
    from test_training import assert_critic_and_return_estimator_copied, make_runner

    vision = make_runner(log_dir=tmp_path / "v")
    vision.learn(1)
    ckpt_path = vision.last_checkpoint()
    blind = make_runner(policy="blind", log_dir=tmp_path / "b", seed=1)
    src = blind.init_from(ckpt_path)
    assert src["policy_type"] == "vision" and src["folded_flat_heightmap"] == pytest.approx(-0.728)  # g1.yaml
    assert blind.current_learning_iteration == 0
    source = load_checkpoint(ckpt_path)
    assert_critic_and_return_estimator_copied(blind, source)  # the same observations: copied as they are
    obs = blind.env.get_observations()
    n = obs.batch_size[0]
    seen = TensorDict({"proprio": obs["proprio"], "proprio_history": obs["proprio_history"],
                       "heightmap": torch.full((n, source["meta"]["obs_dims"]["heightmap"]), -0.728)}, batch_size=[n])
    with torch.no_grad():
        want = vision.alg.actor(seen)
        got = blind.alg.actor(obs)
    torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-4)
    # a resumed run keeps naming its source weights (the model card's "initialised from" and its reproduce command)
    blind.learn(1)
    resumed = make_runner(policy="blind", log_dir=tmp_path / "r", seed=2)
    resumed.load(blind.last_checkpoint())
    resumed.learn(1)
    assert load_checkpoint(resumed.last_checkpoint())["meta"]["init_from"] == src
