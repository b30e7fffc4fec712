"""How well a return estimator predicts the return its own policy then collects, on the evaluation courses.

VB-Com acts on the comparison of two estimates, G_v > G_b; that says the vision policy would collect more
only if both estimators are unbiased in one unit. The estimator learns the target its checkpoint names
(`train.estimators.return_target`: the paper's lambda-weighted window of GAE returns over [t, t + T], or
the Monte-Carlo ablation's discounted reward sum over that window; `vbcom.return_targets`). Its realised
counterpart here: the policy acts alone on
the protocol's terrains at the protocol's level (deterministic actions; clean perception, or each of the
protocol's noises and levels when asked: does the vision estimate fall when a misleading map makes the
vision policy collect less, the fall VB-Com's switch needs to see?), the reward is
the checkpoint's own: its robot configuration's reward weights (a `--set robot.reward_weights.*` of its run
included) and its regularisation weight, the units its estimator learnt (play.py's Table I instead scores
every method with the robot YAML's weights at full regularisation, the paper's table), the discounted
return-to-go G_n = sum_k gamma^k r_{n+k} runs to the episode's end and stands for the GAE return, and the
target is computed from it and the rewards by the same `compute_return_targets` as in training (T,
lambda and gamma of the checkpoint).

A failure ends the return (training does not bootstrap it either). A time-out or a completed course is
bootstrapped in training, so there the realised sum is cut short: the steps less than `tail` steps before
such an end are left out, `tail` = the steps after which gamma^k falls below `tail_discount`. Only each
robot's first episode counts (the one the reseeded batch laid out).

Reported per terrain and pooled: mean estimate, mean realised target, bias (their mean difference), the
least-squares slope of the estimate on the target and their correlation: a slope well below 1 means the
estimator sees little of what decides the return (it reads proprioception only), a bias that differs
between the two policies shifts the composite's choice by that much.
"""
from __future__ import annotations

import dataclasses
import math

import torch

from vbcom.return_targets import compute_return_targets


def discounted_returns(rewards: torch.Tensor, dones: torch.Tensor, gamma: float) -> torch.Tensor:
    """(L, N) return-to-go sum_k gamma^k r_{t+k}, each cut after the step whose `dones` is set."""
    if rewards.shape != dones.shape or rewards.dim() != 2:
        raise ValueError(f"expected time-major (L, N) rewards and dones, got {tuple(rewards.shape)} and "
                         f"{tuple(dones.shape)}")
    out = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    keep = 1.0 - dones.float()
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = rewards[t] + gamma * keep[t] * running
        out[t] = running
    return out


def tail_steps(gamma: float, tail_discount: float) -> int:
    """Steps k after which gamma^k < tail_discount: how far before a cut end the realised sum is short."""
    if not 0.0 < gamma < 1.0 or not 0.0 < tail_discount < 1.0:
        raise ValueError(f"need 0 < gamma < 1 and 0 < tail_discount < 1, got {gamma}, {tail_discount}")
    return int(math.ceil(math.log(tail_discount) / math.log(gamma)))


def valid_steps(first_episode: torch.Tensor, cut_end: torch.Tensor, tail: int) -> torch.Tensor:
    """(L, N) bool: steps of the first episode not within `tail` steps before (or at) a cut (bootstrapped) end.

    `first_episode[t, n]`: step t belongs to robot n's first episode; `cut_end[t, n]`: that episode ended at
    step t by a time-out or success (its return continues past the episode in training)."""
    valid = first_episode.clone().bool()
    hits = (cut_end.bool() & first_episode.bool()).nonzero(as_tuple=False)
    for t, n in hits.tolist():
        valid[max(0, t - tail + 1): t + 1, n] = False
    return valid


def accuracy_stats(estimates: torch.Tensor, targets: torch.Tensor, mask: torch.Tensor) -> dict:
    """Mean estimate and target, bias, slope of estimate on target, correlation, step count over `mask`."""
    e, g = estimates[mask].double(), targets[mask].double()
    n = int(e.numel())
    if n < 2:
        return {"estimate": float("nan"), "realised": float("nan"), "bias": float("nan"), "slope": float("nan"),
                "correlation": float("nan"), "steps": n}
    de, dg = e - e.mean(), g - g.mean()
    var_g, var_e = float((dg * dg).mean()), float((de * de).mean())
    cov = float((de * dg).mean())
    slope = cov / var_g if var_g > 0 else float("nan")
    corr = cov / math.sqrt(var_g * var_e) if var_g > 0 and var_e > 0 else float("nan")
    return {"estimate": float(e.mean()), "realised": float(g.mean()), "bias": float((e - g).mean()),
            "slope": slope, "correlation": corr, "steps": n}


