"""train.update_threads: auto times the update at 1 thread and at every core, keeps the faster, re-probes.

The chooser runs on a fake clock: each update "takes" the seconds a test scenario gives for its thread
count, so the expected schedules below are written out by hand, independent of the chooser's code.
"""
from __future__ import annotations

import pytest
import torch

from fake_env import FakeParkourEnv
from vbcom.config import PolicyCfg, TrainCfg, learning_dict
from vbcom.runner import VBComRunner
from vbcom.update_threads import UpdateThreadChooser

SMALL = dict(actor_hidden_dims=[32, 32], critic_hidden_dims=[32, 32], terrain_encoder_dims=[16, 8],
             velocity_estimator_dims=[32, 16], return_estimator_dims=[32, 32])


class FakeClock:
    """Advances by `seconds(threads, update_index)` during each update."""

    def __init__(self, seconds):
        self.seconds, self.now, self.pending = seconds, 0.0, 0.0

    def __call__(self) -> float:
        self.now += self.pending
        self.pending = 0.0
        return self.now


def run_updates(chooser: UpdateThreadChooser, clock: FakeClock, count: int, work=lambda i: None) -> list[int]:
    """The thread count of each of `count` updates; the fake clock charges each its scenario's seconds."""
    used = []
    for i in range(count):
        with chooser.update(work(i)) as threads:
            assert torch.get_num_threads() == threads
            clock.pending = clock.seconds(threads, i)
        used.append(threads)
    return used


def auto(clock, probe_every=50, cores=2) -> UpdateThreadChooser:
    return UpdateThreadChooser("auto", probe_every=probe_every, cores=cores, clock=clock)


@pytest.fixture(autouse=True)
def restore_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def test_idle_machine_warmup_then_one_probe_each_then_the_faster():
    clock = FakeClock(lambda threads, i: {1: 3.61, 2: 2.41}[threads])  # idle 2-core figures of the brief
    chooser = auto(clock)
    assert chooser.describe() == "auto: probing 1 vs 2 torch threads, then every 50 updates"
    # update 0 warms up (untimed) on 1 thread, updates 1 and 2 probe 1 and 2 threads, then 2 threads
    assert run_updates(chooser, clock, 6) == [1, 1, 2, 2, 2, 2]
    assert chooser.threads == 2
    assert chooser.describe() == "auto: 2 torch thread(s), probed every 50 updates"


def test_busy_machine_keeps_one_thread():
    clock = FakeClock(lambda threads, i: {1: 3.8, 2: 36.0}[threads])  # 2 threads collapsing on shared cores
    chooser = auto(clock)
    assert run_updates(chooser, clock, 5) == [1, 1, 2, 1, 1]
    probe = chooser.take_probe()
    assert probe.times == {1: 3.8, 2: 36.0} and probe.threads == 1 and probe.changed  # first decision
    assert probe.describe() == "update threads: 1 (auto; measured 1 thread 3.80 s, 2 threads 36.00 s)"
    assert chooser.take_probe() is None  # reported once


def test_reprobes_every_interval_and_follows_the_machine():
    # idle until update 10, then another process takes a core: 2 threads collapse; idle again from update 20
    def seconds(threads, i):
        busy = 10 <= i < 20
        return {1: 4.0, 2: 20.0 if busy else 2.5}[threads]

    clock = FakeClock(seconds)
    chooser = auto(clock, probe_every=4)
    used = run_updates(chooser, clock, 27)
    expected = ([1, 1, 2]            # 0 warm-up, 1-2 probe: 2 wins
                + [2] * 4 + [1, 2]   # 3-6 on the choice, 7-8 probe (still idle): 2
                + [2] * 4 + [1, 2]   # 9-12 (busy from 10), 13-14 probe: 1 wins (20 s vs 4 s)
                + [1] * 4 + [1, 2]   # 15-18, 19-20 probe: update 19 busy at 1 thread, 20 idle at 2: 2 wins
                + [2] * 4 + [1, 2])  # 21-24, 25-26 probe
    assert used == expected


