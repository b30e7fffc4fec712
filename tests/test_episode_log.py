"""The training log's per-type and per-cause breakdown of ended episodes; expected values by hand."""
import torch

from envs.episode_log import failure_cause_entries, level_per_type_entries, per_type_entries


def test_training_log_breaks_ended_episodes_down_by_terrain_type_and_failure_cause():
    # four ended episodes: one flat (no fall), two gap (one fell), one hurdle (fell); no obstacle episode
    names = ["flat", "gap", "hurdle", "obstacle"]
    out = per_type_entries(torch.tensor([0, 1, 1, 2]), names, torch.tensor([0.5, 0.25, 0.75, 1.0]),
                           torch.tensor([False, True, False, True]))
    got = {k: round(float(v), 6) for k, v in out.items()}
    assert got == {"Parkour/goals_reached_flat": 0.5, "Parkour/fall_rate_flat": 0.0,
                   "Parkour/goals_reached_gap": 0.5, "Parkour/fall_rate_gap": 0.5,
                   "Parkour/goals_reached_hurdle": 1.0, "Parkour/fall_rate_hurdle": 1.0}
    # causes over the ended robots 1, 3 of 5 only: robot 1 rolled and fell low at once, robot 3 timed out
    parts = {"fall": torch.tensor([True, True, False, False, True]),
             "roll": torch.tensor([False, True, False, False, False]),
             "gap": torch.tensor([False, False, False, False, False])}
    shares = {k: float(v) for k, v in failure_cause_entries(parts, torch.tensor([1, 3])).items()}
    assert shares == {"Parkour/fail_share_fall": 0.5, "Parkour/fail_share_roll": 0.5, "Parkour/fail_share_gap": 0.0}


def test_training_log_gives_the_mean_terrain_level_of_each_terrain_type():
    # five robots: two on gap courses at TL 0 and 0.5, three on hurdle courses at TL 1, 1 and 0.25; none on
    # flat or obstacle courses, which are left out rather than drawn as a level of 0
    names = ["flat", "gap", "hurdle", "obstacle"]
    out = level_per_type_entries(torch.tensor([1, 1, 2, 2, 2]), names, torch.tensor([0.0, 0.5, 1.0, 1.0, 0.25]))
    got = {k: round(float(v), 6) for k, v in out.items()}
    assert got == {"Parkour/terrain_level_gap": 0.25, "Parkour/terrain_level_hurdle": 0.75}
