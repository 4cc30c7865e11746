"""The compiled kernels give what the numpy paths give (skipped where numba is missing)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import Case, render_case

from palletpose.core import _kernels as K

pytestmark = pytest.mark.skipif(not K.HAVE_NUMBA, reason="numba is not installed (extra 'fast')")


@pytest.fixture
def frame():
    return render_case(Case("epal", "short", 2.0, 0.1, 12.0, 0.5, 8.0), noise="default")


def _detect(frame, monkeypatch, numba: bool):
    from palletpose import PalletDetector

    monkeypatch.setattr(K, "HAVE_NUMBA", numba)
    return PalletDetector().detect(frame.to_depth_frame(mount=False))


def test_detections_agree_with_the_numpy_path(frame, monkeypatch):
    a = _detect(frame, monkeypatch, True)
    b = _detect(frame, monkeypatch, False)
    assert len(a.detections) == len(b.detections) == 1
    da, db = a.detections[0], b.detections[0]
    assert np.allclose(da.face_center, db.face_center, atol=1e-4)
    assert np.allclose(da.face_normal, db.face_normal, atol=1e-5)
    assert a.floor is not None and b.floor is not None
    assert np.allclose(a.floor.normal, b.floor.normal, atol=1e-6)


def test_read_only_depth_detects_the_same(frame):
    # A depth image read from a message buffer is read-only; the compiled passes read the
    # frame as given (no copy), so they must take it, with the same result.
    from dataclasses import replace

    from palletpose import PalletDetector

    df = frame.to_depth_frame(mount=False)
    ro = df.depth.copy()
    ro.setflags(write=False)
    a = PalletDetector().detect(df)
    b = PalletDetector().detect(replace(df, depth=ro))
    assert len(a.detections) == len(b.detections) == 1
    assert np.array_equal(a.detections[0].T_camera_pallet, b.detections[0].T_camera_pallet)
    assert [(r.stage, r.reason, r.value) for r in a.rejected] == [
        (r.stage, r.reason, r.value) for r in b.rejected
    ]


def test_count_valid():
    d = np.array([[1.0, np.nan, -2.0, -0.0], [np.inf, 0.0, 3.0, 4.0], [5.0, 6.0, 0, 0]], np.float32)
    assert K.count_valid(d, d.size) == 5
    # Bottom row up, stopping after the row that reaches the limit.
    assert K.count_valid(d, 1) == 2
    assert K.count_valid(d, 3) == 4
    assert K.count_valid(d, 5) == 5
    assert K.count_valid(np.zeros((0, 4), np.float32), 3) == 0


def test_invalid_depth_reads_as_no_measurement(frame):
    # The compiled passes read the depth as given: NaN, inf and negative pixels must count as
    # no return exactly as zeros do (the numpy path's sanitized copy), detections included.
    from dataclasses import replace

    from palletpose import PalletDetector
    from palletpose.config import PointsConfig
    from palletpose.core.points import prepare_frame

    df = frame.to_depth_frame(mount=False)
    rng = np.random.default_rng(21)
    bad = rng.random(df.depth.shape) < 0.05
    dirty = df.depth.copy()
    dirty[bad] = rng.choice(np.array([np.nan, np.inf, -1.0, -0.0, 0.0], np.float32), bad.sum())
    zeroed = np.where(bad, np.float32(0.0), df.depth)
    a, b = (PalletDetector().detect(replace(df, depth=d)) for d in (dirty, zeroed))
    assert len(a.detections) == len(b.detections) == 1
    assert np.array_equal(a.detections[0].T_camera_pallet, b.detections[0].T_camera_pallet)
    assert [(r.stage, r.reason, r.value) for r in a.rejected] == [
        (r.stage, r.reason, r.value) for r in b.rejected
    ]
    p_dirty = prepare_frame(replace(df, depth=dirty), PointsConfig())
    assert p_dirty.valid_count == int((~bad & (df.depth > 0)).sum())
    assert p_dirty.depth is dirty or not K.HAVE_NUMBA  # no copy where numba reads it


def test_msac_costs_match_numpy():
    """Planes (the floor's N×3 points) and lines (the face RANSAC's N×2)."""
    rng = np.random.default_rng(0)
    for dim in (3, 2):
        pts = rng.normal(size=(500, dim))
        n = rng.normal(size=(20, dim))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        off = rng.normal(size=20)
        thr = rng.uniform(0.05, 0.5, 500)
        cost, count = K.msac_costs(pts, n, off, thr)
        dist = np.abs(pts @ n.T + off)
        assert np.allclose(cost, np.minimum(dist**2, thr[:, None] ** 2).sum(axis=0)), dim
        assert np.array_equal(count, (dist <= thr[:, None]).sum(axis=0)), dim


def test_refine_floor_matches_numpy(monkeypatch):
    from palletpose.core import floor as F

    rng = np.random.default_rng(3)
    # A tilted floor with range-dependent noise, and a tenth of the points on a low board.
    xy = rng.uniform([-2, 0.5], [2, 5], size=(3000, 2))
    z_true = 0.02 * xy[:, 0] - 0.01 * xy[:, 1]
    pts = np.column_stack([xy, z_true + rng.normal(0, 0.002, 3000) * (1 + xy[:, 1] ** 2 / 4)])
    pts[:300, 2] += 0.03
    vp = np.array([0.0, 0.0, 1.2])
    r = np.linalg.norm(pts - vp, axis=1)
    order = np.argsort(r, kind="stable")
    pts, r = np.ascontiguousarray(pts[order]), np.ascontiguousarray(r[order])
    thr = 0.02 + 0.01 * r**2
    up = np.array([0.0, 0.0, 1.0])
    n0 = np.array([0.0, 0.0, 1.0])
    a = F._refine_floor(pts, r, thr, n0, 0.0, up)
    monkeypatch.setattr(K, "HAVE_NUMBA", False)
    b = F._refine_floor(pts, r, thr, n0, 0.0, up)
    assert np.allclose(a[0], b[0], atol=1e-9) and abs(a[1] - b[1]) < 1e-9
    assert np.array_equal(a[2], b[2])
    assert abs(a[3].c0 - b[3].c0) < 1e-9 and abs(a[3].c2 - b[3].c2) < 1e-9
    assert abs(a[4].c0 - b[4].c0) < 1e-9 and abs(a[4].c2 - b[4].c2) < 1e-9
    # and the refit finds the true plane, not the board
    assert (
        np.degrees(
            np.arccos(a[0] @ np.array([-0.02, 0.01, 1.0]) / np.linalg.norm([-0.02, 0.01, 1]))
        )
        < 0.05
    )


def test_floor_fit_chooses_as_numpy(frame, monkeypatch):
    # The compiled seed choice and scores of the refined planes give the floor the numpy
    # path gives: the same plane, inliers and noise, on a view with a board on the floor.
    from palletpose.config import FloorConfig, PointsConfig
    from palletpose.core import floor as F
    from palletpose.core.points import prepare_frame

    prep = prepare_frame(frame.to_depth_frame(mount=False), PointsConfig())
    cfg = FloorConfig()
    pts = F._sample_floor_points(prep, cfg, np.random.default_rng(4))
    got = []
    seeds: list[float] = []  # the seeds' offsets: compiled path, then numpy's
    real_fit, real_refine = K.floor_fit_samples, F._refine_floor

    def spy_fit(*a):  # the compiled path merges and refines its seeds inside one call
        out = real_fit(*a)
        seeds.extend(float(o) for o in out[9])  # the offsets of the seeds it refined
        return out

    def spy_refine(*a, **kw):
        seeds.append(float(a[4]))
        return real_refine(*a, **kw)

    monkeypatch.setattr(K, "floor_fit_samples", spy_fit)
    monkeypatch.setattr(F, "_refine_floor", spy_refine)
    for numba in (True, False):
        monkeypatch.setattr(K, "HAVE_NUMBA", numba)
        got.append(F._fit_floor(pts, prep.up_prior, prep.viewpoint, cfg, np.random.default_rng(9)))
    (na, oa, ma, fa), (nb, ob, mb, fb) = got
    # the same distinct seeds (at most three) refined on both paths
    half = len(seeds) // 2
    assert len(seeds) % 2 == 0 and 1 <= half <= 3 and seeds[:half] == seeds[half:]
    assert np.allclose(na, nb, atol=1e-12) and abs(oa - ob) < 1e-12
    assert np.array_equal(ma, mb)
    assert abs(fa.c0 - fb.c0) < 1e-12 and abs(fa.c2 - fb.c2) < 1e-12


def test_floor_seeds_of_one_basin_are_refined_once(monkeypatch):
    # Three hypotheses: the floor, the floor 4 mm higher (its inliers within the 2 cm gate are
    # the same points, so its first refit is the same plane) and a board 5 cm up. The second
    # is dropped, on both paths; the board, a different plane, is kept.
    from palletpose.core import floor as F

    rng = np.random.default_rng(5)
    xy = rng.uniform([-1.5, 0.8], [1.5, 4.0], size=(2000, 2))
    pts = np.column_stack([xy, rng.normal(0.0, 0.002, 2000)])
    pts[:400, 2] += 0.05  # the board
    vp = np.array([0.0, 0.0, 1.0])
    order = np.argsort(np.linalg.norm(pts - vp, axis=1), kind="stable")
    pts = np.ascontiguousarray(pts[order])
    thr = np.full(len(pts), 0.02)
    up = np.array([0.0, 0.0, 1.0])
    n = np.ascontiguousarray(np.tile(up, (3, 1)))
    off = np.array([0.0, -0.004, -0.05])
    r = np.linalg.norm(pts - vp, axis=1)
    normal, offset, _, _, _, kept = K.floor_refine_pick(
        pts, r, thr, n, off, np.array([0, 1, 2]), up, vp, F._COS_2_DEG,
        np.arange(len(pts)), F._COS_SAME_FIT, F._H_SAME_FIT,
    )  # fmt: skip
    monkeypatch.setattr(K, "HAVE_NUMBA", False)
    assert (
        [int(k) for k in kept] == F._distinct_seeds(pts, thr, n, off, [0, 1, 2], up, vp) == [0, 2]
    )
    # and the floor wins over the board (the score of its inliers), within its noise
    assert normal @ up > np.cos(np.radians(0.1)) and abs(offset) < 0.001


def test_floor_lowest_prefers_a_parallel_plane_clearly_below():
    # Heights above the planes seen from the viewpoint: off + n·vp. Hypothesis 0 (the best)
    # is a deck 0.10 m above the floor; 1 the floor, parallel, with 70 % of the inliers.
    up = np.array([0.0, 0.0, 1.0])
    tilt = np.array([np.sin(np.radians(3.0)), 0.0, np.cos(np.radians(3.0))])
    vp = np.array([0.0, 0.0, 1.0])
    cos2 = float(np.cos(np.radians(2.0)))

    def pick(normals, offsets, counts, best=0):
        n = np.ascontiguousarray(normals, dtype=np.float64)
        return K.floor_lowest(n, np.asarray(offsets, float), np.asarray(counts), best, vp, cos2)

    assert pick([up, up], [-0.10, 0.0], [1000, 700]) == 1
    assert pick([up, up], [-0.10, 0.0], [1000, 500]) == 0  # too few inliers
    assert pick([up, tilt], [-0.10, 0.0], [1000, 900]) == 0  # not parallel (3 deg)
    assert pick([up, up], [-0.04, 0.0], [1000, 900]) == 0  # only 4 cm lower
    # the lowest of several, the first of equals
    assert pick([up, up, up, up], [-0.2, 0.0, -0.1, 0.0], [900, 800, 900, 800]) == 1


def test_floor_scores_sum_as_numpy():
    rng = np.random.default_rng(8)
    pts = rng.normal(0, 0.01, (2500, 3))
    r = np.sort(rng.uniform(0.5, 5.0, 2500))
    normals = np.array([[0.0, 0.0, 1.0], [0.001, 0.0, 1.0], [0.0, 0.003, 1.0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = np.array([0.0, 0.002, -0.004])
    c0, c2 = 0.002, 0.0008
    got = K.floor_scores(pts, r, c0, c2, normals, offsets)
    sig = c0 + c2 * r**2
    w = 1.0 / (sig + 0.002) ** 2
    for t in range(3):
        inside = np.abs(pts @ normals[t] + offsets[t]) <= 0.004 + 3.0 * sig
        assert 0 < inside.sum() < len(pts)
        assert got[t] == pytest.approx(float(w[inside].sum()), rel=1e-15)


def test_floor_samples_and_range_order_match_numpy(frame, monkeypatch):
    from dataclasses import replace

    from palletpose.config import FloorConfig, PointsConfig
    from palletpose.core import floor as F
    from palletpose.core.points import prepare_frame

    df = frame.to_depth_frame(mount=False)
    depth = df.depth.copy()
    depth[300:320, 100:400] = 0  # a patch without returns
    prep = prepare_frame(replace(df, depth=depth), PointsConfig())
    cfg = FloorConfig()
    got = []
    for numba in (True, False):
        monkeypatch.setattr(K, "HAVE_NUMBA", numba)
        pts = F._sample_floor_points(prep, cfg, np.random.default_rng(4))
        got.append((pts, F._ranged(pts, prep.viewpoint, cfg)))
    (pa, ((ra, ta), by_a)), (pb, ((rb, tb), by_b)) = got
    assert pa.dtype == pb.dtype == np.float64 and len(pa) == cfg.sample_points
    assert np.array_equal(pa, pb)
    assert np.array_equal(ra, rb) and np.array_equal(ta, tb)
    for x, y in zip(by_a, by_b, strict=True):
        assert np.array_equal(x, y)
    assert np.all(np.diff(by_a[2]) >= 0)  # in range order


def test_template_scores_match_numpy(monkeypatch):
    from palletpose.core import template as Tm

    rng = np.random.default_rng(1)
    for _ in range(30):
        nr, nc = int(rng.integers(2, 25)), int(rng.integers(2, 40))
        T = (rng.random((nr, nc)) > 0.5).astype(float)
        w = (rng.random((nr, nc)) > 0.3).astype(float)
        kern = Tm.kernel_of(T, w)
        occ = rng.random((nr, nc + 30))
        known = occ + rng.random((nr, nc + 30))
        ints = (Tm._BandSums(Tm._integral(occ)), Tm._BandSums(Tm._integral(known)))
        a = Tm._scores(ints, nc + 30, kern)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        b = Tm._scores(ints, nc + 30, kern)
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        # and both equal the direct sum over every shift
        direct = [
            (w * (T * occ[:, k : k + nc] + (1 - T) * (known - occ)[:, k : k + nc])).sum()
            / (w * known[:, k : k + nc]).sum()
            for k in range(31)
        ]
        assert np.allclose(a[0], b[0]) and np.allclose(a[1], b[1])
        assert np.allclose(a[0], direct)


def _face_scene(rng, max_yaw_deg: float):
    """Voxels (a, b) of a face line 2 m ahead at a random yaw, a second surface beside it,
    and scattered specks."""
    t = np.radians(rng.uniform(-max_yaw_deg, max_yaw_deg))
    s = rng.uniform(-0.6, 0.6, 200)
    face = np.column_stack([s * np.cos(t), 2.0 + s * np.sin(t)])
    face += rng.normal(0, 0.004, face.shape)
    side = np.column_stack([rng.uniform(0.7, 0.9, 60), rng.uniform(2.0, 3.0, 60)])
    specks = rng.uniform([-1, 1], [1, 4], (20, 2))
    return face, side, specks


def test_face_line_ransac_matches_numpy(monkeypatch):
    from palletpose.config import FaceConfig
    from palletpose.core.face_plane import fit_face_planes

    rng = np.random.default_rng(2)
    cfg = FaceConfig()
    for trial in range(40):
        face, side, specks = _face_scene(rng, 70.0)
        ab = np.concatenate([face, side, specks])[: rng.integers(5, 281)]
        level = np.column_stack([ab, np.zeros(len(ab))])
        r = np.linalg.norm(ab, axis=1)
        out = []
        for numba in (True, False):
            monkeypatch.setattr(K, "HAVE_NUMBA", numba)
            out.append(fit_face_planes(level, r, np.zeros(2), cfg, np.random.default_rng(trial)))
        (pa, na), (pb, nb) = out
        assert [n[0] for n in na] == [n[0] for n in nb], trial
        assert np.allclose([n[1] for n in na], [n[1] for n in nb]), trial
        assert len(pa) == len(pb), trial
        for a, b in zip(pa, pb, strict=True):
            assert np.allclose(a.normal, b.normal, atol=1e-9) and abs(a.offset - b.offset) < 1e-9
            assert np.array_equal(a.inliers, b.inliers)
            assert abs(a.view_angle_deg - b.view_angle_deg) < 1e-9


def test_opening_and_voxel_gap_match_numpy(monkeypatch):
    from palletpose.core import detector as D
    from palletpose.core import template as Tm

    rng = np.random.default_rng(9)
    for trial in range(60):
        ncol = int(rng.integers(1, 160))
        nrow = int(rng.integers(1, 22))  # some grids end below the pocket band
        # Blocky columns: solid runs, seen-through runs, unobserved ones, a little noise.
        width = int(rng.integers(1, 12))
        state = rng.integers(0, 3, size=ncol // width + 1).repeat(width)[:ncol]
        S = np.where(
            state == 1, rng.uniform(0.2, 3, (nrow, ncol)), rng.uniform(0, 0.3, (nrow, ncol))
        )
        B = np.where(
            state == 2, rng.uniform(0.2, 3, (nrow, ncol)), rng.uniform(0, 0.3, (nrow, ncol))
        )
        grid = Tm.EvidenceGrid(S, B, 0.0, 0.01)
        s = rng.uniform(-1, 1, int(rng.integers(0, 300)))
        h = rng.uniform(0, 0.12, len(s)).astype(np.float32)
        h[: len(h) // 4] = np.float32(0.03)  # exactly on the band's edge
        got = []
        for numba in (True, False):
            monkeypatch.setattr(K, "HAVE_NUMBA", numba)
            got.append((D._widest_opening(grid), D._widest_pocket_gap(s, h)))
        assert got[0] == got[1], trial


def test_sample_thresholds_match_numpy(monkeypatch):
    from palletpose.config import FaceConfig
    from palletpose.core import detector as D
    from palletpose.core import template as Tm

    rng = np.random.default_rng(13)
    cfg = FaceConfig()
    for trial in range(200):
        n = int(rng.integers(1, 400))
        r = rng.uniform(0.3, 6.0, n).astype(np.float32)
        if trial % 3 == 0:
            r = np.round(r, 1).astype(np.float32)  # ties
        missing = rng.random(n) < rng.choice([0.0, 0.3, 1.0])  # none, some, all
        z = np.zeros(n, np.float32)
        ev = Tm.Evidence(z, z, z, r, np.zeros((n, 3), np.float32), missing)
        got = []
        for numba in (True, False):
            monkeypatch.setattr(K, "HAVE_NUMBA", numba)
            got.append(D._sample_thresholds(ev, cfg))
        (ta, ma), (tb, mb) = got
        # numpy computes the thresholds of float32 ranges in float32: last-bit differences
        assert np.allclose(ta, tb, rtol=1e-6, atol=0) and np.isclose(ma, mb, rtol=1e-6), trial
        assert ma == float(np.median(ta)), trial


def test_voxelize_matches_numpy(monkeypatch):
    from palletpose.config import ClusterConfig
    from palletpose.core import band as B

    rng = np.random.default_rng(14)
    for trial in range(30):
        n = int(rng.integers(1, 4000))
        level = rng.uniform([-3, 0.5, 0.0], [3, 6, 0.2], (n, 3)).astype(np.float32)
        level[: n // 3] = np.round(level[: n // 3], 2)  # points on cell boundaries
        ref = rng.choice(np.array([0.0, 0.15], np.float32), n)
        band = B.BandPoints(level, np.ones(n, np.float32), None, None, ref)
        got = []
        for numba in (True, False):
            monkeypatch.setattr(K, "HAVE_NUMBA", numba)
            v = B.voxelize(band, ClusterConfig())
            got.append((v.centroid, v.count, v.point_voxel, v.reference))
        for x, y in zip(*got, strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y), trial


def test_evidence_rows_bounded_by_the_face_quad_lose_no_sample(frame, monkeypatch):
    from dataclasses import replace

    from palletpose.config import PointsConfig
    from palletpose.core.band import level_frame
    from palletpose.core.floor import floor_from_mount
    from palletpose.core.points import prepare_frame
    from palletpose.core.roi import FrameCache, gather_evidence
    from palletpose.core.template import FaceFrame

    df = frame.to_depth_frame(mount=True)
    prep = prepare_frame(df, PointsConfig())
    lf = level_frame(floor_from_mount(prep.T_base_input), prep.forward)
    cache = FrameCache(prep, lf)
    assert prep.slopes()[0].shape[0] == 1  # the simulated camera is undistorted: separable
    whole = FrameCache(replace(prep, rays=prep.rays.copy()), lf)
    assert whole.frame.slopes()[0].shape == prep.depth.shape
    vp = lf.to_level(prep.viewpoint[None, :].astype(np.float64))[0]
    rng = np.random.default_rng(15)
    full = K.quad_row_bounds
    roi = K.face_roi

    def unbounded_roi(*args):
        status, r0, r1, c0, c1, _, _ = roi(*args)
        return status, r0, r1, c0, c1, np.zeros(r1 - r0, np.int64), np.full(r1 - r0, 10**6)

    sizes: list[int] = []
    for trial in range(40):
        # vertical planes 1-4 m ahead at yaws up to 60 deg, spans from narrow to wider than view
        yaw = np.radians(rng.uniform(-60, 60))
        normal = np.array([-np.cos(yaw), -np.sin(yaw)])
        origin = vp[:2] + rng.uniform(1.0, 4.0) * -normal + rng.uniform(-1, 1) * normal[::-1]
        face = FaceFrame(normal, float(-normal @ origin), origin, 0.0)
        s_lo, s_hi = sorted(rng.uniform(-1.5, 1.5, 2))
        stride = int(rng.integers(1, 4))
        got = []
        for bounded in (True, False):
            if not bounded:  # every column of every row of the bounding rectangle
                monkeypatch.setattr(
                    K,
                    "quad_row_bounds",
                    lambda u, v, r0, r1, pad: (
                        np.zeros(r1 - r0, np.int64),
                        np.full(r1 - r0, 10**6),
                    ),
                )
                monkeypatch.setattr(K, "face_roi", unbounded_roi)
            got.append(gather_evidence(cache, face, vp, s_lo, s_hi, 0.2, stride))
            monkeypatch.setattr(K, "quad_row_bounds", full)
            monkeypatch.setattr(K, "face_roi", roi)
        # The whole table (rays of unknown origin: H×W slopes) gives the same samples as
        # the separable slopes of the frame's own intrinsics.
        got.append(gather_evidence(whole, face, vp, s_lo, s_hi, 0.2, stride))
        a, b, c = got
        for x, y in zip((a.s, a.level, a.missing), (c.s, c.level, c.missing), strict=True):
            assert np.array_equal(x, y), trial
        assert len(a.s) == len(b.s), trial
        sizes.append(len(a.s))
        for x, y in zip(
            (a.s, a.h, a.dist, a.rng, a.level, a.missing),
            (b.s, b.h, b.dist, b.rng, b.level, b.missing),
            strict=True,
        ):
            assert np.array_equal(x, y), trial
    assert sum(n > 500 for n in sizes) >= 20  # most planes are in view


def test_gather_gives_the_sample_thresholds(frame):
    """The compiled gather's thresholds and their median are ``_sample_thresholds``' of the
    samples it gathered, bit for bit (no-return samples included)."""
    from palletpose.config import FaceConfig, PointsConfig
    from palletpose.core import detector as D
    from palletpose.core.band import level_frame
    from palletpose.core.floor import floor_from_mount
    from palletpose.core.points import prepare_frame
    from palletpose.core.roi import FrameCache, gather_evidence
    from palletpose.core.template import FaceFrame

    df = frame.to_depth_frame(mount=True)
    depth = df.depth.copy()
    depth[::7, ::5] = 0.0  # no-return pixels: they take the others' median
    df.depth = depth
    prep = prepare_frame(df, PointsConfig())
    lf = level_frame(floor_from_mount(prep.T_base_input), prep.forward)
    cache = FrameCache(prep, lf)
    vp = lf.to_level(prep.viewpoint[None, :].astype(np.float64))[0]
    rng = np.random.default_rng(16)
    cfg = FaceConfig()
    seen_missing = 0
    for trial in range(30):
        yaw = np.radians(rng.uniform(-50, 50))
        normal = np.array([-np.cos(yaw), -np.sin(yaw)])
        origin = vp[:2] + rng.uniform(1.0, 4.0) * -normal
        face = FaceFrame(normal, float(-normal @ origin), origin, 0.0)
        ev = gather_evidence(cache, face, vp, -0.8, 0.8, 0.2, 1, thresholds_of=cfg)
        assert ev.thresholds is not None
        t, t_med = ev.thresholds
        want_t, want_med = D._sample_thresholds(ev, cfg)
        assert np.array_equal(t, want_t) and t_med == want_med, trial
        seen_missing += int(ev.missing.sum())
        assert gather_evidence(cache, face, vp, -0.8, 0.8, 0.2, 1).thresholds is None
    assert seen_missing > 0


@pytest.mark.parametrize("refs", [(0.0,), (0.0, 0.15)])
@pytest.mark.parametrize("scalar", [float, np.float64])  # FloorNoise keeps plain floats
def test_band_choice_matches_numpy(monkeypatch, refs, scalar):
    from palletpose.config import BandConfig
    from palletpose.core import band as B
    from palletpose.core.floor import FloorNoise

    rng = np.random.default_rng(16)
    n = 20000
    level = rng.uniform([0, -2, -0.05], [6, 2, 0.4], (n, 3)).astype(np.float32)
    level[:500, 2] = np.float32(0.2)  # on the band's top edge
    r = rng.uniform(0.3, 6.0, n).astype(np.float32)
    rows, cols = rng.integers(0, 480, n), rng.integers(0, 848, n)
    cfg = BandConfig(reference_heights_m=list(refs))
    refs_a = np.asarray(refs, dtype=np.float32)
    noise = FloorNoise(scalar(0.0015), scalar(0.0012))  # raises the lower edge with range
    got = []
    for numba in (True, False):
        monkeypatch.setattr(K, "HAVE_NUMBA", numba)
        got.append(B._per_reference(level, r, rows, cols, level[:, 2], refs_a, noise, cfg))
    a, b = got
    assert 1000 < len(a.level) < n
    for f in ("level", "rng", "rows", "cols", "reference"):
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and np.array_equal(x, y), f


def test_band_choice_compiles_once_whatever_the_band_holds():
    # A frame with one band point or none (docking up close) must not compile a second
    # signature mid-stream: the heights' column view is contiguous then, and is not otherwise.
    from palletpose.config import BandConfig
    from palletpose.core import band as B
    from palletpose.core.floor import FloorNoise

    rng = np.random.default_rng(17)
    cfg = BandConfig()
    refs = np.zeros(1, np.float32)
    noise = FloorNoise(0.0015, 0.0012)
    seen = set()
    for n in (0, 1, 2, 500):
        level = rng.uniform([0, -2, 0.0], [6, 2, 0.2], (n, 3)).astype(np.float32)
        r = rng.uniform(0.3, 6.0, n).astype(np.float32)
        rows, cols = rng.integers(0, 480, n), rng.integers(0, 848, n)
        B._per_reference(level, r, rows, cols, level[:, 2], refs, noise, cfg)
        seen.update(K.band_keep.signatures)
    assert len(seen) == 1, seen


@pytest.mark.parametrize("stride", [1, 2, 3])
@pytest.mark.parametrize("separable", [True, False])
def test_band_select_keeps_the_pixels_the_arithmetic_keeps(frame, stride, separable):
    # The two-pass band selection (a vectorized in-band mask per row, then the kept pixels'
    # coordinates) equals the plain per-pixel arithmetic written in numpy, bit for bit, with
    # invalid depths (NaN, inf, <= 0) in the frame and both layouts of the ray slopes.
    from dataclasses import replace

    from palletpose.config import DetectorConfig
    from palletpose.core import band, floor, points

    cfg = DetectorConfig()
    df = frame.to_depth_frame(mount=False)
    rng = np.random.default_rng(22)
    depth = df.depth.copy()
    bad = rng.random(depth.shape) < 0.03
    depth[bad] = rng.choice(np.array([np.nan, np.inf, -1.0, 0.0], np.float32), bad.sum())
    prep = points.prepare_frame(replace(df, depth=depth), cfg.points)
    fl, _ = floor.estimate_floor(prep, cfg.floor)
    lf = band.level_frame(fl, prep.forward)
    table = points.ray_table(df.intrinsics)
    rx, ry = points.ray_slopes(df.intrinsics) if separable else points._split_slopes(table)
    M, off = lf.columns, float(lf.offset)
    d0, d1, h0, h1 = 0.3, 6.0, 0.01, 0.2
    no_skip = np.tile([-1e30, 1e30, -1e30, 1e30], (depth.shape[0], 1))
    got = K.band_select(depth, rx, ry, no_skip, stride, M, off, d0, d1, h0, h1)
    z = depth[::stride, ::stride]
    x = table[::stride, ::stride, 0] * z
    y = table[::stride, ::stride, 1] * z
    with np.errstate(invalid="ignore"):
        h = x * M[0, 2] + y * M[1, 2] + z * M[2, 2] + off
        keep = (z >= d0) & (z <= d1) & (h >= h0) & (h <= h1)
    rr, cc = np.nonzero(keep)
    xs, ys, zs = x[rr, cc], y[rr, cc], z[rr, cc]
    want_level = np.stack(
        [
            xs * M[0, 0] + ys * M[1, 0] + zs * M[2, 0],
            xs * M[0, 1] + ys * M[1, 1] + zs * M[2, 1],
            h[rr, cc],
        ],
        axis=1,
    ).astype(np.float32)
    assert len(rr) > 500
    assert np.array_equal(got[2], rr * stride) and np.array_equal(got[3], cc * stride)
    assert np.array_equal(got[0], want_level)
    assert np.array_equal(got[1], np.sqrt(xs * xs + ys * ys + zs * zs))


def test_lattice_median_matches_numpy():
    rng = np.random.default_rng(17)
    for trial in range(100):
        d = rng.uniform(-1, 5, (int(rng.integers(1, 60)), int(rng.integers(1, 90))))
        d = d.astype(np.float32)
        d[rng.random(d.shape) < 0.1] = np.nan
        d[rng.random(d.shape) < 0.05] = np.inf
        for view in (d, d[:, ::2]):  # also a non-contiguous one
            sub = view[::7, ::7]
            sub = sub[np.isfinite(sub) & (sub > 0)]
            got = float(K.lattice_median(view, 7))
            if len(sub):
                assert got == float(np.median(sub)), trial
            else:
                assert np.isnan(got), trial


def test_lattice_above_agrees_with_the_median():
    """The count-only guard test says what comparing the lattice median would, or that
    the two middle values straddle the guard (then the median decides)."""
    rng = np.random.default_rng(18)
    decided = 0
    for trial in range(300):
        d = rng.uniform(-1, 5, (int(rng.integers(1, 60)), int(rng.integers(1, 90))))
        d = d.astype(np.float32)
        d[rng.random(d.shape) < 0.1] = np.nan
        if trial % 4 == 0:
            d = np.round(d)  # middles on the guard
        guard = float(rng.choice([0.5, 1.0, 2.0, 3.0, 30.0]))
        got = int(K.lattice_above(d, 7, guard))
        med = float(K.lattice_median(d, 7))
        if got == -1:
            sub = np.sort(d[::7, ::7][np.isfinite(d[::7, ::7]) & (d[::7, ::7] > 0)])
            k = len(sub) // 2
            assert len(sub) % 2 == 0 and sub[k - 1] <= guard < sub[k], trial
        else:
            decided += 1
            assert got == int(med > guard), trial
    assert decided > 200


def _lateral_sse_by_shift(p, w, edges, centers, shifts, cols, d0, d1, fine_bin):
    """The lateral misfit shift by shift, bin by bin, in Python floats (the order the
    compiled kernel must keep)."""
    out = []
    for sh in shifts:
        acc = wsum = 0.0
        for b in range(len(p)):
            c = centers[b] - sh
            if c < d0 or c > d1:
                continue
            tau = 0.0
            for a, z in cols:
                ov = min(edges[b + 1] - sh, z) - max(edges[b] - sh, a)
                tau += ov if ov > 0 else 0.0
            r = p[b] - tau / fine_bin
            acc += w[b] * r * r
            wsum += w[b]
        out.append(acc / max(wsum, 1e-9))
    return np.array(out)


@pytest.mark.parametrize("seed", range(4))
def test_lateral_sse_is_the_shift_by_shift_sum(seed):
    """Every shift at once, bin by bin, gives the shift-by-shift sums bit for bit: columns
    near and beyond the profile's ends, bins outside [d0, d1], empty bins."""
    rng = np.random.default_rng(seed)
    fb = 0.002
    nbin = int(rng.integers(20, 400))
    s_lo = float(rng.uniform(-0.6, -0.4))
    edges = s_lo + np.arange(nbin + 1) * fb
    centers = s_lo + (np.arange(nbin) + 0.5) * fb
    p = rng.uniform(0, 1, nbin)
    w = np.sqrt(rng.integers(0, 9, nbin).astype(np.float64))
    starts = np.sort(rng.uniform(s_lo - 0.05, s_lo + nbin * fb + 0.05, 4))
    cols = np.column_stack([starts, starts + rng.uniform(0.0, 0.15, 4)])
    shifts = np.arange(-0.025, 0.025 + 1e-9, 0.001)
    d0, d1 = float(centers[nbin // 8]), float(centers[-nbin // 8])
    got = K.lateral_sse(p, w, edges, centers, shifts, cols, d0, d1, fb)
    want = _lateral_sse_by_shift(p, w, edges, centers, shifts, cols, d0, d1, fb)
    assert got.tobytes() == want.tobytes()


@pytest.mark.parametrize("seed", range(4))
def test_lateral_offset_is_the_numpy_fit(seed, monkeypatch):
    """The fused lateral fit gives the numpy path's offset and rms (its misfit summed in
    another order: within 1e-12) and sample count, on a step profile with noise and on one
    with few samples; and on a real profile it finds the true shift."""
    from palletpose.catalogue import get_pallet_type
    from palletpose.core import pose
    from palletpose.core.template import Evidence

    rng = np.random.default_rng(seed)
    name = ("epal", "gma_stringer", "iso_1200x1000")[seed % 3]
    tmpl = get_pallet_type(name).faces["long" if seed % 2 else "short"]
    cols = np.asarray(tmpl.columns, np.float64)
    n_pts = 4000 if seed < 3 else 40
    s_center = float(rng.uniform(-0.2, 0.2))
    true_off = float(rng.uniform(-0.02, 0.02))
    s = (s_center + rng.uniform(-tmpl.width / 2 - 0.05, tmpl.width / 2 + 0.05, n_pts)).astype(
        np.float32
    )
    h = rng.uniform(0.0, tmpl.height, n_pts).astype(np.float32)
    rel = s - s_center - true_off
    on_col = np.zeros(n_pts, bool)
    for a, b in cols:
        on_col |= (rel >= a) & (rel <= b)
    solid = np.where(on_col, 1.0, 0.0).astype(np.float32) * rng.uniform(0.7, 1, n_pts).astype(
        np.float32
    )
    through = (1 - solid).astype(np.float32)
    zeros = np.zeros(n_pts, np.float32)
    ev = Evidence(s, h, zeros, zeros, np.zeros((n_pts, 3), np.float32))
    got = pose.fit_lateral_offset(ev, solid, through, tmpl, s_center)
    monkeypatch.setattr(K, "HAVE_NUMBA", False)
    want = pose.fit_lateral_offset(ev, solid, through, tmpl, s_center)
    monkeypatch.setattr(K, "HAVE_NUMBA", True)
    assert abs(got[0] - want[0]) < 1e-12 and abs(got[1] - want[1]) < 1e-12
    assert got[2] == want[2] and got[2] > 0
    if seed < 3:
        assert abs(got[0] - true_off) < 0.002  # the fit finds the shift (a real profile)


def test_fine_profile_matches_numpy(monkeypatch):
    from palletpose.core import pose
    from palletpose.core.template import Evidence

    rng = np.random.default_rng(19)
    for trial in range(60):
        n = int(rng.integers(0, 3000))
        s = rng.uniform(-0.6, 0.6, n).astype(np.float32)
        h = rng.uniform(-0.02, 0.2, n).astype(np.float32)
        if n and trial % 3 == 0:
            s[rng.random(n) < 0.1] = np.nan  # rays that miss the plane
            h[rng.random(n) < 0.1] = np.nan
        if trial % 4 == 0:
            h = np.round(h, 2).astype(np.float32)  # samples on the band's bounds
        solid = rng.random(n).astype(np.float32)
        through = (1.0 - solid).astype(np.float32)
        ev = Evidence(s, h, s, s, np.zeros((n, 3), np.float32), None)
        args = (ev, solid, through, float(rng.uniform(-0.5, 0.0)), int(rng.integers(1, 400)))
        h0, h1 = 0.03, float(rng.choice([0.05, 0.09, 0.1]))
        got = pose._fine_profile(*args, h0, h1)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        want = pose._fine_profile(*args, h0, h1)
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True)), trial


