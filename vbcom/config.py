"""Typed experiment configuration: cfg/ YAML files composed, overridden with --set, validated.

Composition order (later wins): cfg/env/base.yaml (+ cfg/terrain/<t>.yaml under env.terrain),
cfg/robot/<r>.yaml (through robots.load), cfg/train/base.yaml, cfg/policy/<p>.yaml (a partial
experiment: any of its top-level sections), then `--set key.path=value` overrides on the resolved
dict. The resolved dict is what checkpoints carry; `experiment_from_dict` rebuilds the typed
`ExperimentCfg` from it, so a checkpoint alone reproduces its configuration.

Defaults here equal the YAML files in cfg/train and cfg/policy; the YAML files carry the comments
on every free choice.
"""
from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from robots.configclass import (
    ConfigError,
    apply_override,
    deep_merge,
    from_dict,
    load_yaml,
    parse_override,
    to_dict,
)
from vbcom.update_threads import DEFAULT_MARGIN, check_update_threads, check_update_threads_margin

CFG_DIR = Path(__file__).resolve().parents[1] / "cfg"
POLICY_TYPES = ("vision", "blind", "noisy")
# the names rsl_rl.utils.resolve_nn_activation knows (checked here, before any network is built)
ACTIVATIONS = ("elu", "selu", "relu", "crelu", "lrelu", "tanh", "sigmoid", "softplus", "gelu", "swish", "mish",
               "identity")


def _check_unit_interval(name: str, value: float) -> None:
    """Discount-like factors: gamma 1.5 would make returns diverge, 0 would ignore the future."""
    if not 0.0 < value <= 1.0:
        raise ValueError(f"{name} must lie in (0, 1], got {value}")


def _check_positive(name: str, value: float) -> None:
    if not value > 0:
        raise ValueError(f"{name} must be > 0, got {value}")


def _check_non_negative(name: str, value: float) -> None:
    if not value >= 0:
        raise ValueError(f"{name} must be >= 0, got {value}")


@dataclass
class AlgorithmCfg:
    """PPO hyper-parameters (rsl-rl's PPO arguments)."""

    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95  # GAE lambda
    value_loss_coef: float = 1.0
    entropy_coef: float = 0.01
    learning_rate: float = 1.0e-3
    max_grad_norm: float = 1.0
    optimizer: Literal["adam", "adamw", "sgd", "rmsprop"] = "adam"
    use_clipped_value_loss: bool = True
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    desired_kl: float = 0.01
    normalize_advantage_per_mini_batch: bool = False

    def __post_init__(self) -> None:
        for name in ("num_learning_epochs", "num_mini_batches"):
            if getattr(self, name) < 1:
                raise ValueError(f"algorithm.{name} must be >= 1, got {getattr(self, name)}")
        _check_unit_interval("algorithm.gamma", self.gamma)
        _check_unit_interval("algorithm.lam", self.lam)
        for name in ("learning_rate", "clip_param", "max_grad_norm", "desired_kl"):
            _check_positive(f"algorithm.{name}", getattr(self, name))
        for name in ("value_loss_coef", "entropy_coef"):
            _check_non_negative(f"algorithm.{name}", getattr(self, name))


@dataclass
class EstimatorCfg:
    """Velocity and return estimators, trained in the PPO update with their own optimisers."""

    return_target: Literal["td_lambda", "mc"] = "td_lambda"
    switch_period: int = 50  # T: the return window is n in [t, t+T]
    lam: float = 0.95  # lambda of the return-estimator target (not GAE's)
    beyond_rollout: Literal["carry", "truncate", "last_value"] = "carry"  # see cfg/train/base.yaml
    velocity_learning_rate: float = 1.0e-3
    return_learning_rate: float = 1.0e-3
    max_grad_norm: float = 1.0
    num_learning_epochs: int = 2  # passes over the rollout per update (minibatches as PPO's; cfg/train/base.yaml)
    variant_init: Literal["fresh", "source"] = "fresh"  # train.py --estimators-only: see cfg/train/base.yaml

    def __post_init__(self) -> None:
        if self.num_learning_epochs < 1:
            raise ValueError(f"num_learning_epochs must be >= 1, got {self.num_learning_epochs}")
        if self.switch_period < 0:
            raise ValueError(f"switch_period must be >= 0, got {self.switch_period}")
        _check_unit_interval("estimators.lam", self.lam)
        _check_positive("estimators.max_grad_norm", self.max_grad_norm)
        for name in ("velocity_learning_rate", "return_learning_rate"):  # 0 freezes that estimator
            _check_non_negative(f"estimators.{name}", getattr(self, name))


