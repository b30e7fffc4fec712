"""Evaluation results -> the paper's tables (Markdown), results.json and results.csv.

A `SettingResult` is one (method label, terrain, noise, level, repeat) batch of episodes. Tables pool the
episodes of the terrains (and, for Table I, of the noise types) of one repeat, compute the metrics on the
pool, then take mean +- std over repeats. Methods that ignore the heightmap have noise "none", level None.
"""
from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from vbcom.evaluation.recorder import ACTION_RATE_KEY, pool
from vbcom.evaluation.switch_stats import SWITCH_STATS, SWITCH_TITLES, pooled_switch_stats, trace_switch_stats
from vbcom.metrics import METRICS, aggregate, setting_metrics

METRIC_TITLES = {
    "goals_completed": "Goals Completed(%)", "episode_reward": "Rewards", "average_velocity": "Average Velocity",
    "fail_rate": "Fail Rate", "collision_steps": "Collision Steps(%)", "reach_steps": "Reach Steps",
}
ABLATION_METRICS = ("goals_completed", "collision_steps", "reach_steps")  # Tables II and III
ALL_TERRAINS = "all"  # the terrain name of a row pooled over the terrains (level sweep table and figure)


@dataclass
class SettingResult:
    label: str  # method label in tables ("VB-Com", "Vision", "alpha = 0.5", ...)
    kind: str  # vbcom | vision | blind | noisy
    terrain: str
    noise: str  # a noise type, or "none" for methods without a heightmap
    level: Optional[float]
    repeat: int
    arrays: dict = field(repr=False)
    trace: Optional[dict] = field(default=None, repr=False)


def grouped_metrics(results: list[SettingResult], key, num_goals: int) -> dict:
    """{key(result): {metric: (mean, std)}}: pooled per repeat within a group, then over repeats."""
    groups: dict = defaultdict(lambda: defaultdict(list))
    for r in results:
        groups[key(r)][r.repeat].append(r.arrays)
    out = {}
    for k, by_repeat in groups.items():
        per_repeat = [setting_metrics(**pool(recs), num_goals=num_goals) for _, recs in sorted(by_repeat.items())]
        out[k] = aggregate(per_repeat)
    return out


def fmt_stat(mean_std, digits=2) -> str:
    mean, std = mean_std
    if math.isnan(mean):
        return "n/a"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def level_name(level: Optional[float]) -> str:
    return "— (no heightmap)" if level is None else f"{round(100 * level):d}% noise"


def table_one(results: list[SettingResult], num_goals: int, noise: Optional[str] = None) -> str:
    """Table I layout: noise level | method | the six metrics; pooled over noise types unless `noise`."""
    chosen = [r for r in results if noise is None or r.noise in (noise, "none")]
    stats = grouped_metrics(chosen, lambda r: (r.level, r.label), num_goals)
    head = "| Noise Level | Method | " + " | ".join(METRIC_TITLES[m] for m in METRICS) + " |"
    lines = [head, "|" + "---|" * (len(METRICS) + 2)]
    levels = sorted({lv for lv, _ in stats if lv is not None}) + ([None] if any(lv is None for lv, _ in stats) else [])
    for lv in levels:
        for (slv, label), m in stats.items():
            if slv == lv:
                lines.append(f"| {level_name(lv)} | {label} | " + " | ".join(fmt_stat(m[k]) for k in METRICS) + " |")
    return "\n".join(lines)


def ablation_table(results: list[SettingResult], num_goals: int, title: str) -> str:
    """Tables II / III layout: one row per variant, pooled over every noise setting and terrain."""
    stats = grouped_metrics(results, lambda r: r.label, num_goals)
    lines = [f"| {title} | " + " | ".join(METRIC_TITLES[m] for m in ABLATION_METRICS) + " |",
             "|" + "---|" * (len(ABLATION_METRICS) + 1)]
    for label, m in stats.items():
        lines.append(f"| {label} | " + " | ".join(fmt_stat(m[k]) for k in ABLATION_METRICS) + " |")
    return "\n".join(lines)


def switching_table(results: list[SettingResult]) -> Optional[str]:
    """How the composites used vision and blind (vbcom.evaluation.switch_stats), one row per noise level
    and variant, pooled per repeat over noise types and terrains, then mean +- std over repeats; None
    when no result has a switching trace (no VB-Com method was run)."""
    traced = [r for r in results if r.trace is not None]
    if not traced:
        return None
    groups: dict = defaultdict(lambda: defaultdict(list))
    for r in traced:
        groups[(r.level, r.label)][r.repeat].append(r)
    lines = ["| Noise Level | Method | " + " | ".join(SWITCH_TITLES[k] for k in SWITCH_STATS) + " |",
             "|" + "---|" * (len(SWITCH_STATS) + 2)]
    for (level, label), by_repeat in sorted(groups.items(), key=lambda kv: (kv[0][0] is None, kv[0][0] or 0.0)):
        per_repeat = [pooled_switch_stats([r.trace for r in rs], [r.arrays["failed"] for r in rs])
                      for _, rs in sorted(by_repeat.items())]
        stats = aggregate(per_repeat)
        lines.append(f"| {level_name(level)} | {label} | " + " | ".join(fmt_stat(stats[k]) for k in SWITCH_STATS) + " |")
    return "\n".join(lines)


