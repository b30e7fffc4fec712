"""Build our MJCF for a robot from Unitree's reference MJCF.

    python -m robots.build --reference ../shared/reference/unitree/g1/g1_23dof.xml --out robots/g1/g1.xml

What is kept comes from cfg/robot/<name>.yaml (`RobotCfg`): the action joints (every other hinge of
the reference is locked at 0 and its child link welded into the parent), PD gains, collision links
(C_l^e), feet and sole-site names. Kinematics, inertias, joint ranges, armature, damping, friction
loss and torque limits come from the reference; collision shapes are primitives fitted to the
reference meshes (robots/fitting.py) with per-robot choices in robots/recipes.py.
The output has no meshes and no floor; see robots/README.md for its layout.
"""
from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

import robots
from robots.fitting import Shape, fit_box, fit_capsule, sole_from_mesh, sole_from_spheres, sole_spheres
from robots.inertia import MassProps, combine
from robots.recipes import RECIPES, BuildRecipe
from robots.reference import ReferenceModel, RefJoint, RefLink, load_reference
from robots.robot_cfg import RobotCfg
from robots.spatial import compose, transform_points

PHYSICS_TIMESTEP = 0.005  # s (SPEC 3: physics dt 0.005, decimation 4)
# Collision filtering (docs/ARCHITECTURE.md): robot C_l^e geoms 2/1, terrain 1/2, everything else 0/0.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass
class Link:
    """A body of our model: possibly several reference links welded together."""

    name: str
    pos: np.ndarray
    quat: np.ndarray
    joint: RefJoint | None
    parts: list[MassProps] = field(default_factory=list)
    # reference links merged into this body, with their frame's pose in this body's frame
    sources: list[tuple[RefLink, np.ndarray, np.ndarray]] = field(default_factory=list)
    children: list["Link"] = field(default_factory=list)
    geoms: list[tuple[Shape, bool]] = field(default_factory=list)  # (shape, collides with terrain)
    sites: list[tuple[str, np.ndarray]] = field(default_factory=list)

    def walk(self):
        yield self
        for child in self.children:
            yield from child.walk()

    @property
    def mass_props(self) -> MassProps:
        return combine(self.parts)


# ------------------------------------------------------------------ tree: keep, lock and merge


def build_tree(ref: ReferenceModel, cfg: RobotCfg) -> tuple[Link, list[str]]:
    """Our link tree: a body per kept joint; links behind locked joints welded into their parent."""
    ref_joints = {link.joint.name for link in ref.links.values() if link.joint is not None}
    unknown = [j for j in cfg.joint_names if j not in ref_joints]
    if unknown:
        raise ValueError(f"joints {unknown} of the robot config are not in {ref.path}; "
                         f"reference joints: {sorted(ref_joints)}")
    if ref.base != cfg.base_body:
        raise ValueError(f"reference base body is '{ref.base}', config says base_body '{cfg.base_body}'")
    keep = set(cfg.joint_names)
    locked = sorted(ref_joints - keep)

    def absorb(link: Link, ref_link: RefLink, pos, quat) -> None:
        link.parts.append(ref_link.mass.transformed(pos, quat))
        link.sources.append((ref_link, pos, quat))
        for child_name in ref_link.children:
            child = ref.links[child_name]
            cpos, cquat = compose(pos, quat, child.pos, child.quat)
            if child.joint is None or child.joint.name not in keep:
                absorb(link, child, cpos, cquat)  # welded: locked at 0
            else:
                new = Link(child.name, cpos, cquat, child.joint)
                link.children.append(new)
                absorb(new, child, np.zeros(3), IDENTITY_QUAT)

    base_ref = ref.links[ref.base]
    root = Link(base_ref.name, np.zeros(3), IDENTITY_QUAT, None)
    absorb(root, base_ref, np.zeros(3), IDENTITY_QUAT)

    # order children so that the depth-first joint order is the action order
    order = {j: i for i, j in enumerate(cfg.joint_names)}

    def first_action(link: Link) -> int:
        return min(order[l.joint.name] for l in link.walk() if l.joint is not None)

    for link in root.walk():
        link.children.sort(key=first_action)
    dfs = [l.joint.name for l in root.walk() if l.joint is not None]
    if dfs != list(cfg.joint_names):
        raise ValueError(f"no child ordering of the kinematic tree gives the action order {cfg.joint_names}; "
                         f"closest depth-first order: {dfs}")
    return root, locked