def test_median_matches_numpy():
    rng = np.random.default_rng(11)
    for trial in range(600):
        # Small and large (the selection's partitions), odd and even counts.
        n = int(rng.integers(1, 300)) if trial % 4 else int(rng.integers(300, 6000))
        dtype = np.float32 if trial % 2 else np.float64
        x = rng.normal(0, 10.0 ** rng.uniform(-3, 1), n).astype(dtype)
        if trial % 3 == 0:
            x = np.round(x, 2).astype(dtype)  # ties, and even counts with equal middles
        if trial % 5 == 1:
            x = np.sort(x)[:: 1 if trial % 2 else -1].copy()  # sorted either way
        if trial % 7 == 2:
            x[: n // 2] = x[0]  # a long run of one value (quantized depth)
        idx = rng.integers(0, n, int(rng.integers(1, 40)))
        assert float(K.median(x)) == float(np.median(x)), trial
        assert float(K.median_at(x, idx)) == float(np.median(x[idx])), trial
    assert np.isnan(K.median(np.array([1.0, np.nan, 2.0])))
    assert float(K.median(np.array([-np.inf, 1.0, -np.inf]))) == -np.inf


def test_bracketed_median_falls_back_when_the_median_escapes_the_bracket():
    # From 256 values the median is selected between two pivots drawn from a strided
    # sample; a sample that misrepresents the values (sorted halves, a run of one value
    # where the sample lands) puts the median outside, and the full selection must give it.
    rng = np.random.default_rng(13)
    cases = [np.full(256, 0.25), np.r_[np.zeros(200), np.ones(57)]]
    for n in (256, 257, 300, 1025, 4096):
        x = rng.normal(0, 1, n)
        cases.append(x)
        cases.append(np.sort(x))
        step = n // 64
        y = x.copy()
        y[step >> 1 :: step] = 50.0  # every sampled value far above all others
        cases.append(y)
        z = x.copy()
        z[step >> 1 :: step] = -50.0
        cases.append(z)
    escaped = 0
    for i, x in enumerate(cases):
        for dtype in (np.float64, np.float32):
            v = x.astype(dtype)
            assert float(K.median(v)) == float(np.median(v)), (i, dtype)
            a = v.copy()
            settled, got = K._median_bracketed(a)
            assert np.array_equal(np.sort(a), np.sort(v)), i  # values kept (a permutation)
            if settled:
                assert float(got) == float(np.median(v)), (i, dtype)
            escaped += not settled
    assert escaped >= 10  # the adversarial samples did put the median outside


def test_selection_gives_the_order_statistic_and_partitions():
    rng = np.random.default_rng(12)
    for trial in range(200):
        n = int(rng.integers(1, 3000))
        x = np.round(rng.normal(0, 1, n), int(rng.integers(0, 4)))
        k = int(rng.integers(0, n))
        a = x.copy()
        settled, v = K._select_scratch(a, k)
        assert settled and v == np.sort(x)[k], trial
        assert np.array_equal(np.sort(a), np.sort(x)), trial  # a permutation
        assert (a[:k] <= v).all() and (a[k:] >= v).all(), trial


def test_classified_grid_matches_numpy(monkeypatch):
    from palletpose.core import template as Tm

    rng = np.random.default_rng(5)
    n = 5000
    ev = Tm.Evidence(
        rng.uniform(-0.2, 1.4, n).astype(np.float32),
        rng.uniform(-0.05, 0.25, n).astype(np.float32),
        rng.normal(-0.01, 0.03, n).astype(np.float32),
        rng.uniform(1, 3, n).astype(np.float32),
        rng.normal(size=(n, 3)).astype(np.float32),
        rng.random(n) < 0.05,
    )
    ev.s[:20] = np.nan
    a = Tm.classified_grid(ev, 0.006, 0.3, -0.1, 1.3, 0.2, 0.01)
    monkeypatch.setattr(K, "HAVE_NUMBA", False)
    b = Tm.classified_grid(ev, 0.006, 0.3, -0.1, 1.3, 0.2, 0.01)
    for x, y in ((a.solid, b.solid), (a.through, b.through), (a.behind_sum, b.behind_sum)):
        assert x.shape == y.shape and np.allclose(x, y, rtol=1e-5, atol=1e-6)
    assert np.allclose(a.behind_weight, b.behind_weight, rtol=1e-5, atol=1e-6)


def test_face_roi_matches_the_projection():
    """The compiled ROI of a face rectangle is ``_project_roi``'s, and its rows' bounds
    ``quad_row_bounds``' of the projected corners, for faces in view, partly behind the
    camera and out of view."""
    from palletpose.config import PointsConfig
    from palletpose.core.band import level_frame
    from palletpose.core.floor import floor_from_mount
    from palletpose.core.points import prepare_frame
    from palletpose.core.roi import _project_roi
    from palletpose.core.template import FaceFrame
    from palletpose.geometry import make_transform, rot_x
    from palletpose.types import CameraIntrinsics, DepthFrame

    intr = CameraIntrinsics(848, 480, 425.0, 425.0, 424.0, 240.0)
    T = make_transform(rot_x(np.radians(-100)), [0.0, 0.0, 1.2])
    df = DepthFrame(np.ones((480, 848), np.float32), intr, T_base_camera=T)
    prep = prepare_frame(df, PointsConfig())
    lf = level_frame(floor_from_mount(prep.T_base_input), prep.forward)
    vp = lf.to_level(prep.viewpoint[None, :].astype(np.float64))[0]
    rng = np.random.default_rng(21)
    seen = set()
    for trial in range(300):
        yaw = np.radians(rng.uniform(-80, 80))
        normal = np.array([-np.cos(yaw), -np.sin(yaw)])
        ahead = rng.uniform(-1.0, 5.0)  # behind the camera too
        origin = vp[:2] + ahead * -normal + rng.uniform(-3, 3) * normal[::-1]
        face = FaceFrame(normal, float(-normal @ origin), origin, float(rng.uniform(-0.1, 1.5)))
        s_lo, s_hi = sorted(rng.uniform(-2.0, 2.0, 2))
        corners = np.array([face.point(s, h) for s in (s_lo, s_hi) for h in (-0.02, 0.2)])
        want, uv = _project_roi(prep, lf, corners, pad=2)
        n0, n1 = face.normal.tolist()
        o0, o1 = face.origin_ab.tolist()
        status, r0, r1, c0, c1, lo, hi = K.face_roi(
            n0, n1, o0, o1, face.reference, s_lo, s_hi, 0.2, lf.rows, lf.offset,
            intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height, 2,
        )  # fmt: skip
        seen.add(status)
        if want is None:
            assert status == 0, trial
            continue
        assert (r0, r1, c0, c1) == want, trial
        if uv is None:
            assert status == 1 and (lo == 0).all() and (hi == intr.width).all(), trial
            continue
        assert status == 2, trial
        u, v = uv
        order = [0, 1, 3, 2]
        lo2, hi2 = K.quad_row_bounds(u[order], v[order], r0, r1, 2)
        assert np.array_equal(lo, lo2) and np.array_equal(hi, hi2), trial
    assert seen == {0, 1, 2}


def test_classify_matches_numpy(monkeypatch):
    """The compiled soft weights are numpy's to two float32 ulps (the exponential is a float64
    polynomial rounded to float32), missing samples and the 2- and 3-sigma edges included."""
    from palletpose.core import template as Tm

    rng = np.random.default_rng(15)
    n = 20000
    dist = rng.normal(-0.01, 0.03, n).astype(np.float32)
    sigma = 0.006
    dist[:40] = np.float32(sigma) * np.float32([-3.0, -2.0, 3.0, 2.0] * 10)
    ev = Tm.Evidence(
        np.zeros(n, np.float32),
        np.zeros(n, np.float32),
        dist,
        np.ones(n, np.float32),
        np.zeros((n, 3), np.float32),
        rng.random(n) < 0.05,
    )
    a = Tm.classify(ev, sigma, 0.3)
    monkeypatch.setattr(K, "HAVE_NUMBA", False)
    b = Tm.classify(ev, sigma, 0.3)
    for x, y in zip(a, b, strict=True):
        assert x.dtype == y.dtype == np.float32
        ulp = np.spacing(np.maximum(np.abs(x), np.abs(y)))
        assert np.all(np.abs(x - y) <= 2 * ulp), np.max(np.abs(x - y) / ulp)
    assert np.array_equal(a[0] == 0, b[0] == 0) and np.array_equal(a[1] == 0, b[1] == 0)


def test_check_parts_matches_numpy(monkeypatch):
    from palletpose.catalogue import get_pallet_type
    from palletpose.config import TemplateConfig
    from palletpose.core import template as Tm

    rng = np.random.default_rng(6)
    cfg = TemplateConfig()
    tmpls = [get_pallet_type(n).faces[f] for n in ("epal", "gma_block") for f in ("short", "long")]
    views = [None, Tm.ViewSmear(0.02, 0.01, 1), Tm.ViewSmear(0.0, 0.05, -1)]
    for trial in range(60):
        solid = rng.uniform(0, 2, (20, 160)) * (rng.random((20, 160)) > 0.3)
        through = rng.uniform(0, 2, (20, 160)) * (rng.random((20, 160)) > 0.5)
        tmpl = tmpls[trial % len(tmpls)]
        view = views[trial % 3]
        s_c = float(rng.uniform(0.3, 1.1))
        # A fresh grid per path: the grid caches its integral images.
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        grid = Tm.EvidenceGrid(solid, through, -0.2, 0.01)
        a = Tm.check_parts(grid, tmpl, s_c, cfg, view)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        b = Tm.check_parts(Tm.EvidenceGrid(solid, through, -0.2, 0.01), tmpl, s_c, cfg, view)
        numpy_grid = Tm.EvidenceGrid(solid, through, -0.2, 0.01)
        for x, y in zip(grid.integrals, numpy_grid.integrals, strict=True):
            assert np.array_equal(x, y), trial
        assert a[2:] == b[2:], trial
        for x, y in zip(a[0] + a[1], b[0] + b[1], strict=True):
            assert (x is None and y is None) or abs(x - y) < 1e-12, trial


def test_clean_states_matches_numpy(monkeypatch):
    from palletpose.core import template as Tm

    rng = np.random.default_rng(7)
    for _ in range(500):
        st = rng.choice(np.array([-1, 0, 1], np.int8), size=int(rng.integers(0, 40)))
        st = np.repeat(st, rng.integers(1, 5, size=len(st)))
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        a = Tm._clean_states(st, 3, 2, 6)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        b = Tm._clean_states(st, 3, 2, 6)
        assert a.dtype == b.dtype and np.array_equal(a, b)


def test_match_templates_matches_numpy(monkeypatch):
    """One compiled call scores every distinct kernel; the matches equal the numpy path's."""
    from palletpose.catalogue import get_pallet_type
    from palletpose.config import TemplateConfig
    from palletpose.core import template as Tm

    rng = np.random.default_rng(7)
    cfg = TemplateConfig()
    names = ("epal", "iso_1200x1000", "gma_block")
    tmpls = [get_pallet_type(n).faces[f] for n in names for f in ("short", "long")]
    # A pallet-like grid: solid columns with open pockets, plus noise; and pure noise.
    for trial in range(20):
        solid = rng.uniform(0, 1, (20, 180)) * (rng.random((20, 180)) > 0.6)
        through = rng.uniform(0, 1, (20, 180)) * (rng.random((20, 180)) > 0.6)
        if trial % 2 == 0:
            c0 = int(rng.integers(10, 50))
            for a, b in ((0, 10), (55, 70), (115, 125)):
                solid[:, c0 + a : c0 + b] += 2.0
            through[3:9, c0 + 10 : c0 + 55] += 2.0
            through[3:9, c0 + 70 : c0 + 115] += 2.0
        view = Tm.ViewSmear(0.01, 0.02, 1) if trial % 3 else None
        out = []
        for numba in (True, False):
            monkeypatch.setattr(K, "HAVE_NUMBA", numba)
            grid = Tm.EvidenceGrid(solid, through, -0.3, 0.01)  # fresh: integrals are cached
            acc, rej = Tm.match_templates(grid, tmpls, cfg, view=view)
            out.append(
                [
                    (m.template.pallet_type, m.template.face, m.s_center, m.reason, m.agreement)
                    for m in acc + rej
                ]
            )
        assert out[0] and [m[:4] for m in out[0]] == [m[:4] for m in out[1]], trial
        assert np.allclose([m[4] for m in out[0]], [m[4] for m in out[1]], rtol=0, atol=1e-12)


def test_em_face_line_matches_numpy(monkeypatch):
    """The EM polish (which skips the exponential where a sample's responsibility is exactly
    one) equals the numpy rounds."""
    from palletpose.core.detector import _em_face_line

    rng = np.random.default_rng(8)
    for trial in range(10):
        n = 4000
        a = rng.uniform(-0.6, 0.6, n)
        depth = np.where(rng.random(n) < 0.7, rng.normal(0, 0.004, n), rng.uniform(0, 0.1, n))
        ab = np.column_stack([a, 2.0 + depth + 0.002 * trial])
        normal = np.array([0.0, -1.0])
        args = (ab, normal, 2.0, 0.01, 0.06, 0.001, np.zeros(2), normal, np.cos(np.radians(10)))
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        n1, o1, s1 = _em_face_line(*args)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        n2, o2, s2 = _em_face_line(*args)
        assert np.allclose(n1, n2, atol=1e-12) and abs(o1 - o2) < 1e-12 and abs(s1 - s2) < 1e-12
        assert abs(o1 - 2.0 - 0.002 * trial) < 0.002  # the face, not the background behind it


def test_polish_matches_numpy_with_distances_on_the_bin_edges(monkeypatch):
    """The compiled polish bins the first fit's distances as numpy's histogram does, also
    for distances exactly on a bin edge (the arithmetic guess is moved onto the edges)."""
    from palletpose.core.detector import polish_plane
    from palletpose.core.roi import Evidence
    from palletpose.core.template import FaceFrame

    rng = np.random.default_rng(12)
    t_med = 0.0203  # a bin edge the arithmetic guess puts one bin low (it is corrected)
    bin_w = max(0.002, t_med / 8.0)
    edges = np.arange(-t_med, t_med + bin_w, bin_w)
    # The float32 distance at or just above edge 8: its bin is 8, the guess's 7.
    x8 = np.float32(edges[8])
    x8 = x8 if float(x8) >= edges[8] else np.nextafter(x8, np.float32(1))
    inv_w = (len(edges) - 1) / (edges[-1] - edges[0])
    assert int((float(x8) - edges[0]) * inv_w) == 7 and edges[8] <= float(x8) < edges[9]
    for trial in range(8):
        n = 3000
        s = rng.uniform(-0.5, 0.5, n)
        h = rng.uniform(0.0, 0.15, n)
        dist = np.where(rng.random(n) < 0.6, rng.normal(0, 0.004, n), -rng.uniform(0, 0.1, n))
        on_edge = rng.random(n) < 0.3
        dist[on_edge] = rng.choice(edges, on_edge.sum())  # next to the edges (float32)
        dist[rng.random(n) < 0.4] = x8  # the mode: its bin decides the first fit
        level = np.column_stack([s, 2.0 + dist, h]).astype(np.float32)
        ev = Evidence(
            s.astype(np.float32),
            h.astype(np.float32),
            dist.astype(np.float32),
            np.full(n, 2.0, np.float32),
            level,
            np.zeros(n, bool),
        )
        face = FaceFrame(np.array([0.0, -1.0]), 2.0, np.array([0.0, 2.0]), 0.0)
        t_model = np.full(n, t_med)
        args = (ev, face, t_model, np.zeros(3), 0.02, 0.001, (-0.5, 0.5), t_med)
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        f1, s1 = polish_plane(*args)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        f2, s2 = polish_plane(*args)
        assert np.allclose(f1.normal, f2.normal, atol=1e-12), trial
        assert abs(f1.offset - f2.offset) < 1e-12 and abs(s1 - s2) < 1e-12, trial


def test_knn_mean_distances_equal_the_kd_tree():
    """The sweep's mean neighbour distances are a k-d tree's, bit for bit (so the outlier
    mask is the same), for surfaces, blobs, duplicates and several k."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(9)
    face = np.column_stack(
        [rng.uniform(0, 1.2, 600), rng.normal(2.0, 0.003, 600), rng.uniform(0, 0.15, 600)]
    )
    blob = rng.normal(0, 0.05, (300, 3))
    dup = np.repeat(rng.uniform(0, 1, (40, 3)), 3, axis=0)
    lattice = np.unique(np.round(face / 0.02) * 0.02, axis=0)  # voxel centres: equal distances
    for pts in (face, blob, dup, lattice, np.vstack([face, blob + np.array([0.5, 2.2, 0.1])])):
        for k in (3, 8, 13, 20):  # 20: past the branch-free insertion
            got = K.knn_mean_distances(np.ascontiguousarray(pts, dtype=np.float64), k)
            want = cKDTree(pts).query(pts, k=k + 1)[0][:, 1:].mean(axis=1)
            assert np.array_equal(got, want), (len(pts), k)


def test_knn_sweeps_along_a_diagonal_face_and_stays_exact():
    """A face at 45° to both level axes is swept along its diagonal (fewer points within a
    neighbour radius along the sweep than along either axis); the distances stay the k-d
    tree's for diagonal faces, lines, equal projections and near-duplicates far from the
    origin (where the rounded projection's gaps need the scan over all points)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(31)
    t = rng.uniform(0, 1.2, 500)
    diag = np.column_stack(
        [t * np.sqrt(0.5), t * np.sqrt(0.5) + rng.normal(0, 0.004, 500), rng.uniform(0, 0.2, 500)]
    )
    A, B, ua, ub = K._sweep_direction(np.ascontiguousarray(diag), 8, 4)
    assert {A, B} == {0, 1} and abs(abs(ua) - np.sqrt(0.5)) < 1e-12 and ua * ub > 0
    axis = np.column_stack([t, rng.normal(2.0, 0.004, 500), rng.uniform(0, 0.2, 500)])
    assert K._sweep_direction(np.ascontiguousarray(axis), 8, 4)[2:] == (1.0, 0.0)
    line = np.column_stack([t, t, np.zeros(500)])  # no area: the bins stay bounded
    column = np.column_stack([np.zeros(60), np.zeros(60), np.linspace(0, 1, 60)])
    # Near-duplicates at 1 km: gaps of ~1e-7 m against coordinate ulps of ~1e-13 m.
    base = rng.uniform(1000.0, 1000.5, (50, 3)) * np.array([1.0, -1.0, 1.0])
    near = np.vstack([base + rng.normal(0, 1e-7, (50, 3)) for _ in range(4)])
    near[:, :2] = near[:, :2] @ np.array(
        [[np.sqrt(0.5), -np.sqrt(0.5)], [np.sqrt(0.5), np.sqrt(0.5)]]
    )
    for pts in (diag, line, column, near, np.vstack([diag, axis + 0.3])):
        for k in (3, 8, 20):
            got = K.knn_mean_distances(np.ascontiguousarray(pts, dtype=np.float64), k)
            want = cKDTree(pts).query(pts, k=k + 1)[0][:, 1:].mean(axis=1)
            assert np.array_equal(got, want), (len(pts), k)
    # Triples on the sweep's diagonal 1 km out, the nearest neighbour ~1e-7 m away and a
    # second one nearer by 1e-9 of that: the rounded projections can put them out of order.
    # Without the scan over all points, some of them get the farther one (this test fails).
    u = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0])
    for trial in range(20):
        d = 1e-7 * rng.uniform(0.5, 2, (300, 1))
        c = (1000.0 + 0.05 * np.arange(300))[:, None] * u
        nearer = 1 - rng.uniform(1e-9, 1e-7, (300, 1))
        pts = np.stack([c, c + d * u, c + d * nearer * u], axis=1).reshape(-1, 3)
        for k in (1, 2):
            got = K.knn_mean_distances(np.ascontiguousarray(pts), k)
            want = cKDTree(pts).query(pts, k=k + 1)[0][:, 1:].mean(axis=1)
            assert np.array_equal(got, want), (trial, k)


