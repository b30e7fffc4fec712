"""Left-right mirror of a robot's action joints, derived from its MJCF geometry.

The mirror is the reflection M = diag(1, -1, 1) about the base's x-z plane (x forward, z up). A hinge
rotating by q about axis u is reflected into a rotation by q about -M u (an axis is a pseudo-vector:
it picks up det(M) = -1). So joint i's image is the joint k whose anchor is M * anchor_i and whose axis
is +-M u_i, and the mirrored joint angle is q'_i = sign_i * q_k with
  sign = +1 when u_k = -M u_i (pitch-like axes along y: hip/knee/ankle/shoulder pitch, elbow),
  sign = -1 when u_k = +M u_i (roll axes along x, yaw axes along z, the torso/waist yaw onto itself).
Nothing is read from the joint names: the pairing comes from the kinematic tree at the reference pose
(all joints 0), so a robot whose left and right sides differ fails here, naming the joint.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

REFLECTION = np.diag([1.0, -1.0, 1.0])  # about the base's x-z plane
_TOL = 1e-4  # m for anchors, unit-vector components for axes, rad for default angles


@dataclass(frozen=True)
class JointMirror:
    """mirrored[i] = sign[i] * q[perm[i]] for joint vectors q in action order (`names`)."""

    names: tuple[str, ...]
    perm: tuple[int, ...]
    sign: tuple[float, ...]

    def apply(self, q: np.ndarray) -> np.ndarray:
        """Mirror joint vectors (..., A) (angles, velocities, PD targets, actions)."""
        return np.asarray(q)[..., list(self.perm)] * np.asarray(self.sign)


def joint_mirror(robot) -> JointMirror:
    """The mirror map of `robot.joint_names` (a RobotCfg), checked against its default pose and joint ranges."""
    model = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0
    data.qpos[3] = 1.0  # base at the origin, unrotated; every hinge at 0
    mujoco.mj_kinematics(model, data)
    ids = []
    for name in robot.joint_names:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            raise ValueError(f"robot {robot.name}: joint {name!r} of joint_names is not in {robot.mjcf}")
        ids.append(j)
    anchors = np.array(data.xanchor[ids])
    axes = np.array(data.xaxis[ids])
    perm, sign = [], []
    for i, name in enumerate(robot.joint_names):
        target_anchor, target_axis = REFLECTION @ anchors[i], REFLECTION @ axes[i]
        near = np.flatnonzero(np.linalg.norm(anchors - target_anchor, axis=1) < _TOL)
        match = None
        for k in near:
            if np.abs(axes[k] + target_axis).max() < _TOL:
                match = (int(k), 1.0)
            elif np.abs(axes[k] - target_axis).max() < _TOL:
                match = (int(k), -1.0)
        if match is None:
            raise ValueError(
                f"robot {robot.name}: joint {name!r} (anchor {np.round(anchors[i], 4).tolist()}, axis "
                f"{np.round(axes[i], 4).tolist()}) has no mirror image in joint_names: expected a joint at "
                f"{np.round(target_anchor, 4).tolist()} with axis +-{np.round(target_axis, 4).tolist()}")
        perm.append(match[0])
        sign.append(match[1])
    mirror = JointMirror(tuple(robot.joint_names), tuple(perm), tuple(sign))
    _check_symmetric(robot, mirror, np.array(model.jnt_range[ids]))
    return mirror


def _check_symmetric(robot, mirror: JointMirror, ranges: np.ndarray) -> None:
    """The default pose and the joint limits must map onto themselves, else a mirrored state is not one the
    robot can be in (and q - q0 would not mirror)."""
    default = robot.default_pos_array()
    mirrored = mirror.apply(default)
    for i, name in enumerate(mirror.names):
        k, s = mirror.perm[i], mirror.sign[i]
        if abs(mirrored[i] - default[i]) > _TOL:
            raise ValueError(
                f"robot {robot.name}: default_joint_pos is not mirror-symmetric: {name} = {default[i]} but its "
                f"image {mirror.names[k]} gives {mirrored[i]} (sign {s:+.0f})")
        lo, hi = sorted(s * ranges[k])
        if abs(lo - ranges[i][0]) > _TOL or abs(hi - ranges[i][1]) > _TOL:
            raise ValueError(
                f"robot {robot.name}: joint range of {name} {ranges[i].tolist()} is not the mirror of "
                f"{mirror.names[k]}'s {ranges[k].tolist()} (sign {s:+.0f})")
