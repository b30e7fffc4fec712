"""bench/gap_crossings.py: how per-step traces are cut into gap crossings, survived or followed by a fall."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("gap_crossings", REPO / "bench" / "gap_crossings.py")
gap_crossings = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gap_crossings)


def _traces():
    """Two robots, 10 steps. Robot 0 crosses two gaps (steps 2-3, 6-7) and never ends; robot 1 is at a gap on
    steps 1-2, fails at step 4 (its episode's last step) and is at a gap again on step 6, in its next episode."""
    height = np.array([[0.78, 0.79], [0.77, 0.74], [0.74, 0.70], [0.72, 0.60], [0.78, 0.50],
                       [0.78, 0.78], [0.70, 0.60], [0.65, 0.78], [0.78, 0.78], [0.78, 0.78]])
    at_gap = np.zeros((10, 2), bool)
    at_gap[[2, 3, 6, 7], 0] = True
    at_gap[[1, 2, 6], 1] = True
    done = np.zeros((10, 2), bool)
    failed = np.zeros((10, 2), bool)
    done[4, 1] = failed[4, 1] = True
    return height, at_gap, done, failed


def test_crossings_take_the_lowest_pelvis_of_each_run_of_gap_steps_and_stop_at_the_episode_end():
    r = gap_crossings.crossings(*_traces())
    assert r["survived"] == pytest.approx([0.72, 0.65])  # robot 0's two crossings
    assert r["fell"] == pytest.approx([0.70])  # robot 1's crossing (steps 1-2), failed at step 4
    # away from gaps: robot 0 steps 0, 1, 4, 5, 8, 9; robot 1 step 0 and step 3 (steps 4 on are the next episode)
    assert sorted(r["walking"].tolist()) == pytest.approx(sorted([0.78, 0.77, 0.78, 0.78, 0.78, 0.78, 0.79, 0.60]))
    assert "survived_flight" not in r


def test_a_failure_later_than_the_window_after_the_crossing_is_not_the_crossings():
    r = gap_crossings.crossings(*_traces(), window=1)  # robot 1's crossing ends at step 3
    assert r["fell"] == []
    assert r["survived"] == pytest.approx([0.72, 0.65, 0.70])
    assert gap_crossings.crossings(*_traces(), window=2)["fell"] == pytest.approx([0.70])  # failure at 4 < 3 + 2


def test_runs_and_run_lengths_find_the_consecutive_true_values():
    assert gap_crossings.run_lengths(np.array([1, 1, 0, 1, 0, 0, 1, 1, 1], bool)) == [2, 1, 3]
    assert gap_crossings.run_lengths(np.zeros(4, bool)) == []
    assert gap_crossings.runs(np.array([0, 1, 1, 0, 1], bool)) == [(1, 3), (4, 5)]


def test_flight_gives_each_survived_crossing_its_longest_airborne_stretch_and_the_gaits_stretches():
    height, at_gap, done, failed = _traces()
    flight = np.zeros((10, 2), bool)
    flight[[6, 7], 0] = True  # robot 0's second crossing: 2 airborne steps
    flight[[0, 1], 0] = True  # away from gaps: one stretch of 2
    flight[4, 0] = True  # away from gaps: one stretch of 1
    flight[[3, 6], 1] = True  # robot 1: step 3 (away from gaps, counted); step 6 is its next episode
    r = gap_crossings.crossings(height, at_gap, done, failed, flight)
    assert r["survived_flight"] == [0, 2]
    assert sorted(r["walking_flight"]) == [1, 1, 2]
