"""Several trainings on one machine at once: what each update-thread setting costs when the cores are shared.

  python bench/side_by_side.py [--copies 2] [--stagger 0] [--iterations 8] [--skip 3] [--robot g1]
      [--policy blind] [--terrain parkour] [--num-envs 512] [--resume checkpoints/g1/blind.pt]
      [--configs alone auto auto-0.05 1t 2t 1t-phys1] [--set KEY=VALUE ...]

Per configuration, `--copies` train.py processes start together or `--stagger` seconds apart (`alone`:
one, at the defaults) and train `--iterations` iterations each; their TensorBoard logs give every
iteration's collection and learning seconds and the update's thread count. Printed per configuration: the
threads the updates ran on after `--skip` iterations (auto spends iterations 1-3 on a warm-up and its
probes, and probes again when the return estimator's work changes), the median collection, update and
iteration seconds per process, the machine's samples/s (all copies together) and the share of CPU time
the hypervisor gave to other guests meanwhile (steal, /proc/stat: a virtual machine's figures move with
it from call to call). The configurations run one after the other in this one call, on the same
machine (nothing else should run). Not a test: prints figures.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

# --configs: (copies or None for --copies, train.py --set overrides)
CONFIGS = {
    "alone": (1, []),  # one training, today's defaults (auto, margin 0.25)
    "auto": (None, []),  # --copies trainings at today's defaults
    "auto-0.05": (None, ["train.update_threads_margin=0.05"]),  # auto's margin before it was 0.25
    "1t": (None, ["train.update_threads=1"]),
    "2t": (None, ["train.update_threads=2"]),
    "1t-phys1": (None, ["train.update_threads=1", "env.sim.num_threads=1"]),  # and 1 physics thread (default 2)
}


def scalars(run_dir: Path, *tags: str) -> list[list[float]]:
    """Each tag's values in step order, from one read of the run's event files."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    return [[e.value for e in sorted(events.Scalars(tag), key=lambda e: e.step)] for tag in tags]


def cpu_times() -> list[int] | None:
    """/proc/stat's machine-wide jiffies (user nice system idle iowait irq softirq steal ...), or None."""
    try:
        return [int(v) for v in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    except (OSError, ValueError, IndexError):
        return None


def steal_share(before, after) -> str:
    """The share of the machine's time the hypervisor gave to other guests in between (steal, field 8)."""
    if before is None or after is None or len(before) < 8:
        return "-"
    delta = [b - a for a, b in zip(before, after)]
    return f"{100.0 * delta[7] / max(1, sum(delta[:8])):.1f}"


def run_config(args, name: str, root: Path) -> list[dict]:
    """Start the configuration's trainings together, wait for all, read back their per-iteration figures."""
    copies, sets = CONFIGS[name]
    copies = copies or args.copies
    procs = []
    for k in range(copies):
        if k:
            time.sleep(args.stagger)
        run_dir = root / f"{name}_{k}"
        cmd = [sys.executable, str(REPO_ROOT / "train.py"), "--robot", args.robot, "--policy", args.policy,
               "--terrain", args.terrain, "--num-envs", str(args.num_envs), "--seed", str(k), "--device", "cpu",
               "--max-iterations", str(args.iterations), "--run-dir", str(run_dir),
               *(["--resume", args.resume] if args.resume else []),
               *[a for o in ["train.save_interval=100000", *sets, *args.overrides] for a in ("--set", o)]]
        log = open(root / f"{name}_{k}.log", "w")
        procs.append((subprocess.Popen(cmd, cwd=REPO_ROOT, stdout=log, stderr=subprocess.STDOUT), run_dir, log))
    out = []
    for proc, run_dir, log in procs:
        proc.wait()
        log.close()
        if proc.returncode:
            for other, *_ in procs:  # the others' folders go with the temporary directory
                other.kill()
            tail = (root / f"{run_dir.name}.log").read_text().strip().splitlines()[-1:]
            raise SystemExit(f"{name}: train.py exited {proc.returncode}: {tail}")
        # rsl-rl's Perf/total_fps: samples / (collection + learning)
        collect, learn, threads, fps = (values[args.skip:] for values in scalars(
            run_dir, "Perf/collection_time", "Perf/learning_time", "Perf/update_threads", "Perf/total_fps"))
        out.append({"collect": statistics.median(collect), "learn": statistics.median(learn),
                    "iteration": statistics.median(c + l for c, l in zip(collect, learn)),
                    "fps": statistics.median(fps), "threads": Counter(int(t) for t in threads)})
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--copies", type=int, default=2)
    p.add_argument("--iterations", type=int, default=8)
    p.add_argument("--skip", type=int, default=3, help="iterations left out of the medians (auto's probes)")
    p.add_argument("--robot", default="g1")
    p.add_argument("--policy", default="blind", choices=["vision", "blind", "noisy"])
    p.add_argument("--terrain", default="parkour")
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--stagger", type=float, default=0.0, help="seconds between the copies' starts (their "
                   "phases, and so what auto's probes see of each other, differ)")
    p.add_argument("--resume", default=None, help="checkpoint every copy starts from (fresh optimisers if slim)")
    p.add_argument("--configs", nargs="+", default=["alone", "auto-0.05", "auto", "1t"], choices=list(CONFIGS))
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args(argv)
    if args.copies < 1 or args.iterations <= args.skip or args.skip < 0:
        p.error(f"need --copies >= 1 and 0 <= --skip < --iterations (got {args.copies}, {args.skip}, "
                f"{args.iterations})")
    from vbcom.precision import cpu_model

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{cpu_model()}, {len(os.sched_getaffinity(0))} cores, load average {load:.2f} at start; {args.robot} "
          f"{args.policy} on {args.terrain}, {args.num_envs} envs per training"
          + (f", from {args.resume}" if args.resume else "")
          + (f", copies started {args.stagger:g} s apart" if args.stagger else "")
          + f"; medians of iterations {args.skip + 1}-{args.iterations} per process; configurations one after "
          "the other" + (f"; --set {' '.join(args.overrides)}" if args.overrides else ""), flush=True)
    print(f"{'config':>10} {'copies':>6} {'update threads':>16} {'collect s':>10} {'update s':>9} {'iteration s':>12} "
          f"{'machine samples/s':>17} {'steal %':>7}", flush=True)
    with tempfile.TemporaryDirectory(prefix="side_by_side_") as tmp:
        for name in args.configs:
            before = cpu_times()
            res = run_config(args, name, Path(tmp))
            steal = steal_share(before, cpu_times())
            threads = " ".join("/".join(f"{t}x{n}" for t, n in sorted(r["threads"].items())) for r in res)
            col = " ".join(f"{r['collect']:.2f}" for r in res)
            upd = " ".join(f"{r['learn']:.2f}" for r in res)
            it = " ".join(f"{r['iteration']:.2f}" for r in res)
            total = sum(r["fps"] for r in res)
            print(f"{name:>10} {len(res):>6} {threads:>16} {col:>10} {upd:>9} {it:>12} {total:>17,.0f} {steal:>7}",
                  flush=True)


if __name__ == "__main__":
    main()
