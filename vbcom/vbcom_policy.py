"""`VBComPolicy`: the vision and blind actors and their return estimators composed by the switching rule.

Every step runs both actors and both return estimators on their own inputs (the estimators see only the
proprioceptive history), feeds G_v, G_b and the largest joint speed to `SwitchRule`, and returns the
chosen action per robot. The module is TorchScript-able as a whole (see `vbcom.export`). The per-step
diagnostics (G_v, G_b, smoothed G_v, G_th, the chosen policy) are in `diagnostics()`.
"""
from __future__ import annotations

import warnings
from typing import Any, Dict, Optional, Tuple

import torch
from torch import nn

from vbcom.switching import SwitchCfg, SwitchRule

VISION_TYPES = ("vision",)  # policy types accepted in the vision slot
BLIND_TYPES = ("blind",)


class VBComPolicy(nn.Module):
    def __init__(self, vision_actor: nn.Module, vision_estimator: nn.Module, blind_actor: nn.Module,
                 blind_estimator: nn.Module, num_envs: int, joint_vel_slice: Tuple[int, int],
                 joint_vel_scale: float, rule: SwitchCfg, period: int):
        """`joint_vel_slice` / `joint_vel_scale`: where qd sits in the proprio frame and its observation
        scale (frame value = qd * scale), so the guard compares joint speeds in rad/s."""
        super().__init__()
        if joint_vel_scale <= 0:
            raise ValueError(f"joint_vel_scale must be > 0, got {joint_vel_scale}")
        self.vision_actor = vision_actor
        self.vision_estimator = vision_estimator
        self.blind_actor = blind_actor
        self.blind_estimator = blind_estimator
        self.qd_start = int(joint_vel_slice[0])
        self.qd_stop = int(joint_vel_slice[1])
        self.joint_vel_scale = float(joint_vel_scale)
        self.rule = SwitchRule(num_envs, rule.window, rule.alpha, period, rule.max_joint_speed, rule.hold,
                               rule.confirm, rule.return_margin, rule.backoff)

    @classmethod
    def from_checkpoints(cls, vision_path, blind_path, num_envs: int = 1, **rule_options: Any) -> "VBComPolicy":
        """Load a vision and a blind checkpoint (same robot) and compose them; `rule_options` are
        `SwitchCfg` fields (window, alpha, period, max_joint_speed, hold, confirm, return_margin, backoff).
        period None = the estimator's T; max_joint_speed not given = the guard stored in the vision checkpoint
        (play.py --calibrate-guard --write, or ship.py), else SwitchCfg's default."""
        from vbcom.checkpoint import load_policy  # the training layer's loader

        vision, blind = load_policy(vision_path), load_policy(blind_path)
        return cls.from_loaded(vision, blind, num_envs=num_envs, **rule_options)

    @classmethod
    def from_loaded(cls, vision, blind, num_envs: int = 1, **rule_options: Any) -> "VBComPolicy":
        """Compose two `LoadedPolicy` objects (see `from_checkpoints`)."""
        check_pair(vision, blind)
        note = reward_scale_mismatch(vision, blind)
        if note:
            warnings.warn(note, stacklevel=2)
        valid = sorted(SwitchCfg.__dataclass_fields__)
        unknown = sorted(set(rule_options) - set(valid))
        if unknown:
            raise ValueError(f"unknown switching option(s) {unknown}; valid options: {valid}")
        stored_guard = getattr(vision, "max_joint_speed", None)  # calibrated from this vision policy
        if "max_joint_speed" not in rule_options and stored_guard is not None:
            rule_options = {**rule_options, "max_joint_speed": stored_guard}
        rule = SwitchCfg(**rule_options)
        period = rule.period if rule.period is not None else checkpoint_period(vision)
        qd_slice, qd_scale = joint_velocity_layout(vision)
        return cls(vision.actor, vision.return_estimator, blind.actor, blind.return_estimator, num_envs,
                   qd_slice, qd_scale, rule, period)

    @torch.jit.export
    def reset(self, env_ids: Optional[torch.Tensor] = None) -> None:
        """New episodes for `env_ids` (all when None): clear the rule's windows, back to vision."""
        self.rule.reset(env_ids)

    def forward(self, proprio: torch.Tensor, proprio_history: torch.Tensor, heightmap: torch.Tensor) -> torch.Tensor:
        a_v = self.vision_actor(proprio, proprio_history, heightmap)
        a_b = self.blind_actor(proprio, proprio_history, heightmap)
        g_v = self.vision_estimator(proprio_history).reshape(-1)
        g_b = self.blind_estimator(proprio_history).reshape(-1)
        joint_speed = proprio[:, self.qd_start:self.qd_stop].abs().amax(dim=1) / self.joint_vel_scale
        use_vision = self.rule(g_v, g_b, joint_speed)
        return torch.where(use_vision.unsqueeze(1), a_v, a_b)

    @torch.jit.export
    def diagnostics(self) -> Dict[str, torch.Tensor]:
        """The last step's g_v, g_b, g_v_smooth, g_th, use_vision (True = vision action) and switched."""
        return self.rule.diagnostics()


