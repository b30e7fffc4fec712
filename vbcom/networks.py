"""Networks of one VB-Com policy: actor (with velocity estimator and terrain encoder), critic, return estimator.

Inference modules (`ActorCore`, `VelocityEstimator`, `ReturnEstimator`) take explicit tensors and are
TorchScript-scriptable, so issue 5 can script the composite of two policies into one file. Each keeps its
own observation normaliser (an empirical one when `obs_normalization` is on, else the identity) so that
training, play and export apply exactly the same scaling.

`VBComActor` wraps `ActorCore` in the model interface rsl-rl's PPO drives (forward on a TensorDict,
Gaussian output distribution, log-probs, KL, normaliser updates). The critic is rsl-rl's own `MLPModel`.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
import torch.nn as nn
from tensordict import TensorDict

from rsl_rl.models import MLPModel
from rsl_rl.modules import MLP, EmpiricalNormalization
from rsl_rl.modules.distribution import GaussianDistribution
from rsl_rl.utils import resolve_nn_activation

# Observation group names (docs/ARCHITECTURE.md, envs/parkour_env.py).
PROPRIO, HISTORY, HEIGHTMAP, CRITIC = "proprio", "proprio_history", "heightmap", "critic"
# Not an env group: the rollout-time velocity estimate that VBComPPO stores with each transition and
# feeds back to the actor in the update (VBComActor.forward uses it when present).
VELOCITY_ESTIMATE = "velocity_estimate"
VELOCITY_DIM = 3


@dataclass(frozen=True)
class ObsDims:
    """Sizes of the observation groups and the action; stored in checkpoints to rebuild and check a policy."""

    proprio: int
    proprio_history: int
    heightmap: int
    critic: int
    num_actions: int

    @staticmethod
    def from_obs(obs: TensorDict, num_actions: int) -> ObsDims:
        """Sizes from an env observation; the heightmap is 0 wide when the env does not compute it (blind)."""
        missing = [k for k in (PROPRIO, HISTORY, CRITIC) if k not in obs.keys()]
        if missing:
            raise ValueError(f"observation groups {missing} missing from the env; got {list(obs.keys())}")
        width = {k: int(obs[k].shape[-1]) for k in (PROPRIO, HISTORY, CRITIC)}
        width[HEIGHTMAP] = int(obs[HEIGHTMAP].shape[-1]) if HEIGHTMAP in obs.keys() else 0
        return ObsDims(width[PROPRIO], width[HISTORY], width[HEIGHTMAP], width[CRITIC], int(num_actions))

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def mlp_fp32_head(mlp: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """Run `mlp` with its output layer in float32 even under bf16 autocast (training only, not scripted).

    bf16 keeps ~3 significant digits: an action mean rounded to bf16 shifts PPO's probability ratios by
    ~(rounding / action std), and a value or return of size 50 is rounded by ~0.2, PPO's value clip. The
    hidden layers, where the time goes, stay in bf16; outside autocast this equals mlp(x).
    """
    layers = list(mlp)
    for layer in layers[:-1]:
        x = layer(x)
    with torch.autocast(device_type=x.device.type, enabled=False):
        return layers[-1](x.float())


def heightmap_or_empty(obs: TensorDict) -> torch.Tensor:
    """The heightmap group, or an (N, 0) tensor when the env does not compute one (blind policy)."""
    if HEIGHTMAP in obs.keys():
        return obs[HEIGHTMAP]
    return obs[PROPRIO].new_zeros(obs[PROPRIO].shape[0], 0)


def _normalizer(dim: int, enabled: bool) -> nn.Module:
    return EmpiricalNormalization(dim) if enabled else nn.Identity()


class TerrainEncoder(nn.Module):
    """Heightmap -> latent; `dims` lists every layer width, the last one being the latent size (ELU after each)."""

    def __init__(self, input_dim: int, dims: list[int], activation: str = "elu") -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = input_dim
        for d in dims:
            layers += [nn.Linear(width, d), resolve_nn_activation(activation)]
            width = d
        self.net = nn.Sequential(*layers)
        self.latent_dim = int(dims[-1])

    def forward(self, heightmap: torch.Tensor) -> torch.Tensor:
        return self.net(heightmap)


class VelocityEstimator(nn.Module):
    """Proprioceptive history (N, H*P) -> base linear velocity estimate v_{t+1} (N, 3)."""

    def __init__(self, history_dim: int, hidden_dims: list[int], activation: str, obs_normalization: bool) -> None:
        super().__init__()
        self.normalizer = _normalizer(history_dim, obs_normalization)
        self.mlp = MLP(history_dim, VELOCITY_DIM, hidden_dims, activation)

    def forward(self, proprio_history: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.normalizer(proprio_history))

    @torch.jit.unused
    def update_normalization(self, proprio_history: torch.Tensor) -> None:
        if isinstance(self.normalizer, EmpiricalNormalization):
            self.normalizer.update(proprio_history)


class ReturnEstimator(nn.Module):
    """Proprioceptive history (N, H*P) -> estimated lambda-return over the switch period (N,)."""

    def __init__(self, history_dim: int, hidden_dims: list[int], activation: str, obs_normalization: bool) -> None:
        super().__init__()
        self.normalizer = _normalizer(history_dim, obs_normalization)
        self.mlp = MLP(history_dim, 1, hidden_dims, activation)

    def forward(self, proprio_history: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.normalizer(proprio_history)).squeeze(-1)

    @torch.jit.unused
    def forward_fp32_head(self, proprio_history: torch.Tensor) -> torch.Tensor:
        """forward() with a float32 output layer under bf16 autocast (the training update)."""
        return mlp_fp32_head(self.mlp, self.normalizer(proprio_history)).squeeze(-1)

    @torch.jit.unused
    def update_normalization(self, proprio_history: torch.Tensor) -> None:
        if isinstance(self.normalizer, EmpiricalNormalization):
            self.normalizer.update(proprio_history)


class ActorCore(nn.Module):
    """Deterministic action mean from (proprio, proprio_history, heightmap).

    Input to the MLP: [normalised proprio, detached velocity estimate (3), terrain latent] for a perceptive
    policy, [normalised proprio, detached velocity estimate] for the blind one (its heightmap argument is
    accepted and ignored, so both policies share one call signature).
    """

    def __init__(
        self,
        dims: ObsDims,
        actor_hidden_dims: list[int],
        velocity_hidden_dims: list[int],
        terrain_encoder_dims: list[int],
        uses_heightmap: bool,
        activation: str,
        obs_normalization: bool,
    ) -> None:
        super().__init__()
        if uses_heightmap and dims.heightmap < 1:
            raise ValueError("a perceptive policy needs the env's 'heightmap' observation group, which is missing "
                             "(env.heightmap_enabled false?)")
        self.uses_heightmap = uses_heightmap
        self.proprio_normalizer = _normalizer(dims.proprio, obs_normalization)
        self.velocity_estimator = VelocityEstimator(dims.proprio_history, velocity_hidden_dims, activation,
                                                    obs_normalization)
        latent = dims.proprio + VELOCITY_DIM
        if uses_heightmap:
            self.heightmap_normalizer = _normalizer(dims.heightmap, obs_normalization)
            self.terrain_encoder = TerrainEncoder(dims.heightmap, terrain_encoder_dims, activation)
            latent += self.terrain_encoder.latent_dim
        else:
            self.heightmap_normalizer = nn.Identity()
            self.terrain_encoder = nn.Identity()
        self.mlp = MLP(latent, dims.num_actions, actor_hidden_dims, activation)

    def forward(self, proprio: torch.Tensor, proprio_history: torch.Tensor, heightmap: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.latent(proprio, proprio_history, heightmap))

    def latent(self, proprio: torch.Tensor, proprio_history: torch.Tensor, heightmap: torch.Tensor) -> torch.Tensor:
        """The MLP input: [proprio, detached velocity estimate (, terrain latent)]."""
        return self.latent_with_velocity(proprio, self.velocity_estimator(proprio_history), heightmap)

    def latent_with_velocity(self, proprio: torch.Tensor, velocity: torch.Tensor, heightmap: torch.Tensor) -> torch.Tensor:
        """The MLP input from a given velocity estimate (the one the rollout computed, in the PPO update)."""
        # The estimate is detached: the policy gradient must not train the velocity estimator.
        parts = [self.proprio_normalizer(proprio), velocity.detach()]
        if self.uses_heightmap:
            parts.append(self.terrain_encoder(self.heightmap_normalizer(heightmap)))
        return torch.cat(parts, dim=-1)


class VBComActor(nn.Module):
    """rsl-rl model interface around `ActorCore` with rsl-rl's Gaussian (state-independent std) distribution."""

    is_recurrent: bool = False

    def __init__(self, core: ActorCore, num_actions: int, init_noise_std: float = 1.0) -> None:
        super().__init__()
        self.core = core
        self.distribution = GaussianDistribution(num_actions, init_std=init_noise_std)
        self.distribution.init_mlp_weights(self.core.mlp)
        self.kl_record: list[float] | None = None  # the minibatch KL means of one PPO update (VBComPPO.update)

    def set_action_std(self, std: float) -> nn.Parameter:
        """Set every action's noise std to `std` (a resumed run's learnt std otherwise carries over); returns
        the parameter, whose optimiser state the caller drops."""
        if not std > 0.0:
            raise ValueError(f"the action std must be > 0, got {std}")
        dist = self.distribution
        param = dist.std_param if dist.std_type == "scalar" else dist.log_std_param
        with torch.no_grad():
            param.fill_(std if dist.std_type == "scalar" else math.log(std))
        return param

    # --- forward passes --------------------------------------------------------------------------
    def forward(self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False) -> torch.Tensor:
        """Action mean (or a sample); uses obs["velocity_estimate"] when given instead of recomputing it."""
        if VELOCITY_ESTIMATE in obs.keys():
            latent = self.core.latent_with_velocity(obs[PROPRIO], obs[VELOCITY_ESTIMATE], heightmap_or_empty(obs))
        else:
            latent = self.core.latent(obs[PROPRIO], obs[HISTORY], heightmap_or_empty(obs))
        mean = mlp_fp32_head(self.core.mlp, latent)
        if stochastic_output:
            self.distribution.update(mean)
            return self.distribution.sample()
        return mean

    def estimate_velocity(self, proprio_history: torch.Tensor) -> torch.Tensor:
        """Velocity estimate with gradients (for the estimator's own regression loss), float32 output layer."""
        estimator = self.core.velocity_estimator
        return mlp_fp32_head(estimator.mlp, estimator.normalizer(proprio_history))

    # --- parameters split between the PPO optimiser and the velocity-estimator optimiser ------------
    def velocity_parameters(self) -> list[nn.Parameter]:
        return list(self.core.velocity_estimator.parameters())

    def policy_parameters(self) -> list[nn.Parameter]:
        excluded = {id(p) for p in self.velocity_parameters()}
        return [p for p in self.parameters() if id(p) not in excluded]

    # --- rsl-rl model interface ----------------------------------------------------------------
    def reset(self, dones=None, hidden_state=None) -> None:
        pass

    def get_hidden_state(self):
        return None

    def detach_hidden_state(self, dones=None) -> None:
        pass

    @property
    def output_mean(self) -> torch.Tensor:
        return self.distribution.mean

    @property
    def output_std(self) -> torch.Tensor:
        return self.distribution.std

    @property
    def output_entropy(self) -> torch.Tensor:
        return self.distribution.entropy

    @property
    def output_distribution_params(self) -> tuple[torch.Tensor, ...]:
        return self.distribution.params

    def get_output_log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        return self.distribution.log_prob(outputs)

    def get_kl_divergence(self, old_params, new_params) -> torch.Tensor:
        """Per-sample KL(old || new); its mean is appended to `kl_record` while VBComPPO.update collects it."""
        kl = self.distribution.kl_divergence(old_params, new_params)
        if self.kl_record is not None:
            self.kl_record.append(float(kl.mean()))
        return kl

    def update_normalization(self, obs: TensorDict) -> None:
        """Update the policy's empirical normalisers (no-op when normalisation is off) from a flat batch.

        The velocity estimator's normaliser is the estimator's own (VelocityEstimator.update_normalization,
        called by VBComPPO after the estimator epochs, as the return estimator's), so the PPO update does
        not need the 690-wide history.
        """
        core = self.core
        pairs = [(core.proprio_normalizer, obs[PROPRIO])]
        if core.uses_heightmap:
            pairs.append((core.heightmap_normalizer, obs[HEIGHTMAP]))
        for normalizer, data in pairs:
            if isinstance(normalizer, EmpiricalNormalization):
                normalizer.update(data)

    def as_jit(self) -> ActorCore:
        """A detached copy of the deterministic actor, ready for torch.jit.script."""
        return copy.deepcopy(self.core).cpu().eval()


