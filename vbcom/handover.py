"""Handover training: a frozen partner policy drives random stretches of the learner's episodes.

Not in the paper. At play time VB-Com hands a robot from one policy to the other mid-stride, most often
at a feature, and each policy was trained only on the states it reaches itself; the evaluation measured a
fall within 1 s 1.5-1.7x as likely after a switch as after any step (docs/training_log.md, twentieth
session). Here the other policy of the pair (train.handover.partner) takes over random stretches of the
learner's episodes, so that the learner learns to take over from the partner's states:

- `HandoverSchedule`: which env the partner drives, a two-state Markov chain per env (partner stretches
  geometric with mean `mean_partner_steps`, learner stretches with the mean that makes the partner's share
  of the steps `partner_share`), redrawn from that share at every episode start;
- `HandoverPartner`: the partner's checkpoint (deterministic actions, as at play time) with its schedule;
- `learner_advantages`: the partner's steps get advantage 0 (no policy gradient), the learner's are
  normalised among themselves;
- `partner_free_windows`: the steps whose return window [t, t + T] (cut at an episode end) holds no partner
  step, the only ones the return estimator learns from (it estimates the learner's own return).
The critic and the velocity estimator learn from every step.
"""
from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from vbcom.config import check_handover_rates
from vbcom.networks import HEIGHTMAP, HISTORY, PROPRIO


class HandoverSchedule:
    """Per-env owner of the next action: True where the partner drives."""

    def __init__(self, num_envs: int, partner_share: float, mean_partner_steps: int, device="cpu"):
        check_handover_rates(partner_share, mean_partner_steps)
        self.share = float(partner_share)
        self.to_learner = 1.0 / float(mean_partner_steps)
        self.to_partner = self.to_learner * self.share / (1.0 - self.share)
        self.partner = torch.rand(num_envs, device=device) < self.share

    def advance(self, dones: torch.Tensor) -> None:
        """After an env step: each stretch ends with its probability; envs that were reset draw a new owner."""
        u = torch.rand(self.partner.shape, device=self.partner.device)
        flip = torch.where(self.partner, u < self.to_learner, u < self.to_partner)
        self.partner ^= flip
        reset = dones.view(-1).bool()
        if reset.any():
            fresh = torch.rand(self.partner.shape, device=self.partner.device) < self.share
            self.partner = torch.where(reset, fresh, self.partner)


def check_partner(path: str | Path, robot: str, env_heightmap: bool) -> dict:
    """Refuse a partner file that is no checkpoint, of another robot, or that reads a heightmap the env does
    not compute (`env_heightmap`: env.heightmap_enabled; train.py calls this before any work); returns the
    checkpoint."""
    from vbcom.checkpoint import CheckpointMismatchError, load_checkpoint

    try:
        ckpt = load_checkpoint(path)
    except ValueError as err:
        raise ValueError(f"train.handover.partner: {err}") from None
    found = ckpt["meta"]
    if found.get("robot") != robot:
        raise CheckpointMismatchError(f"train.handover.partner {path} is a {found.get('robot')} policy; this run "
                                      f"trains {robot}")
    if not env_heightmap and found.get("obs_dims", {}).get("heightmap", 0) > 0:
        raise CheckpointMismatchError(f"train.handover.partner {path} is a {found.get('policy_type')} policy that "
                                      "reads a heightmap, which this env does not compute; add --set "
                                      "env.heightmap_enabled=true (a blind learner ignores it) or give a blind partner")
    return ckpt


class HandoverPartner:
    """The partner policy of train.handover and its schedule."""

    def __init__(self, path: str | Path, robot: str, obs: TensorDict, partner_share: float, mean_partner_steps: int,
                 device="cpu"):
        from vbcom.checkpoint import load_policy

        check_partner(path, robot, HEIGHTMAP in obs.keys())
        self.policy = load_policy(path, device)
        dims = self.policy.obs_dims
        found = {"proprio": obs[PROPRIO].shape[-1], "proprio_history": obs[HISTORY].shape[-1],
                 "heightmap": obs[HEIGHTMAP].shape[-1] if dims.heightmap > 0 else 0}
        wanted = {"proprio": dims.proprio, "proprio_history": dims.proprio_history, "heightmap": dims.heightmap}
        if found != wanted:
            raise ValueError(f"train.handover.partner {path} was trained on observations {wanted}; this env gives {found}")
        self.schedule = HandoverSchedule(obs[PROPRIO].shape[0], partner_share, mean_partner_steps, device)

    @classmethod
    def from_runner_cfg(cls, cfg: dict, obs: TensorDict, device: str) -> "HandoverPartner | None":
        """The partner that the runner's dict (vbcom.runner, `cfg["vbcom"]["handover"]`) names; None when off."""
        handover = cfg["vbcom"].get("handover")
        if handover is None or not handover.enabled:
            return None
        return cls(handover.partner, cfg["vbcom"]["robot"], obs, handover.partner_share, handover.mean_partner_steps,
                   device)

    @torch.no_grad()
    def drive(self, obs: TensorDict, learner_actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(the actions the env executes, the mask of the envs the partner drove)."""
        mask = self.schedule.partner.clone()
        if not mask.any():
            return learner_actions, mask
        actions = self.policy.act(obs).to(learner_actions.dtype)
        return torch.where(mask.unsqueeze(-1), actions, learner_actions), mask


def learner_advantages(returns: torch.Tensor, values: torch.Tensor, partner: torch.Tensor) -> torch.Tensor:
    """GAE advantages (returns - values) normalised over the learner's steps; 0 on the partner's (`partner`,
    the rollout's (L, N) mask; returns and values (L, N, 1) as rsl-rl's storage holds them)."""
    advantages = returns - values
    mask = partner.view(advantages.shape)
    own = advantages[~mask]
    if own.numel() > 1:
        advantages = (advantages - own.mean()) / (own.std() + 1e-8)
    return advantages.masked_fill(mask, 0.0)


def partner_free_windows(partner: torch.Tensor, dones: torch.Tensor, horizon: int) -> torch.Tensor:
    """(L, N) True where no partner step lies in [t, t + horizon] before the episode ends (a done at step n
    ends the window after n, as the return targets do). Steps within `horizon` of the end count the steps
    given only."""
    free = torch.empty_like(partner)
    far = horizon + 1
    dist = torch.full(partner.shape[1:], far, dtype=torch.long, device=partner.device)  # to the next partner step
    for t in range(partner.shape[0] - 1, -1, -1):
        dist = torch.where(partner[t], 0, torch.where(dones[t].bool(), far, (dist + 1).clamp(max=far)))
        free[t] = dist > horizon
    return free
