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
    survived, fell, walking = gap_crossings.crossings(*_traces())
    assert survived == pytest.approx([0.72, 0.65])  # robot 0's two crossings
    assert fell == pytest.approx([0.70])  # robot 1's crossing (steps 1-2), failed at step 4
    # away from gaps: robot 0 steps 0, 1, 4, 5, 8, 9; robot 1 step 0 and step 3 (steps 4 on are the next episode)
    assert sorted(walking.tolist()) == pytest.approx(sorted([0.78, 0.77, 0.78, 0.78, 0.78, 0.78, 0.79, 0.60]))


def test_a_failure_later_than_the_window_after_the_crossing_is_not_the_crossings():
    survived, fell, _ = gap_crossings.crossings(*_traces(), window=1)  # robot 1's crossing ends at step 3
    assert fell == []
    assert survived == pytest.approx([0.72, 0.65, 0.70])
    _, fell, _ = gap_crossings.crossings(*_traces(), window=2)  # failure at step 4 < 3 + 2
    assert fell == pytest.approx([0.70])
