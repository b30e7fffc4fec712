"""How VB-Com used its two policies (vbcom/evaluation/switch_stats.py), on scripted traces counted by hand."""
import math

import numpy as np
import pytest

from vbcom.evaluation.switch_stats import (acting_margins, handover_timing, pooled_switch_stats, switch_causes,
                                          switch_stats)

T, F = True, False


def test_scripted_trace():
    # robot 0: 4 active steps V V B V (2 switches), failed under vision. Robot 1: 2 active steps B B, failed
    # under blind; its steps after the episode (auto-reset, vision again) must not count
    use_vision = np.array([[T, F], [T, F], [F, T], [T, T]])
    active = np.array([[T, T], [T, T], [T, F], [T, F]])
    out = switch_stats(use_vision, active, np.array([T, T]))
    assert out["vision_steps"] == pytest.approx(100 * 3 / 6)
    assert out["switches_per_episode"] == pytest.approx((2 + 0) / 2)
    assert out["fails_under_vision"] == pytest.approx(50.0)


def test_no_failure_gives_nan_share_and_bad_shapes_are_refused():
    out = switch_stats(np.array([[T], [T]]), np.array([[T], [T]]), np.array([F]))
    assert out["vision_steps"] == 100.0 and out["switches_per_episode"] == 0.0
    assert math.isnan(out["fails_under_vision"])
    with pytest.raises(ValueError, match="one shape"):
        switch_stats(np.ones((3, 2), bool), np.ones((2, 2), bool), np.zeros(2, bool))
    with pytest.raises(ValueError, match="at least one active step"):
        switch_stats(np.ones((2, 1), bool), np.zeros((2, 1), bool), np.zeros(1, bool))


def _estimates(steps, g_b):
    """Estimate columns of a one-robot trace: smoothed G_v 0.6 and G_th 0.3 throughout, G_b as given."""
    return {"g_b": np.array(g_b, dtype=float).reshape(steps, 1), "g_v_smooth": np.full((steps, 1), 0.6),
            "g_th": np.full((steps, 1), 0.3)}


def test_pooling_pads_the_shorter_setting_with_inactive_steps():
    # a: 1 of 3 steps vision, one switch to blind at step 1 with G_b 0.2 (< 0.6 and <= G_th 0.3: threshold)
    a = {"use_vision": np.array([[1.0], [0.0], [0.0]]), "active": np.array([[T], [T], [T]]),
         **_estimates(3, [0.5, 0.2, 0.2])}
    b = {"use_vision": np.array([[1.0]]), "active": np.array([[T]]), **_estimates(1, [0.5])}  # failed under vision
    out = pooled_switch_stats([a, b], [np.array([F]), np.array([T])])
    assert out["vision_steps"] == pytest.approx(100 * 2 / 4)
    assert out["switches_per_episode"] == pytest.approx(0.5)
    assert out["fails_under_vision"] == pytest.approx(100.0)
    assert out["blind_by_threshold"] == pytest.approx(100.0)
    # the same switch made by the comparison (G_b 0.9 >= 0.6) counts 0 % for the threshold
    a_cmp = {**a, **_estimates(3, [0.5, 0.9, 0.9])}
    assert pooled_switch_stats([a_cmp, b], [np.array([F]), np.array([T])])["blind_by_threshold"] == 0.0
    # no switch to blind at all: NaN, which the table prints as n/a
    assert math.isnan(pooled_switch_stats([b], [np.array([T])])["blind_by_threshold"])


def test_switch_causes_classify_each_switch_to_blind_by_the_estimates_at_its_step():
    # robot 0: V B V B: to blind at step 1 (G_b 0.9 >= smoothed G_v 0.5: comparison) and at step 3
    # (G_b 0.2 < 0.6 but <= G_th 0.3: threshold). Robot 1: V V then inactive B (auto-reset): not a switch
    use_vision = np.array([[1.0, 1.0], [0.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
    active = np.array([[T, T], [T, T], [T, F], [T, F]])
    g_b = np.array([[0.5, 0.5], [0.9, 0.5], [0.5, 0.0], [0.2, 0.0]])
    g_v_smooth = np.array([[0.6, 0.6], [0.5, 0.6], [0.6, 0.6], [0.6, 0.6]])
    g_th = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.3, 0.0]])
    out = switch_causes({"use_vision": use_vision, "active": active, "g_b": g_b, "g_v_smooth": g_v_smooth,
                         "g_th": g_th})
    assert out["to_blind"] == 2 and out["to_blind_per_episode"] == 1.0
    assert out["by_comparison"] == 0.5 and out["by_threshold"] == 0.5
    never = switch_causes({"use_vision": np.ones((2, 1)), "active": np.ones((2, 1), bool), "g_b": np.zeros((2, 1)),
                           "g_v_smooth": np.zeros((2, 1)), "g_th": np.zeros((2, 1))})
    assert never["to_blind"] == 0 and math.isnan(never["by_threshold"])


