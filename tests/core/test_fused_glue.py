"""The numpy steps between the detector's stages, fused into compiled calls, give numpy's values.

Each fused call takes float32 voxels; the numpy code it replaces is run beside it on every call
the detector makes on real benchmark frames, and the two must agree bit for bit (BLAS products
included: the compiled calls use the BLAS routines numpy's products do).
"""

from __future__ import annotations

import numpy as np
import pytest

import palletpose.core.detector as det_mod
from palletpose import PalletDetector
from palletpose.bench import prepare_frames
from palletpose.core import _kernels as _k

pytestmark = pytest.mark.skipif(not _k.HAVE_NUMBA, reason="the fused calls need numba")


@pytest.fixture(scope="module")
def frames():
    # One pallet, clutter and decoys, a wall half the time: planes of every kind.
    return prepare_frames("d435", 12, seed=5).frames


def _same(a, b) -> bool:
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return a.dtype == np.asarray(b).dtype and np.array_equal(a, b)
    return type(a) is type(b) and (a == b or (a != a and b != b))


def _plane_span_numpy(plane, cent, ref):
    # The steps plane_span replaced: numpy's mean and BLAS products, then the span kernel.
    ab64 = cent[:, :2].astype(np.float64)
    c_ab = ab64.mean(axis=0)
    origin = c_ab - plane.normal * (plane.normal @ c_ab + plane.offset)
    s_vox = (ab64 - origin) @ plane.lateral
    span = _k.face_voxel_span(
        s_vox, cent[:, 2], np.float32(ref), np.float32(0.03), np.float32(0.09)
    )
    return (origin, *(float(v) for v in span))


def _frame_planes(frames, monkeypatch) -> tuple[int, list]:
    """Detections on ``frames``, and every face plane the detector set up: (plane, its voxel
    centroids, its reference)."""
    real = det_mod._plane_sets
    planes_seen = []

    def keep(voxels, planes):
        got = real(voxels, planes)
        if got is not None:
            pc_all, refs_q, _, fb_q = got
            normals, offsets, flat, fb, _ = planes
            for q in range(len(normals)):
                plane = det_mod.FacePlane(
                    normals[q].copy(), float(offsets[q]), flat[fb[q] : fb[q + 1]], 0.0
                )
                planes_seen.append((plane, pc_all[fb_q[q] : fb_q[q + 1]], refs_q[q]))
        return got

    monkeypatch.setattr(det_mod, "_plane_sets", keep)
    det = PalletDetector()
    found = sum(len(det.detect(f.depth).detections) for f in frames)
    return found, planes_seen


def test_plane_span_as_numpy_computes_it(frames, monkeypatch):
    found, planes = _frame_planes(frames, monkeypatch)
    calls = []
    for plane, cent, ref in planes:
        got = det_mod._plane_span(plane, cent, ref)
        assert cent.dtype == np.float32 and cent.flags.c_contiguous  # the compiled call ran
        calls.append(_same(got, _plane_span_numpy(plane, cent, ref)))
    assert found >= 10 and len(calls) >= 40
    assert all(calls), f"{calls.count(False)} of {len(calls)} plane set-ups differ"


def test_noise_fringe_as_numpy_computes_it(frames, monkeypatch):
    real = det_mod._noise_fringe
    calls = []

    def both(plane, cent, rejected, window_m, voxel_m=0.02):
        got = real(plane, cent, rejected, window_m, voxel_m)
        if rejected:
            calls.append((got, real(plane, cent.astype(np.float64), rejected, window_m, voxel_m)))
        return got

    monkeypatch.setattr(det_mod, "_noise_fringe", both)
    det = PalletDetector()
    for f in frames:
        det.detect(f.depth)
    assert len(calls) >= 10
    assert all(a == b for a, b in calls)
    # Both outcomes occur: fringes found (a share) and planes left to be examined (None).
    assert any(a is None for a, _ in calls)