# ------------------------------------------------------------------ geometry


def _sole_of(ref_link: RefLink, recipe: BuildRecipe):
    """The reference's own sole contact points if it has sphere feet, else the mesh's sole outline."""
    spheres = [p for p in ref_link.primitives if p.type == "sphere"]
    if spheres:
        sole = sole_from_spheres(np.array([p.pos for p in spheres]), np.array([p.size[0] for p in spheres]))
    elif len(ref_link.vertices):
        sole = sole_from_mesh(ref_link.vertices, recipe.foot_sphere_radius)
    else:
        raise ValueError(f"foot link '{ref_link.name}' has neither sphere geoms nor a mesh to fit a sole to")
    return sole.widened(recipe.min_sole_half_width)


def _move(shape: Shape, pos, quat) -> Shape:
    """A shape fitted in a reference link frame, expressed in our body's frame."""
    if shape.fromto is not None:
        ends = transform_points(shape.fromto.reshape(2, 3), pos, quat).reshape(6)
        return Shape(shape.type, shape.size, fromto=ends)
    spos, squat = compose(pos, quat, shape.pos, shape.quat)
    return Shape(shape.type, shape.size, pos=spos, quat=squat)


def add_geometry(root: Link, cfg: RobotCfg, recipe: BuildRecipe) -> None:
    """Fitted primitives on every link; collision on C_l^e only; sole spheres and sites on the feet."""
    colliding = set(cfg.collision_bodies)
    links = {l.name: l for l in root.walk()}
    missing = sorted((colliding | set(cfg.foot_bodies) | set(cfg.knee_bodies)) - set(links))
    if missing:
        raise ValueError(f"config names bodies that our model does not have: {missing}; bodies: {sorted(links)}")
    for link in root.walk():
        collides = link.name in colliding
        for ref_link, pos, quat in link.sources:
            kind = recipe.shapes.get(ref_link.name, "capsule")
            if kind == "none":
                continue
            if kind == "foot":
                if link.name not in cfg.foot_bodies:
                    raise ValueError(f"recipe marks '{ref_link.name}' as a foot, but its body '{link.name}' "
                                     f"is not in foot_bodies {cfg.foot_bodies}")
                sole = _sole_of(ref_link, recipe)
                for s in sole_spheres(sole, recipe.foot_sphere_radius, recipe.foot_sphere_rows):
                    link.geoms.append((_move(s, pos, quat), collides))
                names = cfg.foot_sole_sites[cfg.foot_bodies.index(link.name)]
                for name, corner in zip(names, transform_points(sole.corners(), pos, quat)):
                    link.sites.append((name, corner))
                continue
            if len(ref_link.vertices) == 0:
                continue  # a massless helper body without a mesh
            fit = {"capsule": fit_capsule, "box": fit_box}.get(kind)
            if fit is None:
                raise ValueError(f"recipe shape '{kind}' for '{ref_link.name}' is not one of capsule, box, foot, none")
            link.geoms.append((_move(fit(ref_link.vertices), pos, quat), collides))
    for name in colliding:
        if not any(c for _, c in links[name].geoms):
            raise ValueError(f"collision body '{name}' got no collision geometry")
    for name in cfg.foot_bodies:
        if len(links[name].sites) != 4:
            raise ValueError(f"foot '{name}' needs one 'foot' link in the recipe (got {len(links[name].sites)} sites)")


# ------------------------------------------------------------------ MJCF output


def _fmt(values) -> str:
    return " ".join(f"{float(v):.7g}" if abs(float(v)) > 1e-8 else "0" for v in np.atleast_1d(values))


