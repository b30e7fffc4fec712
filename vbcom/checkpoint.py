"""Checkpoint files: everything needed to resume training, or to rebuild a policy from the file alone.

A checkpoint (torch.save of a dict) holds
- `format`: CHECKPOINT_FORMAT;
- `iter`: the number of completed learning iterations (a resumed run continues at this index);
- `config`: the full resolved experiment dict (vbcom.config.compose), `meta`: robot name, policy type
  and observation/action sizes (vbcom.networks.ObsDims);
- the state dicts of actor (with its velocity estimator and normalisers), critic and return estimator,
  and of all three optimisers (PPO, velocity estimator, return estimator), plus the adaptive learning rate.
`load_policy(path)` rebuilds the inference modules without an environment (in a notebook, play, export).
A *slim* checkpoint (vbcom.shipping, the files shipped in checkpoints/<robot>/) is the same dict without the
three optimiser states; it loads everywhere a full one does, and `--resume` from it starts fresh optimisers.
Its meta may also carry `guard` (the calibrated joint-speed guard, which VBComPolicy uses by default) and
`card` (the facts of its model card).
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import torch

from robots.configclass import from_dict
from vbcom.config import PolicyCfg
from vbcom.networks import (
    ActorCore,
    ObsDims,
    ReturnEstimator,
    VelocityEstimator,
    build_core,
    build_return_estimator,
    heightmap_or_empty,
)

CHECKPOINT_FORMAT = "vbcom-checkpoint-v1"
# what a full (resumable with optimisers) checkpoint has and a slim one drops
OPTIMIZER_KEYS = ("optimizer_state_dict", "velocity_optimizer_state_dict", "return_optimizer_state_dict")


def has_optimizers(ckpt: dict) -> bool:
    """True for a full training checkpoint, False for a slim one (vbcom.shipping)."""
    return all(k in ckpt for k in OPTIMIZER_KEYS)


class CheckpointMismatchError(ValueError):
    """A checkpoint trained for another robot, policy type or observation sizes than requested."""


def make_meta(robot: str, policy_type: str, dims: ObsDims) -> dict:
    return {"robot": robot, "policy_type": policy_type, "obs_dims": dims.as_dict()}


def save_checkpoint(path: str | Path, state: dict, config: dict, meta: dict, iterations_done: int,
                    infos: dict | None = None) -> Path:
    """Write atomically (temporary file then rename), so a crash mid-write never leaves a torn checkpoint."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = dict(state)
    payload.update(format=CHECKPOINT_FORMAT, iter=int(iterations_done), config=config, meta=meta, infos=infos)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


class NotACheckpointError(ValueError):
    """A file that is missing, truncated, not a torch file, or a torch file that is no VB-Com checkpoint."""


def load_checkpoint(path: str | Path, map_location: str = "cpu") -> dict:
    """Read a checkpoint with `weights_only=True`: tensors and plain data only, so a file cannot run code."""
    path = Path(path)
    if not path.is_file():
        raise NotACheckpointError(f"checkpoint not found: {path}" + (" (a directory)" if path.is_dir() else ""))
    try:
        with warnings.catch_warnings():
            # torch warns before it refuses a pickle of another protocol (any garbage starting with 0x80): the
            # error below is the one line a user gets for a file that is not ours
            warnings.filterwarnings("ignore", message="Detected pickle protocol", category=UserWarning)
            ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # truncated zip, garbage, a pickle with code in it: all "not ours"
        raise NotACheckpointError(f"not a VB-Com checkpoint or truncated: {path} ({type(err).__name__})") from err
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        found = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
        raise NotACheckpointError(f"not a VB-Com checkpoint or truncated: {path} (format expected "
                                  f"{CHECKPOINT_FORMAT!r}, found {found!r})")
    missing = [k for k in ("iter", "config", "meta", "actor_state_dict") if k not in ckpt]
    if missing:
        raise NotACheckpointError(f"not a VB-Com checkpoint or truncated: {path} (missing {missing})")
    return ckpt


def check_kind(ckpt: dict, robot: str, policy_type: str, path: str | Path = "<checkpoint>") -> None:
    """Refuse a checkpoint of another robot or policy type before any env is built (a cheap --resume check)."""
    found = ckpt["meta"]
    problems = [f"{key} {found.get(key)!r}, expected {want!r}" for key, want in
                (("robot", robot), ("policy_type", policy_type)) if found.get(key) != want]
    if problems:
        raise CheckpointMismatchError(f"checkpoint {path} was trained for another run: " + "; ".join(problems))


