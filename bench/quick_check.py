"""The quick check that chooses which checkpoints to ship: four play.py runs, two at a time, one table.

  python bench/quick_check.py --vision RUN/model_N.pt [--blind B.pt] [--noisy N.pt]
      [--methods vbcom,vision] [--max-joint-speed 15.35] [--hold both|blind] [--period STEPS] [--alpha A]
      [--confirm STEPS] [--return-margin M] [--backoff F]
      [--jobs 2] [--out /tmp/qc/NAME]

Runs `play.py --cfg cfg/eval/quick_check.yaml` (TL 1) and `cfg/eval/quick_check_level0.yaml` (TL 0), each
with `--seed 0` and `--seed 1` (two course sets), one MuJoCo thread each, `--jobs` at once, then prints per
method the goals completed (%) at 0 % noise, 100 % forward and 100 % floating noise of each run, and their
mean over the 12 figures: the number docs/training_log.md and the model cards quote as "the quick check
mean". A vision or blind path left out is the shipped G1 file (checkpoints/g1/). The guard is fixed
(default 15.35 rad/s) so that candidates from runs/, which carry no calibrated one, compare on one guard.
A run whose results.csv already exists under --out is read, not re-run (--rerun to force): a stopped
check resumes. --hold, --period, --alpha, --confirm, --return-margin and --backoff pass VB-Com's switching
rule on to play.py (left out: the rule play.py reads from the checkpoints, the paper's), so a rule variant
is checked on the same courses.
Not a test: prints figures.
"""
from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
SHIPPED = REPO_ROOT / "checkpoints" / "g1"  # the G1 files play.py loads when given no path
RUNS = [("TL 1 s0", "quick_check.yaml", 0), ("TL 0 s0", "quick_check_level0.yaml", 0),
        ("TL 1 s1", "quick_check.yaml", 1), ("TL 0 s1", "quick_check_level0.yaml", 1)]
RULE_OPTIONS = ("hold", "period", "alpha", "confirm", "return_margin", "backoff")  # play.py's, passed through

# the three figures of a run: (label, noise, level); level 0 is the clean map whatever the noise type
FIGURES = [("0 %", None, 0.0), ("100 % forward", "forward", 1.0), ("100 % floating", "floating", 1.0)]


def _flag(option: str) -> str:
    """play.py's flag of a RULE_OPTIONS name: return_margin -> --return-margin."""
    return "--" + option.replace("_", "-")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--vision", help="vision checkpoint (default: checkpoints/g1/vision.pt)")
    p.add_argument("--blind", help="blind checkpoint (default: checkpoints/g1/blind.pt)")
    p.add_argument("--noisy", help="Noisy Perceptive checkpoint (needed for --methods noisy)")
    p.add_argument("--methods", default="vbcom,vision", help="comma list for play.py --methods (vbcom,vision)")
    p.add_argument("--max-joint-speed", type=float, default=15.35, help="VB-Com's guard, rad/s (15.35)")
    p.add_argument("--hold", choices=["both", "blind"], help="play.py --hold: which VB-Com switches hold for T")
    p.add_argument("--period", type=int, metavar="STEPS", help="play.py --period: steps a VB-Com switch holds")
    p.add_argument("--alpha", type=float, help="play.py --alpha: VB-Com's threshold G_th = mean G_b - alpha")
    p.add_argument("--confirm", type=int, metavar="STEPS", help="play.py --confirm: steps in a row a VB-Com switch "
                   "must be wanted")
    p.add_argument("--return-margin", type=float, metavar="M", help="play.py --return-margin: from blind, VB-Com "
                   "goes back to vision only if smoothed G_v > G_b + M")
    p.add_argument("--backoff", type=float, metavar="F", help="play.py --backoff: the k-th VB-Com switch to blind "
                   "of an episode holds period * F**k steps")
    p.add_argument("--jobs", type=int, default=2, help="play.py runs at once, one core each (2)")
    p.add_argument("--out", type=Path, default=Path("/tmp/qc/check"), help="folder of the four runs")
    p.add_argument("--rerun", action="store_true", help="re-run runs whose results.csv exists")
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error(f"--jobs {args.jobs}: must be >= 1")
    methods = args.methods.split(",")
    # --period is also the alternating control's phase; the other rule options are VB-Com's alone
    rule = [_flag(name) for name in RULE_OPTIONS if getattr(args, name) is not None
            and not (name == "period" and "alternating" in methods)]
    if rule and "vbcom" not in methods:
        p.error(f"{', '.join(rule)} set VB-Com's switching rule, but --methods {args.methods} has no vbcom; "
                "add vbcom to --methods or drop them")
    # the values are checked as play.py checks them, before four runs start
    sys.path.insert(0, str(REPO_ROOT))
    from play import _rule

    try:
        _rule(argparse.Namespace(no_threshold=False, max_joint_speed=args.max_joint_speed,
                                 **{name: getattr(args, name) for name in RULE_OPTIONS}))
    except ValueError as err:
        p.error(str(err))
    return args


