"""Run the evaluation protocol on the real environment.

A batch fixes every robot on the evaluation row (terrain level `EvalCfg.terrain_level`) and the columns of
its terrain type, sets the evaluation noise, reseeds the env (the same spawns and commands for every
method), resets, and steps until every robot has finished one episode. Per-step values are recorded as the
episode's own (taken before the env's auto-reset): goals reached, collision, base speed, reward, failure.

`EvalCfg.batch` "terrains_repeats" (default) runs the terrains x repeats of one (method, noise, level) as
one batch of episodes x terrains x repeats robots and splits the record into one result per (terrain,
repeat); "setting" runs one batch of `episodes` robots per setting (repeat r with seed * 1000 + r). The
batched layout steps the physics of 9 settings at once instead of paying the per-step Python cost 9 times
(bench/eval_throughput.py measures both).

At noise level 0 every noise of the registry leaves the map unchanged (envs.perception.noises, tested per
noise), so the 0 % settings of all noise types are one run, that of the protocol's first noise type, whose
result is reported under each noise type's name: the tables and their pooling stay as they were (the
paper's protocol ran that one clean setting five times, 4 of its 20 settings per method).
"""
from __future__ import annotations

import copy
from typing import Callable, Optional

import torch
from tqdm import tqdm

from envs.config import EnvCfg
from envs.terrain.config import TerrainCfg
from robots.configclass import from_dict, to_dict
from vbcom.evaluation.methods import MethodSpec, build_method
from vbcom.evaluation.protocol import EvalCfg
from vbcom.evaluation.recorder import SettingRecorder
from vbcom.evaluation.report import SettingResult

FEATURE_KEYS = ("gap", "hurdle", "obstacle")  # TerrainCfg sections the evaluation takes from the paper


def eval_env_cfg(train_cfg: dict, eval_cfg: EvalCfg) -> EnvCfg:
    """The checkpoint's env configuration with evaluation settings: eval-mode perception, no curriculum
    (terrain or command), the paper's feature sizes (gaps, hurdles, obstacles) at every level, no training
    noise on the proprioception (envs.observations.ProprioNoiseCfg: off for evaluation; the only deficiency
    evaluated is the perception noise of the setting), the actor heightmap on (the composite needs it), the
    protocol's episode length, one fixed speed command (`command_lin_vel`), no pushes (the paper's
    tables are read without external disturbances) and the reward at the paper's full weights (no
    regularisation curriculum: the Rewards column is one yardstick for every checkpoint, whatever scale its
    training stopped at).

    What stays randomised, from the repeat's seed: the startup domain randomisation (friction, added mass,
    CoM offset), motor strength at each reset when configured, the spawn noise (init_state) and the
    perception delay/noise of the setting."""
    env = copy.deepcopy(train_cfg["env"])
    env["domain_rand"] = {**env.get("domain_rand", {}), "push_robots": False}
    env["commands"] = {**env.get("commands", {}),
                       "lin_vel_range": [float(eval_cfg.command_lin_vel)] * 2, "resampling_time_s": 0.0,
                       "curriculum": {**env.get("commands", {}).get("curriculum", {}), "enabled": False}}
    rewards = env.setdefault("rewards", {})
    rewards["regularisation_curriculum"] = {**rewards.get("regularisation_curriculum", {}), "enabled": False}
    env["perception"] = {**env.get("perception", {}), "mode": "eval", "eval_noise": "gaussian", "eval_level": 0.0}
    observations = env.setdefault("observations", {})
    observations["noise"] = {**observations.get("noise", {}), "enabled": False}
    env["curriculum"] = False
    env["heightmap_enabled"] = True
    groups = env.setdefault("observations", {}).setdefault("actor_groups", ["proprio", "heightmap"])
    if "heightmap" not in groups:
        env["observations"]["actor_groups"] = list(groups) + ["heightmap"]
    # the paper's features at every level (TerrainCfg's gap, hurdle and obstacle ranges): a training-time
    # feature curriculum (narrow or shallow gaps, low hurdles at low levels) must not make the evaluation's
    # courses easier, so tables of differently trained policies compare
    terrain = env.setdefault("terrain", {})
    paper = to_dict(TerrainCfg())
    for feature in FEATURE_KEYS:
        terrain[feature] = paper[feature]
    if eval_cfg.physics_threads is not None:
        env["sim"] = {**env.get("sim", {}), "num_threads": int(eval_cfg.physics_threads)}
    if eval_cfg.max_episode_s is not None:  # a fixed length: no stretching to the command
        env["episode_length_s"] = float(eval_cfg.max_episode_s)
        env["commands"]["episode_time_slack"] = 0.0
    return from_dict(EnvCfg, env, "evaluation env (checkpoint config)")


