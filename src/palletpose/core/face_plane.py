"""Stage 5b: face-normal RANSAC for the vertical planes of a candidate that face the sensor.

A vertical plane is a line in the floor plane, so hypotheses are drawn from voxel pairs in
(a, b) and scored on all voxels at once (hypotheses × voxels, vectorized). The inlier
distance grows with range like the stereo error, as in the brick-pallet thesis:
t = clip(inlier_m + inlier_quadratic · z², inlier_m, inlier_max_m). Only voxels low in the band
(below the deck of the lowest pallet, ``FACE_FIT_MAX_H``) vote, so decks and loads seen from
above do not pull the line.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from palletpose.config import FaceConfig
from palletpose.core import _kernels as _k
from palletpose.core.seeding import generator_words, set_generator_words

__all__ = [
    "FACE_FIT_MAX_H",
    "FacePlane",
    "face_threshold",
    "fit_face_planes",
    "fit_face_planes_each",
    "fit_face_planes_packed",
    "fit_line_lsq",
]

FACE_FIT_MAX_H = 0.11  # m above the reference: below every catalogue deck (GMA stringer 0.105)

F64 = NDArray[np.float64]


@dataclass
class FacePlane:
    """A vertical plane in level coordinates: ``normal · (a, b) + offset`` is the signed distance
    (positive towards the sensor)."""

    normal: F64  # unit 2-vector
    offset: float
    inliers: NDArray[np.intp]  # voxel indices (into the array given to the fit)
    view_angle_deg: float  # angle between the normal and the direction to the sensor

    def distance(self, ab: NDArray) -> NDArray:
        return ab @ self.normal.astype(ab.dtype) + ab.dtype.type(self.offset)

    @property
    def lateral(self) -> F64:
        """The in-plane horizontal axis that is the pallet's y (left, looking into the pallet)."""
        return np.array([self.normal[1], -self.normal[0]])


def face_threshold(rng: NDArray | float, config: FaceConfig) -> NDArray:
    t = config.inlier_m + config.inlier_quadratic * np.asarray(rng, dtype=np.float64) ** 2
    return np.clip(t, config.inlier_m, config.inlier_max_m)


def fit_line_lsq(ab: NDArray, toward: F64, weights: NDArray | None = None) -> tuple[F64, float]:
    """Total-least-squares line through 2D points; normal oriented towards ``toward``."""
    a = np.asarray(ab[:, 0], dtype=np.float64)
    b = np.asarray(ab[:, 1], dtype=np.float64)
    if weights is None:
        ca, cb = a.mean(), b.mean()
        da, db = a - ca, b - cb
        sxx, syy, sxy = da @ da, db @ db, da @ db
    else:
        w = np.asarray(weights, dtype=np.float64)
        ws = w.sum()
        ca, cb = (w @ a) / ws, (w @ b) / ws
        da, db = a - ca, b - cb
        wa = w * da
        sxx, syy, sxy = wa @ da, (w * db) @ db, wa @ db
    # Closed form for the 2×2 scatter: the line runs along the major axis at angle theta.
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    n = np.array([-np.sin(theta), np.cos(theta)])
    if n[0] * (toward[0] - ca) + n[1] * (toward[1] - cb) < 0:
        n = -n
    return n, float(-(n[0] * ca + n[1] * cb))


# The reasons a face search stops early, by the compiled search's note kind.
_NOTES = (
    "too few voxels for a face",
    "candidate too small for a face line",
    "no face within the angle gate",
    "face plane has too few inliers",
    "face normal outside the angle gate",
    "face plane narrower than a pallet face",
)


