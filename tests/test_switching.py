"""The switching rule on scripted estimate sequences; expected choices worked out by hand in the comments."""
import pytest
import torch

from robots.configclass import ConfigError, from_dict
from vbcom.switching import SwitchCfg, SwitchRule

V, B = True, False


def _run(rule, gv, gb, speed=None):
    speed = speed or [0.0] * len(gv)
    out = []
    for a, b, s in zip(gv, gb, speed):
        out.append(bool(rule(torch.tensor([a]), torch.tensor([b]), torch.tensor([s]))[0]))
    return out


# 10 calm steps (G_v 10, G_b 9), a collision at step 10 (G_v 6, G_b 5), calm again from step 11.
GV = [10.0] * 10 + [6.0] + [10.0] * 9
GB = [9.0] * 10 + [5.0] + [9.0] * 9


def test_sharp_drop_switches_to_blind_holds_for_period_and_recovers():
    rule = SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0)
    choice = _run(rule, GV, GB)
    # step 10: smoothed G_v = (4*10 + 6)/5 = 9.2 > G_b = 5, but G_th = mean(9,9,9,9,9) - 0.5 = 8.5 > 5 -> blind.
    # steps 11, 12: the rule wants vision again (G_th = 8.2 - 0.5 = 7.7 < 9 < 9.2) but the switch holds 3 steps.
    # step 13: 3 steps since the switch -> vision.
    assert choice == [V] * 10 + [B, B, B] + [V] * 7


def test_hold_blind_lets_a_second_collision_right_after_a_return_to_vision_switch_at_once():
    # collisions at steps 10 and 14: after the first, blind holds 10..12 and vision returns at 13
    gv = [10.0] * 10 + [6.0] + [10.0] * 3 + [6.0] + [10.0] * 5
    gb = [9.0] * 10 + [5.0] + [9.0] * 3 + [5.0] + [9.0] * 5
    both = _run(SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0), gv, gb)
    blind = _run(SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0, hold="blind"), gv, gb)
    # both: the return to vision at 13 holds 13..15, so the collision at 14 is not answered (step 15 wants
    # vision again: smoothed G_v = (10,10,10,6,10) -> 9.2 > 9 > G_th = mean(9,9,9,9,5) - 0.5 = 7.7).
    assert both == [V] * 10 + [B] * 3 + [V] * 7
    # blind: step 14 switches at once (G_th = 9 - 0.5 = 8.5 > 5) and holds 14..16; vision again at 17
    # (smoothed G_v over steps 13..17 = (10,6,10,10,10) -> 9.2 > 9 > G_th = mean(9,9,5,9,9) - 0.5 = 7.7).
    assert blind == [V] * 10 + [B] * 3 + [V] + [B] * 3 + [V] * 3
    with pytest.raises(ValueError, match="unknown hold 'vision'; valid"):
        SwitchCfg(hold="vision")


def test_longer_period_holds_longer():
    rule = SwitchRule(1, window=5, alpha=0.5, period=6, max_joint_speed=10.0)
    assert _run(rule, GV, GB) == [V] * 10 + [B] * 6 + [V] * 4


def test_joint_speed_guard_blocks_the_switch():
    # the drop lasts two steps (10, 11); the joints are fast at step 10 only.
    gv = [10.0] * 10 + [6.0, 6.0] + [10.0] * 8
    gb = [9.0] * 10 + [5.0, 5.0] + [9.0] * 8
    speed = [0.0] * 10 + [20.0] + [0.0] * 9
    rule = SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0)
    # step 10 is blocked (20 > 10 rad/s). step 11: smoothed G_v = (3*10+6+6)/5 = 8.4 > 5,
    # G_th = mean(9,9,9,9,5) - 0.5 = 7.7 > 5 -> blind; holds for steps 11..13. step 14: G_v window
    # (6,6,10,10,10) -> 8.4 < 9 -> still blind. step 15: (6,10,10,10,10) -> 9.2 > 9 > G_th =
    # mean(5,5,9,9,9) - 0.5 = 6.9 -> vision.
    assert _run(rule, gv, gb, speed) == [V] * 11 + [B] * 4 + [V] * 5