def test_noise_fringe_share_on_a_wall_fringe():
    # A fringe 7 cm in front of a rejected wall: 40 voxels along 6 m, one of its windows
    # holds the largest share (brute force over every window start).
    rng = np.random.default_rng(3)
    wall = det_mod.FacePlane(np.array([-1.0, 0.0]), 3.0, np.arange(0), 0.0)
    fringe = det_mod.FacePlane(np.array([-1.0, 0.0]), 2.93, np.arange(0), 0.0)
    b = rng.uniform(-3.0, 3.0, 40)
    cent = np.column_stack([np.full(40, 2.93), b, rng.uniform(0.02, 0.18, 40)]).astype(np.float32)
    got = det_mod._noise_fringe(fringe, cent, [wall], 1.25)
    s = np.sort(cent[:, :2].astype(np.float64) @ fringe.lateral)
    brute = max(int(np.sum((s >= x) & (s <= x + 1.25))) for x in s) / len(s)
    assert got == brute and got < 0.6
    assert got == det_mod._noise_fringe(fringe, cent.astype(np.float64), [wall], 1.25)


def test_share_on_detected_as_numpy_computes_it(frames, monkeypatch):
    real = PalletDetector._share_on_detected
    calls = []

    def both(self, lf, cent, dets):
        got = real(self, lf, cent, dets)
        calls.append((got, real(self, lf, cent.astype(np.float64), dets)))
        return got

    monkeypatch.setattr(PalletDetector, "_share_on_detected", both)
    det = PalletDetector()
    for f in frames:
        det.detect(f.depth)
    assert len(calls) >= 5
    assert all(type(a) is float and a == b for a, b in calls)
    assert max(a for a, _ in calls) >= det_mod._ON_DETECTED_SHARE  # planes on a pallet


@pytest.mark.parametrize("n", [1, 2, 7, 300, 3000])
def test_floor_inlier_rms_as_numpy_computes_it(n):
    rng = np.random.default_rng(n)
    pts = rng.normal(size=(n, 3)) * [2.0, 0.5, 3.0] + [0.0, 0.4, 2.0]
    normal = np.array([0.01, -0.999, 0.04])
    normal /= np.linalg.norm(normal)
    offset = 0.41
    mask = rng.random(n) < 0.7
    mask[0] = True
    count, rms = _k.inlier_rms(pts, normal, offset, mask)
    res = (pts @ normal)[mask] + offset
    assert count == len(res)
    assert rms == float(np.sqrt(np.mean(res**2)))  # bit for bit
    assert _k.inlier_rms(pts, normal, offset, np.zeros(n, bool)) == (0, 0.0)


def test_point_from_level_as_numpy_computes_it():
    from palletpose.core.band import LevelFrame

    rng = np.random.default_rng(7)
    for _ in range(200):
        up = rng.normal(size=3) * 0.05 + [0.0, -1.0, 0.0]
        up /= np.linalg.norm(up)
        fwd = np.array([0.0, 0.0, 1.0]) - up * up[2]
        fwd /= np.linalg.norm(fwd)
        lf = LevelFrame(fwd, np.cross(up, fwd), up, float(rng.uniform(0.2, 2.0)))
        for q in (rng.normal(size=3), rng.normal(size=3).astype(np.float32)):
            want = lf.from_level(np.asarray(q)[None])[0]
            assert lf.point_from_level(q) == (float(want[0]), float(want[1]), float(want[2]))


def _cluster_gates_numpy(vox, config):
    # The Python loop cluster_verdicts replaced, on cluster_cells' groups.
    from palletpose.core.clustering import Cluster
    from palletpose.types import Rejection

    order, bounds, extents = _k.cluster_cells(
        np.ascontiguousarray(vox.centroid[:, :2]), float(config.tolerance_m)
    )
    clusters, rejected = [], []
    for k in np.flatnonzero(np.diff(bounds) >= config.min_voxels).tolist():
        members = order[bounds[k] : bounds[k + 1]]
        centre = tuple(float(x) for x in vox.centroid[members].mean(axis=0))
        if len(members) > config.max_voxels:
            rejected.append(
                Rejection("cluster", "too many voxels", len(members), config.max_voxels, k, centre)
            )
        elif float(extents[k]) < config.min_extent_m:
            rejected.append(
                Rejection(
                    "cluster",
                    "narrower than a pallet face",
                    float(extents[k]),
                    config.min_extent_m,
                    k,
                    centre,
                )
            )
        else:
            clusters.append(Cluster(k, members))
    return clusters, rejected