def test_cluster_cells_groups_as_scipy_labels(monkeypatch):
    from palletpose.config import ClusterConfig
    from palletpose.core import clustering
    from palletpose.core.band import VoxelSet

    rng = np.random.default_rng(14)
    config = ClusterConfig(min_voxels=3, min_extent_m=0.1)
    for trial in range(300):
        n = int(rng.integers(1, 600))
        if trial % 3:
            # Scattered blobs, lines and specks: components that touch only diagonally, and
            # U shapes whose arms join late in the raster scan (labels merged after the fact).
            t = rng.uniform(0, 1, n)
            ab = np.stack([t * 3.0, np.sin(t * rng.uniform(2, 20)) * 0.5], axis=1)
            ab += rng.normal(0, rng.uniform(0.005, 0.05), (n, 2))
        else:
            ab = rng.uniform(-1.5, 1.5, (n, 2))
        cent = np.c_[ab, rng.uniform(0, 0.2, n)].astype(np.float32)
        vox = VoxelSet(cent, np.ones(n, np.int64), np.arange(n), np.zeros(n, np.float32))
        order, bounds, extent = K.cluster_cells(np.ascontiguousarray(cent[:, :2]), 0.04)
        o2, b2, _ = clustering._grouped(cent[:, :2], 0.04)
        assert np.array_equal(order, o2) and np.array_equal(bounds, b2), trial
        for k in range(len(bounds) - 1):
            c = cent[order[bounds[k] : bounds[k + 1]]]
            assert extent[k] == max(np.ptp(c[:, 0]), np.ptp(c[:, 1])), trial
        got = clustering.cluster_voxels(vox, config)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        want = clustering.cluster_voxels(vox, config)
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        assert [(c.index, c.voxels.tolist()) for c in got[0]] == [
            (c.index, c.voxels.tolist()) for c in want[0]
        ], trial
        assert got[1] == want[1], trial