def reseed(env, seed: int) -> None:
    """Restart every random stream of the env so that a setting does not depend on what ran before."""
    env.seed_everything(seed)


class StepProbe:
    """The episode's own per-step values around one `env.step` (before the auto-reset of done robots).
    With `features`, also whether each robot is at a terrain feature when its action is chosen
    (`env.near_feature`: for the switching table's handover timing; VB-Com only)."""

    def __init__(self, env, features: bool = False):
        self.env = env
        self.features = features

    def before(self) -> None:
        m = self.env.metrics
        self.collisions = m.collision_steps.clone()
        self.speed_sum = m.speed_sum.clone()
        self.at_feature = self.env.near_feature() if self.features else None

    def after(self, rewards, dones, extras) -> dict:
        env, m = self.env, self.env.metrics
        collisions = m.collision_steps.clone()
        speed_sum = m.speed_sum.clone()
        goals = env.commands.goal_idx.clone()
        failed = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
        ep = extras.get("episode_metrics")
        if ep is not None:  # robots that finished: the counters were reset, use the closed episode's values
            ids = ep["env_id"]
            collisions[ids] = ep["collision_steps"]
            speed_sum[ids] = ep["mean_velocity"] * ep["episode_steps"].float()
            goals[ids] = ep["goals_reached"].to(goals.dtype)
            failed[ids] = ep["fell"].bool()
        return {"reward": rewards, "goals": goals, "collision": (collisions - self.collisions) > 0,
                "speed": speed_sum - self.speed_sum, "done": dones.bool(), "failed": failed,
                "at_feature": self.at_feature}


def run_setting(env, method, cfg: EvalCfg, terrain: str | list[str], noise: str, level: float,
                seed: int) -> SettingRecorder:
    """One batch of episodes of `method` at one noise and level: on one terrain type, or with a list, each
    robot on its own (vbcom.evaluation.runner.batch_terrains)."""
    env.perception.set_noise(noise, level)
    reseed(env, seed)
    env.set_eval_mode(level=cfg.terrain_level, terrain_type=terrain, record_episodes=True)
    method.reset(None)
    obs = env.get_observations()
    rec = SettingRecorder(env.num_envs, env.device)
    probe = StepProbe(env, features=method.diagnostics() is not None)
    for step in range(env.max_episode_length + 1):
        actions = method.act(obs)
        probe.before()
        obs, rewards, dones, extras = env.step(actions)
        rec.step(**probe.after(rewards, dones, extras), diagnostics=method.diagnostics(), actions=actions)
        done_ids = dones.nonzero(as_tuple=False).flatten()
        if done_ids.numel():
            method.reset(done_ids)
        if cfg.late_obstacle_step is not None and step + 1 == cfg.late_obstacle_step:
            env.drop_obstacle(rec.alive.nonzero(as_tuple=False).flatten(), cfg.late_obstacle_distance,
                              cfg.late_obstacle_size)
        if rec.all_done:
            break
    env.pop_episode_metrics()
    return rec


def settings_of(cfg: EvalCfg, spec: MethodSpec, uses_heightmap: bool) -> list[tuple[str, str, Optional[float], int]]:
    """(terrain, noise, level, repeat) of one method; a method without a heightmap runs once, noise 'none'."""
    noise_levels = [(n, lv) for n in cfg.noises for lv in cfg.levels] if uses_heightmap else [("none", None)]
    return [(t, n, lv, r) for t in cfg.terrains for (n, lv) in noise_levels for r in range(cfg.repeats)]


def batch_size(cfg: EvalCfg) -> int:
    """Robots of the evaluation env: one setting's episodes, or every terrain x repeat of them."""
    return cfg.episodes * (len(cfg.terrains) * cfg.repeats if cfg.batch == "terrains_repeats" else 1)


def batch_terrains(cfg: EvalCfg) -> tuple[list[tuple[str, int]], list[str]]:
    """((terrain, repeat) of each block of `episodes` robots, the terrain type of every robot)."""
    groups = [(t, r) for t in cfg.terrains for r in range(cfg.repeats)]
    return groups, [t for t, _ in groups for _ in range(cfg.episodes)]


