"""VBComPolicy: composition of synthetic networks, exported TorchScript equality, checkpoint pairing errors."""
from types import SimpleNamespace

import pytest
import torch
from torch import nn

from vbcom.export import export_vbcom, load_exported
from vbcom.vbcom_policy import VBComPolicy

A, H = 4, 3
P = 3 + 3 * A + 6  # frame [c, q-q0, qd, omega, g, a_prev]
M = 6  # heightmap cells


class Actor(nn.Module):
    def __init__(self, vision: bool):
        super().__init__()
        self.vision = vision
        self.net = nn.Sequential(nn.Linear(P + (M if vision else 0), 16), nn.ELU(), nn.Linear(16, A))

    def forward(self, proprio: torch.Tensor, proprio_history: torch.Tensor, heightmap: torch.Tensor) -> torch.Tensor:
        x = torch.cat([proprio, heightmap], dim=1) if self.vision else proprio
        return self.net(x)


class Estimator(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(H * P, 16), nn.ELU(), nn.Linear(16, 1))

    def forward(self, proprio_history: torch.Tensor) -> torch.Tensor:
        return self.net(proprio_history).squeeze(-1)


class Const(nn.Module):
    def __init__(self, value):
        super().__init__()
        self.value = value

    def forward(self, proprio: torch.Tensor, proprio_history: torch.Tensor, heightmap: torch.Tensor) -> torch.Tensor:
        return torch.full((proprio.shape[0], A), self.value)


def _loaded(kind, robot="g1", period=50, regularisation_scale=1.0):
    cfg = {"train": {"estimators": {"switch_period": period}},
           "env": {"observations": {"scales": {"dof_vel": 0.05}}}}
    return SimpleNamespace(robot=robot, policy_type=kind, cfg=cfg, obs_dims=SimpleNamespace(num_actions=A),
                           actor=Actor(kind == "vision"), return_estimator=Estimator(),
                           regularisation_scale=regularisation_scale)


def _inputs(steps, n, seed=0):
    g = torch.Generator().manual_seed(seed)
    proprio = torch.zeros(n, P)
    for _ in range(steps):  # a random walk so the estimates drift and cross
        proprio = 0.9 * proprio + 0.6 * torch.randn(n, P, generator=g)
        hist = torch.cat([proprio] * H, dim=1)
        yield proprio, hist, torch.randn(n, M, generator=g)


def test_actions_follow_the_choice_and_period_comes_from_the_checkpoint():
    torch.manual_seed(0)
    pol = VBComPolicy.from_loaded(_loaded("vision", period=7), _loaded("blind", period=7), num_envs=3)
    assert pol.rule.period == 7 and pol.qd_start == 3 + A and pol.qd_stop == 3 + 2 * A
    pol.vision_actor, pol.blind_actor = Const(1.0), Const(-1.0)
    for inp in _inputs(40, 3):
        act = pol(*inp)
        use_v = pol.diagnostics()["use_vision"]
        assert torch.equal(act[:, 0], torch.where(use_v, 1.0, -1.0))


def test_joint_speed_guard_reads_rad_per_s_from_the_frame():
    pol = VBComPolicy.from_loaded(_loaded("vision"), _loaded("blind"), num_envs=1, max_joint_speed=10.0, period=1)
    pol.vision_estimator = Shift(-1.0)
    # on a 1-column "history" of 1.0: G_b = 1, G_v = 0 -> the rule wants blind
    pol.blind_estimator = Shift(0.0)
    proprio = torch.zeros(1, P)
    proprio[0, 3 + A] = 0.6  # scaled qd: 0.6 / 0.05 = 12 rad/s > 10 -> guard on
    hist = torch.tensor([[1.0]])
    pol(proprio, hist, torch.zeros(1, M))
    assert pol.diagnostics()["use_vision"].tolist() == [True]
    proprio[0, 3 + A] = 0.45  # 9 rad/s: the switch to blind goes through
    pol(proprio, hist, torch.zeros(1, M))
    assert pol.diagnostics()["use_vision"].tolist() == [False]


