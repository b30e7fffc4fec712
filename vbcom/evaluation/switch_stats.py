"""How the VB-Com composite used its two policies in one setting: pure functions of the recorded trace.

Not metrics of the paper's Table I, but what explains them: the paper reads its 100 % rows as VB-Com
"switching to the blind policy more often", and whether a composite fails while the vision action is
acting (the switch came too late) or the blind one (it could not recover) says which part to improve.

Inputs (numpy): `use_vision` (S, N) bool, the action sent at each step was the vision policy's;
`active` (S, N) bool, the step belongs to the episode; `failed` (N,) bool, the episode ended by failure.
- vision steps (%) = 100 * vision-acting active steps / active steps, pooled over the setting's episodes;
- switches per episode = mean over episodes of the changes of the acting policy between consecutive
  active steps;
- fails under vision (%) = 100 * failed episodes whose last step was acted by the vision policy / failed
  episodes; NaN when no episode failed.

`switch_causes` says which half of the rule sent the composite to blind, from the trace's estimates at each
switch step: the comparison (G_b at or above the smoothed G_v: the estimators prefer blind) or the threshold
alone (G_b below G_th: a sudden fall of G_b, the collisions the paper's threshold is for). `trace_switch_stats`
adds its threshold share to the three above as "switches to blind by G_th (%)".

`handover_timing` says when the switches come: the share of them made at a terrain feature (the trace's
`at_feature`, recorded by the evaluation runner from `ParkourEnv.near_feature`: a gap, hurdle or obstacle
within 0.5 m of the base) next to the share of all active steps spent there, and the fall hazard after a
switch: P(the episode fails within `FALL_WINDOW` steps after a switch step) / P(it fails within
`FALL_WINDOW` steps after any active step). 1 means a switch is followed by a fall no more often than any
step is; above 1, handovers precede falls. The same ratio for the switches to vision alone and to blind
alone says which policy takes over badly. NaN without a switch (of that direction), without a failure, or
(feature shares) without `at_feature` in the trace.

`acting_margins` says whether the comparison follows the terrain or the acting policy: the mean of smoothed
G_v - G_b over the steps whose state the vision policy's action made (the step before acted by vision, both
in the episode), and the same after blind steps. The rule wants vision where the margin is > 0; a margin
that flips sign with the acting policy (each estimator rating its own policy's motion higher) makes every
phase sticky, and then the switches come from the estimates' fluctuations (docs/training_log.md,
thirty-second session). NaN where no such step exists.
"""
from __future__ import annotations

import numpy as np

from vbcom.evaluation.recorder import FEATURE_KEY, pad_steps

SWITCH_STATS = ("vision_steps", "switches_per_episode", "fails_under_vision", "blind_by_threshold",
                "switches_at_features", "steps_at_features", "fall_hazard_after_switch", "fall_hazard_to_vision",
                "fall_hazard_to_blind", "margin_after_vision", "margin_after_blind")
SWITCH_TITLES = {"vision_steps": "Vision Steps(%)", "switches_per_episode": "Switches per Episode",
                 "fails_under_vision": "Fails under Vision(%)", "blind_by_threshold": "To Blind by G_th(%)",
                 "switches_at_features": "Switches at Features(%)", "steps_at_features": "Steps at Features(%)",
                 "fall_hazard_after_switch": "Fall Hazard after Switch(x)",
                 "fall_hazard_to_vision": "after Switch to Vision(x)", "fall_hazard_to_blind": "after Switch to Blind(x)",
                 "margin_after_vision": "G_v - G_b after Vision Steps", "margin_after_blind": "after Blind Steps"}
TRACE_INPUTS = ("use_vision", "active", "g_b", "g_v_smooth", "g_th")  # what trace_switch_stats reads
FALL_WINDOW = 50  # steps after a switch in which a fall counts against it (1 s at the shipped 50 Hz policy)


def switch_steps(use_vision: np.ndarray, active: np.ndarray) -> np.ndarray:
    """(S, N) bool: the acting policy at this step differs from the step before, both in the episode (a
    switch is counted at the step whose choice is new; never at step 0)."""
    switch = np.zeros_like(active, dtype=bool)
    switch[1:] = (use_vision[1:] != use_vision[:-1]) & active[1:] & active[:-1]
    return switch


def switch_stats(use_vision, active, failed) -> dict[str, float]:
    use_vision = np.asarray(use_vision, dtype=bool)
    active = np.asarray(active, dtype=bool)
    failed = np.asarray(failed, dtype=bool)
    if use_vision.shape != active.shape:
        raise ValueError(f"use_vision {use_vision.shape} and active {active.shape} must have one shape (S, N)")
    steps = active.sum(axis=0)
    if (steps == 0).any():
        raise ValueError("every episode needs at least one active step")
    changed = switch_steps(use_vision, active)
    last = steps - 1  # an episode's active steps are its first ones (recorder.SettingRecorder)
    at_end = use_vision[last, np.arange(use_vision.shape[1])]
    return {
        "vision_steps": float(100.0 * (use_vision & active).sum() / active.sum()),
        "switches_per_episode": float(changed.sum(axis=0).mean()),
        "fails_under_vision": float(100.0 * at_end[failed].mean()) if failed.any() else float("nan"),
    }


