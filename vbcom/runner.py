"""On-policy runner for VB-Com: rsl-rl's loop with VBComPPO, self-describing checkpoints and torch.distributed.

Differences from rsl-rl's OnPolicyRunner:
- built from the resolved experiment dict (vbcom.config), which every checkpoint carries;
- checkpoints (vbcom.checkpoint) add the return estimator, the estimators' optimisers, the
  configuration and the observation sizes; `iter` counts completed iterations, so a resumed run
  continues at the next index (rsl-rl stores the index of the last one and would repeat it);
- resume checks robot, policy type and observation sizes against the configuration;
- multi-process training on CPU (gloo) as well as CUDA (nccl).
Logged to TensorBoard by rsl-rl's Logger: Train/mean_reward, Train/mean_episode_length, the env's
extras["log"] entries (Parkour/terrain_level, Parkour/goals_reached, Parkour/collision_ratio, ...), Loss/velocity_estimator,
Loss/return_estimator, the PPO losses, the KL the adaptive schedule measured (Loss/kl_mean, Loss/kl_max;
vbcom.ppo) and Perf/collection_time, Perf/learning_time, Perf/update_threads
(and auto's probe times, Perf/update_time_<n>_threads; vbcom.update_threads).
"""
from __future__ import annotations

import collections
import contextlib
import dataclasses
import datetime
import io
import statistics
from pathlib import Path

import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner

from robots.configclass import from_dict, to_dict
from vbcom.blind_init import FOLD_KEY, flat_heightmap_value, fold_into_blind
from vbcom.checkpoint import (FOLDED, UNFOLDED, check_compatible, check_init_source, has_optimizers, load_checkpoint,
                              make_meta, save_checkpoint)
from vbcom.config import PolicyCfg, TrainCfg
from vbcom.distributed import init_distributed
from vbcom.networks import ObsDims
from vbcom.precision import resolve_precision
from vbcom.source_weights import blob_id
from vbcom.vision_init import unfold_into_vision


def rsl_rl_cfg(train: TrainCfg, policy: PolicyCfg, device: str = "cpu") -> dict:
    """The dict rsl-rl's runner and Logger read, with VBComPPO's constructor arguments."""
    est = train.estimators
    algorithm = dict(to_dict(train.algorithm))
    algorithm.update(
        class_name="vbcom.ppo:VBComPPO",
        use_mixed_precision=resolve_precision(train.precision, device)[0] == "bf16",
        return_target=est.return_target,
        switch_period=est.switch_period,
        return_lambda=est.lam,
        beyond_rollout=est.beyond_rollout,
        velocity_learning_rate=est.velocity_learning_rate,
        return_learning_rate=est.return_learning_rate,
        estimator_max_grad_norm=est.max_grad_norm,
        estimator_epochs=est.num_learning_epochs,
        update_threads=train.update_threads,
        update_threads_probe_every=train.update_threads_probe_every,
        update_threads_margin=train.update_threads_margin,
    )
    return {
        "num_steps_per_env": train.num_steps_per_env,
        "save_interval": train.save_interval,
        "check_for_nan": train.check_for_nan,
        "logger": train.logger,
        "obs_groups": {"actor": ["proprio", "proprio_history", "heightmap"], "critic": ["critic"]},
        "algorithm": algorithm,
        "vbcom": {"policy": policy, "symmetry": train.symmetry, "handover": train.handover},
    }


ETA_WINDOW = 10  # iterations whose median time gives the console's ETA


def eta_seconds(recent_times, remaining: int) -> float:
    """Seconds left: the median of the recent iteration times x the iterations left. A median, not rsl-rl's
    running mean, so one long iteration (a run paused with SIGSTOP for a benchmark) does not inflate it."""
    return statistics.median(recent_times) * remaining if recent_times else 0.0


