"""Rigid transforms for the model builder: quaternions (w, x, y, z), rotation matrices, pose composition.

Plain numpy so that the builder's geometry is easy to test by hand; MuJoCo's own conventions are kept
(a child's pose is (pos, quat) in its parent's frame; x_parent = pos + R(quat) @ x_child).
"""
from __future__ import annotations

import numpy as np


def quat_to_mat(quat) -> np.ndarray:
    """Rotation matrix of a (w, x, y, z) quaternion (normalised first)."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def mat_to_quat(mat) -> np.ndarray:
    """(w, x, y, z) quaternion of a proper rotation matrix, with w >= 0."""
    m = np.asarray(mat, dtype=float)
    if np.linalg.det(m) < 0:
        raise ValueError("mat_to_quat needs a proper rotation (det +1), got a reflection")
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product a * b (apply b first, then a)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def compose(pos_a, quat_a, pos_b, quat_b) -> tuple[np.ndarray, np.ndarray]:
    """Pose of frame B in frame A's parent, given A in its parent and B in A."""
    pos = np.asarray(pos_a, float) + quat_to_mat(quat_a) @ np.asarray(pos_b, float)
    quat = quat_mul(quat_a, quat_b)
    return pos, quat / np.linalg.norm(quat)


def transform_points(points, pos, quat) -> np.ndarray:
    """Points (n, 3) given in a child frame, expressed in its parent frame."""
    return np.asarray(points, float) @ quat_to_mat(quat).T + np.asarray(pos, float)
