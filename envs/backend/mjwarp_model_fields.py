"""Per-world model fields of `MjWarpBackend` (domain randomisation, per-world terrain), as a mixin.

MuJoCo Warp stores a model array once for all worlds until it is given one row per world; `_expand`
does that on first use, with the derived constants that `mujoco_warp.set_const` writes, so that each
world gets its own. Geoms welded to the world keep the poses make_data computed, so per-world
geom_pos / geom_quat / static boxes are carried into geom_xpos / geom_xmat here.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import torch

from envs.backend.warp_import import mjw, wp

# fields whose per-world change needs derived model constants recomputed (mujoco_warp.set_const groups)
_SETCONST_ALL = {"qpos0", "body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat",
                 "dof_armature", "actuator_gear", "actuator_armature", "eq_data"}
_SETCONST_FIXED = {"geom_size", "hfield_size"}
# what set_const writes: expanded with any input above, so that each world gets its own constants
_SETCONST_OUTPUTS = ("body_subtreemass", "body_invweight0", "dof_invweight0", "tendon_invweight0",
                     "tendon_length0", "actuator_acc0", "geom_aabb", "geom_rbound", "eq_data",
                     "cam_pos0", "cam_poscom0", "cam_mat0", "light_pos0", "light_poscom0", "light_dir0")


def _quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product of (..., 4) (w, x, y, z) quaternions."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], dim=-1)


def _quat_to_mat(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) unit (w, x, y, z) quaternions -> (..., 9) row-major rotation matrices (MuJoCo's xmat)."""
    q = q / torch.linalg.vector_norm(q, dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], dim=-1)


def batched_model_fields() -> frozenset[str]:
    """mujoco_warp.Model array fields with a leading world dimension ('*' in their spec)."""
    names = []
    for f in dataclasses.fields(mjw.Model):
        shape = getattr(f.type, "shape", None)
        if isinstance(shape, tuple) and shape and shape[0] == "*":
            names.append(f.name)
    return frozenset(names)