def fit_face_planes(
    level: NDArray,
    rng: NDArray,
    viewpoint_ab: F64,
    config: FaceConfig,
    generator: np.random.Generator,
    min_span_m: float = 0.2,
) -> tuple[list[FacePlane], list[tuple[str, float, float]]]:
    """Up to ``max_planes`` vertical planes, each from the voxels the previous ones left.

    Returns the planes and the reasons (stage detail, value, threshold) why the search stopped
    early, for the diagnostics.
    """
    min_len = min(0.1, 0.5 * min_span_m)
    if _k.HAVE_NUMBA and level.dtype == np.float32 and np.asarray(rng).dtype == np.float32:
        # The compiled search (every round in one call), as for a batch of one.
        return fit_face_planes_each([level], [rng], viewpoint_ab, config, generator, min_span_m)[0]
    ab_all = np.asarray(level[:, :2], dtype=np.float64)
    thresh_all = face_threshold(rng, config)
    remaining = np.arange(len(ab_all))
    planes: list[FacePlane] = []
    notes: list[tuple[str, float, float]] = []
    cos_gate = np.cos(np.radians(config.max_angle_deg))
    vp_ab = np.asarray(viewpoint_ab, dtype=np.float64)
    for _ in range(config.max_planes):
        if len(remaining) < config.min_inliers:
            if not planes:
                notes.append((_NOTES[0], float(len(remaining)), config.min_inliers))
            break
        ab = ab_all[remaining]
        thr = thresh_all[remaining]
        n_pts = len(ab)
        K = config.iterations
        # One draw for both ends of the pairs (the stream of two draws of K, in one call).
        i, j = generator.integers(0, n_pts, (2, K))
        if _k.HAVE_NUMBA:
            status, value, normal, offset, mask, anchor, span, ang = _k.face_line_ransac(
                np.ascontiguousarray(ab),
                np.asarray(thr, dtype=np.float64),
                i,
                j,
                vp_ab,
                float(cos_gate),
                min_len,
                config.min_inliers,
            )
            offset, span, ang = float(offset), float(span), float(ang)
        else:
            status, value, normal, offset, mask, anchor = _ransac_round(
                ab, thr, i, j, viewpoint_ab, cos_gate, min_len, config.min_inliers
            )
            if status == 0:
                span, ang = _span_and_view_angle(ab[mask], normal, anchor, viewpoint_ab)
        if status == 1:
            notes.append((_NOTES[1], float(value), 0.1))
            break
        if status == 2:
            notes.append((_NOTES[2], float(value), config.max_angle_deg))
            break
        if status == 3:
            if not planes:
                notes.append((_NOTES[3], float(value), config.min_inliers))
            break
        members = remaining[mask]
        if (
            span >= min_span_m
            and ang <= config.max_angle_deg
            and len(members) >= config.min_inliers
        ):
            planes.append(FacePlane(normal, offset, members, ang))
        elif not planes:
            if ang > config.max_angle_deg:
                notes.append((_NOTES[4], ang, config.max_angle_deg))
            else:
                notes.append((_NOTES[5], span, min_span_m))
        remaining = remaining[~mask]
    return planes, notes


def fit_face_planes_each(
    levels: Sequence[NDArray],
    rngs: Sequence[NDArray],
    viewpoint_ab: F64,
    config: FaceConfig,
    generator: np.random.Generator,
    min_span_m: float = 0.2,
) -> list[tuple[list[FacePlane], list[tuple[str, float, float]]]]:
    """:func:`fit_face_planes` on each candidate in turn (``levels[i]``, ``rngs[i]``), drawing
    from ``generator`` in that order: the same planes and notes, in one compiled call where
    numba is."""
    compiled = _k.HAVE_NUMBA and all(
        lv.dtype == np.float32 and np.asarray(r).dtype == np.float32
        for lv, r in zip(levels, rngs, strict=True)
    )
    if not compiled or not levels:
        return [
            fit_face_planes(lv, r, viewpoint_ab, config, generator, min_span_m)
            for lv, r in zip(levels, rngs, strict=True)
        ]
    bounds = np.zeros(len(levels) + 1, np.int64)
    np.cumsum([len(lv) for lv in levels], out=bounds[1:])
    return fit_face_planes_packed(
        np.concatenate(levels), np.concatenate(rngs), bounds, viewpoint_ab, config, generator,
        min_span_m,
    )  # fmt: skip


def fit_face_planes_packed(
    level_all: NDArray[np.float32],
    rng_all: NDArray[np.float32],
    bounds: NDArray[np.int64],
    viewpoint_ab: F64,
    config: FaceConfig,
    generator: np.random.Generator | NDArray[np.uint64],
    min_span_m: float = 0.2,
    *,
    arrays: list | None = None,
) -> list[tuple[list[FacePlane], list[tuple[str, float, float]]]]:
    """:func:`fit_face_planes_each` (compiled; numba needed) of candidates given concatenated:
    candidate i's levels and ranges are ``level_all[bounds[i]:bounds[i + 1]]`` and
    ``rng_all[...]``, float32. ``generator``: a PCG64 Generator, or its state words
    (``seeding.fresh_words``), moved on by the draws either way. ``arrays``: a list that
    receives the planes packed, (normals, offsets, inliers concatenated, their bounds, planes
    per candidate), for compiled steps over all of them."""
    min_len = min(0.1, 0.5 * min_span_m)
    gen = generator if isinstance(generator, np.random.Generator) else None
    words = generator_words(gen) if gen is not None else generator
    normals, offsets, angles, flat, fb, kinds, values, n_planes, n_notes = _k.face_planes_each(
        np.ascontiguousarray(level_all),
        np.ascontiguousarray(rng_all),
        bounds,
        words,
        float(config.inlier_m),
        float(config.inlier_quadratic),
        float(config.inlier_max_m),
        config.max_planes,
        config.iterations,
        np.asarray(viewpoint_ab, dtype=np.float64),
        float(np.cos(np.radians(config.max_angle_deg))),
        min_len,
        config.min_inliers,
        float(min_span_m),
        float(config.max_angle_deg),
    )
    if gen is not None:
        set_generator_words(gen, words)
    if arrays is not None:
        arrays.extend((normals, offsets, flat, fb, n_planes))
    thresholds = _note_thresholds(config, min_span_m)
    fb_l = fb.tolist()
    offsets_l, angles_l = offsets.tolist(), angles.tolist()
    kinds_l, values_l = kinds.tolist(), values.tolist()
    out = []
    k = m = 0
    for np_c, nn_c in zip(n_planes.tolist(), n_notes.tolist(), strict=True):
        planes = [
            FacePlane(normals[q].copy(), offsets_l[q], flat[fb_l[q] : fb_l[q + 1]], angles_l[q])
            for q in range(k, k + np_c)
        ]
        notes = [
            (_NOTES[kinds_l[q]], float(values_l[q]), thresholds[kinds_l[q]])
            for q in range(m, m + nn_c)
        ]
        out.append((planes, notes))
        k += np_c
        m += nn_c
    return out


