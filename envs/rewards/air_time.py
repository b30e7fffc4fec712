"""`FeetAirTime`: per-foot air-time bookkeeping for the feet_air_time reward (legged_gym's logic).

Each policy step: add dt to every foot's air time, flag the feet that touch down now after being airborne
(`first_contact`), hand the air time *including* this step to the reward, then zero the timers of the feet
on the ground. Unlike legged_gym there is no "contact or last contact" filter: that works around PhysX's
unreliable foot contacts, whereas MuJoCo's contact sensors are exact, and the filter would under-count
every flight by one step.
"""
from __future__ import annotations

import torch


def feet_in_contact(feet_contact_forces: torch.Tensor, threshold: float) -> torch.Tensor:
    """(N, 2, 3) world-frame forces -> (N, 2) bool: vertical force above `threshold` newtons."""
    return feet_contact_forces[..., 2] > threshold


class FeetAirTime:
    """Air-time timers for N robots x 2 feet; `update` once per policy step, `reset` on episode resets."""

    def __init__(self, num_envs: int, dt: float, device: torch.device | str = "cpu"):
        if num_envs <= 0:
            raise ValueError(f"FeetAirTime needs num_envs > 0, got {num_envs}")
        if dt <= 0.0:
            raise ValueError(f"FeetAirTime needs dt > 0 (the policy step in s), got {dt}")
        self.dt = float(dt)
        self.air_time = torch.zeros(num_envs, 2, device=device)
        # a freshly reset robot stands on its feet, so a landing needs a lift-off first
        self.last_contact = torch.ones(num_envs, 2, dtype=torch.bool, device=device)

    def update(self, contact: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """contact (N, 2) bool -> (air time incl. this step (N, 2) s, first_contact (N, 2) bool)."""
        if contact.shape != self.air_time.shape or contact.dtype != torch.bool:
            raise ValueError(
                f"FeetAirTime.update expects a bool tensor of shape {tuple(self.air_time.shape)}, "
                f"got {contact.dtype} {tuple(contact.shape)}")
        self.air_time += self.dt
        first_contact = contact & ~self.last_contact
        air_time = self.air_time.clone()
        self.air_time *= ~contact
        self.last_contact = contact.clone()
        return air_time, first_contact

    def reset(self, env_ids: torch.Tensor) -> None:
        """Zero the timers of `env_ids` and mark their feet as grounded (they restart standing)."""
        self.air_time[env_ids] = 0.0
        self.last_contact[env_ids] = True
