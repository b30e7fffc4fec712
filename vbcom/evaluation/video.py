"""A video of a few robots of one evaluation setting, side by side, each labelled with the policy acting
(VB-Com: vision or blind at every step), so a user can see what the table says (`play.py --video`).

One batch of the setting runs as in the protocol's "setting" layout (`runner.run_setting`, seed * 1000,
its terrain and noise); the first `robots` robots are rendered until each has ended its first episode
(or the episode length).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from vbcom.evaluation.methods import MethodSpec, build_method
from vbcom.evaluation.runner import reseed

LABEL_COLOURS = {"vision": (40, 110, 220), "blind": (230, 120, 30)}


def _label(frame: np.ndarray, text: str, colour) -> np.ndarray:
    """`text` on a coloured band across the top of the frame (PIL's default font)."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    draw.rectangle([0, 0, frame.shape[1], 16], fill=colour)
    draw.text((4, 2), text, fill=(255, 255, 255))
    return np.asarray(img)


def active_policy_labels(method, num: int, default: str) -> list[str]:
    """Per robot: 'vision' / 'blind' for VB-Com (its switching state), else the method's own name."""
    diag = method.diagnostics()
    if diag is not None and "use_vision" in diag:
        return ["vision" if bool(v) else "blind" for v in diag["use_vision"][:num]]
    return [default] * num


def record_setting(make_env, spec: MethodSpec, shared: dict, cfg, terrain: str, noise: str, level: float,
                   path: str | Path, robots: int = 3, width: int = 320, height: int = 240) -> Path:
    """Run one setting and write the video of its first `robots` robots to `path` (.mp4 or .gif)."""
    from envs.render import RobotRenderer, record

    env = make_env()
    try:
        method = build_method(spec, shared, env.num_envs)
        robots = min(int(robots), env.num_envs)
        env.perception.set_noise(noise, level if method.uses_heightmap else 0.0)
        reseed(env, cfg.seed * 1000)
        env.set_eval_mode(level=cfg.terrain_level, terrain_type=terrain)
        method.reset(None)
        renderers = [RobotRenderer(env.backend, sim=i, track_body=env.robot.base_body, width=width, height=height)
                     for i in range(robots)]
        title = f"{spec.label}, {terrain}, {noise} {round(100 * level)}%"
        alive = torch.ones(robots, dtype=torch.bool)
        frames, obs = [], env.get_observations()
        try:
            for _ in range(env.max_episode_length):
                action = method.act(obs)
                labels = active_policy_labels(method, robots, spec.label)
                tiles = []
                for i, r in enumerate(renderers):
                    text = f"{title} | robot {i}: {labels[i] if alive[i] else 'episode over'}"
                    tiles.append(_label(r.frame(), text, LABEL_COLOURS.get(labels[i], (90, 90, 90))))
                frames.append(np.concatenate(tiles, axis=1))
                obs, _, dones, _ = env.step(action)
                alive &= ~dones[:robots].bool()
                done_ids = dones.nonzero(as_tuple=False).flatten()
                if done_ids.numel():
                    method.reset(done_ids)
                if not alive.any():
                    break
        finally:
            for r in renderers:
                r.close()
        return record(frames, path, fps=round(1.0 / env.dt))
    finally:
        env.close()