def training_reward_env(loaded, eval_cfg, num_envs: int):
    """The evaluation env of `loaded` that pays its training reward: the checkpoint's robot configuration
    (reward weights as trained) and regularisation weight (`env_cfg_at_training_weight`)."""
    from envs.parkour_env import ParkourEnv
    from robots.configclass import from_dict
    from robots.robot_cfg import RobotCfg

    robot = from_dict(RobotCfg, loaded.cfg["robot"], f"{loaded.path}: config.robot")
    return ParkourEnv(env_cfg_at_training_weight(loaded, eval_cfg), robot, num_envs=num_envs, device="cpu",
                      seed=eval_cfg.seed)


def env_cfg_at_training_weight(loaded, eval_cfg):
    """The evaluation env of `loaded` with its reward at the checkpoint's regularisation weight (pinned)."""
    from vbcom.evaluation.runner import eval_env_cfg

    env_cfg = eval_env_cfg(loaded.cfg, eval_cfg)
    pinned = dataclasses.replace(env_cfg.rewards.regularisation_curriculum, enabled=True,
                                 pin_scale=float(loaded.regularisation_scale))
    return dataclasses.replace(env_cfg, rewards=dataclasses.replace(env_cfg.rewards, regularisation_curriculum=pinned))


def noise_settings(eval_cfg, explicit: bool) -> list[tuple[str, float]]:
    """(noise, level) at which a map-reading policy is measured: clean perception unless the protocol's
    noises and levels were asked for (`explicit`: play.py's --noise or --levels), then each of them."""
    if not explicit:
        return [("gaussian", 0.0)]
    return [(n, float(lv)) for n in eval_cfg.noises for lv in eval_cfg.levels]


def measure(loaded, role: str, eval_cfg, tail_discount: float = 0.05, progress: bool = False,
            noise: str = "gaussian", level: float = 0.0) -> dict:
    """Return-estimator accuracy of `loaded` acting alone as `role` (vision, blind or noisy) on the protocol's
    terrains x repeats at its terrain level, its map under `noise` at `level` (clean by default):
    {terrain: stats, "all": stats, plus the settings used}."""
    return measure_settings(loaded, role, eval_cfg, [(noise, level)], tail_discount, progress)[0]


@torch.no_grad()
def measure_settings(loaded, role: str, eval_cfg, settings: list[tuple[str, float]], tail_discount: float = 0.05,
                     progress: bool = False) -> list[dict]:
    """`measure` at each (noise, level) of `settings`, on the same courses (each batch reseeded alike), so
    that the rows compare one policy's estimates and returns as its map degrades. A policy that reads no
    map is measured once (noise 'none'): noise cannot change what it does."""
    from vbcom.evaluation.methods import MethodSpec, build_method
    from vbcom.evaluation.runner import batch_size

    env = training_reward_env(loaded, eval_cfg, batch_size(eval_cfg))
    method = build_method(MethodSpec(role), {role: loaded}, env.num_envs)
    if not method.uses_heightmap:
        settings = [("none", None)]
    return [_measure_one(env, method, loaded, role, eval_cfg, noise, level, tail_discount, progress)
            for noise, level in settings]


