"""Slim checkpoints: what ships with the library in checkpoints/<robot>/{vision,blind,noisy}.pt.

A slim checkpoint is a training checkpoint (vbcom.checkpoint) without the three optimiser states: the
weights of actor (with its velocity estimator and observation normalisers), critic (with its normaliser)
and return estimator, the resolved configuration, meta, the iteration count, the adaptive learning
rate and the env's curriculum state (infos["env_curriculum"]). So it is small (the limit is MAX_SHIPPED_BYTES), `load_policy` and `VBComPolicy.from_checkpoints`
read it like any checkpoint, and `train.py --resume` continues from it with fresh optimisers.
Its meta adds `card` (the model-card facts, vbcom.model_card) and, for a vision policy, `guard`: the
joint-speed guard calibrated from it (`play.py --calibrate-guard`), which VBComPolicy uses by default.
Everything in it is plain data and tensors, so `torch.load(..., weights_only=True)` reads it.
"""
from __future__ import annotations

from pathlib import Path

from vbcom.checkpoint import load_checkpoint, save_checkpoint

ROLES = ("vision", "blind", "noisy")  # file names in checkpoints/<robot>/: <role>.pt
MAX_SHIPPED_BYTES = 10 * 1024 * 1024  # the limit per shipped file
KEPT_KEYS = ("actor_state_dict", "critic_state_dict", "return_estimator_state_dict", "learning_rate")


def shipped_path(folder: str | Path, role: str) -> Path:
    if role not in ROLES:
        raise ValueError(f"unknown policy role '{role}'; valid roles: {list(ROLES)}")
    return Path(folder) / f"{role}.pt"


def shipped_checkpoints(folder: str | Path) -> dict[str, Path]:
    """role -> path of the shipped checkpoints present in `folder` (checkpoints/<robot>/)."""
    return {role: shipped_path(folder, role) for role in ROLES if shipped_path(folder, role).is_file()}


def slim_payload(ckpt: dict) -> tuple[dict, dict]:
    """(state, meta) of a slim copy of a loaded checkpoint: the optimiser states and rsl-rl's infos dropped."""
    missing = [k for k in KEPT_KEYS[:3] if k not in ckpt]
    if missing:
        raise ValueError(f"checkpoint lacks {missing}: not a VB-Com training checkpoint")
    state = {k: ckpt[k] for k in KEPT_KEYS if k in ckpt}
    # guard and card are stale for a new file; the resumed file's card is folded into the new one
    meta = {k: v for k, v in ckpt["meta"].items() if k not in ("guard", "card", "resumed_card")}
    return state, meta


def slim_infos(ckpt: dict) -> dict | None:
    """What a slim copy keeps of the checkpoint's infos: the env's learning progress (command and
    regularisation curricula, terrain rows; a few KiB), so that a resume from it carries on where it was."""
    curriculum = (ckpt.get("infos") or {}).get("env_curriculum")
    return {"env_curriculum": curriculum} if curriculum else None


def write_slim(source: str | Path, dest: str | Path, card: dict | None = None, guard: dict | None = None) -> Path:
    """Write the slim copy of the checkpoint `source` to `dest` (atomic); refuse one over MAX_SHIPPED_BYTES."""
    ckpt = load_checkpoint(source)
    state, meta = slim_payload(ckpt)
    if card is not None:
        meta["card"] = card
    if guard is not None:
        meta["guard"] = guard
    path = save_checkpoint(dest, state, ckpt["config"], meta, int(ckpt["iter"]), slim_infos(ckpt))
    check_size(path)
    return path


def check_size(path: Path) -> None:
    size = path.stat().st_size
    if size > MAX_SHIPPED_BYTES:
        path.unlink()
        raise ValueError(f"{path}: {size:,} bytes, over the {MAX_SHIPPED_BYTES:,}-byte limit of a shipped "
                         "checkpoint (smaller networks, or do not ship it)")


def guard_record(result: dict, iteration: int) -> dict:
    """The stored guard: play.py's calibration result (p99 as max_joint_speed) and the iteration it measured."""
    record = {"max_joint_speed": float(result["max_joint_speed_p99"]), "iteration": int(iteration)}
    record.update({k: result[k] for k in ("p50", "max", "steps", "terrains", "repeats") if k in result})
    return record


def store_guard(path: str | Path, result: dict) -> Path:
    """Store a calibration result (play.py --calibrate-guard) in the meta of the vision checkpoint `path`,
    rewriting it atomically with everything else unchanged; VBComPolicy then uses it by default."""
    ckpt = load_checkpoint(path)
    if ckpt["meta"].get("policy_type") != "vision":
        raise ValueError(f"{path}: the guard is stored in a vision checkpoint, this one is "
                         f"'{ckpt['meta'].get('policy_type')}'")
    state = {k: v for k, v in ckpt.items() if k not in ("format", "iter", "config", "meta", "infos")}
    meta = dict(ckpt["meta"], guard=guard_record(result, int(ckpt["iter"])))
    return save_checkpoint(path, state, ckpt["config"], meta, int(ckpt["iter"]), ckpt.get("infos"))
