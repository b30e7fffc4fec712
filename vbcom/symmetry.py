"""Mirror-symmetry augmentation for VB-Com's PPO (rsl-rl-lib 5.x's `symmetry_cfg`).

rsl-rl calls the augmentation function as `f(env=, obs=TensorDict | None, actions=Tensor | None)` and
expects the originals followed by their mirror images, concatenated along the batch (num_aug = 2).
`MirrorAugmentation` is that function, built once at start-up from the env's maps
(`envs.observation_mirror.ObservationMirror.from_env`, which checks every map), plus the one entry VBComPPO
adds to the stored observations: `velocity_estimate`, the rollout-time base-velocity estimate fed to the
actor in the update, mirrored as a linear velocity (y flips).

What is augmented (train.symmetry in cfg/train/base.yaml):
- use_data_augmentation: PPO's minibatches (actor and critic losses) get the mirrored rows; rsl-rl repeats
  the old log-probabilities, values, advantages and returns for them (a symmetric task: the mirrored
  action in the mirrored state is as good and as likely). With `augment_estimators`, the velocity estimator
  also regresses mirror(v) from mirror(history) and the return estimator the same return (the reward is
  mirror-invariant), so the estimate fed to the policy is (close to) mirror-equivariant, as the policy's
  augmented samples assume. The observation normalisers keep learning from the collected data only.
- use_mirror_loss: rsl-rl's MSE between pi(mirror(o)) and mirror(pi(o)) on the action means, times
  mirror_loss_coeff.
"""
from __future__ import annotations

import torch
from tensordict import TensorDict

from envs.observation_mirror import VECTOR_SIGN, MirrorMap, ObservationMirror
from vbcom.networks import HISTORY, VELOCITY_DIM, VELOCITY_ESTIMATE


class MirrorAugmentation:
    """rsl-rl's data augmentation function for the VB-Com observation groups (see module docstring)."""

    def __init__(self, mirror: ObservationMirror):
        self.velocity = MirrorMap.of(range(VELOCITY_DIM), VECTOR_SIGN)
        self.mirror = mirror.with_group(VELOCITY_ESTIMATE, self.velocity, VELOCITY_DIM)

    @classmethod
    def from_env(cls, env) -> "MirrorAugmentation":
        return cls(ObservationMirror.from_env(env))

    def __call__(self, env=None, obs: TensorDict | None = None, actions: torch.Tensor | None = None):
        obs_out = None if obs is None else torch.cat([obs, self.mirror.mirror_obs(obs)], dim=0)
        actions_out = None if actions is None else torch.cat([actions, self.mirror.mirror_actions(actions)], dim=0)
        return obs_out, actions_out

    def velocity_batch(self, history: torch.Tensor, velocity_targets: torch.Tensor):
        """A velocity-estimator minibatch and its mirror image: (history, v) -> (2n history, 2n v)."""
        return (torch.cat([history, self.mirror.mirror_group(HISTORY, history)]),
                torch.cat([velocity_targets, self.velocity.apply(velocity_targets)]))

    def return_batch(self, history: torch.Tensor, return_targets: torch.Tensor):
        """A return-estimator minibatch and its mirror image: the reward is mirror-invariant, so the
        mirrored history keeps its return: (history, G) -> (2n history, 2n G)."""
        return (torch.cat([history, self.mirror.mirror_group(HISTORY, history)]),
                torch.cat([return_targets, return_targets]))


def symmetry_cfg(cfg, env) -> dict | None:
    """rsl-rl's `symmetry_cfg` for a `vbcom.config.SymmetryCfg`, or None when symmetry is off.

    Builds (and so checks) the maps of `env` now, at start-up."""
    if not cfg.enabled:
        return None
    return {
        "env": env,
        "data_augmentation_func": MirrorAugmentation.from_env(env),
        "use_data_augmentation": cfg.use_data_augmentation,
        "use_mirror_loss": cfg.use_mirror_loss,
        "mirror_loss_coeff": cfg.mirror_loss_coeff,
    }
