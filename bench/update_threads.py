"""PPO update time at 1 thread and at every core, under OpenMP settings that must be made before torch starts.

  python bench/update_threads.py [--robot g1] [--policy vision] [--num-envs 256] [--repeats 3]
      [--variants default passive interop1 train.py] [--set KEY=VALUE ...]

Each variant runs in its own process (OMP_WAIT_POLICY and torch's inter-op pool are fixed when torch
initialises its thread pools): `default` (nothing set), `passive` (OMP_WAIT_POLICY=PASSIVE: waiting
threads sleep instead of spinning), `interop1` (torch.set_num_interop_threads(1) before any work), `train.py` (what train.py does:
vbcom.update_threads.prefer_passive_openmp() before torch is imported). Inside
a process one rollout is collected, then the update runs alternately on 1 thread and on every core of
the process, `--repeats` times each after one warm-up each (the same data every time: rsl-rl's update
only reads the storage), so a busy machine slows both alike; the ratio 1-thread / N-thread time is what
to compare across variants (the processes run one after the other). Not a test: prints figures.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

VARIANTS = {"default": {}, "passive": {"OMP_WAIT_POLICY": "PASSIVE"}, "interop1": {"VBCOM_BENCH_INTEROP": "1"},
            "train.py": {"VBCOM_BENCH_AS_TRAIN": "1"}}


def measure(args) -> dict:
    """{threads: median seconds per update} in this process."""
    if os.environ.get("VBCOM_BENCH_AS_TRAIN"):
        from vbcom.update_threads import prefer_passive_openmp

        prefer_passive_openmp()  # what train.py does before it imports torch
    import torch

    if os.environ.get("VBCOM_BENCH_INTEROP"):
        torch.set_num_interop_threads(int(os.environ["VBCOM_BENCH_INTEROP"]))
    from envs.parkour_env import ParkourEnv
    from vbcom.config import compose, experiment_from_dict
    from vbcom.runner import VBComRunner
    from vbcom.update_threads import UpdateThreadChooser, available_cores

    resolved = compose(args.robot, args.policy, args.terrain, run={"num_envs": args.num_envs}, overrides=args.overrides)
    exp = experiment_from_dict(resolved)
    env = ParkourEnv(exp.env, exp.robot, args.num_envs, device="cpu", seed=0)
    runner = VBComRunner(env, resolved, log_dir=None)
    alg = runner.alg
    alg.train_mode()
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(runner.cfg["num_steps_per_env"]):
            obs, rewards, dones, extras = env.step(alg.act(obs))
            alg.process_env_step(obs, rewards, dones, extras)
        alg.compute_returns(obs)
    counts = sorted({1, available_cores()})
    times = {t: [] for t in counts}
    for i in range(args.repeats + 1):
        for t in counts:  # interleaved
            alg.thread_chooser = UpdateThreadChooser(t)
            start = time.perf_counter()
            alg.update()
            if i:  # the first of each is a warm-up
                times[t].append(time.perf_counter() - start)
    env.close()
    return {"times": {t: statistics.median(v) for t, v in times.items()}, "all": times,
            "precision": runner.precision[0]}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="g1")
    p.add_argument("--policy", default="vision", choices=["vision", "blind", "noisy"])
    p.add_argument("--terrain", default="parkour")
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        print(json.dumps(measure(args)))
        return
    sys.path.insert(0, str(REPO_ROOT / "bench"))
    from vbcom.precision import cpu_model

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{cpu_model()}, {len(os.sched_getaffinity(0))} cores, load average {load:.2f} at start; {args.robot} "
          f"{args.policy} on {args.terrain}, {args.num_envs} envs; median of {args.repeats} updates per count, "
          "counts interleaved, one process per variant")
    child = [sys.executable, __file__, "--child", "--robot", args.robot, "--policy", args.policy, "--terrain",
             args.terrain, "--num-envs", str(args.num_envs), "--repeats", str(args.repeats),
             *[a for o in args.overrides for a in ("--set", o)]]
    for name in args.variants:
        env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"} | VARIANTS[name]
        out = subprocess.run(child, env=env, capture_output=True, text=True, cwd=REPO_ROOT)
        if out.returncode:
            raise SystemExit(f"variant {name} failed: {out.stderr.strip().splitlines()[-1:]}")
        res = json.loads(out.stdout.strip().splitlines()[-1])
        times = {int(t): s for t, s in res["times"].items()}
        one, many = times[min(times)], times[max(times)]
        each = "; ".join(f"{t} thr: " + " ".join(f"{s:.2f}" for s in v) for t, v in res["all"].items())
        print(f"{name:>9} ({res['precision']}): " + "  ".join(f"{t} thread(s) {s:.2f} s" for t, s in times.items())
              + f"  1-thread/{max(times)}-thread time {one / many:.2f}  [{each}]", flush=True)


if __name__ == "__main__":
    main()