@pytest.mark.parametrize("max_voxels", [20000, 40])
def test_cluster_gates_as_numpy_computes_them(frames, monkeypatch, max_voxels):
    from palletpose.config import DetectorConfig

    real = det_mod.cluster_voxels
    seen = []

    def both(vox, config):
        got = real(vox, config)
        seen.append((got, _cluster_gates_numpy(vox, config)))
        return got

    monkeypatch.setattr(det_mod, "cluster_voxels", both)
    cfg = DetectorConfig()
    cfg.cluster.max_voxels = max_voxels  # 40: the "too many voxels" gate taken too
    det = PalletDetector(cfg)
    for f in frames[:6]:
        det.detect(f.depth)
    reasons = set()
    for (cl, rej), (cl2, rej2) in seen:
        assert [(c.index, c.voxels.tolist()) for c in cl] == [
            (c.index, c.voxels.tolist()) for c in cl2
        ]
        assert rej == rej2
        reasons |= {r.reason for r in rej}
    assert "narrower than a pallet face" in reasons
    assert ("too many voxels" in reasons) == (max_voxels == 40)


@pytest.mark.parametrize("n", [1, 2, 13, 200])
def test_plane_members_as_numpy_computes_them(n):
    rng = np.random.default_rng(n)
    cent = rng.normal(size=(500, 3)).astype(np.float32)
    refs = rng.normal(size=500).astype(np.float32) * np.float32(0.01)
    idx_keep = np.sort(rng.choice(500, 400, replace=False))
    inliers = np.sort(rng.choice(400, n, replace=False))
    members, plane_cent, ref = _k.plane_members(cent, refs, idx_keep, inliers)
    assert np.array_equal(members, idx_keep[inliers])
    assert plane_cent.dtype == np.float32 and np.array_equal(plane_cent, cent[idx_keep[inliers]])
    assert float(ref) == float(np.median(refs[idx_keep[inliers]]))


def test_pose_refit_as_numpy_computes_it(frames, monkeypatch):
    """The compiled refit on the template's columns (branch-free selection passes) takes the
    samples the numpy path takes, and fits the same plane, on every refit of the detector."""
    import palletpose.core.pose as pose_mod

    real = det_mod.refit_plane
    calls = []

    def both(ev, face, tmpl, s_center, t_solid, vp, h_lo, config, min_sigma=1e-4):
        got = real(ev, face, tmpl, s_center, t_solid, vp, h_lo, config, min_sigma)
        monkeypatch.setattr(_k, "HAVE_NUMBA", False)
        try:
            want = pose_mod.refit_plane(
                ev, face, tmpl, s_center, t_solid, vp, h_lo, config, min_sigma
            )
        finally:
            monkeypatch.setattr(_k, "HAVE_NUMBA", True)
        calls.append((got, want))
        return got

    monkeypatch.setattr(det_mod, "refit_plane", both)
    monkeypatch.setattr(det_mod, "_pose_compiled", lambda *a: None)  # the steps one by one
    det = PalletDetector()
    for f in frames:
        det.detect(f.depth)
    assert len(calls) >= 10
    for got, want in calls:
        assert (got is None) == (want is None)
        if got is None:
            continue
        assert got.samples == want.samples
        assert np.allclose(got.face.normal, want.face.normal, rtol=0, atol=1e-12)
        assert abs(got.face.offset - want.face.offset) < 1e-12
        assert abs(got.sigma_m - want.sigma_m) < 1e-12


@pytest.mark.parametrize("tight", [False, True])
def test_pose_in_one_call_as_the_steps_one_by_one(frames, monkeypatch, tight):
    """The pose's compiled steps in one call give the detections (pose, width, every
    diagnostic) and the rejections of the steps one by one; ``tight`` gates (width, column
    support, pocket opening, refit yaw) reject at each of the pose's checks."""
    from palletpose.config import DetectorConfig

    cfg = DetectorConfig()
    if tight:
        cfg = DetectorConfig.model_validate(
            {
                "width_gate": {"tolerance_m": 0.004},
                "pose": {
                    "min_column_support": 0.93,
                    "min_pocket_opening": 0.9,
                    "max_yaw_disagreement_deg": 0.4,
                },
            }
        )
    calls = []
    real = det_mod._pose_compiled

    def spy(*a):
        got = real(*a)
        calls.append(got is not None)
        return got

    monkeypatch.setattr(det_mod, "_pose_compiled", spy)
    fused = [PalletDetector(cfg).detect(f.depth) for f in frames]
    monkeypatch.setattr(det_mod, "_pose_compiled", lambda *a: None)
    steps = [PalletDetector(cfg).detect(f.depth) for f in frames]
    assert len(calls) >= 8 and all(calls)

    def record(r):
        dets = [
            (d.pallet_type, d.face, d.score, d.T_camera_pallet.tobytes(), d.pockets.tobytes(),
             d.yaw_deg, d.face_width_m, repr(d.diagnostics))
            for d in r.detections
        ]  # fmt: skip
        return dets, [(x.stage, x.reason, x.value, x.threshold) for x in r.rejected]

    assert [record(r) for r in fused] == [record(r) for r in steps]
    stages = {(x.stage, x.reason.split(" (")[0]) for r in fused for x in r.rejected}
    pose_checks = {x for x in stages if x[0] in ("pose", "width_gate")}
    assert len(pose_checks) >= (3 if tight else 0), pose_checks


