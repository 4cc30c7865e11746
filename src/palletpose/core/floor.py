"""Stage 2a: the floor plane, from a known mount, fitted by RANSAC, or tracked.

The fit draws points from the lower part of the view and keeps planes whose normal lies
within ``max_tilt_deg`` of gravity's likely direction. When several planes are well supported
(a pallet deck seen from above, a loading plate) the lowest one is the floor.

On a stream from one camera the floor moves little between frames: :func:`track_floor`
refines the previous frame's floor on the new samples (one refinement instead of a RANSAC
and three), and reports why when that floor no longer holds, so that the caller fits afresh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from palletpose.config import FloorConfig
from palletpose.core import _kernels as _k
from palletpose.core.points import PreparedFrame
from palletpose.core.seeding import fresh_generator, fresh_words
from palletpose.geometry import cross3, stable_argsort
from palletpose.types import FloorEstimate

__all__ = [
    "FloorFitError",
    "TrackLost",
    "estimate_floor",
    "fit_floor_ransac",
    "floor_from_mount",
    "floor_noise",
    "noise_about_plane",
    "track_floor",
]

F64 = NDArray[np.float64]
_COS_HALF_DEG = float(np.cos(np.radians(0.5)))  # refinement seeds differ by more in tilt
_COS_2_DEG = float(np.cos(np.radians(2.0)))  # a plane this parallel to the best may replace it
# Seeds whose first refits agree this closely (tilt, viewpoint height) refine to the same
# plane: on the benchmark frames, always within 0.01 deg and 0.1 mm of each other.
_COS_SAME_FIT = float(np.cos(np.radians(0.05)))
_H_SAME_FIT = 0.001


class FloorFitError(RuntimeError):
    """No floor plane could be found (too few points or none near horizontal)."""


@dataclass
class FloorNoise:
    """Height noise of floor points against range: sigma(z) = c0 + c2 * z**2."""

    c0: float
    c2: float

    def __post_init__(self) -> None:
        # Plain Python floats: with float32 arrays they compute in float32 (numpy scalars
        # would not), which the band's compiled pass relies on.
        self.c0 = float(self.c0)
        self.c2 = float(self.c2)

    def sigma(self, z: NDArray[np.floating] | float) -> NDArray[np.floating] | float:
        return self.c0 + self.c2 * np.asarray(z) ** 2


def floor_from_mount(T_base_input: F64) -> FloorEstimate:
    """The floor z = 0 of the base frame, expressed in the input frame."""
    normal = T_base_input[2, :3].copy()
    offset = float(T_base_input[2, 3])
    return _describe(normal, offset, "mount", 0, 0.0)


def _describe(normal: F64, offset: float, source: str, inliers: int, rms: float) -> FloorEstimate:
    # Pitch/roll of an optical camera relative to the floor: the angle of the floor normal from
    # the camera's -y axis about x (pitch, positive = looking down) and about z (roll).
    if isinstance(normal, np.ndarray) and normal.dtype == np.float64 and normal.shape == (3,):
        # np.linalg.norm's value (the square root of the same BLAS dot) without its checks
        n = normal / math.sqrt(normal.dot(normal))
    else:
        n = normal / np.linalg.norm(normal)
    # signed_angle_about(-y, n, x) and (-y, n, z) written out: projected onto the plane of x
    # (z), n is (0, n1, n2) ((n0, n1, 0)), and the angle's sine and cosine terms are -n2 (n0)
    # and -n1, exactly (+ 0.0: the products with zero made a negative zero positive there).
    # Both angles in one call: numpy's arctan2 gives each element what it gives it alone.
    n0, n1, n2 = float(n[0]), float(n[1]), float(n[2])
    pitch, roll = np.degrees(np.arctan2((-n2 + 0.0, n0 + 0.0), (-n1 + 0.0, -n1 + 0.0))).tolist()
    return FloorEstimate(
        normal=n,
        offset=float(offset),
        source=source,
        inliers=int(inliers),
        rms_m=float(rms),
        camera_height_m=float(offset),
        pitch_deg=float(pitch),
        roll_deg=float(roll),
    )


def _range_and_threshold(
    pts: NDArray, viewpoint: F64, config: FloorConfig
) -> tuple[NDArray, NDArray]:
    """Each sample's range and its inlier distance (grows with range² for stereo noise)."""
    rng_pts = np.linalg.norm(pts - viewpoint, axis=1)
    return rng_pts, config.inlier_m + config.inlier_quadratic * rng_pts**2