def test_more_threads_must_beat_one_by_the_margin():
    # the figures of update_threads.py's docstring: an idle 2-core machine (1 thread 9.84 s, 2 threads
    # 5.56 s) and one shared with another training (12.12 s and 11.50 s)
    idle = lambda threads, i: {1: 9.84, 2: 5.56}[threads]
    shared = lambda threads, i: {1: 12.12, 2: 11.50}[threads]
    for seconds, margin, expected in [(idle, None, 2), (shared, None, 1),  # default 0.25: 9.84 > 6.95, 12.12 <= 14.38
                                      (shared, 0.05, 2),  # the old margin: 12.12 > 12.075
                                      (lambda threads, i: {1: 3.0, 2: 2.5}[threads], None, 1),  # 3.0 <= 3.125
                                      (lambda threads, i: {1: 3.0, 2: 2.3}[threads], None, 2),  # 3.0 > 2.875
                                      (lambda threads, i: {1: 3.0, 2: 2.99}[threads], 0.0, 2)]:  # 0: the faster
        clock = FakeClock(seconds)
        kwargs = {} if margin is None else {"margin": margin}
        chooser = UpdateThreadChooser("auto", cores=2, clock=clock, **kwargs)
        run_updates(chooser, clock, 3)
        assert chooser.threads == expected, (margin, seconds(1, 0), seconds(2, 0))


# The probes two blind trainings logged (Perf/update_time_<n>_threads, seconds on 1 and 2 threads) while they
# shared a 2-core Zen 3 with each other and with evaluations, 2026-12-23; the first is the only one taken
# while the machine was otherwise idle. The choice of each is worked out by hand for both margins.
SHARED_PROBES = [(11.24, 6.16), (17.54, 13.70), (11.81, 11.66), (12.12, 11.50), (19.43, 15.65), (11.49, 11.59),
                 (13.28, 12.25), (11.75, 12.28), (17.37, 16.09), (16.49, 17.66)]


@pytest.mark.parametrize("margin, expected", [
    (0.05, [2, 2, 1, 2, 2, 1, 2, 1, 2, 1]),  # the old margin: 2 threads after 6 of the 10 probes
    (0.25, [2, 2, 1, 1, 1, 1, 1, 1, 1, 1]),  # today's: after the idle probe and one shared one (17.54 > 17.125)
])
def test_recorded_probes_of_a_shared_machine(margin, expected):
    chosen = []
    for one, two in SHARED_PROBES:
        clock = FakeClock(lambda threads, i: {1: one, 2: two}[threads])
        chooser = UpdateThreadChooser("auto", cores=2, margin=margin, clock=clock)
        run_updates(chooser, clock, 3)
        chosen.append(chooser.threads)
    assert chosen == expected


def test_margin_from_the_train_config_reaches_the_chooser():
    assert TrainCfg().update_threads_margin == 0.25
    env = FakeParkourEnv(num_envs=8)
    for margin in (0.05, 0.4):
        train = TrainCfg(num_steps_per_env=4, update_threads_margin=margin)
        runner = VBComRunner(env, learning_dict(train, PolicyCfg(**SMALL), robot="fake", num_envs=8), log_dir=None)
        assert runner.alg.thread_chooser.margin == margin


def test_a_round_whose_work_changed_starts_again():
    # the return estimator joins the update at update 2 (work 0 -> 240 rows): 2 threads' first probe is
    # not comparable with 1 thread's, so both are measured again on the new work
    work = lambda i: 0 if i < 2 else 240
    clock = FakeClock(lambda threads, i: {1: 3.0, 2: 2.0}[threads] * (1.0 if i < 2 else 1.5))
    chooser = auto(clock)
    used = run_updates(chooser, clock, 5, work)
    assert used == [1, 1, 2, 1, 2]  # warm-up, 1 (work 0), 2 (work 240: restart, kept), 1 (work 240), choice
    assert chooser.take_probe().times == {1: 4.5, 2: 3.0}


def test_fixed_counts_and_a_single_core_never_probe():
    clock = FakeClock(lambda threads, i: 1.0)
    assert run_updates(UpdateThreadChooser(2, clock=clock), clock, 4) == [2, 2, 2, 2]
    assert run_updates(UpdateThreadChooser(0, cores=3, clock=clock), clock, 2) == [3, 3]
    single = auto(clock, cores=1)
    assert run_updates(single, clock, 60) == [1] * 60 and single.take_probe() is None
    assert single.describe() == "auto: 1 torch thread (1 core available, nothing to compare)"


@pytest.mark.parametrize("value", ["fast", -1, 1.5, True, None])
def test_bad_update_threads_is_one_line_naming_value_and_choices(value):
    with pytest.raises(ValueError) as err:
        TrainCfg(update_threads=value)
    message = str(err.value)
    assert "\n" not in message
    assert f"train.update_threads: got {value!r}" in message and "'auto'" in message and ">= 1" in message