def trace_switch_stats(trace: dict, failed) -> dict[str, float]:
    """`switch_stats` of one recorded trace (TRACE_INPUTS, (S, N) each) plus `blind_by_threshold`: the share
    (%) of its switches to blind made by the threshold alone (`switch_causes`; NaN without such a switch)."""
    out = switch_stats(np.asarray(trace["use_vision"]) > 0.5, trace["active"], failed)
    out["blind_by_threshold"] = 100.0 * switch_causes(trace)["by_threshold"]
    out.update(handover_timing(trace, failed))
    out.update(acting_margins(trace))
    return out


def acting_margins(trace: dict) -> dict[str, float]:
    """margin_after_vision, margin_after_blind: mean smoothed G_v - G_b over the active steps whose previous
    (active) step was acted by vision, resp. blind (module docstring)."""
    use_vision = np.asarray(trace["use_vision"]) > 0.5
    active = np.asarray(trace["active"], dtype=bool)
    margin = np.asarray(trace["g_v_smooth"], dtype=float) - np.asarray(trace["g_b"], dtype=float)
    after = active[1:] & active[:-1]
    out = {}
    for key, acted in (("margin_after_vision", use_vision[:-1]), ("margin_after_blind", ~use_vision[:-1])):
        steps = after & acted
        out[key] = float(margin[1:][steps].mean()) if steps.any() else float("nan")
    return out


def handover_timing(trace: dict, failed, window: int = FALL_WINDOW) -> dict[str, float]:
    """switches_at_features, steps_at_features (%), fall_hazard_after_switch and its split by the policy
    switched to, fall_hazard_to_vision and fall_hazard_to_blind (x), of one trace (module docstring). A switch
    is counted at the step whose choice differs from the step before (both active)."""
    use_vision = np.asarray(trace["use_vision"]) > 0.5
    active = np.asarray(trace["active"], dtype=bool)
    failed = np.asarray(failed, dtype=bool)
    if window < 1:
        raise ValueError(f"window must be >= 1 step, got {window}")
    switch = switch_steps(use_vision, active)
    nan = float("nan")
    out = {"switches_at_features": nan, "steps_at_features": nan, "fall_hazard_after_switch": nan,
           "fall_hazard_to_vision": nan, "fall_hazard_to_blind": nan}
    if FEATURE_KEY in trace:
        at = np.asarray(trace[FEATURE_KEY], dtype=bool)
        out["steps_at_features"] = float(100.0 * (at & active).sum() / max(active.sum(), 1))
        if switch.any():
            out["switches_at_features"] = float(100.0 * (at & switch).sum() / switch.sum())
    last = active.sum(axis=0) - 1  # an episode's active steps are its first ones
    fall_step = np.where(failed, last, -1)  # -1: never fails, so never "ahead"
    ahead = fall_step[None, :] - np.arange(active.shape[0])[:, None]
    soon = (ahead >= 0) & (ahead < window)  # fails within `window` steps from this one
    base = soon[active].mean() if active.any() else 0.0
    if base > 0:
        for key, steps in (("fall_hazard_after_switch", switch), ("fall_hazard_to_vision", switch & use_vision),
                           ("fall_hazard_to_blind", switch & ~use_vision)):
            if steps.any():
                out[key] = float(soon[steps].mean() / base)
    return out


def pooled_switch_stats(traces: list[dict], failed: list[np.ndarray]) -> dict[str, float]:
    """`trace_switch_stats` over the episodes of several settings (traces of different lengths padded inactive)."""
    steps = max(np.asarray(t["use_vision"]).shape[0] for t in traces)
    keys = TRACE_INPUTS + ((FEATURE_KEY,) if all(FEATURE_KEY in t for t in traces) else ())
    merged = {k: np.concatenate([pad_steps(np.asarray(t[k]), steps) for t in traces], axis=1) for k in keys}
    return trace_switch_stats(merged, np.concatenate(failed))


def switch_causes(trace: dict) -> dict[str, float]:
    """Switches to blind in one setting's `trace` (use_vision, active, g_b, g_v_smooth, g_th; (S, N) each)
    and the share of them made by the comparison (G_b >= smoothed G_v) and by the threshold alone
    (G_b < smoothed G_v and G_b <= G_th); the shares are NaN without a switch to blind."""
    use_vision = np.asarray(trace["use_vision"]) > 0.5
    active = np.asarray(trace["active"], dtype=bool)
    steps, robots = np.nonzero(switch_steps(use_vision, active) & ~use_vision)  # the steps that chose blind
    g_b = np.asarray(trace["g_b"])[steps, robots]
    comparison = g_b >= np.asarray(trace["g_v_smooth"])[steps, robots]
    threshold = ~comparison & (g_b <= np.asarray(trace["g_th"])[steps, robots])
    n = len(steps)
    return {"to_blind": n, "to_blind_per_episode": n / active.shape[1],
            "by_comparison": float(comparison.mean()) if n else float("nan"),
            "by_threshold": float(threshold.mean()) if n else float("nan")}
