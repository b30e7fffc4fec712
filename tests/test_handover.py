"""Handover training (vbcom/handover.py): a frozen partner drives random stretches of the learner's episodes,
and those steps reach neither the policy gradient nor the return estimator."""
from __future__ import annotations

import pytest
import torch

from fake_env import FakeParkourEnv
from vbcom.config import HandoverCfg, PolicyCfg, TrainCfg, learning_dict
from vbcom.handover import HandoverSchedule, learner_advantages, partner_free_windows
from vbcom.runner import VBComRunner

SMALL = dict(actor_hidden_dims=[32, 32], critic_hidden_dims=[32], terrain_encoder_dims=[16, 8],
             velocity_estimator_dims=[16], return_estimator_dims=[16])
ENVS, STEPS, T = 64, 16, 4


def _runner(policy_type: str, handover: HandoverCfg | None = None, seed: int = 0, **algorithm) -> VBComRunner:
    torch.manual_seed(seed)
    env = FakeParkourEnv(num_envs=ENVS, seed=seed)
    train = TrainCfg(num_steps_per_env=STEPS, precision="float32")
    train.estimators.switch_period = T
    for key, value in algorithm.items():
        setattr(train.algorithm, key, value)
    if handover is not None:
        train.handover = handover
    resolved = learning_dict(train, PolicyCfg(type=policy_type, **SMALL), robot="fake", num_envs=ENVS)
    return VBComRunner(env, resolved, log_dir=None)


@pytest.fixture(scope="module")
def partner_file(tmp_path_factory):
    """A blind policy of the fake robot (untrained, other weights than any learner here)."""
    path = tmp_path_factory.mktemp("partner") / "blind.pt"
    _runner("blind", seed=7).save(path)
    return path


def test_schedule_gives_the_partner_its_share_in_stretches_of_the_mean_length():
    torch.manual_seed(0)
    n, steps = 4000, 400
    schedule = HandoverSchedule(n, partner_share=0.3, mean_partner_steps=20)
    no_reset = torch.zeros(n, dtype=torch.bool)
    owners = []
    for _ in range(steps):
        owners.append(schedule.partner.clone())
        schedule.advance(no_reset)
    owners = torch.stack(owners)  # (steps, n)
    assert abs(owners.float().mean().item() - 0.3) < 0.01
    # stretches of the partner that start and end inside the record: geometric with mean 20
    starts = owners[1:] & ~owners[:-1]
    ends = ~owners[1:] & owners[:-1]
    assert abs(starts.sum().item() / ends.sum().item() - 1.0) < 0.02
    lengths = owners.float().sum().item() / ends.sum().item()  # steps per stretch
    assert 19.0 < lengths < 21.0


