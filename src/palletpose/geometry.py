"""Pure-numpy geometry helpers with shape-checked inputs.

Transforms are 4×4 homogeneous matrices named by their frames (``T_target_source``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "as_points",
    "check_transform",
    "cross3",
    "invert_transform",
    "make_transform",
    "rot_x",
    "rot_y",
    "rot_z",
    "signed_angle_about",
    "stable_argsort",
    "transform_points",
    "unit",
    "yaw_deg_of",
]

F64 = NDArray[np.float64]


def as_points(points: Any, name: str = "points") -> NDArray[np.floating[Any]]:
    """Check an N×3 (or H×W×3) float array and return it as N×3 (a view when possible)."""
    arr = np.asarray(points)
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"{name}: expected a numeric array, got dtype {arr.dtype}")
    if arr.ndim == 3 and arr.shape[2] == 3:
        arr = arr.reshape(-1, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (N, 3) or (H, W, 3), got {arr.shape}")
    if arr.dtype.kind != "f":
        arr = arr.astype(np.float64)
    return arr


def check_transform(T: Any, name: str = "transform") -> F64:
    """Return ``T`` as a 4×4 float64 rigid transform, or raise ``ValueError`` naming it."""
    arr = np.asarray(T, dtype=np.float64)
    if arr.shape != (4, 4):
        raise ValueError(f"{name}: expected a 4x4 matrix, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains NaN or inf")
    # np.allclose's tests (|a - b| <= atol + 1e-5 |b|) written out: a mount is checked on
    # every frame, and allclose's set-up costs several times the arithmetic.
    if not (np.abs(arr[3] - _LAST_ROW) <= 1e-6 + 1e-5 * _LAST_ROW).all():
        raise ValueError(f"{name}: last row must be [0, 0, 0, 1], got {arr[3].tolist()}")
    R = arr[:3, :3]
    if not (np.abs(R.T @ R - _EYE3) <= 1e-4 + 1e-5 * _EYE3).all() or np.linalg.det(R) < 0:
        raise ValueError(f"{name}: the rotation block is not a proper rotation")
    return arr


_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_EYE3 = np.eye(3)


def make_transform(R: Any = None, t: Any = None) -> F64:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = np.asarray(R, dtype=np.float64).reshape(3, 3)
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert_transform(T: Any) -> F64:
    T = np.asarray(T, dtype=np.float64)
    out = np.eye(4)
    R = T[:3, :3]
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def transform_points(T: Any, points: Any) -> NDArray[np.floating[Any]]:
    """Apply ``T`` (4×4) to N×3 points."""
    T = np.asarray(T)
    pts = as_points(points)
    return pts @ T[:3, :3].T.astype(pts.dtype) + T[:3, 3].astype(pts.dtype)


def rot_x(a: float) -> F64:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> F64:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> F64:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def unit(v: Any) -> F64:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def cross3(a: Any, b: Any) -> F64:
    """Cross product of two 3-vectors, or row by row of two N×3 arrays: ``np.cross``'s value
    at a fraction of its cost (which is mostly broadcasting set-up for such small inputs)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim == 2 and a.shape == b.shape and a.shape[1] == 3:
        a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
        b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
        out = np.empty_like(a)
        out[:, 0] = a1 * b2 - a2 * b1
        out[:, 1] = a2 * b0 - a0 * b2
        out[:, 2] = a0 * b1 - a1 * b0
        return out
    if a.size != 3 or b.size != 3:
        raise ValueError(
            f"cross3: expected two 3-vectors or two N×3 arrays, got {a.shape}, {b.shape}"
        )
    a0, a1, a2 = (float(x) for x in a.reshape(3))
    b0, b1, b2 = (float(x) for x in b.reshape(3))
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def stable_argsort(x: Any) -> NDArray[np.intp]:
    """``np.argsort(x, kind="stable")`` of a 1-D array: numpy's default sort (vectorized,
    several times the stable one), then equal keys back in index order."""
    x = np.asarray(x)
    if x.ndim != 1:
        raise ValueError(f"x: expected a 1-D array, got shape {x.shape}")
    order = np.argsort(x)
    if len(x) < 2:
        return order
    xs = x[order]
    tie = xs[1:] == xs[:-1]
    if xs.dtype.kind == "f":
        tie |= np.isnan(xs[1:]) & np.isnan(xs[:-1])  # NaNs sort last, as equals
    if tie.any():
        # Maximal runs of equal keys: positions [start, end] in sorted order.
        edges = np.diff(np.concatenate(([False], tie, [False])).astype(np.int8))
        for start, end in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
            order[start : end + 1] = np.sort(order[start : end + 1])
    return order


def signed_angle_about(a: Any, b: Any, axis: Any) -> float:
    """Angle from ``a`` to ``b`` about ``axis`` (radians), both projected onto its plane."""
    axis = unit(axis)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a = a - axis * (a @ axis)
    b = b - axis * (b @ axis)
    return float(np.arctan2(axis @ cross3(a, b), a @ b))


def yaw_deg_of(pallet_x: Any, floor_up: Any, view_dir: Any = (0.0, 0.0, 1.0)) -> float:
    """Yaw as CONVENTIONS.md defines it: from the sensor's viewing direction to the pallet's x
    axis, both projected onto the floor, counter-clockwise seen from above (about ``floor_up``).
    """
    return float(np.degrees(signed_angle_about(view_dir, pallet_x, floor_up)))