def test_without_threshold_only_the_comparison_decides():
    gv = [10.0] * 10 + [6.0] + [10.0] * 4 + [10.0] * 5
    gb = [9.0] * 10 + [5.0] + [9.0] * 4 + [11.0] * 5
    rule = SwitchRule(1, window=5, alpha=None, period=3, max_joint_speed=10.0)
    # step 10: 9.2 > 5 -> still vision (the threshold variant would switch here).
    # step 15: G_b = 11 > smoothed G_v = 10 -> blind; it stays blind while G_b > G_v.
    assert _run(rule, gv, gb) == [V] * 15 + [B] * 5
    with_th = SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0)
    assert _run(with_th, gv, gb)[10] is B


def test_smoothing_ignores_a_single_abnormal_vision_estimate():
    # G_v spikes low for one step (to 5); smoothed (4*10+5)/5 = 9 is still > G_b = 8.8 > G_th = 8.3 -> vision.
    gv = [10.0] * 6 + [5.0] + [10.0] * 3
    gb = [8.8] * 10
    rule = SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0)
    assert _run(rule, gv, gb) == [V] * 10


def test_batched_robots_are_independent_and_reset_clears_windows():
    rule = SwitchRule(2, window=5, alpha=0.5, period=3, max_joint_speed=10.0)
    for a, b in zip(GV[:11], GB[:11]):
        out = rule(torch.tensor([a, 10.0]), torch.tensor([b, 9.0]), torch.zeros(2))
    assert out.tolist() == [B, V]
    d = rule.diagnostics()
    assert torch.allclose(d["g_v_smooth"], torch.tensor([9.2, 10.0]))
    assert torch.allclose(d["g_th"], torch.tensor([8.5, 8.5]))
    rule.reset(torch.tensor([0]))
    assert rule.use_vision.tolist() == [V, V] and rule.count.tolist() == [0, 11]
    # after the reset robot 0 has no history: G_th = its own G_b - 0.5, so (G_v 6, G_b 5) -> vision
    out = rule(torch.tensor([6.0, 10.0]), torch.tensor([5.0, 9.0]), torch.zeros(2))
    assert out.tolist() == [V, V]


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
@pytest.mark.parametrize("hold,confirm,margin,backoff", [("both", 1, 0.0, 1.0), ("blind", 1, 0.0, 1.0),
                                                         ("both", 2, 0.0, 1.0), ("both", 1, 0.5, 1.0),
                                                         ("both", 1, 0.0, 3.0)])
def test_rule_is_scriptable_with_the_same_choices(hold, confirm, margin, backoff):
    gv = GV + [6.0, 6.0] + [10.0] * 5  # a second, two-step collision 11 steps after the first
    gb = GB + [5.0, 5.0] + [9.0] * 5
    rule = SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0, hold=hold, confirm=confirm,
                      return_margin=margin, backoff=backoff)
    scripted = torch.jit.script(SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0, hold=hold,
                                           confirm=confirm, return_margin=margin, backoff=backoff))
    assert _run(scripted, gv, gb) == _run(rule, gv, gb)


def test_confirm_ignores_a_one_step_blip_and_answers_a_lasting_drop_a_step_later():
    # the one-step collision of GV/GB: step 10 wants blind (streak 1 < 2), step 11 wants vision again
    # (smoothed G_v = (10,10,10,6,10) -> 9.2 > 9 > G_th = mean(9,9,9,9,5) - 0.5 = 7.7): no switch at all
    assert _run(SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0, confirm=2), GV, GB) == [V] * 20
    assert _run(SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0, confirm=1), GV, GB) == \
        _run(SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0), GV, GB)  # 1 = the paper's rule
    gv = [10.0] * 10 + [6.0, 6.0] + [10.0] * 8  # a two-step drop
    gb = [9.0] * 10 + [5.0, 5.0] + [9.0] * 8
    # step 10 wants blind (streak 1); step 11 too (smoothed G_v 8.4 > 5 but G_th = mean(9,9,9,9,5) - 0.5 = 7.7
    # > 5): streak 2 -> blind at 11, held 11..13. Steps 12-14 want blind (smoothed G_v 8.4 < 9); 15 wants
    # vision (9.2 > 9 > G_th = mean(5,5,9,9,9) - 0.5 = 6.9, streak 1), 16 too (10 > 9 > 7.7, streak 2) -> vision.
    rule = SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0, confirm=2)
    assert _run(rule, gv, gb) == [V] * 11 + [B] * 5 + [V] * 4
    # the paper's rule on the same drop: blind at 10, held 10..12, wants blind to 14, vision at 15
    paper = SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0)
    assert _run(paper, gv, gb) == [V] * 10 + [B] * 5 + [V] * 5


