"""Evaluated methods: a registry of small builders, each turning checkpoints into a `Method` that acts.

Kinds and the checkpoints they need (roles): vbcom (vision + blind, composed by VBComPolicy), vision
(vision), blind (blind), noisy (noisy: the Noisy Perceptive baseline, a vision policy trained with the
evaluation noises in a curriculum), alternating (vision + blind: not in the paper, a control for VB-Com
that hands over on a fixed schedule whatever the estimates say, so a table shows what handovers cost by
themselves next to what the switching rule's timing costs). A `MethodSpec` names one evaluated variant (a
label in the tables, its kind, switching options for vbcom, and optionally its own checkpoints, for the
period ablation).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

import torch

from vbcom.vbcom_policy import VBComPolicy, check_pair, checkpoint_period

LABELS = {"vbcom": "VB-Com", "vision": "Vision", "blind": "Blind", "noisy": "Noisy Perceptive",
          "alternating": "Alternating"}
ROLES = {"vbcom": ("vision", "blind"), "vision": ("vision",), "blind": ("blind",), "noisy": ("noisy",),
         "alternating": ("vision", "blind")}
COMPOSITES = ("vbcom", "alternating")  # kinds that act with two checkpoints, each checked in its own slot


@dataclass
class MethodSpec:
    kind: str  # vbcom | vision | blind | noisy
    label: str = ""  # table label; default LABELS[kind]
    rule: dict = field(default_factory=dict)  # SwitchCfg options (vbcom only)
    checkpoints: dict = field(default_factory=dict)  # role -> LoadedPolicy; overrides the shared ones

    def __post_init__(self) -> None:
        if self.kind not in LABELS:
            raise ValueError(f"unknown method '{self.kind}'; valid methods: {list(LABELS)}")
        self.label = self.label or LABELS[self.kind]


def _heightmap(obs) -> torch.Tensor:
    """The perceived heightmap, or an empty (N, 0) one when the env computes none (blind-only runs)."""
    if "heightmap" in obs.keys():
        return obs["heightmap"]
    return obs["proprio"].new_zeros(obs["proprio"].shape[0], 0)


class ActorMethod:
    """One policy acting alone (vision, blind or noisy)."""

    def __init__(self, loaded, uses_heightmap: bool):
        self.actor = loaded.actor
        self.uses_heightmap = uses_heightmap

    @torch.no_grad()
    def act(self, obs) -> torch.Tensor:
        return self.actor(obs["proprio"], obs["proprio_history"], _heightmap(obs))

    def reset(self, env_ids: Optional[torch.Tensor] = None) -> None:
        pass  # stateless

    def diagnostics(self) -> Optional[dict]:
        return None


class VBComMethod:
    """The composite; its switching diagnostics are recorded for the returns figure."""

    uses_heightmap = True

    def __init__(self, policy: VBComPolicy):
        self.policy = policy.eval()

    @torch.no_grad()
    def act(self, obs) -> torch.Tensor:
        return self.policy(obs["proprio"], obs["proprio_history"], _heightmap(obs))

    def reset(self, env_ids: Optional[torch.Tensor] = None) -> None:
        self.policy.reset(env_ids)

    def diagnostics(self) -> Optional[dict]:
        return self.policy.diagnostics()


class AlternatingMethod:
    """The control: vision for `period` steps from each episode's start, then blind for `period`, and so
    on. Its trace keeps the estimators' G_v and G_b (as G_v and smoothed G_v; no threshold) and the
    schedule as the acting policy, so the switching table times its handovers as it does VB-Com's."""

    uses_heightmap = True

    def __init__(self, vision, blind, num_envs: int, period: int):
        if period < 1:
            raise ValueError(f"alternating: the period must be >= 1 step, got {period}")
        check_pair(vision, blind)
        self.vision, self.blind, self.period = vision, blind, int(period)
        self.steps = torch.zeros(num_envs, dtype=torch.long)  # steps of the current episode so far
        zeros = torch.zeros(num_envs)
        self._no_threshold = torch.full_like(zeros, -math.inf)  # G_th of every step: the schedule has none
        self._diagnostics = {"g_v": zeros, "g_b": zeros, "g_v_smooth": zeros, "g_th": self._no_threshold,
                             "use_vision": torch.ones(num_envs, dtype=torch.bool),
                             "switched": torch.zeros(num_envs, dtype=torch.bool)}

    @torch.no_grad()
    def act(self, obs) -> torch.Tensor:
        proprio, history, heightmap = obs["proprio"], obs["proprio_history"], _heightmap(obs)
        use_vision = (self.steps // self.period) % 2 == 0
        a_v = self.vision.actor(proprio, history, heightmap)
        a_b = self.blind.actor(proprio, history, heightmap)
        g_v = self.vision.return_estimator(history).reshape(-1)
        self._diagnostics = {"g_v": g_v, "g_b": self.blind.return_estimator(history).reshape(-1), "g_v_smooth": g_v,
                             "g_th": self._no_threshold, "use_vision": use_vision,
                             "switched": (self.steps > 0) & (self.steps % self.period == 0)}
        self.steps += 1
        return torch.where(use_vision.unsqueeze(1), a_v, a_b)

    def reset(self, env_ids: Optional[torch.Tensor] = None) -> None:
        if env_ids is None:
            self.steps.zero_()
        else:
            self.steps[env_ids] = 0

    def diagnostics(self) -> Optional[dict]:
        return dict(self._diagnostics)


def _alternating(spec: MethodSpec, ck: dict, n: int) -> AlternatingMethod:
    """Every `period` steps (spec.rule, play.py --period; default the estimators' T, as VB-Com's hold)."""
    period = spec.rule.get("period") or checkpoint_period(ck["vision"])
    return AlternatingMethod(ck["vision"], ck["blind"], n, period)


BUILDERS: dict[str, Callable[[MethodSpec, dict, int], Any]] = {
    "vbcom": lambda spec, ck, n: VBComMethod(VBComPolicy.from_loaded(ck["vision"], ck["blind"], num_envs=n,
                                                                      **spec.rule)),
    "vision": lambda spec, ck, n: ActorMethod(ck["vision"], uses_heightmap=True),
    "blind": lambda spec, ck, n: ActorMethod(ck["blind"], uses_heightmap=False),
    "noisy": lambda spec, ck, n: ActorMethod(ck["noisy"], uses_heightmap=True),
    "alternating": _alternating,
}


def build_method(spec: MethodSpec, shared: dict, num_envs: int):
    """The `Method` of `spec`, from its own checkpoints or the shared ones (role -> LoadedPolicy)."""
    ck = {**shared, **spec.checkpoints}
    missing = [r for r in ROLES[spec.kind] if ck.get(r) is None]
    if missing:
        raise ValueError(f"method '{spec.label}' needs checkpoint(s) for {missing} "
                         f"(play.py --{' --'.join(missing)} CKPT)")
    if spec.kind not in COMPOSITES:  # the composites check their pair themselves
        found = ck[spec.kind].policy_type
        if found != spec.kind:
            raise ValueError(f"method '{spec.label}': expected a '{spec.kind}' checkpoint, found policy_type "
                             f"'{found}' ({ck[spec.kind].path})")
    return BUILDERS[spec.kind](spec, ck, num_envs)
