"""Weighted sum of the reward terms: total = sum_i weight_i * dt * term_i (legged_gym's dt scaling).

`RewardParamsCfg.reward_clip` chooses the clip (default "regularisation": the task terms count in full,
the sum of the other terms is floored at -regularisation_floor x the positive task reward; "total":
legged_gym's max(sum, 0); "none"). `last_clipped` (N,) tells which steps the clip changed,
`last_below_floor` (N,) which steps' regularisation lies below the floor, whatever the clip.

Multiplying by the policy dt makes a weight a rate per second: the return over an episode of fixed
duration does not change with the control frequency. Terms with weight 0 are not evaluated at all.
"""
from __future__ import annotations

import difflib
import math
from collections.abc import Mapping

import torch

from envs.rewards.inputs import RewardInputs
from envs.rewards.params import RewardParamsCfg
from envs.rewards.terms import REWARDS

__all__ = ["RewardComputer", "RewardParamsCfg", "compute_rewards"]


def _active_weights(weights: Mapping[str, float]) -> dict[str, float]:
    """Check names and values; keep the non-zero weights, in the order given."""
    unknown = sorted(set(weights) - set(REWARDS))
    if unknown:
        hints = "".join(f" ('{u}': did you mean '{c[0]}'?)" for u in unknown
                        if (c := difflib.get_close_matches(u, list(REWARDS), n=1)))
        raise ValueError(f"unknown reward term(s) {unknown}{hints}; valid names: {sorted(REWARDS)}")
    active = {}
    for name, weight in weights.items():
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not math.isfinite(weight):
            raise ValueError(f"reward weight '{name}' must be a finite number, got {weight!r}")
        if weight != 0.0:
            active[name] = float(weight)
    return active


def compute_rewards(s: RewardInputs, weights: Mapping[str, float], dt: float
                    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """One-off form of `RewardComputer(weights, dt, s.params).compute(s)`."""
    return RewardComputer(weights, dt, s.params).compute(s)


class RewardComputer:
    """Validated once at construction (names, weights, dt); `compute` is then cheap every step."""

    def __init__(self, weights: Mapping[str, float], dt: float, params: RewardParamsCfg | None = None,
                 validate_inputs: bool = True):
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"reward dt must be the policy step in seconds (> 0), got {dt!r}")
        if params is not None and not isinstance(params, RewardParamsCfg):
            raise TypeError(f"params must be a RewardParamsCfg, got {type(params).__name__}")
        self.dt = float(dt)
        self.params = params if params is not None else RewardParamsCfg()
        self.weights = _active_weights(weights)
        # weight * dt folded once; this is the factor each unscaled term is multiplied by
        self.scales = {name: w * self.dt for name, w in self.weights.items()}
        self.validate_inputs = validate_inputs
        unknown = sorted(set(self.params.task_terms) - set(REWARDS))
        if unknown:
            raise ValueError(f"rewards.task_terms {unknown} are not reward terms; valid names: {sorted(REWARDS)}")
        self.task_names = [n for n in self.scales if n in self.params.task_terms]
        # the positive task reward: task terms with a positive weight (goal velocity, yaw)
        self.positive_task_names = [n for n in self.task_names if self.weights[n] > 0]
        self.last_clipped: torch.Tensor | None = None  # (N,) bool of the last compute()
        self.last_below_floor: torch.Tensor | None = None  # (N,) bool: regularisation < -floor x positive task
        # multiplies the regularisation sum before the clip (the regularisation curriculum sets it)
        self.regularisation_scale = 1.0

    @property
    def names(self) -> list[str]:
        """The evaluated (non-zero weight) terms, in configuration order."""
        return list(self.scales)

    def compute(self, s: RewardInputs) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """-> (total (N,), {name: weight * dt * term (N,)}) for the env's per-term episode sums (at the
        full weights: `regularisation_scale` weights the total only).

        The terms read this computer's `params`, whatever `s.params` holds."""
        if s.params is not self.params:
            s = s.with_params(self.params)
        if self.validate_inputs:
            s.validate()
        task = torch.zeros_like(s.base_height)
        positive_task = torch.zeros_like(task)
        regularisation = torch.zeros_like(task)
        per_term = {}
        for name, scale in self.scales.items():
            value = REWARDS[name](s) * scale
            per_term[name] = value
            if name in self.task_names:
                task = task + value
                if name in self.positive_task_names:
                    positive_task = positive_task + value
            else:
                regularisation = regularisation + value
        if self.regularisation_scale != 1.0:
            regularisation = regularisation * self.regularisation_scale
        total = task + regularisation
        floor = -self.params.regularisation_floor * positive_task.clamp_min(0.0)
        # whatever the clip: which steps' regularisation lies below the floor (the regularisation curriculum
        # judges this share; under the `regularisation` clip it is the clipped share)
        self.last_below_floor = regularisation < floor
        clip = self.params.reward_clip
        if clip == "regularisation":
            self.last_clipped = self.last_below_floor
            total = task + torch.maximum(regularisation, floor)
        elif clip == "total":
            self.last_clipped = total < 0.0
            total = total.clamp_min(0.0)
        else:
            self.last_clipped = torch.zeros_like(total, dtype=torch.bool)
        return total, per_term
