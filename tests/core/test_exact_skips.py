"""Shortcuts whose outcome is known (work skipped, a loop compiled): they change no detection."""

from __future__ import annotations

import numpy as np
import pytest

import palletpose.core.detector as det_mod
import palletpose.core.template as template_mod
from palletpose import PalletDetector
from palletpose.bench import prepare_frames
from palletpose.core import _kernels as _k
from palletpose.core.detector import _OVERLAP_SHARE, lf_s
from palletpose.core.template import GENERIC_WIDTH_M

ON_DETECTED = "plane lies on a pallet already detected"


@pytest.fixture(scope="module")
def tof_frames():
    # Benchmark frames: one pallet, clutter, a wall half the time.
    return prepare_frames("tof", 16, seed=3).frames


def _on_detected(results) -> int:
    """Planes rejected as lying inside an already detected pallet, over ``results``."""
    return sum(j.reason.startswith(ON_DETECTED) for r in results for j in r.rejected)


def _detections(results) -> list:
    return [_outcome(r)[0] for r in results]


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
    assert _detections(layered) == _detections(shallow)
    assert _on_detected(layered) > _on_detected(shallow)
    assert sum(len(r.detections) for r in layered) >= 12


def test_accepted_reading_below_0_9_settles_its_body_and_changes_no_detection(
    tof_frames, monkeypatch
):
    # A reading accepted at 0.8-0.9 whose width fits its type settles the planes inside its
    # body as a 0.9 one does: these frames hold one (0.865) with planes inside it, and
    # examining those planes (settling only from 0.9) finds the same pallets.
    settled_by: list[list[float]] = []
    real = det_mod.PalletDetector._share_on_detected

    def spy(self, lf, cent, dets):
        share = real(self, lf, cent, dets)
        if share >= det_mod._ON_DETECTED_SHARE:
            settled_by.append([d.score for d in dets])
        return share

    monkeypatch.setattr(det_mod.PalletDetector, "_share_on_detected", spy)
    settling = [PalletDetector().detect(f.depth) for f in tof_frames]
    assert any(max(scores) < 0.9 for scores in settled_by), "no reading below 0.9 settled"
    monkeypatch.setattr(det_mod, "_SETTLED_SCORE", 0.9)
    examined = [PalletDetector().detect(f.depth) for f in tof_frames]
    assert _detections(settling) == _detections(examined)
    assert _on_detected(settling) > _on_detected(examined)


def _match_record(m) -> tuple:
    return (
        m.template.pallet_type,
        m.template.face,
        m.s_center,
        m.agreement,
        m.coverage,
        m.pockets_open,
        m.columns_solid,
        m.passed,
        m.reason,
        m.value,
        m.threshold,
        [_match_record(a) for a in m.alternatives],
    )


@pytest.mark.skipif(not _k.HAVE_NUMBA, reason="the compiled candidate pass needs numba")
def test_compiled_candidate_pass_judges_as_the_python_loop(monkeypatch):
    # Every template match of a few benchmark frames, judged by both passes on the same
    # compiled scores: the same matches, alternatives and rejected ones, value for value.
    real = template_mod._matches_of
    calls = {"n": 0, "accepted": 0, "alternatives": 0, "rejected": 0}

    def both(grid, templates, config, pad, tix, offs, cand, *judged):
        got = real(grid, templates, config, pad, tix, offs, cand, *judged)
        # The compiled call's candidates, as the Python loop lists them (its integrals, set
        # on the grid, are those the Python pass's part checks read).
        cands = [
            (float(r), int(t), int(k), float(a), float(c))
            for t, k, (r, a, c) in zip(tix.tolist(), offs.tolist(), cand.tolist(), strict=True)
        ]
        assert np.array_equal(grid.integrals[0], _k.part_integrals(grid.solid, grid.through)[0])
        want = template_mod._judge_candidates_py(grid, templates, config, 4, view_of[0], pad, cands)
        assert [[_match_record(m) for m in ms] for ms in got] == [
            [_match_record(m) for m in ms] for ms in want
        ]
        calls["n"] += 1
        calls["accepted"] += len(got[0])
        calls["alternatives"] += sum(len(m.alternatives) for m in got[0])
        calls["rejected"] += len(got[1])
        return got

    view_of: list = [None]
    real_match = template_mod.match_templates

    def keep_view(grid, templates, config, max_matches=4, view=None):
        assert max_matches == 4
        view_of[0] = view
        return real_match(grid, templates, config, max_matches, view)

    monkeypatch.setattr(template_mod, "_matches_of", both)
    monkeypatch.setattr(det_mod, "match_templates", keep_view)
    detector = PalletDetector()
    for f in prepare_frames("d435", 12, seed=5).frames:
        detector.detect(f.depth)
    assert calls["n"] >= 12 and calls["accepted"] >= 8
    assert calls["alternatives"] > 0 and calls["rejected"] > 0
