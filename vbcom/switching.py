"""The VB-Com switching rule (paper, "Policy Switch") as a small batched, TorchScript-able torch module.

Per step, with the estimated returns G_v (vision) and G_b (blind) of every robot:
- smoothed G_v = mean of the last `window` G_v, this step included (fewer right after a reset);
- G_th = mean of the `window` G_b *before* this step, minus alpha (right after a reset: this step's G_b);
  so the threshold fires when G_b falls more than alpha below its recent average;
- wanted = vision if smoothed G_v > G_b > G_th (without a threshold, alpha None: smoothed G_v > G_b),
  otherwise blind;
- the chosen policy only changes to `wanted` when the last switch is at least `period` steps old (a switch
  at step s holds for steps s .. s+period-1) and the largest joint speed is at most `max_joint_speed`.
  `hold` "both" (default, SPEC) holds every switch; "blind" holds only a switch to blind (the sequence of
  blind actions the paper's period is for), so the composite may leave vision at any step: a collision
  met just after a return to vision is answered at once instead of up to T steps later.
- `confirm` (not in the paper; 1 = the paper's rule): a switch also needs the other policy wanted on
  `confirm` steps in a row, this one included (counted through a hold), so that a stretch of the
  comparison shorter than that does not end a phase; a real drop is answered `confirm - 1` steps later.
  Measured on vision 550 + blind 9,150 (docs/training_log.md, thirty-second session): confirm 3 and 5
  barely cut the switches (the stretches that end a phase mostly last longer) and raised the quick check
  by 1.2 and 1.6 points.
- `return_margin` (not in the paper; 0 = the paper's rule): while blind acts, vision is wanted only if
  smoothed G_v > G_b + return_margin (a hysteresis band: leaving vision still needs only smoothed G_v <= G_b
  or G_b <= G_th). Why: each estimator rates its own policy's motion higher, and under a lying map the margin
  while blind acts sits near 0, so at the end of every blind hold the composite handed a lying map back to
  vision, which then acted on it for a whole hold (docs/training_log.md, thirty-third session). Measured
  there on vision 960 + blind 9,150: 0.2 and 0.5 raised the quick check by 1.3 and 0.6 points only, as the
  margins at a return overlap between a true and a lying map.
- `backoff` (not in the paper; 1 = the paper's rule): the k-th switch to blind of an episode (k = 0, 1, ...)
  holds period * backoff**k steps, so that a composite that keeps leaving vision stays blind longer each
  time: a lying map lasts (here: the whole episode), and on the gap courses each handover is a risk of its
  own, while on courses where vision does well it is seldom left at all. A switch to vision holds `period`.
  Measured there: with hold "both", backoff 2 / 4 raised the quick check by 1.0 / 2.3 points (each return
  to vision still lasts a hold); with hold "blind" and period 100, backoff 2 took it from 64.34 to 66.02.
Every episode starts with the vision policy, free to switch at once.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Optional

import torch
from torch import nn


HOLDS = ("both", "blind")


def check_at_least(name: str, value: float, low: float) -> float:
    """`value` as a float if it is finite and >= `low` (the paper's rule), else ValueError naming `name`."""
    if not (math.isfinite(value) and value >= low):
        raise ValueError(f"{name} must be a finite number >= {low:g} ({low:g}: the paper's rule), got {value}")
    return float(value)


@dataclass
class SwitchCfg:
    window: int = 5  # steps, G_v smoothing window and G_th averaging window (the paper's 5)
    alpha: Optional[float] = 0.5  # G_th = mean(G_b over the window) - alpha; null = no threshold (ablation)
    period: Optional[int] = None  # steps a switch holds; null = the estimator's T from the checkpoint (50)
    # rad/s: no switch while max_j |qd_j| exceeds this. Calibrated as the 99th percentile of the per-step
    # largest joint speed of the vision policy on the evaluation terrains (`play.py --calibrate-guard`).
    max_joint_speed: float = 10.0
    hold: str = "both"  # both: every switch holds for the period; blind: only a switch to blind (see above)
    confirm: int = 1  # steps in a row the other policy must be wanted before a switch (1: the paper's rule)
    return_margin: float = 0.0  # back to vision only if smoothed G_v > G_b + this (0: the paper's rule)
    backoff: float = 1.0  # the k-th switch to blind of an episode holds period * backoff**k (1: the paper's rule)

    def __post_init__(self) -> None:
        if self.hold not in HOLDS:
            raise ValueError(f"unknown hold '{self.hold}'; valid: {list(HOLDS)}")
        if self.window < 1:
            raise ValueError(f"window must be >= 1 step, got {self.window}")
        if self.period is not None and self.period < 1:
            raise ValueError(f"period must be >= 1 step (or null for the checkpoint's T), got {self.period}")
        if self.alpha is not None and self.alpha < 0:
            raise ValueError(f"alpha must be >= 0 or null (no threshold), got {self.alpha}")
        if self.max_joint_speed <= 0:
            raise ValueError(f"max_joint_speed must be > 0 rad/s, got {self.max_joint_speed}")
        if self.confirm < 1:
            raise ValueError(f"confirm must be >= 1 step (1: the paper's rule), got {self.confirm}")
        check_at_least("return_margin", self.return_margin, 0.0)
        check_at_least("backoff", self.backoff, 1.0)


class SwitchRule(nn.Module):
    """Stateful batched rule: `forward(g_v, g_b, joint_speed) -> use_vision (N,) bool`."""

    def __init__(self, num_envs: int, window: int = 5, alpha: Optional[float] = 0.5, period: int = 50,
                 max_joint_speed: float = 10.0, hold: str = "both", confirm: int = 1,
                 return_margin: float = 0.0, backoff: float = 1.0):
        super().__init__()
        if period < 1 or window < 1 or confirm < 1:
            raise ValueError(f"period, window and confirm must be >= 1, got period={period}, window={window}, "
                             f"confirm={confirm}")
        if hold not in HOLDS:
            raise ValueError(f"unknown hold '{hold}'; valid: {list(HOLDS)}")
        self.hold_vision = hold == "both"
        self.window = int(window)
        self.use_threshold = alpha is not None
        self.alpha = float(alpha) if alpha is not None else 0.0
        self.period = int(period)
        self.max_joint_speed = float(max_joint_speed)
        self.confirm = int(confirm)
        self.return_margin = check_at_least("return_margin", return_margin, 0.0)
        self.backoff = check_at_least("backoff", backoff, 1.0)
        n = int(num_envs)
        self.register_buffer("gv_hist", torch.zeros(n, self.window))  # oldest first
        self.register_buffer("gb_hist", torch.zeros(n, self.window))
        self.register_buffer("count", torch.zeros(n, dtype=torch.long))  # valid entries in the windows
        self.register_buffer("since_switch", torch.full((n,), self.period, dtype=torch.long))
        self.register_buffer("use_vision", torch.ones(n, dtype=torch.bool))
        self.register_buffer("blind_switches", torch.zeros(n, dtype=torch.long))  # switches to blind this episode
        self.register_buffer("streak", torch.zeros(n, dtype=torch.long))  # steps in a row the other is wanted
        # per-step diagnostics (the last step's values)
        self.register_buffer("g_v", torch.zeros(n))
        self.register_buffer("g_b", torch.zeros(n))
        self.register_buffer("g_v_smooth", torch.zeros(n))
        self.register_buffer("g_th", torch.zeros(n))
        self.register_buffer("switched", torch.zeros(n, dtype=torch.bool))

    @torch.jit.export
    def reset(self, env_ids: Optional[torch.Tensor] = None) -> None:
        """Clear the windows of `env_ids` (all when None): vision, free to switch at once."""
        if env_ids is None:
            env_ids = torch.arange(self.count.shape[0], device=self.count.device)
        self.gv_hist[env_ids] = 0.0
        self.gb_hist[env_ids] = 0.0
        self.count[env_ids] = 0
        self.since_switch[env_ids] = self.period
        self.use_vision[env_ids] = True
        self.blind_switches[env_ids] = 0
        self.streak[env_ids] = 0
        self.switched[env_ids] = False

    def forward(self, g_v: torch.Tensor, g_b: torch.Tensor, joint_speed: torch.Tensor) -> torch.Tensor:
        if g_v.shape[0] != self.count.shape[0] or g_b.shape[0] != self.count.shape[0]:
            raise RuntimeError(f"the switching rule holds state for {self.count.shape[0]} robots but got "
                               f"estimates for {g_v.shape[0]}; build VBComPolicy with num_envs={g_v.shape[0]}")
        w = self.window
        slots = torch.arange(w, device=g_v.device).unsqueeze(0)  # slot w-1 is the newest
        # threshold from the G_b window before this step
        n_prev = self.count.clamp(max=w).unsqueeze(1)
        prev_valid = (slots >= w - n_prev).to(g_b.dtype)
        prev_sum = (self.gb_hist * prev_valid).sum(1)
        prev_mean = torch.where(n_prev.squeeze(1) > 0, prev_sum / n_prev.squeeze(1).clamp(min=1).to(g_b.dtype), g_b)
        g_th = prev_mean - self.alpha
        # push this step
        self.gv_hist.copy_(torch.cat([self.gv_hist[:, 1:], g_v.unsqueeze(1)], dim=1))
        self.gb_hist.copy_(torch.cat([self.gb_hist[:, 1:], g_b.unsqueeze(1)], dim=1))
        self.count.add_(1)
        n_now = self.count.clamp(max=w).unsqueeze(1)
        now_valid = (slots >= w - n_now).to(g_v.dtype)
        g_v_smooth = (self.gv_hist * now_valid).sum(1) / n_now.squeeze(1).to(g_v.dtype)
        # hysteresis: from blind, vision must beat G_b by return_margin (0 on a vision step)
        wanted = g_v_smooth > g_b + self.return_margin * (~self.use_vision).to(g_b.dtype)
        if self.use_threshold:
            wanted = wanted & (g_b > g_th)
        self.since_switch.add_(1)
        # the paper's rule compares with the period itself: no per-step hold tensor
        held = self.since_switch <= self.period if self.backoff == 1.0 else self.since_switch <= self._hold()
        if not self.hold_vision:  # a vision phase may end at any step
            held = held & ~self.use_vision
        other = wanted != self.use_vision
        self.streak.copy_(torch.where(other, self.streak + 1, torch.zeros_like(self.streak)))
        can_switch = ~held & (joint_speed <= self.max_joint_speed)
        switch = can_switch & other & (self.streak >= self.confirm)
        self.use_vision.copy_(torch.where(switch, wanted, self.use_vision))
        self.streak.copy_(torch.where(switch, torch.zeros_like(self.streak), self.streak))
        self.since_switch.copy_(torch.where(switch, torch.ones_like(self.since_switch), self.since_switch))
        self.blind_switches.add_((switch & ~wanted).to(torch.long))
        self.g_v.copy_(g_v)
        self.g_b.copy_(g_b)
        self.g_v_smooth.copy_(g_v_smooth)
        self.g_th.copy_(g_th if self.use_threshold else torch.full_like(g_th, float("-inf")))
        self.switched.copy_(switch)
        return self.use_vision.clone()

    def _hold(self) -> torch.Tensor:
        """Steps the current phase holds with backoff > 1: the period, or period * backoff**(k-1) in the phase of
        the k-th switch to blind (capped at 1e6 steps, longer than any episode, so that the power cannot overflow)."""
        period = torch.full_like(self.since_switch, self.period)
        k = (self.blind_switches - 1).clamp(min=0).to(torch.float32)  # float32 whatever the estimates' dtype
        blind = (self.period * torch.pow(torch.full_like(k, self.backoff), k)).clamp(max=1.0e6).round().to(torch.long)
        return torch.where(self.use_vision, period, blind)

    @torch.jit.export
    def diagnostics(self) -> Dict[str, torch.Tensor]:
        """This step's G_v, G_b, smoothed G_v, G_th (-inf without threshold), choice and switch flags."""
        return {"g_v": self.g_v.clone(), "g_b": self.g_b.clone(), "g_v_smooth": self.g_v_smooth.clone(),
                "g_th": self.g_th.clone(), "use_vision": self.use_vision.clone(), "switched": self.switched.clone()}
