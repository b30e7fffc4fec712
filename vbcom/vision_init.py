"""A perceptive policy started from a blind policy's weights (`train.py --policy vision --init-from BLIND.pt`).

Why: on 2 CPU cores the G1 blind policy trained with the feet_edge term became the better walker of the
pair (more goals than the vision policy even with perfect perception; docs/training_log.md, 2026-12-19),
while VB-Com can only be as good as the policy it switches to. A vision policy that starts as that blind
policy begins where it walks best and has only to learn what the heightmap adds.

How: the perceptive actor's first layer reads [proprio, velocity estimate, terrain latent z]
(vbcom.networks.ActorCore.latent), the blind actor's [proprio, velocity estimate]. The blind first layer is
widened by zero columns for z,

    [W_pv, 0] [p; v; z] + b = W_pv [p; v] + b,

so the new actor acts exactly as the blind one on every heightmap; PPO's gradient on the zero columns
(delta z^T) is not zero, so it learns to read the map, and the terrain encoder with it once those columns
grow. The encoder and heightmap normaliser are the new run's own fresh ones. The velocity estimator, the
later layers, the action noise, the critic (the same privileged observations) and the return estimator
(the same proprioceptive history) are copied as they are. The reverse conversion is vbcom.blind_init.
"""
from __future__ import annotations

import torch

from vbcom.blind_init import ENCODER, FIRST_LAYER, HEIGHTMAP_NORMALIZER


def unfold_into_vision(ckpt: dict, fresh_actor_state: dict) -> dict:
    """The actor state of a perceptive policy made from the blind checkpoint `ckpt` (module docstring).
    `fresh_actor_state` is the new run's own actor state: its terrain encoder and heightmap normaliser are
    kept, and it fixes the first layer's width."""
    blind = {k: v.float() if v.is_floating_point() else v for k, v in ckpt["actor_state_dict"].items()}
    extra = sorted(k for k in blind if k.startswith((ENCODER, HEIGHTMAP_NORMALIZER)))
    if extra:
        raise ValueError(f"checkpoint of policy type {ckpt['meta'].get('policy_type')!r} already has a terrain "
                         f"encoder ({extra[0]}, ...); only a blind actor is unfolded")
    fresh_weight = fresh_actor_state[FIRST_LAYER + "weight"]
    weight = blind[FIRST_LAYER + "weight"]
    latent_dim = fresh_weight.shape[1] - weight.shape[1]
    if weight.shape[0] != fresh_weight.shape[0] or latent_dim <= 0:
        raise ValueError(f"the blind first layer {tuple(weight.shape)} does not fit the perceptive one "
                         f"{tuple(fresh_weight.shape)}: expected the same width and fewer inputs")
    vision = {k: v.clone() for k, v in fresh_actor_state.items() if k.startswith((ENCODER, HEIGHTMAP_NORMALIZER))}
    vision.update({k: v.clone() for k, v in blind.items()})
    zeros = torch.zeros(weight.shape[0], latent_dim, dtype=weight.dtype, device=weight.device)
    vision[FIRST_LAYER + "weight"] = torch.cat([weight, zeros], dim=1)
    missing = sorted(set(fresh_actor_state) - set(vision))
    if missing:
        raise ValueError(f"the blind checkpoint lacks actor weights the perceptive actor needs: {missing[:3]}")
    return vision
