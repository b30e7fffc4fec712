"""`EvalCfg`: the evaluation protocol (values in cfg/eval/paper.yaml and cfg/eval/smoke.yaml).

The paper's protocol: every method x noise type x noise level x terrain x repeat runs `episodes` episodes
at the maximum terrain level. Methods that never read the heightmap (blind) run once per terrain and
repeat, without noise: their row does not depend on the level. `batch` chooses how settings share a
simulation batch: "terrains_repeats" (default) runs the terrains x repeats of one (method, noise, level)
side by side (num_envs = episodes x terrains x repeats), "setting" one batch per setting (num_envs =
episodes), the layout of the results before 2026-12-16.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from envs.perception.noises import NOISES
from robots.configclass import from_dict, load_yaml

METHOD_KINDS = ("vbcom", "vision", "blind", "noisy", "alternating")  # what each needs: see vbcom.evaluation.methods
EVAL_TERRAINS = ("gap", "hurdle", "obstacle", "flat")
ABLATIONS = ("none", "alpha", "period")
BATCHES = ("terrains_repeats", "setting")


def check_choice(what: str, value: str, valid) -> None:
    if value not in valid:
        raise ValueError(f"unknown {what} '{value}'; valid {what}s: {list(valid)}")


@dataclass
class EvalCfg:
    methods: list[str] = field(default_factory=lambda: ["vbcom", "vision", "blind", "noisy"])
    noises: list[str] = field(default_factory=lambda: ["gaussian", "forward", "lateral", "floating", "zero"])
    levels: list[float] = field(default_factory=lambda: [0.0, 0.3, 0.7, 1.0])  # noise levels in [0, 1]
    terrains: list[str] = field(default_factory=lambda: ["gap", "hurdle", "obstacle"])
    repeats: int = 3  # independent repetitions (seeds) of every setting: mean +- std over these
    episodes: int = 10  # episodes per setting, run as one batch (num_envs = episodes)
    terrain_level: float = 1.0  # normalised terrain level of the evaluation courses (the paper: maximum)
    # a difficulty curve instead: the protocol once at each of these levels (vbcom/evaluation/level_sweep.py,
    # play.py --terrain-levels); null = the one terrain_level above
    terrain_levels: Optional[list[float]] = None
    max_episode_s: Optional[float] = None  # s, a fixed episode length; null = as in training (stretched to v_c)
    # m/s, the speed command v_c of every evaluation episode (training draws it from a range): 0.75, just
    # above the paper's reported average velocity of VB-Com (0.71 m/s), which includes slow-downs
    command_lin_vel: float = 0.75
    # terrains_repeats: the terrains x repeats of one (method, noise, level) in one batch, env seed `seed * 1000`,
    # repeat r = robots [r * episodes, (r + 1) * episodes) of each terrain's block (their own spawns, DR draws,
    # delays); setting: one batch of `episodes` robots per setting, repeat r with env seed `seed * 1000 + r`.
    # Either way every method sees the same courses and spawns.
    batch: str = "terrains_repeats"
    seed: int = 0
    ablation: str = "none"  # none | alpha (alphas below) | period (VB-Com pairs given to play.py --variant)
    alphas: list[Optional[float]] = field(default_factory=lambda: [2.0, 0.5, 0.1, None])  # null = no threshold
    # the late-obstacle scenario: an obstacle dropped `late_obstacle_distance` m ahead of every robot at
    # `late_obstacle_step` policy steps (once per episode), felt before it is seen; off when null
    late_obstacle_step: Optional[int] = None
    late_obstacle_distance: float = 1.0  # m ahead along the heading
    late_obstacle_size: list[float] = field(default_factory=lambda: [0.3, 0.6, 1.6])  # m (x, y, z) full size
    trace_steps: int = 150  # steps of G_v / G_b / phase kept for the returns figure (150 = 3 s)
    # MuJoCo threads of the evaluation env; null = the checkpoint's env.sim.num_threads (a training run's
    # choice, often 1 next to other runs): the batched layout's 90 robots use 2 cores well
    physics_threads: Optional[int] = None

    def __post_init__(self) -> None:
        for m in self.methods:
            check_choice("method", m, METHOD_KINDS)
        for n in self.noises:
            check_choice("noise type", n, sorted(NOISES))
        for t in self.terrains:
            check_choice("terrain", t, EVAL_TERRAINS)
        check_choice("ablation", self.ablation, ABLATIONS)
        check_choice("batch layout", self.batch, BATCHES)
        for lv in self.levels:
            if not 0.0 <= lv <= 1.0:
                raise ValueError(f"noise level {lv} is outside [0, 1]; valid levels are 0.0 .. 1.0")
        if not 0.0 <= self.terrain_level <= 1.0:
            raise ValueError(f"terrain_level {self.terrain_level} is outside [0, 1]")
        if self.terrain_levels is not None:
            if not self.terrain_levels or any(not 0.0 <= tl <= 1.0 for tl in self.terrain_levels):
                raise ValueError(f"terrain_levels {self.terrain_levels}: give one or more terrain levels in [0, 1]")
            if len(set(self.terrain_levels)) != len(self.terrain_levels):
                raise ValueError(f"terrain_levels {self.terrain_levels} names a level twice")
            if self.ablation != "none":
                raise ValueError(f"terrain_levels sweeps the methods over terrain levels; the {self.ablation} "
                                 "ablation runs at one terrain_level: give one of them")
        if not self.command_lin_vel > 0.0:
            raise ValueError(f"command_lin_vel {self.command_lin_vel} must be > 0 m/s (0 never reaches a goal)")
        if self.repeats < 1 or self.episodes < 1:
            raise ValueError(f"repeats and episodes must be >= 1, got {self.repeats}, {self.episodes}")
        if not (self.methods and self.noises and self.levels and self.terrains):
            raise ValueError("methods, noises, levels and terrains must each name at least one entry")
        if len(self.late_obstacle_size) != 3 or not all(v > 0 for v in self.late_obstacle_size):
            raise ValueError(f"late_obstacle_size must be [x, y, z] > 0 in m, got {self.late_obstacle_size}")
        if self.late_obstacle_step is not None and self.late_obstacle_step < 1:
            raise ValueError(f"late_obstacle_step must be >= 1 (policy steps after the reset), got "
                             f"{self.late_obstacle_step}; leave it out (null) for no late obstacle")
        if not self.late_obstacle_distance > 0:
            raise ValueError(f"late_obstacle_distance must be > 0 m, got {self.late_obstacle_distance}")
        if self.max_episode_s is not None and not self.max_episode_s > 0:
            raise ValueError(f"max_episode_s must be > 0 s, got {self.max_episode_s}")
        if self.physics_threads is not None and self.physics_threads < 1:
            raise ValueError(f"physics_threads must be >= 1, got {self.physics_threads}; leave it out (null) for "
                             "the checkpoint's env.sim.num_threads")
        if self.trace_steps < 1:
            raise ValueError(f"trace_steps must be >= 1, got {self.trace_steps}")


def load_eval_cfg(path: str | Path, overrides: dict | None = None, sources: dict | None = None) -> EvalCfg:
    """EvalCfg from a YAML file, with `overrides` (CLI values) replacing its keys.

    An error names where the bad value came from: the file for its own values, `sources[key]` (e.g.
    '--levels') for an override, so that a bad command-line value is never blamed on the file."""
    data = load_yaml(path)
    from_dict(EvalCfg, data, str(path))  # the file alone must be valid
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    for key, value in given.items():  # each override on its own, so the error names its option
        from_dict(EvalCfg, {**data, key: value}, (sources or {}).get(key, f"override {key}"))
    return from_dict(EvalCfg, {**data, **given}, f"{path} with the command line's values")
