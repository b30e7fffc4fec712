"""Model cards of the shipped policies: facts from a run's TensorBoard logs and checkpoint, and checkpoints/README.md.

`card_facts` reads the scalars rsl-rl's Logger wrote (vbcom.runner) in one or more run folders (a run
resumed across sessions has one folder per session; the iteration index is global, so they merge by
step, the newest event winning), keeps the iterations the checkpoint holds, and returns plain data that
the slim checkpoint stores in meta["card"]: iterations, samples (env steps), wall-clock hours (the sum of
collection + learning time of the logged iterations: time between sessions does not count), the machine,
the final terrain level and goals (means over the last FINAL_WINDOW logged iterations) and the commands
that resume or reproduce the run. `plot_curve` draws the learning curve; `write_readme` writes
checkpoints/README.md from the cards inside every shipped checkpoint, so shipping one policy keeps the
others' sections.
"""
from __future__ import annotations

import json
import math
import shlex
import time
from pathlib import Path

from vbcom.blind_init import fold_note
from vbcom.card_lineage import merge_curves, merge_resumed, pack_curve, unpack_curve
from vbcom.precision import cpu_model
from vbcom.shipping import ROLES, shipped_checkpoints
from vbcom.source_weights import fetch_name, locate_source

FINAL_WINDOW = 50  # iterations: the "final" value of a curve is its mean over the last ones logged
TAGS = {"reward": "Train/mean_reward", "episode_length": "Train/mean_episode_length",
        "terrain_level": "Parkour/terrain_level", "goals": "Parkour/goals_reached",
        "success": "Parkour/success_rate", "fps": "Perf/total_fps", "collect": "Perf/collection_time",
        "learn": "Perf/learning_time"}
# the per-type breakdown (envs/episode_log.py), drawn thinly beside the means where a run logged it
COURSE_TYPES = ("flat", "gap", "hurdle", "obstacle")
TAGS.update({f"goals_{k}": f"Parkour/goals_reached_{k}" for k in COURSE_TYPES})
TAGS.update({f"terrain_level_{k}": f"Parkour/terrain_level_{k}" for k in COURSE_TYPES})
CURVES = (("reward", "mean reward"), ("goals", "goals reached (%)"), ("terrain_level", "terrain level (TL)"),
          ("episode_length", "mean episode length (steps)"))
RUN_OPTIONS = (("num_envs", "--num-envs"), ("seed", "--seed"), ("device", "--device"))


def machine_description() -> str:
    """The CPU model and logical core count of this machine, for the model card."""
    import os

    return f"{cpu_model()}, {os.cpu_count()} logical cores"

def read_scalars(run_dirs: list[str | Path], until: int) -> dict[str, dict[int, float]]:
    """name (TAGS key) -> {iteration index: value} from the event files of `run_dirs`, indices < `until`."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    merged: dict[str, dict[int, tuple[float, float]]] = {name: {} for name in TAGS}
    for run_dir in run_dirs:
        if not Path(run_dir).is_dir():
            raise ValueError(f"--logs {run_dir}: not a directory (the run folder with the TensorBoard event files)")
        acc = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
        acc.Reload()
        present = set(acc.Tags().get("scalars", []))
        for name, tag in TAGS.items():
            if tag not in present:
                continue
            for ev in acc.Scalars(tag):
                old = merged[name].get(ev.step)
                if ev.step < until and (old is None or ev.wall_time >= old[0]):
                    merged[name][ev.step] = (ev.wall_time, float(ev.value))
    return {name: {step: v for step, (_, v) in sorted(series.items())} for name, series in merged.items()}


def _final(series: dict[int, float], scale: float = 1.0) -> float | None:
    if not series:
        return None
    values = list(series.values())[-FINAL_WINDOW:]
    return scale * sum(values) / len(values)


def set_overrides(config: dict) -> list[str]:
    """The `--set key=value` list that turns cfg/'s defaults for the run's robot, policy and terrain into the
    checkpoint's configuration (run section and train.max_iterations excluded: they are options)."""
    from vbcom.config import compose

    run = config["run"]
    default = compose(run["robot"], config["policy"]["type"], run["terrain"])
    found = {k: v for k, v in config.items() if k != "run"}
    out: list[str] = []

    def walk(a, b, prefix):
        for key, value in a.items():
            path = f"{prefix}{key}"
            if path == "train.max_iterations":
                continue
            other = b.get(key) if isinstance(b, dict) else None
            if isinstance(value, dict) and isinstance(other, dict) and set(value) == set(other):
                walk(value, other, path + ".")
            elif value != other:
                out.append(f"{path}={json.dumps(value, separators=(',', ':'))}")

    walk(found, default, "")
    return out


