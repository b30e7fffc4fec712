"""SMOKE demo of the whole VB-Com pipeline in a few minutes on 2 CPU cores (`make demo`).

1. trains a vision and a blind policy briefly (train.main, 25 PPO iterations on 64 robots, about a minute each);
2. composes them into VB-Com and exports the composite as one TorchScript file;
3. evaluates VB-Com, Vision and Blind on gap / hurdle / obstacle at noise levels 0 % and 100 %
   (forward shifting), plus a late-obstacle run;
4. writes tables, results and figures into runs/demo/.
The policies are essentially untrained: every number is a smoke test of the machinery, NOT the paper's.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent
BANNER = ("SMOKE run: policies trained for only a few iterations (untrained); these numbers test the "
          "pipeline and are not the paper's results.")


def train_policy(kind: str, out: Path, iterations: int, num_envs: int, seed: int) -> Path:
    import train

    # update_threads=1: the demo's update must not collapse when other work shares the 2 cores (issue 8
    # measured 18.6 s per iteration with every core requested under load, 3.7 s with one thread)
    return train.main(["--robot", "g1", "--policy", kind, "--num-envs", str(num_envs),
                       "--max-iterations", str(iterations), "--seed", str(seed), "--run-dir", str(out / kind),
                       "--set", "train.save_interval=1000", "--set", "train.update_threads=1",
                       "--full-log-every", str(iterations)])


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description="VB-Com smoke demo")
    p.add_argument("--out", default=str(REPO / "runs" / "demo"))
    p.add_argument("--iterations", type=int, default=25, help="PPO iterations per policy")
    p.add_argument("--num-envs", type=int, default=64, help="robots while training")
    p.add_argument("--episodes", type=int, default=4, help="episodes per evaluation setting")
    p.add_argument("--episode-s", type=float, default=3.0, help="evaluation episode length, s")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    print(f"[demo] {BANNER}", flush=True)

    ckpt = {kind: train_policy(kind, out / "train", args.iterations, args.num_envs, args.seed + i)
            for i, kind in enumerate(("vision", "blind"))}
    print(f"[demo] trained in {time.time() - start:.0f} s: {ckpt}", flush=True)

    import play
    from vbcom import plots

    common = ["--vision", str(ckpt["vision"]), "--blind", str(ckpt["blind"]), "--cfg", str(REPO / "cfg/eval/smoke.yaml"),
              "--episodes", str(args.episodes), "--max-episode-s", str(args.episode_s), "--seed", str(args.seed),
              "--title", "VB-Com demo (SMOKE)", "--note", BANNER]
    main_run = play.main(common + ["--methods", "vbcom,vision,blind", "--noise", "forward", "--levels", "0,1.0",
                                   "--terrains", "gap,hurdle,obstacle", "--repeats", "2", "--out", str(out),
                                   "--export", str(out / "vbcom_policy.pt")])
    late = play.main(common + ["--methods", "vbcom,vision", "--noise", "gaussian", "--levels", "0",
                               "--terrains", "flat", "--repeats", "1", "--late-obstacle", "25",
                               "--out", str(out / "late_obstacle"),
                               "--title", "Late obstacle, dropped 1 m ahead after 0.5 s (SMOKE)"])
    plots.set_note(BANNER)
    curves = plots.plot_training_curves({k: Path(v).parent for k, v in ckpt.items()},
                                        out / "figures" / "training_curves.png")
    (out / "README.txt").write_text(
        f"{BANNER}\n\nvision checkpoint: {ckpt['vision']}\nblind checkpoint: {ckpt['blind']}\n"
        f"table: table.md (Table I layout), results.json, results.csv, figures/*.png\n"
        f"late obstacle: late_obstacle/table.md\nexported composite: vbcom_policy.pt\n")
    print(f"[demo] done in {time.time() - start:.0f} s; outputs in {out}", flush=True)
    return {"checkpoints": ckpt, "main": main_run["paths"], "late": late["paths"], "curves": curves}


if __name__ == "__main__":
    main(sys.argv[1:])
