"""The paper's evaluation metrics as pure functions of one setting's recorded per-step arrays.

A setting is N episodes run side by side for S steps (one env per episode). Arrays (numpy):
- `reward` (S, N): the step's total reward;
- `goals` (S, N): goals reached so far in the episode, after the step (cumulative count);
- `collision` (S, N) bool: some C_l^e link other than the feet touched the terrain this step (> 0.1 N);
- `speed` (S, N): base horizontal speed, m/s;
- `active` (S, N) bool: the step belongs to the episode (its first step up to and including its last);
- `failed` (N,) bool: the episode ended by a fall / into a gap (not by success or time-out).

Definitions:
- goals completed (%) = 100 * mean over episodes of goals reached / goals in the course;
- episode reward = mean over episodes of the summed reward;
- average velocity (m/s) = mean over episodes of the mean speed over the episode's steps;
- fail rate = fraction of episodes that failed;
- collision steps (%) = 100 * mean over episodes of (steps with a collision / episode steps) (the paper's
  "ratio of the number of steps with illegal contact to the total number of steps within an episode");
- reach steps = mean, over every goal reached in the setting, of the policy steps taken since the previous
  goal (the first goal: since the episode start): how long one challenge takes; NaN when no goal is reached.
Repeats are aggregated as mean and sample standard deviation (ddof = 1; 0 for a single repeat).
"""
from __future__ import annotations

import numpy as np

METRICS = ("goals_completed", "episode_reward", "average_velocity", "fail_rate", "collision_steps", "reach_steps")


def _episode_steps(active: np.ndarray) -> np.ndarray:
    steps = active.sum(axis=0).astype(float)
    if (steps == 0).any():
        raise ValueError("every episode needs at least one active step")
    return steps


def goals_completed(goals: np.ndarray, active: np.ndarray, num_goals: int) -> float:
    final = np.where(active, goals, 0).max(axis=0)
    return float(100.0 * np.mean(final / num_goals))


def episode_reward(reward: np.ndarray, active: np.ndarray) -> float:
    return float(np.mean((reward * active).sum(axis=0)))


def average_velocity(speed: np.ndarray, active: np.ndarray) -> float:
    return float(np.mean((speed * active).sum(axis=0) / _episode_steps(active)))


def fail_rate(failed: np.ndarray) -> float:
    return float(np.mean(failed.astype(float)))


def collision_steps(collision: np.ndarray, active: np.ndarray) -> float:
    return float(100.0 * np.mean((collision & active).sum(axis=0) / _episode_steps(active)))


def reach_steps(goals: np.ndarray, active: np.ndarray) -> float:
    """Mean steps between consecutive goals (the first from the episode start), pooled over episodes."""
    g = np.where(active, goals, 0)
    g = np.maximum.accumulate(g, axis=0)  # the count never drops inside an episode
    prev = np.vstack([np.zeros((1, g.shape[1]), dtype=g.dtype), g[:-1]])
    new = (g - prev) > 0  # steps at which a goal was reached
    if not new.any():
        return float("nan")
    step_no = np.arange(1, g.shape[0] + 1)[:, None]  # steps taken, counting this one
    events = np.where(new, step_no, 0)
    last = np.maximum.accumulate(events, axis=0)  # step of the latest goal so far (0: episode start)
    before = np.vstack([np.zeros((1, g.shape[1]), dtype=last.dtype), last[:-1]])
    return float(np.mean((step_no - before)[new]))


def setting_metrics(reward, goals, collision, speed, active, failed, num_goals: int) -> dict[str, float]:
    """All metrics of one setting (one batch of episodes)."""
    active = np.asarray(active, dtype=bool)
    return {
        "goals_completed": goals_completed(np.asarray(goals), active, num_goals),
        "episode_reward": episode_reward(np.asarray(reward, dtype=float), active),
        "average_velocity": average_velocity(np.asarray(speed, dtype=float), active),
        "fail_rate": fail_rate(np.asarray(failed, dtype=bool)),
        "collision_steps": collision_steps(np.asarray(collision, dtype=bool), active),
        "reach_steps": reach_steps(np.asarray(goals), active),
    }


def aggregate(repeats: list[dict[str, float]]) -> dict[str, tuple[float, float]]:
    """Mean and sample std (ddof 1) of every metric over repeats; NaN repeats (no goal reached) skipped."""
    if not repeats:
        raise ValueError("aggregate needs at least one repeat")
    out = {}
    for name in repeats[0]:
        vals = np.array([r[name] for r in repeats], dtype=float)
        vals = vals[~np.isnan(vals)]
        if vals.size == 0:
            out[name] = (float("nan"), float("nan"))
        else:
            out[name] = (float(vals.mean()), float(vals.std(ddof=1)) if vals.size > 1 else 0.0)
    return out