def train_commands(config: dict, iterations: int, shipped: str | Path, init_from: dict | None = None,
                   first_std: float | None = None) -> dict[str, str]:
    """`resume`: continue from the shipped file (fresh optimisers); `reproduce`: the same configuration
    trained for the same number of iterations, from scratch or, for a run started with --init-from, from
    the same source weights, with `--action-std first_std` where the run restarted its action noise at
    iteration 0 (later restarts cannot be given on one command line: the card's Reproduce heading names them)."""
    run = config["run"]
    base = ["python", "train.py", "--robot", run["robot"], "--policy", config["policy"]["type"],
            "--terrain", run["terrain"]]
    for key, option in RUN_OPTIONS:
        base += [option, str(run[key])]
    sets = [part for text in set_overrides(config) for part in ("--set", text)]
    name = f"{run['robot']}_{config['policy']['type']}"
    resume = base + ["--resume", str(shipped), "--run-dir", f"runs/{name}_resumed",
                     "--max-iterations", str(config["train"]["max_iterations"])] + sets
    reproduce = base + (["--init-from", init_from["path"]] if init_from else []) + (
        ["--action-std", f"{first_std:g}"] if first_std is not None else []) + [
        "--run-dir", f"runs/{name}_reproduced", "--max-iterations", str(iterations)] + sets
    return {"resume": shlex.join(resume), "reproduce": shlex.join(reproduce)}


def iteration_samples(fps: float, seconds: float, steps_per_env: int, per_iteration: int) -> int:
    """Samples of one logged iteration from rsl-rl's fps = int(samples / seconds).

    samples lies in [fps x seconds, fps x seconds + seconds). It is a multiple of `per_iteration`
    (num_steps_per_env x num_envs of the checkpoint's configuration) times the processes of a torchrun,
    or, for a session that ran another num_envs, of num_steps_per_env. The result is the smallest
    multiple of `per_iteration` in that range, else the smallest multiple of num_steps_per_env (exact
    while an iteration takes less than num_steps_per_env seconds)."""
    low = fps * seconds
    whole = per_iteration * math.ceil(low / per_iteration - 1e-6)
    if whole < low + seconds:
        return whole
    return steps_per_env * math.ceil(low / steps_per_env - 1e-6)