class VBComRunner(OnPolicyRunner):
    """See module docstring. `resolved` is the experiment dict (sections run, train, policy, and env/robot)."""

    def __init__(self, env: VecEnv, resolved: dict, log_dir: str | Path | None = None, device: str = "cpu",
                 verbose: bool = False, full_log_every: int = 50) -> None:
        if full_log_every < 1:
            raise ValueError(f"full_log_every must be >= 1, got {full_log_every}")
        self.verbose, self.full_log_every = verbose, full_log_every
        self.resolved = resolved
        self.train_cfg = from_dict(TrainCfg, resolved["train"], "configuration: train")
        self.policy_cfg = from_dict(PolicyCfg, resolved["policy"], "configuration: policy")
        self._in_learn = False
        # (float32 | bf16, why): what `precision` (auto by default) resolved to on this machine
        self.precision = resolve_precision(self.train_cfg.precision, device)
        super().__init__(env, self._rsl_rl_cfg(device), str(log_dir) if log_dir is not None else None, device)
        self.obs_dims = ObsDims.from_obs(self.env.get_observations(), self.env.num_actions)
        if not self.policy_cfg.uses_heightmap:  # a blind actor never reads one the env may compute for others
            self.obs_dims = dataclasses.replace(self.obs_dims, heightmap=0)  # (a handover partner, vbcom.handover)
        self.meta = make_meta(resolved["run"]["robot"], self.policy_cfg.type, self.obs_dims)
        self._full_log = self.logger.log
        self.logger.log = self._log
        self._iter_times: collections.deque = collections.deque(maxlen=ETA_WINDOW)

    def _log(self, *, it: int, start_it: int, total_it: int, **kw) -> None:
        """rsl-rl's Logger writes TensorBoard as before; the console gets one compact line per iteration
        and rsl-rl's full block only every `full_log_every` iterations, the last one, or with `verbose`."""
        lg = self.logger
        goals, level, v_max = (self._logged(lg.ep_extras, k) for k in ("goals_reached", "terrain_level",
                                                                        "command_lin_vel_max"))
        done = it + 1
        full = self.verbose or done % self.full_log_every == 0 or done == total_it
        block = io.StringIO()
        with contextlib.redirect_stdout(block):
            self._full_log(it=it, start_it=start_it, total_it=total_it, **kw)
        if lg.writer is None:  # not the main process: rsl-rl prints nothing either
            return
        self._log_update_threads(it)
        self._iter_times.append(kw["collect_time"] + kw["learn_time"])  # every iteration, full block or not
        if done % self.train_cfg.save_interval == 0 and self._saved_at != done:
            self._saved_at = done
            path = Path(lg.log_dir) / f"model_{done}.pt"
            self._write_checkpoint(path, done, self._infos())
            lg.save_model(str(path), done)
        if full:
            print(block.getvalue(), end="", flush=True)
            return
        eta = eta_seconds(self._iter_times, total_it - done)
        fields = [f"it {done}/{total_it}"]
        if len(lg.rewbuffer):
            fields += [f"reward {statistics.mean(lg.rewbuffer):.2f}", f"ep len {statistics.mean(lg.lenbuffer):.0f}"]
        if level:
            fields.append(f"terrain {statistics.mean(level):.2f}")
        if goals:
            fields.append(f"goals {100 * statistics.mean(goals):.0f} %")
        if v_max:  # the speed-command curriculum's top command
            fields.append(f"v_c <= {v_max[-1]:.2f}")
        fields += [f"{kw['collect_time'] + kw['learn_time']:.1f} s/it", f"ETA {datetime.timedelta(seconds=int(eta))}"]
        print("  ".join(fields), flush=True)

    @staticmethod
    def _logged(ep_extras: list[dict], suffix: str) -> list[float]:
        """The iteration's values of the env log key ending in `suffix` (one per logged env step)."""
        return [float(torch.as_tensor(ep[k], dtype=torch.float32).mean()) for ep in ep_extras for k in ep
                if k.endswith(suffix)]

    def _log_update_threads(self, it: int) -> None:
        """Perf/update_threads every iteration, each probe's seconds per update (Perf/update_time_<n>_threads),
        and a console line when auto's choice is made or changes."""
        chooser = self.alg.thread_chooser
        if chooser.ran_on is not None:
            self.logger.writer.add_scalar("Perf/update_threads", chooser.ran_on, it)
        probe = chooser.take_probe()
        if probe is None:
            return
        for threads, seconds in probe.times.items():
            self.logger.writer.add_scalar(f"Perf/update_time_{threads}_threads", seconds, it)
        if probe.changed:
            print(f"{probe.describe()} after iteration {it + 1}", flush=True)

    def _configure_multi_gpu(self) -> None:
        """Replace rsl-rl's CUDA-only set-up: gloo on CPU, nccl on CUDA, one env batch per process."""
        info = init_distributed(self.device)
        self.gpu_world_size = info.world_size
        self.gpu_global_rank = info.global_rank
        self.gpu_local_rank = info.local_rank
        self.is_distributed = info.is_distributed
        self.cfg["multi_gpu"] = (
            {"global_rank": info.global_rank, "local_rank": info.local_rank, "world_size": info.world_size}
            if info.is_distributed else None
        )

    @property
    def iterations_done(self) -> int:
        # inside learn() rsl-rl holds the index of the iteration just finished; outside, the next index
        return self.current_learning_iteration + (1 if self._in_learn else 0)

    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False) -> None:
        if num_learning_iterations < 1:
            raise ValueError(f"num_learning_iterations must be >= 1, got {num_learning_iterations}")
        self._in_learn = True
        self._final_iteration = self.current_learning_iteration + num_learning_iterations
        self._saved_at = None
        try:
            super().learn(num_learning_iterations, init_at_random_ep_len)
        finally:
            self._in_learn = False
            # TensorBoard's writer flushes every 2 minutes: the last iterations' scalars (and those our
            # hooks add after rsl-rl's log) must be on disk when learn() returns, whatever its length
            writer = getattr(self.logger, "writer", None)
            if writer is not None and hasattr(writer, "flush"):
                writer.flush()
        self.current_learning_iteration += 1  # now the index of the next iteration to run

    def save(self, path: str | Path, infos: dict | None = None) -> None:
        """Inside learn(), files are named by completed iterations (model_25.pt holds 25 iterations) and
        written every `save_interval` completed iterations (from `_log`) plus once at the end, never
        model_0.pt; rsl-rl names them by the index of the last iteration and saves at index 0.
        Outside learn(), `path` is used as given."""
        path = Path(path)
        if self._in_learn:
            done = self.iterations_done
            if done != self._final_iteration or self._saved_at == done:
                return  # rsl-rl's own interval save (index-based), or the end already saved
            path = path.with_name(f"model_{done}.pt")
            self._saved_at = done
        self._write_checkpoint(path, self.iterations_done, self._infos(infos))
        self.logger.save_model(str(path), self.iterations_done)

    def _rsl_rl_cfg(self, device: str) -> dict:
        """The dict handed to rsl-rl's runner (a subclass may name another algorithm)."""
        cfg = rsl_rl_cfg(self.train_cfg, self.policy_cfg, device)
        cfg["vbcom"]["robot"] = self.resolved["run"]["robot"]  # a handover partner must be of the same robot
        return cfg

    def _write_checkpoint(self, path: Path, iterations_done: int, infos: dict | None) -> None:
        """Every checkpoint of the run, interval or final, is written here."""
        save_checkpoint(path, self.alg.save(), self.resolved, self.meta, iterations_done, infos)

    def _infos(self, infos: dict | None = None) -> dict | None:
        """rsl-rl's `infos` of a checkpoint plus the env's learning progress (the command curriculum's
        progress, the robots' terrain rows), which load() restores."""
        state = getattr(self.env, "curriculum_state", dict)()
        return {**(infos or {}), "env_curriculum": state} if state else infos

    def load(self, path: str | Path, load_cfg: dict | None = None, strict: bool = True,
             map_location: str | None = None) -> dict | None:
        """Resume: models, normalisers, all optimisers and the iteration count; refuses a mismatched checkpoint.
        A slim checkpoint (no optimiser states, vbcom.shipping) resumes models, normalisers, the iteration
        count and the adaptive learning rate with fresh optimisers. The env's curriculum state saved with it
        (the command curriculum's progress) is restored, and so is the run's meta["init_from"] (a run started
        with --init-from keeps naming its source weights across resumes), and so are its --action-std restarts
        (meta["action_std_resets"]); the model card of a shipped file
        (or the one the checkpoint carries) is kept as meta["resumed_card"], from which ship.py continues it."""
        ckpt = load_checkpoint(path, map_location=map_location or self.device)
        check_compatible(ckpt, self.meta, path)
        slim = not has_optimizers(ckpt)
        if slim and load_cfg is None:
            load_cfg = {"actor": True, "critic": True, "optimizer": False, "iteration": True, "rnd": False}
        if self.alg.load(ckpt, load_cfg, strict):
            self.current_learning_iteration = int(ckpt["iter"])
        if slim:  # fresh Adam moments, but the schedule's step size carries on
            self._carry_learning_rate(ckpt)
        self._restore_env_curriculum(ckpt)
        self._restore_meta(ckpt["meta"], path)
        return ckpt.get("infos")

    def _restore_meta(self, meta: dict, path: str | Path) -> None:
        """What a resumed run carries on from its checkpoint's meta (see `load`)."""
        if meta.get("init_from"):
            self.meta["init_from"] = meta["init_from"]
        if meta.get("action_std_resets"):  # this run's earlier --action-std restarts (not a source's)
            self.meta["action_std_resets"] = [dict(r) for r in meta["action_std_resets"]]
        carried = meta.get("card") or meta.get("resumed_card")
        if carried:  # a shipped file's card, or the one a resumed run carries: vbcom.card_lineage
            self.meta["resumed_card"] = carried

    def _restore_env_curriculum(self, ckpt: dict) -> None:
        """The env's learning progress saved with `ckpt` (the command curriculum's progress, the robots'
        terrain rows), if both have one."""
        infos = ckpt.get("infos") or {}
        if "env_curriculum" in infos and hasattr(self.env, "load_curriculum_state"):
            for note in self.env.load_curriculum_state(infos["env_curriculum"]) or []:
                print(f"resume: {note}", flush=True)

    def _carry_learning_rate(self, ckpt: dict) -> None:
        """The adaptive schedule's step size of `ckpt` (if it has one) into PPO's fresh optimiser."""
        if "learning_rate" in ckpt:
            self.alg.learning_rate = float(ckpt["learning_rate"])
            for group in self.alg.optimizer.param_groups:
                group["lr"] = self.alg.learning_rate

    def init_from(self, path: str | Path, map_location: str | None = None) -> dict:
        """Start from another run's weights (train.py --init-from): actor with its velocity estimator,
        critic, return estimator and normalisers, and the adaptive learning rate; fresh optimisers and this
        run's iteration count (0); the env's command curriculum goes on from the source's progress (the
        command range its weights were trained to). The source may be of another policy type with the same
        observations (vbcom.checkpoint.SAME_OBSERVATIONS: the Noisy Perceptive baseline from the vision
        policy), a perceptive policy for a blind run (vbcom.blind_init: the flat-ground terrain latent
        folded into the actor's first layer), or a blind policy for a vision run (vbcom.vision_init: zero
        columns for the terrain latent, so it starts acting as the blind policy). Its path, type, iterations
        and git blob id go to every checkpoint's meta["init_from"] (the model card shows them and, once a
        later ship replaces that file, finds its weights in git: vbcom.source_weights)."""
        ckpt = load_checkpoint(path, map_location=map_location or self.device)
        check_init_source(ckpt, self.meta["robot"], self.meta["policy_type"], path)
        source_type = ckpt["meta"]["policy_type"]
        folded = (source_type, self.meta["policy_type"]) in FOLDED
        unfolded = (source_type, self.meta["policy_type"]) in UNFOLDED
        expected = self.meta
        if folded or unfolded:  # blind and perceptive: the heightmap is the one observation they differ in
            expected = {**self.meta, "obs_dims": {k: v for k, v in self.meta["obs_dims"].items() if k != "heightmap"}}
        check_compatible(ckpt, expected, path, keys=("robot",))
        if folded:
            ckpt["actor_state_dict"] = fold_into_blind(ckpt)
        if unfolded:
            ckpt["actor_state_dict"] = unfold_into_vision(ckpt, self.alg.actor.state_dict())
        self.alg.load(ckpt, {"actor": True, "critic": True, "optimizer": False, "iteration": False, "rnd": False},
                      True)
        self._carry_learning_rate(ckpt)
        self._restore_env_curriculum(ckpt)  # the command range the weights were trained to
        source = ckpt["meta"].get("init_from")  # a chain: the first run's weights
        self.meta["init_from"] = {"path": str(path), "policy_type": source_type, "iterations": int(ckpt["iter"]),
                                  "blob": blob_id(path),  # finds the weights in git once the file is replaced
                                  **({"from": source} if source else {}),
                                  **({FOLD_KEY: flat_heightmap_value(ckpt["config"])} if folded else {})}
        return self.meta["init_from"]

    def set_action_std(self, std: float) -> None:
        """Restart the Gaussian action noise at `std` (train.py --action-std), dropping that parameter's Adam
        moments: with the regularisation clipped on every step the entropy bonus alone moved the learnt std
        (0.30 -> 0.78 in 1,000 G1 iterations), and a resumed run would keep it."""
        param = self.alg.actor.set_action_std(std)
        self.alg.optimizer.state.pop(param, None)
        # every checkpoint of the run names its restarts, so that its model card can say what a replay must repeat
        self.meta.setdefault("action_std_resets", []).append(
            {"iteration": int(self.current_learning_iteration), "std": float(std)})

    def last_checkpoint(self) -> Path | None:
        """The newest model_<it>.pt of this run's log folder."""
        if self.logger.log_dir is None:
            return None
        found = sorted(Path(self.logger.log_dir).glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
        return found[-1] if found else None
