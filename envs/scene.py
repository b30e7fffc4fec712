"""Assemble the one MjModel the batch steps: robot MJCF + terrain + the dynamic obstacle + lights.

The robot's spec is the base, so its names, defaults, keyframes and mesh paths stay exactly as
robots/ wrote them; the terrain adds its static geoms through `terrain.add_to_spec(spec)`; physics
options come from `SimCfg`. One mocap body `dynamic_obstacle` (a box) is added per model: every
simulation places its own copy through `mocap_pos`, so the env can drop an obstacle in front of any
robot mid-episode (the "late obstacle" of the evaluation); it is parked far below the ground when
unused, where nothing can touch it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np

from envs.sim_config import SimCfg

OBSTACLE_NAME = "dynamic_obstacle"
# collision classes of docs/ARCHITECTURE.md: terrain geoms collide with robot collision geoms only
TERRAIN_CONTYPE, TERRAIN_CONAFFINITY = 1, 2

_INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
_SOLVERS = {"PGS": mujoco.mjtSolver.mjSOL_PGS, "CG": mujoco.mjtSolver.mjSOL_CG, "Newton": mujoco.mjtSolver.mjSOL_NEWTON}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}

# offscreen framebuffer large enough for 1280x720 videos
_OFFSCREEN_SIZE = (1280, 720)


class SpecContributor(Protocol):
    """Anything that adds static geometry to a spec (envs.terrain.Terrain)."""

    def add_to_spec(self, spec: mujoco.MjSpec) -> None: ...


@dataclass(frozen=True)
class Scene:
    """The compiled model and the ids the env needs for the dynamic obstacle."""

    model: mujoco.MjModel
    obstacle_body_id: int  # body id of `dynamic_obstacle`
    obstacle_mocap_id: int  # its index in mocap_pos / mocap_quat
    obstacle_geom_id: int  # its box geom
    obstacle_half_size: np.ndarray  # (3,) half extents of the box (m)
    obstacle_park_pos: np.ndarray  # (3,) its position when unused


def _robot_mjcf_path(robot) -> Path:
    """A path, or any object with `mjcf_path` (robots.RobotCfg)."""
    path = Path(getattr(robot, "mjcf_path", robot))
    if not path.is_file():
        raise FileNotFoundError(f"robot MJCF not found: {path} (generate it with `python -m robots.build`)")
    return path


def apply_physics_options(spec: mujoco.MjSpec, cfg: SimCfg) -> None:
    """Timestep, integrator, solver and contact budget of `cfg`, overriding the robot file's."""
    opt = spec.option
    opt.timestep = cfg.dt
    opt.integrator = _INTEGRATORS[cfg.integrator]
    opt.solver = _SOLVERS[cfg.solver]
    opt.cone = _CONES[cfg.cone]
    opt.iterations = cfg.iterations
    opt.ls_iterations = cfg.ls_iterations
    opt.tolerance = cfg.tolerance
    spec.nconmax = cfg.max_contacts
    spec.njmax = cfg.max_constraints


def add_dynamic_obstacle(spec: mujoco.MjSpec, cfg: SimCfg) -> None:
    """One mocap box named `dynamic_obstacle`, colliding like terrain, parked at `cfg.obstacle.park_pos`."""
    if spec.body(OBSTACLE_NAME) is not None:
        raise ValueError(f"the robot or terrain already has a body named {OBSTACLE_NAME!r}")
    body = spec.worldbody.add_body(name=OBSTACLE_NAME, mocap=True, pos=list(cfg.obstacle.park_pos))
    body.add_geom(
        name=OBSTACLE_NAME,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[s / 2 for s in cfg.obstacle.size],
        contype=TERRAIN_CONTYPE,
        conaffinity=TERRAIN_CONAFFINITY,
        rgba=[0.85, 0.35, 0.2, 1.0],
    )


def add_render_setup(spec: mujoco.MjSpec) -> None:
    """Skybox, a sun-like directional light, a soft headlight and an offscreen buffer for videos."""
    spec.add_texture(
        name="vbcom_skybox",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.55, 0.7, 0.9],
        rgb2=[0.05, 0.08, 0.15],
        width=512,
        height=3072,
    )
    spec.worldbody.add_light(
        name="vbcom_sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[0, 0, 10], dir=[0.3, 0.2, -1.0],
        diffuse=[0.7, 0.7, 0.7], specular=[0.2, 0.2, 0.2], castshadow=True,
    )
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.4, 0.4, 0.4]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, _OFFSCREEN_SIZE[0])
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, _OFFSCREEN_SIZE[1])
    spec.visual.map.zfar = max(spec.visual.map.zfar, 200.0)


def build_spec(robot, terrain: SpecContributor | None, cfg: SimCfg) -> mujoco.MjSpec:
    """The uncompiled scene (for tools that want to edit it further before compiling)."""
    spec = mujoco.MjSpec.from_file(str(_robot_mjcf_path(robot)))
    apply_physics_options(spec, cfg)
    if terrain is not None:
        terrain.add_to_spec(spec)
    add_dynamic_obstacle(spec, cfg)
    add_render_setup(spec)
    return spec


def build_scene(robot, terrain: SpecContributor | None, cfg: SimCfg) -> Scene:
    """Compile robot (a RobotCfg or an MJCF path) + terrain + dynamic obstacle into one MjModel."""
    spec = build_spec(robot, terrain, cfg)
    try:
        model = spec.compile()
    except ValueError as err:
        raise ValueError(f"scene failed to compile (robot {_robot_mjcf_path(robot)}): {err}") from None
    body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBSTACLE_NAME)
    geom_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, OBSTACLE_NAME)
    return Scene(
        model=model,
        obstacle_body_id=body_id,
        obstacle_mocap_id=int(model.body_mocapid[body_id]),
        obstacle_geom_id=geom_id,
        obstacle_half_size=np.asarray(model.geom_size[geom_id], dtype=np.float64).copy(),
        obstacle_park_pos=np.asarray(cfg.obstacle.park_pos, dtype=np.float64),
    )