def card_facts(ckpt: dict, run_dirs: list[str | Path], shipped: str | Path, source: str | Path,
               machine: str | None = None) -> tuple[dict, dict[str, dict[int, float]]]:
    """(card, scalars): the model-card facts (plain data, stored in the slim checkpoint) and the curves.
    A run resumed from a shipped file counts its own iterations from the logs and the earlier ones from
    that file's card (vbcom.card_lineage), so lost logs of earlier sessions lose nothing of the card."""
    config, iterations = ckpt["config"], int(ckpt["iter"])
    prior = ckpt["meta"].get("resumed_card")  # the card of the shipped file this run resumed from
    start = int(prior["iterations"]) if prior else 0
    if start > iterations:
        raise ValueError(f"checkpoint at iteration {iterations} names a resumed file at iteration {start}")
    logs = read_scalars(run_dirs, iterations)
    scalars = {name: {k: v for k, v in series.items() if k >= start} for name, series in logs.items()}
    per_iter = config["train"]["num_steps_per_env"] * config["run"]["num_envs"]
    logged = sorted(set(scalars["fps"]) & set(scalars["collect"]) & set(scalars["learn"]))
    seconds = [scalars["collect"][i] + scalars["learn"][i] for i in logged]
    steps = config["train"]["num_steps_per_env"]
    logged_samples = sum(iteration_samples(scalars["fps"][i], s, steps, per_iter) for i, s in zip(logged, seconds))
    samples = int(logged_samples + (iterations - start - len(logged)) * per_iter)
    if prior:
        scalars = merge_curves(unpack_curve(prior.get("curve")), scalars, start)
    rows = config["env"]["terrain"]["num_rows"]
    level = _final(scalars["terrain_level"])
    resets = ckpt["meta"].get("action_std_resets", [])
    card = {
        "robot": ckpt["meta"]["robot"], "policy_type": ckpt["meta"]["policy_type"], "source": str(source),
        "iterations": iterations, "samples": samples, "logged_iterations": len(logged),
        "wall_clock_hours": sum(seconds) / 3600 if logged else None,
        "machine": machine or machine_description(), "device": config["run"]["device"],
        "num_envs": config["run"]["num_envs"], "terrain": config["run"]["terrain"], "terrain_rows": rows,
        "terrain_level_final": level, "terrain_level_max": max(scalars["terrain_level"].values(), default=None),
        "goals_pct_final": _final(scalars["goals"], 100.0), "success_pct_final": _final(scalars["success"], 100.0),
        "reward_final": _final(scalars["reward"]), "log_dirs": [str(d) for d in run_dirs],
        "init_from": ckpt["meta"].get("init_from"), "shipped_at": time.strftime("%Y-%m-%d %H:%M"),
        "action_std_resets": resets,
        **train_commands(config, iterations, shipped, ckpt["meta"].get("init_from"), start_std(resets)),
        "curve": pack_curve(scalars),
    }
    return (merge_resumed(prior, card) if prior else card), scalars


def running_mean(values: list[float], window: int) -> list[float]:
    """Mean of each value and up to `window - 1` before it (the first ones average what there is)."""
    out, total = [], 0.0
    for i, v in enumerate(values):
        total += v
        if i >= window:
            total -= values[i - window]
        out.append(total / min(i + 1, window))
    return out