def test_face_evidence_as_the_steps_one_by_one(frames, monkeypatch):
    """The fused evidence call gives what the gather, the polish, the recrossing, the grid
    and its widest opening give called one by one, on every face the detector examines."""
    real = det_mod._face_evidence_compiled
    calls = []

    def both(cache, face, vp_level, s_lo, s_hi, stride, cfg, polish):
        got = real(cache, face, vp_level, s_lo, s_hi, stride, cfg, polish)
        assert got is not None  # d435 frames: always the fused call
        tc = cfg.template
        ev = det_mod.gather_evidence(
            cache, face, vp_level, s_lo, s_hi, det_mod._GRID_H_MAX, stride, cfg.face
        )
        t_model, t_med = ev.thresholds
        want_face, sigma = det_mod.polish_plane(
            ev, face, t_model, vp_level, polish[0], polish[4], polish[2:4], t_med
        )
        ev = ev.recross(vp_level, want_face)
        grid = det_mod.classified_grid(
            ev, sigma, tc.missing_through_weight, s_lo, s_hi, det_mod._GRID_H_MAX, tc.cell_m
        )
        g_ev, g_face, g_sigma, g_grid, g_open = got
        fields = ("s", "h", "dist", "rng", "level", "missing")
        calls.append(
            all(_same(getattr(g_ev, k), getattr(ev, k)) for k in fields)
            and all(
                _same(np.asarray(getattr(g_face, k)), np.asarray(getattr(want_face, k)))
                for k in ("normal", "offset", "origin_ab", "reference")
            )
            and g_sigma == sigma
            and all(
                _same(getattr(g_grid, k), getattr(grid, k))
                for k in ("solid", "through", "behind_sum", "behind_weight")
            )
            and (g_grid.s0, g_grid.cell) == (grid.s0, grid.cell)
            and g_open == det_mod._widest_opening(grid)
        )
        return got

    monkeypatch.setattr(det_mod, "_face_evidence_compiled", both)
    det = PalletDetector()
    found = sum(len(det.detect(f.depth).detections) for f in frames)
    assert found >= 10 and len(calls) >= 30
    assert all(calls), f"{calls.count(False)} of {len(calls)} faces differ"


def test_face_evidence_steps_in_where_it_cannot_fuse(frames, monkeypatch):
    """Without the fused call (a distorted camera, a cloud take that path) the detector gives
    the same detections and rejections."""
    det = PalletDetector()
    fused = [det.detect(f.depth) for f in frames[:6]]
    monkeypatch.setattr(det_mod, "_face_evidence_compiled", lambda *a: None)
    stepwise = [det.detect(f.depth) for f in frames[:6]]
    for a, b in zip(fused, stepwise, strict=True):
        assert [d.T_camera_pallet.tolist() for d in a.detections] == [
            d.T_camera_pallet.tolist() for d in b.detections
        ]
        assert [(r.stage, r.reason, r.value) for r in a.rejected] == [
            (r.stage, r.reason, r.value) for r in b.rejected
        ]


def test_numpy_arange_gives_numpys_values():
    rng = np.random.default_rng(4)
    for _ in range(3000):
        t = float(rng.uniform(0.001, 0.2)) * float(rng.choice([1.0, 10.0, 1e-3]))
        step = max(0.002, t / 8.0) if rng.random() < 0.7 else float(rng.uniform(1e-4, 0.5))
        for start, stop in ((-t, t + step), (float(rng.normal()), float(rng.normal()) * 3)):
            want = np.arange(start, stop, step)
            got = _k.numpy_arange(start, stop, step)
            assert got.dtype == want.dtype and np.array_equal(got, want), (start, stop, step)