# policy types whose observations (and so networks) are the same: a run of one may start from the other's
# weights (train.py --init-from), e.g. the Noisy Perceptive baseline fine-tuned from the vision policy
SAME_OBSERVATIONS = ({"vision", "noisy"},)
# (source, target) pairs whose weights are converted on --init-from: a blind run from a perceptive policy,
# the flat-ground terrain latent folded into its first layer (vbcom.blind_init)
FOLDED = {("vision", "blind"), ("noisy", "blind")}
# and the reverse: a vision run from a blind policy, its first layer widened by zero columns for the terrain
# latent, so it starts acting as the blind policy (vbcom.vision_init)
UNFOLDED = {("blind", "vision")}


def init_sources(policy_type: str) -> list[str]:
    """The policy types whose checkpoints may start a `policy_type` run (train.py --init-from)."""
    same = {policy_type}.union(*(g for g in SAME_OBSERVATIONS if policy_type in g))
    return sorted(same | {src for src, dst in FOLDED | UNFOLDED if dst == policy_type})


def check_init_source(ckpt: dict, robot: str, policy_type: str, path: str | Path = "<checkpoint>") -> None:
    """Refuse --init-from weights of another robot, or of a policy type that sees other observations."""
    found = ckpt["meta"]
    problems = []
    if found.get("robot") != robot:
        problems.append(f"robot {found.get('robot')!r}, expected {robot!r}")
    source, valid = found.get("policy_type"), init_sources(policy_type)
    if source not in valid:
        problems.append(f"policy type {source!r}, expected one of {valid} (the same observations, a "
                        "perceptive policy for a blind run, or a blind policy for a vision run)")
    if problems:
        raise CheckpointMismatchError(f"checkpoint {path} cannot initialise this run: " + "; ".join(problems))


def check_compatible(ckpt: dict, expected_meta: dict, path: str | Path = "<checkpoint>",
                     keys: tuple[str, ...] = ("robot", "policy_type")) -> None:
    """Raise CheckpointMismatchError naming every field whose expected and found values differ (the meta
    `keys` and every observation size)."""
    found = ckpt["meta"]
    problems = []
    for key in keys:
        if found.get(key) != expected_meta[key]:
            problems.append(f"{key}: expected {expected_meta[key]!r}, found {found.get(key)!r}")
    for key, value in expected_meta["obs_dims"].items():
        got = found.get("obs_dims", {}).get(key)
        if got != value:
            problems.append(f"obs size '{key}': expected {value}, found {got}")
    if problems:
        raise CheckpointMismatchError(f"checkpoint {path} does not match the configuration: " + "; ".join(problems))


NETWORK_KEYS = ("actor_hidden_dims", "critic_hidden_dims", "terrain_encoder_dims", "velocity_estimator_dims",
                "return_estimator_dims", "activation", "obs_normalization")


def check_networks(ckpt: dict, policy: dict, path: str | Path = "<checkpoint>") -> None:
    """Refuse to resume into networks of another shape (torch's state-dict error would come only after
    the env is built, as a page of size mismatches); names each differing key and the --set that fits."""
    found = ckpt["config"].get("policy", {})
    diff = [k for k in NETWORK_KEYS if k in found and found[k] != policy.get(k)]
    if diff:
        parts = "; ".join(f"policy.{k} {found[k]!r} in the checkpoint, {policy.get(k)!r} here" for k in diff)
        sets = " ".join(f"--set policy.{k}={found[k]!r}".replace(" ", "").replace("--set", "--set ") for k in diff)
        raise CheckpointMismatchError(f"checkpoint {path} has other networks: {parts}; resume with {sets}")


@dataclass
class LoadedPolicy:
    """A trained policy rebuilt from its checkpoint; modules are in eval mode and TorchScript-scriptable."""

    path: Path
    robot: str
    policy_type: str  # 'vision' | 'blind' | 'noisy'
    cfg: dict  # the resolved experiment configuration it was trained with
    obs_dims: ObsDims
    iteration: int
    actor: ActorCore  # (proprio, proprio_history, heightmap) -> deterministic action mean
    return_estimator: ReturnEstimator  # (proprio_history) -> (N,)
    meta: dict | None = None  # the checkpoint's meta (robot, sizes; shipped ones: guard, card)
    env_curriculum: dict | None = None  # the env's curriculum state saved with it (infos["env_curriculum"])

    @property
    def regularisation_scale(self) -> float:
        """The weight of the regularisation terms in the reward it was trained on (its return estimator's
        units); see `regularisation_scale`."""
        return regularisation_scale(self.cfg, self.env_curriculum)

    @property
    def max_joint_speed(self) -> float | None:
        """The joint-speed guard calibrated for this policy and stored in its checkpoint (rad/s), if any."""
        guard = (self.meta or {}).get("guard") or {}
        value = guard.get("max_joint_speed")
        return float(value) if value is not None else None

    @property
    def velocity_estimator(self) -> VelocityEstimator:
        return self.actor.velocity_estimator

    @torch.no_grad()
    def act(self, obs) -> torch.Tensor:
        """Deterministic actions from an env observation TensorDict."""
        return self.actor(obs["proprio"], obs["proprio_history"], heightmap_or_empty(obs))