@dataclass
class SymmetryCfg:
    """Left-right mirror symmetry (rsl-rl's symmetry extension; maps in envs/observation_mirror.py)."""

    use_data_augmentation: bool = False  # append mirrored samples to every PPO minibatch
    use_mirror_loss: bool = False  # add mirror_loss_coeff * |pi(mirror(o)) - mirror(pi(o))|^2 to the PPO loss
    mirror_loss_coeff: float = 0.0
    augment_estimators: bool = True  # with data augmentation: the estimators also train on mirrored histories

    def __post_init__(self) -> None:
        if self.mirror_loss_coeff < 0.0:
            raise ValueError(f"train.symmetry.mirror_loss_coeff must be >= 0, got {self.mirror_loss_coeff}")
        if self.use_mirror_loss != (self.mirror_loss_coeff > 0.0):
            raise ValueError(
                f"train.symmetry.use_mirror_loss={self.use_mirror_loss} with mirror_loss_coeff={self.mirror_loss_coeff}: "
                "the mirror loss needs a positive coefficient and a positive coefficient needs use_mirror_loss=true")

    @property
    def enabled(self) -> bool:
        return self.use_data_augmentation or self.use_mirror_loss


def check_handover_rates(partner_share: float, mean_partner_steps: int) -> None:
    """The partner's share of the steps in (0, 1), stretches >= 1 step, and a share that stretches of that mean
    length can give (the learner-to-partner probability per step, share / (1 - share) / mean, at most 1)."""
    if not 0.0 < partner_share < 1.0:
        raise ValueError(f"train.handover.partner_share must lie in (0, 1), got {partner_share}")
    if mean_partner_steps < 1:
        raise ValueError(f"train.handover.mean_partner_steps must be >= 1, got {mean_partner_steps}")
    if partner_share / (1.0 - partner_share) > mean_partner_steps:
        raise ValueError(f"train.handover.partner_share {partner_share} with mean_partner_steps {mean_partner_steps}: "
                         "needs share / (1 - share) <= mean_partner_steps")


@dataclass
class HandoverCfg:
    """Handover training (not in the paper; vbcom/handover.py): a frozen partner policy drives random stretches
    of the learner's episodes, so that the learner meets the states it is handed at play time."""

    partner: str | None = None  # checkpoint of the partner (same robot); None: off
    partner_share: float = 0.3  # expected share of the env steps the partner drives
    mean_partner_steps: int = 50  # mean length of a partner stretch (steps; geometric)

    def __post_init__(self) -> None:
        check_handover_rates(self.partner_share, self.mean_partner_steps)

    @property
    def enabled(self) -> bool:
        return self.partner is not None