def test_polish_face_ranges_as_polish_face_with_the_thresholds():
    """Thresholds taken from the ranges inside the polish give what the kept ones give."""
    rng = np.random.default_rng(12)
    fc = (0.01, 0.004, 0.05)
    statuses = []
    for trial in range(60):
        n = int(rng.integers(0, 3000))
        # A face 2-4 m out along b, with samples behind it through pockets and no returns.
        ab = np.c_[rng.uniform(-0.6, 0.6, n), rng.uniform(2.0, 4.0) + rng.normal(0, 0.004, n)]
        behind = rng.random(n) < 0.3
        ab[behind, 1] += rng.uniform(0.05, 0.8, behind.sum())
        level = np.asfortranarray(np.c_[ab, rng.uniform(0, 0.2, n)].astype(np.float32))
        missing = rng.random(n) < 0.05
        r = np.hypot(level[:, 0], level[:, 1]).astype(np.float32)
        s = level[:, 0].copy()
        h = level[:, 2].copy()
        dist = (level[:, 1] * np.float32(-1.0) + np.float32(3.0)).astype(np.float32)
        t, t_med = _k.face_thresholds(r, missing, *fc)
        bin_w = max(0.002, t_med / 8.0)
        edges = _k.numpy_arange(-t_med, t_med + bin_w, bin_w)
        common = (0.025, 0.12, -0.55, 0.55, np.zeros(3), np.array([0.0, -1.0]), 3.0)
        vp, fn, foff = common[4], common[5], common[6]
        tail = (np.array([0.0, 3.0]), 0.0, 0.002, float(np.cos(np.radians(10))))
        want = _k.polish_face(s, h, dist, level, missing, t, float(t_med), edges,
                              *common[:4], vp, fn, foff, *tail)  # fmt: skip
        got = _k.polish_face_ranges(s, h, dist, level, missing, r, fc, float(t_med), edges,
                                    *common[:4], vp, fn, foff, *tail)  # fmt: skip
        assert all(_same(np.asarray(a), np.asarray(b)) for a, b in zip(got, want, strict=True)), (
            trial
        )
        statuses.append(int(got[0]))
    assert statuses.count(2) >= 10  # faces polished all the way (EM rounds run): 15 of 60


def test_face_voxels_each_as_each_cluster_alone(frames, monkeypatch):
    """The batched outlier call gives each cluster's voxels as the per-cluster call does, and
    its packed face voxels are their concatenation."""
    real = det_mod._face_voxels_each
    calls = []

    def both(vox, clusters, cfg, vp):
        sets, packed, voxels = real(vox, clusters, cfg, vp)
        want = [det_mod._face_voxels(vox, cl, cfg, vp) for cl in clusters]
        ok = len(sets) == len(want) and all(
            all(_same(a, b) for a, b in zip(got, w[:3], strict=True))
            for got, w in zip(sets, want, strict=True)
        )
        if clusters:
            face, rng, kb = packed
            ok &= _same(face, np.concatenate([w[3] for w in want]))
            ok &= _same(rng, np.concatenate([w[4] for w in want]))
            ok &= kb.tolist() == np.cumsum([0] + [len(w[3]) for w in want]).tolist()
            cent, refs, bounds, idx, kb2 = voxels
            ok &= _same(cent, np.concatenate([w[0] for w in want]))
            ok &= _same(refs, np.concatenate([w[1] for w in want]))
            ok &= _same(idx, np.concatenate([w[2] for w in want])) and _same(kb2, kb)
            ok &= bounds.tolist() == np.cumsum([0] + [len(w[0]) for w in want]).tolist()
        calls.append((ok, len(clusters)))
        return sets, packed, voxels

    monkeypatch.setattr(det_mod, "_face_voxels_each", both)
    det = PalletDetector()
    for f in frames:
        det.detect(f.depth)
    assert sum(n for _, n in calls) >= 30 and all(ok for ok, _ in calls)