def _body_xml(parent: ET.Element, link: Link, cfg: RobotCfg, base_height: float) -> None:
    is_base = link.joint is None
    body = ET.SubElement(parent, "body", name=link.name,
                         pos=_fmt([0, 0, base_height]) if is_base else _fmt(link.pos))
    if not is_base and not np.allclose(link.quat, IDENTITY_QUAT, atol=1e-12):
        body.set("quat", _fmt(link.quat))
    props = link.mass_props
    moments, iquat = props.principal()
    ET.SubElement(body, "inertial", pos=_fmt(props.com), quat=_fmt(iquat), mass=f"{props.mass:.8g}",
                  diaginertia=_fmt(moments))
    if is_base:
        ET.SubElement(body, "freejoint", name="floating_base")
        ET.SubElement(body, "site", name=cfg.imu_site, pos="0 0 0", size="0.01", group="4")
    else:
        j = link.joint
        ET.SubElement(body, "joint", name=j.name, pos=_fmt(j.pos), axis=_fmt(j.axis), range=_fmt(j.range),
                      armature=_fmt(j.armature), damping=_fmt(j.damping), frictionloss=_fmt(j.frictionloss))
    for shape, collides in link.geoms:
        attrs = {"class": "collision" if collides else "visual", "type": shape.type, "size": _fmt(shape.size)}
        if shape.fromto is not None:
            attrs["fromto"] = _fmt(shape.fromto)
        else:
            attrs["pos"] = _fmt(shape.pos)
            if not np.allclose(shape.quat, IDENTITY_QUAT, atol=1e-9):
                attrs["quat"] = _fmt(shape.quat)
        ET.SubElement(body, "geom", attrs)
    for name, pos in link.sites:
        ET.SubElement(body, "site", name=name, pos=_fmt(pos), size="0.005", group="4")
    for child in link.children:
        _body_xml(body, child, cfg, base_height)


def to_mjcf(root: Link, cfg: RobotCfg, reference_label: str, locked: list[str], base_height: float) -> str:
    """Our model as MJCF text."""
    mj = ET.Element("mujoco", model=cfg.name)
    mj.append(ET.Comment(
        f" Generated by `python -m robots.build` from Unitree's {reference_label} (BSD-3-Clause,"
        f" (c) Unitree Robotics); do not edit by hand. Locked (welded at 0): {', '.join(locked) or 'none'}. "))
    ET.SubElement(mj, "compiler", angle="radian", autolimits="true", inertiafromgeom="false")
    # implicitfast integrates the PD actuators' damping (kv) implicitly: stable at dt 0.005 with stiff gains
    ET.SubElement(mj, "option", timestep=f"{PHYSICS_TIMESTEP}", integrator="implicitfast")
    default = ET.SubElement(mj, "default")
    ET.SubElement(ET.SubElement(default, "default", {"class": "collision"}), "geom",
                  contype=str(ROBOT_CONTYPE), conaffinity=str(ROBOT_CONAFFINITY), group="3",
                  rgba="0.8 0.4 0.2 0.6")
    ET.SubElement(ET.SubElement(default, "default", {"class": "visual"}), "geom",
                  contype="0", conaffinity="0", group="1", rgba="0.7 0.7 0.7 1")
    world = ET.SubElement(mj, "worldbody")
    _body_xml(world, root, cfg, base_height)

    links = {l.name: l for l in root.walk()}
    act = ET.SubElement(mj, "actuator")
    for name in cfg.joint_names:
        limit = next(l.joint.torque_limit for l in links.values() if l.joint is not None and l.joint.name == name)
        ET.SubElement(act, "position", name=name, joint=name, kp=_fmt(cfg.stiffness[name]),
                      kv=_fmt(cfg.damping[name]), forcelimited="true", forcerange=_fmt([-limit, limit]))
    sensor = ET.SubElement(mj, "sensor")
    for body in cfg.collision_bodies:
        ET.SubElement(sensor, "contact", name=f"contact_{body}", body1=body, reduce="netforce",
                      data="found force")
    key = ET.SubElement(mj, "keyframe")
    default_pos = cfg.default_pos_array()
    ET.SubElement(key, "key", name="default", qpos=_fmt(np.concatenate([[0, 0, base_height], IDENTITY_QUAT,
                                                                         default_pos])),
                  ctrl=_fmt(default_pos))
    ET.indent(mj, space="  ")
    return ET.tostring(mj, encoding="unicode") + "\n"


