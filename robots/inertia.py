"""Mass properties of rigid links: merging a locked child into its parent and principal axes.

A locked joint welds a child link to its parent. The merged link has the summed mass, the
mass-weighted centre of mass, and the inertia of every part moved to the common centre of mass by the
parallel-axis theorem: I = sum_i R_i diag(I_i) R_i^T + m_i (|d_i|^2 E - d_i d_i^T), d_i = c_i - c.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.spatial import mat_to_quat, quat_to_mat


@dataclass
class MassProps:
    """Mass (kg), centre of mass (m) and inertia tensor about the centre of mass (kg m^2), one frame."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray  # (3, 3), symmetric, about `com`, axes of the frame the props are given in

    @classmethod
    def from_principal(cls, mass: float, ipos, iquat, diag) -> "MassProps":
        """From MuJoCo's body_ipos / body_iquat / body_inertia (principal moments in the iquat frame)."""
        rot = quat_to_mat(iquat)
        return cls(float(mass), np.asarray(ipos, float), rot @ np.diag(np.asarray(diag, float)) @ rot.T)

    def transformed(self, pos, quat) -> "MassProps":
        """The same body's props expressed in a parent frame in which this frame sits at (pos, quat)."""
        rot = quat_to_mat(quat)
        return MassProps(self.mass, np.asarray(pos, float) + rot @ self.com, rot @ self.inertia @ rot.T)

    def principal(self) -> tuple[np.ndarray, np.ndarray]:
        """(principal moments, quaternion of the principal frame), as MuJoCo's diaginertia + quat."""
        moments, axes = np.linalg.eigh(0.5 * (self.inertia + self.inertia.T))
        if np.linalg.det(axes) < 0:
            axes[:, 0] = -axes[:, 0]
        return moments, mat_to_quat(axes)


def combine(parts: list[MassProps]) -> MassProps:
    """Mass properties of several rigid parts given in one frame, welded together."""
    if not parts:
        raise ValueError("combine() needs at least one part")
    mass = sum(p.mass for p in parts)
    if mass <= 0:
        raise ValueError(f"combined mass must be positive, got {mass}")
    com = sum(p.mass * p.com for p in parts) / mass
    inertia = np.zeros((3, 3))
    for p in parts:
        d = p.com - com
        inertia += p.inertia + p.mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return MassProps(mass, com, inertia)
