"""The update's optimisers: torch's fused Adam kernel (a speed path) computes the same steps as the
single-tensor Adam, and resumes from an optimiser state saved without it."""
from __future__ import annotations

import copy

import pytest
import torch

from vbcom.ppo import make_optimizer


def _params(seed: int) -> list[torch.nn.Parameter]:
    g = torch.Generator().manual_seed(seed)
    return [torch.nn.Parameter(torch.randn(shape, generator=g)) for shape in ((64, 33), (64,), (7, 64), (7,))]


def _run(opt, params, grads) -> None:
    for step in grads:
        for p, grad in zip(params, step):
            p.grad = grad.clone()
        opt.step()


def _grads(steps: int, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    return [[torch.randn(p.shape, generator=g) for p in _params(0)] for _ in range(steps)]


def test_adam_on_cpu_float32_is_fused_other_optimisers_unchanged():
    assert make_optimizer("adam", _params(0), 1e-3).defaults["fused"] is True
    assert make_optimizer("adamw", _params(0), 1e-3).defaults["fused"] is True
    assert not make_optimizer("sgd", _params(0), 1e-3).defaults.get("fused")
    doubles = [torch.nn.Parameter(torch.zeros(3, dtype=torch.float64))]
    assert not make_optimizer("adam", doubles, 1e-3).defaults.get("fused")


def test_first_fused_step_moves_each_weight_by_lr_against_its_gradient_sign():
    # Adam's first step from a zero state: m/(1-b1) = g, sqrt(v/(1-b2)) = |g|, so dw = -lr * g / (|g| + eps)
    params = _params(0)
    start = [p.detach().clone() for p in params]
    grads = _grads(1)
    _run(make_optimizer("adam", params, 0.01), params, grads)
    for p, w0, g in zip(params, start, grads[0]):
        expected = w0 - 0.01 * g / (g.abs() + 1e-8)
        torch.testing.assert_close(p.detach(), expected, rtol=0, atol=1e-6)


@pytest.mark.parametrize("name", ["adam", "adamw"])
def test_fused_matches_single_tensor_implementation_over_many_steps(name):
    fused_params, plain_params = _params(0), _params(0)
    grads = _grads(30)
    fused = make_optimizer(name, fused_params, 1e-3)
    plain = type(fused)(plain_params, lr=1e-3, foreach=False)
    _run(fused, fused_params, grads)
    _run(plain, plain_params, grads)
    for a, b in zip(fused_params, plain_params):
        torch.testing.assert_close(a.detach(), b.detach(), rtol=1e-6, atol=1e-7)


def test_fused_resumes_a_state_saved_by_the_single_tensor_adam():
    """Checkpoints written before the fused kernel hold the single-tensor optimiser's state."""
    grads = _grads(20)
    plain_params = _params(0)
    plain = torch.optim.Adam(plain_params, lr=1e-3, foreach=False)
    _run(plain, plain_params, grads[:10])
    resumed_params = [torch.nn.Parameter(p.detach().clone()) for p in plain_params]
    resumed = make_optimizer("adam", resumed_params, 1e-3)
    resumed.load_state_dict(copy.deepcopy(plain.state_dict()))  # as read from a checkpoint file
    _run(plain, plain_params, grads[10:])
    _run(resumed, resumed_params, grads[10:])
    for a, b in zip(resumed_params, plain_params):
        torch.testing.assert_close(a.detach(), b.detach(), rtol=1e-6, atol=1e-7)