@pytest.mark.parametrize(
    ("cam_h", "pitch", "roll", "distortion"),
    [
        (0.35, 8.0, 0.0, (0.0,) * 5),
        (1.2, 25.0, 0.0, (0.0,) * 5),
        (0.6, -5.0, 0.0, (0.0,) * 5),  # looking up: most rows above the band
        (0.5, 10.0, 20.0, (0.0,) * 5),  # rolled: the horizon crosses the rows
        (0.5, 10.0, 5.0, (0.12, -0.05, 0.001, -0.002, 0.01)),  # distorted rays
    ],
)
def test_band_row_skip_keeps_every_band_pixel(cam_h, pitch, roll, distortion):
    # The rows skipped by their rays' height bounds must hold no band pixel: the selection
    # equals the one that scans every row.
    from dataclasses import replace

    from palletpose.config import DetectorConfig
    from palletpose.core import band, floor, points
    from palletpose.geometry import rot_z

    rng = np.random.default_rng(15)
    f = render_case(Case("epal", "short", 2.0, 0.1, 12.0, cam_h, pitch), noise="default")
    df = f.to_depth_frame(mount=False)
    intr = replace(df.intrinsics, distortion=distortion)
    depth = df.depth.copy()
    depth[rng.random(depth.shape) < 0.02] = rng.uniform(0.3, 6.0)  # speckle in every row
    cfg = DetectorConfig()
    prep = points.prepare_frame(replace(df, depth=depth, intrinsics=intr), cfg.points)
    fl, noise = floor.estimate_floor(prep, cfg.floor)
    R = rot_z(np.radians(roll))
    fl = replace(fl, normal=R @ fl.normal)  # roll the level frame about the optical axis
    lf = band.level_frame(fl, prep.forward)
    b = points.ray_row_bounds(intr)
    M, off = lf.columns, lf.offset
    ax, bx, ay, by = b[:, 0] * M[0, 2], b[:, 1] * M[0, 2], b[:, 2] * M[1, 2], b[:, 3] * M[1, 2]
    g_lo = np.minimum(ax, bx) + np.minimum(ay, by) + M[2, 2]
    g_hi = np.maximum(ax, bx) + np.maximum(ay, by) + M[2, 2]
    d0, d1 = cfg.points.depth_min_m, cfg.points.depth_max_m
    h_lo = off + np.minimum(d0 * g_lo, d1 * g_lo)
    h_hi = off + np.maximum(d0 * g_hi, d1 * g_hi)
    lo, hi = (
        min(cfg.band.reference_heights_m) + cfg.band.min_m,
        max(cfg.band.reference_heights_m) + cfg.band.max_m,
    )
    n_skipped = int(((h_hi < lo - 1e-3) | (h_lo > hi + 1e-3)).sum())
    got = band.band_points(prep, fl, noise, lf, cfg.points, cfg.band)
    scan_all = replace(prep, rays=prep.rays.copy())  # rays of unknown origin: no row skipped
    want = band.band_points(scan_all, fl, noise, lf, cfg.points, cfg.band)
    for a, b in zip(
        (got.level, got.rows, got.cols, got.reference),
        (want.level, want.rows, want.cols, want.reference),
        strict=True,
    ):
        assert np.array_equal(a, b)
    assert len(want.level) > 0
    if roll == 0.0:  # a level horizon leaves whole rows out of reach: the skip did skip
        assert n_skipped > 0.1 * depth.shape[0]


