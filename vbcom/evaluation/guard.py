"""The joint-speed guard of VB-Com measured on a vision policy (play.py --calibrate-guard).

The paper does not switch "under conditions of high joint velocity"; the library's guard is the 99th
percentile of the vision policy's per-step largest joint speed on the evaluation terrains with clean
perception, so that a switch is held back on the vigorous 1 % of its own steps.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from tqdm import tqdm

from vbcom.evaluation.methods import MethodSpec, build_method
from vbcom.evaluation.protocol import EvalCfg
from vbcom.evaluation.runner import reseed, terrain_batches


def calibrate_guard(make_env: Callable[[], object], shared: dict, cfg: EvalCfg, out: Path, progress: bool) -> dict:
    """99th percentile of the vision policy's largest joint speed per step (rad/s), clean perception;
    `make_env()` builds the protocol's env (runner.batch_size robots); writes `out`/guard.json."""
    env = make_env()
    method = build_method(MethodSpec("vision"), shared, env.num_envs)
    speeds = []
    # the protocol's layout (EvalCfg.batch): every terrain x repeat in one batch, or one batch each
    for terrain, seed in tqdm(terrain_batches(cfg), desc="calibrating guard", disable=not progress):
        env.perception.set_noise("gaussian", 0.0)
        reseed(env, seed)
        env.set_eval_mode(level=cfg.terrain_level, terrain_type=terrain)
        obs, alive = env.get_observations(), torch.ones(env.num_envs, dtype=torch.bool)
        for _ in range(env.max_episode_length):
            obs, _, dones, _ = env.step(method.act(obs))
            # a robot done on this step was already reset: its joint state is the next episode's
            alive &= ~dones.bool()
            speeds.append(env.joint_vel.abs().amax(dim=1)[alive].numpy())
            if not alive.any():
                break
    s = np.concatenate(speeds)
    result = {"max_joint_speed_p99": float(np.percentile(s, 99)), "p50": float(np.percentile(s, 50)),
              "max": float(s.max()), "steps": int(s.size), "terrains": cfg.terrains, "repeats": cfg.repeats}
    out.mkdir(parents=True, exist_ok=True)
    (out / "guard.json").write_text(json.dumps(result, indent=2))
    return result
