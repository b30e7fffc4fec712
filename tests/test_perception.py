"""Perception deficiency: each noise at level 0 and 1 against its definition, the delay, modes, bad input."""
import pytest
import torch

from envs.perception import NOISES, HeightmapDelay, Perception, PerceptionCfg
from robots.configclass import ConfigError, from_dict

NX, NY = 24, 15  # 1.2 m x 0.7 m at 0.05 m


def _maps(n=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    return -0.7 + 0.05 * torch.rand(n, NX * NY, generator=g)


@pytest.mark.parametrize("name", sorted(NOISES))
def test_level_zero_leaves_map_unchanged(name):
    h = _maps()
    out = NOISES[name](h, 0.0, (NX, NY), torch.Generator().manual_seed(1), scale=1.0, floor=torch.full((64,), -0.7))
    assert torch.equal(out, h)


def test_gaussian_level_one_std_is_scale_and_training_level_is_tenth():
    h = _maps(n=400)
    g = torch.Generator().manual_seed(2)
    d1 = NOISES["gaussian"](h, 1.0, (NX, NY), g, scale=0.8) - h
    d01 = NOISES["gaussian"](h, 0.1, (NX, NY), g, scale=0.8) - h
    assert abs(d1.std().item() - 0.8) < 0.01
    assert abs(d1.mean().item()) < 0.01
    assert abs(d01.std().item() - 0.08) < 0.001


def test_forward_shift_replaces_the_front_band():
    h = torch.full((3, NX * NY), -0.7)
    g = torch.Generator().manual_seed(3)
    # level 0.25 of 24 rows -> the 6 rows ix = 18..23 (the farthest ahead) are noise, the others untouched
    out = NOISES["forward"](h, 0.25, (NX, NY), g, scale=0.5).reshape(3, NX, NY)
    assert torch.equal(out[:, :18], torch.full((3, 18, NY), -0.7))
    assert (out[:, 18:] != -0.7).all()
    full = NOISES["forward"](_maps(n=200), 1.0, (NX, NY), g, scale=0.5)
    # the whole map replaced by N(-0.675 (map mean), 0.5^2): nothing of the clean map is left
    assert abs(full.std().item() - 0.5) < 0.01 and abs(full.mean().item() + 0.675) < 0.01


def test_lateral_shift_replaces_the_side_band():
    h = torch.full((2, NX * NY), -0.7)
    g = torch.Generator().manual_seed(4)
    # level 0.4 of 15 columns -> the 6 leftmost columns iy = 9..14
    out = NOISES["lateral"](h, 0.4, (NX, NY), g, scale=0.5).reshape(2, NX, NY)
    assert torch.equal(out[:, :, :9], torch.full((2, NX, 9), -0.7))
    assert (out[:, :, 9:] != -0.7).all()
    full = NOISES["lateral"](h, 1.0, (NX, NY), g, scale=0.5)
    assert (full != -0.7).all()


def test_floating_offsets_whole_map_by_level_times_scale():
    h = _maps(n=4)
    sign = torch.tensor([1.0, -1.0, 1.0, -1.0])
    out = NOISES["floating"](h, 1.0, (NX, NY), None, scale=0.3, sign=sign)
    assert torch.allclose(out - h, torch.tensor([0.3, -0.3, 0.3, -0.3]).unsqueeze(1).expand_as(h))
    half = NOISES["floating"](h, 0.5, (NX, NY), None, scale=0.3, sign=sign)
    assert torch.allclose((half - h)[:, 0], torch.tensor([0.15, -0.15, 0.15, -0.15]))


def test_zero_at_level_one_shows_featureless_ground_at_the_floor():
    # the map is terrain height - base height: the sensor off reads each robot's floor level everywhere
    # (an all-zeros map would be terrain at pelvis height, a wall)
    floor = torch.linspace(-0.8, -0.6, 64)
    out = NOISES["zero"](_maps(), 1.0, (NX, NY), torch.Generator().manual_seed(5), floor=floor)
    assert torch.equal(out, floor.unsqueeze(1).expand(64, NX * NY))
    with pytest.raises(ValueError, match="needs floor"):
        NOISES["zero"](_maps(), 1.0, (NX, NY), None)


def test_per_robot_levels():
    h = torch.full((2, NX * NY), -0.7)
    out = NOISES["forward"](h, torch.tensor([0.0, 1.0]), (NX, NY), torch.Generator().manual_seed(6))
    assert torch.equal(out[0], h[0]) and (out[1] != -0.7).all()


def test_delay_returns_the_map_from_delay_steps_ago():
    delay = HeightmapDelay(num_envs=3, map_dim=2, max_steps=5)
    delay.reset(delay=torch.tensor([0, 2, 5]))
    outs = [delay(torch.full((3, 2), float(t))) for t in range(8)]
    # robot 0 sees step t, robot 1 step max(t-2, 0), robot 2 step max(t-5, 0) (filled with its first map)
    for t, o in enumerate(outs):
        assert o[:, 0].tolist() == [t, max(t - 2, 0), max(t - 5, 0)]
    delay.reset(torch.tensor([1]), delay=torch.tensor([3]))  # new episode: no map of the old one leaks in
    o = [delay(torch.full((3, 2), 100.0 + t)) for t in range(5)]
    assert [x[1, 0].item() for x in o] == [100.0, 100.0, 100.0, 100.0, 101.0]


def test_training_mode_delay_steps_from_seconds():
    cfg = PerceptionCfg(mode="train", max_delay_s=0.5, train_gaussian_level=0.0)
    p = Perception(cfg, num_envs=200, map_shape=(NX, NY), dt=0.02, seed=0)
    assert p.delay.max_steps == 25
    assert int(p.delay.delay.min()) >= 0 and int(p.delay.delay.max()) <= 25
    assert len(set(p.delay.delay.tolist())) > 10  # robots draw different delays
    h = _maps(n=200)
    assert torch.equal(p.apply(h), h)  # first map after reset, noise off


def test_training_mode_adds_ten_percent_gaussian():
    p = Perception(PerceptionCfg(mode="train", max_delay_s=0.0), num_envs=300, map_shape=(NX, NY), dt=0.02)
    h = _maps(n=300)
    assert abs((p.apply(h) - h).std().item() - 0.1) < 0.005


def test_eval_mode_and_set_noise():
    p = Perception(PerceptionCfg(mode="eval", eval_noise="zero", eval_level=1.0), 4, (NX, NY), 0.02)
    floor = torch.tensor([-0.7, -0.75, -0.8, -0.72])
    assert torch.equal(p.apply(_maps(n=4), floor=floor), floor.unsqueeze(1).expand(4, NX * NY))
    p.set_noise("floating", 0.5)
    d = p.apply(_maps(n=4)) - _maps(n=4)
    assert torch.allclose(d.abs(), torch.full_like(d, 0.5))
    assert torch.equal(d[:, 0].sign(), p.sign)  # per-episode sign drawn at reset


def test_noisy_curriculum_level_follows_terrain_level():
    cfg = PerceptionCfg(mode="noisy_curriculum", max_delay_s=0.0, train_gaussian_level=0.0,
                        curriculum_noises=["floating"], curriculum_start=0.5, curriculum_max_level=0.8)
    p = Perception(cfg, 3, (NX, NY), 0.02)
    tl = torch.tensor([0.2, 0.75, 1.0])
    # levels: 0 below the start, 0.8 * (0.25 / 0.5) = 0.4, 0.8
    assert torch.allclose(p.curriculum_level(tl), torch.tensor([0.0, 0.4, 0.8]))
    d = (p.apply(_maps(n=3), tl) - _maps(n=3))[:, 0].abs()
    assert torch.allclose(d, torch.tensor([0.0, 0.4, 0.8]), atol=1e-6)
    with pytest.raises(ValueError, match="terrain_level"):
        p.apply(_maps(n=3), torch.tensor([0.0, 2.0, 1.0]))


def test_bad_input_names_the_valid_choices():
    with pytest.raises(ConfigError, match="valid noise types: \\['floating', 'forward', 'gaussian', 'lateral', 'zero'\\]"):
        from_dict(PerceptionCfg, {"mode": "eval", "eval_noise": "salt"})
    with pytest.raises(ConfigError, match="outside \\[0, 1\\]"):
        from_dict(PerceptionCfg, {"mode": "eval", "eval_level": 1.5})
    with pytest.raises(ConfigError, match="valid modes"):
        from_dict(PerceptionCfg, {"mode": "blurry"})
    p = Perception(PerceptionCfg(mode="eval"), 2, (NX, NY), 0.02)
    with pytest.raises(ValueError, match="valid noise types"):
        p.set_noise("fog", 0.3)
    with pytest.raises(ValueError, match="outside"):
        p.set_noise("gaussian", -0.1)
    with pytest.raises(ValueError, match="does not match"):
        p.apply(torch.zeros(2, 10))
