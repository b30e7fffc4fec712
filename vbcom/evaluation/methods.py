"""Evaluated methods: a registry of small builders, each turning checkpoints into a `Method` that acts.

Kinds and the checkpoints they need (roles): vbcom (vision + blind, composed by VBComPolicy), vision
(vision), blind (blind), noisy (noisy: the Noisy Perceptive baseline, a vision policy trained with the
evaluation noises in a curriculum). A `MethodSpec` names one evaluated variant (a label in the tables,
its kind, switching options for vbcom, and optionally its own checkpoints, for the period ablation).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Optional

import torch

from vbcom.vbcom_policy import VBComPolicy

LABELS = {"vbcom": "VB-Com", "vision": "Vision", "blind": "Blind", "noisy": "Noisy Perceptive"}
ROLES = {"vbcom": ("vision", "blind"), "vision": ("vision",), "blind": ("blind",), "noisy": ("noisy",)}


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


BUILDERS: dict[str, Callable[[MethodSpec, dict, int], Any]] = {
    "vbcom": lambda spec, ck, n: VBComMethod(VBComPolicy.from_loaded(ck["vision"], ck["blind"], num_envs=n,
                                                                      **spec.rule)),
    "vision": lambda spec, ck, n: ActorMethod(ck["vision"], uses_heightmap=True),
    "blind": lambda spec, ck, n: ActorMethod(ck["blind"], uses_heightmap=False),
    "noisy": lambda spec, ck, n: ActorMethod(ck["noisy"], uses_heightmap=True),
}


def build_method(spec: MethodSpec, shared: dict, num_envs: int):
    """The `Method` of `spec`, from its own checkpoints or the shared ones (role -> LoadedPolicy)."""
    ck = {**shared, **spec.checkpoints}
    missing = [r for r in ROLES[spec.kind] if ck.get(r) is None]
    if missing:
        raise ValueError(f"method '{spec.label}' needs checkpoint(s) for {missing} "
                         f"(play.py --{' --'.join(missing)} CKPT)")
    if spec.kind != "vbcom":  # VBComPolicy checks its pair itself
        found = ck[spec.kind].policy_type
        if found != spec.kind:
            raise ValueError(f"method '{spec.label}': expected a '{spec.kind}' checkpoint, found policy_type "
                             f"'{found}' ({ck[spec.kind].path})")
    return BUILDERS[spec.kind](spec, ck, num_envs)