class Shift(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.d = d

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.sum(1) + self.d


def test_exported_composite_matches_python_module(tmp_path):
    torch.manual_seed(3)
    pol = VBComPolicy.from_loaded(_loaded("vision"), _loaded("blind"), num_envs=4, period=5, alpha=0.05)
    path = export_vbcom(pol, tmp_path / "vbcom.pt")
    scripted = load_exported(path)
    choices = []
    for step, inp in enumerate(_inputs(200, 4, seed=1)):
        if step == 120:  # an episode end for two robots
            ids = torch.tensor([0, 2])
            pol.reset(ids)
            scripted.reset(ids)
        a_py, a_ts = pol(*inp), scripted(*inp)
        d_py, d_ts = pol.diagnostics(), scripted.diagnostics()
        assert torch.allclose(a_py, a_ts, atol=1e-6)
        assert torch.equal(d_py["use_vision"], d_ts["use_vision"])
        assert torch.allclose(d_py["g_v_smooth"], d_ts["g_v_smooth"], atol=1e-6)
        choices.append(d_py["use_vision"])
    choices = torch.stack(choices)
    assert choices.any() and not choices.all()  # both policies were chosen: the comparison is not trivial


def test_bad_checkpoint_pairs_name_expected_and_found():
    with pytest.raises(ValueError, match="different robots.*'g1'.*'h1'"):
        VBComPolicy.from_loaded(_loaded("vision", "g1"), _loaded("blind", "h1"))
    with pytest.raises(ValueError, match="blind checkpoint: expected policy_type in \\['blind'\\], found 'vision'"):
        VBComPolicy.from_loaded(_loaded("vision"), _loaded("vision"))
    with pytest.raises(ValueError, match="vision checkpoint: expected .*'vision'.*found 'blind'"):
        VBComPolicy.from_loaded(_loaded("blind"), _loaded("blind"))
    with pytest.raises(ValueError, match="unknown switching option.*valid options"):
        VBComPolicy.from_loaded(_loaded("vision"), _loaded("blind"), aplha=0.1)


def test_estimators_of_different_switch_periods_are_refused():
    # G_v over T = 5 steps and G_b over T = 50 steps are different quantities: comparing them is meaningless
    with pytest.raises(ValueError, match="vision checkpoint was trained with T = 5, the blind one with T = 50"):
        VBComPolicy.from_loaded(_loaded("vision", period=5), _loaded("blind", period=50))


def test_estimators_on_different_reward_scales_are_flagged():
    # vision trained with its penalties x0.28, blind x0.21: the blind estimate is inflated, say so (a warning:
    # the pair still composes); within 2 % of each other nothing is said
    with pytest.warns(UserWarning, match="different reward scales.*x0.28.*x0.21.*pin_scale"):
        VBComPolicy.from_loaded(_loaded("vision", regularisation_scale=0.28), _loaded("blind", regularisation_scale=0.21))
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        VBComPolicy.from_loaded(_loaded("vision", regularisation_scale=0.28), _loaded("blind", regularisation_scale=0.2795))


@pytest.mark.parametrize("reg, saved, expected", [
    ({"enabled": False, "initial_scale": 0.05}, {"scale": 0.3}, 1.0),  # no curriculum: the paper's full weights
    ({"enabled": True, "initial_scale": 0.05}, {"scale": 0.3}, 0.3),  # where the run's curriculum stood
    ({"enabled": True, "initial_scale": 0.05}, None, 0.05),  # enabled, never saved: where it starts
    ({"enabled": True, "initial_scale": 0.05, "pin_scale": 0.28}, {"scale": 0.3}, 0.28),  # the pin wins
])
def test_a_checkpoints_regularisation_scale(reg, saved, expected):
    from vbcom.checkpoint import LoadedPolicy

    cfg = {"env": {"rewards": {"regularisation_curriculum": reg}}}
    curriculum = {"regularisation_curriculum": saved} if saved else {}
    loaded = LoadedPolicy(path=None, robot="g1", policy_type="vision", cfg=cfg, obs_dims=None, iteration=0,
                          actor=None, return_estimator=None, env_curriculum=curriculum)
    assert loaded.regularisation_scale == expected
