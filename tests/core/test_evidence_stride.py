"""Near faces are sampled with a pixel stride: fewer samples, the same pose."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import Case, match, render_case, yaw_error_deg

from palletpose import DetectorConfig, PalletDetector
from palletpose.core import detector as D

_STRIDE = D._evidence_stride


def _detect(frame, pixels_per_cell: float, strides: list[int], monkeypatch):
    def spy(*args):
        k = _STRIDE(*args)
        strides.append(k)
        return k

    monkeypatch.setattr(D, "_evidence_stride", spy)
    cfg = DetectorConfig()
    cfg.template.pixels_per_cell = pixels_per_cell
    return PalletDetector(cfg).detect(frame.to_depth_frame(mount=False))


@pytest.mark.parametrize(
    ("sensor", "dist", "want"),
    # OAK-D Pro (fx 763): a 1 cm cell spans 7.6 px at 1 m, 5.1 px at 1.5 m; D435 (fx 430)
    # 4.3 px at 1 m. Two pixels per cell: strides 3, 2 and 2.
    [("oakd_pro", 1.0, 3), ("oakd_pro", 1.5, 2), ("d435", 0.95, 2)],
)
def test_near_face_is_strided_and_keeps_its_pose(sensor, dist, want, monkeypatch):
    frame = render_case(
        Case("epal", "short", dist, 0.05, 8.0, 0.6, 10.0), "default", 3, sensor=sensor
    )
    gt = frame.gt[0]
    out = {}
    for ppc in (0.0, 2.0):
        strides: list[int] = []
        det = match(_detect(frame, ppc, strides, monkeypatch), gt)
        assert det is not None, ppc
        out[ppc] = (det, strides)
    (full, s_full), (strided, s_strided) = out[0.0], out[2.0]
    assert set(s_full) == {1}
    # The face's own plane: its nearest voxel is a little nearer than the face centre.
    assert max(s_strided) == want
    for d in (full, strided):
        assert np.linalg.norm(d.face_center - np.asarray(gt["face_center"])) < 0.003
        assert yaw_error_deg(d, gt) < 0.1
    assert np.linalg.norm(full.face_center - strided.face_center) < 0.001
    assert abs(yaw_error_deg(full, gt) - yaw_error_deg(strided, gt)) < 0.05


def test_far_faces_and_clouds_are_not_strided():
    from palletpose.config import TemplateConfig
    from palletpose.types import CameraIntrinsics

    class Frame:  # just what the stride looks at
        organized = True
        intrinsics = CameraIntrinsics(848, 480, 430.0, 430.0, 424.0, 240.0)

    tc = TemplateConfig()
    vp = np.zeros(3)
    at = np.array([[0.0, 3.0, -1.0]], np.float32)  # 3.2 m: 1.35 px per cell
    assert D._evidence_stride(Frame(), at, vp, tc) == 1
    near = np.array([[0.0, 0.5, -0.4]], np.float32)  # 0.64 m: 6.7 px per cell
    assert D._evidence_stride(Frame(), near, vp, tc) == 3
    Frame.organized = False
    assert D._evidence_stride(Frame(), near, vp, tc) == 1
