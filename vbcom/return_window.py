"""`ReturnWindow`: return-estimator targets that span their whole window [t, t + T] across rollouts.

With 24-step rollouts and T = 50 a target computed inside one rollout is cut at the rollout's end: at its
last step the target is G_t alone, at its first step G_t weighs 0.07, so the window a step gets depends on
where it sits in the rollout and T = 23, 50 and 100 give the same targets. This class keeps the last
T + L steps (L = steps per rollout) of every env: the proprioceptive history the estimator reads, the GAE
returns G_n, the rewards and the dones. After each rollout the steps whose window has just become complete
(T later steps exist) get their target, from the pure functions of `vbcom.return_targets` over the
carried steps, and are handed to the estimator update: the L steps that ended T steps before the newest
one. Episode ends still cut a window (a done at step n keeps G_n and drops every later term); a window is
never cut by a rollout boundary. The Monte-Carlo ablation target sums the same complete windows of rewards.

Costs: (T + L) x N x history-width floats (T = 50, L = 24, N = 1024, 690 values: 209 MB in float32), and
the return estimator learns from steps T policy steps (T / L iterations) old; it does not train during the
first ceil(T / L) iterations of a run (or after a resume: the window is not saved in checkpoints), while
no step has a complete window yet. G_n of a carried step is the GAE return computed in its own rollout.
"""
from __future__ import annotations

import torch

from vbcom.handover import partner_free_windows
from vbcom.return_targets import compute_return_targets


class ReturnWindow:
    """Ring buffer of the last T + L steps of N envs; `push` one rollout, `batch` the newly complete targets."""

    def __init__(self, kind: str, horizon: int, steps_per_rollout: int, num_envs: int, history_dim: int,
                 lam: float, gamma: float, device="cpu"):
        if horizon < 0 or steps_per_rollout < 1:
            raise ValueError(f"need T >= 0 and L >= 1 steps per rollout, got T={horizon}, L={steps_per_rollout}")
        self.kind, self.horizon, self.steps = kind, int(horizon), int(steps_per_rollout)
        self.lam, self.gamma = float(lam), float(gamma)
        self.capacity = self.horizon + self.steps
        cap, n = self.capacity, num_envs
        self.history = torch.zeros(cap, n, history_dim, device=device)
        self.returns = torch.zeros(cap, n, device=device)
        self.rewards = torch.zeros(cap, n, device=device)
        self.dones = torch.zeros(cap, n, device=device)
        self.partner = torch.zeros(cap, n, dtype=torch.bool, device=device)  # steps a handover partner drove
        self.count = 0  # steps pushed so far
        self.ready = 0  # steps completed by the last push
        self.targets = torch.zeros(self.steps, n, device=device)
        self.order = torch.zeros(self.steps, dtype=torch.long, device=device)
        self.free = torch.ones(self.steps, n, dtype=torch.bool, device=device)

    def push(self, history: torch.Tensor, returns: torch.Tensor, rewards: torch.Tensor, dones: torch.Tensor,
             partner: torch.Tensor | None = None) -> int:
        """Add one rollout (L, N, ...); returns M, the number of steps whose window [t, t + T] became
        complete with it (M = L once T + L steps were pushed, fewer before). `batch()` hands them out;
        `partner_free()` says which of them hold no step of a handover partner (`partner`, (L, N) bool).

        Safe under torch.inference_mode (the rollout's mode): everything is copied into buffers made at
        construction, so the update can backpropagate through what `batch()` returns."""
        length = returns.shape[0]
        if length != self.steps or history.shape[:2] != returns.shape or rewards.shape != returns.shape \
                or dones.shape != returns.shape:
            raise ValueError(f"a rollout must be ({self.steps}, N) for returns, rewards and dones and (L, N, D) for "
                             f"the history, got {tuple(returns.shape)}, {tuple(rewards.shape)}, {tuple(dones.shape)}, "
                             f"{tuple(history.shape)}")
        device = self.returns.device
        slots = (self.count + torch.arange(length, device=device)) % self.capacity
        self.history[slots] = history
        self.returns[slots] = returns
        self.rewards[slots] = rewards
        self.dones[slots] = dones.float()
        self.partner[slots] = partner.bool() if partner is not None else False
        self.count += length
        held = min(self.count, self.capacity)
        # logical steps 0..held-1 (oldest first); complete now: t <= held - 1 - T; new: the last L of them
        first, end = max(0, held - self.horizon - length), held - self.horizon
        self.ready = max(0, end - first)
        if self.ready == 0:
            return 0
        order = (self.count - held + torch.arange(first, held, device=device)) % self.capacity
        returns_w, rewards_w, dones_w = self.returns[order], self.rewards[order], self.dones[order]
        targets = compute_return_targets(self.kind, returns=returns_w, rewards=rewards_w, dones=dones_w,
                                         last_values=torch.zeros_like(returns_w[0]), horizon=self.horizon,
                                         lam=self.lam, gamma=self.gamma, beyond_rollout="truncate")
        self.targets[: self.ready].copy_(targets[: self.ready])
        self.order[: self.ready].copy_(order[: self.ready])
        if partner is not None:  # handover training (vbcom.handover); otherwise every window stays free
            self.free[: self.ready].copy_(partner_free_windows(self.partner[order], dones_w, self.horizon)[: self.ready])
        return self.ready

    def batch(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(history (M, N, D), targets (M, N)) of the steps completed by the last push (M may be 0)."""
        return self.history[self.order[: self.ready]], self.targets[: self.ready]

    def partner_free(self) -> torch.Tensor:
        """(M, N) bool: the steps of `batch()` whose window holds no partner step (all without handovers)."""
        return self.free[: self.ready]
