"""The shipped checkpoints (checkpoints/g1/*.pt) load and act: shapes, finite actions, VBComPolicy over 50 env
steps. On the real files when they are in the checkout; otherwise on tiny slim checkpoints made here (an
untrained runner's checkpoint through vbcom.shipping.write_slim), so the same checks always run."""
from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch

from vbcom.checkpoint import OPTIMIZER_KEYS, load_policy
from vbcom.shipping import MAX_SHIPPED_BYTES, ROLES, shipped_checkpoints, write_slim

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "checkpoints" / "g1"


@pytest.fixture(scope="module")
def shipped(tmp_path_factory) -> dict[str, Path]:
    found = shipped_checkpoints(SHIPPED)
    if found:
        assert {"vision", "blind"} <= set(found), f"{SHIPPED} ships {sorted(found)}: vision and blind belong together"
        return found
    from tiny_checkpoint import tiny_checkpoint

    out = tmp_path_factory.mktemp("shipped")
    made = {}
    for seed, role in enumerate(("vision", "blind")):
        full = tiny_checkpoint("g1", role, out / f"full_{role}.pt", seed)
        made[role] = write_slim(full, out / "g1" / f"{role}.pt")
    return made


def _env(loaded, num_envs=2):
    """The policy's own env configuration with a small terrain grid (seconds to build) and eval settings."""
    import robots
    from envs.parkour_env import ParkourEnv
    from vbcom.evaluation.protocol import load_eval_cfg
    from vbcom.evaluation.runner import eval_env_cfg

    cfg = copy.deepcopy(loaded.cfg)
    cfg["env"]["terrain"].update(num_rows=2, num_cols=4, max_init_level=1)
    eval_cfg = load_eval_cfg(REPO / "cfg" / "eval" / "smoke.yaml", {}, {})
    return ParkourEnv(eval_env_cfg(cfg, eval_cfg), robots.load(loaded.robot), num_envs=num_envs, seed=0)


def test_files_are_slim_small_and_safe_to_load(shipped):
    for role, path in shipped.items():
        assert path.stat().st_size <= MAX_SHIPPED_BYTES, path
        raw = torch.load(path, map_location="cpu", weights_only=True)  # no code can run from a shipped file
        assert not any(k in raw for k in OPTIMIZER_KEYS), f"{path} carries optimiser state"
        assert raw["meta"]["policy_type"] == role and raw["meta"]["robot"] == "g1"
        assert role in ROLES


def test_each_policy_acts_with_the_env_shapes(shipped):
    for role, path in shipped.items():
        loaded = load_policy(path)
        env = _env(loaded)
        obs = env.get_observations()
        assert loaded.obs_dims.proprio == obs["proprio"].shape[1]
        assert loaded.obs_dims.proprio_history == obs["proprio_history"].shape[1]
        expected_hm = 0 if role == "blind" else obs["heightmap"].shape[1]
        assert loaded.obs_dims.heightmap == expected_hm
        actions = loaded.act(obs)
        assert actions.shape == (2, env.num_actions) and torch.isfinite(actions).all(), role
        with torch.no_grad():
            g = loaded.return_estimator(obs["proprio_history"])
        assert g.reshape(-1).shape == (2,) and torch.isfinite(g).all()
        env.close()


def test_vbcom_policy_runs_fifty_env_steps(shipped):
    from vbcom.vbcom_policy import VBComPolicy

    policy = VBComPolicy.from_checkpoints(shipped["vision"], shipped["blind"], num_envs=2).eval()
    vision = load_policy(shipped["vision"])
    if shipped["vision"].parent == SHIPPED:  # the library's own files: the calibrated guard ships with them
        assert vision.max_joint_speed is not None, f"{shipped['vision']} has no joint-speed guard (ship.py stores it)"
    if vision.max_joint_speed is not None:  # a stored guard is what the composite uses by default
        assert policy.rule.max_joint_speed == pytest.approx(vision.max_joint_speed)
    env = _env(vision)
    obs = env.get_observations()
    chosen = []
    for _ in range(50):
        with torch.no_grad():
            actions = policy(obs["proprio"], obs["proprio_history"], obs["heightmap"])
        assert actions.shape == (2, env.num_actions) and torch.isfinite(actions).all()
        diag = policy.diagnostics()
        assert torch.isfinite(diag["g_v"]).all() and torch.isfinite(diag["g_b"]).all()
        chosen.append(diag["use_vision"].clone())
        obs, rewards, dones, _ = env.step(actions)
        assert torch.isfinite(rewards).all()
        if dones.any():
            policy.reset(dones.nonzero().flatten())
    assert len(chosen) == 50
    env.close()


def test_shipped_checkpoints_were_trained_on_todays_robot(shipped):
    # play.py evaluates them on cfg/robot/g1.yaml: their robot may differ from it only in reward weights
    from vbcom.checkpoint import robot_drift

    for role, path in shipped.items():
        assert robot_drift(load_policy(path)) == [], role