def _staged_floor(prep, cfg):
    # The fit's steps as separate calls: the draws, the fused sampling, _fit_floor (its
    # compiled steps and numpy's einsum and argsort between them), _estimate.
    from palletpose.core import floor as F

    rng = F.fresh_generator(cfg.seed, "floor")
    pts, ranged = F._sampled_and_ranged(prep, cfg, rng)
    normal, offset, mask, noise = F._fit_floor(pts, prep.up_prior, prep.viewpoint, cfg, rng, ranged)
    return F._estimate(prep, normal, offset, "fitted", pts, mask), noise


def test_image_floor_fit_in_one_call_as_its_steps(frames, monkeypatch):
    """The floor of a depth image fitted in one compiled call, drawing from the generator's
    state words, is the one its steps give with the generator: plane, inliers, rms, camera
    height, pitch, roll and noise, bit for bit (on sparse views too: every lattice pixel
    taken), and the same errors where the fit fails."""
    from dataclasses import replace as dc_replace

    from palletpose.config import FloorConfig, PointsConfig
    from palletpose.core import floor as F
    from palletpose.core.points import prepare_frame

    cfg = FloorConfig()
    calls = []
    real = _k.floor_fit_image

    def spy(*a):
        calls.append(1)
        return real(*a)

    monkeypatch.setattr(_k, "floor_fit_image", spy)
    for i, f in enumerate(frames):
        depth = f.depth.depth.copy()
        if i % 3 == 1:  # sparse: fewer valid lattice pixels than samples, all taken
            depth[np.random.default_rng(i).random(depth.shape) < 0.9] = 0
        prep = prepare_frame(dc_replace(f.depth, depth=depth), PointsConfig())
        got, got_noise = F.estimate_floor(prep, cfg)
        want, want_noise = _staged_floor(prep, cfg)
        assert np.array_equal(got.normal, want.normal), i
        assert vars(got) | {"normal": 0} == vars(want) | {"normal": 0}, i
        assert got_noise == want_noise, i
    assert len(calls) == len(frames)

    def error_of(fit, prep, c):
        with pytest.raises(F.FloorFitError) as e:
            fit(prep, c)
        return str(e.value)

    prep = prepare_frame(frames[0].depth, PointsConfig())
    # The best plane's inliers too few; no near-horizontal plane among the hypotheses (a
    # 1e-4-degree tilt gate); too few samples.
    for c in (FloorConfig(min_inliers=2999), FloorConfig(max_tilt_deg=1e-4)):
        msg = error_of(F.estimate_floor, prep, c)
        assert msg == error_of(_staged_floor, prep, c)
        assert msg.startswith(("best floor plane has", "no near-horizontal plane"))
    empty = frames[0].depth.depth.copy()
    empty[:] = 0
    empty[-1, ::100] = 2.0
    prep = prepare_frame(dc_replace(frames[0].depth, depth=empty), PointsConfig())
    msg = error_of(F.estimate_floor, prep, cfg)
    assert msg == error_of(_staged_floor, prep, cfg) and msg.startswith("only 0 points")


def test_floor_samples_as_the_sample_and_its_range_order(frames):
    """The fused floor sampling gives the samples, ranges, thresholds and range order the
    draw and ``_ranged`` give, leaves the generator where they do, and gives no order below
    ``min_inliers`` samples (a sparse frame draws all its lattice pixels)."""
    from dataclasses import replace as dc_replace

    from palletpose.config import FloorConfig, PointsConfig
    from palletpose.core import floor as F
    from palletpose.core.points import prepare_frame

    cfg = FloorConfig()
    seen = {"all": 0, "drawn": 0, "none": 0}
    # A draw smaller than min_inliers: no order, and the drawn samples (not all the pixels).
    small = FloorConfig(sample_points=150, min_inliers=200)
    prep = prepare_frame(frames[0].depth, PointsConfig())
    pts, ranged = F._sampled_and_ranged(prep, small, np.random.default_rng(3))
    assert ranged is None and len(pts) == 150
    assert _same(pts, F._sample_floor_points(prep, small, np.random.default_rng(3)))
    for i, f in enumerate(frames):
        depth = f.depth.depth.copy()
        if i % 3 == 1:  # sparse: fewer valid lattice pixels than samples
            depth[np.random.default_rng(i).random(depth.shape) < 0.93] = 0
        if i % 3 == 2 and i > 6:  # almost nothing: below min_inliers
            depth[:] = 0
            depth[-1, ::40] = 2.0
        prep = prepare_frame(dc_replace(f.depth, depth=depth), PointsConfig())
        g1, g2 = np.random.default_rng(i), np.random.default_rng(i)
        pts, ranged = F._sampled_and_ranged(prep, cfg, g1)
        want_pts = F._sample_floor_points(prep, cfg, g2)
        assert _same(pts, want_pts)
        if len(want_pts) < cfg.min_inliers:
            assert ranged is None
            seen["none"] += 1
        else:
            want = F._ranged(want_pts, prep.viewpoint, cfg)
            got_all, want_all = ranged[0] + ranged[1], want[0] + want[1]
            assert all(_same(a, b) for a, b in zip(got_all, want_all, strict=True))
            seen["drawn" if len(want_pts) == cfg.sample_points else "all"] += 1
        assert g1.integers(0, 1 << 30, 8).tolist() == g2.integers(0, 1 << 30, 8).tolist()
    assert min(seen.values()) >= 1, seen


