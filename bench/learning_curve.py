"""Learning curve: train one configuration for a wall-clock budget; CSV + PNG of what the policy learned.

  python bench/learning_curve.py [--robot g1] [--policy blind] [--terrain flat|parkour] [--num-envs 512]
      [--minutes 60] [--threads 2] [--update-threads 1] [--precision bf16|float32] [--seed 1]
      [--out runs/curves/NAME] [--set key=value ...] [--checkpoint]

Trains through the real path (train.py's composition, VBComRunner.learn one iteration at a time) until
`--minutes` of wall-clock time have passed, and after every iteration records, over the episodes that
ended in it: mean episode length (s), goals reached (% of the course), success rate (% of episodes that
completed the course), and the robots' mean terrain level (curriculum row, 0 .. num_rows - 1), against
wall-clock minutes and samples (env steps). Writes <out>/curve.csv (a commented header with the machine:
CPU model, cores, torch/physics threads, precision, the configuration) and <out>/curve.png (each metric
against minutes, left, and samples, right). Timings depend on the machine and on what else runs on it:
the header says which. Not a test: prints and writes figures.
"""
from __future__ import annotations

import argparse
import csv
import os
import platform
import sys
import time
from pathlib import Path

import torch

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from vbcom.config import compose, experiment_from_dict  # noqa: E402
from vbcom.runner import VBComRunner  # noqa: E402
from vbcom.precision import cpu_model  # noqa: E402

COLUMNS = ["iteration", "minutes", "samples", "episodes", "episode_length_s", "goals_reached_pct",
           "success_pct", "terrain_level", "reward_clipped_pct", "action_std"]
PLOTTED = {"episode_length_s": "mean episode length (s)", "goals_reached_pct": "goals reached (%)",
           "terrain_level": "terrain level (row)", "success_pct": "success rate (%)"}


class EpisodeTap:
    """Wraps env.step to keep the metrics of the episodes that end, and the reward-clip share."""

    def __init__(self, env):
        self.env, self._step = env, env.step
        env.step = self.step
        self.clear()

    def clear(self) -> None:
        self.lengths, self.goals, self.success, self.clipped = [], [], [], []

    def step(self, actions):
        obs, rew, dones, extras = self._step(actions)
        ep = extras.get("episode_metrics")
        if ep is not None:
            self.lengths.append(ep["episode_steps"].float() * self.env.dt)
            self.goals.append(ep["goals_fraction"].float())
            self.success.append(ep["success"].float())
        share = extras.get("log", {}).get("Parkour/reward_clipped_share")
        if share is not None:
            self.clipped.append(float(share))
        return obs, rew, dones, extras

    def row(self) -> dict:
        """Means over the episodes since the last clear (NaN when none ended)."""
        cat = lambda xs: torch.cat(xs) if xs else torch.full((1,), float("nan"))  # noqa: E731
        n = sum(len(x) for x in self.lengths)
        return {"episodes": n, "episode_length_s": float(cat(self.lengths).mean()),
                "goals_reached_pct": 100 * float(cat(self.goals).mean()),
                "success_pct": 100 * float(cat(self.success).mean()),
                "reward_clipped_pct": 100 * (sum(self.clipped) / len(self.clipped) if self.clipped else float("nan"))}


