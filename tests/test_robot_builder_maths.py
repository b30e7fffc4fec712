"""The maths robots/build.py fits our models with: merged inertia (parallel axis theorem), principal axes,
shapes fitted to mesh vertices and the sole's contact spheres; and the build CLI's bad input."""
from __future__ import annotations

import numpy as np
import pytest

from robots.fitting import fit_box, fit_capsule, sole_spheres, Sole
from robots.inertia import MassProps, combine
from robots.spatial import quat_to_mat


def test_combine_uses_the_parallel_axis_theorem():
    # two 1 kg points at x = +-1: com at 0, I = diag(0, 2, 2) (m d^2 about y and z, none about x)
    point = np.zeros((3, 3))
    merged = combine([MassProps(1.0, np.array([1.0, 0, 0]), point), MassProps(1.0, np.array([-1.0, 0, 0]), point)])
    assert merged.mass == 2.0 and merged.com == pytest.approx(np.zeros(3))
    assert merged.inertia == pytest.approx(np.diag([0.0, 2.0, 2.0]))
    # a 3 kg rod along z (own I = diag(1, 1, 0)) 0.5 m up z, and a 1 kg point at the origin:
    # com z = 3 * 0.5 / 4 = 0.375; about x: 1 + 3 * 0.125^2 + 1 * 0.375^2 = 1.1875; about z: 0
    rod = MassProps(3.0, np.array([0, 0, 0.5]), np.diag([1.0, 1.0, 0.0]))
    merged = combine([rod, MassProps(1.0, np.zeros(3), point)])
    assert merged.com == pytest.approx([0, 0, 0.375])
    assert merged.inertia[0, 0] == pytest.approx(1.1875)
    assert merged.inertia[2, 2] == pytest.approx(0.0)


def test_principal_axes_reproduce_the_tensor():
    # principal moments (1, 2, 3) about axes rotated 90 deg about z: tensor diag(2, 1, 3)
    props = MassProps.from_principal(1.0, np.zeros(3), [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], [1, 2, 3])
    assert props.inertia == pytest.approx(np.diag([2.0, 1.0, 3.0]))
    moments, quat = props.principal()
    rot = quat_to_mat(quat)
    assert rot @ np.diag(moments) @ rot.T == pytest.approx(props.inertia)


def test_fitted_shapes_cover_their_vertices():
    rng = np.random.default_rng(0)
    # a cylinder of radius 0.05 along x from 0 to 0.4: capsule along x, radius 0.05, ends 0.05 inside
    t, phi = rng.uniform(0, 0.4, 2000), rng.uniform(0, 2 * np.pi, 2000)
    pts = np.stack([t, 0.05 * np.cos(phi), 0.05 * np.sin(phi)], axis=1)
    cap = fit_capsule(pts)
    ends = cap.fromto.reshape(2, 3)
    assert cap.size[0] == pytest.approx(0.05, abs=2e-3)
    assert sorted(ends[:, 0]) == pytest.approx([0.05, 0.35], abs=2e-3)
    assert np.abs(ends[:, 1:]).max() < 2e-3
    box = fit_box(pts)
    assert box.size == pytest.approx((0.2, 0.05, 0.05), abs=1e-3) and box.pos == pytest.approx([0.2, 0, 0], abs=1e-3)
    spheres = sole_spheres(Sole(-0.04, 0.12, -0.05, 0.03, 0.025), 0.015, rows=3)
    assert len(spheres) == 6
    assert all(s.pos[2] - s.size[0] == pytest.approx(-0.04) for s in spheres)


def test_build_cli_needs_a_known_robot(capsys):
    from robots.build import main

    with pytest.raises(SystemExit):
        main(["--reference", "nowhere.xml", "--out", "robots/g2/g2.xml"])
    assert "['g1', 'h1']" in capsys.readouterr().err