def test_generic_runs_match_numpy(monkeypatch):
    from palletpose.config import TemplateConfig
    from palletpose.core import template as Tm

    rng = np.random.default_rng(16)
    cfg = TemplateConfig()
    read = 0
    for trial in range(300):
        nrow, ncol = int(rng.integers(1, 14)), int(rng.integers(0, 160))
        solid = rng.uniform(0, 2, (nrow, ncol)) * (rng.random((nrow, ncol)) < 0.7)
        through = rng.uniform(0, 2, (nrow, ncol)) * (rng.random((nrow, ncol)) < 0.5)
        cell = float(rng.choice([0.01, 0.015, 0.02]))
        if trial % 2 == 0:  # block faces: columns, pockets between them, a deck above
            ncol = int(rng.integers(60, 160))
            nrow = int(np.ceil(0.16 / cell))
            period = int(rng.integers(round(0.3 / cell), round(0.5 / cell)))
            col = (np.arange(ncol) % period) < round(0.12 / cell)
            pocket_top = round(0.1 / cell)
            solid = np.where(col, 1.5, 0.05)[None, :] * np.ones((nrow, 1))
            through = np.where(col, 0.0, 1.2)[None, :] * np.ones((nrow, 1))
            solid[pocket_top:] = 1.5
            through[pocket_top:] = 0.0
            solid += rng.uniform(0, 0.2, solid.shape)
        grid = Tm.EvidenceGrid(solid, through, -0.4, cell)
        got = Tm.generic_template(grid, cfg)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        want = Tm.generic_template(grid, cfg)
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        assert got == want, trial
        read += len(got) > 0
        c = cell
        r0 = round(0.03 / c)
        r1 = max(r0 + 1, round(0.055 / c))
        v, a, b = K.generic_runs(
            solid, through, r0, r1, max(1, round(0.03 / c)), int(0.025 / c), int(0.06 / c)
        )
        S, B = solid[r0:r1].sum(axis=0), through[r0:r1].sum(axis=0)
        st = np.zeros(ncol, np.int8)
        st[(S + B > 0.25) & (S >= B)] = 1
        st[(S + B > 0.25) & (S < B)] = -1
        st = Tm._clean_states(st, max(1, round(0.03 / c)), int(0.025 / c), int(0.06 / c))
        assert list(zip(v.tolist(), a.tolist(), b.tolist(), strict=True)) == Tm._runs(st), trial
    assert read >= 10  # faces were read off the block-face grids