class MjWarpModelFields:
    """The SimBackend model-field methods of MjWarpBackend, which provides what they use: `_model` (host
    MjModel), `_m`, `_d` (Warp Model, Data), `_nworld`, `_tdev`, `_wdev`, `_on_gpu`, `_graphs` (captured
    CUDA graphs), `_batched` (batched_model_fields()), `_model_views` (name -> expanded torch view) and
    `tensor`, `_index`, `_launch`, `_refresh`."""

    def _check_model_field(self, name: str) -> None:
        if name not in self._batched or not hasattr(self._model, name):
            raise ValueError(f"{name!r} cannot be set per simulation in MuJoCo Warp: not a batched "
                             "mujoco_warp.Model field (e.g. geom_friction, geom_pos, geom_size, body_mass, "
                             "body_ipos, actuator_gainprm, actuator_biasprm)")

    def _expand(self, name: str) -> torch.Tensor:
        """The (N, ...) torch view of model field `name`, replacing its shared row by N rows on first use."""
        view = self._model_views.get(name)
        if view is not None:
            return view
        old = getattr(self._m, name)
        template = np.asarray(getattr(self._model, name))
        if old.shape[0] != self._nworld:
            base = wp.to_torch(old, requires_grad=False)[0:1]
            new = wp.empty((self._nworld, *old.shape[1:]), dtype=old.dtype, device=self._wdev)
            view = wp.to_torch(new, requires_grad=False)
            view.copy_(base.expand_as(view))
            setattr(self._m, name, new)
            self._graphs.clear()  # captured graphs hold the old array's address
        else:
            view = wp.to_torch(old, requires_grad=False)
        view = view.view(self._nworld, *template.shape)
        self._model_views[name] = view
        if name in _SETCONST_ALL or name in _SETCONST_FIXED:
            for derived in _SETCONST_OUTPUTS:
                if derived != name and derived in self._batched and getattr(self._m, derived, None) is not None \
                        and hasattr(self._model, derived):
                    self._expand(derived)
        return view

    def set_model_field(self, name: str, values, ids=None) -> None:
        self._check_model_field(name)
        template = np.asarray(getattr(self._model, name))
        rows, values = self._check_field_values(name, values, template.shape, ids)
        if values.shape[0] == 0:
            return
        field = self._expand(name)
        src = torch.from_numpy(np.ascontiguousarray(values)).to(self._tdev, field.dtype)
        if rows is None:
            field.copy_(src)
        else:
            field[self._index(rows)] = src
        if name in ("geom_pos", "geom_quat"):
            self._place_static_geoms(rows)
        groups = None
        if name in _SETCONST_ALL:
            groups = mjw.SetConstGroup.ALL
        elif name in _SETCONST_FIXED:
            groups = mjw.SetConstGroup.FIXED
        if groups is not None:
            # every world's constants are recomputed; worlds whose inputs did not change get the same values
            self._launch(lambda: mjw.set_const(self._m, self._d, groups=groups))
            self._launch(self._refresh)

    def _place_static_geoms(self, rows: np.ndarray | None) -> None:
        """World poses of the static geoms (welded to the world, e.g. terrain boxes) of worlds `rows`.

        MuJoCo Warp computes them once, in make_data, and its kinematics skips them; a per-world
        geom_pos / geom_quat (issue 10's per-simulation terrain) must be carried into them here."""
        m = self._model
        body = m.geom_bodyid
        static = np.flatnonzero((m.body_weldid[body] == 0) & (m.body_mocapid[m.body_rootid[body]] == -1))
        if static.size == 0:
            return
        sel = slice(None) if rows is None else self._index(rows)
        g = torch.from_numpy(static).to(self._tdev)
        b = self._index(body[static])
        xpos, xquat = self.tensor("xpos")[sel][:, b], self.tensor("xquat")[sel][:, b]
        pos = self._expand("geom_pos")[sel][:, g] if "geom_pos" in self._model_views else \
            torch.from_numpy(m.geom_pos[static]).to(self._tdev, xpos.dtype).expand_as(xpos)
        quat = self._expand("geom_quat")[sel][:, g] if "geom_quat" in self._model_views else \
            torch.from_numpy(m.geom_quat[static]).to(self._tdev, xpos.dtype).expand_as(xquat)
        rot = _quat_to_mat(xquat).view(*xquat.shape[:-1], 3, 3)
        geom_xpos = xpos + (rot @ pos.unsqueeze(-1)).squeeze(-1)
        geom_xmat = _quat_to_mat(_quat_mul(xquat, quat))
        out_pos, out_mat = self.tensor("geom_xpos"), self.tensor("geom_xmat")
        rows_t = torch.arange(self._nworld, device=self._tdev) if rows is None else sel
        out_pos[rows_t[:, None], g] = geom_xpos.to(out_pos.dtype)
        out_mat[rows_t[:, None], g] = geom_xmat.to(out_mat.dtype)

    def place_static_boxes(self, ids, geom_ids, pos, half, rgba) -> None:
        """See SimBackend: writes geom_pos/size/rgba/rbound/aabb (what MuJoCo Warp's broadphase and
        narrowphase read; it has no body BVH) and the boxes' world poses geom_xpos/geom_xmat, which its
        kinematics never recomputes for geoms welded to the world (their body sits at the origin)."""
        boxes = self._static_boxes(ids, geom_ids, pos, half, rgba)
        if boxes is None:
            return
        r, g = self._index(boxes.rows)[:, None], self._index(boxes.geoms)
        for name, cols, values in (*boxes.fields, ("geom_xpos", boxes.geoms, boxes.pos)):
            field = self.tensor(name) if name == "geom_xpos" else self._expand(name)
            field[r, self._index(cols)] = torch.from_numpy(values).to(self._tdev, field.dtype)
        xmat = self.tensor("geom_xmat")  # body and geom unrotated (checked): identity
        xmat[r, g] = torch.eye(3, dtype=xmat.dtype, device=self._tdev).reshape(9)

    def model_field(self, name: str) -> np.ndarray:
        self._check_model_field(name)
        template = np.asarray(getattr(self._model, name))
        arr = getattr(self._m, name)
        t = wp.to_torch(arr, requires_grad=False).view(arr.shape[0], *template.shape)
        if arr.shape[0] != self._nworld:
            t = t.expand(self._nworld, *template.shape)
        values = t.cpu().numpy() if self._on_gpu else t.numpy()
        values = values.view()
        values.flags.writeable = False
        return values
