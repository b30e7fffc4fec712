"""Return-estimator variants trained on the rollouts of a frozen trained policy (the paper's Table II).

The paper's return-estimator ablation (switch period T in {1, 5, 50, 100} and a Monte-Carlo target) trains
each variant along with its policy: five full trainings per policy, which a CPU cannot afford. But the
return estimator never shapes its policy (its own optimiser, no gradient into actor or critic, vbcom.ppo),
so a fresh estimator trained afterwards on the frozen policy's rollouts learns the same kind of target:
G_n = A_n + V_n from GAE with the policy's own trained critic, weighted over [t, t + T] (td_lambda), or the
discounted reward sum over it (mc). One collection feeds every variant: each has its own network (fresh
weights, fresh normaliser), optimiser and `ReturnWindow` (the carried, never rollout-cut window), all fitted
after each rollout with the settings of train.estimators (epochs, minibatches, learning rate, mirror
augmentation). Nothing else moves: no PPO step, no velocity-estimator step, no actor or critic normaliser
update; the robots act as in training (the learnt Gaussian action noise), on the training's terrain
curriculum. The policy's own return estimator is evaluated, not trained, on its own target
(Loss/return_estimator_source), the yardstick for "has a fresh variant converged".

With `train.handover.partner` (not in the paper; vbcom/handover.py) the other policy of the pair drives
random stretches of the episodes, and every estimator learns only from the windows [t, t + T] the frozen
policy acts alone (`partner_free_windows`), the ones right after a partner stretch included: the return
of the policy from states the other policy made, which is what VB-Com asks each estimator at run time
(the paper's G_i(s), "the return if the robot switches to pi_i at s"), where an estimator that only ever
saw its own policy's states rates the other's motion for the wrong policy (docs/training_log.md,
thirty-second session).

`train.py --estimators-only 1,5,50,100,mc --init-from CKPT` runs it; each save also writes one ordinary
policy checkpoint per variant (`<run dir>/variants/<slug>.pt`: the frozen policy with that variant's
estimator, its config's train.estimators set to the variant, so VBComPolicy holds a switch for its T),
which `play.py --ablation period --variant "RE(5)=VISION.pt,BLIND.pt"` evaluates.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
from tensordict import TensorDict

from vbcom.handover import HandoverPartner
from vbcom.networks import HISTORY, ObsDims, build_networks, build_return_estimator
from vbcom.ppo import VBComPPO, make_optimizer
from vbcom.return_window import ReturnWindow

VARIANTS_KEY = "estimator_variants"  # in a run's checkpoints: [[target, period], ...]
VARIANT_META = "estimator_variant"  # in an exported variant's meta


@dataclass(frozen=True)
class EstimatorVariant:
    """One return-estimator target: `td_lambda` or `mc` over the window [t, t + period]."""

    target: str
    period: int

    @property
    def label(self) -> str:
        """The ablation table's name: RE(T) for the paper's target, MC(T) for the Monte-Carlo one."""
        return f"{'RE' if self.target == 'td_lambda' else 'MC'}({self.period})"

    @property
    def slug(self) -> str:
        """File and TensorBoard name: re5, mc50."""
        return f"{'re' if self.target == 'td_lambda' else 'mc'}{self.period}"


def parse_variants(text: str, default_period: int) -> list[EstimatorVariant]:
    """`1,5,50,100,mc` -> variants: an integer T is the paper's target over T steps, `mc` the Monte-Carlo
    target over `default_period` steps (train.estimators.switch_period), `mcT` over T steps."""
    valid = "comma-separated periods T >= 1 (the paper's target over T steps), mc or mcT (Monte-Carlo), e.g. 1,5,50,100,mc"
    items = [t.strip().lower() for t in text.split(",")]
    if not text.strip() or any(not t for t in items):
        raise ValueError(f"--estimators-only '{text}': an empty item; expected {valid}")
    variants = []
    for item in items:
        target, number = ("mc", item[2:]) if item.startswith("mc") else ("td_lambda", item)
        if target == "mc" and not number:
            number = str(default_period)
        if not number.isdigit() or int(number) < 1:
            raise ValueError(f"--estimators-only: '{item}' is not a variant; expected {valid}")
        variants.append(EstimatorVariant(target, int(number)))
    seen = [v.label for v in variants]
    repeated = sorted({label for label in seen if seen.count(label) > 1})
    if repeated:
        raise ValueError(f"--estimators-only '{text}': {', '.join(repeated)} given more than once")
    return variants


class EstimatorOnlyPPO(VBComPPO):
    """VBComPPO whose update fits only the variants' return estimators (see module docstring)."""

    def __init__(self, actor, critic, storage, return_estimator, *, variants: list, variant_estimators: list,
                 **kwargs) -> None:
        super().__init__(actor, critic, storage, return_estimator, **kwargs)
        self.variants = [EstimatorVariant(*v) if not isinstance(v, EstimatorVariant) else v for v in variants]
        if len(variant_estimators) != len(self.variants):
            raise ValueError(f"{len(self.variants)} variants but {len(variant_estimators)} estimators")
        self.variant_estimators = nn.ModuleList(variant_estimators).to(self.device)
        lr, name = self.return_optimizer.param_groups[0]["lr"], kwargs.get("optimizer", "adam")
        self.variant_optimizers = [make_optimizer(name, est.parameters(), lr) for est in self.variant_estimators]
        steps, envs = storage.num_transitions_per_env, storage.num_envs
        width = storage.observations[HISTORY].shape[-1]
        self.variant_windows = [ReturnWindow(v.target, v.period, steps, envs, width, self.return_lambda, self.gamma,
                                             self.device) for v in self.variants]

    def compute_returns(self, obs: TensorDict) -> None:
        """GAE with the frozen critic (and the source estimator's own target), then every variant's window."""
        super().compute_returns(obs)
        st = self.storage
        partner = self.partner_steps if self.handover is not None else None
        for window in self.variant_windows:
            window.push(st.observations[HISTORY], st.returns.squeeze(-1), self.raw_rewards, st.dones.squeeze(-1),
                        partner)

    def update(self) -> dict[str, float]:
        """Fit every variant on its newly complete windows; policy, critic and velocity estimator stay as loaded."""
        work = sum(w.ready for w in self.variant_windows)
        history = self.storage.observations[HISTORY].flatten(0, 1)
        losses: dict[str, float] = {}
        autocast = self.estimator_autocast()
        mirror = None if self.estimator_mirror is None else self.estimator_mirror.return_batch
        with self.thread_chooser.update(work):
            for variant, estimator, optimizer, window in zip(self.variants, self.variant_estimators,
                                                             self.variant_optimizers, self.variant_windows):
                rows, targets = self._own_windows(window)
                if rows.shape[0] >= self.num_mini_batches:  # at least a row per minibatch
                    losses[f"return_estimator_{variant.slug}"] = self.fit_epochs(
                        estimator.forward_fp32_head, optimizer, list(estimator.parameters()), mirror,
                        rows, targets.detach(), autocast)
                estimator.update_normalization(history)
            source = self.source_loss()
            if source is not None:
                losses["return_estimator_source"] = source
        if self.handover is not None:  # Loss/handover_partner_share, as in handover training
            losses["handover_partner_share"] = self.partner_steps.float().mean().item()
        self.storage.clear()
        return losses

    def _own_windows(self, window: ReturnWindow) -> tuple[torch.Tensor, torch.Tensor]:
        """(history (M, D), target (M,)) of `window`'s complete windows, those without a partner step when a
        handover partner drives."""
        rows, targets = window.batch()
        rows, targets = rows.flatten(0, 1), targets.flatten(0, 1)
        if self.handover is not None:
            free = window.partner_free().flatten(0, 1)
            rows, targets = rows[free], targets[free]
        return rows, targets

    def source_loss(self) -> float | None:
        """MSE of the policy's own (trained-with-it) return estimator on its own target's complete windows."""
        if self.return_window is None or not self.return_window.ready:
            return None
        rows, targets = self._own_windows(self.return_window)
        if rows.shape[0] == 0:
            return None
        with torch.no_grad():
            estimate = self.return_estimator(rows)
        return float((estimate.float() - targets).pow(2).mean())

    def train_mode(self) -> None:
        super().train_mode()
        self.variant_estimators.train()

    def eval_mode(self) -> None:
        super().eval_mode()
        self.variant_estimators.eval()

    def save(self) -> dict:
        saved = super().save()
        saved[VARIANTS_KEY] = [[v.target, v.period] for v in self.variants]
        saved["variant_estimator_state_dicts"] = [est.state_dict() for est in self.variant_estimators]
        saved["variant_optimizer_state_dicts"] = [opt.state_dict() for opt in self.variant_optimizers]
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        """A source policy (no variants: the variants stay fresh) or this mode's own checkpoint (resume)."""
        load_iteration = super().load(loaded_dict, load_cfg, strict)
        if VARIANTS_KEY in loaded_dict:
            stored = [EstimatorVariant(*v) for v in loaded_dict[VARIANTS_KEY]]
            if stored != self.variants:
                raise ValueError(f"the checkpoint trained the variants {', '.join(v.label for v in stored)}, not "
                                 f"{', '.join(v.label for v in self.variants)}; resume with the same --estimators-only")
            for est, opt, est_state, opt_state in zip(self.variant_estimators, self.variant_optimizers,
                                                      loaded_dict["variant_estimator_state_dicts"],
                                                      loaded_dict["variant_optimizer_state_dicts"]):
                est.load_state_dict(est_state, strict=strict)
                opt.load_state_dict(opt_state)
        return load_iteration

    def broadcast_parameters(self) -> None:
        super().broadcast_parameters()
        for est in self.variant_estimators:
            for tensor in est.state_dict().values():
                torch.distributed.broadcast(tensor, src=0)

    @staticmethod
    def construct_algorithm(obs: TensorDict, env, cfg: dict, device: str) -> EstimatorOnlyPPO:
        """VBComPPO's networks and storage plus one fresh return estimator per variant."""
        from rsl_rl.storage import RolloutStorage

        policy_cfg = cfg["vbcom"]["policy"]
        dims = ObsDims.from_obs(obs, env.num_actions)
        nets = build_networks(policy_cfg, obs, dims)
        variants = [EstimatorVariant(*v) for v in cfg["algorithm"]["variants"]]
        estimators = [build_return_estimator(policy_cfg, dims) for _ in variants]
        storage = RolloutStorage("rl", env.num_envs, cfg["num_steps_per_env"], obs, [env.num_actions], device)
        alg_cfg = {k: v for k, v in cfg["algorithm"].items() if k not in ("class_name", "variants")}
        symmetry = cfg["vbcom"].get("symmetry")
        if symmetry is not None:
            from vbcom.symmetry import symmetry_cfg

            alg_cfg.update(symmetry_cfg=symmetry_cfg(symmetry, env), augment_estimators=symmetry.augment_estimators)
        # with a partner it drives stretches and the estimators learn from the rest (module docstring)
        alg_cfg["handover"] = HandoverPartner.from_runner_cfg(cfg, obs, device)
        return EstimatorOnlyPPO(nets.actor, nets.critic, storage, nets.return_estimator, device=device,
                                multi_gpu_cfg=cfg["multi_gpu"], variants=variants, variant_estimators=estimators,
                                **alg_cfg)


def variant_payload(saved: dict, index: int) -> dict:
    """The policy-checkpoint state of variant `index` from EstimatorOnlyPPO.save(): the frozen policy's
    actor and critic with that variant's estimator as the return estimator (no optimiser state)."""
    return {"actor_state_dict": saved["actor_state_dict"], "critic_state_dict": saved["critic_state_dict"],
            "return_estimator_state_dict": saved["variant_estimator_state_dicts"][index]}


def variant_config(resolved: dict, variant: EstimatorVariant) -> dict:
    """The run's resolved configuration with train.estimators naming the variant's target and period."""
    estimators = {**resolved["train"]["estimators"], "return_target": variant.target, "switch_period": variant.period}
    return {**resolved, "train": {**resolved["train"], "estimators": estimators}}