def test_schedule_draws_a_new_owner_at_an_episode_start():
    torch.manual_seed(1)
    n = 20000
    schedule = HandoverSchedule(n, partner_share=0.25, mean_partner_steps=10 ** 6)  # stretches never end
    schedule.partner[:] = True
    dones = torch.zeros(n, dtype=torch.bool)
    dones[: n // 2] = True
    schedule.advance(dones)
    assert schedule.partner[n // 2:].all()  # not reset, stretch goes on
    assert abs(schedule.partner[: n // 2].float().mean().item() - 0.25) < 0.02


def test_schedule_refuses_a_share_its_stretches_cannot_give():
    with pytest.raises(ValueError, match="share / \\(1 - share\\) <= mean_partner_steps"):
        HandoverSchedule(4, partner_share=0.9, mean_partner_steps=2)
    with pytest.raises(ValueError, match="partner_share must lie in"):
        HandoverCfg(partner="x.pt", partner_share=1.0)


def test_partner_free_windows_by_hand():
    # one env, 8 steps, T = 2: partner at step 5, an episode ends at step 2
    partner = torch.tensor([0, 0, 0, 0, 0, 1, 0, 0], dtype=torch.bool).view(8, 1)
    dones = torch.tensor([0, 0, 1, 0, 0, 0, 0, 0]).view(8, 1)
    free = partner_free_windows(partner, dones, 2).view(-1).tolist()
    # step 3 sees 3..5 (partner at 5), 4 sees 4..6, 5 is the partner's; 2 ends its episode; 0, 1 stop at 2
    assert free == [True, True, True, False, False, False, True, True]


def test_learner_advantages_are_normalised_among_the_learner_steps_and_zero_for_the_partner():
    returns = torch.tensor([1.0, 2.0, 3.0, 100.0, 5.0]).view(5, 1, 1)
    values = torch.zeros(5, 1, 1)
    partner = torch.tensor([False, False, False, True, False]).view(5, 1)
    adv = learner_advantages(returns, values, partner).view(-1)
    own = torch.tensor([1.0, 2.0, 3.0, 5.0])
    expected = (own - own.mean()) / own.std()
    assert adv[3].item() == 0.0
    assert torch.allclose(adv[[0, 1, 2, 4]], expected, atol=1e-5)


def test_partner_drives_its_envs_and_gets_no_policy_gradient(partner_file):
    from vbcom.checkpoint import load_policy

    runner = _runner("vision", HandoverCfg(partner=str(partner_file), partner_share=0.4, mean_partner_steps=3))
    alg, env = runner.alg, runner.env
    partner = load_policy(partner_file)
    real_step, executed, expected = env.step, [], []

    def spy(actions):
        executed.append(actions.clone())
        return real_step(actions)

    env.step = spy
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(STEPS):
            expected.append(partner.act(obs))
            obs, rew, dones, extras = env.step(alg.act(obs))
            alg.process_env_step(obs, rew, dones, extras)
        alg.compute_returns(obs)
    mask = alg.partner_steps  # (STEPS, ENVS)
    assert 0.25 < mask.float().mean().item() < 0.55
    executed, expected = torch.stack(executed), torch.stack(expected)
    stored = alg.storage.actions
    assert torch.allclose(executed[mask], expected[mask])  # the partner's deterministic actions were executed
    assert torch.equal(executed[~mask], stored[~mask])  # the learner's own samples elsewhere
    assert not torch.allclose(stored[mask], expected[mask])  # the storage keeps the learner's samples
    adv = alg.storage.advantages.squeeze(-1)
    assert torch.all(adv[mask] == 0.0)
    assert abs(adv[~mask].mean().item()) < 1e-4 and abs(adv[~mask].std().item() - 1.0) < 1e-4
    history, _targets = alg.return_batch()
    free = partner_free_windows(mask, alg.storage.dones.squeeze(-1), T)[: STEPS - T]
    assert history.shape[0] == int(free.sum())  # the first rollout's complete windows without a partner step
    losses = alg.update()
    assert losses["handover_partner_share"] == pytest.approx(mask.float().mean().item())


def test_handover_refuses_a_per_minibatch_normalisation(partner_file):
    with pytest.raises(ValueError, match="normalize_advantage_per_mini_batch false"):
        _runner("vision", HandoverCfg(partner=str(partner_file)), normalize_advantage_per_mini_batch=True)


def test_handover_refuses_a_missing_file_and_another_robot(tmp_path, partner_file):
    with pytest.raises(ValueError, match="train.handover.partner: checkpoint not found"):
        _runner("vision", HandoverCfg(partner=str(tmp_path / "none.pt")))
    from vbcom.checkpoint import load_checkpoint

    ckpt = load_checkpoint(partner_file)
    ckpt["meta"]["robot"] = "h1"
    torch.save(ckpt, tmp_path / "h1.pt")
    with pytest.raises(ValueError, match="is a h1 policy; this run trains fake"):
        _runner("vision", HandoverCfg(partner=str(tmp_path / "h1.pt")))


def test_blind_run_with_a_vision_partner_on_the_real_env(tmp_path):
    """A blind learner takes over from a vision partner when the env computes the partner's heightmap; its
    checkpoints still describe a blind policy (no heightmap), so it resumes a blind file trained without one."""
    from tiny_checkpoint import SMALL as TINY, tiny_checkpoint
    from envs.parkour_env import ParkourEnv
    from vbcom.checkpoint import load_checkpoint, load_policy
    from vbcom.config import compose, experiment_from_dict

    vision = tiny_checkpoint("g1", "vision", tmp_path / "vision.pt", 0)
    blind = tiny_checkpoint("g1", "blind", tmp_path / "blind.pt", 1)
    sets = TINY + [f"train.handover.partner={vision}", "env.heightmap_enabled=true", "train.num_steps_per_env=8",
                   "train.handover.partner_share=0.5", "train.handover.mean_partner_steps=4"]
    resolved = compose("g1", "blind", run={"num_envs": 4}, overrides=sets)
    exp = experiment_from_dict(resolved)
    torch.manual_seed(0)
    env = ParkourEnv(exp.env, exp.robot, num_envs=4, seed=0)
    assert "heightmap" in env.get_observations().keys()
    runner = VBComRunner(env, resolved, log_dir=None)
    runner.load(blind)  # a blind file of an env without heightmap: the same observation sizes
    runner.learn(1)
    assert runner.alg.partner_steps.any() and not runner.alg.partner_steps.all()
    runner.save(tmp_path / "after.pt")
    assert load_checkpoint(tmp_path / "after.pt")["meta"]["obs_dims"]["heightmap"] == 0
    assert load_policy(tmp_path / "after.pt").policy_type == "blind"