def per_setting_rows(results: list[SettingResult], num_goals: int) -> list[dict]:
    """One row per setting (terrain x noise x level x repeat) with its six metrics and the action rate."""
    rows = []
    for r in results:
        row = {"method": r.label, "kind": r.kind, "terrain": r.terrain, "noise": r.noise,
               "level": r.level, "repeat": r.repeat, "episodes": int(r.arrays["failed"].shape[0])}
        arrays = {k: v for k, v in r.arrays.items() if k != ACTION_RATE_KEY}
        row.update(setting_metrics(**arrays, num_goals=num_goals))
        # not a paper metric: |a_t - a_{t-1}|^2 per step, the mean over the setting's episodes (recorder.py)
        rate = r.arrays.get(ACTION_RATE_KEY)
        finite = rate is not None and np.isfinite(rate).any()
        row["action_rate"] = float(np.nanmean(rate)) if finite else float("nan")
        # VB-Com only (NaN for a single policy): how it used vision and blind (switch_stats.py)
        if r.trace is not None:
            row.update(trace_switch_stats(r.trace, r.arrays["failed"]))
        else:
            row.update({k: float("nan") for k in SWITCH_STATS})
        rows.append(row)
    return rows


def write_reports(results: list[SettingResult], out_dir: Path, num_goals: int, header: str,
                  ablation: Optional[str] = None) -> dict[str, Path]:
    """table.md, results.json, results.csv in `out_dir`; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    noises = sorted({r.noise for r in results if r.noise != "none"})
    pooled = f"noise type: {noises[0]}; pooled over terrains" if len(noises) == 1 else \
        "pooled over noise types and terrains"
    parts = [header, ""]
    if ablation:
        title = {"alpha": "Threshold", "period": "Return estimator"}.get(ablation, ablation)
        parts += [f"## Ablation: {ablation}", "", ablation_table(results, num_goals, title), ""]
        if len({r.level for r in results}) > 1:  # not in the paper's table: where each variant gains or loses
            parts += [f"### Per noise level ({pooled})", "", table_one(results, num_goals), ""]
    else:
        # one noise type: the pooled table IS the table of that noise type, printed once
        parts += [f"## Table I ({pooled})", "", table_one(results, num_goals), ""]
        if len(noises) > 1:
            for n in noises:
                parts += [f"### Noise type: {n}", "", table_one(results, num_goals, noise=n), ""]
    switching = switching_table(results)
    if switching is not None:
        parts += [f"## VB-Com switching ({pooled})", "",
                  "Not in the paper's tables (with the alternating control's rows when it ran): the share of "
                  "steps acted by the vision policy, the switches per episode, of the failed episodes the share "
                  "whose last step the vision policy acted, and of the switches to blind the share made by the "
                  "threshold alone (G_b <= G_th while still below the smoothed G_v; the rest by the comparison); "
                  "then when the switches come: the share of them made with a gap, hurdle or obstacle within "
                  "0.5 m of the base, next to the share of all steps spent there, and how much likelier a fall "
                  "within 1 s (50 steps) is after a switch than after any step (1 = no likelier), for all "
                  "switches and for those to vision and to blind alone; last, the mean smoothed G_v - G_b on the "
                  "steps after a vision step and after a blind step (> 0: the rule wants vision; a sign that "
                  "follows the acting policy makes each phase sticky) (vbcom/evaluation/switch_stats.py).", "",
                  switching, ""]
    rows = per_setting_rows(results, num_goals)
    summary = grouped_metrics(results, lambda r: (r.label, r.noise, r.level), num_goals)
    payload = {
        "header": header,
        "settings": rows,
        "summary": [{"method": k[0], "noise": k[1], "level": k[2],
                     **{m: {"mean": v[m][0], "std": v[m][1]} for m in METRICS}} for k, v in summary.items()],
    }
    return write_files(out_dir, "\n".join(parts), payload, rows)


def write_files(out_dir: Path, table: str, payload: dict, rows: list[dict]) -> dict[str, Path]:
    """table.md, results.json (strict JSON: NaN -> null) and results.csv (`rows`) in `out_dir`."""
    paths = {"table": out_dir / "table.md", "json": out_dir / "results.json", "csv": out_dir / "results.csv"}
    paths["table"].write_text(table)
    paths["json"].write_text(json.dumps(nan_to_none(payload), indent=2, default=json_default, allow_nan=False))
    with open(paths["csv"], "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return paths


def nan_to_none(obj):
    """Strict JSON: a metric that is undefined (NaN, e.g. reach steps without any goal) becomes null."""
    if isinstance(obj, float) and math.isnan(obj):
        return None
    if isinstance(obj, dict):
        return {k: nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [nan_to_none(v) for v in obj]
    return obj


def json_default(obj):
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
