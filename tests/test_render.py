"""Rendering: a frame of one robot with the terrain is an (H, W, 3) uint8 image with content, shows that
sim's own obstacle, and frames become a video file; skipped (with the reason) where no OpenGL exists."""
from __future__ import annotations

import numpy as np
import pytest

from envs.backend import MujocoBatchBackend
from envs.render import RenderUnavailable, RobotRenderer, record
from envs.scene import build_scene
from envs.sim_config import SimCfg
from envs.terrain import Terrain, TerrainCfg

ROBOT_XML = """
<mujoco model="toy">
  <worldbody>
    <body name="pelvis" pos="0 0 0.6">
      <freejoint name="floating_base"/>
      <geom type="box" size="0.1 0.15 0.2" mass="5" rgba="0.2 0.4 0.9 1" contype="2" conaffinity="1"/>
    </body>
  </worldbody>
</mujoco>
"""
W, H = 96, 64


@pytest.fixture(scope="module")
def backend(tmp_path_factory):
    path = tmp_path_factory.mktemp("robot") / "toy.xml"
    path.write_text(ROBOT_XML)
    terrain = Terrain(TerrainCfg(num_rows=2, num_cols=2, terrain_proportions={"flat": 1.0}, max_init_level=1))
    model = build_scene(path, terrain, SimCfg()).model
    be = MujocoBatchBackend(model, 2, 1)
    q = np.tile(model.qpos0, (2, 1))
    q[:, 0:3] = [2.0, 2.0, 0.6]
    be.reset(np.arange(2), q, np.zeros((2, model.nv)))
    return be


def _renderer(backend, sim):
    try:
        return RobotRenderer(backend, sim=sim, track_body="pelvis", width=W, height=H, distance=2.5, azimuth=0.0,
                             elevation=-10.0)
    except RenderUnavailable as err:
        pytest.skip(f"rendering unavailable here: {err}")


def test_frame_shape_and_content(backend):
    with _renderer(backend, 0) as r:
        img = r.frame()
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    assert img.std() > 5.0  # not a constant image: sky, floor and robot


def test_frame_shows_that_sims_obstacle(backend):
    """Sim 1 places its obstacle right behind the robot, between it and the camera (azimuth 0 looks
    along +x from the -x side): the centre of its frame turns the obstacle's orange."""
    backend.mocap_pos[1, 0] = [1.2, 2.0, 0.8]
    backend.step(1)
    with _renderer(backend, 0) as r0:
        free = r0.frame()
    with _renderer(backend, 1) as r1:
        blocked = r1.frame()
    centre = (slice(H // 2 - 4, H // 2 + 4), slice(W // 2 - 4, W // 2 + 4))
    r, g, b = (blocked[centre].astype(float).mean(axis=(0, 1)))
    assert r > g > b and r > 100  # the box's rgba (0.85, 0.35, 0.2)
    assert not np.array_equal(free[centre], blocked[centre])


def test_record_writes_a_readable_video(backend, tmp_path):
    import imageio.v2 as imageio

    with _renderer(backend, 0) as r:
        frames = []
        for _ in range(3):
            backend.step(4)
            frames.append(r.frame())
    with pytest.warns(UserWarning) if not _ffmpeg() else _nullcontext():
        path = record(frames, tmp_path / "clip.mp4", fps=25)
    assert path.is_file() and path.stat().st_size > 0
    back = imageio.mimread(path)
    assert len(back) == 3 and back[0].shape[:2] == (H, W)


def test_record_rejects_bad_frames(tmp_path):
    with pytest.raises(ValueError, match="no frames"):
        record([], tmp_path / "a.gif")
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        record([np.zeros((4, 4), np.uint8)], tmp_path / "a.gif")
    with pytest.raises(ValueError, match="unsupported video format '.avi'"):
        record([np.zeros((4, 4, 3), np.uint8)], tmp_path / "a.avi")


def _ffmpeg() -> bool:
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_collision_group_geoms_are_drawn(tmp_path):
    """Our robots keep primitive collision geoms in group 3 (hidden by MuJoCo's default visual options);
    they are the only shape of pelvis, torso and feet, so a frame must show them: a pure green group-3
    box tracked at the image centre colours the centre green."""
    path = tmp_path / "green.xml"
    path.write_text(ROBOT_XML.replace('rgba="0.2 0.4 0.9 1"', 'rgba="0 1 0 1" group="3"'))
    terrain = Terrain(TerrainCfg(num_rows=2, num_cols=2, terrain_proportions={"flat": 1.0}, max_init_level=1))
    model = build_scene(path, terrain, SimCfg()).model
    be = MujocoBatchBackend(model, 1, 1)
    q = model.qpos0.copy()[None]
    q[:, 0:3] = [2.0, 2.0, 0.6]
    be.reset(np.arange(1), q, np.zeros((1, model.nv)))
    with _renderer(be, 0) as r:
        img = r.frame().astype(int)
    centre = img[H // 2 - 3:H // 2 + 3, W // 2 - 3:W // 2 + 3].reshape(-1, 3).mean(axis=0)
    assert centre[1] > centre[0] + 60 and centre[1] > centre[2] + 60, centre
