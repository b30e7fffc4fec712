"""A blind policy started from a perceptive policy's weights (`train.py --policy blind --init-from VISION.pt`).

Why: trained from scratch on 2 CPU cores the G1 blind policy learnt to stand and then to shuffle (0.14 % of
the goals at TL 0 after 4,400 iterations), while the vision policy learnt to walk. A perceptive actor's
first layer reads [proprio, velocity estimate, terrain latent z]. On flat ground, with the base at its
target height, every heightmap cell holds the same value, so z is a constant z_flat and

    W [p; v; z_flat] + b = W_pv [p; v] + (b + W_z z_flat).

A blind actor with first-layer weights W_pv and bias b + W_z z_flat therefore acts exactly as the perceptive
actor does on flat ground: it starts walking, and PPO then teaches it what it cannot see. The velocity
estimator, the later layers, the action noise, the critic (the same privileged observations) and the
return estimator (the same proprioceptive history) are copied as they are.
"""
from __future__ import annotations

import torch

from vbcom.networks import TerrainEncoder, _normalizer

ENCODER = "core.terrain_encoder."
HEIGHTMAP_NORMALIZER = "core.heightmap_normalizer."
FIRST_LAYER = "core.mlp.0."
FOLD_KEY = "folded_flat_heightmap"  # in meta["init_from"] of a run started by a fold: the flat map's value


def fold_note(init_from: dict) -> str:
    """'; its terrain latent of flat ground (...) folded into the first layer' for the meta["init_from"] of
    a folded start (console and model card), '' for any other start."""
    if FOLD_KEY not in init_from:
        return ""
    return (f"; its terrain latent of flat ground (every heightmap cell {init_from[FOLD_KEY]:.3f} m) folded "
            "into the first layer")


def flat_heightmap_value(config: dict) -> float:
    """Every heightmap cell on flat ground under a base at the robot's target height, as the observation
    sees it: (terrain height 0 - base height) x the heights scale, clipped to +-clip_heights."""
    obs = config["env"]["observations"]
    clip = float(obs["clip_heights"])
    value = -float(config["robot"]["base_height_target"]) * float(obs["scales"]["heights"])
    return max(-clip, min(clip, value))


def flat_terrain_latent(actor_state: dict, config: dict, heightmap_dim: int) -> torch.Tensor:
    """The terrain latent z_flat that the perceptive actor of `actor_state` (its config `config`) computes
    from the flat-ground heightmap (flat_heightmap_value in every one of its `heightmap_dim` cells)."""
    policy = config["policy"]
    encoder = TerrainEncoder(heightmap_dim, list(policy["terrain_encoder_dims"]), policy["activation"])
    normalizer = _normalizer(heightmap_dim, bool(policy["obs_normalization"]))
    for module, prefix in ((encoder, ENCODER), (normalizer, HEIGHTMAP_NORMALIZER)):
        module.load_state_dict({k[len(prefix):]: v for k, v in actor_state.items() if k.startswith(prefix)})
    encoder.eval()
    normalizer.eval()
    flat = torch.full((1, heightmap_dim), flat_heightmap_value(config), dtype=torch.float32)
    with torch.no_grad():
        return encoder(normalizer(flat.to(next(encoder.parameters()).device)))[0]


def fold_into_blind(ckpt: dict) -> dict:
    """The actor state of a blind policy made from the perceptive checkpoint `ckpt` (module docstring): the
    terrain encoder and heightmap normaliser dropped, the flat-ground latent folded into the first layer's
    bias. The terrain latent is the last block of the first layer's input (vbcom.networks.ActorCore.latent:
    [proprio, velocity, terrain latent]). The other networks of `ckpt` are already the blind policy's shapes."""
    state = {k: v.float() if v.is_floating_point() else v for k, v in ckpt["actor_state_dict"].items()}
    heightmap_dim = int(ckpt["meta"]["obs_dims"]["heightmap"])
    z = flat_terrain_latent(state, ckpt["config"], heightmap_dim).to(state[FIRST_LAYER + "weight"].device)
    weight, bias = state[FIRST_LAYER + "weight"], state[FIRST_LAYER + "bias"]
    blind_inputs = weight.shape[1] - z.numel()
    blind = {k: v.clone() for k, v in state.items() if not k.startswith((ENCODER, HEIGHTMAP_NORMALIZER))}
    blind[FIRST_LAYER + "weight"] = weight[:, :blind_inputs].clone()
    blind[FIRST_LAYER + "bias"] = bias + weight[:, blind_inputs:] @ z
    return blind