def _note_thresholds(config: FaceConfig, min_span_m: float) -> tuple:
    """The threshold reported with each note kind (``_NOTES``)."""
    return (
        config.min_inliers,
        0.1,
        config.max_angle_deg,
        config.min_inliers,
        config.max_angle_deg,
        min_span_m,
    )


def _span_and_view_angle(
    inl: F64, normal: F64, anchor: F64, viewpoint_ab: F64
) -> tuple[float, float]:
    """Extent of the inliers along the line, and the angle between the normal and the
    direction from their centre to the viewpoint (deg)."""
    span = float(np.ptp(inl @ np.array([normal[1], -normal[0]]))) if len(inl) else 0.0
    c = inl.mean(axis=0) if len(inl) else anchor
    tv = viewpoint_ab - c
    cos_v = normal @ tv / (np.linalg.norm(tv) + 1e-12)
    return span, float(np.degrees(np.arccos(np.clip(cos_v, -1, 1))))


def _ransac_round(
    ab: F64,
    thr: NDArray,
    i: NDArray,
    j: NDArray,
    viewpoint_ab: F64,
    cos_gate: float,
    min_len: float,
    min_inliers: int,
) -> tuple[int, float, F64, float, NDArray[np.bool_], F64]:
    """One round of the face-line RANSAC (numpy; ``_kernels.face_line_ransac`` compiled):
    (status, value, normal, offset, inliers, anchor), status 0 found, 1 all pairs too short,
    2 none within the angle gate, 3 too few inliers; anchor: the best hypothesis' point."""
    none = np.zeros(len(ab), dtype=bool)
    d = ab[j] - ab[i]
    length = np.linalg.norm(d, axis=1)
    ok = length >= min_len
    if not ok.any():
        return 1, float(length.max(initial=0)), np.zeros(2), 0.0, none, np.zeros(2)
    d = d[ok] / length[ok, None]
    p = ab[i[ok]]
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    to_view = viewpoint_ab - (p + ab[j[ok]]) / 2
    to_view /= np.linalg.norm(to_view, axis=1, keepdims=True) + 1e-12
    s = np.sign(np.einsum("ij,ij->i", n, to_view))
    n *= np.where(s == 0, 1.0, s)[:, None]
    cosang = np.einsum("ij,ij->i", n, to_view)
    gate = cosang >= cos_gate
    if not gate.any():
        deg = float(np.degrees(np.arccos(np.clip(cosang.max(), -1, 1))))
        return 2, deg, np.zeros(2), 0.0, none, np.zeros(2)
    n, p = n[gate], p[gate]
    off = -np.einsum("ij,ij->i", n, p)
    dist = np.abs(ab @ n.T + off)
    counts = (dist <= thr[:, None]).sum(axis=0)
    cost = np.minimum(dist**2, (thr**2)[:, None]).sum(axis=0)
    best = int(np.argmin(cost))  # MSAC
    if counts[best] < min_inliers:
        return 3, float(counts[best]), np.zeros(2), 0.0, none, p[best]
    mask = dist[:, best] <= thr
    normal, offset = n[best], float(off[best])
    for _ in range(2):
        normal, offset = fit_line_lsq(ab[mask], viewpoint_ab)
        mask = np.abs(ab @ normal + offset) <= thr
        if mask.sum() < 3:
            break
    return 0, 0.0, normal, offset, mask, p[best]
