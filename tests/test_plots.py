"""Figures and tables a person reads: a sane axis when every value is 0, y labels, readable tag names,
one table (not two copies) when a single noise type was evaluated."""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest

from vbcom import plots
from vbcom.evaluation.report import SettingResult, write_reports


def _result(label, level, noise="forward", goals=0, repeat=0, steps=5, n=2):
    arrays = {"reward": np.zeros((steps, n)), "goals": np.full((steps, n), goals), "collision": np.zeros((steps, n), bool),
              "speed": np.zeros((steps, n)), "active": np.ones((steps, n), bool), "failed": np.zeros(n, bool)}
    return SettingResult(label=label, kind=label.lower(), terrain="gap", noise=noise, level=level, repeat=repeat,
                         arrays=arrays)


@pytest.fixture
def captured(monkeypatch):
    """The figures plots.py saves, kept open for inspection."""
    figs = []
    monkeypatch.setattr(plots.plt, "close", lambda fig: figs.append(fig))
    return figs


def test_all_zero_goals_get_a_readable_axis_and_labels(tmp_path, captured):
    results = [_result(m, lv) for m in ("VB-Com", "Vision") for lv in (0.0, 1.0)]
    plots.plot_noise_levels(results, tmp_path / "noise.png", num_goals=8)
    goals_ax, collision_ax = captured[0].axes
    assert goals_ax.get_ylim()[0] == 0.0 and goals_ax.get_ylim()[1] >= 10.0  # not -0.04 .. 0.04
    assert goals_ax.get_ylabel() == "Goals Completed(%)" and collision_ax.get_ylabel() == "Collision Steps(%)"
    plt.close("all")


def test_a_single_noise_level_is_drawn_as_bars_per_method(tmp_path, captured):
    results = [_result("VB-Com", 1.0, goals=4), _result("Vision", 1.0, goals=2)]
    plots.plot_noise_levels(results, tmp_path / "noise.png", num_goals=8)
    ax = captured[0].axes[0]
    heights = sorted(p.get_height() for p in ax.patches)
    assert heights == pytest.approx([25.0, 50.0])  # 2 / 8 and 4 / 8 goals, in %
    assert "100%" in ax.get_xlabel()
    plt.close("all")


def test_pretty_tag_names():
    assert plots.pretty_tag("Parkour/terrain_level") == "terrain level"
    assert plots.pretty_tag("Loss/return_estimator") == "return estimator loss"


def test_training_curves_have_y_labels_and_readable_legends(tmp_path, captured):
    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(str(tmp_path / "run")) as w:
        for it in range(3):
            w.add_scalar("Parkour/terrain_level", 0.1 * it, it)
            w.add_scalar("Loss/return_estimator", 1.0 / (it + 1), it)
    plots.plot_training_curves({"vision": tmp_path / "run"}, tmp_path / "curves.png")
    level_ax, loss_ax = captured[0].axes
    assert level_ax.get_ylabel().startswith("mean terrain level") and loss_ax.get_ylabel().startswith("return estimator")
    assert [t.get_text() for t in level_ax.get_legend().get_texts()] == ["vision: terrain level"]
    plt.close("all")


def test_one_noise_type_gives_one_table(tmp_path):
    results = [_result("VB-Com", lv) for lv in (0.0, 1.0)]
    write_reports(results, tmp_path, num_goals=8, header="# t")
    table = (tmp_path / "table.md").read_text()
    assert table.count("| Noise Level |") == 1 and "noise type: forward" in table
    two = [_result("VB-Com", 1.0, noise=n) for n in ("forward", "gaussian")]
    write_reports(two, tmp_path, num_goals=8, header="# t")
    assert (tmp_path / "table.md").read_text().count("| Noise Level |") == 3  # pooled + one per type


def _traced(steps=60, n=3):
    """A VB-Com result at 100 % noise: episode 0 switches often but never collides; episode 1 collides at
    step 10 under vision, goes blind at 12 and reaches a goal at 30; episode 2 collides at 20 under vision,
    goes blind at 22, fails and reaches no goal after."""
    use_vision = np.ones((steps, n))
    use_vision[5:8, 0] = use_vision[15:18, 0] = use_vision[25:28, 0] = 0.0
    use_vision[12:40, 1] = 0.0
    use_vision[22:, 2] = 0.0
    collision = np.zeros((steps, n), bool)
    collision[10:13, 1] = collision[20:22, 2] = True
    goals = np.zeros((steps, n))
    goals[30:, 1] = 1
    goals[5:, 2] = 1
    active = np.ones((steps, n), bool)
    active[40:, 2] = False
    failed = np.array([False, False, True])
    arrays = {"reward": np.zeros((steps, n)), "goals": goals, "collision": collision, "speed": np.zeros((steps, n)),
              "active": active, "failed": failed}
    trace = {"g_v": np.zeros((steps, n)), "g_b": np.zeros((steps, n)), "g_v_smooth": np.zeros((steps, n)),
             "g_th": np.zeros((steps, n)), "use_vision": use_vision, "active": active}
    return SettingResult(label="VB-Com", kind="vbcom", terrain="hurdle", noise="forward", level=1.0, repeat=0,
                         arrays=arrays, trace=trace)


def test_returns_figure_shows_a_collision_answered_by_a_switch_and_a_recovery(tmp_path, captured):
    r = _traced()
    assert plots.collision_responses(r.trace, r.arrays) == [(1, 10, 12, True), (2, 20, 22, False)]
    window, title = plots.pick_trace([r], steps=30)
    assert title.endswith("episode 1") and window["start"] == 10 - 30 // 3 and window["hit"] == 10
    assert window["collision"].tolist() == [False] * 10 + [True] * 3 + [False] * 17
    plots.plot_returns([r], tmp_path / "returns.png", steps=30, dt=0.02)
    assert "collision at 0.20 s, switch to blind at 0.24 s, then a goal" in captured[0].axes[0].get_title()
    plt.close("all")


def test_returns_figure_without_an_answered_collision_takes_the_episode_with_most_switches(tmp_path):
    r = _traced()
    r.arrays["collision"][:] = False
    window, title = plots.pick_trace([r], steps=30)
    assert title.endswith("episode 0") and window["hit"] is None and window["start"] == 0  # blind from step 5
