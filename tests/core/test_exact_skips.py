"""Work the detector skips because its outcome is known: the skips change no detection."""

from __future__ import annotations

import numpy as np
import pytest

import palletpose.core.detector as det_mod
from palletpose import PalletDetector
from palletpose.bench import prepare_frames
from palletpose.core.detector import _OVERLAP_SHARE, lf_s
from palletpose.core.template import GENERIC_WIDTH_M

ON_DETECTED = "plane lies on a pallet already detected"


@pytest.fixture(scope="module")
def tof_frames():
    # Benchmark frames: one pallet, clutter, a wall half the time.
    return prepare_frames("tof", 16, seed=3).frames


def _outcome(result):
    dets = [
        (d.pallet_type, d.face, np.round(d.T_camera_pallet, 9).tobytes()) for d in result.detections
    ]
    rejs = [(j.stage, j.reason, j.candidate) for j in result.rejected]
    return dets, rejs


def test_generic_pass_skipped_only_where_its_readings_would_be_dropped(tof_frames, monkeypatch):
    seen: list[tuple] = []
    real = det_mod._generic_discarded

    def spy(dets, face, lf, grid):
        got = real(dets, face, lf, grid)
        seen.append((list(dets), face, lf, grid, got))
        return got

    monkeypatch.setattr(det_mod, "_generic_discarded", spy)
    skipping = [_outcome(PalletDetector().detect(f.depth)) for f in tof_frames]
    monkeypatch.setattr(det_mod, "_generic_discarded", lambda *a: False)
    full = [_outcome(PalletDetector().detect(f.depth)) for f in tof_frames]
    assert skipping == full  # detections and every rejection record
    skipped = [s for s in seen if s[4]]
    assert skipped, "no plane with a detection: the skip was not exercised"
    # Brute force: every reading the grid can hold overlaps a detection whose width fits.
    for dets, face, lf, grid, _ in skipped:
        c = grid.cell
        ncol = grid.solid.shape[1]
        fits = [
            d
            for d in dets
            if not d.diagnostics.get("width_measured")
            or abs(d.face_width_m - d.diagnostics["nominal_width_m"]) <= 0.06
        ]
        assert fits
        for a in range(ncol):
            for b in range(a + 1, ncol + 1):
                gw = (b - a) * c
                if not GENERIC_WIDTH_M[0] <= gw <= GENERIC_WIDTH_M[1]:
                    continue
                mid = grid.s0 + (a + b) * c / 2
                assert any(
                    (d.face_width_m + gw) / 2 - abs(lf_s(d, face, lf) - mid)
                    > _OVERLAP_SHARE * min(d.face_width_m, gw)
                    for d in fits
                )


def test_parallel_noise_layer_in_front_of_a_detected_face_is_not_examined(tof_frames, monkeypatch):
    # ToF faces show a layer of voxels 4-10 cm in front of them; counted as the pallet's body,
    # it is not examined again. Counting the body from 5 cm only finds the same pallets.
    layered = [PalletDetector().detect(f.depth) for f in tof_frames]
    monkeypatch.setattr(det_mod, "_ON_DETECTED_FRONT_M", 0.05)
    shallow = [PalletDetector().detect(f.depth) for f in tof_frames]
    assert [_outcome(r)[0] for r in layered] == [_outcome(r)[0] for r in shallow]
    on = sum(j.reason.startswith(ON_DETECTED) for r in layered for j in r.rejected)
    on_shallow = sum(j.reason.startswith(ON_DETECTED) for r in shallow for j in r.rejected)
    assert on > on_shallow
    assert sum(len(r.detections) for r in layered) >= 12