def terrain_batches(cfg: EvalCfg) -> list[tuple[str | list[str], int]]:
    """(terrain type, or one per robot; env seed) of the batches that cover every terrain x repeat once."""
    if cfg.batch == "terrains_repeats":
        return [(batch_terrains(cfg)[1], cfg.seed * 1000)]
    return [(t, cfg.seed * 1000 + r) for t in cfg.terrains for r in range(cfg.repeats)]


def _columns(values: dict | None, block: slice) -> dict | None:
    """The robots `block` of recorded (S, N) / (N,) arrays."""
    if values is None:
        return None
    return {k: (v[:, block] if v.ndim == 2 else v[block]) for k, v in values.items()}


def evaluate(cfg: EvalCfg, specs: list[MethodSpec], shared: dict, make_env: Callable[[], object],
             progress: bool = True) -> list[SettingResult]:
    """Every setting of every method; `shared` maps roles to LoadedPolicy; `make_env()` builds the env
    with `batch_size(cfg)` robots. Returns one result per (method, terrain, noise, level, repeat) in either
    batch layout."""
    env = make_env()
    if env.num_envs != batch_size(cfg):
        raise ValueError(f"the evaluation env has {env.num_envs} robots, the protocol's batch {batch_size(cfg)} "
                         f"(batch {cfg.batch!r}: vbcom.evaluation.runner.batch_size)")
    methods = [(spec, build_method(spec, shared, env.num_envs)) for spec in specs]

    def record(method, terrain, noise, level, seed) -> tuple[dict, dict | None]:
        rec = run_setting(env, method, cfg, terrain, noise if noise != "none" else "gaussian",
                          level if level is not None else 0.0, seed=seed)
        return rec.arrays(), rec.trace()

    if cfg.batch == "setting":  # setting = (terrain, noise, level, repeat), SettingResult's order
        jobs = [(spec, m, s) for spec, m in methods for s in settings_of(cfg, spec, m.uses_heightmap)]
        ran = _run_once(jobs, lambda s: (s[0], *clean_setting(cfg, s[1], s[2]), s[3]),
                        lambda m, s: record(m, s[0], s[1], s[2], cfg.seed * 1000 + s[3]), progress)
        return [SettingResult(spec.label, spec.kind, *setting, *result) for spec, setting, result in ran]

    groups, per_robot = batch_terrains(cfg)
    jobs = [(spec, m, nl) for spec, m in methods
            for nl in dict.fromkeys((n, lv) for _, n, lv, _ in settings_of(cfg, spec, m.uses_heightmap))]
    ran = _run_once(jobs, lambda s: clean_setting(cfg, *s), lambda m, s: record(m, per_robot, *s, cfg.seed * 1000),
                    progress)
    results = []
    for spec, (noise, level), (arrays, trace) in ran:
        for g, (terrain, repeat) in enumerate(groups):
            block = slice(g * cfg.episodes, (g + 1) * cfg.episodes)
            results.append(SettingResult(spec.label, spec.kind, terrain, noise, level, repeat,
                                         _columns(arrays, block), _columns(trace, block)))
    return results


def clean_setting(cfg: EvalCfg, noise: str, level: Optional[float]) -> tuple[str, Optional[float]]:
    """The (noise, level) whose run stands for this one: at level 0 that of the protocol's first noise type
    (every noise leaves the map unchanged at 0 %: module docstring); otherwise itself."""
    return (cfg.noises[0], 0.0) if level == 0.0 and noise != "none" else (noise, level)


def _run_once(jobs: list, key_of: Callable, run: Callable, progress: bool) -> list:
    """(spec, setting, run(method, setting)) for every (spec, method, setting) of `jobs`, in their order; jobs
    of one method whose settings have the same key_of(setting) share one run, that of the first of them."""
    keyed = [(spec, method, setting, (id(spec), key_of(setting))) for spec, method, setting in jobs]
    first: dict = {}
    for spec, method, setting, key in keyed:
        first.setdefault(key, (method, setting))
    done = {key: run(method, setting)
            for key, (method, setting) in tqdm(first.items(), desc="evaluation", disable=not progress)}
    return [(spec, setting, done[key]) for spec, _, setting, key in keyed]
