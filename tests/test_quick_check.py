"""bench/quick_check.py: the figures it reads from play.py's results.csv and the commands it runs."""
import csv
import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("quick_check", REPO / "bench" / "quick_check.py")
quick_check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(quick_check)

FIELDS = ["method", "kind", "terrain", "noise", "level", "repeat", "episodes", "goals_completed"]


def _write(path: Path, rows: list[tuple]) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(FIELDS)
        for method, terrain, noise, level, repeat, goals in rows:
            w.writerow([method, method.lower(), terrain, noise, level, repeat, 10, goals])
    return path


def test_figures_are_the_clean_forward_and_floating_means_per_method(tmp_path):
    rows = []
    for terrain, base in (("gap", 0.0), ("hurdle", 60.0)):
        for repeat in (0, 1):
            bump = 10.0 * repeat
            rows += [("VB-Com", terrain, "forward", 0.0, repeat, base + bump),
                     ("VB-Com", terrain, "forward", 1.0, repeat, base + bump - 5.0),
                     # a level-0 batch of a second noise type: the same clean map, not counted twice
                     ("VB-Com", terrain, "floating", 0.0, repeat, 99.0),
                     ("VB-Com", terrain, "floating", 1.0, repeat, base / 2),
                     ("Vision", terrain, "forward", 0.0, repeat, 20.0),
                     ("Vision", terrain, "forward", 1.0, repeat, 10.0),
                     ("Vision", terrain, "floating", 0.0, repeat, 20.0),
                     ("Vision", terrain, "floating", 1.0, repeat, 0.0)]
    got = quick_check.figures(_write(tmp_path / "results.csv", rows))
    # VB-Com clean: (0 + 10 + 60 + 70) / 4 = 35; forward 1.0: 30; floating 1.0: (0 + 0 + 30 + 30) / 4 = 15
    assert got == {"VB-Com": [35.0, 30.0, 15.0], "Vision": [20.0, 10.0, 0.0]}


def test_blind_has_one_figure_for_every_column(tmp_path):
    """play.py writes Blind's rows with noise 'none' and no level (it sees no map): the quick check gives its
    mean over terrains and repeats to every column instead of failing on the empty level."""
    rows = [("VB-Com", "gap", "forward", 0.0, 0, 50.0), ("VB-Com", "gap", "forward", 1.0, 0, 40.0),
            ("VB-Com", "gap", "floating", 1.0, 0, 30.0),
            ("Blind", "gap", "none", "", 0, 10.0), ("Blind", "gap", "none", "", 1, 20.0),
            ("Blind", "hurdle", "none", "", 0, 80.0), ("Blind", "hurdle", "none", "", 1, 90.0)]
    got = quick_check.figures(_write(tmp_path / "results.csv", rows))
    assert got == {"VB-Com": [50.0, 40.0, 30.0], "Blind": [50.0, 50.0, 50.0]}  # (10 + 20 + 80 + 90) / 4


def test_a_missing_setting_is_one_clear_error(tmp_path):
    rows = [("VB-Com", "gap", "forward", 0.0, 0, 50.0), ("VB-Com", "gap", "forward", 1.0, 0, 40.0)]
    with pytest.raises(SystemExit, match="no VB-Com rows at floating noise, level 1.0"):
        quick_check.figures(_write(tmp_path / "results.csv", rows))


def test_the_play_commands_pin_the_guard_and_name_both_policy_files(tmp_path):
    args = quick_check.parse_args(["--vision", "v.pt", "--out", str(tmp_path)])
    cmd = quick_check.play_command(args, "quick_check_level0.yaml", 1, tmp_path / "x")
    # play.py loads the shipped files only when given no path at all: the left-out blind is named
    assert cmd[cmd.index("--vision") + 1] == "v.pt" and "--noisy" not in cmd
    assert cmd[cmd.index("--blind") + 1] == str(REPO / "checkpoints" / "g1" / "blind.pt")
    assert cmd[cmd.index("--max-joint-speed") + 1] == "15.35" and cmd[cmd.index("--seed") + 1] == "1"
    assert cmd[cmd.index("--cfg") + 1].endswith("cfg/eval/quick_check_level0.yaml")
    noisy_only = quick_check.parse_args(["--methods", "noisy", "--noisy", "n.pt"])
    assert "--max-joint-speed" not in quick_check.play_command(noisy_only, "quick_check.yaml", 0, tmp_path)
    # the four runs: both levels on both course sets, each protocol file present
    assert sorted((cfg, seed) for _, cfg, seed in quick_check.RUNS) == [
        ("quick_check.yaml", 0), ("quick_check.yaml", 1), ("quick_check_level0.yaml", 0), ("quick_check_level0.yaml", 1)]
    assert all((REPO / "cfg" / "eval" / cfg).is_file() for _, cfg, _ in quick_check.RUNS)


def test_a_switching_rule_variant_reaches_play_and_needs_vbcom(tmp_path, capsys):
    args = quick_check.parse_args(["--hold", "blind", "--period", "100", "--out", str(tmp_path)])
    cmd = quick_check.play_command(args, "quick_check.yaml", 0, tmp_path / "x")
    assert cmd[cmd.index("--hold") + 1] == "blind" and cmd[cmd.index("--period") + 1] == "100"
    assert "--alpha" not in cmd  # left out: the checkpoints' rule, not a default written here
    alternating = quick_check.parse_args(["--methods", "alternating", "--period", "25"])
    assert quick_check.play_command(alternating, "quick_check.yaml", 0, tmp_path)[-2:] == ["--period", "25"]
    plain = quick_check.play_command(quick_check.parse_args([]), "quick_check.yaml", 0, tmp_path)
    assert not {"--hold", "--period", "--alpha", "--confirm", "--return-margin", "--backoff"} & set(plain)
    confirm = quick_check.parse_args(["--confirm", "3"])
    assert quick_check.play_command(confirm, "quick_check.yaml", 0, tmp_path)[-2:] == ["--confirm", "3"]
    margin = quick_check.parse_args(["--return-margin", "0.2"])  # play.py's spelling of the flag
    assert quick_check.play_command(margin, "quick_check.yaml", 0, tmp_path)[-2:] == ["--return-margin", "0.2"]
    backoff = quick_check.parse_args(["--backoff", "2"])
    assert quick_check.play_command(backoff, "quick_check.yaml", 0, tmp_path)[-2:] == ["--backoff", "2.0"]
    for bad, says in ((["--methods", "vision", "--hold", "blind"], "--hold set VB-Com's switching rule"),
                      (["--period", "0"], "--period 0: must be a whole number"),
                      (["--confirm", "0"], "--confirm 0: must be a whole number"),
                      (["--return-margin", "-1"], "--return-margin -1.0: must be a finite number >= 0"),
                      (["--backoff", "0"], "--backoff 0.0: must be a finite number >= 1"),
                      (["--methods", "vision", "--return-margin", "0.2"], "--return-margin set VB-Com's"),
                      (["--alpha", "-1"], "--alpha -1.0: must be a finite number >= 0"),
                      (["--max-joint-speed", "0"], "--max-joint-speed 0.0: must be a positive number")):
        with pytest.raises(SystemExit):
            quick_check.parse_args(bad)
        assert says in capsys.readouterr().err