@pytest.mark.parametrize("value", [-0.1, "big", None, True, float("inf")])
def test_bad_update_threads_margin_is_one_line_naming_value_and_choices(value):
    with pytest.raises(ValueError) as err:
        TrainCfg(update_threads_margin=value)
    message = str(err.value)
    assert "\n" not in message
    assert f"train.update_threads_margin: got {value!r}" in message and "a number >= 0" in message


def test_bad_probe_interval():
    with pytest.raises(ValueError, match="update_threads_probe_every must be >= 1"):
        TrainCfg(update_threads_probe_every=0)


def test_ppo_update_runs_on_the_probed_counts_and_collection_keeps_one(monkeypatch):
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
    torch.manual_seed(0)
    env = FakeParkourEnv(num_envs=16)
    train = TrainCfg(num_steps_per_env=4)
    assert train.update_threads == "auto"  # the default
    runner = VBComRunner(env, learning_dict(train, PolicyCfg(**SMALL), robot="fake", num_envs=16), log_dir=None)
    alg = runner.alg
    during = []
    estimators = alg.update_estimators
    alg.update_estimators = lambda: (during.append(torch.get_num_threads()), estimators())[1]
    obs = env.get_observations()
    for _ in range(3):
        torch.set_num_threads(1)  # what the env sets for collection
        with torch.inference_mode():
            for _ in range(4):
                obs, rew, dones, extras = env.step(alg.act(obs))
                alg.process_env_step(obs, rew, dones, extras)
            alg.compute_returns(obs)
        alg.update()
        assert torch.get_num_threads() == 1
    assert during == [1, 1, 2]
    assert alg.thread_chooser.take_probe() is not None


def test_training_run_with_auto_names_probes_and_logs_the_choice(tmp_path, capsys, monkeypatch):
    """train.py with the default `auto` on 2 cores: the header says it probes, the third iteration's update
    completes the round (one console line), TensorBoard holds the thread count and both probe times."""
    import sys
    from pathlib import Path

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    repo = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(repo))
    import train
    from test_training import TINY

    monkeypatch.setattr("os.sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
    run_dir = tmp_path / "run"
    sets = [a for o in TINY for a in ("--set", o)]
    train.main(["--robot", "h1", "--policy", "blind", "--terrain", "flat", "--num-envs", "8",
                "--max-iterations", "3", "--run-dir", str(run_dir), *sets])
    printed = capsys.readouterr().out.splitlines()
    header = [line for line in printed if line.startswith("precision: ")]
    assert len(header) == 1 and "update on auto: probing 1 vs 2 torch threads, then every 50 updates" in header[0]
    notes = [line for line in printed if "update threads:" in line]
    assert len(notes) == 1 and notes[0].startswith("update threads: ")
    assert "(auto; measured 1 thread " in notes[0] and ", 2 threads " in notes[0]
    assert notes[0].endswith(" after iteration 3")
    events = EventAccumulator(str(run_dir))
    events.Reload()
    threads = [e.value for e in events.Scalars("Perf/update_threads")]
    assert threads == [1, 1, 2]  # warm-up, probe 1, probe 2
    assert [e.step for e in events.Scalars("Perf/update_time_1_threads")] == [2]
    assert [e.step for e in events.Scalars("Perf/update_time_2_threads")] == [2]


@pytest.mark.parametrize("preset, loaded, expected", [
    (None, False, "PASSIVE"),       # train.py's default, set before torch loads OpenMP
    ("ACTIVE", False, "ACTIVE"),    # the user's setting is kept
    (None, True, None),             # torch already loaded: too late, nothing is set
])
def test_passive_openmp_is_set_only_before_torch_and_never_over_the_user(preset, loaded, expected):
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = ("import os, sys\n" + ("import torch\n" if loaded else "")
            + "from vbcom.update_threads import prefer_passive_openmp\n"
              "note = prefer_passive_openmp()\n"
              "print(os.environ.get('OMP_WAIT_POLICY'), '|', note, '|', 'torch' in sys.modules)\n")
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"} | ({"OMP_WAIT_POLICY": preset} if preset else {})
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).resolve().parents[1])
    value, note, torch_loaded = (part.strip() for part in out.stdout.strip().split("|"))
    assert value == str(expected)
    assert torch_loaded == str(loaded)  # the helper itself never loads torch
    assert note == {"PASSIVE": "OMP_WAIT_POLICY=PASSIVE (set by train.py)",
                    "ACTIVE": "OMP_WAIT_POLICY=ACTIVE (from the environment)",
                    None: "OMP_WAIT_POLICY unset (torch was loaded before it could be set)"}[expected]