class Critic(MLPModel):
    """rsl-rl's MLP critic, its value layer kept in float32 under bf16 autocast (see mlp_fp32_head)."""

    def forward(self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False) -> torch.Tensor:
        return mlp_fp32_head(self.mlp, self.get_latent(obs, masks, hidden_state))


@dataclass
class PolicyNetworks:
    actor: VBComActor
    critic: Critic
    return_estimator: ReturnEstimator


def build_core(policy_cfg, dims: ObsDims) -> ActorCore:
    return ActorCore(
        dims,
        actor_hidden_dims=list(policy_cfg.actor_hidden_dims),
        velocity_hidden_dims=list(policy_cfg.velocity_estimator_dims),
        terrain_encoder_dims=list(policy_cfg.terrain_encoder_dims),
        uses_heightmap=policy_cfg.uses_heightmap,
        activation=policy_cfg.activation,
        obs_normalization=policy_cfg.obs_normalization,
    )


def build_return_estimator(policy_cfg, dims: ObsDims) -> ReturnEstimator:
    return ReturnEstimator(dims.proprio_history, list(policy_cfg.return_estimator_dims), policy_cfg.activation,
                           policy_cfg.obs_normalization)


def build_networks(policy_cfg, obs: TensorDict, dims: ObsDims) -> PolicyNetworks:
    """All trainable networks of one policy from its `PolicyCfg` (vbcom.config) and the env's observation sizes."""
    actor = VBComActor(build_core(policy_cfg, dims), dims.num_actions, policy_cfg.init_noise_std)
    critic = Critic(
        obs, {"critic": [CRITIC]}, "critic", 1,
        hidden_dims=list(policy_cfg.critic_hidden_dims),
        activation=policy_cfg.activation,
        obs_normalization=policy_cfg.obs_normalization,
    )
    return PolicyNetworks(actor, critic, build_return_estimator(policy_cfg, dims))