def test_level_frame_at_as_numpy_computes_it():
    """The level axes and the viewpoint in level coordinates, compiled, are numpy's bit for
    bit (signed zeros included), on views looking straight down the floor normal too (both
    of ``level_frame``'s fallback axes)."""
    from palletpose.core.band import level_frame, level_frame_at
    from palletpose.types import FloorEstimate

    rng = np.random.default_rng(0)
    for i in range(3000):
        n = rng.normal(size=3) * rng.uniform(0.1, 10)
        if i % 5 == 0:
            n = np.array([0.01, -1.0, 0.02]) + rng.normal(size=3) * 0.01
        forward = rng.normal(size=3) if i % 7 else np.array([0.0, 0.0, 1.0])
        if i % 11 == 0:
            forward = n * rng.uniform(0.5, 2)  # along the normal: the first fallback
        if i % 13 == 0:  # along x: the second one
            n = np.array([1.0, 0.0, 0.0]) * rng.uniform(0.5, 2)
            forward = n.copy()
        vp = rng.normal(size=3) if i % 2 else np.zeros(3)
        fl = FloorEstimate(n, float(rng.normal()), "fitted", 0, 0.0, 0.0, 0.0, 0.0)
        got, got_vp = level_frame_at(fl, forward, vp)
        want = level_frame(fl, forward)
        for a in ("e_a", "e_b", "e_h"):
            assert getattr(got, a).tobytes() == getattr(want, a).tobytes(), (i, a)
        assert got.offset == want.offset
        assert got_vp.tobytes() == want.to_level(vp[None, :])[0].tobytes(), i


def test_tracked_and_mounted_floor_samples_in_one_call_as_drawn(frames):
    """The samples a tracked floor and a mount's noise take (one compiled call drawing from
    the generator's words) are those ``_sampled_and_ranged`` draws with the generator, and
    the count below ``min_inliers`` the same (sparse and almost empty views)."""
    from dataclasses import replace as dc_replace

    from palletpose.config import FloorConfig, PointsConfig
    from palletpose.core import floor as F
    from palletpose.core.points import prepare_frame

    seen = {"ranged": 0, "too few": 0}
    for i, f in enumerate(frames):
        depth = f.depth.depth.copy()
        if i % 3 == 1:
            depth[np.random.default_rng(i).random(depth.shape) < 0.93] = 0
        if i % 4 == 2:
            depth[:] = 0
            depth[-1, ::50] = 2.0
        prep = prepare_frame(dc_replace(f.depth, depth=depth), PointsConfig())
        for cfg in (FloorConfig(), FloorConfig(min_inliers=500)):
            n, got = F._samples_ranged(prep, cfg)
            pts, want = F._sampled_and_ranged(prep, cfg, F.fresh_generator(cfg.seed, "floor"))
            assert n == len(pts) and (got is None) == (want is None)
            if want is not None:
                pairs = zip(got[0] + got[1], want[0] + want[1], strict=True)
                assert all(_same(a, b) for a, b in pairs)
            seen["too few" if want is None else "ranged"] += 1
    assert min(seen.values()) >= 2, seen