def test_return_margin_delays_only_the_way_back_to_vision():
    # the collision of GV/GB; the paper's rule returns to vision at 13 (test above). With margin 0.5, step 13
    # (smoothed G_v = (10,6,10,10,10) -> 9.2) and 14 (9.2) do not beat G_b + 0.5 = 9.5; step 15 (10 > 9.5,
    # G_th = mean(5,9,9,9,9) - 0.5 = 7.7 < 9) goes back.
    assert _run(SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0, return_margin=0.5), GV, GB) == \
        [V] * 10 + [B] * 5 + [V] * 5
    # margin 1.5: G_v 10 never beats 9 + 1.5, so blind keeps the rest; yet vision kept steps 0-9, where the
    # margin is 1 < 1.5: leaving vision still needs smoothed G_v <= G_b (or G_b <= G_th)
    assert _run(SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0, return_margin=1.5), GV, GB) == \
        [V] * 10 + [B] * 10
    assert _run(SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0, return_margin=0.0), GV, GB) == \
        _run(SwitchRule(1, window=5, alpha=0.5, period=3, max_joint_speed=10.0), GV, GB)  # 0 = the paper's rule


# window 1 and no threshold: the rule wants whichever estimate is higher; here blind on even steps, vision on odd
FLIP_GV = [0.0, 1.0] * 12 + [0.0]
FLIP_GB = [1.0, 0.0] * 12 + [1.0]


def test_backoff_lengthens_each_blind_hold_of_an_episode():
    rule = SwitchRule(1, window=1, alpha=None, period=2, max_joint_speed=10.0, backoff=2.0)
    got = "".join("V" if c else "B" for c in _run(rule, FLIP_GV, FLIP_GB))
    # step 0: blind (1st switch to blind, held 2 * 2**0 = 2 steps: 1, 2), vision at 3 (held 4, 5);
    # blind at 6 (2nd: 2 * 2 = 4 steps, 7-10), vision at 11 (12, 13); blind at 14 (3rd: 8 steps, 15-22),
    # vision at 23; a switch to vision always holds the period (2)
    assert got == "BBB" + "VVV" + "BBBBB" + "VVV" + "BBBBBBBBB" + "VV"
    paper = "".join("V" if c else "B" for c in _run(SwitchRule(1, window=1, alpha=None, period=2,
                                                               max_joint_speed=10.0), FLIP_GV, FLIP_GB))
    assert paper == "BBBVVV" * 4 + "B"  # every hold 2 steps: blind at 0, 6, 12, 18, 24
    assert _run(SwitchRule(1, window=1, alpha=None, period=2, max_joint_speed=10.0, backoff=1.0),
                FLIP_GV, FLIP_GB) == [c == "V" for c in paper]  # 1 = the paper's rule


def test_backoff_starts_again_at_the_period_after_a_reset():
    rule = SwitchRule(1, window=1, alpha=None, period=2, max_joint_speed=10.0, backoff=2.0)
    _run(rule, FLIP_GV[:7], FLIP_GB[:7])  # two switches to blind (steps 0 and 6)
    assert rule.blind_switches.tolist() == [2]
    rule.reset()
    got = "".join("V" if c else "B" for c in _run(rule, FLIP_GV[:7], FLIP_GB[:7]))
    assert got == "BBBVVVB"  # the first blind hold of the new episode is 2 steps again


def test_cfg_validation():
    for bad in (0.5, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="backoff"):
            from_dict(SwitchCfg, {"backoff": bad})
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="return_margin"):
            from_dict(SwitchCfg, {"return_margin": bad})
    with pytest.raises(ConfigError, match="confirm"):
        from_dict(SwitchCfg, {"confirm": 0})
    with pytest.raises(ConfigError, match="period"):
        from_dict(SwitchCfg, {"period": 0})
    with pytest.raises(ConfigError, match="max_joint_speed"):
        from_dict(SwitchCfg, {"max_joint_speed": -1.0})
    assert from_dict(SwitchCfg, {"alpha": None}).alpha is None


def test_wrong_batch_size_is_an_error():
    rule = SwitchRule(2, period=3)
    with pytest.raises(RuntimeError, match="state for 2 robots but got estimates for 3"):
        rule(torch.zeros(3), torch.zeros(3), torch.zeros(3))