# ------------------------------------------------------------------ standing height


def lowest_sole_point(model: mujoco.MjModel, qpos: np.ndarray, foot_bodies: list[str]) -> float:
    """Lowest point (world z) of the feet's collision geoms at `qpos` (base at the qpos height)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    feet = {model.body(b).id for b in foot_bodies}
    lows = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] in feet and (model.geom_contype[g] or model.geom_conaffinity[g]):
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_SPHERE:
                raise ValueError("lowest_sole_point expects sphere soles")
            lows.append(data.geom_xpos[g, 2] - model.geom_size[g, 0])
    return float(min(lows))


def standing_height(xml: str, cfg: RobotCfg) -> float:
    """Base height at which the default pose's lowest sole point touches z = 0."""
    model = mujoco.MjModel.from_xml_string(xml)
    qpos = np.concatenate([[0, 0, 0], IDENTITY_QUAT, cfg.default_pos_array()])
    return -lowest_sole_point(model, qpos, cfg.foot_bodies)


# ------------------------------------------------------------------ entry point


def build(reference: str | Path, robot: str) -> tuple[str, float, list[str]]:
    """(MJCF text, standing height, locked joints) for `robot` from the reference file."""
    cfg = robots.load(robot)
    if robot not in RECIPES:
        raise ValueError(f"no build recipe for robot '{robot}'; recipes: {sorted(RECIPES)}")
    ref = load_reference(reference)
    root, locked = build_tree(ref, cfg)
    add_geometry(root, cfg, RECIPES[robot])
    label = "/".join(Path(reference).parts[-2:])
    height = standing_height(to_mjcf(root, cfg, label, locked, 0.0), cfg)
    xml = to_mjcf(root, cfg, label, locked, height)
    model = mujoco.MjModel.from_xml_string(xml)  # validate: compiles, joint/actuator order
    joints = [model.joint(j).name for j in range(model.njnt)]
    actuators = [model.actuator(a).name for a in range(model.nu)]
    if joints != ["floating_base", *cfg.joint_names] or actuators != list(cfg.joint_names):
        raise RuntimeError(f"built model has joints {joints} and actuators {actuators}, "
                           f"expected floating_base + {cfg.joint_names}")
    return xml, height, locked


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m robots.build", description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference", required=True, help="Unitree reference MJCF (e.g. .../g1/g1_23dof.xml)")
    parser.add_argument("--out", required=True, help="output MJCF, e.g. robots/g1/g1.xml")
    parser.add_argument("--robot", choices=robots.available(),
                        help="robot name (default: the output file's stem)")
    args = parser.parse_args(argv)
    robot = args.robot or Path(args.out).stem
    if robot not in robots.available():
        parser.error(f"cannot tell the robot from --out '{args.out}' (stem '{robot}'); "
                     f"pass --robot, one of {robots.available()}")
    xml, height, locked = build(args.reference, robot)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(xml)
    cfg = robots.load(robot)
    model = mujoco.MjModel.from_xml_string(xml)
    print(f"wrote {out}: {model.nbody - 1} bodies, {model.nu} actuators, mass {model.body_mass.sum():.3f} kg, "
          f"locked {locked or 'none'}")
    print(f"standing pelvis height at the default pose: {height:.4f} m")
    if abs(height - cfg.init_height) > 5e-4:
        print(f"warning: {robots.cfg_path(robot)} has init_height {cfg.init_height}; set it to {height:.4f}",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