def test_plane_sets_as_each_plane(frames, monkeypatch):
    """Every plane's voxels, reference and span from the one call over all planes are those
    of ``plane_members`` and ``_plane_span`` on that plane alone, bit for bit."""
    real = det_mod._plane_sets
    checked = []

    def both(voxels, planes):
        got = real(voxels, planes)
        if got is None:
            return got
        pc_all, refs_q, spans_q, fb_q = got
        cent, refs, bounds, idx, kb = voxels
        normals, offsets, flat, fb, n_planes = planes
        q = 0
        for c, n in enumerate(n_planes.tolist()):
            ce, re = cent[bounds[c] : bounds[c + 1]], refs[bounds[c] : bounds[c + 1]]
            ik = idx[kb[c] : kb[c + 1]]
            for _ in range(n):
                inl = flat[fb[q] : fb[q + 1]]
                _, pc, ref = _k.plane_members(ce, re, ik, inl)
                plane = det_mod.FacePlane(normals[q].copy(), float(offsets[q]), inl, 0.0)
                origin, *rest = det_mod._plane_span(plane, pc, float(ref))
                ok = _same(pc_all[fb_q[q] : fb_q[q + 1]], pc) and refs_q[q] == float(ref)
                ok &= spans_q[q] == [*origin.tolist(), *rest]
                checked.append(ok)
                q += 1
        return got

    monkeypatch.setattr(det_mod, "_plane_sets", both)
    det = PalletDetector()
    for f in frames:
        det.detect(f.depth)
    assert len(checked) >= 50 and all(checked)


def _random_level_frame(rng) -> det_mod.LevelFrame:
    up = rng.normal(size=3)
    up /= np.linalg.norm(up)
    f = rng.normal(size=3)
    f -= up * (f @ up)
    f /= np.linalg.norm(f)
    return det_mod.LevelFrame(f, np.cross(up, f), up, float(rng.normal()))


def test_rejection_centres_and_lateral_as_numpy_computes_them():
    """A rejection's centre (a face point, or a candidate's voxel mean, in the input frame)
    and a detection's lateral coordinate on a face (``lf_s``) from one compiled call each
    are the numpy steps' values, bit for bit, on random frames, faces and voxel sets."""
    from palletpose.core.template import FaceFrame

    rng = np.random.default_rng(7)
    for trial in range(2000):
        lf = _random_level_frame(rng)
        n = rng.normal(size=2)
        n /= np.linalg.norm(n)
        face = FaceFrame(n, float(rng.normal()), rng.normal(size=2) * 3, float(rng.normal() / 10))
        s = float(rng.normal())
        assert det_mod._Centre.of_face(lf, face, s, 0.07)() == lf.point_from_level(
            face.point(s, 0.07)
        ), trial
        cent = (rng.normal(size=(int(rng.integers(1, 300)), 3)) * 2).astype(np.float32)
        assert det_mod._Centre.of_voxels(lf, cent)() == lf.point_from_level(
            det_mod._voxel_mean(cent)
        ), trial
        p = rng.normal(size=3) * 4
        c = lf.to_level(p[None])[0]
        want = float(face.lateral @ (c[:2] - face.origin_ab))
        det = type("D", (), {"face_center": p})()
        assert det_mod.lf_s(det, face, lf) == want, trial


def test_floor_description_as_numpy_computes_it():
    """The floor's unit normal, pitch and roll are those of np.linalg.norm and one numpy
    arctan2 a value, bit for bit; a float32 normal takes numpy's own path."""
    from palletpose.core.floor import _describe

    rng = np.random.default_rng(3)
    for trial in range(3000):
        normal = rng.normal(size=3) * rng.uniform(0.5, 2.0)
        fl = _describe(normal, 0.7, "fitted", 10, 0.01)
        n = normal / np.linalg.norm(normal)
        n0, n1, n2 = (float(x) for x in n)
        assert np.array_equal(fl.normal, n), trial
        assert fl.pitch_deg == float(np.degrees(np.arctan2(-n2 + 0.0, -n1 + 0.0))), trial
        assert fl.roll_deg == float(np.degrees(np.arctan2(n0 + 0.0, -n1 + 0.0))), trial
    fl32 = _describe(np.array([0.0, -2.0, 0.0], dtype=np.float32), 0.5, "fitted", 1, 0.0)
    assert fl32.normal.tolist() == [0.0, -1.0, 0.0] and fl32.pitch_deg == 0.0
