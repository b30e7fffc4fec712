"""Metrics on a scripted setting with known goals, collisions and a fall; expected values by hand."""
import math

import numpy as np
import pytest

from vbcom.metrics import aggregate, setting_metrics


def _scripted():
    # two episodes, 10 recorded steps. Episode 0 runs all 10 steps, reaches goals after steps 3, 7 and 9
    # (1-based), collides on steps 4 and 5. Episode 1 falls at step 4 (active steps 1..4), reaches one goal
    # after step 2, collides on step 4; its later steps (an auto-reset episode) must be ignored.
    s, n = 10, 2
    goals = np.zeros((s, n), dtype=int)
    goals[2:, 0] = 1
    goals[6:, 0] = 2
    goals[8:, 0] = 3
    goals[1:, 1] = 1
    goals[6:, 1] = 5  # after the episode: ignored
    active = np.zeros((s, n), dtype=bool)
    active[:, 0] = True
    active[:4, 1] = True
    collision = np.zeros((s, n), dtype=bool)
    collision[[3, 4], 0] = True
    collision[3, 1] = True
    collision[7, 1] = True  # after the episode: ignored
    reward = np.ones((s, n))
    reward[:, 1] = 2.0
    speed = np.full((s, n), 0.5)
    speed[:4, 1] = [0.2, 0.4, 0.6, 0.8]
    failed = np.array([False, True])
    return dict(reward=reward, goals=goals, collision=collision, speed=speed, active=active, failed=failed)


def test_scripted_setting_metrics():
    m = setting_metrics(**_scripted(), num_goals=8)
    assert m["goals_completed"] == pytest.approx(100 * (3 / 8 + 1 / 8) / 2)  # 25 %
    assert m["episode_reward"] == pytest.approx((10 * 1.0 + 4 * 2.0) / 2)  # 9
    assert m["average_velocity"] == pytest.approx((0.5 + 0.5) / 2)  # ep1: (0.2+0.4+0.6+0.8)/4 = 0.5
    assert m["fail_rate"] == pytest.approx(0.5)
    assert m["collision_steps"] == pytest.approx(100 * (2 / 10 + 1 / 4) / 2)  # 22.5 %
    # intervals: ep0 3, 4, 2; ep1 2 -> mean 11 / 4
    assert m["reach_steps"] == pytest.approx(11 / 4)


def test_no_goal_reach_steps_is_nan_and_aggregate_skips_it():
    d = _scripted()
    d["goals"] = np.zeros_like(d["goals"])
    m = setting_metrics(**d, num_goals=8)
    assert math.isnan(m["reach_steps"]) and m["goals_completed"] == 0.0
    agg = aggregate([{"reach_steps": float("nan"), "fail_rate": 0.2},
                     {"reach_steps": 4.0, "fail_rate": 0.4}, {"reach_steps": 6.0, "fail_rate": 0.6}])
    assert agg["reach_steps"] == (5.0, pytest.approx(math.sqrt(2.0)))
    assert agg["fail_rate"][0] == pytest.approx(0.4) and agg["fail_rate"][1] == pytest.approx(0.2)


def test_empty_episode_is_an_error():
    d = _scripted()
    d["active"][:, 1] = False
    with pytest.raises(ValueError, match="at least one active step"):
        setting_metrics(**d, num_goals=8)
