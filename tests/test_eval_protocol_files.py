"""The protocol files in cfg/eval/: each loads, and the TL 0 and quick-check variants differ from the
paper's protocol (cfg/eval/paper.yaml) only where their comments say, so a shipped set chosen on the
quick check is judged on the paper's courses, episodes and command."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from vbcom.evaluation.protocol import load_eval_cfg

EVAL = Path(__file__).resolve().parents[1] / "cfg" / "eval"


def _diff(a, b) -> dict:
    x, y = dataclasses.asdict(a), dataclasses.asdict(b)
    return {k: y[k] for k in x if x[k] != y[k]}


@pytest.mark.parametrize("name", sorted(p.name for p in EVAL.glob("*.yaml")))
def test_every_protocol_file_loads(name):
    assert load_eval_cfg(EVAL / name).episodes >= 1


def test_level0_is_the_papers_protocol_at_the_lowest_level():
    assert _diff(load_eval_cfg(EVAL / "paper.yaml"), load_eval_cfg(EVAL / "paper_level0.yaml")) == {
        "terrain_level": 0.0}


@pytest.mark.parametrize("paper,quick", [("paper.yaml", "quick_check.yaml"),
                                         ("paper_level0.yaml", "quick_check_level0.yaml")])
def test_quick_check_is_the_papers_protocol_cut_to_two_methods_and_two_noises(paper, quick):
    assert _diff(load_eval_cfg(EVAL / paper), load_eval_cfg(EVAL / quick)) == {
        "methods": ["vbcom", "vision"], "noises": ["forward", "floating"], "levels": [0.0, 1.0]}


def test_terrain_level_sweep_is_the_papers_protocol_at_distinct_rows_of_the_training_terrain():
    from envs.terrain.config import TerrainCfg
    from vbcom.evaluation.level_sweep import row_levels

    sweep = load_eval_cfg(EVAL / "terrain_levels.yaml")
    assert _diff(load_eval_cfg(EVAL / "paper.yaml"), sweep) == {
        "methods": ["vbcom", "vision", "blind"], "noises": ["forward"], "levels": [0.0, 1.0],
        "terrain_levels": [0.0, 0.11, 0.22, 0.33, 0.56, 1.0]}
    rows = TerrainCfg().num_rows
    used = row_levels(np.arange(rows) / (rows - 1), sweep.terrain_levels)
    assert [round(tl * (rows - 1)) for tl in used] == [0, 1, 2, 3, 5, 9]
