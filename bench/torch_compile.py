"""Does torch.compile pay on this CPU? The rollout's inference pass and the PPO update, eager vs compiled.

  python bench/torch_compile.py [--robot g1] [--policy vision] [--num-envs 256] [--iterations 6] [--warmup 2]

Issue 10 asked whether compiling the networks is worth it on a CPU. One runner (bench/train_throughput.py's
build, today's defaults, update on 1 thread) runs full iterations whose networks alternate between eager and
compiled: vbcom.networks.mlp_fp32_head (every MLP of actor, critic and estimators in the update) and the
actor's terrain encoder and velocity estimator go through `torch.compile` (inductor, a C++ compiler at run
time), sharing the parameters, so the two modes take turns on the same weights and the same busy or idle
machine. The library does not compile (README, Performance: the gain did not hold up); this bench patches
the module for its own process only. Printed: the inference pass of one rollout (velocity estimate, action
mean, value: what VBComPPO.act computes besides sampling, at the run's precision), the PPO update, and the
first compile's time. Medians after `--warmup` iterations (the compiled mode recompiles in its first ones).
Not a test: prints figures.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))
sys.path.insert(0, str(REPO_ROOT / "bench"))

from vbcom.update_threads import prefer_passive_openmp  # noqa: E402

OPENMP = prefer_passive_openmp("bench/torch_compile.py")
import torch  # noqa: E402

import vbcom.networks as networks  # noqa: E402
from train_throughput import build, one_iteration  # noqa: E402
from vbcom.precision import cpu_model  # noqa: E402

SUBMODULES = ("terrain_encoder", "velocity_estimator")


class Modes:
    """Swap the actor's submodules and the float32-head MLP function between eager and compiled forms."""

    def __init__(self, alg):
        self.core = alg.actor.core
        self.eager = {name: getattr(self.core, name) for name in SUBMODULES}
        self.compiled = {name: torch.compile(module) for name, module in self.eager.items()}
        self.eager_head = networks.mlp_fp32_head
        self.compiled_head = torch.compile(self.eager_head)

    def use(self, compiled: bool) -> None:
        networks.mlp_fp32_head = self.compiled_head if compiled else self.eager_head
        for name, module in (self.compiled if compiled else self.eager).items():
            setattr(self.core, name, module)


def inference_pass(alg, obs, autocast) -> None:
    """VBComPPO.act's arithmetic without sampling or storage: velocity estimate, action mean, value."""
    core = alg.actor.core
    with torch.inference_mode(), autocast():
        velocity = core.velocity_estimator(obs["proprio_history"])
        networks.mlp_fp32_head(core.mlp, core.latent_with_velocity(obs["proprio"], velocity,
                                                                    networks.heightmap_or_empty(obs)))
        alg.critic(obs)


def time_inference(alg, obs, autocast, steps: int) -> float:
    t0 = time.perf_counter()
    for _ in range(steps):
        inference_pass(alg, obs, autocast)
    return time.perf_counter() - t0


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="g1")
    p.add_argument("--policy", default="vision", choices=["vision", "blind", "noisy"])
    p.add_argument("--terrain", default="parkour")
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--steps", type=int, default=24)
    p.add_argument("--threads", type=int, default=1, help="physics threads")
    p.add_argument("--iterations", type=int, default=6)
    p.add_argument("--warmup", type=int, default=2)
    args = p.parse_args(argv)
    args.overrides, args.device = ["train.update_threads=1"], "cpu"

    env, runner = build(args, "default")
    alg = runner.alg
    alg.train_mode()
    modes = Modes(alg)
    precision = runner.precision[0]

    def autocast():
        return torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16")

    obs = env.get_observations()
    modes.use(True)
    t0 = time.perf_counter()
    inference_pass(alg, obs, autocast)
    first_compile = time.perf_counter() - t0
    times = {mode: {"inference": [], "update": [], "iteration": []} for mode in ("eager", "compiled")}
    for i in range(args.warmup + args.iterations):
        for mode in ("eager", "compiled"):  # interleaved: a busy machine slows both alike
            modes.use(mode == "compiled")
            infer = time_inference(alg, obs, autocast, args.steps)
            obs, collect, update = one_iteration(runner, obs)
            if i >= args.warmup:
                for key, value in (("inference", infer), ("update", update), ("iteration", collect + update)):
                    times[mode][key].append(value)
    modes.use(False)
    env.close()

    print(f"{cpu_model()}; {args.robot} {args.policy} on {args.terrain}: {args.num_envs} envs x {args.steps} steps, "
          f"precision {precision}, update on 1 thread, {OPENMP}; modes interleaved, median of {args.iterations} "
          f"after {args.warmup} warm-up iterations; first compile of the inference pass {first_compile:.1f} s")
    print(f"{'mode':>9} {'inference s/rollout':>19} {'vs eager':>8} {'update s':>8} {'vs eager':>8} "
          f"{'iteration s':>11} {'vs eager':>8}")
    med = {m: {k: statistics.median(v) for k, v in t.items()} for m, t in times.items()}
    for mode, m in med.items():
        print(f"{mode:>9} {m['inference']:>19.3f} {med['eager']['inference'] / m['inference']:>7.2f}x "
              f"{m['update']:>8.3f} {med['eager']['update'] / m['update']:>7.2f}x "
              f"{m['iteration']:>11.3f} {med['eager']['iteration'] / m['iteration']:>7.2f}x")


if __name__ == "__main__":
    main()
