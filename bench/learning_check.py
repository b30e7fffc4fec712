"""Learning check: a short training run on flat courses; mean episode return and length should rise.

  python bench/learning_check.py [--robot g1] [--policy blind] [--num-envs 256] [--iterations 50]
      [--precision float32|bf16] [--threads 2] [--set key=value ...]

Trains through the real path (train.py's composition, VBComRunner.learn with TensorBoard logging into
a temporary folder), then reads back Train/mean_reward, Train/mean_episode_length, /terrain_level and
the estimator losses, and prints their first and last values (averaged over 5 logged iterations after
the first `--skip`, and over the last 5) and whether each went up or down (return and length should go
up, losses down). The first iterations are skipped because rsl-rl logs an episode when it ends: in the
first few rollouts only the episodes that ended early (falls) are complete, so their mean length and
return are biased low and would fake a rise. Not a test: prints figures.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from vbcom.config import compose, experiment_from_dict  # noqa: E402
from vbcom.runner import VBComRunner  # noqa: E402

TAGS = {
    "mean episode return": "Train/mean_reward",
    "mean episode length": "Train/mean_episode_length",
    "terrain level": "Parkour/terrain_level",
    "velocity estimator loss": "Loss/velocity_estimator",
    "return estimator loss": "Loss/return_estimator",
}


def read_scalars(log_dir: Path) -> dict[str, list[float]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(log_dir), size_guidance={"scalars": 0})
    acc.Reload()
    available = set(acc.Tags()["scalars"])
    return {name: [e.value for e in acc.Scalars(tag)] for name, tag in TAGS.items() if tag in available}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="g1")
    p.add_argument("--policy", default="blind", choices=["vision", "blind", "noisy"])
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--iterations", type=int, default=50)
    p.add_argument("--precision", default="float32", choices=["float32", "bf16"])
    p.add_argument("--threads", type=int, default=2, help="physics threads and torch threads of the update")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--skip", type=int, default=3, help="first logged iterations left out of 'first'")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    from envs.parkour_env import ParkourEnv

    overrides = [f"train.precision={args.precision}", f"env.sim.num_threads={args.threads}",
                 f"train.update_threads={args.threads}",
                 f"train.save_interval={10 * args.iterations}", *args.overrides]
    resolved = compose(args.robot, args.policy, "flat", run={"num_envs": args.num_envs, "seed": args.seed},
                       overrides=overrides)
    exp = experiment_from_dict(resolved)
    torch.manual_seed(args.seed)
    env = ParkourEnv(exp.env, exp.robot, args.num_envs, device="cpu", seed=args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        runner = VBComRunner(env, resolved, log_dir=tmp, device="cpu")
        start = time.perf_counter()
        runner.learn(args.iterations, init_at_random_ep_len=True)
        elapsed = time.perf_counter() - start
        runner.logger.writer.flush()
        scalars = read_scalars(Path(tmp))
    env.close()

    print(f"\n{args.robot} {args.policy} on flat, {args.num_envs} envs, {args.iterations} iterations, "
          f"{args.precision}, seed {args.seed}: {elapsed:.0f} s"
          + (f"; --set {' '.join(args.overrides)}" if args.overrides else ""))
    for name, values in scalars.items():
        skip = min(args.skip, len(values) // 2)
        k = min(5, max(1, (len(values) - skip) // 2))
        first, last = statistics.mean(values[skip:skip + k]), statistics.mean(values[-k:])
        trend = "up" if last > first else "down"
        print(f"{name:>26}: first {first:10.4f}  last {last:10.4f}  ({len(values)} points; {trend})")


if __name__ == "__main__":
    main()