def _timing_trace():
    """Robot 0: V V B B V V, all active, at a feature on steps 1-2, fails on its last step (5): switches at
    step 2 (at a feature) and step 4. Robot 1: V V V V then inactive; its 'feature' steps 4-5 are after its
    episode and must not count."""
    use_vision = np.array([[1, 1], [1, 1], [0, 1], [0, 1], [1, 1], [1, 1]], dtype=float)
    active = np.array([[T, T], [T, T], [T, T], [T, T], [T, F], [T, F]])
    at_feature = np.array([[F, F], [T, F], [T, F], [F, F], [F, T], [F, T]])
    return {"use_vision": use_vision, "active": active, "at_feature": at_feature}, np.array([T, F])


def test_handover_timing_counted_by_hand():
    trace, failed = _timing_trace()
    # window 2: the fall (robot 0, step 5) is "soon" from steps 4 and 5: 2 of the 10 active steps; of the
    # two switch steps (2, 4) one: hazard (1/2) / (2/10) = 2.5
    out = handover_timing(trace, failed, window=2)
    assert out["switches_at_features"] == pytest.approx(50.0)
    assert out["steps_at_features"] == pytest.approx(100 * 2 / 10)
    assert out["fall_hazard_after_switch"] == pytest.approx(2.5)
    # split by direction: step 4 switched to vision and is "soon" (1 / 0.2 = 5), step 2 to blind is not (0)
    assert out["fall_hazard_to_vision"] == pytest.approx(5.0)
    assert out["fall_hazard_to_blind"] == 0.0
    # window 50: every step of robot 0 (6 of 10) is within 50 steps of its fall, both switches too: 1 / 0.6
    assert handover_timing(trace, failed)["fall_hazard_after_switch"] == pytest.approx(1 / 0.6)


def test_handover_timing_without_features_failures_or_switches_is_nan():
    trace, failed = _timing_trace()
    no_features = {k: v for k, v in trace.items() if k != "at_feature"}
    out = handover_timing(no_features, failed, window=2)
    assert math.isnan(out["switches_at_features"]) and math.isnan(out["steps_at_features"])
    assert out["fall_hazard_after_switch"] == pytest.approx(2.5)  # needs no feature flag
    assert math.isnan(handover_timing(trace, np.array([F, F]))["fall_hazard_after_switch"])
    steady = {**trace, "use_vision": np.ones((6, 2))}
    out = handover_timing(steady, failed)
    assert math.isnan(out["switches_at_features"]) and math.isnan(out["fall_hazard_after_switch"])
    assert math.isnan(out["fall_hazard_to_vision"]) and math.isnan(out["fall_hazard_to_blind"])
    assert out["steps_at_features"] == pytest.approx(20.0)
    to_blind_only = {**trace, "use_vision": np.array([[1, 1], [1, 1], [0, 1], [0, 1], [0, 1], [0, 1]], dtype=float)}
    out = handover_timing(to_blind_only, failed, window=2)
    assert math.isnan(out["fall_hazard_to_vision"]) and out["fall_hazard_to_blind"] == 0.0
    with pytest.raises(ValueError, match="window must be >= 1"):
        handover_timing(trace, failed, window=0)


def test_pooled_feature_shares_need_the_flag_in_every_setting():
    trace, failed = _timing_trace()
    est = _estimates(6, [0.5] * 6)
    est = {k: np.repeat(v, 2, axis=1) for k, v in est.items()}
    with_flag = {**trace, **est}
    without = {k: v for k, v in with_flag.items() if k != "at_feature"}
    both = pooled_switch_stats([with_flag, with_flag], [failed, failed])
    assert both["switches_at_features"] == pytest.approx(50.0) and both["steps_at_features"] == pytest.approx(20.0)
    mixed = pooled_switch_stats([with_flag, without], [failed, failed])
    assert math.isnan(mixed["switches_at_features"]) and math.isnan(mixed["steps_at_features"])


def test_acting_margins_split_the_comparison_by_the_policy_that_made_the_state():
    # robot 0: V V B B V, 5 active steps; robot 1: B V, then inactive (its later values must not count).
    # margin = smoothed G_v - G_b per step; a step counts under the policy of the step before it.
    use_vision = np.array([[T, F], [T, T], [F, T], [F, T], [T, T]])
    active = np.array([[T, T], [T, T], [T, F], [T, F], [T, F]])
    g_v_smooth = np.array([[1.0, 1.0], [1.5, 2.0], [1.0, 9.0], [1.0, 9.0], [2.0, 9.0]])
    g_b = np.array([[1.0, 1.0], [1.0, 1.0], [1.2, 0.0], [0.4, 0.0], [1.0, 0.0]])
    # margins: robot 0 steps 1-4 = 0.5, -0.2, 0.6, 1.0; robot 1 step 1 = 1.0
    # after vision: robot 0 steps 1, 2 (steps 0, 1 vision) -> 0.5, -0.2; after blind: robot 0 steps 3, 4
    # -> 0.6, 1.0 and robot 1 step 1 (step 0 blind) -> 1.0
    trace = {"use_vision": use_vision, "active": active, "g_v_smooth": g_v_smooth, "g_b": g_b}
    out = acting_margins(trace)
    assert out["margin_after_vision"] == pytest.approx((0.5 - 0.2) / 2)
    assert out["margin_after_blind"] == pytest.approx((0.6 + 1.0 + 1.0) / 3)
    only_vision = acting_margins({**trace, "use_vision": np.ones_like(use_vision)})
    assert math.isnan(only_vision["margin_after_blind"])
