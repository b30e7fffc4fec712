"""Left-right mirror of the parkour env's observation groups and actions (reflection about the base's x-z plane).

Every group is mirrored by a signed permutation, mirrored[..., i] = sign[i] * x[..., perm[i]]:
- the frame [c_t, q - q0, qd, omega, g, a_{t-1}]: heading errors flip sign and v_c does not (a goal to
  the left is a goal to the right); joints by the robot's `robots.mirror.joint_mirror` (left <-> right,
  roll and yaw axes flip); the base angular velocity is a pseudo-vector, (wx, wy, wz) -> (-wx, wy, -wz);
  projected gravity and base linear velocity are vectors, (x, y, z) -> (x, -y, z);
- proprio_history: the frame's map on each of the H frames (their order is kept);
- heightmaps: sample point (x, y) <-> (x, -y) of the scanner's pattern (x-major, lateral from right to
  left, so index ix * ny + iy <-> ix * ny + ny - 1 - iy), which needs a laterally symmetric pattern;
- critic: [clean frame, base linear velocity, critic heightmap], each part by its own map.
Scaling, clipping ([-c, c]) and the uniform noise are symmetric per mirrored pair, so mirroring commutes
with them. Edge case: a heading error of exactly -pi mirrors to +pi, which the env would write as -pi.

`check_mirror_map` is the start-up check: a map must cover exactly its group's width and be an
involution (mirroring twice is the identity), else it raises naming the group and the index.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict

from robots.mirror import JointMirror, joint_mirror

COMMAND_SIGN = (-1.0, -1.0, 1.0)  # [delta_yaw_1, delta_yaw_2, v_c]
VECTOR_SIGN = (1.0, -1.0, 1.0)  # polar vectors: linear velocity, gravity direction
PSEUDO_VECTOR_SIGN = (-1.0, 1.0, -1.0)  # axial vectors: angular velocity


@dataclass(frozen=True)
class MirrorMap:
    """A signed permutation of the last axis: mirrored[..., i] = sign[i] * x[..., perm[i]]."""

    perm: torch.Tensor  # (D,) long
    sign: torch.Tensor  # (D,) float32

    @staticmethod
    def of(perm, sign) -> "MirrorMap":
        return MirrorMap(torch.as_tensor(list(perm), dtype=torch.long),
                         torch.as_tensor(list(sign), dtype=torch.float32))

    @staticmethod
    def concat(*maps: "MirrorMap") -> "MirrorMap":
        """Maps of consecutive blocks -> the map of their concatenation."""
        perms, offset = [], 0
        for m in maps:
            perms.append(m.perm + offset)
            offset += len(m.perm)
        return MirrorMap(torch.cat(perms), torch.cat([m.sign for m in maps]))

    def repeat(self, times: int) -> "MirrorMap":
        return MirrorMap.concat(*([self] * times))

    def __len__(self) -> int:
        return len(self.perm)

    def to(self, device) -> "MirrorMap":
        return MirrorMap(self.perm.to(device), self.sign.to(device))

    def apply(self, x: torch.Tensor) -> torch.Tensor:
        return x.index_select(-1, self.perm.to(x.device)) * self.sign.to(x.device, x.dtype)


def check_mirror_map(group: str, mirror: MirrorMap, dim: int) -> None:
    """Raise ValueError unless `mirror` covers `dim` values and mirroring twice is the identity."""
    perm, sign = mirror.perm.tolist(), mirror.sign.tolist()
    if len(perm) != dim or len(sign) != dim:
        raise ValueError(f"symmetry map of group '{group}' has {len(perm)} indices and {len(sign)} signs, but the "
                         f"observation layout gives '{group}' {dim} values")
    for i, (k, s) in enumerate(zip(perm, sign)):
        if not 0 <= k < dim:
            raise ValueError(f"symmetry map of group '{group}': index {i} maps to {k}, outside [0, {dim})")
        if s not in (1.0, -1.0):
            raise ValueError(f"symmetry map of group '{group}': index {i} has sign {s}; valid signs: +1, -1")
        if perm[k] != i:
            raise ValueError(f"symmetry map of group '{group}' is not an involution: index {i} -> {k} -> {perm[k]}")
        if sign[k] != s:
            raise ValueError(f"symmetry map of group '{group}' is not an involution: index {i} has sign {s:+.0f} "
                             f"but its image {k} has {sign[k]:+.0f} (mirroring twice negates it)")


def frame_map(slices: dict[str, slice], joints: JointMirror) -> MirrorMap:
    """Map of one proprioceptive frame laid out by `FrameLayout.slices`."""
    a = len(joints.perm)
    parts = {
        "command": MirrorMap.of(range(3), COMMAND_SIGN),
        "dof_pos": MirrorMap.of(joints.perm, joints.sign),
        "dof_vel": MirrorMap.of(joints.perm, joints.sign),
        "ang_vel": MirrorMap.of(range(3), PSEUDO_VECTOR_SIGN),
        "gravity": MirrorMap.of(range(3), VECTOR_SIGN),
        "last_action": MirrorMap.of(joints.perm, joints.sign),
    }
    ordered = sorted(slices.items(), key=lambda kv: kv[1].start)
    for name, sl in ordered:
        if name not in parts:
            raise ValueError(f"frame component '{name}' has no mirror rule; known: {sorted(parts)}")
        if sl.stop - sl.start != len(parts[name]):
            raise ValueError(f"frame component '{name}' is {sl.stop - sl.start} wide, its mirror map "
                             f"{len(parts[name])} (robot with {a} joints)")
    return MirrorMap.concat(*(parts[name] for name, _ in ordered))


def heightmap_map(local_points: torch.Tensor, group: str) -> MirrorMap:
    """Map of a heightmap sampled at `local_points` (K, 2): point (x, y) <-> the point at (x, -y)."""
    pts = local_points.double().cpu()
    target = torch.stack([pts[:, 0], -pts[:, 1]], dim=1)
    dist = torch.cdist(target, pts)
    best = dist.min(dim=1)
    bad = (best.values > 1e-6).nonzero().flatten()
    if len(bad) > 0:
        i = int(bad[0])
        x, y = pts[i].tolist()
        raise ValueError(f"symmetry map of group '{group}': index {i} (point x={x:.3f}, y={y:.3f} m) has no mirror "
                         f"point at y={-y:.3f} m; the scan pattern's lateral_range must be symmetric about 0")
    return MirrorMap(best.indices, torch.ones(len(pts)))


class ObservationMirror:
    """Mirror maps of every observation group an env produces and of its actions, checked at construction."""

    def __init__(self, groups: dict[str, MirrorMap], actions: MirrorMap, dims: dict[str, int], num_actions: int):
        missing = sorted(set(dims) - set(groups))
        if missing:
            raise ValueError(f"no symmetry map for observation group(s) {missing}; maps given: {sorted(groups)}")
        for name, mirror in groups.items():
            if name not in dims:
                raise ValueError(f"symmetry map for group '{name}', which the env does not produce; "
                                 f"its groups: {sorted(dims)}")
            check_mirror_map(name, mirror, dims[name])
        check_mirror_map("actions", actions, num_actions)
        self.groups = dict(groups)
        self.actions = actions
        self._on: dict = {}  # maps per device

    @classmethod
    def from_env(cls, env) -> "ObservationMirror":
        """Maps of a `ParkourEnv`'s groups, derived from its robot, frame layout, history and scan patterns."""
        joints = joint_mirror(env.robot)
        builder = env.obs_builder
        frame = frame_map(builder.layout.slices, joints)
        critic_heights = heightmap_map(env.critic_scanner.local_points, "critic")
        groups = {
            "proprio": frame,
            "proprio_history": frame.repeat(builder.cfg.history_length),
            "critic": MirrorMap.concat(frame, MirrorMap.of(range(3), VECTOR_SIGN), critic_heights),
        }
        if "heightmap" in builder.dims:
            groups["heightmap"] = heightmap_map(env.actor_scanner.local_points, "heightmap")
        actions = MirrorMap.of(joints.perm, joints.sign)
        return cls(groups, actions, dict(builder.dims), env.num_actions)

    def with_group(self, name: str, mirror: MirrorMap, dim: int) -> "ObservationMirror":
        """A copy that also mirrors `name` (e.g. a learner's own entries of the observation TensorDict)."""
        check_mirror_map(name, mirror, dim)
        out = ObservationMirror.__new__(ObservationMirror)
        out.groups, out.actions, out._on = {**self.groups, name: mirror}, self.actions, {}
        return out

    def _map(self, name: str, mirror: MirrorMap, device) -> MirrorMap:
        """`mirror` on `device`, moved there once."""
        key = (name, str(device))
        if key not in self._on:
            self._on[key] = mirror.to(device)
        return self._on[key]

    def mirror_group(self, name: str, x: torch.Tensor) -> torch.Tensor:
        if name not in self.groups:
            raise KeyError(f"no symmetry map for observation entry '{name}'; mirrored entries: {sorted(self.groups)}")
        return self._map(name, self.groups[name], x.device).apply(x)

    def mirror_obs(self, obs: TensorDict) -> TensorDict:
        """Every entry of `obs` mirrored (an entry without a map raises, naming it)."""
        return TensorDict({k: self.mirror_group(k, obs[k]) for k in obs.keys()}, batch_size=obs.batch_size,
                          device=obs.device)

    def mirror_actions(self, actions: torch.Tensor) -> torch.Tensor:
        return self._map("<actions>", self.actions, actions.device).apply(actions)