# --- checkpoint checks and fields ---------------------------------------------------------------------
def check_pair(vision, blind) -> None:
    """A vision checkpoint in the vision slot, a blind one in the blind slot, both of one robot and one T."""
    if vision.policy_type not in VISION_TYPES:
        raise ValueError(f"vision checkpoint: expected policy_type in {list(VISION_TYPES)}, found "
                         f"'{vision.policy_type}'")
    if blind.policy_type not in BLIND_TYPES:
        raise ValueError(f"blind checkpoint: expected policy_type in {list(BLIND_TYPES)}, found '{blind.policy_type}'")
    rv, rb = _robot_name(vision), _robot_name(blind)
    if rv != rb:
        raise ValueError(f"checkpoints of different robots: the vision checkpoint is for '{rv}', the blind one "
                         f"for '{rb}'; expected both for the same robot")
    # G_v and G_b are compared step by step: both must estimate the return over the same switch period T
    tv, tb = checkpoint_period(vision), checkpoint_period(blind)
    if tv != tb:
        raise ValueError(f"return estimators of different switch periods: the vision checkpoint was trained with "
                         f"T = {tv}, the blind one with T = {tb}; expected the same T for both")


# relative difference of the two regularisation scales above which the return estimates are not comparable
SCALE_TOLERANCE = 0.02


def reward_scale_mismatch(vision, blind) -> str | None:
    """A note when the two policies trained on differently weighted regularisation (the regularisation
    curriculum stopped at different scales): each return estimator estimates its own run's reward, so the
    rule would compare two yardsticks and favour the lighter penalties. None when they agree (within 2 %)."""
    sv, sb = vision.regularisation_scale, blind.regularisation_scale
    if abs(sv - sb) <= SCALE_TOLERANCE * max(sv, sb):
        return None
    return (f"the return estimators are on different reward scales: the vision policy trained with its "
            f"regularisation weighted x{sv:.3g}, the blind one x{sb:.3g}, so G_v and G_b are not comparable "
            f"(train both with env.rewards.regularisation_curriculum.pin_scale at one value)")


def _robot_name(loaded) -> str:
    robot = loaded.robot
    return robot if isinstance(robot, str) else robot.name


def cfg_get(cfg: Any, dotted: str) -> Any:
    """`a.b.c` from a nested dataclass or mapping; KeyError naming the missing part."""
    node = cfg
    for part in dotted.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif hasattr(node, part):
            node = getattr(node, part)
        else:
            raise KeyError(f"checkpoint config has no '{dotted}' (missing '{part}')")
    return node


# Where the training layer's resolved configuration (vbcom.config) keeps the estimator period and the
# observation layout; the checkpoint carries that configuration (a dict or the typed ExperimentCfg).
PERIOD_KEY = "train.estimators.switch_period"
OBS_KEY = "env.observations"


def checkpoint_period(loaded) -> int:
    """The return estimator's switch period T the checkpoint was trained with (steps)."""
    return int(cfg_get(loaded.cfg, PERIOD_KEY))


def joint_velocity_layout(loaded) -> tuple[tuple[int, int], float]:
    """(slice of qd in the proprio frame, its observation scale), read from the env's own frame layout
    built with the checkpoint's observation config, so the guard follows any change of the frame."""
    from envs.observations import FrameLayout, ObservationsCfg
    from robots.configclass import from_dict

    obs_cfg = from_dict(ObservationsCfg, cfg_get(loaded.cfg, OBS_KEY), f"{OBS_KEY} of the checkpoint")
    layout = FrameLayout(int(loaded.obs_dims.num_actions), obs_cfg, "cpu")
    qd = layout.slices["dof_vel"]
    return (qd.start, qd.stop), float(layout.scale[qd.start])
