"""Offscreen RGB frames of one robot of the batch (terrain and its own dynamic obstacle visible), and
`record` to write them as a video.

The OpenGL context is chosen here rather than through mujoco.Renderer, because mujoco fixes its
default context when it is first imported: MUJOCO_GL if it names egl/osmesa/glfw, else EGL, then
OSMesa. With none available, `RenderUnavailable` says why (callers such as tests and play.py turn it
into a skip / a message).
"""
from __future__ import annotations

import importlib
import os
import warnings
from pathlib import Path

import mujoco
import numpy as np

from envs.backend.base import SimBackend

# MUJOCO_GL value -> module with a GLContext(width, height) for offscreen rendering
_GL_MODULES = {"egl": "mujoco.egl", "osmesa": "mujoco.osmesa", "glfw": "mujoco.glfw"}


class RenderUnavailable(RuntimeError):
    """No OpenGL context could be created (no GPU/EGL, no OSMesa, no display)."""


def _make_gl_context(width: int, height: int):
    chosen = os.environ.get("MUJOCO_GL", "").lower().strip()
    order = [chosen] if chosen in _GL_MODULES else ["egl", "osmesa"]
    reasons = []
    for name in order:
        try:
            ctx = importlib.import_module(_GL_MODULES[name]).GLContext(width, height)
            ctx.make_current()
            return ctx
        except Exception as err:  # noqa: BLE001 - any failure means this GL backend is unusable here
            reasons.append(f"{name}: {type(err).__name__}: {err}")
    raise RenderUnavailable(
        "no OpenGL context for offscreen rendering (tried " + "; ".join(reasons) + "). "
        "Set MUJOCO_GL=egl (GPU or Mesa EGL) or MUJOCO_GL=osmesa (install libosmesa6)."
    )


def render_unavailable_reason() -> str | None:
    """None when an offscreen OpenGL context can be made here, else why not (for checks before work)."""
    try:
        ctx = _make_gl_context(16, 16)
    except RenderUnavailable as err:
        return str(err)
    ctx.free()
    return None


class RobotRenderer:
    """Renders simulation `sim` of `backend` from a camera that follows body `track_body`."""

    def __init__(
        self,
        backend: SimBackend,
        sim: int = 0,
        track_body: str | int = 1,
        width: int = 640,
        height: int = 480,
        distance: float = 3.0,
        azimuth: float = 135.0,
        elevation: float = -20.0,
    ):
        model = backend.model
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(
                f"frame {width}x{height} exceeds the model's offscreen buffer "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight} (build it with envs.scene.build_scene)"
            )
        if not 0 <= int(sim) < backend.num_envs:
            raise ValueError(f"sim {sim} out of range [0, {backend.num_envs})")
        body = track_body if isinstance(track_body, int) else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, track_body)
        if not 0 <= body < model.nbody:
            raise ValueError(f"track_body {track_body!r} is not a body of the model")
        self.backend, self.sim, self.body = backend, int(sim), int(body)
        self.width, self.height = int(width), int(height)
        self._gl = _make_gl_context(self.width, self.height)
        # the simulation's own model: its per-simulation fields (its course's terrain boxes, obstacle size)
        self._model = backend.get_model(self.sim)
        self._data = mujoco.MjData(model)
        self._scene = mujoco.MjvScene(model, maxgeom=max(10000, 2 * model.ngeom))
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self._option = mujoco.MjvOption()
        # our robot models keep their primitive collision geoms in group 3 (robots/README.md); they are
        # the robot's only shape for links without a visual geom (pelvis, torso, feet), so draw them too
        self._option.geomgroup[3] = 1
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance, self.camera.azimuth, self.camera.elevation = distance, azimuth, elevation
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def frame(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB of the simulation's current state (a new array each call)."""
        self.backend.get_model(self.sim, self._model)  # a reset may have moved its course's boxes
        self.backend.get_data(self.sim, self._data)
        self.camera.lookat[:] = self._data.xpos[self.body]
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self._model, self._data, self._option, None, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        mujoco.mjr_render(self._viewport, self._scene, self._context)
        mujoco.mjr_readPixels(self._rgb, None, self._viewport, self._context)
        return np.flipud(self._rgb).copy()  # OpenGL rows run bottom-up

    def close(self) -> None:
        if self._gl is not None:
            self._context.free()
            self._gl.free()
            self._gl = None

    def __enter__(self) -> "RobotRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _has_ffmpeg() -> bool:
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def record(frames, path: str | Path, fps: float = 50.0) -> Path:
    """Write (H, W, 3) uint8 frames to `path` and return the path written.

    `.mp4` needs the imageio-ffmpeg package; without it the video is written as a GIF beside the
    requested path (with a warning). `.gif` is always written with imageio's pillow plugin."""
    import imageio.v2 as imageio

    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("record: no frames")
    shape = frames[0].shape
    if len(shape) != 3 or shape[2] != 3 or any(f.shape != shape or f.dtype != np.uint8 for f in frames):
        raise ValueError(f"record: frames must all be (H, W, 3) uint8, got {shape} / {frames[0].dtype}")
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"record: unsupported video format {suffix!r}; use .mp4 or .gif")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".mp4" and _has_ffmpeg():
        imageio.mimwrite(path, frames, fps=fps, macro_block_size=1)
        return path
    if suffix == ".mp4":
        warnings.warn("imageio-ffmpeg is not installed: writing a GIF instead of MP4", stacklevel=2)
        path = path.with_suffix(".gif")
    imageio.mimwrite(path, frames, duration=1000.0 / fps, loop=0)
    return path
