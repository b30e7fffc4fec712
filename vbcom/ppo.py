"""PPO that trains the velocity and return estimators in the same update as the policy.

Single-stage training (paper, "State Estimation" and "Policy Return Estimation"):
- the velocity estimator (inside the actor, its estimate fed to the policy detached) regresses
  extras["next_base_lin_vel"], the base velocity after each step taken before any reset;
- the return estimator (a separate network on the proprioceptive history only) regresses the
  lambda-return over the switch period T built from GAE's returns (vbcom.return_targets), or the
  Monte-Carlo target for the ablation; with `beyond_rollout: carry` (the default) every target spans its
  whole window, the steps carried across iterations (vbcom.return_window), so the return estimator
  learns from the steps that ended T steps ago.
Each estimator has its own optimiser; both run `estimator_epochs` passes (default 2, cfg/train/base.yaml) over the
rollout in PPO's number of minibatches, their losses reported as the mean over all minibatches. PPO's own optimiser holds only the policy
(actor without the velocity estimator) and the critic, so the estimators never touch the policy
gradient and the policy loss never reaches the estimators.

The velocity estimate the actor saw at rollout time is stored with each transition and fed to the actor
in the PPO update (obs["velocity_estimate"]) instead of being recomputed from the 690-wide history in
every minibatch: it is detached anyway, it saves a forward pass per minibatch, and it is exactly what
the behaviour policy saw, so PPO's probability ratio starts at 1 although the estimator epochs have
already moved the velocity estimator. Play and export (ActorCore) always compute it themselves.

With mirror symmetry on (train.symmetry, vbcom/symmetry.py), rsl-rl's extension augments PPO's minibatches
(whose observations then hold the stored `velocity_estimate`, mirrored as a linear velocity, instead of the
history) and, with `augment_estimators`, the estimator minibatches get their mirror images too.

The update (estimators and PPO) runs with `update_threads` torch threads (a count, or `auto`: measured
and re-measured by vbcom.update_threads); collection keeps the env's setting (EnvCfg.torch_threads, 1),
restored after every update. Adam and AdamW run torch's fused kernel
(one pass over all parameters instead of a Python loop of ~10 ops per tensor: 3.4 ms against 10.6 ms per
step for these networks on 1 thread, measured on a 2-core Xeon) where the parameters are float32 on CPU
or CUDA; it computes the same update, rounded differently in the last bit (tests/test_optimizer.py).
Minibatch rows are gathered with index_select (a row copy, ~2x faster than advanced indexing on CPU).

Under the adaptive schedule the update also reports the KL that rsl-rl measured before each minibatch's
step (Loss/kl_mean, Loss/kl_max in TensorBoard): the quantity the learning rate is adapted to, which
rsl-rl does not log. The first minibatch's is 0 (the ratio starts at 1), so kl_max is the drift of the
update's last steps.
"""
from __future__ import annotations

import torch
import torch.nn as nn
from itertools import chain
from tensordict import TensorDict

from rsl_rl.algorithms import PPO
from rsl_rl.utils import reduce_gradients_in_buckets, resolve_optimizer

from vbcom.handover import HandoverPartner, learner_advantages
from vbcom.networks import HISTORY, VELOCITY_ESTIMATE, ObsDims, ReturnEstimator, VBComActor, build_networks
from vbcom.return_targets import compute_return_targets
from vbcom.return_window import ReturnWindow
from vbcom.update_threads import (DEFAULT_MARGIN, UpdateThreadChooser, resolve_update_threads,  # noqa: F401
                                  torch_threads)

VELOCITY_TARGET_KEY = "next_base_lin_vel"


def make_optimizer(name: str, params, lr: float) -> torch.optim.Optimizer:
    """rsl-rl's optimizer `name` over `params`; Adam/AdamW with torch's fused kernel where it applies
    (float32 parameters on CPU or CUDA), the default (single-tensor / foreach) implementation elsewhere."""
    cls = resolve_optimizer(name)
    params = list(params)
    fused = (cls in (torch.optim.Adam, torch.optim.AdamW) and len(params) > 0
             and all(p.dtype == torch.float32 and p.device.type in ("cpu", "cuda") for p in params))
    return cls(params, lr=lr, fused=True) if fused else cls(params, lr=lr)


