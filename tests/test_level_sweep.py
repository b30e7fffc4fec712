"""The terrain-level sweep (play.py --terrain-levels, vbcom/evaluation/level_sweep.py): each level runs the
protocol on its own terrain row and gives the same numbers as a separate run at that level; the tables pool
terrains and repeats as Table I does, checked on hand-made episodes."""
import csv

import numpy as np
import pytest

import play
from tiny_checkpoint import play_args as _args, spy_on_runs
from vbcom.evaluation import level_sweep
from vbcom.evaluation.report import SettingResult


def test_each_level_runs_on_its_row_and_equals_a_separate_run_there(checkpoints, tmp_path, monkeypatch):
    rows_seen = []
    spy_on_runs(monkeypatch,
                lambda env, cfg, *_: rows_seen.append((cfg.terrain_level, set(env.eval_tiles[0].tolist()))))
    res = play.main(_args(checkpoints, tmp_path / "sweep", "--terrain-levels", "1,0"))
    # the tiny terrain has 2 rows: TL 1 is row 1, TL 0 row 0, in the order asked
    assert list(res["results"]) == [1.0, 0.0]
    assert {tl for tl, _ in rows_seen} == {0.0, 1.0}
    assert all(rows == {int(tl)} for tl, rows in rows_seen)
    for name in ("table.md", "results.json", "results.csv", "figures/terrain_levels.png"):
        assert (tmp_path / "sweep" / name).is_file(), name
    sweep_rows = list(csv.DictReader(open(tmp_path / "sweep" / "results.csv")))
    monkeypatch.undo()  # the separate runs below without the spy
    for tl in (0.0, 1.0):
        cfg = tmp_path / f"tl{tl}.yaml"
        cfg.write_text(open("cfg/eval/smoke.yaml").read().replace("terrain_level: 1.0", f"terrain_level: {tl}"))
        args = _args(checkpoints, tmp_path / f"single{tl}")
        args[args.index("--cfg") + 1] = str(cfg)
        play.main(args)
        single = list(csv.DictReader(open(tmp_path / f"single{tl}" / "results.csv")))
        mine = [{k: v for k, v in r.items() if k != "terrain_level"} for r in sweep_rows
                if float(r["terrain_level"]) == tl]
        assert mine == single


def _result(label, terrain, repeat, final_goals, collided_steps, level=0.0, steps=10):
    """Episodes of `steps` active steps each that end with `final_goals` goals and collide on the first
    `collided_steps` steps."""
    n = len(final_goals)
    goals = np.tile(np.asarray(final_goals, dtype=float), (steps, 1))
    collision = np.arange(steps)[:, None] < np.asarray(collided_steps)[None, :]
    arrays = {"reward": np.ones((steps, n)), "goals": goals, "collision": collision, "speed": np.ones((steps, n)),
              "active": np.ones((steps, n), dtype=bool), "failed": np.zeros(n, dtype=bool)}
    return SettingResult(label, "vision", terrain, "forward", level, repeat, arrays)


def test_level_stats_pool_terrains_per_repeat_then_average_repeats(tmp_path):
    by_level = {
        0.0: [_result("Vision", "gap", 0, [2, 6], [0, 5]), _result("Vision", "hurdle", 0, [8, 8], [1, 1]),
              _result("Vision", "gap", 1, [4, 4], [0, 0]), _result("Vision", "hurdle", 1, [0, 8], [2, 0])],
        1.0: [_result("Vision", "gap", 0, [0, 0], [10, 0]), _result("Vision", "hurdle", 0, [4, 0], [0, 0]),
              _result("Vision", "gap", 1, [0, 2], [0, 0]), _result("Vision", "hurdle", 1, [2, 2], [0, 0])],
    }
    stats = level_sweep.level_stats(by_level, num_goals=8)
    # goals % of a repeat = mean over its episodes of goals / 8; then mean and sample std over the 2 repeats
    gap0 = [100 * np.mean([2, 6]) / 8, 100 * np.mean([4, 4]) / 8]  # 50, 50
    all0 = [100 * np.mean([2, 6, 8, 8]) / 8, 100 * np.mean([4, 4, 0, 8]) / 8]  # 75, 50
    all1 = [100 * np.mean([0, 0, 4, 0]) / 8, 100 * np.mean([0, 2, 2, 2]) / 8]  # 12.5, 18.75
    assert stats[("Vision", 0.0, "gap")][0.0]["goals_completed"] == pytest.approx((np.mean(gap0), np.std(gap0, ddof=1)))
    assert stats[("Vision", 0.0, "all")][0.0]["goals_completed"] == pytest.approx((np.mean(all0), np.std(all0, ddof=1)))
    assert stats[("Vision", 0.0, "all")][1.0]["goals_completed"] == pytest.approx((np.mean(all1), np.std(all1, ddof=1)))
    # collision steps % of a repeat: mean over episodes of colliding steps / 10
    coll1 = [100 * np.mean([10, 0, 0, 0]) / 10, 0.0]
    assert stats[("Vision", 0.0, "all")][1.0]["collision_steps"] == pytest.approx((np.mean(coll1), np.std(coll1, ddof=1)))
    assert list(stats) == [("Vision", 0.0, "gap"), ("Vision", 0.0, "hurdle"), ("Vision", 0.0, "all")]
    paths = level_sweep.write_level_reports(by_level, tmp_path, 8, "# sweep")
    table = paths["table"].read_text()
    assert "| Method | Noise Level | Terrain | TL 0.00 | TL 1.00 |" in table
    assert "| Vision | 0% noise | all | 62.50 ± 17.68 | 15.62 ± 4.42 |" in table
    rows = list(csv.DictReader(open(paths["csv"])))
    assert [(r["terrain_level"], r["terrain"], r["repeat"]) for r in rows][:2] == [("0.0", "gap", "0"), ("0.0", "hurdle", "0")]
    assert len(rows) == 8


def test_row_levels_name_each_rows_own_level_and_refuse_two_on_one_row():
    rows = np.arange(10) / 9
    assert level_sweep.row_levels(rows, [0.0, 0.25, 1.0]) == pytest.approx([0.0, 2 / 9, 1.0])
    with pytest.raises(ValueError, match="0.55 and 0.6 fall on the same terrain row"):
        level_sweep.row_levels(rows, [0.55, 0.6])