def plot(rows: list[dict], title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(PLOTTED), 2, figsize=(10, 2.3 * len(PLOTTED)), sharex="col")
    for r, (key, label) in enumerate(PLOTTED.items()):
        for c, x in enumerate(("minutes", "samples")):
            ax = axes[r, c]
            ax.plot([row[x] for row in rows], [row[key] for row in rows], lw=1.2)
            ax.set_ylabel(label if c == 0 else "")
            ax.grid(alpha=0.3)
            if r == len(PLOTTED) - 1:
                ax.set_xlabel("wall-clock minutes" if x == "minutes" else "samples (env steps)")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="g1")
    p.add_argument("--policy", default="blind", choices=["vision", "blind", "noisy"])
    p.add_argument("--terrain", default="flat", help="cfg/terrain/<name>.yaml (flat, parkour)")
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--minutes", type=float, default=60.0, help="wall-clock budget of the training")
    p.add_argument("--threads", type=int, default=2, help="MuJoCo physics threads (env.sim.num_threads)")
    p.add_argument("--update-threads", type=int, default=1, help="torch threads of the PPO update")
    p.add_argument("--precision", default="bf16", choices=["float32", "bf16"])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", default=None, help="output folder (default runs/curves/<robot>_<policy>_<terrain>)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--checkpoint", action="store_true", help="also save the final model to <out>/model.pt")
    args = p.parse_args(argv)
    if args.minutes <= 0 or args.num_envs < 1:
        p.error(f"--minutes must be > 0 and --num-envs >= 1, got {args.minutes} and {args.num_envs}")
    out = Path(args.out or REPO_ROOT / "runs" / "curves" / f"{args.robot}_{args.policy}_{args.terrain}")
    out.mkdir(parents=True, exist_ok=True)
    from envs.parkour_env import ParkourEnv

    overrides = [f"train.precision={args.precision}", f"env.sim.num_threads={args.threads}",
                 f"train.update_threads={args.update_threads}", *args.overrides]
    resolved = compose(args.robot, args.policy, args.terrain, run={"num_envs": args.num_envs, "seed": args.seed},
                       overrides=overrides)
    exp = experiment_from_dict(resolved)
    torch.manual_seed(args.seed)
    env = ParkourEnv(exp.env, exp.robot, args.num_envs, device="cpu", seed=args.seed)
    runner = VBComRunner(env, resolved, log_dir=None, device="cpu")
    tap = EpisodeTap(env)
    steps = exp.train.num_steps_per_env
    header = [f"machine: {cpu_model()}, {os.cpu_count()} logical cores ({platform.node()})",
              f"threads: physics {args.threads}, torch collection {exp.env.torch_threads}, update "
              f"{args.update_threads}; precision {args.precision}; torch {torch.__version__}",
              f"config: {args.robot} {args.policy} {args.terrain}, {args.num_envs} envs x {steps} steps, seed "
              f"{args.seed}" + (f"; --set {' '.join(args.overrides)}" if args.overrides else "")]
    rows: list[dict] = []
    budget = 60.0 * args.minutes
    start = time.perf_counter()
    iteration = 0
    while time.perf_counter() - start < budget:
        tap.clear()
        runner.learn(1, init_at_random_ep_len=iteration == 0)
        iteration += 1
        row = {"iteration": iteration, "minutes": (time.perf_counter() - start) / 60.0,
               "samples": iteration * steps * args.num_envs, **tap.row(),
               "terrain_level": float(env.terrain_rows.float().mean()),
               "action_std": float(runner.alg.get_policy().output_std.mean())}
        rows.append(row)
        print(f"it {iteration:4d}  {row['minutes']:6.1f} min  len {row['episode_length_s']:5.2f} s  goals "
              f"{row['goals_reached_pct']:5.1f} %  success {row['success_pct']:5.1f} %  level "
              f"{row['terrain_level']:4.2f}  clipped {row['reward_clipped_pct']:5.1f} %  std {row['action_std']:.3f}",
              flush=True)
        with open(out / "curve.csv", "w", newline="") as f:  # rewritten each iteration: a crash keeps the curve
            f.writelines(f"# {line}\n" for line in header)
            writer = csv.DictWriter(f, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows({k: (f"{v:.5g}" if isinstance(v, float) else v) for k, v in r.items()} for r in rows)
    plot(rows, "\n".join(header), out / "curve.png")
    if args.checkpoint:
        runner.save(out / "model.pt")
    print(f"wrote {out / 'curve.csv'} and {out / 'curve.png'}")
    return rows


if __name__ == "__main__":
    main()