def _measure_one(env, method, loaded, role, eval_cfg, noise, level, tail_discount, progress) -> dict:
    from tqdm import tqdm

    from vbcom.evaluation.runner import reseed, terrain_batches
    from vbcom.vbcom_policy import cfg_get, checkpoint_period

    gamma = float(cfg_get(loaded.cfg, "train.algorithm.gamma"))
    lam = float(cfg_get(loaded.cfg, "train.estimators.lam"))
    horizon = checkpoint_period(loaded)
    target_kind = str(cfg_get(loaded.cfg, "train.estimators.return_target"))
    tail = tail_steps(gamma, tail_discount)
    est, tgt, mask, kinds = [], [], [], []
    label = map_label({"noise": noise, "level": level})
    for terrain, seed in tqdm(terrain_batches(eval_cfg), desc=f"return accuracy ({role}, {label})",
                              disable=not progress):
        env.perception.set_noise(*(("gaussian", 0.0) if level is None else (noise, level)))
        reseed(env, seed)
        env.set_eval_mode(level=eval_cfg.terrain_level, terrain_type=terrain)
        obs = env.get_observations()
        first = torch.ones(env.num_envs, dtype=torch.bool)
        rows = {"g": [], "r": [], "d": [], "cut": [], "first": []}
        for _ in range(env.max_episode_length + 1):
            rows["g"].append(loaded.return_estimator(obs["proprio_history"]).reshape(-1))
            obs, rewards, dones, extras = env.step(method.act(obs))
            rows["r"].append(rewards)
            rows["d"].append(dones.float())
            rows["cut"].append(extras["time_outs"].bool() & dones.bool())
            rows["first"].append(first.clone())
            first &= ~dones.bool()
            if not first.any():
                break
        g, r, d, cut, first_ep = (torch.stack(rows[k]) for k in ("g", "r", "d", "cut", "first"))
        est.append(g)
        # the first episode ends inside the rollout, so nothing past the rollout's end is ever kept
        tgt.append(compute_return_targets(target_kind, returns=discounted_returns(r, d, gamma), rewards=r, dones=d,
                                          last_values=torch.zeros_like(r[0]), horizon=horizon, lam=lam,
                                          gamma=gamma))
        mask.append(valid_steps(first_ep, cut, tail))
        kinds += terrain if isinstance(terrain, list) else [terrain] * env.num_envs
    length = max(x.shape[0] for x in est)

    def side_by_side(xs):  # batches of different lengths: pad with masked-out steps, robots side by side
        return torch.cat([torch.nn.functional.pad(x, (0, 0, 0, length - x.shape[0])) for x in xs], dim=1)

    est, tgt, mask = side_by_side(est), side_by_side(tgt), side_by_side([m.float() for m in mask]).bool()
    result = {"role": role, "checkpoint": str(loaded.path), "regularisation_scale": loaded.regularisation_scale,
              "terrain_level": eval_cfg.terrain_level, "noise": noise, "level": level, "return_target": target_kind,
              "gamma": gamma, "lambda": lam, "period": horizon, "tail_steps": tail}
    for terrain in dict.fromkeys(kinds):
        cols = torch.tensor([k == terrain for k in kinds])
        result[terrain] = accuracy_stats(est[:, cols], tgt[:, cols], mask[:, cols])
    result["all"] = accuracy_stats(est, tgt, mask)
    return result


def map_label(result: dict) -> str:
    """What the policy's map was in a `measure` result: 'clean', 'no map' or '<noise> <level>'."""
    if result.get("level") is None:
        return "no map" if result.get("noise") == "none" else "clean"
    return "clean" if result["level"] == 0.0 else f"{result['noise']} {result['level']:g}"


STAT_COLUMNS = ("estimate", "realised", "bias", "slope", "correlation", "steps")


def stat_groups(result: dict) -> list[str]:
    """The terrains of a `measure` result, then "all": the keys that hold statistics."""
    return [k for k, v in result.items() if isinstance(v, dict)]


def table(results: list[dict]) -> str:
    """Markdown: one row per (policy, terrain, pooled) with the accuracy statistics."""
    lines = ["| Policy | Map | Terrain | " + " | ".join(c.capitalize() for c in STAT_COLUMNS) + " |",
             "|---|---|---|" + "---|" * len(STAT_COLUMNS)]
    for res in results:
        for key in stat_groups(res):
            s = res[key]
            cells = [f"{s[c]:.3f}" if c != "steps" else str(s[c]) for c in STAT_COLUMNS]
            lines.append(f"| {res['role']} (x{res['regularisation_scale']:.3g}) | {map_label(res)} | {key} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_report(results: list[dict], out) -> dict:
    """return_accuracy.json, return_accuracy.md and figures/return_accuracy.png in `out`; their paths."""
    from pathlib import Path
    import json

    from vbcom import plots

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    level = results[0]["terrain_level"] if results else None
    md = (f"# Return-estimator accuracy (TL {level}, each policy alone)\n\n"
          "Map: the perception each policy acted on (the same courses in every row of a policy). "
          "Estimate: the policy's own G^e; realised: the same lambda window of its discounted returns, the "
          "checkpoint's own reward (its reward weights and regularisation weight; "
          "vbcom/evaluation/return_accuracy.py).\n\n" + table(results) + "\n")
    paths = {"accuracy_json": out / "return_accuracy.json", "accuracy_md": out / "return_accuracy.md"}
    paths["accuracy_json"].write_text(json.dumps(results, indent=2))
    paths["accuracy_md"].write_text(md)
    paths["fig_accuracy"] = plots.plot_return_accuracy(results, out / "figures" / "return_accuracy.png")
    return paths
