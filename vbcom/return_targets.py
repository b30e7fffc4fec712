"""Regression targets for the return estimator (paper: "Policy Return Estimation"), as pure functions.

All tensors are time-major rollouts of shape (L, N): L steps per env, N envs. `dones[n] = 1` means
the transition taken at step n ended its episode (termination or time-out), so step n + 1 belongs to
a new episode.

Conventions (the paper writes G^lambda_t = (1 - lambda) sum_{n=t}^{t+T} lambda^(n-t) G_n):
- The window is n in [t, t + T], both ends included, so it holds up to T + 1 terms and n = t counts
  with weight lambda^0 = 1. T = 0 would make the target G_t itself.
- The weights lambda^(n-t) are renormalised to sum to one over the terms actually used (the paper's
  (1 - lambda) factor only normalises an infinite window; a finite or cut window needs the exact sum).
- Episode ends cut the window: a done at step n keeps G_n and drops every later term.
- Where the window runs past the rollout's last step L - 1 (always the case for T >= L with the
  usual 24-step rollouts), `beyond_rollout` chooses:
    "truncate":   drop the missing terms and renormalise over the ones inside the rollout (default);
    "last_value": let every missing term be the critic's value of the state after the rollout,
                  V(s_L), i.e. G_n ~= V(s_L) for n >= L (the same bootstrap GAE uses at the end).
- G_n = A_hat_n + V_n is the GAE return before any advantage normalisation (rsl-rl's
  `storage.returns`).

The Monte-Carlo ablation target is the discounted reward sum over the same window,
sum_{k=0}^{T} gamma^k r_{t+k}, cut at episode ends and at the rollout end, never bootstrapped.
"""
from __future__ import annotations

import torch

BEYOND_ROLLOUT_CHOICES = ("truncate", "last_value")


def _check_rollout(values: torch.Tensor, dones: torch.Tensor, horizon: int) -> None:
    if values.dim() != 2 or values.shape != dones.shape:
        raise ValueError(
            f"expected time-major (L, N) tensors of equal shape, got {tuple(values.shape)} and {tuple(dones.shape)}"
        )
    if horizon < 0:
        raise ValueError(f"the switch period T must be >= 0, got {horizon}")


def _window_masks(dones: torch.Tensor, horizon: int):
    """Yield (k, alive) for k = 0..min(T, L-1): alive[t] = 1 where G_{t+k} is inside the rollout and episode."""
    length = dones.shape[0]
    not_done = 1.0 - dones.float()
    alive = torch.ones_like(not_done)
    for k in range(min(horizon, length - 1) + 1):
        if k > 0:
            # term t+k survives if the term before it survived and step t+k-1 did not end the episode
            shifted = torch.zeros_like(alive)
            shifted[: length - k] = alive[: length - k] * not_done[k - 1 : length - 1]
            alive = shifted
        yield k, alive


def lambda_return_targets(
    returns: torch.Tensor,
    dones: torch.Tensor,
    horizon: int,
    lam: float,
    beyond_rollout: str = "truncate",
    last_values: torch.Tensor | None = None,
) -> torch.Tensor:
    """Normalised lambda-weighted average of the GAE returns G_n over the window [t, t + T] (see module doc)."""
    _check_rollout(returns, dones, horizon)
    if beyond_rollout not in BEYOND_ROLLOUT_CHOICES:
        raise ValueError(f"beyond_rollout {beyond_rollout!r} is not one of {list(BEYOND_ROLLOUT_CHOICES)}")
    if not 0.0 <= lam <= 1.0:
        raise ValueError(f"lambda must lie in [0, 1], got {lam}")
    length = returns.shape[0]
    numerator = torch.zeros_like(returns)
    denominator = torch.zeros_like(returns)
    alive = None
    for k, alive in _window_masks(dones, horizon):
        weight = lam**k
        shifted = torch.zeros_like(returns)
        shifted[: length - k] = returns[k:]
        numerator += weight * alive * shifted
        denominator += weight * alive
    if beyond_rollout == "last_value":
        if last_values is None or last_values.shape != returns.shape[1:]:
            raise ValueError("beyond_rollout='last_value' needs last_values of shape (N,)")
        # Terms n = L .. t+T are missing; they survive if the window reached step L-1 alive and L-1 was no done.
        steps = torch.arange(length, device=returns.device)
        # survive[t] = 1 if no done in [t, L-1]: a reverse cumulative product of not_done
        not_done = 1.0 - dones.float()
        survive = torch.flip(torch.cumprod(torch.flip(not_done, [0]), 0), [0])
        # the first missing term of the window at t has offset k0 = L - t; missing weight sum_{k=k0}^{T} lam^k
        powers = lam ** torch.arange(horizon + 1, dtype=returns.dtype, device=returns.device)
        tail = torch.flip(torch.cumsum(torch.flip(powers, [0]), 0), [0])  # tail[k] = sum_{j>=k}^{T} lam^j
        first_missing = length - steps
        missing_weight = torch.where(
            first_missing <= horizon, tail[first_missing.clamp(max=horizon)], torch.zeros_like(tail[:1])
        )
        reaches_end = survive * missing_weight.unsqueeze(1)
        numerator += reaches_end * last_values.unsqueeze(0)
        denominator += reaches_end
    return numerator / denominator


def monte_carlo_targets(rewards: torch.Tensor, dones: torch.Tensor, horizon: int, gamma: float) -> torch.Tensor:
    """Discounted reward sum over [t, t + T], cut at episode ends and at the rollout end (see module doc)."""
    _check_rollout(rewards, dones, horizon)
    length = rewards.shape[0]
    total = torch.zeros_like(rewards)
    for k, alive in _window_masks(dones, horizon):
        shifted = torch.zeros_like(rewards)
        shifted[: length - k] = rewards[k:]
        total += (gamma**k) * alive * shifted
    return total



def _td_lambda(returns, rewards, dones, last_values, horizon, lam, gamma, beyond_rollout):
    return lambda_return_targets(returns, dones, horizon, lam, beyond_rollout, last_values)


def _monte_carlo(returns, rewards, dones, last_values, horizon, lam, gamma, beyond_rollout):
    return monte_carlo_targets(rewards, dones, horizon, gamma)


# Registry: target type name (cfg/train/base.yaml `estimators.return_target`) -> target function.
RETURN_TARGETS = {"td_lambda": _td_lambda, "mc": _monte_carlo}


def compute_return_targets(
    kind: str,
    *,
    returns: torch.Tensor,
    rewards: torch.Tensor,
    dones: torch.Tensor,
    last_values: torch.Tensor,
    horizon: int,
    lam: float,
    gamma: float,
    beyond_rollout: str = "truncate",
) -> torch.Tensor:
    """Dispatch to the target named `kind` ('td_lambda' or 'mc'); all tensors (L, N), last_values (N,)."""
    if kind not in RETURN_TARGETS:
        raise ValueError(f"unknown return target {kind!r}; valid: {sorted(RETURN_TARGETS)}")
    return RETURN_TARGETS[kind](returns, rewards, dones, last_values, horizon, lam, gamma, beyond_rollout)