def test_face_planes_in_one_call_match_the_rounds():
    # float32 voxels take the one-call path (its draws numpy's, from the generator's words);
    # the same values in float64 take the round-by-round one: identical planes and notes,
    # and the generators end in the same state.
    from palletpose.config import FaceConfig
    from palletpose.core.face_plane import fit_face_planes

    rng = np.random.default_rng(17)
    cfgs = [FaceConfig(), FaceConfig(max_planes=5, iterations=32), FaceConfig(max_angle_deg=10.0)]
    noted = set()
    for trial in range(120):
        cfg = cfgs[trial % 3]
        face, side, specks = _face_scene(rng, 80.0)
        short = np.column_stack([rng.uniform(0, 0.05, 30), np.full(30, 1.5)])
        parts = [face, side, specks] if trial % 4 else [short, specks[:5]]
        ab = np.concatenate(parts)[: rng.integers(2, 281)]
        level = np.column_stack([ab, rng.uniform(0, 0.1, len(ab))]).astype(np.float32)
        r = np.linalg.norm(level[:, :2], axis=1).astype(np.float32)
        g1, g2 = np.random.default_rng(trial), np.random.default_rng(trial)
        pa, na = fit_face_planes(level, r, np.zeros(2), cfg, g1)
        pb, nb = fit_face_planes(
            level.astype(np.float64), r.astype(np.float64), np.zeros(2), cfg, g2
        )
        assert na == nb, trial
        noted.update(n[0] for n in na)
        assert len(pa) == len(pb), trial
        for a, b in zip(pa, pb, strict=True):
            assert np.array_equal(a.normal, b.normal) and a.offset == b.offset, trial
            assert np.array_equal(a.inliers, b.inliers) and a.view_angle_deg == b.view_angle_deg
        assert g1.integers(0, 2**62) == g2.integers(0, 2**62), trial
    assert len(noted) >= 3  # several of the stopping reasons were met


def test_low_voxels_kept_match_numpy(monkeypatch):
    from palletpose.config import OutlierConfig
    from palletpose.core import outliers

    rng = np.random.default_rng(18)
    cfgs = [
        OutlierConfig(),
        OutlierConfig(neighbours=4, std_ratio=1.0),
        OutlierConfig(enabled=False),
    ]
    dropped = 0
    for trial in range(200):
        n = int(rng.integers(1, 3000)) if trial % 4 else int(rng.integers(1, 14))
        # A face of voxels, specks around it, some voxels high above the reference.
        s = rng.uniform(-0.6, 0.6, n)
        cent = np.column_stack([s, 2.0 + rng.normal(0, 0.01, n), rng.uniform(0, 0.25, n)])
        out = rng.random(n) < 0.05
        cent[out, :2] += rng.normal(0, 0.3, (int(out.sum()), 2))
        cent = cent.astype(np.float32)
        refs = rng.choice([0.0, 0.02], n).astype(np.float32)
        if trial % 7 == 0:
            cent[:, 2] = refs + np.float32(0.11)  # exactly at the height limit
        cfg = cfgs[trial % 3]
        got = outliers.low_voxels_kept(cent, refs, 0.11, cfg)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        want = outliers.low_voxels_kept(cent, refs, 0.11, cfg)
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        assert np.array_equal(got, want), trial
        dropped += int(((cent[:, 2] - refs) <= 0.11).sum() - got.sum())
    assert dropped > 100  # outliers were dropped, not everything kept


def test_column_means_match_numpy():
    rng = np.random.default_rng(19)
    for trial in range(300):
        n = int(rng.integers(1, 3000)) if trial % 10 else int(rng.integers(3000, 40000))
        d = int(rng.integers(1, 4))
        # Magnitudes far apart: the sums round, and the order of summation shows.
        a = rng.normal(size=(n, d)) * 10.0 ** rng.uniform(-8, 3, (n, d))
        assert np.array_equal(K.column_means(a), a.mean(axis=0)), trial
        if d >= 2:
            b = a.astype(np.float32)
            m = b.mean(axis=0)
            assert m.dtype == np.float32 and np.array_equal(K.column_means32(b), m), trial


