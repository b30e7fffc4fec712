"""PNG figures of an evaluation (matplotlib, Agg): returns with the policy phase, metrics against noise
level, per-terrain comparison, ablation bars, and training curves from TensorBoard logs."""
from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Optional

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vbcom.evaluation.report import (ABLATION_METRICS, ALL_TERRAINS, METRIC_TITLES, SettingResult,  # noqa: E402
                                     grouped_metrics)


NOTE = {"text": ""}  # a line printed under every figure (e.g. "SMOKE run"), set by `set_note`


def set_note(text: str) -> None:
    """Label every following figure with `text` (empty: no label)."""
    NOTE["text"] = text


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    if NOTE["text"]:
        fig.subplots_adjust(bottom=0.2)
        # wrapped to the figure's width (about 11 characters per inch at 9 pt), so it is never cut off
        width = max(20, int(fig.get_figwidth() * 11))
        fig.text(0.5, 0.01, textwrap.fill(NOTE["text"], width), ha="center", va="bottom", fontsize=9,
                 color="tab:red")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


PERCENT_METRICS = ("goals_completed", "collision_steps")


def _sane_limits(ax, values, percent: bool) -> None:
    """A readable y range when every value is (nearly) the same, e.g. all 0 %: matplotlib would zoom
    into +-0.04 around it. Percent axes show at least 0..10 %, others at least +-1 around the value."""
    vals = np.asarray([v for v in values if np.isfinite(v)], dtype=float)
    if vals.size == 0:
        return
    low, high = float(vals.min()), float(vals.max())
    if high - low > 1e-9:
        return
    if percent:
        ax.set_ylim(0.0, max(10.0, 1.2 * high))
    else:
        ax.set_ylim(low - 1.0, high + 1.0)


def pretty_tag(tag: str) -> str:
    """'Loss/return_estimator' -> 'return estimator loss', 'Parkour/terrain_level' -> 'terrain level'."""
    group, _, name = tag.rpartition("/")
    name = name.replace("_", " ")
    return f"{name} loss" if group.lower() == "loss" else name


RESPONSE_STEPS = 10  # a switch to blind at most this many steps (0.2 s) after a collision answers it


def collision_responses(trace: dict, arrays: dict) -> list[tuple[int, int, int, bool]]:
    """(episode, collision step, switch step, recovered) of every collision met while the vision policy
    acted (the first step of a run of collision steps) that the composite answered by switching to blind
    within RESPONSE_STEPS steps; recovered: a goal was reached after the switch and the episode did not
    end in a failure."""
    events = []
    use_vision = np.asarray(trace["use_vision"]) > 0.5
    active = np.asarray(trace["active"], dtype=bool)
    collision = np.asarray(arrays["collision"], dtype=bool) & active
    goals = np.asarray(arrays["goals"])
    for env in range(use_vision.shape[1]):
        length = int(active[:, env].sum())
        u, c = use_vision[:length, env], collision[:length, env]
        starts = np.flatnonzero(c & ~np.concatenate([[False], c[:-1]]) & u)
        to_blind = np.flatnonzero(~u[1:] & u[:-1]) + 1
        for s in starts:
            later = to_blind[(to_blind >= s) & (to_blind <= s + RESPONSE_STEPS)]
            if later.size:
                reached = goals[later[0]:length, env]
                recovered = bool(reached[-1] > reached[0]) and not bool(arrays["failed"][env])
                events.append((env, int(s), int(later[0]), recovered))
                break  # one event per episode: its first answered collision
    return events


