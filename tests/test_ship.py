"""ship.py end to end on tiny trained runs (2 iterations, 8 robots): slim files, model cards, the stored guard,
resuming from a slim checkpoint, play.py's default loading of the shipped checkpoints, and bad input."""
from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # ship.py, train.py and play.py live at the repository root

import play  # noqa: E402
import ship  # noqa: E402
import train  # noqa: E402
from tiny_checkpoint import SMALL  # noqa: E402
from test_training import TINY  # noqa: E402
from test_source_weights import git_blob  # noqa: E402
from vbcom.checkpoint import OPTIMIZER_KEYS, load_checkpoint, load_policy  # noqa: E402
from vbcom.model_card import iteration_samples  # noqa: E402
from vbcom.shipping import store_guard, write_slim  # noqa: E402

ENVS, STEPS, ITERS = 8, 4, 2  # TINY: train.num_steps_per_env=4
# obs_normalization on: the normalisers must travel with the slim file
SETS = [arg for o in TINY + SMALL + ["policy.obs_normalization=true"] for arg in ("--set", o)]
SMOKE = str(REPO / "cfg" / "eval" / "smoke.yaml")


def _train(run_dir, policy, *extra):
    return train.main(["--robot", "g1", "--policy", policy, "--num-envs", str(ENVS), "--max-iterations", str(ITERS),
                       "--run-dir", str(run_dir), *SETS, *extra])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    return {policy: _train(root / policy, policy) for policy in ("vision", "blind")}