def test_outer_edges_match_numpy(monkeypatch):
    # The step fits of detections on rendered faces (near, far, yawed; boxes beside), and
    # the same evidence with its solid shares scrambled (steps that fail the checks).
    from palletpose import PalletDetector
    from palletpose.core import detector as D
    from palletpose.core import pose

    calls = []
    real = pose.measure_outer_edges

    def spy(*args):
        calls.append(args)
        return real(*args)

    monkeypatch.setattr(D, "measure_outer_edges", spy)
    monkeypatch.setattr(D, "_pose_compiled", lambda *a: None)  # the pose's steps one by one
    det = PalletDetector()
    for case in [
        Case("epal", "short", 1.5, 0.0, 5.0, 0.5, 10.0),
        Case("epal", "long", 3.0, -0.3, -18.0, 0.5, 6.0),
        Case("gma", "long", 2.2, 0.2, 12.0, 0.6, 10.0),
    ]:
        det.detect(render_case(case, noise="default").to_depth_frame(mount=False))
    assert len(calls) >= 2
    rng = np.random.default_rng(20)
    found = 0
    for ev, solid, through, tmpl, s_c, tol in calls:
        for trial in range(4):
            sol = solid if trial == 0 else rng.permutation(solid)
            thr = through if trial == 0 else rng.permutation(through)
            got = pose.measure_outer_edges(ev, sol, thr, tmpl, s_c + 0.01 * trial, tol)
            monkeypatch.setattr(K, "HAVE_NUMBA", False)
            want = pose.measure_outer_edges(ev, sol, thr, tmpl, s_c + 0.01 * trial, tol)
            monkeypatch.setattr(K, "HAVE_NUMBA", True)
            assert got == want, trial
            found += (got.left is not None) + (got.right is not None)
    assert found >= 3  # edges were found, not only rejected


def test_face_shares_match_numpy(monkeypatch):
    from palletpose.config import TemplateConfig
    from palletpose.core import detector as D
    from palletpose.core import template as Tm
    from palletpose.core.detector import PalletDetector

    rng = np.random.default_rng(21)
    tc = TemplateConfig()
    templates = PalletDetector().templates
    judged = 0
    for trial in range(200):
        tmpl = templates[trial % len(templates)]
        n = int(rng.integers(0, 6000))
        s = rng.uniform(-0.8, 0.8, n).astype(np.float32)
        h = rng.uniform(-0.02, 0.2, n).astype(np.float32)
        d = rng.normal(0, 0.01, n).astype(np.float32)
        d[rng.random(n) < 0.3] -= np.float32(0.3)  # seen through
        s[rng.random(n) < 0.02] = np.nan  # rays that miss the plane
        h[rng.random(n) < 0.02] = np.float32(tc.ignore_below_m)  # on a bound
        missing = rng.random(n) < 0.05 if trial % 2 else None
        ev = Tm.Evidence(s, h, d, np.ones(n, np.float32), np.zeros((n, 3), np.float32), missing)
        s_c = float(rng.uniform(-0.05, 0.05))
        band = float(rng.uniform(0.005, 0.02))
        got = D.verify_face(ev, tmpl, s_c, band, tc)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        want = D.verify_face(ev, tmpl, s_c, band, tc)
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        assert got == want, trial
        judged += None not in got
    assert judged > 100


def test_face_voxels_match_numpy(monkeypatch):
    from palletpose.config import DetectorConfig
    from palletpose.core import detector as D
    from palletpose.core.band import VoxelSet
    from palletpose.core.clustering import Cluster

    rng = np.random.default_rng(22)
    cfg = DetectorConfig()
    for trial in range(100):
        n = int(rng.integers(1, 2000))
        cent = np.column_stack(
            [rng.uniform(-1, 1, n), rng.uniform(1, 4, n), rng.uniform(0, 0.25, n)]
        ).astype(np.float32)
        refs = rng.choice([0.0, 0.01], n).astype(np.float32)
        vox = VoxelSet(cent, np.ones(n, np.int64), np.arange(n), refs)
        cl = Cluster(0, np.sort(rng.choice(n, int(rng.integers(1, n + 1)), replace=False)))
        vp = rng.normal(0, 0.2, 2).astype(np.float32)
        got = D._face_voxels(vox, cl, cfg, vp)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        want = D._face_voxels(vox, cl, cfg, vp)
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        for a, b in zip(got, want, strict=True):
            assert a.dtype == b.dtype and np.array_equal(a, b), trial


def test_face_voxel_span_matches_numpy():
    from palletpose.core import detector as D

    rng = np.random.default_rng(23)
    for trial in range(300):
        n = int(rng.integers(1, 400))
        s = rng.uniform(-0.7, 0.7, n)
        z = rng.uniform(0.0, 0.15, n).astype(np.float32)
        cent = np.column_stack([rng.normal(size=(n, 2)), z]).astype(np.float32)
        ref = float(rng.choice([0.0, 0.013]))
        got = K.face_voxel_span(s, cent[:, 2], np.float32(ref), np.float32(0.03), np.float32(0.09))
        want = (
            float(s.min()),
            float(s.max()),
            float(np.median(s)),
            D._widest_pocket_gap(s, cent[:, 2] - np.float32(ref)),
        )
        assert tuple(float(x) for x in got) == want, trial