@dataclass
class TrainCfg:
    """Runner settings (cfg/train/base.yaml)."""

    num_steps_per_env: int = 24
    max_iterations: int = 3000
    save_interval: int = 50
    # auto: bf16 where the hardware has native bf16, else float32 (vbcom/precision.py); measured in cfg/train/base.yaml
    precision: Literal["auto", "float32", "bf16"] = "auto"
    # torch intra-op threads during the update: auto (measure 1 thread against every core this process may
    # use, keep the faster, re-measure every update_threads_probe_every updates; vbcom/update_threads.py),
    # 0 (every core) or a count. Collection keeps the env's setting (env.torch_threads), restored after each update.
    update_threads: int | str = "auto"
    update_threads_probe_every: int = 50
    # auto keeps 1 thread unless every core is faster by more than this fraction (1 thread's time above
    # (1 + margin) x theirs): 0.25 lies between an idle 2-core machine (1.8x) and one shared with another
    # training (as little as 1.05x at a probe; vbcom/update_threads.py)
    update_threads_margin: float = DEFAULT_MARGIN
    check_for_nan: bool = True
    logger: Literal["tensorboard"] = "tensorboard"
    algorithm: AlgorithmCfg = field(default_factory=AlgorithmCfg)
    estimators: EstimatorCfg = field(default_factory=EstimatorCfg)
    symmetry: SymmetryCfg = field(default_factory=SymmetryCfg)
    handover: HandoverCfg = field(default_factory=HandoverCfg)

    def __post_init__(self) -> None:
        for name in ("num_steps_per_env", "save_interval", "max_iterations"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        check_update_threads(self.update_threads)
        if self.update_threads_probe_every < 1:
            raise ValueError(f"update_threads_probe_every must be >= 1, got {self.update_threads_probe_every} "
                             "(updates on auto's choice between two probes)")
        check_update_threads_margin(self.update_threads_margin)


@dataclass
class PolicyCfg:
    """Which policy is trained and its networks (cfg/policy/<type>.yaml)."""

    type: Literal["vision", "blind", "noisy"] = "vision"
    actor_hidden_dims: list[int] = field(default_factory=lambda: [512, 256, 128])
    critic_hidden_dims: list[int] = field(default_factory=lambda: [512, 256, 128])
    terrain_encoder_dims: list[int] = field(default_factory=lambda: [128, 128, 64])
    velocity_estimator_dims: list[int] = field(default_factory=lambda: [512, 256, 32])
    return_estimator_dims: list[int] = field(default_factory=lambda: [512, 256, 128])
    activation: str = "elu"
    init_noise_std: float = 0.3  # see cfg/policy/*.yaml: rsl-rl's 1.0 left every clipped reward at 0
    obs_normalization: bool = False

    def __post_init__(self) -> None:
        for name in ("actor_hidden_dims", "critic_hidden_dims", "terrain_encoder_dims", "velocity_estimator_dims",
                     "return_estimator_dims"):
            dims = getattr(self, name)
            if not dims or any(d < 1 for d in dims):
                raise ValueError(f"{name} must be a non-empty list of layer widths >= 1, got {dims}")
        if self.activation.lower() not in ACTIVATIONS:
            raise ValueError(f"unknown activation '{self.activation}'; valid: {list(ACTIVATIONS)}")
        _check_positive("init_noise_std", self.init_noise_std)

    @property
    def uses_heightmap(self) -> bool:
        return self.type != "blind"


@dataclass
class RunCfg:
    """What is trained where: names, batch size, device, seed, output folder."""

    robot: str = "g1"
    terrain: str = "parkour"
    num_envs: int = 4096
    device: str = "cpu"
    seed: int = 1
    run_dir: str | None = None

    def __post_init__(self) -> None:
        if self.num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {self.num_envs}")
        if self.seed < 0:  # numpy's generators refuse negative seeds
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.device not in ("cpu", "cuda") and not self.device.startswith("cuda:"):
            raise ValueError(f"unknown device '{self.device}'; valid: cpu, cuda, cuda:<index>")


@dataclass
class ExperimentCfg:
    """Everything one training run needs; `env` is an envs.config.EnvCfg, `robot` a robots RobotCfg."""

    run: RunCfg
    train: TrainCfg
    policy: PolicyCfg
    env: Any
    robot: Any


SECTIONS = ("run", "robot", "env", "train", "policy")


def _env_cfg_class():
    from envs.config import EnvCfg  # the env layer's dataclass (helper "env")

    return EnvCfg


def _robot_cfg_class():
    from robots.robot_cfg import RobotCfg

    return RobotCfg


def _choice_file(kind: str, name: str, cfg_dir: Path) -> Path:
    path = cfg_dir / kind / f"{name}.yaml"
    if not path.is_file():
        valid = sorted(p.stem for p in (cfg_dir / kind).glob("*.yaml"))
        raise ConfigError(f"unknown {kind} '{name}': no {path}; valid: {valid}")
    return path


def compose(
    robot: str,
    policy: str,
    terrain: str = "parkour",
    run: dict | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    cfg_dir: Path = CFG_DIR,
) -> dict:
    """Resolved experiment dict from the cfg/ files, the run settings and `--set` overrides (not yet validated)."""
    import robots

    if policy not in POLICY_TYPES:
        raise ConfigError(f"unknown policy '{policy}'; valid: {list(POLICY_TYPES)}")
    env = load_yaml(cfg_dir / "env" / "base.yaml")
    env["terrain"] = deep_merge(env.get("terrain") or {}, load_yaml(_choice_file("terrain", terrain, cfg_dir)))
    resolved = {
        "run": {},
        "robot": to_dict(robots.load(robot)),
        "env": env,
        "train": load_yaml(cfg_dir / "train" / "base.yaml"),
        "policy": {},
    }
    policy_file = _choice_file("policy", policy, cfg_dir)
    partial = load_yaml(policy_file)
    unknown = sorted(set(partial) - set(SECTIONS))
    if unknown:
        raise ConfigError(f"{policy_file}: unknown top-level keys {unknown}; valid: {list(SECTIONS)}")
    resolved = deep_merge(resolved, partial)
    # the command line's run settings win over a policy file's
    run_settings = {**resolved["run"], "robot": robot, "terrain": terrain, **(run or {})}
    resolved["run"] = to_dict(from_dict(RunCfg, run_settings, "run settings"))
    # defaults of the learning sections appear in the resolved dict, so every key can be --set
    resolved["train"] = to_dict(from_dict(TrainCfg, resolved["train"], "cfg/train/base.yaml"))
    resolved["policy"] = to_dict(from_dict(PolicyCfg, resolved["policy"], str(policy_file)))
    if resolved["policy"]["type"] != policy:
        raise ConfigError(f"{policy_file}: policy.type is '{resolved['policy']['type']}', expected '{policy}'")
    resolved["env"] = to_dict(from_dict(_env_cfg_class(), resolved["env"], "cfg/env/base.yaml + terrain"))
    for text in overrides:
        path, value = parse_override(text)
        resolved = apply_override(resolved, path, value, source=f"--set {text}")
    chosen = resolved["policy"].get("type") if isinstance(resolved["policy"], dict) else None
    if chosen != policy:
        raise ConfigError(f"--set policy.type={chosen!r} contradicts the policy '{policy}'; choose the policy "
                          f"type with --policy (valid: {list(POLICY_TYPES)}), which also selects cfg/policy/<type>.yaml")
    return resolved


def _fill_missing(section: dict, defaults: Any) -> None:
    """Add to `section` (in place) every field of the dataclass instance `defaults` it lacks, recursing into
    nested dataclasses only: a mapping field (reward weights, column shares) is the user's whole value."""
    for f in dataclasses.fields(defaults):
        value = getattr(defaults, f.name)
        if f.name not in section:
            section[f.name] = to_dict(value)
        elif dataclasses.is_dataclass(value) and isinstance(section[f.name], dict):
            _fill_missing(section[f.name], value)


def recompose(resolved: dict, run: dict | None = None, overrides: list[str] | tuple[str, ...] = (),
              source: str = "the checkpoint's configuration") -> dict:
    """A checkpoint's resolved dict with new run settings and `--set` overrides (not yet validated): a
    run on a trained policy's own task (train.py --estimators-only), whatever cfg/ says today."""
    out = copy.deepcopy(resolved)
    missing = [k for k in SECTIONS if k not in out]
    if missing:
        raise ConfigError(f"{source} lacks the sections {missing}")
    out["run"] = {**out["run"], **(run or {})}
    # a checkpoint written before a setting existed lacks its key: today's default fills it, so that a
    # --set of it applies (e.g. train.handover on a policy trained before handover training)
    for name, cls in (("train", TrainCfg), ("policy", PolicyCfg), ("env", _env_cfg_class())):
        _fill_missing(out[name], cls())
    for text in overrides:
        path, value = parse_override(text)
        out = apply_override(out, path, value, source=f"--set {text}")
    return out


def experiment_from_dict(resolved: dict, source: str = "<resolved configuration>") -> ExperimentCfg:
    """Validate a resolved dict (after overrides, or from a checkpoint) into the typed `ExperimentCfg`."""
    unknown = sorted(set(resolved) - set(SECTIONS))
    missing = sorted(set(SECTIONS) - set(resolved))
    if unknown or missing:
        raise ConfigError(f"{source}: top-level keys must be {list(SECTIONS)}; unknown {unknown}, missing {missing}")
    run = from_dict(RunCfg, resolved["run"], f"{source}: run")
    exp = ExperimentCfg(
        run=run,
        train=from_dict(TrainCfg, resolved["train"], f"{source}: train"),
        policy=from_dict(PolicyCfg, resolved["policy"], f"{source}: policy"),
        env=from_dict(_env_cfg_class(), resolved["env"], f"{source}: env"),
        robot=from_dict(_robot_cfg_class(), resolved["robot"], f"{source}: robot"),
    )
    _check_reward_terms(exp.robot.reward_weights, f"{source}: robot.reward_weights")
    if exp.robot.name != run.robot:
        raise ConfigError(f"{source}: robot.name '{exp.robot.name}' differs from run.robot '{run.robot}'; "
                          "choose the robot with --robot")
    return exp


def _check_reward_terms(weights: dict, source: str) -> None:
    """Every weighted reward term must exist in envs' REWARDS registry (a typo would silently weigh nothing)."""
    from envs.rewards import REWARDS

    unknown = sorted(set(weights) - set(REWARDS))
    if unknown:
        raise ConfigError(f"{source}: unknown reward term(s) {unknown}; valid terms: {sorted(REWARDS)}")


def learning_dict(train: TrainCfg, policy: PolicyCfg, **run: Any) -> dict:
    """A resolved dict holding only the learning sections (for runs on a test env without envs/robots)."""
    return {"run": to_dict(from_dict(RunCfg, run, "run settings")), "train": to_dict(train), "policy": to_dict(policy)}