def play_command(args: argparse.Namespace, cfg: str, seed: int, out: Path) -> list[str]:
    cmd = [sys.executable, str(REPO_ROOT / "play.py"), "--cfg", str(REPO_ROOT / "cfg" / "eval" / cfg),
           "--seed", str(seed), "--methods", args.methods, "--threads", "1", "--no-progress", "--out", str(out)]
    # play.py takes the shipped files only when no path at all is given, so the left-out one is named here
    cmd += ["--vision", args.vision or str(SHIPPED / "vision.pt"), "--blind", args.blind or str(SHIPPED / "blind.pt")]
    if args.noisy:
        cmd += ["--noisy", args.noisy]
    if "vbcom" in args.methods.split(","):
        cmd += ["--max-joint-speed", str(args.max_joint_speed)]
    for name in RULE_OPTIONS:
        if getattr(args, name) is not None:
            cmd += [_flag(name), str(getattr(args, name))]
    return cmd


def run_one(args: argparse.Namespace, label: str, cfg: str, seed: int) -> Path:
    out = args.out / label.replace(" ", "_")
    if (out / "results.csv").exists() and not args.rerun:
        return out
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "play.log", "w") as log:
        rc = subprocess.call(play_command(args, cfg, seed, out), stdout=log, stderr=subprocess.STDOUT)
    if rc != 0:
        raise SystemExit(f"quick check: play.py for {label} exited {rc}; see {out / 'play.log'}")
    return out


def figures(results_csv: Path) -> dict[str, list[float]]:
    """method -> the run's three goal figures (%), each the mean over its rows (terrains x repeats)."""
    with open(results_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    out: dict[str, list[float]] = {}
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == method]
        if all(r["noise"] == "none" for r in mine):  # Blind: no map to disturb, one figure for every column
            blind = sum(float(r["goals_completed"]) for r in mine) / len(mine)
            out[method] = [blind] * len(FIGURES)
            continue
        values = []
        for _, noise, level in FIGURES:
            # every noise type's level-0 batch sees the same clean map: the clean figure is the first type's
            noise = noise or mine[0]["noise"]
            picked = [float(r["goals_completed"]) for r in mine
                      if r["noise"] == noise and abs(float(r["level"]) - level) < 1e-9]
            if not picked:
                raise SystemExit(f"quick check: {results_csv} has no {method} rows at {noise} noise, level {level}")
            values.append(sum(picked) / len(picked))
        out[method] = values
    return out


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    rule = "".join(f", {name} {getattr(args, name)}" for name in RULE_OPTIONS if getattr(args, name) is not None)
    print(f"quick check -> {args.out} (vision {args.vision or 'shipped'}, blind {args.blind or 'shipped'}, "
          f"methods {args.methods}{rule}, {args.jobs} at once)", flush=True)
    with ThreadPoolExecutor(args.jobs) as pool:
        outs = list(pool.map(lambda r: run_one(args, *r), RUNS))
    per_run = [figures(out / "results.csv") for out in outs]
    print("\ngoals completed (%) at " + " / ".join(f[0] for f in FIGURES))
    print("| method | " + " | ".join(r[0] for r in RUNS) + " | mean |")
    print("|---|" + "---|" * (len(RUNS) + 1))
    for method in per_run[0]:
        cells = [" / ".join(f"{v:.2f}" for v in run[method]) for run in per_run]
        mean = sum(sum(run[method]) for run in per_run) / (len(FIGURES) * len(per_run))
        print(f"| {method} | " + " | ".join(cells) + f" | {mean:.2f} |")


if __name__ == "__main__":
    main()