def test_widest_band_gap_matches_the_sorted_steps(monkeypatch):
    # The kernel finds the widest step by buckets, not by sorting: the same value on values
    # with duplicates, all equal, a few, clustered far apart, tiny and huge spreads.
    from palletpose.core import detector as D

    rng = np.random.default_rng(5)
    cases = 0
    for trial in range(3000):
        n = int(rng.integers(0, 300))
        kind = trial % 6
        if kind == 0:
            s = rng.normal(0.0, 1.0, n)
        elif kind == 1:
            s = np.round(rng.uniform(-1.0, 1.0, n), 2)  # many equal values
        elif kind == 2:
            s = rng.uniform(-1.0, 1.0, n) * 10.0 ** float(rng.integers(-9, 9))
        elif kind == 3:
            s = np.full(n, 0.37) + (rng.random(n) < 0.1) * 1e-12  # (nearly) all equal
        elif kind == 4:
            s = np.concatenate([rng.uniform(0, 1, n // 2), rng.uniform(5, 6, n - n // 2)])
        else:
            s = rng.uniform(-0.7, 0.7, n)
        h = rng.uniform(0.0, 0.12, n).astype(np.float32)
        for dt in (np.float64, np.float32):
            sd = s.astype(dt)
            got = K.widest_band_gap(sd, h, np.float32(0.03), np.float32(0.09))
            monkeypatch.setattr(K, "HAVE_NUMBA", False)
            want = D._widest_pocket_gap(sd, h)  # the numpy path: sorted steps
            monkeypatch.setattr(K, "HAVE_NUMBA", True)
            assert got == want, (trial, dt)
            cases += np.isfinite(want)
    assert cases > 4000  # most draws have two or more values in the band


def test_hinted_median_is_numpys_median_whatever_the_hint():
    # The floor noise brackets its medians by the last round's: any bracket (holding the
    # middle, missing it, empty, NaN) gives the unbracketed selection's value (np.median's,
    # and numba's median where a value is NaN), and the values are kept (reordered).
    rng = np.random.default_rng(11)
    for trial in range(4000):
        n = int(rng.integers(1, 600))
        a = rng.normal(0.0, 0.003, n)
        if trial % 4 == 1:
            a = np.round(a, 4)  # ties across the bracket's ends
        if trial % 97 == 0:
            a[int(rng.integers(0, n))] = np.nan
        want = K._median_scratch(a.copy())
        if not np.isnan(a).any():
            assert want == np.median(a), trial
        c = float(rng.normal(np.median(a[np.isfinite(a)]) if np.isfinite(a).any() else 0, 0.002))
        w = float(rng.choice([0.0, 1e-5, 5e-4, 2e-3, 1.0]))
        lo, hi = (np.nan, np.nan) if trial % 13 == 0 else (c - w, c + w)
        kept = a.copy()
        got = K._median_hinted(a, lo, hi)
        assert (got == want) or (np.isnan(got) and np.isnan(want)), trial
        assert np.array_equal(np.sort(a), np.sort(kept), equal_nan=True), trial


def test_floor_refinement_without_inliers_gives_nan_not_an_error(monkeypatch):
    # A tracked floor far from every sample: no inliers. The refit is undefined (NaN), which
    # the tracker reports as a lost track; the compiled fit must not raise on it.
    from palletpose.core import floor

    rng = np.random.default_rng(24)
    pts = np.column_stack([rng.uniform(-1, 1, 500), np.full(500, 1.2), rng.uniform(1, 4, 500)])
    r = np.sort(np.linalg.norm(pts, axis=1))
    pts = pts[np.argsort(np.linalg.norm(pts, axis=1))]
    thr = np.full(500, 0.02)
    n0, off0, up = np.array([0.0, -1.0, 0.0]), -5.0, np.array([0.0, -1.0, 0.0])
    got = floor._refine_floor(pts, r, thr, n0, off0, up)
    assert np.isnan(got[1]) and not got[2].any()
    assert np.array_equal(K.column_means(np.empty((0, 2))), [np.nan] * 2, equal_nan=True)


def _catalogue_templates():
    from palletpose import PalletDetector

    return PalletDetector().templates


def test_rail_gap_matches_numpy(monkeypatch):
    from palletpose.core import template as Tm

    rng = np.random.default_rng(21)
    tmpl = _catalogue_templates()[0]
    assert tmpl.rails
    found = 0
    for trial in range(300):
        nrow, ncol = int(rng.integers(8, 20)), int(rng.integers(20, 200))
        solid = rng.uniform(0, 1.5, (nrow, ncol)) * (rng.random((nrow, ncol)) < 0.6)
        through = rng.uniform(0, 1.5, (nrow, ncol)) * (rng.random((nrow, ncol)) < 0.6)
        behind = rng.uniform(0, 1.5, (nrow, ncol)) * (rng.random((nrow, ncol)) < 0.6)
        if trial % 3 == 0:  # a face with seen-through space beyond one end
            end = int(rng.integers(ncol // 3, ncol))
            solid[:, end:] = 0.0
            through[:, end:] = 1.0
            behind[:, end:] = 1.0
        grid = Tm.EvidenceGrid(solid, through, -0.5, 0.01, behind * 0.2, behind)
        s_c = float(rng.uniform(-0.5, -0.5 + ncol * 0.01))
        got = Tm.rail_gap(grid, tmpl, s_c, 0.02)
        monkeypatch.setattr(K, "HAVE_NUMBA", False)
        want = Tm.rail_gap(grid, tmpl, s_c, 0.02)
        monkeypatch.setattr(K, "HAVE_NUMBA", True)
        assert got == want, trial
        found += want.width > 0
    assert found >= 30  # runs were found, from both ends


def test_one_off_template_maps_and_rectangles_match_numpy(monkeypatch):
    # Generic templates are built face by face: their maps (compiled) and scoring rectangles
    # must be numpy's exactly, with and without the view's smear bands.
    from palletpose.catalogue import FaceRect, FaceTemplate
    from palletpose.core import template as Tm

    rng = np.random.default_rng(22)
    templates = list(_catalogue_templates())
    for _ in range(40):
        w = float(rng.uniform(0.5, 1.6))
        h = float(rng.uniform(0.08, 0.16))
        cols = np.sort(rng.uniform(-w / 2, w / 2, 6))
        solids = [FaceRect(-w / 2, w / 2, h - 0.022, h)] + [
            FaceRect(float(a), float(b), 0.0, h)
            for a, b in zip(cols[0::2], cols[1::2], strict=True)
        ]
        pockets = tuple(
            FaceRect(float(b), float(a), 0.0, h - 0.022)
            for b, a in zip(cols[1:-1:2], cols[2::2], strict=True)
        )
        templates.append(FaceTemplate("generic", "unknown", w, h, tuple(solids), pockets, ()))
    views = [
        None,
        Tm.ViewSmear(0.02, 0.0, 1),
        Tm.ViewSmear(0.0, 0.03, -1),
        Tm.ViewSmear(0.05, 0.04),
    ]
    for t in templates:
        for view in views:
            for cell, nrow, lo in ((0.01, 20, 0.02), (0.0125, 17, 0.0), (0.02, 9, 0.01)):
                T1, w1 = Tm.template_maps(t, cell, nrow, lo, view)
                k1 = Tm.kernel_of(T1, w1)
                monkeypatch.setattr(K, "HAVE_NUMBA", False)
                T2, w2 = Tm.template_maps(t, cell, nrow, lo, view)
                k2 = Tm.kernel_of(T2, w2)
                monkeypatch.setattr(K, "HAVE_NUMBA", True)
                assert np.array_equal(T1, T2) and np.array_equal(w1, w2)
                assert np.array_equal(k1.boxes, k2.boxes) and np.array_equal(k1.vals, k2.vals)
                assert k1.total == k2.total and k1.width_cells == k2.width_cells
                assert k1.boxes.dtype == k2.boxes.dtype


def test_agreement_at_one_offset_is_that_of_the_full_scores():
    from palletpose.config import TemplateConfig
    from palletpose.core import template as Tm

    rng = np.random.default_rng(23)
    cfg = TemplateConfig()
    tmpl = _catalogue_templates()[0]
    outside = 0
    for trial in range(60):
        ncol = int(rng.integers(40, 200))
        solid = rng.uniform(0, 1.5, (20, ncol)) * (rng.random((20, ncol)) < 0.6)
        through = rng.uniform(0, 1.5, (20, ncol)) * (rng.random((20, ncol)) < 0.6)
        grid = Tm.EvidenceGrid(solid, through, -0.3, 0.01)
        s_c = float(rng.uniform(-1.5, 0.3 + ncol * 0.01))
        view = Tm.ViewSmear(0.02, 0.01, 1) if trial % 2 else None
        got = Tm.agreement_at(grid, tmpl, s_c, cfg, view)
        kern = Tm.kernel_of(*Tm.template_maps(tmpl, 0.01, 20, cfg.ignore_below_m, view))
        pad = kern.width_cells
        k = round((s_c - tmpl.width / 2 - grid.s0) / grid.cell) + pad
        ag, cov = Tm._scores(Tm._grid_integrals(grid, 20, pad), ncol + 2 * pad, kern)
        if 0 <= k < len(ag):
            assert got == (float(ag[k]), float(cov[k])), trial
        else:
            outside += 1
            assert got == (0.0, 0.0)
    assert 0 < outside < 60


def test_rare_template_paths_are_loaded_with_the_detector():
    # A generic template's placement and the rail-gap check run now and then on a stream:
    # their compiled code is loaded when the detector is built, not by the first frame that
    # needs it (which would stall mid-stream).
    from palletpose.config import TemplateConfig
    from palletpose.core import template as Tm

    tmpl = _catalogue_templates()[0]  # builds a detector
    kernels = (K.template_maps_of, K.map_rects, K.template_scores, K.rail_run, K.check_parts)
    before = [len(k.signatures) for k in kernels]
    assert all(before)
    rng = np.random.default_rng(24)
    solid, through = rng.uniform(0, 1, (20, 150)), rng.uniform(0, 1, (20, 150))
    grid = Tm.EvidenceGrid(solid, through, -0.7, 0.01, through * 0.1, through)
    cfg = TemplateConfig()
    Tm.match_at(grid, tmpl, 0.1, cfg, Tm.ViewSmear(0.02, 0.03, -1))
    Tm.rail_gap(grid, tmpl, 0.1, cfg.ignore_below_m)
    assert [len(k.signatures) for k in kernels] == before


def test_stable_order_is_numpys_stable_argsort():
    # Ranges with ties (rounded, a block of equal values), a single value, none; and the
    # inputs it leaves to numpy: a NaN, an infinity, all values equal.
    rng = np.random.default_rng(11)
    cases = [rng.uniform(0.3, 7.0, 3000), np.round(rng.uniform(0.3, 7.0, 2000), 2)]
    x = rng.uniform(0.5, 6.0, 1500)
    x[:500] = x[0]  # one bucket of 500: more moves than the pass allows, or sorted as numpy
    cases += [x, np.array([2.5]), np.empty(0)]
    for x in cases:
        done, order = K.stable_order(x)
        if done:
            assert np.array_equal(order, np.argsort(x, kind="stable"))
    assert K.stable_order(cases[0])[0] and K.stable_order(cases[1])[0]
    for bad in (np.array([1.0, np.nan, 2.0]), np.array([1.0, np.inf, 2.0]), np.full(10, 3.0)):
        assert not K.stable_order(bad)[0]


def test_radix_order_is_numpys_stable_argsort():
    # Voxel keys as a band gives them (many ties, up to 2**21), wider keys (three and six
    # digit passes), a single key, none, all equal.
    rng = np.random.default_rng(12)
    cases = [
        rng.integers(0, 1_400_000, 6000),
        rng.integers(0, 40, 3000),
        rng.integers(0, 2**33, 500),
        rng.integers(0, 2**62, 500),
        np.array([7]),
        np.empty(0, np.int64),
        np.full(100, 5),
    ]
    for key in cases:
        key = key.astype(np.int64)
        assert np.array_equal(K.radix_order(key), np.argsort(key, kind="stable"))


@pytest.mark.parametrize("seed", range(3))
def test_pose_axes_is_the_numpy_pose(seed):
    """The compiled pose assembly (axes, centre, pockets, the yaw's arctan2 arguments) gives
    the numpy steps' values bit for bit, on random floors, faces and viewing directions."""
    from palletpose.core.band import LevelFrame
    from palletpose.core.template import FaceFrame
    from palletpose.geometry import cross3, yaw_deg_of

    rng = np.random.default_rng(seed)
    for _ in range(200):
        up = rng.normal([0, -1, 0], 0.1)
        up /= np.linalg.norm(up)
        f = np.array([0.0, 0.0, 1.0]) - up * up[2]
        f /= np.linalg.norm(f)
        lf = LevelFrame(f, cross3(up, f), up, float(rng.uniform(0.5, 2)))
        n = rng.normal(size=2)
        n /= np.linalg.norm(n)
        face = FaceFrame(n, float(rng.normal()), rng.normal(size=2), float(rng.normal(0, 0.01)))
        s_c, half_h = float(rng.normal()), float(rng.uniform(0.05, 0.1))
        centers = rng.uniform(-0.5, 0.5, (int(rng.integers(0, 4)), 2))
        forward = rng.normal([0, 0, 1], 0.1)
        T, pockets, yy, yx = K.pose_axes(
            face.normal, face.origin_ab, face.reference, s_c, half_h, lf.rows, lf.offset,
            centers, forward,
        )  # fmt: skip
        x_l = np.array([-n[0], -n[1], 0.0])
        z_l = np.array([0.0, 0.0, 1.0])
        x, z = lf.dir_from_level(x_l), lf.dir_from_level(z_l)
        y = lf.dir_from_level(cross3(z_l, x_l))
        c = lf.from_level(face.point(s_c, half_h)[None])[0]
        want_p = np.array([c + y * a + z * (b - half_h) for a, b in centers]).reshape(-1, 3)
        for got, want in ((T[:3, 0], x), (T[:3, 1], y), (T[:3, 2], z), (T[:3, 3], c)):
            assert got.tobytes() == want.tobytes()
        assert pockets.tobytes() == want_p.tobytes()
        assert float(np.degrees(np.arctan2(yy, yx))) == yaw_deg_of(x, z, forward)


def test_face_planes_each_is_one_search_after_another():
    """The batched face search gives, candidate by candidate, the planes and notes of
    ``fit_face_planes`` called in turn with the same generator, and leaves the generator where
    those calls leave it."""
    from palletpose.config import FaceConfig
    from palletpose.core.face_plane import fit_face_planes, fit_face_planes_each

    cfg = FaceConfig()
    rng = np.random.default_rng(11)
    levels, rngs = [], []
    for n in (300, 5, 120, 0, 800, 40):  # faces, too few voxels, an empty candidate, a row
        a = rng.uniform(-1, 1, n)
        lv = np.column_stack([a, 2.0 + 0.1 * a + rng.normal(0, 0.005, n), rng.uniform(0, 0.1, n)])
        if n == 800:
            lv[400:, 1] += 0.4  # a second face behind the first
        levels.append(lv.astype(np.float32))
        rngs.append(np.hypot(lv[:, 0], lv[:, 1]).astype(np.float32))
    vp = np.array([0.0, 0.0])
    g1, g2 = np.random.default_rng(3), np.random.default_rng(3)
    batch = fit_face_planes_each(levels, rngs, vp, cfg, g1)
    each = [fit_face_planes(lv, r, vp, cfg, g2) for lv, r in zip(levels, rngs, strict=True)]
    assert len(batch) == len(each) and sum(len(p) for p, _ in batch) >= 4
    for (pb, nb), (pe, ne) in zip(batch, each, strict=True):
        assert nb == ne
        assert len(pb) == len(pe)
        for a, b in zip(pb, pe, strict=True):
            assert a.normal.tobytes() == b.normal.tobytes() and a.offset == b.offset
            assert np.array_equal(a.inliers, b.inliers) and a.view_angle_deg == b.view_angle_deg
    assert g1.bit_generator.state == g2.bit_generator.state
    # The generator's state words in its place (the detector's call): the same planes, and
    # the words moved on as the generator was.
    from palletpose.core.face_plane import fit_face_planes_packed
    from palletpose.core.seeding import generator_words

    words = generator_words(np.random.default_rng(3))
    bounds = np.cumsum([0] + [len(lv) for lv in levels])
    packed = fit_face_planes_packed(
        np.concatenate(levels), np.concatenate(rngs), bounds, vp, cfg, words
    )
    for (pp, np_), (pb, nb) in zip(packed, batch, strict=True):
        assert np_ == nb and len(pp) == len(pb)
        assert all(a.normal.tobytes() == b.normal.tobytes() for a, b in zip(pp, pb, strict=True))
    assert np.array_equal(words, generator_words(g1))


@pytest.mark.parametrize(
    "pop, size",
    # a tail shuffle (over 10 000, size over a fiftieth), Floyd's algorithm either side of
    # both bounds, every value, a single one
    [(12000, 3000), (50000, 1001), (50000, 1000), (10000, 3000), (10001, 200), (3000, 3000),
     (5, 3), (1, 1)],
)  # fmt: skip
def test_compiled_draws_are_numpys(pop, size):
    # choice without replacement, then integers (of several ranges, 0 to 1 included): the
    # same values and the generator's state after them, from the state's words.
    from palletpose.core.seeding import generator_words

    for seed in range(3):
        g = np.random.default_rng(seed)
        w = generator_words(g)
        assert np.array_equal(K.pcg_choice(w, pop, size), g.choice(pop, size, replace=False))
        for high in (1, 2, 2999, 1 << 31, (1 << 32) - 1):
            assert np.array_equal(K.pcg_integers(w, high, 64), g.integers(0, high, 64))
        assert np.array_equal(w, generator_words(g))