def robot_drift(loaded: LoadedPolicy) -> list[str]:
    """Robot settings (dotted keys of config.robot, reward weights left out) in which the checkpoint's robot
    differs from today's cfg/robot/<name>.yaml. The evaluation env is built from today's file, so its
    Rewards column pays every method the paper's weights; a policy trained before a change of the robot's
    dynamics, joints or gains would be evaluated on a robot it never met, and this names what changed."""
    import robots
    from robots.configclass import differing_keys, to_dict

    trained = {k: v for k, v in (loaded.cfg.get("robot") or {}).items() if k != "reward_weights"}
    today = {k: v for k, v in to_dict(robots.load(loaded.robot)).items() if k != "reward_weights"}
    return differing_keys(trained, today)


def _prefixed(state: dict, prefix: str) -> dict:
    return {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}


def regularisation_scale(cfg: dict, env_curriculum: dict | None) -> float:
    """The regularisation terms' weight in a checkpoint's training reward, from its resolved `cfg` and its
    saved env curriculum state: 1 without the regularisation curriculum, else its pin, its saved scale or
    its initial one."""
    reg = ((cfg.get("env") or {}).get("rewards") or {}).get("regularisation_curriculum") or {}
    if not reg.get("enabled", False):
        return 1.0
    if reg.get("pin_scale") is not None:
        return float(reg["pin_scale"])
    saved = (env_curriculum or {}).get("regularisation_curriculum")
    return float(saved["scale"] if saved else reg.get("initial_scale", 1.0))


def load_policy(path: str | Path, device: str = "cpu") -> LoadedPolicy:
    """Rebuild actor, velocity estimator and return estimator from a checkpoint, without an environment."""
    ckpt = load_checkpoint(path, map_location=device)
    meta, config = ckpt["meta"], ckpt["config"]
    policy_cfg = from_dict(PolicyCfg, config["policy"], f"{path}: config.policy")
    dims = ObsDims(**meta["obs_dims"])
    actor = build_core(policy_cfg, dims)
    actor.load_state_dict(_prefixed(ckpt["actor_state_dict"], "core."), strict=True)
    return_estimator = build_return_estimator(policy_cfg, dims)
    return_estimator.load_state_dict(ckpt["return_estimator_state_dict"], strict=True)
    return LoadedPolicy(
        path=Path(path),
        robot=meta["robot"],
        policy_type=meta["policy_type"],
        cfg=config,
        obs_dims=dims,
        iteration=int(ckpt["iter"]),
        actor=actor.to(device).eval(),
        return_estimator=return_estimator.to(device).eval(),
        meta=meta,
        env_curriculum=(ckpt.get("infos") or {}).get("env_curriculum"),
    )


def env_from_checkpoint(checkpoint: str | Path | LoadedPolicy, num_envs: int = 1, device: str = "cpu", seed: int = 0):
    """The ParkourEnv a checkpoint was trained in (its robot and resolved env configuration), for a
    notebook or a quick look: `env = env_from_checkpoint("runs/g1_vision/model_3000.pt", num_envs=4)`."""
    from envs.config import EnvCfg
    from envs.parkour_env import ParkourEnv
    from robots.configclass import from_dict
    from robots.robot_cfg import RobotCfg

    cfg = checkpoint.cfg if isinstance(checkpoint, LoadedPolicy) else load_checkpoint(checkpoint)["config"]
    env_cfg = from_dict(EnvCfg, cfg["env"], f"{getattr(checkpoint, 'path', checkpoint)}: config.env")
    robot = from_dict(RobotCfg, cfg["robot"], f"{getattr(checkpoint, 'path', checkpoint)}: config.robot")
    return ParkourEnv(env_cfg, robot, num_envs=num_envs, device=device, seed=seed)
