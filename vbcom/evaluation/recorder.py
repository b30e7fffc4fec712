"""`SettingRecorder`: per-step arrays of one evaluation setting (N episodes side by side), for vbcom.metrics.

Every robot runs exactly one episode: steps after its first `done` (the env auto-resets it) are recorded as
inactive and never counted. Values must be the episode's own, taken before any auto-reset (goals reached
so far, including a goal reached on the final step). `action_rate` is |a_t - a_{t-1}|^2 of the actions the
method sent (NaN on an episode's first step, which has no previous action): a smoothness figure, not a
paper metric, so it goes to results.csv only (`arrays()[ACTION_RATE_KEY]`). With the switching diagnostics
the trace also keeps `at_feature` when the probe gives it: the robot was at a terrain feature when its
action was chosen (`ParkourEnv.near_feature`).
"""
from __future__ import annotations

import numpy as np
import torch

TRACE_KEYS = ("g_v", "g_b", "g_v_smooth", "g_th", "use_vision")
FEATURE_KEY = "at_feature"  # trace key of the per-step terrain-feature flag (optional)
ACTION_RATE_KEY = "mean_action_rate"  # (N,) in arrays(): not an input of vbcom.metrics


class SettingRecorder:
    def __init__(self, num_envs: int, device="cpu"):
        self.num_envs = num_envs
        self.alive = torch.ones(num_envs, dtype=torch.bool, device=device)
        self.failed = torch.zeros(num_envs, dtype=torch.bool, device=device)
        self._steps: dict[str, list[torch.Tensor]] = {k: [] for k in ("reward", "goals", "collision", "speed", "active")}
        self._trace: dict[str, list[torch.Tensor]] = {k: [] for k in TRACE_KEYS}
        self._action_rate: list[torch.Tensor] = []
        self._last_actions: torch.Tensor | None = None

    @property
    def all_done(self) -> bool:
        return not bool(self.alive.any())

    def step(self, reward, goals, collision, speed, done, failed, diagnostics=None, actions=None,
             at_feature=None) -> None:
        """One policy step for all robots: (N,) tensors; `failed` marks episodes ending by failure now;
        `actions` (N, A) the actions sent on this step; `at_feature` (N,) bool, kept with the diagnostics."""
        active = self.alive.clone()
        if actions is not None:
            actions = actions.detach().float()
            if self._last_actions is None:
                rate = torch.full((self.num_envs,), float("nan"), device=actions.device)
            else:
                rate = (actions - self._last_actions).square().sum(dim=-1)
            self._action_rate.append(rate)
            self._last_actions = actions.clone()
        for key, value in (("reward", reward), ("goals", goals), ("collision", collision), ("speed", speed),
                           ("active", active)):
            self._steps[key].append(value.detach().reshape(-1).clone())
        self.failed |= active & failed.reshape(-1).bool()
        self.alive &= ~done.reshape(-1).bool()
        if diagnostics is not None:
            for key in TRACE_KEYS:
                self._trace[key].append(diagnostics[key].detach().reshape(-1).float().clone())
            if at_feature is not None:
                self._trace.setdefault(FEATURE_KEY, []).append(at_feature.detach().reshape(-1).bool().clone())

    def arrays(self) -> dict[str, np.ndarray]:
        """The recorded (S, N) arrays and `failed` (N,), as vbcom.metrics.setting_metrics expects them."""
        if not self._steps["reward"]:
            raise RuntimeError("no step was recorded")
        out = {k: torch.stack(v).cpu().numpy() for k, v in self._steps.items()}
        out["active"] = out["active"].astype(bool)
        out["collision"] = out["collision"].astype(bool)
        out["failed"] = self.failed.cpu().numpy()
        rate = self.mean_action_rate()
        if rate is not None:
            out[ACTION_RATE_KEY] = rate
        return out

    def mean_action_rate(self) -> np.ndarray | None:
        """(N,) mean |a_t - a_{t-1}|^2 over each robot's episode steps after its first (None: not recorded)."""
        if not self._action_rate:
            return None
        rate = torch.stack(self._action_rate).cpu().numpy()
        active = torch.stack(self._steps["active"]).cpu().numpy().astype(bool)
        rate = np.where(active, rate, np.nan)
        counts = np.sum(~np.isnan(rate), axis=0)
        sums = np.nansum(rate, axis=0)
        return np.divide(sums, counts, out=np.full(rate.shape[1], np.nan), where=counts > 0)

    def trace(self) -> dict[str, np.ndarray] | None:
        """(S, N) arrays of the switching diagnostics (VB-Com only), else None."""
        if not self._trace["g_v"]:
            return None
        out = {k: torch.stack(v).cpu().numpy() for k, v in self._trace.items()}
        if FEATURE_KEY in out and out[FEATURE_KEY].shape != out["g_v"].shape:
            raise RuntimeError("at_feature was given on some steps only; give it on every step or never")
        out["active"] = torch.stack(self._steps["active"]).cpu().numpy().astype(bool)
        return out


def pad_steps(a: np.ndarray, steps: int, hold_last: bool = False) -> np.ndarray:
    """(S, N) -> (steps, N): the added steps are zeros (inactive), or repeat the last row (`hold_last`:
    cumulative counts stay at their last value)."""
    if hold_last and a.shape[0]:
        pad = np.repeat(a[-1:], steps - a.shape[0], axis=0)
    else:
        pad = np.zeros((steps - a.shape[0], a.shape[1]), dtype=a.dtype)
    return np.concatenate([a, pad], axis=0)


def pool(records: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Concatenate settings along the episode axis (padding shorter ones with inactive steps)."""
    steps = max(r["reward"].shape[0] for r in records)
    out = {key: np.concatenate([pad_steps(r[key], steps, hold_last=key == "goals") for r in records], axis=1)
           for key in ("reward", "goals", "collision", "speed", "active")}
    out["failed"] = np.concatenate([r["failed"] for r in records])
    return out
