"""Unit tests of the pipeline stages on synthetic inputs with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import Case, render_case

from palletpose import DepthFrame, PalletDetector
from palletpose.catalogue import get_pallet_type
from palletpose.config import (
    BandConfig,
    ClusterConfig,
    FaceConfig,
    FloorConfig,
    OutlierConfig,
    PointsConfig,
    TemplateConfig,
)
from palletpose.core.band import BandPoints, band_points, level_frame, voxelize
from palletpose.core.clustering import cluster_voxels
from palletpose.core.face_plane import fit_face_planes, fit_line_lsq
from palletpose.core.floor import (
    FloorFitError,
    FloorNoise,
    estimate_floor,
    fit_floor_ransac,
    noise_about_plane,
)
from palletpose.core.outliers import statistical_outlier_mask
from palletpose.core.points import prepare_frame
from palletpose.core.pose import fit_lateral_offset
from palletpose.core.template import (
    Evidence,
    EvidenceGrid,
    _grid_integrals,
    _scores,
    classify,
    generic_template,
    kernel_of,
    match_templates,
    template_maps,
)
from palletpose.types import FloorEstimate


# ----------------------------------------------------------------------------- floor
@pytest.mark.parametrize(("cam_h", "pitch"), [(0.15, 0.0), (0.5, 10.0), (1.2, 25.0), (0.8, -5.0)])
def test_fitted_floor_matches_the_true_floor(cam_h, pitch):
    frame = render_case(Case("epal", "short", 2.0, 0.0, 10.0, cam_h, pitch), noise="default")
    prep = prepare_frame(frame.to_depth_frame(mount=False), PointsConfig())
    floor, noise = estimate_floor(prep, FloorConfig())
    n_true = frame.T_world_camera[2, :3]
    assert np.degrees(np.arccos(min(1.0, floor.normal @ n_true))) < 0.3
    assert floor.camera_height_m == pytest.approx(cam_h, abs=0.005)
    assert floor.pitch_deg == pytest.approx(pitch, abs=0.3)
    assert floor.source == "fitted" and noise.sigma(2.0) > 0


def test_floor_from_the_mount_is_exact():
    frame = render_case(Case("epal", "short", 2.0, 0.0, 0.0, 0.7, 12.0))
    prep = prepare_frame(frame.to_depth_frame(mount=True), PointsConfig())
    floor, _ = estimate_floor(prep, FloorConfig())
    assert floor.source == "mount"
    assert np.allclose(floor.normal, frame.T_world_camera[2, :3])
    assert floor.offset == pytest.approx(0.7)


@pytest.mark.parametrize("numba", [True, False])
def test_a_mounted_floor_measures_its_noise_as_a_fitted_one(numba, monkeypatch):
    """The mount gives the plane, not the noise: a mounted camera's floor speckle is measured
    about the mount's plane (the band's lower edge then clears it, as for a fitted floor)."""
    from palletpose.core import _kernels

    if numba and not _kernels.HAVE_NUMBA:
        pytest.skip("numba is not installed (extra 'fast')")
    monkeypatch.setattr(_kernels, "HAVE_NUMBA", numba)
    frame = render_case(Case("epal", "short", 2.0, 0.0, 10.0, 0.7, 12.0), noise="default")
    mounted = prepare_frame(frame.to_depth_frame(mount=True), PointsConfig())
    fitted = prepare_frame(frame.to_depth_frame(mount=False), PointsConfig())
    floor_m, noise_m = estimate_floor(mounted, FloorConfig())
    _, noise_f = estimate_floor(fitted, FloorConfig())
    assert floor_m.source == "mount" and floor_m.inliers > 1000
    assert 0 < floor_m.rms_m < 0.02
    for z in (1.0, 2.0, 3.0):
        assert noise_m.sigma(z) == pytest.approx(noise_f.sigma(z), rel=0.2), z
    # No floor in view (the samples are all far above it): no noise, and no failure.
    away = floor_m.offset + 5.0
    none, count, rms = noise_about_plane(mounted, FloorConfig(), floor_m.normal, away)
    assert (none.c0, none.c2, count, rms) == (0.0, 0.0, 0, 0.0)


def test_a_mounted_camera_detects_what_a_fitted_one_does():
    frame = render_case(Case("epal", "short", 2.5, 0.2, 15.0, 0.7, 10.0), noise="default")
    det = PalletDetector()
    got = det.detect(frame.to_depth_frame(mount=True))
    assert got.floor is not None and got.floor.source == "mount"
    assert len(got.detections) == 1
    d = got.detections[0]
    gt = frame.gt[0]
    assert np.linalg.norm(d.face_center - np.asarray(gt["face_center"])) < 0.02


def test_floor_prefers_the_floor_over_a_deck_seen_from_above():
    rng = np.random.default_rng(0)
    # Floor 1 m below a level camera (y down) and a bigger, denser deck 15 cm above it.
    floor = np.c_[rng.uniform(-1, 1, 1200), np.full(1200, 1.0), rng.uniform(1, 3, 1200)]
    deck = np.c_[rng.uniform(-0.5, 0.5, 1500), np.full(1500, 0.85), rng.uniform(1.2, 2.0, 1500)]
    pts = np.vstack([floor, deck])
    n, off, _ = fit_floor_ransac(pts, np.array([0, -1.0, 0]), np.zeros(3), FloorConfig(), rng)
    assert np.allclose(n, (0, -1, 0), atol=1e-6) and off == pytest.approx(1.0, abs=1e-6)


def test_no_floor_raises_a_clear_error():
    rng = np.random.default_rng(0)
    wall = np.c_[rng.uniform(-1, 1, 500), rng.uniform(-1, 1, 500), np.full(500, 2.0)]
    with pytest.raises(FloorFitError, match="no near-horizontal plane"):
        fit_floor_ransac(wall, np.array([0, -1.0, 0]), np.zeros(3), FloorConfig(), rng)


def test_detector_reports_a_missing_floor_instead_of_raising():
    from palletpose import CameraIntrinsics, PalletDetector

    intr = CameraIntrinsics(80, 60, 60.0, 60.0, 39.5, 29.5)
    wall = np.full((60, 80), 2.0, dtype=np.float32)  # a wall filling the view, no floor
    res = PalletDetector().detect(DepthFrame(wall, intr))
    assert res.detections == [] and res.floor is None
    assert res.rejected[0].stage == "floor"


# ----------------------------------------------------------------------------- band / voxels
def _flat_floor(cam_h: float = 1.0) -> FloorEstimate:
    return FloorEstimate(normal=np.array([0.0, -1.0, 0.0]), offset=cam_h, source="given")


def test_band_keeps_the_height_range_above_each_reference():
    # Points of a level camera (y down), 1 m above the floor, at heights 0 … 2 m.
    h = np.arange(0.005, 2.0, 0.01)  # off the band edges, so float32 rounding cannot matter
    pts = np.c_[np.zeros_like(h), 1.0 - h, np.full_like(h, 2.0)].astype(np.float32)
    from palletpose import PointCloudFrame

    prep = prepare_frame(PointCloudFrame(pts), PointsConfig())
    fl = _flat_floor()
    lf = level_frame(fl, prep.forward)
    cfg = BandConfig(min_m=0.01, max_m=0.2, reference_heights_m=[0.0, 1.2], noise_margin_sigma=0)
    band = band_points(prep, fl, FloorNoise(0, 0), lf, PointsConfig(), cfg)
    kept = np.sort(band.level[:, 2])
    expect = h[((h >= 0.01) & (h <= 0.2)) | ((h >= 1.21) & (h <= 1.4))]
    assert np.allclose(kept, expect, atol=1e-6)
    assert np.allclose(np.unique(band.reference), [0.0, 1.2])


def test_band_lower_edge_rises_with_floor_noise():
    from palletpose import PointCloudFrame

    h = np.linspace(0.0, 0.2, 201)
    pts = np.c_[np.zeros_like(h), 1.0 - h, np.full_like(h, 4.0)].astype(np.float32)
    prep = prepare_frame(PointCloudFrame(pts), PointsConfig())
    fl = _flat_floor()
    band = band_points(
        prep,
        fl,
        FloorNoise(0.0, 0.002),
        level_frame(fl, prep.forward),
        PointsConfig(),
        BandConfig(),
    )
    # sigma = 0.002 * range² with range = |(0, 1 - h, 4)|: three sigmas ≈ 10 cm at 4 m.
    edge = 3 * 0.002 * (16.0 + (1.0 - h) ** 2)
    assert band.level[:, 2].min() == pytest.approx(h[h >= edge].min(), abs=1e-6)


def test_voxel_centroids_and_counts():
    q = np.array([[0.001, 0.001, 0.001], [0.009, 0.003, 0.002], [0.05, 0.0, 0.0]], np.float32)
    band = BandPoints(q, np.ones(3, np.float32), None, None, np.zeros(3, np.float32))
    vox = voxelize(band, ClusterConfig(voxel_m=0.02))
    assert sorted(vox.count.tolist()) == [1, 2]
    i = int(np.argmax(vox.count))
    assert np.allclose(vox.centroid[i], [0.005, 0.002, 0.0015], atol=1e-7)
    assert vox.point_voxel[0] == vox.point_voxel[1] != vox.point_voxel[2]


def test_clusters_split_at_gaps_wider_than_the_tolerance():
    def blob(x0):
        xs = x0 + 0.02 * np.arange(30)
        return np.c_[xs, np.zeros_like(xs), np.full_like(xs, 0.05)]

    q = np.vstack([blob(0.0), blob(0.6 + 0.03), blob(2.0)]).astype(np.float32)
    band = BandPoints(q, np.ones(len(q), np.float32), None, None, np.zeros(len(q), np.float32))
    vox = voxelize(band, ClusterConfig())
    clusters, _ = cluster_voxels(vox, ClusterConfig(min_voxels=3))
    sizes = sorted(len(c.voxels) for c in clusters)
    assert len(clusters) == 2 and sizes[0] == 30 and sizes[1] == 60


def test_small_and_narrow_clusters_are_dropped_with_a_reason():
    q = np.c_[np.arange(0, 0.1, 0.02), np.zeros(5), np.zeros(5)].astype(np.float32)
    band = BandPoints(q, np.ones(5, np.float32), None, None, np.zeros(5, np.float32))
    clusters, rej = cluster_voxels(voxelize(band, ClusterConfig()), ClusterConfig(min_voxels=3))
    assert clusters == [] and rej[0].stage == "cluster" and "narrower" in rej[0].reason


# ----------------------------------------------------------------------------- outliers
def test_statistical_outlier_removal_drops_isolated_points():
    rng = np.random.default_rng(1)
    surface = np.c_[rng.uniform(0, 1, 400), rng.uniform(0, 0.2, 400), np.zeros(400)]
    strays = np.array([[0.5, 0.1, 0.5], [2.0, 2.0, 2.0]])
    keep = statistical_outlier_mask(np.vstack([surface, strays]), OutlierConfig())
    assert not keep[-1] and not keep[-2]
    assert keep[:400].mean() > 0.97


# ----------------------------------------------------------------------------- face RANSAC
def test_face_ransac_finds_the_plane_facing_the_sensor():
    rng = np.random.default_rng(2)
    yaw = np.radians(20)
    u = np.array([np.sin(yaw), -np.cos(yaw)])  # along the face
    n = np.array([-np.cos(yaw), -np.sin(yaw)])  # towards the sensor at the origin
    c = np.array([2.0, 0.3])
    s = rng.uniform(-0.4, 0.4, 300)
    face = c + np.outer(s, u)
    clutter = np.c_[rng.uniform(1, 3, 60), rng.uniform(-1, 1, 60)]
    ab = np.vstack([face, clutter])
    level = np.c_[ab, np.full(len(ab), 0.05)]
    planes, _ = fit_face_planes(level, np.linalg.norm(ab, axis=1), np.zeros(2), FaceConfig(), rng)
    assert planes, "no plane found"
    p = planes[0]
    assert abs(p.normal @ n) == pytest.approx(1.0, abs=1e-4) and p.normal @ n > 0
    assert abs(p.normal @ c + p.offset) < 1e-3


def test_face_ransac_gate_rejects_a_face_turned_away():
    rng = np.random.default_rng(3)
    yaw = np.radians(70)  # beyond the 45° gate
    u = np.array([np.sin(yaw), -np.cos(yaw)])
    ab = np.array([2.0, 0.0]) + np.outer(rng.uniform(-0.4, 0.4, 200), u)
    level = np.c_[ab, np.full(len(ab), 0.05)]
    planes, notes = fit_face_planes(
        level, np.linalg.norm(ab, axis=1), np.zeros(2), FaceConfig(), rng
    )
    assert planes == [] and "angle gate" in notes[0][0] and notes[0][2] == 45.0


def test_line_fit_is_total_least_squares():
    pts = np.array([[0.0, 1.0], [1.0, 1.0], [2.0, 1.0], [3.0, 1.0]])
    n, off = fit_line_lsq(pts, np.array([0.0, 0.0]))
    assert np.allclose(n, (0, -1)) and off == pytest.approx(1.0)


# ----------------------------------------------------------------------------- templates
def _grid_from_template(name: str, face: str, s_center: float, cell=0.01, width=2.0):
    """An evidence grid with exact solid/through counts drawn from a template."""
    tmpl = get_pallet_type(name).faces[face]
    s_edges = np.arange(-width / 2, width / 2 + cell / 2, cell)
    h_edges = np.arange(0, 0.2 + cell / 2, cell)
    solid = tmpl.raster(s_edges - s_center, h_edges)
    solid[h_edges[1:] > tmpl.height + 1e-9] = 0.0
    return EvidenceGrid(solid * 4.0, (1.0 - solid) * 4.0, float(s_edges[0]), cell), tmpl


def test_scores_equal_a_brute_force_sum():
    grid, tmpl = _grid_from_template("epal", "short", 0.123)
    rng = np.random.default_rng(4)
    grid.solid *= rng.uniform(0, 1, grid.solid.shape)  # arbitrary evidence
    nrow = grid.solid.shape[0]
    T, w = template_maps(tmpl, grid.cell, nrow, 0.025)
    pad = T.shape[1]
    ints = _grid_integrals(grid, nrow, pad)
    ag, cov = _scores(ints, grid.solid.shape[1] + 2 * pad, kernel_of(T, w))
    K = grid.solid + grid.through
    known = np.clip(K / 0.5, 0, 1)
    occ = np.where(K > 0, grid.solid / np.where(K > 0, K, 1), 0)
    known_p = np.pad(known, ((0, 0), (pad, pad)))
    occ_p = np.pad(occ, ((0, 0), (pad, pad)))
    for k in (0, 17, pad + 40, len(ag) - 1):
        win = slice(k, k + T.shape[1])
        kn, oc = known_p[:, win], occ_p[:, win]
        num = np.sum(w * kn * (T * oc + (1 - T) * (1 - oc)))
        den = np.sum(w * kn)
        assert ag[k] == pytest.approx(num / den if den > 0 else 0.0, abs=1e-9)
        assert cov[k] == pytest.approx(den / w.sum(), abs=1e-9)


@pytest.mark.parametrize(
    ("name", "face"),
    [("epal", "short"), ("epal", "long"), ("half_800x600", "short"), ("gma_stringer", "short")],
)
def test_template_match_finds_type_and_offset(name, face):
    grid, tmpl = _grid_from_template(name, face, 0.137)
    from palletpose import PalletDetector

    templates = PalletDetector().templates
    acc, _ = match_templates(grid, templates, TemplateConfig())
    assert acc, "no match"
    best = acc[0]
    assert best.template.width == pytest.approx(tmpl.width)
    assert best.template.pockets == tmpl.pockets  # same face geometry (EPAL/ISO long coincide)
    assert best.s_center == pytest.approx(0.137, abs=0.011)


def test_slab_with_a_pallet_outline_fails_the_pocket_check():
    grid, tmpl = _grid_from_template("epal", "short", 0.0)
    inside = grid.solid + grid.through
    face_cols = np.abs(grid.s0 + (np.arange(grid.solid.shape[1]) + 0.5) * grid.cell) < 0.4
    rows = (np.arange(grid.solid.shape[0]) + 0.5) * grid.cell < 0.144
    slab = np.outer(rows, face_cols) * inside
    grid = EvidenceGrid(slab, inside - slab, grid.s0, grid.cell)
    acc, rej = match_templates(grid, [tmpl], TemplateConfig())
    assert acc == []
    assert any("pocket" in r.reason or "agreement" in r.reason for r in rej)


def test_generic_template_reads_an_unknown_block_face():
    from palletpose.catalogue import block_pallet

    odd = block_pallet(
        "odd",
        1.16,
        1.0,
        block_x=[0.15] * 3,
        block_y=[0.16, 0.25, 0.17],
        top_boards=None,
        bottom="none",
        cross_thickness=0.0,
        block_height=0.1,
    )
    face = odd.faces["long"]
    s_edges = np.arange(-1.0, 1.0 + 0.005, 0.01)
    h_edges = np.arange(0, 0.2 + 0.005, 0.01)
    solid = face.raster(s_edges - 0.05, h_edges)
    solid[h_edges[1:] > face.height + 1e-9] = 0.0
    grid = EvidenceGrid(solid * 3, (1 - solid) * 3, float(s_edges[0]), 0.01)
    found = generic_template(grid, TemplateConfig())
    assert len(found) == 1
    t, s_center = found[0]
    assert t.width == pytest.approx(1.16, abs=0.02) and s_center == pytest.approx(0.05, abs=0.01)
    assert len(t.pockets) == 2 and t.height == pytest.approx(0.12, abs=0.011)
    # A load flush on the deck: solid up to the grid's top, the deck's top unseen. The face
    # is taken as tall as the catalogue's block faces, not as the grid.
    loaded = solid.copy()
    loaded[h_edges[1:] > face.height + 1e-9] = 1.0
    grid = EvidenceGrid(loaded * 3, (1 - loaded) * 3, float(s_edges[0]), 0.01)
    (t, _), *_ = generic_template(grid, TemplateConfig())
    assert t.height == pytest.approx(0.144)


def test_classify_weights_follow_the_noise():
    d = np.array([0.0, 0.01, -0.01, -0.05, 0.05, -0.5], np.float32)
    ev = Evidence(
        np.zeros(6, np.float32),
        np.zeros(6, np.float32),
        d,
        np.ones(6, np.float32),
        np.zeros((6, 3), np.float32),
    )
    solid, through = classify(ev, 0.01)
    assert solid[0] == pytest.approx(1.0) and solid[1] == pytest.approx(np.exp(-0.5))
    assert through[3] == pytest.approx(1.0) and through[5] == pytest.approx(1.0)
    assert solid[4] == 0.0 and through[4] == 0.0  # an occluder in front says nothing
    assert through[2] == 0.0  # barely behind: not evidence of a pocket


# ----------------------------------------------------------------------------- lateral fit
def test_lateral_fit_recovers_a_submillimetre_shift():
    tmpl = get_pallet_type("epal").faces["short"]
    rng = np.random.default_rng(5)
    true_shift = 0.0037
    s = rng.uniform(-0.5, 0.5, 60000).astype(np.float32)
    h = rng.uniform(0.0, 0.14, 60000).astype(np.float32)
    raster = tmpl.raster(np.array([-1.0, 1.0]), np.array([0.0, 1.0]))  # noqa: F841 (shape check)
    on = np.zeros(len(s), bool)
    for a, b in tmpl.columns:
        on |= (s - true_shift >= a) & (s - true_shift <= b)
    ev = Evidence(s, h, np.zeros_like(s), np.ones_like(s), np.zeros((len(s), 3), np.float32))
    off, _rms, n = fit_lateral_offset(
        ev, on.astype(np.float32), (~on).astype(np.float32), tmpl, 0.0
    )
    assert off == pytest.approx(true_shift, abs=2e-4)
    assert n > 10000


def test_template_kernels_are_built_up_front_for_every_view_level():
    # PalletDetector() builds the scoring kernels of every quantized view level, so that no
    # frame pays for building one (and a stream's time per frame does not depend on history).
    from palletpose import PalletDetector
    from palletpose.core import template as Tm

    det = PalletDetector()
    n_levels = len(Tm.view_levels())
    assert n_levels == 91
    before = len(Tm._KERNELS)
    assert before >= n_levels * len({Tm._geometry_id(t) for t in det.templates})
    for case in (
        Case("epal", "short", 1.2, -0.3, 25.0, 1.2, 20.0),
        Case("gma_block", "long", 3.0, 0.4, -30.0, 0.4, 5.0),
    ):
        frame = render_case(case, noise="default", seed=3)
        assert det.detect(frame.to_depth_frame(mount=False)).detections
    assert len(Tm._KERNELS) == before


def test_fine_profile_without_samples_in_its_window(monkeypatch):
    # No sample in the window: numpy's empty bincounts are integer; the shares are 0.
    from palletpose.core import _kernels as K
    from palletpose.core import pose
    from palletpose.core.template import Evidence

    n = 50
    ev = Evidence(
        np.linspace(-0.3, 0.3, n, dtype=np.float32),
        np.full(n, 0.05, np.float32),
        np.zeros(n, np.float32),
        np.ones(n, np.float32),
        np.zeros((n, 3), np.float32),
    )
    solid = np.ones(n, np.float32)
    through = np.zeros(n, np.float32)
    for numba in (False, True) if K.HAVE_NUMBA else (False,):
        monkeypatch.setattr(K, "HAVE_NUMBA", numba)
        p, cnt = pose._fine_profile(ev, solid, through, 1.0, 20, 0.03, 0.09)  # window s 1.0..1.04
        assert p.dtype == np.float64 and not p.any() and not cnt.any()
