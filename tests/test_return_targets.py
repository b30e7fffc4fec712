"""Return-estimator targets against values worked out by hand (see the comments for each number)."""
from __future__ import annotations

import pytest
import torch

from vbcom.return_targets import compute_return_targets, lambda_return_targets, monte_carlo_targets

# Two envs, rollout of L = 4 steps (time-major (L, N)).
# env 0: episode ends at step 1 (done[1] = 1), so windows starting at 0 or 1 stop after step 1.
# env 1: no episode end; every window that is long enough leaves the rollout.
G = torch.tensor([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0], [4.0, 40.0]])
DONES = torch.tensor([[0, 0], [1, 0], [0, 0], [0, 0]], dtype=torch.uint8)
LAST_V = torch.tensor([7.0, 100.0])  # V(s_L), the value after the rollout
LAM = 0.5


def test_lambda_return_t1_by_hand():
    # window [t, t+1], weights 1 and 0.5, renormalised over the terms used
    expected = torch.tensor(
        [
            [(1 + 0.5 * 2) / 1.5, (10 + 0.5 * 20) / 1.5],
            [2.0, (20 + 0.5 * 30) / 1.5],  # env 0: done at step 1 keeps G_1 only
            [(3 + 0.5 * 4) / 1.5, (30 + 0.5 * 40) / 1.5],
            [4.0, 40.0],  # the window leaves the rollout: truncated to G_3
        ]
    )
    got = lambda_return_targets(G, DONES, horizon=1, lam=LAM)
    torch.testing.assert_close(got, expected)


def test_lambda_return_t5_by_hand():
    # window [t, t+5]; inside a 4-step rollout every window is cut by the episode end or the rollout end
    expected = torch.tensor(
        [
            [(1 + 0.5 * 2) / 1.5, (10 + 0.5 * 20 + 0.25 * 30 + 0.125 * 40) / 1.875],
            [2.0, (20 + 0.5 * 30 + 0.25 * 40) / 1.75],
            [(3 + 0.5 * 4) / 1.5, (30 + 0.5 * 40) / 1.5],
            [4.0, 40.0],
        ]
    )
    got = lambda_return_targets(G, DONES, horizon=5, lam=LAM)
    torch.testing.assert_close(got, expected)


def test_lambda_return_bootstrapped_with_last_value_by_hand():
    # missing terms n >= L are replaced by V(s_L); windows cut by an episode end get no bootstrap
    t1 = lambda_return_targets(G, DONES, horizon=1, lam=LAM, beyond_rollout="last_value", last_values=LAST_V)
    assert t1[3, 0].item() == pytest.approx((4 + 0.5 * 7) / 1.5)
    assert t1[3, 1].item() == pytest.approx((40 + 0.5 * 100) / 1.5)
    assert t1[1, 0].item() == pytest.approx(2.0)
    t5 = lambda_return_targets(G, DONES, horizon=5, lam=LAM, beyond_rollout="last_value", last_values=LAST_V)
    # env 0, t = 2: G_2, G_3 inside; k = 2..5 missing with weights .25+.125+.0625+.03125 = .46875
    assert t5[2, 0].item() == pytest.approx((3 + 0.5 * 4 + 0.46875 * 7) / (1.5 + 0.46875))
    # env 1, t = 0: G_0..G_3 inside (32.5 weighted, 1.875 weight), k = 4, 5 missing: .0625 + .03125
    assert t5[0, 1].item() == pytest.approx((32.5 + 0.09375 * 100) / (1.875 + 0.09375))
    # env 0, t = 0: the episode ends inside the rollout, nothing is bootstrapped
    assert t5[0, 0].item() == pytest.approx(2 / 1.5)


def test_monte_carlo_by_hand():
    rewards = torch.tensor([[1.0, 1.0], [1.0, 2.0], [2.0, 3.0], [2.0, 4.0]])
    gamma = 0.9
    t1 = monte_carlo_targets(rewards, DONES, horizon=1, gamma=gamma)
    expected_t1 = torch.tensor([[1 + 0.9 * 1, 1 + 0.9 * 2], [1.0, 2 + 0.9 * 3], [2 + 0.9 * 2, 3 + 0.9 * 4], [2.0, 4.0]])
    torch.testing.assert_close(t1, expected_t1)
    t5 = monte_carlo_targets(rewards, DONES, horizon=5, gamma=gamma)
    expected_t5 = torch.tensor(
        [
            [1.9, 1 + 0.9 * 2 + 0.81 * 3 + 0.729 * 4],
            [1.0, 2 + 0.9 * 3 + 0.81 * 4],
            [3.8, 3 + 0.9 * 4],
            [2.0, 4.0],
        ]
    )
    torch.testing.assert_close(t5, expected_t5)


@pytest.mark.parametrize("horizon", [1, 5, 50, 100])
@pytest.mark.parametrize("kind", ["td_lambda", "mc"])
def test_every_ablation_period_works_on_24_step_rollouts(horizon, kind):
    gen = torch.Generator().manual_seed(0)
    returns = torch.randn(24, 8, generator=gen)
    dones = (torch.rand(24, 8, generator=gen) < 0.1).to(torch.uint8)
    out = compute_return_targets(
        kind, returns=returns, rewards=returns, dones=dones, last_values=torch.zeros(8),
        horizon=horizon, lam=0.95, gamma=0.99,
    )
    assert out.shape == (24, 8) and torch.isfinite(out).all()
    # the last step's window holds only itself (truncated), for either target
    torch.testing.assert_close(out[-1], returns[-1])


def test_lambda_one_is_a_plain_average():
    returns = torch.tensor([[2.0], [4.0], [6.0]])
    dones = torch.zeros(3, 1, dtype=torch.uint8)
    got = lambda_return_targets(returns, dones, horizon=50, lam=1.0)
    torch.testing.assert_close(got, torch.tensor([[4.0], [5.0], [6.0]]))


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="unknown return target 'bogus'"):
        compute_return_targets("bogus", returns=G, rewards=G, dones=DONES, last_values=LAST_V,
                               horizon=1, lam=0.5, gamma=0.9)
    with pytest.raises(ValueError, match="beyond_rollout"):
        lambda_return_targets(G, DONES, horizon=1, lam=0.5, beyond_rollout="wrap")
    with pytest.raises(ValueError, match="last_values"):
        lambda_return_targets(G, DONES, horizon=1, lam=0.5, beyond_rollout="last_value")
