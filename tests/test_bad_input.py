"""Every bad input to train.py, play.py and the YAML configs ends with exit status 2 and ONE line on stderr
naming the input, the bad value and what is valid, before any work (no run folder, no results, no
traceback unless --debug / VBCOM_DEBUG=1).

Most cases run in-process through `vbcom.cli.run_cli` (exactly what each script's `__main__` calls), so
torch and the configs load once; `test_real_command_lines` runs a sample of them as real subprocesses.
"""
from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # train.py and play.py live at the repository root

import play  # noqa: E402
import train  # noqa: E402
from tiny_checkpoint import tiny_checkpoint  # noqa: E402
from vbcom.cli import run_cli  # noqa: E402

TRAIN = ["--robot", "g1", "--policy", "vision"]


def _run(prog: str, argv: list[str], capsys) -> tuple[int, list[str]]:
    module = {"train.py": train, "play.py": play}[prog]
    with pytest.raises(SystemExit) as exit_info:
        run_cli(prog, module.main, argv)
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    return exit_info.value.code, err


def _assert_one_line(code, lines, prog, *fragments):
    assert code == 2, lines
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"{prog}: error: "), lines
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory):
    out = tmp_path_factory.mktemp("bad_input_ckpt")
    found = {"g1_vision": tiny_checkpoint("g1", "vision", out / "g1_vision.pt", 0),
             "g1_blind": tiny_checkpoint("g1", "blind", out / "g1_blind.pt", 1),
             "h1_vision": tiny_checkpoint("h1", "vision", out / "h1_vision.pt", 2)}
    whole = found["g1_vision"].read_bytes()
    (out / "truncated.pt").write_bytes(whole[: len(whole) // 2])
    # not random: a first byte 0x80 (a pickle PROTO opcode, 1 in 256 random files) made torch print a
    # warning line before our error
    (out / "garbage.pt").write_bytes(b"\x80\x65" + bytes(range(256)) * 8)
    (out / "noise.pt").write_bytes(b"VB-Com? no." * 200)
    (out / "empty.pt").write_bytes(b"")
    torch.save({"weights": torch.zeros(3)}, out / "foreign.pt")  # a torch file, not ours
    torch.save(torch.zeros(3), out / "tensor.pt")
    with open(out / "code.pt", "wb") as f:  # a pickle that would run code when loaded with weights_only=False
        pickle.dump(_Boom(), f)
    found.update({k: out / f"{k}.pt" for k in ("truncated", "garbage", "noise", "empty", "foreign", "tensor",
                                                "code")})
    found["missing"] = out / "missing.pt"
    found["dir"] = out
    return found


class _Boom:
    def __reduce__(self):
        return (os.system, ("touch /tmp/vbcom_pwned_by_checkpoint",))


# ---------------------------------------------------------------------------------------------- train.py
@pytest.mark.parametrize("extra, fragments", [
    (["--robot", "g2"], ["--robot", "'g2'", "'g1', 'h1'"]),
    (["--policy", "deaf"], ["--policy", "'deaf'", "'vision', 'blind', 'noisy'"]),
    (["--seed", "-1"], ["--seed", "-1", ">= 0"]),
    (["--num-envs", "0"], ["--num-envs", "0", ">= 1"]),
    (["--max-iterations", "abc"], ["--max-iterations", "'abc'", "integer"]),
    (["--terrain", "lava"], ["unknown terrain 'lava'", "'flat', 'parkour'"]),
    (["--set", "train.algorithm.gamma=1.5"], ["--set train.algorithm.gamma=1.5", "gamma must lie in (0, 1]"]),
    (["--set", "train.algorithm.lam=0"], ["--set train.algorithm.lam=0", "lam must lie in (0, 1]"]),
    (["--set", "train.estimators.lam=1.2"], ["estimators.lam must lie in (0, 1], got 1.2"]),
    (["--set", "train.algorithm.learning_rate=-1e-3"], ["learning_rate must be > 0, got -0.001"]),
    (["--set", "train.estimators.return_learning_rate=-0.1"], ["return_learning_rate must be >= 0, got -0.1"]),
    (["--set", "train.algorithm.learning_rate=0"], ["algorithm.learning_rate must be > 0, got 0"]),
    (["--set", "train.algorithm.num_mini_batches=0"], ["num_mini_batches must be >= 1, got 0"]),
    (["--set", "train.algorithm.num_learning_epochs=0"], ["num_learning_epochs must be >= 1, got 0"]),
    (["--set", "policy.actor_hidden_dims=[]"], ["actor_hidden_dims must be a non-empty list", "got []"]),
    (["--set", "policy.critic_hidden_dims=[64, 0]"], ["critic_hidden_dims", "got [64, 0]"]),
    (["--set", "policy.activation=relu6"], ["unknown activation 'relu6'", "'elu'"]),
    (["--set", "robot.reward_weights.torques=.nan"], ["reward_weights.torques", "nan is not a finite number"]),
    (["--set", "robot.reward_weights.collision=.inf"], ["reward_weights.collision", "inf is not a finite number"]),
    (["--set", "robot.reward_weights.jumping=1.0"], ["unknown key 'robot.reward_weights.jumping'", "torques"]),
    (["--set", "env.joint_vel_limit=.nan"], ["env.joint_vel_limit", "nan is not a finite number"]),
    (["--set", "env.observations.noise.noise_level=1e6"], ["noise.noise_level must lie in [0, 5.0], got 1000000.0"]),
    (["--set", "env.observations.noise.dof_vel=-1"], ["noise.dof_vel must lie in [0, 10.0], got -1"]),
    (["--set", "env.perception.noise_scale_m=1e6"], ["noise_scale_m must lie in [0, 2] m"]),
    (["--set", "env.perception.train_gaussian_level=3"], ["noise level 3", "outside [0, 1]"]),
    (["--set", "train.precision=[fp8"], ["--set", "train.precision=[fp8", "not valid YAML", "line 1, column"]),
    (["--set", "train.save_interval=0"], ["save_interval must be >= 1, got 0"]),
    (["--set", "train.update_threads=fast"], ["train.update_threads: got 'fast'", "'auto'", ">= 1"]),
    (["--set", "train.update_threads=-1"], ["train.update_threads: got -1", "'auto'"]),
    (["--set", "train.update_threads_probe_every=0"], ["update_threads_probe_every must be >= 1, got 0"]),
    (["--set", "train.algorithm.learning_rate=fast"], ["learning_rate: expected a number, got 'fast'"]),
    (["--set", "nonsense"], ["override 'nonsense' must look like key.path=value"]),
    (["--set", "train.handover.partner_share=1.5"], ["train.handover.partner_share must lie in (0, 1), got 1.5"]),
    (["--set", "train.handover.mean_partner_steps=0"], ["train.handover.mean_partner_steps must be >= 1, got 0"]),
    (["--set", "train.handover.partner_share=0.9", "--set", "train.handover.mean_partner_steps=2"],
     ["partner_share 0.9 with mean_partner_steps 2", "share / (1 - share) <= mean_partner_steps"]),
    (["--action-std", "0"], ["--action-std", "expected a number > 0, got 0"]),
    (["--action-std", "-0.3"], ["--action-std", "expected a number > 0, got -0.3"]),
    (["--action-std", "nan"], ["--action-std", "expected a number > 0, got nan"]),
    (["--action-std", "wide"], ["--action-std", "expected a number > 0, got 'wide'"]),
])
def test_train_bad_input_is_one_line_before_any_work(tmp_path, capsys, extra, fragments):
    argv = [*TRAIN, "--run-dir", str(tmp_path / "run")]
    # a later --robot/--policy replaces the default one
    code, lines = _run("train.py", argv + extra, capsys)
    _assert_one_line(code, lines, "train.py", *fragments)
    assert not (tmp_path / "run").exists()  # no run folder left behind


@pytest.mark.parametrize("which", ["missing", "truncated", "garbage", "noise", "empty", "foreign", "tensor", "code",
                                   "dir"])
def test_resume_from_a_file_that_is_no_checkpoint(tmp_path, capsys, ckpts, which):
    code, lines = _run("train.py", [*TRAIN, "--run-dir", str(tmp_path / "run"), "--resume", str(ckpts[which])], capsys)
    expected = "checkpoint not found" if which in ("missing", "dir") else "not a VB-Com checkpoint or truncated"
    _assert_one_line(code, lines, "train.py", expected, str(ckpts[which]))
    assert not (tmp_path / "run").exists()
    assert not Path("/tmp/vbcom_pwned_by_checkpoint").exists()  # weights_only=True: the pickle never ran


@pytest.mark.parametrize("which, fragment", [("h1_vision", "robot 'h1', expected 'g1'"),
                                             ("g1_blind", "policy_type 'blind', expected 'vision'")])
def test_resume_from_another_robot_or_policy_type(tmp_path, capsys, ckpts, which, fragment):
    code, lines = _run("train.py", [*TRAIN, "--run-dir", str(tmp_path / "run"), "--resume", str(ckpts[which])], capsys)
    _assert_one_line(code, lines, "train.py", str(ckpts[which]), fragment)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("policy, which, fragment", [
    ("vision", "h1_vision", "robot 'h1', expected 'g1'"),
    # a blind policy may start a vision run (vbcom.vision_init), not the Noisy Perceptive baseline
    ("noisy", "g1_blind", "policy type 'blind', expected one of ['noisy', 'vision']")])
def test_init_from_another_robot_or_other_observations(tmp_path, capsys, ckpts, policy, which, fragment):
    code, lines = _run("train.py", ["--robot", "g1", "--policy", policy, "--run-dir", str(tmp_path / "run"),
                                    "--init-from", str(ckpts[which])], capsys)
    _assert_one_line(code, lines, "train.py", "cannot initialise this run", str(ckpts[which]), fragment)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("policy, which, fragments", [
    ("vision", "missing", ["train.handover.partner: checkpoint not found"]),
    ("vision", "garbage", ["train.handover.partner: not a VB-Com checkpoint or truncated"]),
    ("vision", "h1_vision", ["is a h1 policy; this run trains g1"]),
    ("blind", "g1_vision", ["reads a heightmap, which this env does not compute", "--set env.heightmap_enabled=true"]),
])
def test_handover_partner_that_cannot_drive_this_run(tmp_path, capsys, ckpts, policy, which, fragments):
    argv = ["--robot", "g1", "--policy", policy, "--run-dir", str(tmp_path / "run"),
            "--set", f"train.handover.partner={ckpts[which]}"]
    code, lines = _run("train.py", argv, capsys)
    _assert_one_line(code, lines, "train.py", *fragments)
    assert not (tmp_path / "run").exists()


def test_init_from_and_resume_together(tmp_path, capsys, ckpts):
    code, lines = _run("train.py", [*TRAIN, "--run-dir", str(tmp_path / "run"), "--resume", str(ckpts["g1_vision"]),
                                    "--init-from", str(ckpts["g1_vision"])], capsys)
    _assert_one_line(code, lines, "train.py", "--resume and --init-from exclude each other")
    assert not (tmp_path / "run").exists()


def test_resume_into_other_networks_names_the_keys(tmp_path, capsys, ckpts):
    """The tiny checkpoints have 32-wide actors; the default configuration 512-256-128."""
    code, lines = _run("train.py", [*TRAIN, "--run-dir", str(tmp_path / "run"), "--resume", str(ckpts["g1_vision"])],
                       capsys)
    _assert_one_line(code, lines, "train.py", "has other networks", "policy.actor_hidden_dims [32, 32] in the checkpoint",
                     "[512, 256, 128] here", "--set policy.actor_hidden_dims=[32,32]")
    assert not (tmp_path / "run").exists()


def test_run_dir_that_cannot_be_created(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    code, lines = _run("train.py", [*TRAIN, "--run-dir", str(blocker / "run")], capsys)
    _assert_one_line(code, lines, "train.py", "--run-dir", str(blocker / "run"), "is a file")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda(tmp_path, capsys):
    code, lines = _run("train.py", [*TRAIN, "--device", "cuda", "--run-dir", str(tmp_path / "run")], capsys)
    _assert_one_line(code, lines, "train.py", "--device cuda", "CUDA is not available", "--device cpu")
    assert not (tmp_path / "run").exists()


def test_unknown_reward_term_in_a_robot_file_is_named():
    """A weight for a term no registry function computes would weigh nothing; robot YAML files are the
    only source of reward weights, so this is checked where a resolved configuration is validated."""
    from robots.configclass import ConfigError
    from vbcom.config import compose, experiment_from_dict

    resolved = compose("g1", "vision")
    resolved["robot"]["reward_weights"]["jumping"] = 1.0
    with pytest.raises(ConfigError, match=r"unknown reward term\(s\) \['jumping'\]; valid terms: \[.*'torques'"):
        experiment_from_dict(resolved, "g1.yaml")


def test_yaml_syntax_error_names_file_line_and_column(tmp_path):
    from robots.configclass import ConfigError, load_yaml

    bad = tmp_path / "bad.yaml"
    bad.write_text("a: 1\nb: [1, 2\nc: 3\n")  # the flow list is never closed; the parser fails on line 3
    with pytest.raises(ConfigError, match=rf"^{bad}: YAML syntax error at line 3, column 2: expected ',' or ']'"):
        load_yaml(bad)


# ----------------------------------------------------------------------------------------------- play.py
def _play(ckpts, out, *extra):
    return ["--vision", str(ckpts["g1_vision"]), "--blind", str(ckpts["g1_blind"]), "--cfg", "cfg/eval/smoke.yaml",
            "--out", str(out), "--no-progress", *extra]


@pytest.mark.parametrize("extra, fragments", [
    (["--levels", "0,1.5"], ["--levels", "noise level 1.5 is outside [0, 1]"]),
    (["--levels", "0,lots"], ["--levels '0,lots'", "comma list of numbers"]),
    (["--methods", "vbcom,telepathy"], ["--methods", "unknown method 'telepathy'", "'vision'"]),
    (["--noise", "fog"], ["--noise", "unknown noise type 'fog'", "'gaussian'"]),
    (["--terrains", "stairs"], ["--terrains", "unknown terrain 'stairs'", "'gap'"]),
    (["--repeats", "0"], ["--repeats", "repeats and episodes must be >= 1"]),
    (["--episodes", "0"], ["--episodes", "repeats and episodes must be >= 1"]),
    (["--max-episode-s", "-1"], ["--max-episode-s", "max_episode_s must be > 0 s, got -1.0"]),
    (["--threads", "0"], ["--threads", "physics_threads must be >= 1, got 0"]),
    (["--late-obstacle", "-5"], ["--late-obstacle", "late_obstacle_step must be >= 1", "got -5"]),
    (["--late-obstacle", "0"], ["--late-obstacle", "late_obstacle_step must be >= 1", "got 0"]),
    (["--alpha", "nan"], ["--alpha nan", "finite number >= 0"]),
    (["--alpha", "-1"], ["--alpha -1.0", "finite number >= 0"]),
    (["--max-joint-speed", "-3"], ["--max-joint-speed -3.0", "positive"]),
    (["--ablation", "beta"], ["--ablation", "invalid choice: 'beta'", "'alpha'"]),
    (["--alpha", "0.5", "--no-threshold"], ["--alpha and --no-threshold contradict"]),
    (["--period", "0"], ["--period 0", "whole number of env steps >= 1"]),
    (["--confirm", "0"], ["--confirm 0", "whole number of env steps >= 1", "the paper's rule"]),
    (["--return-margin", "-0.1"], ["--return-margin -0.1", "finite number >= 0", "the paper's rule"]),
    (["--return-margin", "nan"], ["--return-margin nan", "finite number >= 0"]),
    (["--backoff", "0.5"], ["--backoff 0.5", "finite number >= 1", "the paper's rule"]),
    (["--methods", "vision", "--return-margin", "0.2"],
     ["--return-margin set VB-Com's switching rule, which this run does not use"]),
    (["--methods", "vision", "--confirm", "3"], ["--confirm set VB-Com's switching rule, which this run does not use"]),
    (["--methods", "vision,blind", "--period", "100", "--hold", "blind"],
     ["--hold, --period set VB-Com's switching rule, which this run does not use", "methods vision, blind"]),
    (["--calibrate-guard", "--alpha", "1"], ["--alpha/--no-threshold set VB-Com's switching rule", "(--calibrate-guard)"]),
    (["--export", "x.pt", "--export-batch", "0"], ["--export-batch 0", ">= 1"]),
    (["--terrain-levels", "0,1.5"], ["--terrain-levels", "terrain levels in [0, 1]"]),
    (["--terrain-levels", "0,0"], ["--terrain-levels", "names a level twice"]),
    (["--terrain-levels", "0,1", "--ablation", "alpha"], ["alpha ablation runs at one terrain_level"]),
    (["--terrain-levels", "0,1", "--video", "v.mp4"], ["--video", "without --terrain-levels"]),
    (["--terrain-levels", "0,1", "--calibrate-guard"], ["--calibrate-guard measures and exits", "--terrain-levels"]),
    # the tiny checkpoints' terrain has 2 rows (TL 0 and 1): 0.2 lies on row 0
    (["--terrain-levels", "0,0.2"], ["0.0 and 0.2 fall on the same terrain row (TL 0.000)", "0.000, 1.000"]),
])
def test_play_bad_option_is_one_line(tmp_path, capsys, ckpts, extra, fragments):
    code, lines = _run("play.py", _play(ckpts, tmp_path / "out", *extra), capsys)
    _assert_one_line(code, lines, "play.py", *fragments)
    assert "paper.yaml" not in lines[0] and not (tmp_path / "out").exists()


@pytest.mark.parametrize("role", ["vision", "blind"])
@pytest.mark.parametrize("which", ["missing", "truncated", "garbage", "foreign", "code"])
def test_play_checkpoint_that_is_no_checkpoint(tmp_path, capsys, ckpts, role, which):
    argv = _play(ckpts, tmp_path / "out")
    argv[argv.index(f"--{role}") + 1] = str(ckpts[which])
    code, lines = _run("play.py", argv, capsys)
    expected = "file not found" if which == "missing" else "not a VB-Com checkpoint or truncated"
    _assert_one_line(code, lines, "play.py", str(ckpts[which]), expected)


def test_play_without_checkpoints_or_with_a_malformed_variant(tmp_path, capsys, ckpts, monkeypatch):
    monkeypatch.setattr(play, "SHIPPED_DIR", tmp_path / "checkpoints")  # none shipped: nothing to fall back on
    code, lines = _run("play.py", ["--cfg", "cfg/eval/smoke.yaml", "--out", str(tmp_path / "o")], capsys)
    _assert_one_line(code, lines, "play.py", "no shipped checkpoints in", str(tmp_path / "checkpoints" / "g1"),
                     "--vision")
    code, lines = _run("play.py", _play(ckpts, tmp_path / "o", "--ablation", "period", "--variant", "RE5"), capsys)
    _assert_one_line(code, lines, "play.py", "--variant", "LABEL=VISION.pt,BLIND.pt", "'RE5'")
    code, lines = _run("play.py", _play(ckpts, tmp_path / "o", "--ablation", "period",
                                        "--variant", f"RE5={ckpts['garbage']},{ckpts['g1_blind']}"), capsys)
    _assert_one_line(code, lines, "play.py", "not a VB-Com checkpoint or truncated", str(ckpts["garbage"]))
    assert not (tmp_path / "o").exists()


def test_play_out_under_a_file_fails_before_evaluating(tmp_path, capsys, ckpts):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    code, lines = _run("play.py", _play(ckpts, blocker / "eval"), capsys)
    _assert_one_line(code, lines, "play.py", "--out", str(blocker / "eval"), "is a file")


def test_play_export_into_a_directory(tmp_path, capsys, ckpts):
    code, lines = _run("play.py", _play(ckpts, tmp_path / "out", "--export", str(tmp_path)), capsys)
    _assert_one_line(code, lines, "play.py", "--export", "is a directory")


def test_play_cfg_with_a_yaml_syntax_error_or_missing(tmp_path, capsys, ckpts):
    bad = tmp_path / "eval.yaml"
    bad.write_text("methods: [vbcom\nlevels: [0]\n")
    code, lines = _run("play.py", ["--vision", str(ckpts["g1_vision"]), "--cfg", str(bad), "--out", str(tmp_path / "o")],
                       capsys)
    _assert_one_line(code, lines, "play.py", str(bad), "YAML syntax error at line 2, column")
    code, lines = _run("play.py", ["--vision", str(ckpts["g1_vision"]), "--cfg", str(tmp_path / "nope.yaml")], capsys)
    _assert_one_line(code, lines, "play.py", "--cfg", "nope.yaml", "file not found")


def test_play_unknown_key_in_the_protocol_file_names_the_file(tmp_path, capsys, ckpts):
    bad = tmp_path / "eval.yaml"
    bad.write_text("levels: [0]\nepisodez: 3\n")
    code, lines = _run("play.py", ["--vision", str(ckpts["g1_vision"]), "--cfg", str(bad), "--out", str(tmp_path / "o")],
                       capsys)
    _assert_one_line(code, lines, "play.py", str(bad), "unknown key 'episodez'", "did you mean 'episodes'")


# ------------------------------------------------------------------------------------ real command lines
def _cli(*argv, env_extra=None):
    env = dict(os.environ, **(env_extra or {}))
    env.pop("VBCOM_DEBUG", None) if not env_extra else None
    return subprocess.run([sys.executable, *argv], cwd=REPO, capture_output=True, text=True, timeout=120, env=env)


def test_real_command_lines(tmp_path, ckpts):
    """The scripts as a user runs them: an argument error (before torch loads), a range error, a bad
    checkpoint and a bad --out, each one line with exit status 2; --debug and VBCOM_DEBUG=1 add the traceback."""
    cases = [
        (["train.py", "--robot", "g1", "--policy", "vision", "--seed", "-1"], "--seed"),
        (["train.py", *TRAIN, "--run-dir", str(tmp_path / "r"), "--set", "train.algorithm.gamma=1.5"], "gamma"),
        (["play.py", "--vision", str(ckpts["garbage"]), "--out", str(tmp_path / "o")], "not a VB-Com checkpoint"),
        (["play.py", "--vision", str(ckpts["code"]), "--out", str(tmp_path / "o")], "not a VB-Com checkpoint"),
        (["play.py", "--vision", str(ckpts["g1_vision"]), "--levels", "1.5", "--out", str(tmp_path / "o")], "--levels"),
    ]
    for argv, fragment in cases:
        proc = _cli(*argv)
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        assert proc.returncode == 2 and len(lines) == 1 and fragment in lines[0], (argv, proc.stderr)
        assert "Traceback" not in proc.stderr
    assert not (tmp_path / "r").exists() and not (tmp_path / "o").exists()
    argv = ["play.py", "--vision", str(ckpts["garbage"]), "--out", str(tmp_path / "o")]
    assert "Traceback" in _cli(*argv, "--debug").stderr
    assert "Traceback" in _cli(*argv, env_extra={"VBCOM_DEBUG": "1"}).stderr


def test_exponent_without_a_dot_is_a_number():
    """YAML 1.1 reads `1e-3` as a string; for a float setting it is the number a user meant."""
    args = train.parse_args([*TRAIN, "--set", "train.algorithm.learning_rate=5e-4", "--set",
                             "env.observations.noise.noise_level=2e0"])
    resolved = train.resolve(args)
    assert resolved["train"]["algorithm"]["learning_rate"] == 5e-4
    assert resolved["env"]["observations"]["noise"]["noise_level"] == 2.0


@pytest.mark.parametrize("script, argv", [("train.py", ["--robot", "g2", "--policy", "vision"]),
                                          ("play.py", ["--ablation", "beta"])])
def test_argument_errors_come_before_torch_is_imported(script, argv):
    """An argument error must not wait for torch (10-14 s on a slow machine): checked by what is loaded."""
    code = ("import runpy, sys\n"
            f"sys.argv = [{script!r}, *{argv!r}]\n"
            "try:\n"
            f"    runpy.run_path({script!r}, run_name='__main__')\n"
            "except SystemExit as e:\n"
            "    print(e.code, 'torch' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.stdout.split() == ["2", "False"], proc.stdout + proc.stderr
    assert proc.stderr.count("\n") == 1 and "error: argument" in proc.stderr