class VBComPPO(PPO):
    """rsl-rl PPO plus the two estimators (see module docstring)."""

    actor: VBComActor

    def __init__(
        self,
        actor: VBComActor,
        critic,
        storage,
        return_estimator: ReturnEstimator,
        *,
        return_target: str = "td_lambda",
        switch_period: int = 50,
        return_lambda: float = 0.95,
        beyond_rollout: str = "carry",
        velocity_learning_rate: float = 1e-3,
        return_learning_rate: float = 1e-3,
        estimator_max_grad_norm: float = 1.0,
        estimator_epochs: int = 2,
        update_threads: int | str = 0,
        update_threads_probe_every: int = 50,
        update_threads_margin: float = DEFAULT_MARGIN,
        augment_estimators: bool = True,
        handover: HandoverPartner | None = None,
        optimizer: str = "adam",
        learning_rate: float = 1e-3,
        **ppo_kwargs,
    ) -> None:
        super().__init__(actor, critic, storage, optimizer=optimizer, learning_rate=learning_rate, **ppo_kwargs)
        if handover is not None and (self.normalize_advantage_per_mini_batch or beyond_rollout != "carry"):
            raise ValueError("train.handover needs train.algorithm.normalize_advantage_per_mini_batch false and "
                             f"train.estimators.beyond_rollout carry (got {self.normalize_advantage_per_mini_batch}, "
                             f"{beyond_rollout}): the partner's steps are masked in the whole-rollout normalisation "
                             "and in the carried return windows")
        self.handover = handover
        # PPO's optimiser: policy and critic only (the velocity estimator has its own).
        self.optimizer = make_optimizer(optimizer, chain(self.actor.policy_parameters(), self.critic.parameters()),
                                        learning_rate)
        self.return_estimator = return_estimator.to(self.device)
        self.velocity_optimizer = make_optimizer(optimizer, self.actor.velocity_parameters(), velocity_learning_rate)
        self.return_optimizer = make_optimizer(optimizer, self.return_estimator.parameters(), return_learning_rate)
        self.return_target = return_target
        self.switch_period = switch_period
        self.return_lambda = return_lambda
        self.beyond_rollout = beyond_rollout
        self.estimator_max_grad_norm = estimator_max_grad_norm
        self.estimator_epochs = estimator_epochs
        self.thread_chooser = UpdateThreadChooser(update_threads, probe_every=update_threads_probe_every,
                                                   margin=update_threads_margin)
        # mirrored estimator minibatches (vbcom.symmetry) when PPO's minibatches are augmented too
        sym = self.symmetry
        self.estimator_mirror = (sym.data_augmentation_func if sym is not None and sym.use_data_augmentation
                                 and augment_estimators else None)
        steps, envs = storage.num_transitions_per_env, storage.num_envs
        self.velocity_targets = torch.zeros(steps, envs, 3, device=self.device)
        self.velocity_estimates = torch.zeros(steps, envs, 3, device=self.device)  # what the actor saw
        self._step_velocity: torch.Tensor | None = None  # estimate of the last act(), stored by process_env_step
        self.raw_rewards = torch.zeros(steps, envs, device=self.device)
        self.return_targets = torch.zeros(steps, envs, device=self.device)
        self.partner_steps = torch.zeros(steps, envs, dtype=torch.bool, device=self.device)  # handover partner drove
        self._step_partner: torch.Tensor | None = None
        # carry: the window's steps across iterations; the estimator's batch is (return_history, return_targets)
        self.return_window = ReturnWindow(return_target, switch_period, steps, envs,
                                          storage.observations[HISTORY].shape[-1], return_lambda, self.gamma,
                                          self.device) if beyond_rollout == "carry" else None

    # --- rollout --------------------------------------------------------------------------------
    def act(self, obs: TensorDict) -> torch.Tensor:
        """rsl-rl's act with the velocity estimate computed once, given to the actor and kept for the update.
        With handover training the partner's actions replace the learner's where it drives (vbcom.handover);
        the storage keeps the learner's sampled actions, which get no policy gradient there."""
        velocity = self.actor.core.velocity_estimator(obs[HISTORY]).detach()
        actor_obs = obs.copy()  # shallow: the env's TensorDict is left as it is
        actor_obs[VELOCITY_ESTIMATE] = velocity
        actions = super().act(actor_obs)
        self.transition.observations = obs  # the storage holds the env's groups only
        self._step_velocity = velocity
        if self.handover is not None:
            actions, self._step_partner = self.handover.drive(obs, actions)
        return actions

    def process_env_step(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        if VELOCITY_TARGET_KEY not in extras:
            raise KeyError(f"the env must return extras['{VELOCITY_TARGET_KEY}'] (N, 3), the velocity-estimator "
                           f"target; got extras keys {sorted(extras)}")
        step = self.storage.step
        if step >= self.storage.num_transitions_per_env:
            raise OverflowError("rollout buffer overflow: call update() before adding more transitions")
        if self._step_velocity is None:
            raise RuntimeError("process_env_step() without a preceding act(): no velocity estimate to store")
        self.velocity_targets[step].copy_(extras[VELOCITY_TARGET_KEY])
        self.velocity_estimates[step].copy_(self._step_velocity)
        self._step_velocity = None
        self.raw_rewards[step].copy_(rewards.view(-1))
        if self.handover is not None:
            self.partner_steps[step].copy_(self._step_partner)
            self.handover.schedule.advance(dones)
        super().process_env_step(obs, rewards, dones, extras)

    def compute_returns(self, obs: TensorDict) -> None:
        """GAE (rsl-rl), then the return-estimator targets from the un-normalised returns G_n = A_n + V_n."""
        super().compute_returns(obs)
        st = self.storage
        if self.handover is not None:
            st.advantages = learner_advantages(st.returns, st.values, self.partner_steps)
        if self.return_window is not None:
            self.return_window.push(st.observations[HISTORY], st.returns.squeeze(-1), self.raw_rewards,
                                    st.dones.squeeze(-1), self.partner_steps if self.handover is not None else None)
            return
        last_values = self.critic(obs).detach().squeeze(-1)
        targets = compute_return_targets(
            self.return_target,
            returns=st.returns.squeeze(-1),
            rewards=self.raw_rewards,
            dones=st.dones.squeeze(-1),
            last_values=last_values,
            horizon=self.switch_period,
            lam=self.return_lambda,
            gamma=self.gamma,
            beyond_rollout=self.beyond_rollout,
        )
        self.return_targets.copy_(targets)  # into the normal (non-inference) buffer used by the update

    # --- update ---------------------------------------------------------------------------------
    def update(self) -> dict[str, float]:
        """Estimator epochs on the stored rollout, then rsl-rl's PPO update (which clears the storage),
        on the update's torch threads (vbcom.update_threads); the actor gets the rollout's velocity estimates."""
        observations = self.storage.observations
        # the probes compare updates of equal work: the return estimator's rows (0 in a carry run's first iterations)
        work = self.return_window.ready if self.return_window is not None else None
        with self.thread_chooser.update(work):
            estimator_losses = self.update_estimators()
            # PPO's minibatches gather every stored group: give them the 3-wide estimate, not the history
            history = observations[HISTORY]
            del observations[HISTORY]
            observations[VELOCITY_ESTIMATE] = self.velocity_estimates
            self.actor.kl_record = []
            try:
                loss_dict = super().update()
                kls = self.actor.kl_record
            finally:
                self.actor.kl_record = None
                del observations[VELOCITY_ESTIMATE]
                observations[HISTORY] = history
        loss_dict.update(estimator_losses)
        if self.handover is not None:  # TensorBoard Loss/handover_partner_share: the share the partner drove
            loss_dict["handover_partner_share"] = self.partner_steps.float().mean().item()
        if kls:  # the adaptive schedule measured them (rsl-rl computes no KL under a fixed schedule)
            loss_dict.update(kl_mean=sum(kls) / len(kls), kl_max=max(kls))
        return loss_dict

    @property
    def update_threads(self) -> int:
        """The torch threads the updates run on between probes (train.update_threads, or auto's choice)."""
        return self.thread_chooser.threads

    def return_batch(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(history (M, D), target (M,)) the return estimator learns from in this update: the steps whose
        window completed with the last rollout (carry; M = 0 in a run's first ceil(T / L) iterations), or
        the stored rollout's steps with targets cut at its end (truncate / last_value)."""
        if self.return_window is not None:
            history, targets = self.return_window.batch()
            if self.handover is not None:  # the learner's own returns only (vbcom.handover)
                free = self.return_window.partner_free().flatten(0, 1)
                return history.flatten(0, 1)[free], targets.flatten(0, 1)[free].detach()
        else:
            history, targets = self.storage.observations[HISTORY], self.return_targets
        return history.flatten(0, 1), targets.flatten(0, 1).detach()

    def update_estimators(self) -> dict[str, float]:
        """Losses: the velocity estimator's always; the return estimator's only when it had steps to learn."""
        st = self.storage
        history = st.observations[HISTORY].flatten(0, 1)
        return_history, return_targets = self.return_batch()
        autocast = self.estimator_autocast()
        mirror = self.estimator_mirror
        losses = {"velocity_estimator": self.fit_epochs(
            self.actor.estimate_velocity, self.velocity_optimizer, self.actor.velocity_parameters(),
            None if mirror is None else mirror.velocity_batch, history, self.velocity_targets.flatten(0, 1), autocast)}
        if return_history.shape[0] >= self.num_mini_batches:  # at least one row per minibatch
            losses["return_estimator"] = self.fit_epochs(
                self.return_estimator.forward_fp32_head, self.return_optimizer, list(self.return_estimator.parameters()),
                None if mirror is None else mirror.return_batch, return_history, return_targets, autocast)
        self.actor.core.velocity_estimator.update_normalization(history)
        self.return_estimator.update_normalization(history)
        return losses

    def estimator_autocast(self):
        """bf16 autocast for the estimator updates where the precision chose bf16, a no-op context otherwise."""
        return torch.autocast(torch.device(self.device).type, dtype=torch.bfloat16, enabled=self.use_mixed_precision)

    def fit_epochs(self, forward, optimizer: torch.optim.Optimizer, params: list[nn.Parameter], mirror,
                   rows: torch.Tensor, targets: torch.Tensor, autocast) -> float:
        """`estimator_epochs` passes over (rows, targets) in PPO's number of minibatches (each shuffled anew), one
        mean-squared-error step per minibatch; the mean loss over all of them."""
        size = rows.shape[0] // self.num_mini_batches
        total = 0.0
        for _ in range(self.estimator_epochs):
            order = torch.randperm(self.num_mini_batches * size, device=self.device)
            for i in range(self.num_mini_batches):
                idx = order[i * size: (i + 1) * size]
                total += self._fit_minibatch(forward, optimizer, params, mirror, rows.index_select(0, idx),
                                             targets.index_select(0, idx), autocast)
        return total / (self.estimator_epochs * self.num_mini_batches)

    def _fit_minibatch(self, forward, optimizer: torch.optim.Optimizer, params: list[nn.Parameter], mirror,
                       batch: torch.Tensor, target: torch.Tensor, autocast) -> float:
        """One mean-squared-error step of an estimator (`forward`, its optimizer and parameters) on a
        minibatch, augmented by `mirror` first unless it is None; the loss."""
        if mirror is not None:
            batch, target = mirror(batch, target)
        with autocast:
            estimate = forward(batch)
        loss = (estimate.float() - target).pow(2).mean()
        self._step(optimizer, params, loss)
        return loss.item()

    def _step(self, optimizer: torch.optim.Optimizer, params: list[nn.Parameter], loss: torch.Tensor) -> None:
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.is_multi_gpu:
            reduce_gradients_in_buckets(params, self.gpu_world_size, self.grad_reduce_bucket_mb)
        nn.utils.clip_grad_norm_(params, self.estimator_max_grad_norm)
        optimizer.step()
        # leave no gradient behind: PPO's clip over actor.parameters() must not see estimator gradients
        optimizer.zero_grad(set_to_none=True)

    # --- modes, saving, distributed ----------------------------------------------------------------
    def train_mode(self) -> None:
        super().train_mode()
        self.return_estimator.train()

    def eval_mode(self) -> None:
        super().eval_mode()
        self.return_estimator.eval()

    def save(self) -> dict:
        saved = super().save()
        saved["return_estimator_state_dict"] = self.return_estimator.state_dict()
        saved["velocity_optimizer_state_dict"] = self.velocity_optimizer.state_dict()
        saved["return_optimizer_state_dict"] = self.return_optimizer.state_dict()
        saved["learning_rate"] = self.learning_rate
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        load_iteration = super().load(loaded_dict, load_cfg, strict)
        self.return_estimator.load_state_dict(loaded_dict["return_estimator_state_dict"], strict=strict)
        if load_cfg is None or load_cfg.get("optimizer"):
            self.velocity_optimizer.load_state_dict(loaded_dict["velocity_optimizer_state_dict"])
            self.return_optimizer.load_state_dict(loaded_dict["return_optimizer_state_dict"])
            self.learning_rate = loaded_dict.get("learning_rate", self.learning_rate)
        return load_iteration

    def broadcast_parameters(self) -> None:
        super().broadcast_parameters()
        for tensor in self.return_estimator.state_dict().values():
            torch.distributed.broadcast(tensor, src=0)

    @staticmethod
    def construct_algorithm(obs: TensorDict, env, cfg: dict, device: str) -> VBComPPO:
        """Build networks, storage and algorithm from the runner's dict (vbcom.runner.rsl_rl_cfg)."""
        from rsl_rl.storage import RolloutStorage

        policy_cfg = cfg["vbcom"]["policy"]
        dims = ObsDims.from_obs(obs, env.num_actions)
        nets = build_networks(policy_cfg, obs, dims)
        storage = RolloutStorage("rl", env.num_envs, cfg["num_steps_per_env"], obs, [env.num_actions], device)
        alg_cfg = {k: v for k, v in cfg["algorithm"].items() if k != "class_name"}
        symmetry = cfg["vbcom"].get("symmetry")
        if symmetry is not None:  # maps built and checked here, at start-up
            from vbcom.symmetry import symmetry_cfg

            alg_cfg.update(symmetry_cfg=symmetry_cfg(symmetry, env), augment_estimators=symmetry.augment_estimators)
        alg_cfg["handover"] = HandoverPartner.from_runner_cfg(cfg, obs, device)
        return VBComPPO(nets.actor, nets.critic, storage, nets.return_estimator, device=device,
                        multi_gpu_cfg=cfg["multi_gpu"], **alg_cfg)