def pick_trace(results: list[SettingResult], steps: int) -> Optional[tuple[dict, str]]:
    """A window of `steps` steps of one VB-Com episode at the highest noise level, as in the paper's figure:
    around a collision met under the vision policy and answered by a switch to blind, preferring an
    episode that then recovered (collision_responses). Without such an event: the episode with the most
    switches, from shortly before its first switch to blind. None when no VB-Com trace was recorded."""
    runs = [r for r in results if r.trace is not None and r.kind == "vbcom"]  # not the alternating control
    if not runs:
        return None
    top = max(r.level or 0.0 for r in runs)
    runs = [r for r in runs if (r.level or 0.0) == top]
    found = [(ev[3], -i, ev, r) for i, r in enumerate(runs) for ev in collision_responses(r.trace, r.arrays)]
    if found:
        _, _, (env, hit, switch, recovered), best = max(found, key=lambda f: (f[0], f[1]))
        anchor = hit
    else:
        best = max(runs, key=lambda r: int(np.abs(np.diff(r.trace["use_vision"], axis=0)).sum()))
        env = int(np.argmax(np.abs(np.diff(best.trace["use_vision"], axis=0)).sum(axis=0)))
        length = int(best.trace["active"][:, env].sum())
        blind_steps = np.flatnonzero(best.trace["use_vision"][:length, env] < 0.5)
        anchor = int(blind_steps[0]) if blind_steps.size else 0
        hit = switch = None
        recovered = False
    tr = best.trace
    length = int(tr["active"][:, env].sum())
    start = max(0, anchor - steps // 3)
    stop = min(length, start + steps)
    window = {k: tr[k][start:stop, env] for k in ("g_v", "g_b", "g_v_smooth", "g_th", "use_vision")}
    window["collision"] = np.asarray(best.arrays["collision"], dtype=bool)[start:stop, env]
    window.update(start=start, hit=hit, switch=switch, recovered=recovered)
    title = f"{best.label}, {best.terrain}, {best.noise} noise {round(100 * (best.level or 0))}%, episode {env}"
    return window, title


def plot_returns(results: list[SettingResult], path: Path, steps: int, dt: float) -> Optional[Path]:
    """Estimated returns G_v, G_b (smoothed G_v, G_th) with the policy phase (1 = vision, 0 = blind)."""
    picked = pick_trace(results, steps)
    if picked is None:
        return None
    w, title = picked
    t = (w["start"] + np.arange(len(w["g_v"]))) * dt
    fig, (ax, axp) = plt.subplots(2, 1, figsize=(8, 5), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    ax.plot(t, w["g_v"], label="G_v (vision estimator)", color="tab:blue", alpha=0.5)
    ax.plot(t, w["g_v_smooth"], label="G_v smoothed (5 steps)", color="tab:blue")
    ax.plot(t, w["g_b"], label="G_b (blind estimator)", color="tab:orange")
    if np.isfinite(w["g_th"]).any():
        ax.plot(t, w["g_th"], label="G_th", color="tab:gray", linestyle="--")
    if w["hit"] is not None:
        ax.axvline(w["hit"] * dt, color="tab:red", linestyle=":", label="collision")
        title += (f": collision at {w['hit'] * dt:.2f} s, switch to blind at {w['switch'] * dt:.2f} s"
                  + (", then a goal" if w["recovered"] else ""))
    ax.set_ylabel("estimated return")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    axp.step(t, w["use_vision"], where="post", color="k")
    if w["collision"].any():  # the steps on which a non-foot link touched the terrain
        axp.fill_between(t, 0, 1, where=w["collision"], step="post", color="tab:red", alpha=0.3,
                         label="collision steps")
        axp.legend(fontsize=7, loc="center right")
    axp.set_yticks([0, 1], ["blind", "vision"])
    axp.set_xlabel("time (s)")
    return _save(fig, path)


def plot_noise_levels(results: list[SettingResult], path: Path, num_goals: int) -> Path:
    """Goals completed and collision steps against noise level, per method (pooled over noise types).
    With a single evaluated level the x axis has nothing to show: bars per method instead."""
    stats = grouped_metrics(results, lambda r: (r.label, r.level), num_goals)
    labels = list(dict.fromkeys(k[0] for k in stats))
    levels = sorted({k[1] for k in stats if k[1] is not None})
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, metric in zip(axes, PERCENT_METRICS):
        shown = []
        if len(levels) <= 1:
            vals = [next((m[metric] for (lb, lv), m in stats.items() if lb == label), (np.nan, 0.0)) for label in labels]
            ax.bar(labels, [v[0] for v in vals], yerr=[v[1] for v in vals], capsize=3, color="tab:blue")
            shown = [v[0] + v[1] for v in vals]
            ax.set_xlabel(f"method (noise level {round(100 * levels[0]) if levels else 0}%)")
        else:
            for label in labels:
                pts = sorted((lv, m[metric]) for (lb, lv), m in stats.items() if lb == label and lv is not None)
                flat = [m[metric] for (lb, lv), m in stats.items() if lb == label and lv is None]
                if pts:
                    lv, ms = zip(*pts)
                    ax.errorbar(100 * np.array(lv), [m[0] for m in ms], yerr=[m[1] for m in ms], marker="o",
                                capsize=3, label=label)
                    shown += [m[0] for m in ms]
                elif flat:  # no heightmap: one value for every level
                    ax.axhline(flat[0][0], linestyle="--", label=f"{label} (no heightmap)", color="tab:gray")
                    shown.append(flat[0][0])
            ax.set_xlabel("noise level (%)")
            ax.legend(fontsize=8)
        ax.set_ylabel(METRIC_TITLES[metric])
        _sane_limits(ax, shown, percent=True)
    return _save(fig, path)


def plot_terrains(results: list[SettingResult], path: Path, num_goals: int) -> Path:
    """Goals completed per terrain and method, at the highest evaluated noise level (and the blind runs)."""
    top = max((r.level for r in results if r.level is not None), default=None)
    chosen = [r for r in results if r.level is None or r.level == top]
    stats = grouped_metrics(chosen, lambda r: (r.terrain, r.label), num_goals)
    terrains = list(dict.fromkeys(k[0] for k in stats))
    labels = list(dict.fromkeys(k[1] for k in stats))
    width = 0.8 / max(len(labels), 1)
    fig, ax = plt.subplots(figsize=(8, 4))
    for i, label in enumerate(labels):
        vals = [stats.get((t, label), {"goals_completed": (np.nan, 0.0)})["goals_completed"] for t in terrains]
        ax.bar(np.arange(len(terrains)) + i * width, [v[0] for v in vals], width, yerr=[v[1] for v in vals],
               capsize=3, label=label)
    ax.set_xticks(np.arange(len(terrains)) + width * (len(labels) - 1) / 2, terrains)
    ax.set_ylabel(METRIC_TITLES["goals_completed"])
    _sane_limits(ax, [v[0] for t in terrains for v in [stats.get((t, lb), {"goals_completed": (np.nan, 0)})
                                                       ["goals_completed"] for lb in labels]], percent=True)
    ax.set_title(f"per terrain, noise level {round(100 * (top or 0))}%", fontsize=9)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_ablation(results: list[SettingResult], path: Path, num_goals: int, title: str) -> Path:
    """Bars of the ablation metrics (Tables II / III) per variant."""
    stats = grouped_metrics(results, lambda r: r.label, num_goals)
    fig, axes = plt.subplots(1, len(ABLATION_METRICS), figsize=(12, 3.5))
    names = list(stats)
    for ax, metric in zip(axes, ABLATION_METRICS):
        ax.bar(names, [stats[n][metric][0] for n in names], yerr=[stats[n][metric][1] for n in names], capsize=3)
        ax.set_title(METRIC_TITLES[metric], fontsize=9)
        ax.set_ylabel(METRIC_TITLES[metric])
        _sane_limits(ax, [stats[n][metric][0] for n in names], percent=metric in PERCENT_METRICS)
        ax.tick_params(axis="x", labelrotation=30, labelsize=8)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def plot_terrain_levels(stats: dict, path: Path) -> Path:
    """Goals completed against terrain level, one panel per terrain (and all pooled), one line per method
    and noise level; `stats` from vbcom.evaluation.level_sweep.level_stats."""
    terrains = list(dict.fromkeys(k[2] for k in stats))
    fig, axes = plt.subplots(1, len(terrains), figsize=(3.6 * len(terrains), 3.6), sharey=True, squeeze=False)
    for ax, terrain in zip(axes[0], terrains):
        for (label, level, t), per_tl in stats.items():
            if t != terrain:
                continue
            tls = sorted(per_tl)
            ms = [per_tl[tl]["goals_completed"] for tl in tls]
            name = label if level is None else f"{label}, {round(100 * level)}% noise"
            ax.errorbar(tls, [m[0] for m in ms], yerr=[m[1] for m in ms], marker="o", capsize=3, label=name)
        ax.set_title(terrain if terrain != ALL_TERRAINS else "all terrains", fontsize=9)
        ax.set_xlabel("terrain level (0 = easiest, 1 = the paper's)")
        ax.set_ylim(-2, 102)
    axes[0][0].set_ylabel(METRIC_TITLES["goals_completed"])
    axes[0][-1].legend(fontsize=7)
    return _save(fig, path)


TAG_YLABELS = {"terrain_level": "mean terrain level (0 = easiest, 1 = hardest)",
               "return_estimator": "return estimator loss (MSE)", "goals_reached": "goals reached (fraction)",
               "velocity_estimator": "velocity estimator loss (MSE)", "mean_reward": "mean episode reward"}


def plot_training_curves(log_dirs: dict[str, Path], path: Path,
                         tags=("terrain_level", "return_estimator")) -> Optional[Path]:
    """Scalars whose TensorBoard tag contains each of `tags` (e.g. terrain level, estimator loss), one line
    per run (label -> log dir), titled and labelled in words. None when no matching scalar was found."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    series = {tag: {} for tag in tags}
    for label, log_dir in log_dirs.items():
        acc = EventAccumulator(str(log_dir))
        acc.Reload()
        for name in acc.Tags().get("scalars", []):
            for tag in tags:
                if tag in name.lower():
                    events = acc.Scalars(name)
                    series[tag][f"{label}: {pretty_tag(name)}"] = ([e.step for e in events], [e.value for e in events])
    if not any(series.values()):
        return None
    fig, axes = plt.subplots(1, len(tags), figsize=(6 * len(tags), 4), squeeze=False)
    for ax, tag in zip(axes[0], tags):
        for name, (x, y) in series[tag].items():
            ax.plot(x, y, label=name, marker="o" if len(x) == 1 else None)
        ax.set_xlabel("iteration")
        ax.set_ylabel(TAG_YLABELS.get(tag, tag.replace("_", " ")))
        ax.set_title(pretty_tag(tag), fontsize=9)
        if series[tag]:
            ax.legend(fontsize=7)
            _sane_limits(ax, [v for _, y in series[tag].values() for v in y], percent=False)
    return _save(fig, path)


ESTIMATOR_LOSS_PREFIX = "Loss/return_estimator_"  # train.py --estimators-only: one per variant, and _source


def plot_estimator_losses(log_dirs: dict[str, Path], path: Path, window: int = 10) -> Optional[Path]:
    """One panel per --estimators-only run (label -> run folder): each variant's return-estimator loss
    (running mean over `window` iterations) against iteration, and, dashed, the loss of the estimator
    trained with the policy on its own target (the yardstick). None when no run has such scalars."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from vbcom.model_card import running_mean

    panels = {}
    for label, log_dir in log_dirs.items():
        acc = EventAccumulator(str(log_dir), size_guidance={"scalars": 0})
        acc.Reload()
        names = sorted(n for n in acc.Tags().get("scalars", []) if n.startswith(ESTIMATOR_LOSS_PREFIX))
        if names:
            panels[label] = {n.removeprefix(ESTIMATOR_LOSS_PREFIX): [(e.step, e.value) for e in acc.Scalars(n)]
                             for n in names}
    if not panels:
        return None
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4), squeeze=False)
    for ax, (label, series) in zip(axes[0], panels.items()):
        for name, points in series.items():
            steps, values = zip(*points)
            text = "trained with the policy (its own target)" if name == "source" else f"{name[:2].upper()}({name[2:]})"
            ax.plot(steps, running_mean(list(values), window), label=text, linestyle="--" if name == "source" else "-",
                    color="black" if name == "source" else None)
        ax.set_yscale("log")
        ax.set_xlabel("iteration of the estimator run")
        ax.set_ylabel(f"return estimator loss (MSE, mean of up to {window} iterations)")
        ax.set_title(f"{label}: fresh estimators on the frozen policy's rollouts", fontsize=9)
        ax.legend(fontsize=7, ncol=2, loc="upper right", framealpha=0.9)
    return _save(fig, path)


