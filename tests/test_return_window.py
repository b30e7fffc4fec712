"""Return-estimator targets that span their whole window [t, t + T] across rollouts (vbcom.return_window)."""
from __future__ import annotations

import pytest
import torch

from vbcom.return_window import ReturnWindow

L, N, D = 24, 2, 3
LAM, GAMMA = 0.95, 0.99  # the default lambda: lambda^50 = 0.08, so T = 50 and 100 differ visibly


def _stream(steps: int):
    """A scripted stream longer than a rollout: returns, rewards, dones (steps, N); env 1 has episode ends."""
    t = torch.arange(steps, dtype=torch.float32)
    returns = torch.stack([torch.sin(0.3 * t) + 0.01 * t, torch.cos(0.2 * t)], dim=1)
    rewards = torch.stack([0.1 * (t % 7), 1.0 + 0.05 * t], dim=1)
    dones = torch.zeros(steps, N)
    ends = [e for e in (30, 95, 131) if e < steps]
    dones[ends, 1] = 1.0
    history = torch.stack([t, t + 0.5], dim=1)[..., None].expand(steps, N, D).clone()  # step index as history
    return returns, rewards, dones, history


def _by_hand(values, dones, t, env, horizon, weight):
    """sum_k w(k) v_{t+k} over k = 0..T, stopping after a done; for lambda targets normalised by sum w(k)."""
    num, den = 0.0, 0.0
    for k in range(horizon + 1):
        num += weight(k) * float(values[t + k, env])
        den += weight(k)
        if dones[t + k, env]:
            break
    return num, den


@pytest.mark.parametrize("kind", ["td_lambda", "mc"])
def test_targets_span_the_whole_window_for_every_period(kind):
    iterations = 7
    returns, rewards, dones, history = _stream(iterations * L)
    seen = {}
    for horizon in (1, 5, 50, 100):
        window = ReturnWindow(kind, horizon, L, N, D, lam=LAM, gamma=GAMMA)
        targets = {}
        for it in range(iterations):
            sl = slice(it * L, (it + 1) * L)
            ready = window.push(history[sl], returns[sl], rewards[sl], dones[sl])
            count = (it + 1) * L
            assert ready == max(0, min(L, count - horizon))  # the steps whose T later steps now exist
            hist, tgt = window.batch()
            steps = hist[:, 0, 0].long().tolist()
            assert steps == list(range(count - horizon - ready, count - horizon))
            for i, step in enumerate(steps):
                targets[step] = tgt[i].clone()  # batch() returns views of the window
        assert len(targets) == iterations * L - horizon  # every step once its window is complete
        for step, got in targets.items():
            for env in range(N):
                if kind == "td_lambda":
                    num, den = _by_hand(returns, dones, step, env, horizon, lambda k: LAM**k)
                    expected = num / den
                else:
                    expected, _ = _by_hand(rewards, dones, step, env, horizon, lambda k: GAMMA**k)
                assert float(got[env]) == pytest.approx(expected, rel=1e-5, abs=1e-5), (horizon, step, env)
        seen[horizon] = torch.stack([targets[s] for s in range(iterations * L - 100)])
    for a in seen:
        for b in seen:
            if a < b:  # the period ablation does not collapse: each T gives other targets
                assert float((seen[a] - seen[b]).abs().max()) > 1e-2, (a, b)


def test_a_step_at_the_end_of_a_rollout_gets_its_full_window():
    # the last step of the first rollout, T = 50: all of its 51 terms, not G_t alone
    returns, rewards, dones, history = _stream(4 * L)
    dones.zero_()
    window = ReturnWindow("td_lambda", 50, L, N, D, lam=LAM, gamma=GAMMA)
    got = {}
    for it in range(4):
        sl = slice(it * L, (it + 1) * L)
        window.push(history[sl], returns[sl], rewards[sl], dones[sl])
        hist, tgt = window.batch()
        got.update({int(s): float(tgt[i, 0]) for i, s in enumerate(hist[:, 0, 0])})
    weights = [LAM**k for k in range(51)]
    expected = sum(w * float(returns[23 + k, 0]) for k, w in enumerate(weights)) / sum(weights)
    assert float(got[23]) == pytest.approx(expected, rel=1e-5)
    assert abs(expected - float(returns[23, 0])) > 0.1


def test_rollouts_of_the_wrong_length_are_refused():
    window = ReturnWindow("td_lambda", 5, L, N, D, lam=LAM, gamma=GAMMA)
    returns, rewards, dones, history = _stream(L + 1)
    with pytest.raises(ValueError, match="a rollout must be \\(24, N\\)"):
        window.push(history, returns, rewards, dones)


def test_the_return_estimator_trains_once_steps_have_complete_windows():
    # fake env, 16-step rollouts, T = 20: nothing complete after one rollout, 12 steps after two, 16 after
    from fake_env import FakeParkourEnv
    from vbcom.config import PolicyCfg, TrainCfg, learning_dict
    from vbcom.runner import VBComRunner

    torch.manual_seed(0)
    env = FakeParkourEnv(num_envs=8, seed=0)
    train = TrainCfg(num_steps_per_env=16, precision="float32")
    train.estimators.switch_period = 20
    small = dict(actor_hidden_dims=[16], critic_hidden_dims=[16], terrain_encoder_dims=[8],
                 velocity_estimator_dims=[16], return_estimator_dims=[16])
    alg = VBComRunner(env, learning_dict(train, PolicyCfg(type="vision", **small), robot="fake", num_envs=8)).alg
    obs = env.get_observations()
    sizes, trained = [], []
    for _ in range(3):
        with torch.inference_mode():
            for _ in range(16):
                obs, rew, dones, extras = env.step(alg.act(obs))
                alg.process_env_step(obs, rew, dones, extras)
            alg.compute_returns(obs)
        sizes.append(alg.return_batch()[0].shape[0])
        trained.append("return_estimator" in alg.update())
    assert sizes == [0, 12 * 8, 16 * 8]
    assert trained == [False, True, True]
