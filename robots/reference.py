"""Read a reference MJCF (Unitree's) into plain link records the builder works from.

The reference is compiled with MuJoCo so that every number is what MuJoCo itself would simulate:
body poses, principal inertias, joint axes/ranges/armature/damping/friction loss, torque limits and
each link's mesh vertices (in the link frame) for fitting primitive collision shapes. Nothing of the
reference (meshes, files) is copied; only these figures are read.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from robots.inertia import MassProps
from robots.spatial import transform_points


@dataclass
class RefJoint:
    """One hinge joint of the reference, at its link's origin frame."""

    name: str
    pos: np.ndarray
    axis: np.ndarray
    range: tuple[float, float]
    armature: float
    damping: float
    frictionloss: float
    torque_limit: float


@dataclass
class RefPrimitive:
    """A primitive (non-mesh) collision geom of the reference, in its link's frame."""

    type: str  # "sphere", "capsule", "cylinder", "box"
    size: np.ndarray
    pos: np.ndarray
    quat: np.ndarray


@dataclass
class RefLink:
    """One body of the reference: pose in its parent, mass properties, joint, geometry."""

    name: str
    parent: str | None
    pos: np.ndarray
    quat: np.ndarray
    mass: MassProps
    joint: RefJoint | None
    vertices: np.ndarray  # (n, 3) mesh vertices of the link's geoms, link frame (may be empty)
    primitives: list[RefPrimitive] = field(default_factory=list)
    children: list[str] = field(default_factory=list)


@dataclass
class ReferenceModel:
    """The reference robot as a tree of links rooted at its floating base."""

    path: Path
    base: str
    links: dict[str, RefLink]  # in MuJoCo's depth-first body order
    model: mujoco.MjModel

    def total_mass(self) -> float:
        return sum(link.mass.mass for link in self.links.values())


def _torque_limit(m: mujoco.MjModel, jid: int) -> float:
    """The joint's torque limit: its actuatorfrcrange, else the ctrlrange*gear of a motor on it."""
    if m.jnt_actfrclimited[jid]:
        lo, hi = m.jnt_actfrcrange[jid]
        return float(min(-lo, hi))
    for a in range(m.nu):
        if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and m.actuator_trnid[a, 0] == jid:
            if m.actuator_ctrllimited[a]:
                lo, hi = m.actuator_ctrlrange[a] * abs(m.actuator_gear[a, 0])
                return float(min(-lo, hi))
    raise ValueError(f"reference joint '{m.joint(jid).name}' has neither actuatorfrcrange nor a limited motor")


_PRIMITIVES = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
}


def _link_geometry(m: mujoco.MjModel, bid: int) -> tuple[np.ndarray, list[RefPrimitive]]:
    verts, prims, seen = [], [], set()
    for g in np.flatnonzero(m.geom_bodyid == bid):
        gtype = int(m.geom_type[g])
        if gtype == int(mujoco.mjtGeom.mjGEOM_MESH):
            mid = int(m.geom_dataid[g])
            key = (mid, tuple(np.round(m.geom_pos[g], 9)), tuple(np.round(m.geom_quat[g], 9)))
            if key in seen:  # visual and collision copies of the same mesh
                continue
            seen.add(key)
            start, n = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
            verts.append(transform_points(m.mesh_vert[start:start + n], m.geom_pos[g], m.geom_quat[g]))
        elif gtype in _PRIMITIVES and (m.geom_contype[g] or m.geom_conaffinity[g]):
            prims.append(RefPrimitive(_PRIMITIVES[gtype], m.geom_size[g].copy(), m.geom_pos[g].copy(),
                                      m.geom_quat[g].copy()))
    vertices = np.concatenate(verts) if verts else np.zeros((0, 3))
    return vertices, prims


def load_reference(path: str | Path) -> ReferenceModel:
    """Compile the reference MJCF and collect the subtree of its floating base.

    Bodies outside that subtree (Unitree parks unused dummy joints on massless bodies at z = 20 m)
    are left out: they are not part of the robot.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"reference MJCF not found: {path}")
    m = mujoco.MjModel.from_xml_path(str(path))
    free = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1:
        raise ValueError(f"{path}: expected exactly one free joint (the floating base), found {len(free)}")
    base_id = int(m.jnt_bodyid[free[0]])

    links: dict[str, RefLink] = {}
    for bid in range(1, m.nbody):
        # keep bodies whose ancestor chain reaches the base
        anc = bid
        while anc not in (0, base_id):
            anc = int(m.body_parentid[anc])
        if anc != base_id:
            continue
        jids = [j for j in range(m.body_jntadr[bid], m.body_jntadr[bid] + m.body_jntnum[bid])
                if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE]
        if len(jids) > 1:
            raise ValueError(f"{path}: body '{m.body(bid).name}' has {len(jids)} joints; one per link expected")
        joint = None
        if jids:
            j = jids[0]
            if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"{path}: joint '{m.joint(j).name}' is not a hinge")
            dof = m.jnt_dofadr[j]
            joint = RefJoint(m.joint(j).name, m.jnt_pos[j].copy(), m.jnt_axis[j].copy(),
                             (float(m.jnt_range[j, 0]), float(m.jnt_range[j, 1])),
                             float(m.dof_armature[dof]), float(m.dof_damping[dof]),
                             float(m.dof_frictionloss[dof]), _torque_limit(m, j))
        vertices, prims = _link_geometry(m, bid)
        parent = None if bid == base_id else m.body(int(m.body_parentid[bid])).name
        name = m.body(bid).name
        links[name] = RefLink(
            name=name, parent=parent, pos=m.body_pos[bid].copy(), quat=m.body_quat[bid].copy(),
            mass=MassProps.from_principal(m.body_mass[bid], m.body_ipos[bid], m.body_iquat[bid],
                                          m.body_inertia[bid]),
            joint=joint, vertices=vertices, primitives=prims)
        if parent is not None:
            links[parent].children.append(name)
    return ReferenceModel(path=path, base=m.body(base_id).name, links=links, model=m)
