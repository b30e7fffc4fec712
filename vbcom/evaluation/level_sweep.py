"""Goals against terrain level: the protocol run at several terrain levels, a difficulty curve.

The paper evaluates at the maximum level only. A policy that does not master it yet scores near zero on
some course types there (the shipped G1 files cross no TL 1 gap), and the level at which each course type
stops being crossed says how far along the curriculum training has come. `evaluate_levels` runs the
protocol (vbcom.evaluation.runner.evaluate: every method, noise type, noise level, terrain and repeat) once
per terrain level on one env, so every method sees the same courses and spawns at every level. A level is
evaluated on the terrain row nearest it (`ParkourEnv.set_eval_mode`; 10 rows: TL = row / 9), and the
tables and figure name the row's own level; two asked levels on one row are an error.

Outputs (`write_level_reports`): table.md with goals completed and collision steps per method, noise level
and terrain (pooled over noise types; "all" = the terrains pooled) against terrain level, results.csv and
results.json with the per-setting rows of every level (a `terrain_level` column), and, through
vbcom.plots.plot_terrain_levels, figures/terrain_levels.png.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

import numpy as np

from envs.terrain.curriculum import nearest_row
from vbcom.evaluation.protocol import EvalCfg
from vbcom.evaluation.report import (ALL_TERRAINS, METRIC_TITLES, SettingResult, fmt_stat, grouped_metrics,
                                     level_name, per_setting_rows, write_files)
from vbcom.evaluation.runner import evaluate

SWEEP_METRICS = ("goals_completed", "collision_steps")


def row_levels(row_tl: np.ndarray, asked: list[float]) -> list[float]:
    """The terrain level of the row nearest each asked level (`ParkourEnv.set_eval_mode`'s choice)."""
    row_tl = np.asarray(row_tl, dtype=float)
    used = [float(row_tl[nearest_row(row_tl, tl)]) for tl in asked]
    for i, tl in enumerate(used):
        if tl in used[:i]:
            other = asked[used.index(tl)]
            raise ValueError(f"terrain levels {other} and {asked[i]} fall on the same terrain row (TL {tl:.3f}) "
                             f"of the checkpoint's {row_tl.size}-row terrain; its rows' levels are "
                             f"{', '.join(f'{v:.3f}' for v in row_tl)}")
    return used


def evaluate_levels(cfg: EvalCfg, specs: list, shared: dict, make_env: Callable[[], object],
                    progress: bool = True) -> dict[float, list[SettingResult]]:
    """{row terrain level: the protocol's results there} for every level of `cfg.terrain_levels`, in order."""
    if not cfg.terrain_levels:
        raise ValueError("evaluate_levels needs EvalCfg.terrain_levels (play.py --terrain-levels)")
    env = make_env()
    by_level = {}
    for tl in row_levels(env.terrain.levels, cfg.terrain_levels):
        if progress:
            print(f"terrain level {tl:.3f}", flush=True)
        by_level[tl] = evaluate(dataclasses.replace(cfg, terrain_level=tl), specs, shared, lambda: env, progress)
    return by_level


def level_stats(by_level: dict[float, list[SettingResult]], num_goals: int) -> dict:
    """{(label, noise level, terrain or 'all'): {terrain level: {metric: (mean, std)}}}, pooled over noise
    types per repeat, then mean +- std over repeats (as Table I)."""
    out: dict = {}
    for tl, results in by_level.items():
        for key_of in (lambda r: (r.label, r.level, r.terrain), lambda r: (r.label, r.level, ALL_TERRAINS)):
            for key, stats in grouped_metrics(results, key_of, num_goals).items():
                out.setdefault(key, {})[tl] = stats
    labels = list(dict.fromkeys(k[0] for k in out))
    terrains = list(dict.fromkeys(k[2] for k in out if k[2] != ALL_TERRAINS)) + [ALL_TERRAINS]
    # each method's block: noise levels in order (no heightmap last), its terrains, then all of them pooled
    order = sorted(out, key=lambda k: (labels.index(k[0]), k[1] is None, k[1] or 0.0, terrains.index(k[2])))
    return {k: out[k] for k in order}


def level_table(stats: dict, metric: str) -> str:
    """One row per (method, noise level, terrain), one column per terrain level."""
    levels = sorted({tl for per_tl in stats.values() for tl in per_tl})
    lines = ["| Method | Noise Level | Terrain | " + " | ".join(f"TL {tl:.2f}" for tl in levels) + " |",
             "|" + "---|" * (len(levels) + 3)]
    for (label, level, terrain), per_tl in stats.items():
        cells = [fmt_stat(per_tl[tl][metric]) if tl in per_tl else "n/a" for tl in levels]
        lines.append(f"| {label} | {level_name(level)} | {terrain} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_level_reports(by_level: dict[float, list[SettingResult]], out_dir: Path, num_goals: int,
                        header: str) -> dict[str, Path]:
    """table.md, results.json and results.csv of a terrain-level sweep in `out_dir`; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    stats = level_stats(by_level, num_goals)
    parts = [header, "", "Each level is the protocol on the terrain row nearest it (TL = row / (rows - 1)); "
             "pooled over noise types, terrain 'all' pooled over the terrains too; mean ± std over repeats "
             "(vbcom/evaluation/level_sweep.py).", ""]
    for metric in SWEEP_METRICS:
        parts += [f"## {METRIC_TITLES[metric]} against terrain level", "", level_table(stats, metric), ""]
    rows = [{"terrain_level": tl, **row} for tl, results in by_level.items()
            for row in per_setting_rows(results, num_goals)]
    return write_files(out_dir, "\n".join(parts), {"header": header, "settings": rows}, rows)
