"""Evaluation protocol wall time, one batch per setting against terrains x repeats per batch, side by side.

  python bench/eval_throughput.py [--vision checkpoints/g1/vision.pt] [--methods vision] [--noise forward]
      [--levels 0] [--terrains gap,hurdle,obstacle] [--repeats 3] [--episodes 10] [--max-episode-s 4]
      [--terrain-level 0] [--threads 1] [--rounds 2]

Runs `vbcom.evaluation.runner.evaluate` on the same checkpoints and protocol in both layouts
(EvalCfg.batch "setting" and "terrains_repeats"), alternating them `--rounds` times, and prints the
median seconds of each, the settings per second and the ratio. Both layouts run the same number of
episodes of the same length: the difference is the per-step cost (observations, rewards, policy inference,
Python) paid once per batch instead of once per setting, against physics that scales with the robots.
Not a test: prints figures, with the CPU model in the header (figures compare only within one run).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads (vbcom/update_threads.py)
REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--vision", default=str(REPO_ROOT / "checkpoints" / "g1" / "vision.pt"))
    p.add_argument("--blind", default=str(REPO_ROOT / "checkpoints" / "g1" / "blind.pt"))
    p.add_argument("--methods", default="vision")
    p.add_argument("--noise", default="forward")
    p.add_argument("--levels", default="0")
    p.add_argument("--terrains", default="gap,hurdle,obstacle")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--max-episode-s", type=float, default=4.0)
    p.add_argument("--terrain-level", type=float, default=0.0)
    p.add_argument("--threads", type=int, default=1, help="physics threads of the evaluation env")
    p.add_argument("--rounds", type=int, default=2)
    args = p.parse_args(argv)

    import torch

    import play
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation.protocol import EvalCfg
    from vbcom.evaluation.runner import batch_size, evaluate
    from vbcom.precision import cpu_model

    torch.set_num_threads(1)
    shared = {"vision": load_policy(args.vision), "blind": load_policy(args.blind)}
    base = dict(methods=args.methods.split(","), noises=args.noise.split(","),
                levels=[float(x) for x in args.levels.split(",")], terrains=args.terrains.split(","),
                repeats=args.repeats, episodes=args.episodes, max_episode_s=args.max_episode_s,
                terrain_level=args.terrain_level, physics_threads=args.threads)
    layouts = {name: EvalCfg(batch=name, **base) for name in ("setting", "terrains_repeats")}
    specs = play.method_specs(layouts["setting"], argparse.Namespace(variant=[], alpha=None, no_threshold=False,
                                                                     max_joint_speed=None))
    print(f"# eval throughput: {cpu_model()}, {os.cpu_count()} logical cores; torch {torch.__version__}; "
          f"physics threads {args.threads}")
    print(f"# protocol: methods {base['methods']}, noise {base['noises']} x levels {base['levels']}, terrains "
          f"{base['terrains']} x {args.repeats} repeats x {args.episodes} episodes of {args.max_episode_s:g} s, "
          f"TL {args.terrain_level:g}")
    envs, times, settings = {}, {name: [] for name in layouts}, 0
    for name, cfg in layouts.items():
        make_env, _ = play._env_factory(shared, specs, cfg, batch_size(cfg))
        envs[name] = make_env()
    for _ in range(args.rounds):
        for name, cfg in layouts.items():
            start = time.perf_counter()
            results = evaluate(cfg, specs, shared, lambda n=name: envs[n], progress=False)
            times[name].append(time.perf_counter() - start)
            settings = len(results)
    med = {name: statistics.median(t) for name, t in times.items()}
    print(f"{'layout':<18} {'robots/batch':>12} {'seconds':>9} {'settings/s':>11}")
    for name, cfg in layouts.items():
        print(f"{name:<18} {batch_size(cfg):>12} {med[name]:>9.2f} {settings / med[name]:>11.2f}")
    print(f"speed-up of terrains_repeats over setting: {med['setting'] / med['terrains_repeats']:.2f}x "
          f"({settings} settings, median of {args.rounds} rounds)")


if __name__ == "__main__":
    main()