def plot_return_accuracy(results: list[dict], path: Path) -> Path:
    """Bars per terrain: each policy's (and map's) mean estimated return beside the mean return it realised."""
    from vbcom.evaluation.return_accuracy import map_label, stat_groups

    terrains = stat_groups(results[0]) if results else []
    fig, ax = plt.subplots(figsize=(2.2 * max(1, len(terrains)) + 0.4 * len(results) + 2.0, 3.8))
    x = np.arange(len(terrains))
    bars = [(p, res, kind) for p, res in enumerate(results) for kind in ("estimate", "realised")]
    width = 0.8 / max(1, len(bars))
    map_labels = list(dict.fromkeys(map_label(res) for res in results if map_label(res) != "no map"))
    several = len(map_labels) > 1
    for i, (p, res, kind) in enumerate(bars):  # one colour per policy and map; realised hatched and paler
        values = [res[t][kind] for t in terrains]
        name = f"{res['role']} ({map_label(res)})" if several else res["role"]
        ax.bar(x + (i - (len(bars) - 1) / 2) * width, values, width, label=f"{name} {kind}",
               color=f"C{p}", hatch="" if kind == "estimate" else "//", alpha=0.9 if kind == "estimate" else 0.45)
    ax.set_xticks(x, terrains)
    ax.axhline(0.0, color="black", lw=0.6)
    ax.set_ylabel("return (lambda window, training reward)")
    level = results[0]["terrain_level"] if results else ""
    one_map = f", {map_labels[0]} perception" if len(map_labels) == 1 else ""
    ax.set_title(f"return estimates against realised returns, TL {level}{one_map}")
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, path)
