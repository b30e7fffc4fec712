"""The alternating control (vbcom/evaluation/methods.py): vision and blind handed over on a fixed schedule,
by hand on stand-in actors, and through play.py next to VB-Com."""
import csv
from types import SimpleNamespace

import pytest
import torch

import play
from tiny_checkpoint import play_args


def _stand_in(value: float):
    """A loaded policy whose actor sends `value` on every joint and whose estimator says `value`."""
    return SimpleNamespace(actor=lambda p, h, m: torch.full((p.shape[0], 3), value),
                           return_estimator=lambda h: torch.full((h.shape[0], 1), value))


def test_schedule_by_hand_restarts_with_each_episode(checkpoints):
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation.methods import AlternatingMethod

    method = AlternatingMethod(load_policy(checkpoints["vision"]), load_policy(checkpoints["blind"]), 2, period=3)
    method.vision, method.blind = _stand_in(1.0), _stand_in(-1.0)
    obs = {"proprio": torch.zeros(2, 4), "proprio_history": torch.zeros(2, 8), "heightmap": torch.zeros(2, 5)}
    sent, switched = [], []
    for step in range(7):
        sent.append(method.act(obs)[:, 0].tolist())
        switched.append(method.diagnostics()["switched"].tolist())
        if step == 3:
            method.reset(torch.tensor([1]))  # robot 1's episode ends after its 4th step
    # robot 0: V V V B B B V; robot 1: V V V B, then a new episode: V V V
    assert [s[0] for s in sent] == [1, 1, 1, -1, -1, -1, 1]
    assert [s[1] for s in sent] == [1, 1, 1, -1, 1, 1, 1]
    assert [s[0] for s in switched] == [False, False, False, True, False, False, True]
    assert [s[1] for s in switched] == [False, False, False, True, False, False, False]
    diag = method.diagnostics()
    assert diag["g_v"].tolist() == [1.0, 1.0] and diag["g_b"].tolist() == [-1.0, -1.0]
    assert diag["g_th"].isneginf().all()  # no threshold: the switching table counts no switch as by G_th
    with pytest.raises(ValueError, match="period must be >= 1"):
        AlternatingMethod(load_policy(checkpoints["vision"]), load_policy(checkpoints["blind"]), 2, period=0)


def test_play_runs_the_control_beside_vbcom_with_its_own_period(checkpoints, tmp_path):
    # smoke protocol, 0.4 s episodes = 20 steps at 50 Hz; --period 2: vision on steps 0-1, 4-5, ..., a
    # handover every 2 steps: 9 in a full episode
    play.main(play_args(checkpoints, tmp_path, "--methods", "vbcom,alternating", "--period", "2"))
    rows = [r for r in csv.DictReader(open(tmp_path / "results.csv")) if r["method"] == "Alternating"]
    assert rows and all(r["kind"] == "alternating" for r in rows)
    for r in rows:
        if float(r["fail_rate"]) == 0.0:  # every episode ran its 20 steps
            assert float(r["switches_per_episode"]) == pytest.approx(9.0)
            assert float(r["vision_steps"]) == pytest.approx(50.0)
        else:
            assert 0.0 < float(r["switches_per_episode"]) <= 9.0
    table = (tmp_path / "table.md").read_text()
    assert "| 0% noise | Alternating |" in table.split("## VB-Com switching")[1]


def test_only_the_period_applies_to_the_control(checkpoints, tmp_path):
    with pytest.raises(ValueError, match="--alpha"):
        play.main(play_args(checkpoints, tmp_path, "--methods", "alternating", "--alpha", "0.3"))
    with pytest.raises(ValueError, match="--period 0"):
        play.main(play_args(checkpoints, tmp_path, "--methods", "alternating", "--period", "0"))