def plot_curve(scalars: dict[str, dict[int, float]], path: str | Path, title: str) -> Path:
    """The learning curve (reward, goals, terrain level, episode length against iteration), a small PNG;
    goals and terrain level also per course type where the run logged them. A curve that starts after
    iteration 0 (logs of earlier sessions lost, or a resumed card that stored none) is marked where it starts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = min((min(series) for series in scalars.values() if series), default=0)
    fig, axes = plt.subplots(2, 2, figsize=(8, 5), dpi=80, sharex=True)
    for ax, (name, label) in zip(axes.flat, CURVES):
        series = scalars.get(name, {})
        scale = 100.0 if name == "goals" else 1.0
        if series:
            ax.plot(list(series), [scale * v for v in series.values()], lw=1, color="black", label="all")
        else:
            ax.text(0.5, 0.5, "not logged", ha="center", va="center", transform=ax.transAxes)
        by_type = [(k, scalars.get(f"{name}_{k}", {})) for k in COURSE_TYPES]
        if any(s for _, s in by_type):
            for k, s in by_type:
                if s:  # a few episodes per type end per iteration: a running mean keeps the line readable
                    ax.plot(list(s), [scale * v for v in running_mean(list(s.values()), FINAL_WINDOW)],
                            lw=0.8, label=f"{k} (mean of {FINAL_WINDOW})")
            ax.legend(fontsize=5, ncol=3, loc="upper left")
        if first > 0:
            ax.axvline(first, color="grey", lw=0.8, ls="--")
            ax.text(0.01, 0.02, f"iterations < {first}: not logged", fontsize=5, color="grey",
                    transform=ax.transAxes)
        ax.set_ylabel(label, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("iteration", fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _num(value, fmt: str, unit: str = "") -> str:
    return "not logged" if value is None else f"{value:{fmt}}{unit}"


def _level_text(card: dict) -> str:
    """Parkour/terrain_level is the mean TL in [0, 1] (envs/parkour_env.py), not a row index."""
    tl, top = card["terrain_level_final"], card["terrain_rows"] - 1
    if tl is None:
        return _num(tl, ".2f")
    return f"{tl:.2f} (mean row {tl * top:.1f} of 0-{top}); highest mean TL {card['terrain_level_max']:.2f}"


def card_section(role: str, meta: dict, folder: Path, root: Path, reward_scale: float | None = None) -> str:
    """`reward_scale`: the regularisation weight of its training reward (vbcom.checkpoint.regularisation_scale)."""
    card, guard = meta.get("card") or {}, meta.get("guard")
    rel = folder.relative_to(root)
    lines = [f"## {meta['robot']} {role} (`{rel}/{role}.pt`)", ""]
    if not card:
        return "\n".join(lines + ["No model card stored in this checkpoint (ship it with ship.py).", ""])
    hours = card["wall_clock_hours"]
    rows = [("iterations", f"{card['iterations']}"),
            ("samples (env steps)", f"{card['samples']:,}" + ("" if card["logged_iterations"] == card["iterations"]
             else f" ({card['logged_iterations']} of {card['iterations']} iterations from the logs, the rest "
                  "counted from the configuration)")),
            ("wall-clock hours", _num(hours, ".2f") + (" (collection + learning of the logged iterations)"
                                                     if hours is not None else "")),
            ("machine", f"{card['machine']}; device {card['device']}, {card['num_envs']} envs"),
            ("terrain", f"{card['terrain']}, {card['terrain_rows']} curriculum rows"),
            (f"terrain level reached (mean TL, last {FINAL_WINDOW} iterations)", _level_text(card)),
            (f"goals reached (last {FINAL_WINDOW} iterations)", _num(card["goals_pct_final"], ".1f", " %")),
            (f"courses completed (last {FINAL_WINDOW} iterations)", _num(card["success_pct_final"], ".1f", " %")),
            (f"mean reward (last {FINAL_WINDOW} iterations)", _num(card["reward_final"], ".2f")),
            ("trained from", f"`{card['source']}` (logs: {', '.join(f'`{d}`' for d in card['log_dirs'])}), "
                             f"shipped {card['shipped_at']}")]
    if card.get("resumed_from"):
        was = card["resumed_from"]
        rows.append(("resumed from", f"the file shipped {was['shipped_at']} at iteration {was['iterations']} "
                     f"(`{was['source']}`); its card's totals are included above"
                     + ("" if was["curve_stored"] else ", its curve was not stored (drawn from this run on)")))
    if card.get("init_from"):
        src = card["init_from"]
        note = fold_note(src)
        fold = note + ", vbcom.blind_init" if note else ""
        rows.insert(1, ("initialised from", f"the weights of `{src['path']}` ({src['policy_type']} policy, "
                                            f"{src['iterations']} iterations; train.py --init-from{fold}); "
                                            "the iterations and samples above are this run's own"))
    if card.get("action_std_resets"):
        rows.append(("action-noise restarts (train.py --action-std)", restarts_text(card["action_std_resets"])))
    if reward_scale is not None:
        rows.append(("regularisation weight of its reward", f"x{reward_scale:.3g} of the paper's weights (its return "
                     "estimator's units: VBComPolicy compares a vision and a blind estimate only on one weight)"))
    if card.get("history"):
        rows.append(("history", card["history"]))
    if guard:
        rows.append(("joint-speed guard (VBComPolicy default)",
                     f"{guard['max_joint_speed']:.2f} rad/s: 99th percentile of the largest joint speed per step, "
                     f"{guard.get('steps', '?')} robot-steps on {', '.join(guard.get('terrains', []))}"))
    lines += ["| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    lines += ["", f"![{role} learning curve]({rel}/{role}_curve.png)", "",
              "Resume (fresh optimisers; the full training state stays in runs/, out of git):", "",
              "```", card["resume"], "```", "", reproduce_heading(card), ""] + reproduce_block(card, root)
    return "\n".join(lines)


def reproduce_block(card: dict, root: Path) -> list[str]:
    """The reproduce command in a code block. Where the --init-from file now holds other weights (a later
    ship.py replaced it), the block first takes the source weights from the commit that holds them
    (vbcom.source_weights) and the command starts from that copy."""
    src = card.get("init_from")
    where = locate_source(src, root) if src else None
    if where is None:
        return ["```", card["reproduce"], "```", ""]
    if where["commit"] is None:
        return [f"`{src['path']}` no longer holds the source weights ({where['reason']}); the command names "
                "the file as it was:", "", "```", card["reproduce"], "```", ""]
    words = shlex.split(card["reproduce"])
    words[words.index("--init-from") + 1] = fetch_name(src)
    return [f"`{src['path']}` now holds later weights; the source's are in commit {where['commit'][:12]}:", "",
            "```", f"git show {where['commit'][:12]}:{where['path']} > {fetch_name(src)}", shlex.join(words),
            "```", ""]


def reproduce_heading(card: dict) -> str:
    """The reproduce command replays the last stretch's settings for every iteration; a resumed card says so,
    since earlier stretches may have differed (robots per iteration, seeds; its history row tells)."""
    notes = ["from the same source weights"] if card.get("init_from") else []
    if card.get("resumed_from"):
        notes.append(f"with this stretch's settings for all {card['iterations']} iterations; "
                     "the history says where earlier stretches differed")
    later = [r for r in card.get("action_std_resets", []) if r["iteration"] > 0]
    if later:
        notes.append(f"it does not replay the action-noise restarts ({restarts_text(later)}): stop the run there "
                     "and resume it with that --action-std")
    head = "Reproduce" if card.get("init_from") else "Reproduce from scratch"
    return f"{head} ({'; '.join(notes)}):" if notes else f"{head}:"


def restarts_text(resets: list[dict]) -> str:
    """'std 0.25 at iteration 1,050; ...': --action-std restarts, in order."""
    return "; ".join(f"std {r['std']:g} at iteration {r['iteration']:,}" for r in resets)


def start_std(resets: list[dict]) -> float | None:
    """The action std a replay starts at: the last restart at iteration 0 (train.py --init-from X --action-std
    STD, or a new run's), None if the run kept its initial one."""
    at_start = [r["std"] for r in resets if r["iteration"] == 0]
    return at_start[-1] if at_start else None


HEADER = """# Shipped checkpoints

Trained policies shipped with the library, one folder per robot: `<robot>/{vision,blind,noisy}.pt`. They are
*slim* checkpoints (vbcom/shipping.py): weights, observation normalisers, the resolved configuration and
meta, no optimiser state. `vbcom.checkpoint.load_policy`, `VBComPolicy.from_checkpoints` and
`python play.py` (which loads them when no --vision/--blind/--noisy is given) read them; `train.py --resume`
continues from one with fresh optimisers. The vision checkpoint stores the calibrated joint-speed guard,
which `VBComPolicy` uses unless `max_joint_speed` is given.

This file is generated by `python ship.py` from the cards stored in the checkpoints; edit ship.py's inputs,
not this file.
"""


def write_readme(root: str | Path) -> Path:
    """checkpoints/README.md: the header and one section per shipped checkpoint under `root`."""
    import torch

    from vbcom.checkpoint import regularisation_scale

    root = Path(root)
    sections = [HEADER]
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        for role, path in shipped_checkpoints(folder).items():
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
            scale = regularisation_scale(ckpt["config"], (ckpt.get("infos") or {}).get("env_curriculum"))
            sections.append(card_section(role, ckpt["meta"], folder, root, scale))
    path = root / "README.md"
    path.write_text("\n".join(sections))
    return path


__all__ = ["ROLES", "card_facts", "plot_curve", "write_readme", "set_overrides", "train_commands", "machine_description"]
