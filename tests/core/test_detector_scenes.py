"""End-to-end behaviour on harder scenes: decoys, loads, occlusion, rows, racks, clouds."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import Case, match, render_case

from palletpose import DetectorConfig, PalletDetector, PointCloudFrame
from palletpose.sim import (
    PlacedPallet,
    Scene,
    camera_pose,
    get_sensor,
    make_frame,
    noise_from_name,
    props,
)

CAM = dict(cam_h=0.5, pitch_deg=8.0)


def _frame(pallets, boxes, noise="default", seed=0, cam_h=0.5, pitch=8.0):
    s = get_sensor("d435")
    scene = Scene(pallets=list(pallets), boxes=list(boxes))
    T = camera_pose(0.0, 0.0, cam_h, 0.0, np.radians(pitch))
    return make_frame(scene, T, s, noise_from_name(noise, s), np.random.default_rng([seed, 3]))


@pytest.mark.parametrize("noise", ["ideal", "default"])
def test_decoys_are_not_reported(detector, noise):
    """A slab and a carton of a pallet face's outline, a pallet-width gap between cartons,
    a wall and a carton stack: none is a pallet."""
    boxes = [
        props.slab_decoy(2.0, 0.9, 0.1, width=0.8, height=0.144, depth=1.2),
        props.face_carton_decoy(2.4, -0.2, -0.1),
        *props.gap_decoy(3.0, -1.4, 0.15, gap=0.8),
        props.wall((4.5, -4.0), (4.5, 4.0), height=2.5),
        *props.carton_stack(1.8, -1.0, 0.3, (0.6, 0.4, 0.4), 2),
    ]
    frame = _frame([], boxes, noise=noise)
    result = detector.detect(frame.to_depth_frame(mount=False))
    assert result.detections == [], [d.to_dict(diagnostics=False) for d in result.detections]
    # Every candidate that was dropped says where and why.
    assert result.rejected and all(r.stage and r.reason for r in result.rejected)


def test_broken_pallet_is_rejected_for_its_missing_block(detector):
    broken = props.broken_pallet("epal", "short", 2.0, 0.0, 0.0, missing="middle")
    frame = _frame([broken], [], noise="ideal")
    result = detector.detect(frame.to_depth_frame(mount=False))
    assert result.detections == []
    reasons = " ".join(r.reason for r in result.rejected if r.stage == "template")
    assert "column" in reasons or "agreement" in reasons


def test_pallet_beside_decoys_is_found_and_decoys_are_not(detector):
    target = PlacedPallet.facing("epal", "short", 2.2, 0.0, np.radians(6))
    boxes = [
        props.slab_decoy(2.2, 1.1, 0.0, width=0.8, height=0.144, depth=1.2),
        *props.gap_decoy(2.6, -1.2, 0.0, gap=0.8),
    ]
    frame = _frame([target], boxes)
    result = detector.detect(frame.to_depth_frame(mount=False))
    det = match(result, frame.gt[0])
    assert det is not None and det.pallet_type == "epal" and det.face == "short"
    assert np.linalg.norm(det.face_center - frame.gt[0]["face_center"]) < 0.02
    assert len(result.detections) == 1


@pytest.mark.parametrize("load", ["cartons", "bricks", "overhang"])
def test_loaded_pallets_are_found(detector, load):
    p = PlacedPallet.facing("epal", "short", 2.0, 0.1, np.radians(-10))
    if load == "cartons":
        boxes = props.carton_load(p, layers=3)
    elif load == "bricks":
        boxes = props.brick_load(p)
    else:  # a load pushed 4 cm over the face, plus a wrap hanging over its top
        boxes = [*props.carton_load(p, layers=2, overhang=0.04), props.drape(p, "short", drop=0.04)]
    frame = _frame([p], boxes)
    result = detector.detect(frame.to_depth_frame(mount=False))
    det = match(result, frame.gt[0])
    assert det is not None, [r.to_dict() for r in result.rejected]
    assert np.linalg.norm(det.face_center - frame.gt[0]["face_center"]) < 0.02


def test_row_of_pallets_side_by_side(detector):
    """Three EPALs in a row with 10 cm gaps: three detections, one per pallet."""
    pallets = [PlacedPallet.facing("epal", "short", 2.5, y, 0.0) for y in (-0.9, 0.0, 0.9)]
    frame = _frame(pallets, [], noise="ideal", cam_h=0.6)
    result = detector.detect(frame.to_depth_frame(mount=False))
    assert len(result.detections) == 3
    for g in frame.gt:
        det = match(result, g)
        assert det is not None
        assert np.linalg.norm(det.face_center - g["face_center"]) < 0.01


def test_pallet_on_a_rack_beam_with_reference_heights():
    beam = 1.2
    p = PlacedPallet.facing("epal", "short", 2.3, 0.0, 0.0, z=beam)
    boxes = props.rack_bay(2.3, 0.0, 0.0, beam_tops=(beam,), bay_width=2.0)
    frame = _frame([p], boxes, noise="ideal", cam_h=1.3, pitch=0.0)
    cfg = DetectorConfig.from_dict({"band": {"reference_heights_m": [0.0, beam]}})
    result = PalletDetector(cfg).detect(frame.to_depth_frame(mount=True))
    det = match(result, frame.gt[0])
    assert det is not None, [r.to_dict() for r in result.rejected]
    assert np.linalg.norm(det.face_center - frame.gt[0]["face_center"]) < 0.01
    # Without the beam height the pallet is outside the band and is not reported.
    plain = PalletDetector().detect(frame.to_depth_frame(mount=True))
    assert match(plain, frame.gt[0]) is None


def test_camera_mount_gives_the_same_pose_as_the_fitted_floor(detector):
    frame = render_case(Case("epal", "long", 2.2, -0.1, 12.0, 0.5, 10.0), noise="ideal")
    a = match(detector.detect(frame.to_depth_frame(mount=True)), frame.gt[0])
    b = match(detector.detect(frame.to_depth_frame(mount=False)), frame.gt[0])
    assert a is not None and b is not None
    assert np.linalg.norm(a.face_center - b.face_center) < 0.003
    assert abs(a.yaw_deg - b.yaw_deg) < 0.1


def test_unorganized_cloud_matches_the_depth_image(detector):
    frame = render_case(Case("epal", "short", 2.0, 0.1, -15.0, 0.5, 8.0), noise="ideal")
    dets_img = detector.detect(frame.to_depth_frame(mount=False)).detections
    d = frame.depth
    from palletpose.core.points import ray_table

    rays = ray_table(frame.intrinsics)
    m = d > 0
    pts = np.stack([rays[..., 0] * d, rays[..., 1] * d, d], axis=-1)[m]
    rng = np.random.default_rng(0)
    pts = pts[rng.permutation(len(pts))]  # order must not matter
    dets_pc = detector.detect(PointCloudFrame(pts)).detections
    assert len(dets_img) == len(dets_pc) == 1
    assert np.linalg.norm(dets_img[0].face_center - dets_pc[0].face_center) < 0.005
    assert abs(dets_img[0].yaw_deg - dets_pc[0].yaw_deg) < 0.2


def test_z_up_cloud_is_reported_in_its_own_frame(detector):
    frame = render_case(Case("epal", "short", 2.0, 0.0, 10.0, 0.5, 8.0), noise="ideal")
    d = frame.depth
    from palletpose.core.points import ray_table

    rays = ray_table(frame.intrinsics)
    m = d > 0
    pts_cam = np.stack([rays[..., 0] * d, rays[..., 1] * d, d], axis=-1)[m]
    T_wc = frame.T_world_camera
    pts_w = pts_cam @ T_wc[:3, :3].T + T_wc[:3, 3]
    res = detector.detect(PointCloudFrame(pts_w, frame="z_up", viewpoint=tuple(T_wc[:3, 3])))
    assert len(res.detections) == 1
    det = res.detections[0]
    gt_w = T_wc[:3, :3] @ np.asarray(frame.gt[0]["face_center"]) + T_wc[:3, 3]
    assert np.linalg.norm(det.face_center - gt_w) < 0.01
    assert abs(det.floor_normal @ np.array([0, 0, 1.0]) - 1) < 1e-3
    assert abs(det.yaw_deg - 10.0) < 0.5


def test_inner_rows_of_a_detected_pallet_are_not_examined_again(detector):
    # Seen at pallet height, an ISO pallet's long face shows its inner block rows through the
    # pockets; they are planes of the same cluster, inside the detected body.
    case = Case("iso_1200x1000", "long", 1.0, 0.2, 15, 0.15, 0.0)
    frame = render_case(case, noise="ideal", seed=189)
    result = detector.detect(frame.to_depth_frame(mount=False))
    assert len(result.detections) == 1
    assert match(result, frame.gt[0]) is not None
    skipped = [r for r in result.rejected if r.reason.startswith("plane lies on a pallet")]
    assert skipped and all(r.value >= r.threshold for r in skipped)


def test_a_face_alike_bounds_the_body_by_the_deepest_type(detector):
    # EPAL and ISO 1200×1000 long faces are identical head-on: a detection of either must
    # not let the ISO pallet's extra 0.2 m of depth count as another pallet.
    assert detector._depth_by_face[("epal", "long")] == pytest.approx(1.0)
    assert detector._depth_by_face[("iso_1200x1000", "long")] == pytest.approx(1.0)
    assert detector._depth_by_face[("epal", "short")] == pytest.approx(1.2)
    assert detector._depth_by_face[("half_800x600", "short")] == pytest.approx(0.8)


@pytest.mark.parametrize("loaded", [False, True])
def test_loaded_non_catalogue_pallet_keeps_its_face_centre_height(detector, loaded):
    # A 1.4 x 1.1 m block pallet no catalogue type fits, bare or with cartons flush on its
    # deck: the size-agnostic reading's centre sits at the face's mid-height. Loaded, the
    # face is solid up to the evidence grid's top; read up to there, its centre was 28 mm
    # high.
    from palletpose.catalogue import block_pallet

    odd = block_pallet("odd_1400x1100", 1.4, 1.1, block_x=(0.15,) * 3, block_y=(0.15,) * 3)
    pallet = PlacedPallet.facing(odd, "long", 2.0, -0.1, np.radians(-5.0))
    boxes = props.carton_load(pallet, layers=2, face="long") if loaded else []
    frame = _frame([pallet], boxes, seed=1, pitch=5.0)
    result = detector.detect(frame.to_depth_frame(mount=False))
    assert [d.pallet_type for d in result.detections] == ["generic"]
    det = result.detections[0]
    err = det.face_center - np.asarray(frame.gt[0]["face_center"])
    assert abs(float(err @ det.floor_normal)) < 0.006  # height above the floor
    assert np.linalg.norm(err) < 0.01
