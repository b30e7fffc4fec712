"""The model card of a run resumed from a shipped file: its totals and curve carry on without the old logs.

The full training state (runs/, TensorBoard logs included) is out of git and may not survive to the next
session, while a shipped file always does. So a shipped card stores its learning curve (`pack_curve`, at
most CURVE_POINTS points per series, a few KiB), `VBComRunner.load` keeps the card of the file a run
resumes from in the run's meta["resumed_card"], and `merge_resumed` makes the new card from it: iterations
before the resumed file's come from its card (samples, logged iterations, wall-clock hours, curve, history,
log folders), later ones from this run's logs.
"""
from __future__ import annotations

import math
from pathlib import Path

CURVE_POINTS = 1500  # per series: enough for a 4-panel PNG, small enough to ship in every card


def pack_curve(scalars: dict[str, dict[int, float]], points: int = CURVE_POINTS) -> dict:
    """name -> {"steps": [...], "values": [...]}: each series averaged over bins of equal iteration width,
    at most `points` of them (each bin is placed at the mean iteration of what it averages)."""
    packed = {}
    for name, series in scalars.items():
        if not series:
            continue
        width = max(1, math.ceil((max(series) + 1) / points))
        bins: dict[int, list[tuple[int, float]]] = {}
        for step, value in series.items():
            bins.setdefault(step // width, []).append((step, value))
        steps, values = [], []
        for key in sorted(bins):
            members = bins[key]
            steps.append(round(sum(s for s, _ in members) / len(members)))
            values.append(sum(v for _, v in members) / len(members))
        packed[name] = {"steps": steps, "values": values}
    return packed


def unpack_curve(packed: dict | None) -> dict[str, dict[int, float]]:
    """The inverse of pack_curve (at its resolution)."""
    return {name: dict(zip(s["steps"], s["values"])) for name, s in (packed or {}).items()}


def merge_curves(before: dict[str, dict[int, float]], after: dict[str, dict[int, float]], start: int) -> dict:
    """`before` below iteration `start`, `after` from it on, per series."""
    names = set(before) | set(after)
    return {name: {**{k: v for k, v in before.get(name, {}).items() if k < start},
                   **{k: v for k, v in after.get(name, {}).items() if k >= start}} for name in names}


def _sum(a, b):
    return None if a is None and b is None else (a or 0.0) + (b or 0.0)


def merge_resumed(prior: dict, own: dict) -> dict:
    """The card of a run resumed from a file whose card is `prior`, where `own` counts only this run's
    iterations (those from prior["iterations"] on): totals added, histories and log folders joined, the
    machine named per stretch where it changed."""
    card = dict(own)
    card["samples"] = prior["samples"] + own["samples"]
    card["logged_iterations"] = prior["logged_iterations"] + own["logged_iterations"]
    card["wall_clock_hours"] = _sum(prior.get("wall_clock_hours"), own.get("wall_clock_hours"))
    card["log_dirs"] = list(prior.get("log_dirs", [])) + [d for d in own["log_dirs"] if d not in prior.get("log_dirs", [])]
    if prior.get("machine"):  # the stretch before stays named; a new one only where the machine changed
        last_stretch = prior["machine"].rsplit(", then ", 1)[-1]
        card["machine"] = prior["machine"] if last_stretch == own["machine"] else \
            f"{prior['machine']} until iteration {prior['iterations']}, then {own['machine']}"
    if prior.get("terrain_level_max") is not None:
        card["terrain_level_max"] = max(prior["terrain_level_max"], own["terrain_level_max"] or 0.0)
    if prior.get("history"):
        card["history"] = prior["history"]
    card["resumed_from"] = {"iterations": prior["iterations"], "shipped_at": prior.get("shipped_at"),
                            "source": prior.get("source"), "curve_stored": bool(prior.get("curve"))}
    return card


def join_history(card: dict, new: str | None) -> None:
    """Append this ship's --history text to the history the card carries."""
    if new:
        card["history"] = f"{card['history']} {new}" if card.get("history") else new


def same_run_earlier(card: dict, shipped: dict | None) -> bool:
    """Whether the file shipped before (`shipped`, its card) is an earlier checkpoint of the very run that
    `card` describes (same run folder, fewer iterations), the case of a run resumed from its own
    full-state checkpoint rather than from the shipped file: its history then carries on as well. The
    shipped history already holds what a resumed card (`merge_resumed`) carries, plus that ship's text."""
    if not shipped or not shipped.get("source"):
        return False
    same_folder = Path(shipped["source"]).resolve().parent == Path(card["source"]).resolve().parent
    return same_folder and int(shipped["iterations"]) < int(card["iterations"])


def carry_history(card: dict, shipped: dict | None) -> None:
    """Take over the history of an earlier file of the same run (`same_run_earlier`)."""
    if same_run_earlier(card, shipped) and shipped.get("history"):
        card["history"] = shipped["history"]