@pytest.fixture(scope="module")
def shipped(runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("ck") / "g1"
    ship.main(["--vision", str(runs["vision"]), "--blind", str(runs["blind"]), "--out", str(out),
               "--guard-cfg", SMOKE, "--machine", "test machine"])
    return out


def test_ship_writes_slim_checkpoints_with_the_same_weights(runs, shipped):
    for role in ("vision", "blind"):
        path = shipped / f"{role}.pt"
        slim = torch.load(path, map_location="cpu", weights_only=True)
        full = torch.load(runs[role], map_location="cpu", weights_only=True)
        assert all(k in full for k in OPTIMIZER_KEYS) and not any(k in slim for k in OPTIMIZER_KEYS)
        assert path.stat().st_size < runs[role].stat().st_size  # the optimiser states were the rest
        for key in ("actor_state_dict", "critic_state_dict", "return_estimator_state_dict"):
            assert slim[key].keys() == full[key].keys()
            assert all(torch.equal(slim[key][k], full[key][k]) for k in full[key]), key
        assert slim["config"] == full["config"] and slim["iter"] == ITERS
        assert slim["learning_rate"] == full["learning_rate"]
        # the observation normalisers travel: trained counts, not identity
        counts = [v.item() for k, v in slim["actor_state_dict"].items() if "normalizer" in k and k.endswith("count")]
        assert counts and all(c > 0 for c in counts)
        curve = shipped / f"{role}_curve.png"
        assert curve.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and curve.stat().st_size < 200 * 1024


@pytest.mark.parametrize("steps, envs, processes, seconds", [
    (4, 16, 1, 1.0157), (4, 16, 1, 0.0203), (4, 8, 1, 5.5), (4, 8, 1, 7.0), (24, 256, 1, 2.37), (24, 256, 3, 11.9),
    (24, 1, 1, 0.7), (24, 256, 2, 2.0)])
def test_iteration_samples_undo_rsl_rls_truncated_fps(steps, envs, processes, seconds):
    samples = steps * envs * processes
    fps = int(samples / seconds)  # what rsl-rl logs: 11 samples/s x 5.5 s = 60.5 for 64 samples
    assert iteration_samples(fps, seconds, steps, steps * envs) == samples
    # a session that ran 384 of the 256 robots the configuration now has: a multiple of the steps
    assert iteration_samples(int(24 * 384 / 2.1), 2.1, 24, 24 * 256) == 24 * 384


def test_card_facts_come_from_the_logs_and_configuration(shipped):
    card = load_checkpoint(shipped / "vision.pt")["meta"]["card"]
    assert card["iterations"] == ITERS and card["logged_iterations"] == ITERS
    assert card["samples"] == ITERS * STEPS * ENVS
    assert card["machine"] == "test machine" and card["terrain"] == "parkour" and card["terrain_rows"] == 2
    assert 0 <= card["terrain_level_final"] <= 1  # the logged level is a TL, whatever the number of rows
    assert 0 < card["wall_clock_hours"] < 1
    readme = (shipped.parent / "README.md").read_text()
    for role in ("vision", "blind"):
        assert f"## g1 {role} (`g1/{role}.pt`)" in readme and f"](g1/{role}_curve.png)" in readme
    tl = card["terrain_level_final"]
    assert (f"| terrain level reached (mean TL, last 50 iterations) | {tl:.2f} (mean row {tl:.1f} of 0-1); "
            f"highest mean TL {card['terrain_level_max']:.2f} |") in readme
    assert f"| iterations | {ITERS} |" in readme and f"| samples (env steps) | {ITERS * STEPS * ENVS} |" in readme


@pytest.mark.parametrize("which", ["reproduce", "resume"])
def test_card_commands_compose_the_checkpoint_configuration(shipped, which):
    ckpt = load_checkpoint(shipped / "vision.pt")
    argv = shlex.split(ckpt["meta"]["card"][which])
    assert argv[:2] == ["python", "train.py"]
    resolved = train.resolve(train.parse_args(argv[2:]))
    expected = ckpt["config"]
    assert resolved["run"]["run_dir"] != expected["run"]["run_dir"]  # a new folder, never the old run's
    resolved["run"]["run_dir"] = expected["run"]["run_dir"]
    assert resolved == expected


@pytest.mark.parametrize("role", ["noisy", "blind"])
def test_card_of_a_run_started_from_other_weights_names_its_source(runs, tmp_path, role):
    """The Noisy Perceptive baseline fine-tuned from the vision run, or a blind run started from it
    (train.py --init-from): its card says so (the blind one: the folded flat-ground latent), and its
    reproduce command starts from the same source weights."""
    run = train.main(["--robot", "g1", "--policy", role, "--num-envs", str(ENVS), "--max-iterations", "1",
                      "--run-dir", str(tmp_path / role), "--init-from", str(runs["vision"]), *SETS])
    out = tmp_path / "ck" / "g1"
    ship.main([f"--{role}", str(run), "--out", str(out), "--machine", "test machine",
               "--history", f"{role}=action std reset to 0.3", "--history", f"{role}=at iteration 1."])
    card = load_checkpoint(out / f"{role}.pt")["meta"]["card"]
    fold = {"folded_flat_heightmap": pytest.approx(-0.728)} if role == "blind" else {}  # g1's base height
    assert card["init_from"] == {"path": str(runs["vision"]), "policy_type": "vision", "iterations": ITERS,
                                 "blob": git_blob(runs["vision"]), **fold}
    readme = (out.parent / "README.md").read_text()
    row = f"| initialised from | the weights of `{runs['vision']}` (vision policy, {ITERS} iterations; train.py --init-from"
    assert row + ("; its terrain latent of flat ground (every heightmap cell -0.728 m) folded into the first "
                  "layer, vbcom.blind_init)" if role == "blind" else ")") in readme
    assert "Reproduce (from the same source weights):" in readme
    assert "| history | action std reset to 0.3 at iteration 1. |" in readme
    argv = shlex.split(card["reproduce"])
    assert argv[argv.index("--init-from") + 1] == str(runs["vision"]) and argv[argv.index("--max-iterations") + 1] == "1"


def test_resume_from_a_slim_checkpoint_starts_fresh_optimisers(shipped, tmp_path, capsys):
    last = train.main(["--robot", "g1", "--policy", "vision", "--num-envs", str(ENVS), "--max-iterations", "1",
                       "--run-dir", str(tmp_path / "resumed"), "--resume", str(shipped / "vision.pt"), *SETS])
    out = capsys.readouterr().out
    assert f"resumed at iteration {ITERS} from a slim checkpoint (no optimiser state): fresh optimisers" in out
    assert last.name == f"model_{ITERS + 1}.pt" and load_checkpoint(last)["iter"] == ITERS + 1
    # the runner itself: weights and iteration from the file, empty Adam state
    from test_training import make_runner  # noqa: F401  (same composition path as train.py)
    from envs.parkour_env import ParkourEnv
    from vbcom.config import experiment_from_dict
    from vbcom.runner import VBComRunner

    slim = load_checkpoint(shipped / "vision.pt")
    exp = experiment_from_dict(slim["config"])
    runner = VBComRunner(ParkourEnv(exp.env, exp.robot, ENVS, seed=0), slim["config"], log_dir=None)
    runner.load(shipped / "vision.pt")
    assert runner.current_learning_iteration == ITERS
    assert runner.env.terrain_rows.tolist() == slim["infos"]["env_curriculum"]["terrain_rows"]
    assert runner.alg.optimizer.state_dict()["state"] == {}
    assert runner.alg.learning_rate == slim["learning_rate"]
    actor = runner.alg.actor.state_dict()
    assert all(torch.equal(actor[k], v) for k, v in slim["actor_state_dict"].items())


def test_logs_of_two_sessions_merge_and_missing_ones_are_counted_from_the_configuration(runs, shipped, tmp_path):
    session2 = tmp_path / "session2"
    last = train.main(["--robot", "g1", "--policy", "vision", "--num-envs", str(ENVS), "--max-iterations", "1",
                       "--run-dir", str(session2), "--resume", str(runs["vision"]), *SETS])
    both, only2 = tmp_path / "both" / "g1", tmp_path / "only2" / "g1"
    ship.main(["--vision", str(last), "--out", str(both), "--no-guard",
               "--logs", f"vision={runs['vision'].parent}", "--logs", f"vision={session2}"])
    ship.main(["--vision", str(last), "--out", str(only2), "--no-guard"])
    a = load_checkpoint(both / "vision.pt")["meta"]["card"]
    b = load_checkpoint(only2 / "vision.pt")["meta"]["card"]
    assert (a["iterations"], a["logged_iterations"], a["samples"]) == (3, 3, 3 * STEPS * ENVS)
    assert (b["iterations"], b["logged_iterations"], b["samples"]) == (3, 1, 3 * STEPS * ENVS)
    assert "1 of 3 iterations from the logs" in (only2.parent / "README.md").read_text()


def test_guard_is_stored_in_the_vision_checkpoint_and_found_by_vbcom_policy(runs, shipped, tmp_path):
    from vbcom.switching import SwitchCfg
    from vbcom.vbcom_policy import VBComPolicy

    measured = play.main(["--vision", str(runs["vision"]), "--calibrate-guard", "--cfg", SMOKE,
                          "--out", str(tmp_path / "g"), "--no-progress"])["guard"]
    stored = load_checkpoint(shipped / "vision.pt")["meta"]["guard"]
    assert stored["max_joint_speed"] == pytest.approx(measured["max_joint_speed_p99"])
    assert stored["max_joint_speed"] != SwitchCfg.max_joint_speed  # a measured value, not the default
    policy = VBComPolicy.from_checkpoints(shipped / "vision.pt", shipped / "blind.pt")
    assert policy.rule.max_joint_speed == pytest.approx(stored["max_joint_speed"])
    assert VBComPolicy.from_checkpoints(shipped / "vision.pt", shipped / "blind.pt",
                                        max_joint_speed=7.5).rule.max_joint_speed == 7.5  # explicit wins
    unguarded = VBComPolicy.from_checkpoints(runs["vision"], runs["blind"])
    assert unguarded.rule.max_joint_speed == SwitchCfg.max_joint_speed


def test_play_calibrate_guard_write_stores_it(runs, tmp_path):
    target = write_slim(runs["vision"], tmp_path / "vision.pt")
    assert load_policy(target).max_joint_speed is None
    result = play.main(["--vision", str(target), "--calibrate-guard", "--write", "--cfg", SMOKE,
                        "--out", str(tmp_path / "g"), "--no-progress"])["guard"]
    assert load_policy(target).max_joint_speed == pytest.approx(result["max_joint_speed_p99"])
    with pytest.raises(ValueError, match="--write stores the joint-speed guard: use it with --calibrate-guard"):
        play.main(["--vision", str(target), "--write", "--out", str(tmp_path / "g")])
    with pytest.raises(ValueError, match="the guard is stored in a vision checkpoint, this one is 'blind'"):
        store_guard(runs["blind"], result)


def test_play_loads_the_shipped_checkpoints_by_default(shipped, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(play, "SHIPPED_DIR", shipped.parent)
    # the protocol asks for the noisy baseline too, which is not shipped: it is left out, saying so
    protocol = tmp_path / "protocol.yaml"
    text = Path(SMOKE).read_text()
    assert "methods: [vbcom, vision, blind]" in text
    protocol.write_text(text.replace("methods: [vbcom, vision, blind]", "methods: [vbcom, vision, blind, noisy]"))
    res = play.main(["--cfg", str(protocol), "--max-episode-s", "0.4", "--repeats", "1", "--out", str(tmp_path / "e"),
                     "--no-progress"])
    out = capsys.readouterr().out
    assert f"using the shipped checkpoints: {shipped / 'vision.pt'}, {shipped / 'blind.pt'}\n" in out
    assert "not shipped: ['noisy']; evaluating ['vbcom', 'vision', 'blind']" in out
    assert sorted({r.label for r in res["results"]}) == ["Blind", "VB-Com", "Vision"]
    # explicit paths win over the shipped files
    res = play.main(["--vision", str(shipped / "vision.pt"), "--methods", "vision", "--cfg", SMOKE, "--max-episode-s",
                     "0.4", "--repeats", "1", "--out", str(tmp_path / "f"), "--no-progress"])
    assert "using the shipped checkpoints" not in capsys.readouterr().out
    assert {r.label for r in res["results"]} == {"Vision"}


def test_play_without_paths_or_shipped_files_names_the_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(play, "SHIPPED_DIR", tmp_path)
    with pytest.raises(ValueError, match=f"no shipped checkpoints in {tmp_path / 'g1'} "):
        play.main(["--cfg", SMOKE, "--out", str(tmp_path / "e")])
    # on the command line: one line, exit status 2 (no h1 policies ship with the library)
    proc = subprocess.run([sys.executable, "play.py", "--robot", "h1", "--out", str(tmp_path / "e")], cwd=REPO,
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert proc.stderr.startswith(f"play.py: error: no --vision/--blind/--noisy given and no shipped checkpoints in "
                                  f"{REPO / 'checkpoints' / 'h1'}")


def test_ship_bad_input_fails_before_writing(runs, tmp_path):
    out = tmp_path / "never" / "g1"
    cases = [([], "nothing to ship"),
             (["--vision", str(runs["blind"])], "a 'blind' checkpoint, expected 'vision'"),
             (["--blind", str(runs["blind"]), "--logs", "vision=x"], "no --vision checkpoint is shipped"),
             (["--blind", str(runs["blind"]), "--logs", "wheels=x"], "ROLE one of ['vision', 'blind', 'noisy']"),
             (["--blind", str(tmp_path / "missing.pt")], "file not found"),
             (["--blind", str(runs["blind"]), "--history", "vision=x"], "no --vision checkpoint is shipped"),
             (["--blind", str(runs["blind"]), "--history", "blind="], "ROLE=TEXT with ROLE one of")]
    for argv, message in cases:
        with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]").replace("(", r"\(")):
            ship.main(argv + ["--out", str(out)])
        assert not out.parent.exists()


def test_a_file_over_the_size_limit_is_refused(runs, tmp_path, monkeypatch):
    import vbcom.shipping as shipping

    monkeypatch.setattr(shipping, "MAX_SHIPPED_BYTES", 1000)
    with pytest.raises(ValueError, match="over the 1,000-byte limit of a shipped checkpoint"):
        shipping.write_slim(runs["blind"], tmp_path / "blind.pt")
    assert not (tmp_path / "blind.pt").exists()


def test_the_learning_curve_reads_the_terrain_level_of_each_course_type(runs):
    # SMALL's grid has one column per type and the 8 robots are spread 2 per column, which never changes
    # in training: every step's mean TL over all robots is the mean of the four per-type means, and so is
    # rsl-rl's per-iteration mean of the steps
    from vbcom.model_card import COURSE_TYPES, read_scalars

    scalars = read_scalars([runs["vision"].parent], ITERS)
    by_type = [scalars[f"terrain_level_{k}"] for k in COURSE_TYPES]
    for series in by_type:
        assert sorted(series) == list(range(ITERS)) and all(0.0 <= v <= 1.0 for v in series.values())
    for it, overall in scalars["terrain_level"].items():
        assert sum(s[it] for s in by_type) / 4 == pytest.approx(overall, abs=1e-6), it


def test_running_mean_of_the_per_type_curves():
    from vbcom.model_card import running_mean

    assert running_mean([1.0, 3.0, 5.0, 7.0], 2) == [1.0, 2.0, 4.0, 6.0]
    assert running_mean([2.0, 4.0], 10) == [2.0, 3.0]


def test_a_run_resumed_from_a_shipped_file_continues_its_card(shipped, tmp_path):
    """The logs of the sessions before the shipped file are gone (only the new run's folder is given):
    the new card adds this run's iteration to the shipped card's totals, keeps its curve and history,
    and the slim file carries the env's curriculum state so that the resume went on from it."""
    prior = load_checkpoint(shipped / "vision.pt")
    assert prior["infos"]["env_curriculum"]["terrain_rows"]  # the terrain rows travel in the slim file
    last = train.main(["--robot", "g1", "--policy", "vision", "--num-envs", str(ENVS), "--max-iterations", "1",
                       "--run-dir", str(tmp_path / "resumed"), "--resume", str(shipped / "vision.pt"), *SETS])
    assert load_checkpoint(last)["meta"]["resumed_card"] == prior["meta"]["card"]
    out = tmp_path / "ck" / "g1"
    ship.main(["--vision", str(last), "--out", str(out), "--no-guard", "--machine", "other machine",
               "--history", "vision=resumed for 1 iteration."])
    card, was = load_checkpoint(out / "vision.pt")["meta"]["card"], prior["meta"]["card"]
    assert (card["iterations"], card["logged_iterations"]) == (ITERS + 1, ITERS + 1)
    assert card["samples"] == (ITERS + 1) * STEPS * ENVS
    from vbcom.model_card import read_scalars

    logged = read_scalars([last.parent], ITERS + 1)
    own_s = logged["collect"][ITERS] + logged["learn"][ITERS]  # the resumed iteration's own time
    assert card["wall_clock_hours"] == pytest.approx(was["wall_clock_hours"] + own_s / 3600)
    assert card["machine"] == f"test machine until iteration {ITERS}, then other machine"
    assert card["log_dirs"] == was["log_dirs"] + [str(last.parent)]
    assert card["resumed_from"] == {"iterations": ITERS, "shipped_at": was["shipped_at"],
                                    "source": was["source"], "curve_stored": True}
    assert card.get("history") == "resumed for 1 iteration."  # the shipped card had none
    fps = card["curve"]["fps"]  # logged every iteration (no episode ends in these few steps)
    assert fps["steps"] == [0, 1, 2] and fps["values"][:2] == was["curve"]["fps"]["values"]
    assert fps["values"][2] == pytest.approx(logged["fps"][ITERS])
    readme = (out.parent / "README.md").read_text()
    assert f"| resumed from | the file shipped {was['shipped_at']} at iteration {ITERS}" in readme
    assert (f"Reproduce from scratch (with this stretch's settings for all {ITERS + 1} iterations; "
            "the history says where earlier stretches differed):") in readme


def test_the_card_names_the_action_noise_restarts_a_replay_must_repeat(runs, tmp_path):
    """train.py --action-std on a resume is recorded in the run's meta; the card lists it and its Reproduce
    command says it does not replay it."""
    last = train.main(["--robot", "g1", "--policy", "blind", "--num-envs", str(ENVS), "--max-iterations", "1",
                       "--run-dir", str(tmp_path / "std"), "--resume", str(runs["blind"]), "--action-std", "0.25",
                       *SETS])
    out = tmp_path / "ck" / "g1"
    ship.main(["--blind", str(last), "--out", str(out), "--no-guard", "--machine", "m"])
    card = load_checkpoint(out / "blind.pt")["meta"]["card"]
    assert card["action_std_resets"] == [{"iteration": ITERS, "std": 0.25}]
    readme = (out.parent / "README.md").read_text()
    assert f"| action-noise restarts (train.py --action-std) | std 0.25 at iteration {ITERS} |" in readme
    assert (f"it does not replay the action-noise restarts (std 0.25 at iteration {ITERS}): stop the run there "
            "and resume it with that --action-std") in readme


def test_a_restart_at_the_first_iteration_is_in_the_reproduce_command(runs, tmp_path):
    """--init-from X --action-std STD starts the run at STD: the card's Reproduce command repeats it (and
    replays the run's std, which the shipped file's std shows), so the heading has nothing left to warn of."""
    last = train.main(["--robot", "g1", "--policy", "blind", "--num-envs", str(ENVS), "--max-iterations", "1",
                       "--run-dir", str(tmp_path / "fresh_std"), "--init-from", str(runs["vision"]),
                       "--action-std", "0.45", *SETS])
    out = tmp_path / "ck" / "g1"
    ship.main(["--blind", str(last), "--out", str(out), "--no-guard", "--machine", "m"])
    card = load_checkpoint(out / "blind.pt")["meta"]["card"]
    assert card["action_std_resets"] == [{"iteration": 0, "std": 0.45}]
    words = shlex.split(card["reproduce"])
    assert words[words.index("--action-std") + 1] == "0.45"
    assert words[words.index("--init-from") + 1] == str(runs["vision"])
    readme = (out.parent / "README.md").read_text()
    assert "| action-noise restarts (train.py --action-std) | std 0.45 at iteration 0 |" in readme
    assert "does not replay" not in readme
    # the command replays that start: one iteration of it ends near 0.45, not near the source's 0.3
    words[words.index("--run-dir") + 1] = str(tmp_path / "again")
    words[words.index("--max-iterations") + 1] = "1"
    again = train.main(words[2:])
    std = load_checkpoint(again)["actor_state_dict"]["distribution.std_param"]
    assert torch.allclose(std, torch.full_like(std, 0.45), atol=0.05)


def test_a_resumed_card_without_a_stored_curve_counts_its_totals(runs):
    """A file shipped before cards stored curves: its totals still count, the curve starts at the resume."""
    from vbcom.model_card import card_facts

    ckpt = load_checkpoint(runs["vision"])  # iteration 2, both iterations logged in its folder
    ckpt["meta"]["resumed_card"] = {"iterations": 1, "samples": 1000, "logged_iterations": 1,
                                    "wall_clock_hours": 0.5, "log_dirs": ["runs/old"], "machine": "old machine",
                                    "terrain_level_max": 1.0, "history": "old text.", "shipped_at": "then",
                                    "source": "runs/old/model_1.pt"}
    card, scalars = card_facts(ckpt, [runs["vision"].parent], "g1/vision.pt", runs["vision"], "test machine")
    assert card["samples"] == 1000 + STEPS * ENVS and card["logged_iterations"] == 2
    assert 0.5 < card["wall_clock_hours"] < 1
    assert card["machine"] == "old machine until iteration 1, then test machine"
    assert card["terrain_level_max"] == 1.0 and card["history"] == "old text."
    assert card["log_dirs"] == ["runs/old", str(runs["vision"].parent)]
    assert set(scalars["fps"]) == {1} and card["resumed_from"]["curve_stored"] is False


def test_a_resumed_card_names_a_machine_once_per_stretch():
    """A resume on the machine that trained the last stretch adds no stretch; another machine does."""
    from vbcom.card_lineage import merge_resumed

    prior = {"iterations": 9, "samples": 10, "logged_iterations": 9, "wall_clock_hours": 1.0, "log_dirs": [],
             "machine": "old machine until iteration 5, then new machine", "terrain_level_max": None}
    own = {"samples": 1, "logged_iterations": 1, "wall_clock_hours": 0.1, "log_dirs": ["r"],
           "machine": "new machine", "terrain_level_max": 0.5}
    assert merge_resumed(prior, own)["machine"] == "old machine until iteration 5, then new machine"
    own["machine"] = "third machine"
    assert merge_resumed(prior, own)["machine"] == (
        "old machine until iteration 5, then new machine until iteration 9, then third machine")


def test_pack_curve_averages_bins_of_equal_width():
    from vbcom.card_lineage import pack_curve, unpack_curve

    packed = pack_curve({"reward": {0: 1.0, 1: 3.0, 2: 5.0, 3: 7.0, 4: 9.0}, "goals": {}}, points=2)
    # width ceil(5 / 2) = 3: bins {0, 1, 2} and {3, 4}, each at its mean iteration
    assert packed == {"reward": {"steps": [1, 4], "values": [3.0, 8.0]}}
    assert unpack_curve(packed) == {"reward": {1: 3.0, 4: 8.0}}
    assert pack_curve({"reward": {0: 1.0, 7: 2.0}}) == {"reward": {"steps": [0, 7], "values": [1.0, 2.0]}}


def test_a_later_checkpoint_of_the_shipped_run_keeps_its_history(runs, tmp_path):
    """A run resumed from its own full-state checkpoint (not from the shipped file) and shipped again: the
    history written for the earlier file carries on before the new text; a file of another run starts afresh."""
    first = train.main(["--robot", "g1", "--policy", "vision", "--num-envs", str(ENVS), "--max-iterations", "1",
                        "--run-dir", str(tmp_path / "run"), *SETS])
    out = tmp_path / "ck" / "g1"
    ship.main(["--vision", str(first), "--out", str(out), "--no-guard", "--history", "vision=first stretch."])
    later = train.main(["--robot", "g1", "--policy", "vision", "--num-envs", str(ENVS), "--max-iterations", "1",
                        "--run-dir", str(tmp_path / "run"), "--resume", str(first), *SETS])
    assert later.parent == first.parent and load_checkpoint(later)["iter"] == 2
    ship.main(["--vision", str(later), "--out", str(out), "--no-guard", "--history", "vision=then more."])
    assert load_checkpoint(out / "vision.pt")["meta"]["card"]["history"] == "first stretch. then more."
    assert "| history | first stretch. then more. |" in (out.parent / "README.md").read_text()
    ship.main(["--vision", str(runs["vision"]), "--out", str(out), "--no-guard", "--history", "vision=other run."])
    assert load_checkpoint(out / "vision.pt")["meta"]["card"]["history"] == "other run."


def test_a_same_run_history_also_wins_over_the_resumed_card_it_contains():
    """A run resumed from shipped file S, shipped as A (S's history + A's text), then shipped again from a
    later checkpoint of the same run: merge_resumed gives only S's history; A's must carry on."""
    from vbcom.card_lineage import carry_history

    card = {"source": "runs/r/model_30.pt", "iterations": 30, "history": "S text.", "resumed_from": {"iterations": 10}}
    carry_history(card, {"source": "runs/r/model_20.pt", "iterations": 20, "history": "S text. A text."})
    assert card["history"] == "S text. A text."
    card = {"source": "runs/r/model_30.pt", "iterations": 30, "history": "S text."}
    carry_history(card, {"source": "runs/other/model_20.pt", "iterations": 20, "history": "other."})
    assert card["history"] == "S text."  # another run's file: nothing taken
    carry_history(card, {"source": "runs/r/model_30.pt", "iterations": 30, "history": "S text. again."})
    assert card["history"] == "S text."  # the same file shipped again: its text is not doubled


def test_ship_notes_a_pair_whose_estimators_trained_on_different_reward_weights(runs, tmp_path, capsys):
    # the shipped folder's vision (regularisation curriculum off: weight 1) and a blind pinned at 0.3
    blind = _train(tmp_path / "blind_pinned", "blind", "--set", "env.rewards.regularisation_curriculum.enabled=true",
                   "--set", "env.rewards.regularisation_curriculum.pin_scale=0.3")
    out = tmp_path / "ck" / "g1"
    same = ship.main(["--vision", str(runs["vision"]), "--blind", str(runs["blind"]), "--out", str(out), "--no-guard"])
    assert same["pair_note"] is None
    res = ship.main(["--blind", str(blind), "--out", str(out)])
    assert "x1, the blind one x0.3" in res["pair_note"]
    assert "note: the return estimators are on different reward scales" in capsys.readouterr().out
    assert "x0.3 of the paper's weights" in (tmp_path / "ck" / "README.md").read_text()