def _ranged(
    pts: NDArray, viewpoint: F64, config: FloorConfig
) -> tuple[tuple[NDArray, NDArray], tuple[NDArray, NDArray, NDArray, NDArray]]:
    """:func:`_range_and_threshold` and :func:`_by_range` of ``pts``."""
    if _k.HAVE_NUMBA and len(pts):
        pts = np.ascontiguousarray(pts, dtype=np.float64)
        rng_pts, thresh = _k.floor_ranges(
            pts,
            np.asarray(viewpoint, dtype=np.float64),
            float(config.inlier_m),
            float(config.inlier_quadratic),
        )
        done, order = _k.stable_order(rng_pts)
        if not done:
            order = stable_argsort(rng_pts)
        return (rng_pts, thresh), (order, *_k.floor_by_range(pts, rng_pts, thresh, order))
    rng_pts, thresh = _range_and_threshold(pts, viewpoint, config)
    return (rng_pts, thresh), _by_range(pts, rng_pts, thresh)


def _by_range(
    pts: NDArray, rng_pts: NDArray, thresh: NDArray
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Order (stable), points, ranges and thresholds sorted by range, as the refinement
    wants them: its noise model's range bins are then contiguous runs."""
    order_r = stable_argsort(rng_pts)
    return (
        order_r,
        np.ascontiguousarray(pts[order_r], dtype=np.float64),
        np.ascontiguousarray(rng_pts[order_r], dtype=np.float64),
        np.ascontiguousarray(thresh[order_r], dtype=np.float64),
    )


def _estimate(
    frame: PreparedFrame,
    normal: F64,
    offset: float,
    source: str,
    pts: NDArray,
    inliers: NDArray[np.bool_],
) -> FloorEstimate:
    """The estimate of a fitted or tracked floor, with the rms of the ``inliers`` among
    ``pts`` and the camera height."""
    # Residuals of all samples, then the inliers' (each row's product is the same): a third
    # of the cost of copying the inlier rows out first.
    if _k.HAVE_NUMBA and pts.dtype == np.float64 and pts.flags.c_contiguous and len(pts):
        count, rms = _k.inlier_rms(
            pts, np.asarray(normal, dtype=np.float64), float(offset), inliers
        )
        fl = _describe(normal, offset, source, int(count), float(rms))
    else:
        res = (pts @ normal)[inliers] + offset
        rms = float(np.sqrt(np.mean(res**2))) if len(res) else 0.0
        fl = _describe(normal, offset, source, len(res), rms)
    if not frame.organized:
        fl.pitch_deg = fl.roll_deg = 0.0  # only meaningful for an optical camera
    fl.camera_height_m = float(normal @ frame.viewpoint + offset)
    return fl


_Ranged = tuple[tuple[NDArray, NDArray], tuple[NDArray, NDArray, NDArray, NDArray]]


def _sampled_and_ranged(
    frame: PreparedFrame, config: FloorConfig, rng: np.random.Generator
) -> tuple[NDArray, _Ranged | None]:
    """:func:`_sample_floor_points` and, with at least ``min_inliers`` samples, their
    :func:`_ranged` (None below that): for a depth image where numba is, in one compiled call
    after the draw."""
    if not (_k.HAVE_NUMBA and frame.organized):
        pts = _sample_floor_points(frame, config, rng)
        if len(pts) < max(3, config.min_inliers):
            return pts, None
        return pts, _ranged(pts, frame.viewpoint, config)
    rr, cc, pick = _floor_draw(frame, config, rng)
    if (len(pick) or len(rr)) < max(3, config.min_inliers):
        if len(pick):
            rr, cc = rr[pick], cc[pick]
        return _k.pixel_points(frame.depth, *frame.slopes(), rr, cc), None
    pts, rng_pts, thresh, order, pts_r, rng_r, thr_r = _k.floor_samples(
        frame.depth,
        *frame.slopes(),
        rr,
        cc,
        pick,
        np.asarray(frame.viewpoint, dtype=np.float64),
        float(config.inlier_m),
        float(config.inlier_quadratic),
    )
    return pts, ((rng_pts, thresh), (order, pts_r, rng_r, thr_r))


def _samples_ranged(frame: PreparedFrame, config: FloorConfig) -> tuple[int, _Ranged | None]:
    """The sample count and :func:`_sampled_and_ranged`'s ranged samples drawn from the floor
    seed's generator; for a depth image where numba is, in one compiled call drawing from
    the generator's state words (the same values, without the generator's ~0.1 ms a frame)."""
    if not (_k.HAVE_NUMBA and frame.organized):
        pts, ranged = _sampled_and_ranged(frame, config, fresh_generator(config.seed, "floor"))
        return len(pts), ranged
    assert frame.depth is not None
    n_pts, pts, rng_pts, thresh, order, pts_r, rng_r, thr_r = _k.floor_samples_image(
        frame.depth,
        *frame.slopes(),
        *_lattice_of(frame, config),
        int(config.sample_points),
        fresh_words(config.seed, "floor"),
        np.asarray(frame.viewpoint, dtype=np.float64),
        float(config.inlier_m),
        float(config.inlier_quadratic),
        max(3, int(config.min_inliers)),
    )
    if n_pts < max(3, config.min_inliers):
        return int(n_pts), None
    return int(n_pts), ((rng_pts, thresh), (order, pts_r, rng_r, thr_r))


def _floor_draw(
    frame: PreparedFrame, config: FloorConfig, rng: np.random.Generator
) -> tuple[NDArray, NDArray, NDArray]:
    """The lattice's valid pixels (rows, columns) and the draw of ``sample_points`` of them,
    as indices into those (empty when there are no more than that: all are taken)."""
    rr, cc = _floor_lattice(frame, config)
    if len(rr) > config.sample_points:
        return rr, cc, rng.choice(len(rr), config.sample_points, replace=False)
    return rr, cc, np.empty(0, np.int64)


def _floor_lattice(frame: PreparedFrame, config: FloorConfig) -> tuple[NDArray, NDArray]:
    """Rows and columns of the valid pixels of a regular lattice over the lower rows."""
    assert frame.depth is not None
    r0, step = _lattice_of(frame, config)
    if _k.HAVE_NUMBA:
        return _k.lattice_pixels(frame.depth, r0, step)
    H, W = frame.depth.shape
    rr, cc = np.nonzero(frame.depth[r0::step, ::step] > 0)
    return np.arange(r0, H, step)[rr], np.arange(0, W, step)[cc]


def _sample_floor_points(
    frame: PreparedFrame, config: FloorConfig, rng: np.random.Generator
) -> NDArray:
    if frame.organized:
        # A regular lattice over the lower rows, then a random subset of the valid pixels.
        rr, cc, pick = _floor_draw(frame, config, rng)
        if len(pick):
            rr, cc = rr[pick], cc[pick]
        if _k.HAVE_NUMBA:
            assert frame.rays is not None
            return _k.pixel_points(frame.depth, *frame.slopes(), rr, cc)
        return frame.points_at(rr, cc).astype(np.float64)
    assert frame.points is not None
    pts = frame.points
    if len(pts) == 0:
        return np.empty((0, 3))
    # Lower part of the cloud along the up prior.
    h = pts @ frame.up_prior.astype(np.float32)
    cut = np.quantile(h, config.lower_fraction)
    cand = np.flatnonzero(h <= cut)
    if len(cand) > config.sample_points:
        cand = rng.choice(cand, config.sample_points, replace=False)
    return pts[cand].astype(np.float64)


def fit_floor_ransac(
    pts: NDArray, up_prior: F64, viewpoint: F64, config: FloorConfig, rng: np.random.Generator
) -> tuple[F64, float, NDArray[np.bool_]]:
    """RANSAC a near-horizontal plane; return (unit up normal, offset, inlier mask)."""
    normal, offset, mask, _ = _fit_floor(pts, up_prior, viewpoint, config, rng)
    return normal, offset, mask


def _fit_floor(
    pts: NDArray,
    up_prior: F64,
    viewpoint: F64,
    config: FloorConfig,
    rng: np.random.Generator,
    ranged: _Ranged | None = None,
) -> tuple[F64, float, NDArray[np.bool_], FloorNoise]:
    """:func:`fit_floor_ransac`, and the noise of the inliers about the final plane;
    ``ranged``: :func:`_ranged` of ``pts`` when the caller has it."""
    n_pts = len(pts)
    if n_pts < max(3, config.min_inliers):
        raise FloorFitError(f"only {n_pts} points to fit the floor on (need {config.min_inliers})")
    (_, thresh), by_range = ranged if ranged is not None else _ranged(pts, viewpoint, config)
    K = config.iterations
    idx = rng.integers(0, n_pts, size=(K, 3))
    if _k.HAVE_NUMBA:
        return _fit_floor_compiled(pts, idx, thresh, by_range, up_prior, viewpoint, config)
    a, b, c = pts[idx[:, 0]], pts[idx[:, 1]], pts[idx[:, 2]]
    n = cross3(b - a, c - a)  # np.cross's value, without its set-up cost
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    n[ok] /= norm[ok, None]
    flip = (n @ up_prior) < 0
    n[flip] *= -1
    cos_tilt = n @ up_prior
    ok &= cos_tilt >= np.cos(np.radians(config.max_tilt_deg))
    if not ok.any():
        raise FloorFitError("no near-horizontal plane among the floor hypotheses")
    n = n[ok]
    a = a[ok]
    off = -np.einsum("ij,ij->i", n, a)
    # MSAC: a truncated quadratic cost prefers the plane that fits its inliers tightly, so a
    # slightly tilted plane that also grazes object bases cannot outvote the floor.
    dist = np.abs(pts @ n.T + off)  # N×K
    counts = (dist <= thresh[:, None]).sum(axis=0)
    cost = np.minimum(dist**2, (thresh**2)[:, None]).sum(axis=0)
    best = int(np.argmin(cost))
    if counts[best] < config.min_inliers:
        raise FloorFitError(
            f"best floor plane has {int(counts[best])} inliers (need {config.min_inliers})"
        )
    # A deck or plate seen from above can outvote the floor: prefer a well-supported plane
    # parallel to the best one and clearly below it.
    height = off + n @ viewpoint  # the viewpoint's height above each plane
    parallel = n @ n[best] >= _COS_2_DEG
    strong = np.flatnonzero((counts >= 0.6 * counts[best]) & parallel)
    lowest = strong[np.argmax(height[strong])]
    if height[lowest] > height[best] + 0.05:
        best = int(lowest)
    # Refine the best few distinct hypotheses; their local optima can differ on a noisy or
    # cluttered floor, so the winner is chosen after refinement, by a common noise model.
    # (a stable order, as the compiled fit's: equal costs keep their hypotheses' order)
    order = [best] + [int(k) for k in np.argsort(cost, kind="stable") if k != best]
    seeds: list[int] = []
    for k in order:
        if len(seeds) == 3:
            break
        if all(n[k] @ n[j] < _COS_HALF_DEG or abs(off[k] - off[j]) > 0.01 for j in seeds):
            seeds.append(k)
    return _floor_from_seeds(n, off, seeds, by_range, up_prior, viewpoint)


def _floor_from_seeds(
    n: F64,
    off: F64,
    seeds: list[int],
    by_range: tuple[NDArray, NDArray, NDArray, NDArray],
    up_prior: F64,
    viewpoint: F64,
) -> tuple[F64, float, NDArray[np.bool_], FloorNoise]:
    """:func:`_fit_floor` from its seeds on (hypotheses ``n``, ``off``; the samples in range
    order, ``by_range``): each distinct seed refined, the refined planes scored by one noise
    model, the winner and its noise. The part of the floor a RANSAC plane fit (Open3D's
    ``segment_plane``) does not do; the benchmark times it on its own."""
    # Refinement works on the points in range order: no sort per iteration.
    order_r, pts_r, rng_r, thr_r = by_range
    n_pts = len(order_r)
    seeds = _distinct_seeds(pts_r, thr_r, n, off, seeds, up_prior, viewpoint)
    refined = [_refine_floor(pts_r, rng_r, thr_r, n[k], float(off[k]), up_prior) for k in seeds]
    pts, rng_pts = pts_r, rng_r
    noise0 = refined[0][3]
    sig = noise0.sigma(rng_pts)
    band = 0.004 + 3.0 * np.asarray(sig)
    w = 1.0 / (np.asarray(sig) + 0.002) ** 2
    scores = [float(w[np.abs(pts @ nn + oo) <= band].sum()) for nn, oo, *_ in refined]
    pick = int(np.argmax(scores))
    # As above: a parallel, well-supported plane clearly below the winner is the floor.
    for k, (nn, oo, *_) in enumerate(refined):
        lower = (oo + nn @ viewpoint) > (refined[pick][1] + refined[pick][0] @ viewpoint) + 0.05
        if lower and nn @ refined[pick][0] >= _COS_2_DEG and scores[k] >= 0.3 * scores[pick]:
            pick = k
    normal, offset, mask_r, _, final_noise = refined[pick]
    mask = np.zeros(n_pts, dtype=bool)
    mask[order_r] = mask_r
    return normal, offset, mask, final_noise


def _fit_floor_compiled(
    pts: NDArray,
    idx: NDArray[np.int64],
    thresh: NDArray,
    by_range: tuple[NDArray, NDArray, NDArray, NDArray],
    up_prior: F64,
    viewpoint: F64,
    config: FloorConfig,
) -> tuple[F64, float, NDArray[np.bool_], FloorNoise]:
    """:func:`_fit_floor` after its draw, in one compiled call (``_kernels.floor_fit_samples``,
    which :func:`estimate_floor`'s fit of a depth image ends with too)."""
    order_r, pts_r, rng_r, thr_r = by_range
    status, normal, offset, mask, c0, c2, _, _, best_count, _ = _k.floor_fit_samples(
        np.ascontiguousarray(pts, dtype=np.float64),
        np.ascontiguousarray(thresh, dtype=np.float64),
        order_r,
        pts_r,
        rng_r,
        thr_r,
        idx,
        *_fit_constants(viewpoint, up_prior, config),
    )
    _raise_fit_error(int(status), int(best_count), config)
    return normal, float(offset), mask, FloorNoise(float(c0), float(c2))


def _fit_constants(viewpoint: F64, up_prior: F64, config: FloorConfig) -> tuple:
    """The arguments ``_kernels.floor_fit_samples`` takes after the samples and triples."""
    return (
        np.asarray(viewpoint, dtype=np.float64),
        np.asarray(up_prior, dtype=np.float64),
        float(np.cos(np.radians(config.max_tilt_deg))),
        int(config.min_inliers),
        _COS_2_DEG,
        _COS_HALF_DEG,
        _COS_SAME_FIT,
        _H_SAME_FIT,
    )


def _raise_fit_error(status: int, value: int, config: FloorConfig) -> None:
    """The :class:`FloorFitError` of a compiled fit's status (none for 0); ``value``: the
    sample count (status 3) or the best hypothesis' inliers (2)."""
    if status == 3:
        raise FloorFitError(f"only {value} points to fit the floor on (need {config.min_inliers})")
    if status == 1:
        raise FloorFitError("no near-horizontal plane among the floor hypotheses")
    if status == 2:
        raise FloorFitError(f"best floor plane has {value} inliers (need {config.min_inliers})")


def _distinct_seeds(
    pts: NDArray,
    thresh: NDArray,
    n: F64,
    off: F64,
    seeds: list[int],
    up_prior: F64,
    viewpoint: F64,
) -> list[int]:
    """The refinement ``seeds`` (hypotheses ``n``, ``off``) whose first refit differs from
    that of every seed kept before it: the unweighted least-squares plane on the hypothesis'
    inliers, which :func:`_refine_floor` starts from. Seeds whose first refits agree within
    0.05 deg and 1 mm (viewpoint height) have fallen into the same basin; refining them again
    costs a seed and gives the same floor."""
    kept: list[int] = []
    fits: list[tuple[F64, float]] = []
    for k in seeds:
        mask = np.abs(pts @ n[k] + off[k]) <= thresh
        nn, oo = _lsq_plane(pts[mask], up_prior)
        h = oo + float(nn @ viewpoint)
        if any(nn @ f >= _COS_SAME_FIT and abs(h - fh) <= _H_SAME_FIT for f, fh in fits):
            continue
        kept.append(k)
        fits.append((nn, h))
    return kept


def _refine_floor(
    pts: NDArray,
    rng_pts: NDArray,
    thresh: NDArray,
    n0: F64,
    off0: float,
    up_prior: F64,
) -> tuple[F64, float, NDArray[np.bool_], FloorNoise, FloorNoise]:
    """Iteratively reweighted refit of one hypothesis; ``pts`` sorted by range ``rng_pts``.
    Returns (normal, offset, inliers, the noise that set them, the noise about the result)."""
    if _k.HAVE_NUMBA:
        normal, offset, mask, c0, c2, f0, f2 = _k.refine_floor(
            pts,
            rng_pts,
            thresh,
            np.asarray(n0, dtype=np.float64),
            off0,
            up_prior.astype(float),
            True,
        )
        return (
            normal,
            float(offset),
            mask,
            FloorNoise(float(c0), float(c2)),
            FloorNoise(float(f0), float(f2)),
        )
    mask = np.abs(pts @ n0 + off0) <= thresh
    weights = np.ones(len(pts))
    noise = FloorNoise(0.0, 0.0)
    for _ in range(3):
        normal, offset = _lsq_plane(pts[mask], up_prior, weights[mask])
        # Tighten to the measured noise so low boards and bases do not tilt the fit, and
        # weight by inverse variance: near floor is precise and rarely cluttered.
        res = pts @ normal + offset
        noise = _noise_of(res[mask], rng_pts[mask])
        sig = noise.sigma(rng_pts)
        tight = np.minimum(thresh, 0.004 + 3.0 * sig)
        mask = np.abs(res) <= tight
        weights = 1.0 / (np.asarray(sig) + 0.002) ** 2
        if mask.sum() < 3:
            mask = np.abs(res) <= thresh
    normal, offset = _lsq_plane(pts[mask], up_prior, weights[mask])
    final = _noise_of((pts[mask] @ normal + offset), rng_pts[mask])
    return normal, offset, mask, noise, final


def _lsq_plane(pts: NDArray, up_prior: F64, w: NDArray | None = None) -> tuple[F64, float]:
    w = np.ones(len(pts)) if w is None else w
    # No weight (a tracked floor with nothing near it): a NaN plane, which has no inliers,
    # as the compiled refinement gives; without numpy's warning about it.
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (pts * w[:, None]).sum(axis=0) / w.sum()
    d = pts - c
    _, evecs = np.linalg.eigh((d * w[:, None]).T @ d)
    n = evecs[:, 0]
    if n @ up_prior < 0:
        n = -n
    return n, float(-n @ c)


def floor_noise(pts: NDArray, normal: F64, offset: float, viewpoint: F64) -> FloorNoise:
    """Fit sigma(z) = c0 + c2 z² to the floor inliers' height residuals (robust, binned)."""
    res = pts @ normal + offset
    z = np.linalg.norm(pts - viewpoint, axis=1)
    order = stable_argsort(z)
    return _noise_of(res[order], z[order])


def _noise_of(res: NDArray, z: NDArray) -> FloorNoise:
    """sigma(z) = c0 + c2 z² from residuals ``res`` at ranges ``z`` (ascending)."""
    if len(z) < 50:
        return FloorNoise(float(1.4826 * np.median(np.abs(res))) if len(res) else 0.0, 0.0)
    # Six equal-count range bins at once: robust sigma per bin, then a line in z².
    k = len(z) // 6 * 6
    zz = z[:k].reshape(6, -1)
    rr = res[:k].reshape(6, -1)
    med = np.median(rr, axis=1, keepdims=True)
    ss = 1.4826 * np.median(np.abs(rr - med), axis=1)
    x = zz.mean(axis=1) ** 2
    A = np.stack([np.ones(6), x], axis=1)
    coef, *_ = np.linalg.lstsq(A, ss, rcond=None)
    return FloorNoise(max(0.0, float(coef[0])), max(0.0, float(coef[1])))


@dataclass(frozen=True)
class TrackLost:
    """Why a tracked floor does not hold: ``out_of_view`` when too little floor is near the
    previous one (up close to a load, occluded), else it moved more than a frame's step."""

    reason: str
    out_of_view: bool


def track_floor(
    frame: PreparedFrame, config: FloorConfig, prior: FloorEstimate
) -> tuple[FloorEstimate, FloorNoise] | TrackLost:
    """The floor of ``frame`` refined from ``prior`` (the previous frame's), or why not.

    The refinement is the one a fitted floor gets (inliers within the range-dependent
    threshold, reweighted by the measured noise), started from ``prior`` on the samples a fit
    would draw. It does not hold, and the reason is returned, when its inliers fall below
    ``min_inliers`` or when the plane moved more than ``track_max_step_deg`` or
    ``track_max_step_m`` (camera height) from ``prior``: the previous floor is then out of
    view or the refinement slid onto another surface."""
    n_pts, ranged = _samples_ranged(frame, config)
    if ranged is None:
        return TrackLost(f"only {n_pts} floor samples (need {config.min_inliers})", True)
    _, (_, pts_r, rng_r, thr_r) = ranged
    normal, offset, mask_r, _, noise = _refine_floor(
        pts_r,
        rng_r,
        thr_r,
        np.asarray(prior.normal, dtype=np.float64),
        float(prior.offset),
        frame.up_prior,
    )
    count = int(mask_r.sum())
    if count < config.min_inliers:
        return TrackLost(
            f"{count} floor inliers near the previous floor (need {config.min_inliers})", True
        )
    step_deg = float(np.degrees(np.arccos(np.clip(normal @ prior.normal, -1.0, 1.0))))
    if step_deg > config.track_max_step_deg:
        return TrackLost(
            f"floor tilted {step_deg:.2f} deg from the previous frame's"
            f" (max {config.track_max_step_deg:g})",
            False,
        )
    height = float(normal @ frame.viewpoint + offset)
    step_m = abs(height - prior.camera_height_m)
    if step_m > config.track_max_step_m:
        return TrackLost(
            f"camera height moved {step_m:.3f} m from the previous frame's"
            f" (max {config.track_max_step_m:g})",
            False,
        )
    return _estimate(frame, normal, offset, "tracked", pts_r, mask_r), noise


def noise_about_plane(
    frame: PreparedFrame, config: FloorConfig, normal: F64, offset: float
) -> tuple[FloorNoise, int, float]:
    """Height noise of the floor about a known plane (a mount's floor), with the inlier count
    and rms: the samples a fit would draw, inliers within the range-dependent threshold,
    tightened to the measured noise as the refinement does, the plane held fixed. No noise
    (zeros) when too little floor is in view."""
    _, ranged = _samples_ranged(frame, config)
    if ranged is None:
        return FloorNoise(0.0, 0.0), 0, 0.0
    _, (_, pts_r, rng_r, thr_r) = ranged
    n = np.asarray(normal, dtype=np.float64)
    if _k.HAVE_NUMBA:
        c0, c2, count, rms = _k.floor_noise_about(pts_r, rng_r, thr_r, n, float(offset))
        if count < config.min_inliers:
            return FloorNoise(0.0, 0.0), int(count), 0.0
        return FloorNoise(float(c0), float(c2)), int(count), float(rms)
    res = pts_r @ n + float(offset)
    mask = np.abs(res) <= thr_r
    if int(mask.sum()) < config.min_inliers:
        return FloorNoise(0.0, 0.0), int(mask.sum()), 0.0
    for _ in range(3):
        noise = _noise_of(res[mask], rng_r[mask])
        tight = np.abs(res) <= np.minimum(thr_r, 0.004 + 3.0 * np.asarray(noise.sigma(rng_r)))
        if int(tight.sum()) < 3:
            break
        mask = tight
    inl = res[mask]
    if len(inl) < config.min_inliers:  # as the compiled path: judged on the final inliers
        return FloorNoise(0.0, 0.0), len(inl), 0.0
    return _noise_of(inl, rng_r[mask]), len(inl), float(np.sqrt(np.mean(inl**2)))


def estimate_floor(frame: PreparedFrame, config: FloorConfig) -> tuple[FloorEstimate, FloorNoise]:
    """The floor of ``frame``: from its mount when given (mode auto/mount), else fitted.

    With a mount the plane is the mount's; its height noise is still measured on the floor
    samples (a mounted camera is no less noisy), so that the band's lower edge clears the
    floor's speckle as it does for a fitted floor."""
    if config.mode in ("auto", "mount") and frame.T_base_input is not None:
        fl = floor_from_mount(frame.T_base_input)
        noise, inliers, rms = noise_about_plane(frame, config, fl.normal, fl.offset)
        fl.inliers, fl.rms_m = inliers, rms
        return fl, noise
    if config.mode == "mount":
        raise ValueError("floor.mode is 'mount' but the frame has no T_base_camera/T_base_cloud")
    if _k.HAVE_NUMBA and frame.organized:
        return _fit_image_floor(frame, config)
    rng = fresh_generator(config.seed, "floor")
    pts, ranged = _sampled_and_ranged(frame, config, rng)
    normal, offset, mask, noise = _fit_floor(
        pts, frame.up_prior, frame.viewpoint, config, rng, ranged
    )
    return _estimate(frame, normal, offset, "fitted", pts, mask), noise


def _lattice_of(frame: PreparedFrame, config: FloorConfig) -> tuple[int, int]:
    """The first row and the step of the floor's lattice over the lower rows: about four
    pixels a sample."""
    assert frame.depth is not None
    H, W = frame.depth.shape
    r0 = int(H * (1.0 - config.lower_fraction))
    return r0, max(1, int(np.sqrt((H - r0) * W / (4.0 * config.sample_points))))


def _fit_image_floor(frame: PreparedFrame, config: FloorConfig) -> tuple[FloorEstimate, FloorNoise]:
    """:func:`estimate_floor`'s fit of a depth image where numba is, in one compiled call:
    :func:`_sampled_and_ranged`, :func:`_fit_floor` and :func:`_estimate`, with their draws
    from the generator's state words (the same values: a dozen calls, the numpy steps and the
    generator between them cost 0.2-0.3 ms a frame, on the caches a frame leaves)."""
    assert frame.depth is not None
    vp, up, *constants = _fit_constants(frame.viewpoint, frame.up_prior, config)
    status, normal, offset, _, c0, c2, count, rms, value, _ = _k.floor_fit_image(
        frame.depth,
        *frame.slopes(),
        *_lattice_of(frame, config),
        int(config.sample_points),
        int(config.iterations),
        fresh_words(config.seed, "floor"),
        vp,
        float(config.inlier_m),
        float(config.inlier_quadratic),
        up,
        *constants,
    )
    _raise_fit_error(int(status), int(value), config)
    fl = _describe(normal, float(offset), "fitted", int(count), float(rms))
    fl.camera_height_m = float(normal @ frame.viewpoint + offset)
    return fl, FloorNoise(float(c0), float(c2))
