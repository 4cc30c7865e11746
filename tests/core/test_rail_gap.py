"""A template placement whose full-width boards run on past the face's end (one block period
off on a face partly out of view) is caught and moved to where the face ends."""

from __future__ import annotations

import numpy as np
import pytest

from palletpose.bench import bench_scenario
from palletpose.catalogue import get_pallet_type
from palletpose.core.detector import PalletDetector
from palletpose.core.template import EvidenceGrid, rail_gap
from palletpose.sim import get_sensor
from palletpose.sim.trajectory import approach_frames

CELL = 0.01


def _half_seen_face(face_end: float, seen_from: float) -> tuple[EvidenceGrid, object]:
    """An EPAL long face centred at s = face_end - 0.6, seen from s = ``seen_from`` (the
    rest out of view) to 0.3 m beyond its end at ``face_end``, where rays pass the plane."""
    tmpl = get_pallet_type("epal").faces["long"]
    s_edges = np.arange(-1.5, 1.5 + CELL / 2, CELL)
    h_edges = np.arange(0, 0.2 + CELL / 2, CELL)
    solid = tmpl.raster(s_edges - (face_end - 0.6), h_edges)
    solid[h_edges[1:] > tmpl.height + 1e-9] = 0.0
    centres = (s_edges[:-1] + s_edges[1:]) / 2
    seen = (centres >= seen_from) & (centres <= face_end + 0.3)
    S = 4.0 * solid * seen
    B = 4.0 * (1.0 - solid) * seen
    return EvidenceGrid(S, B, float(s_edges[0]), CELL, B * 0.5, B.copy()), tmpl


def test_a_placement_one_period_off_sees_through_its_boards_and_knows_where_the_face_ends():
    grid, tmpl = _half_seen_face(face_end=0.4, seen_from=-0.5)
    true_c = 0.4 - 0.6
    assert rail_gap(grid, tmpl, true_c, 0.025).width == 0.0
    # One block period (0.53 m) towards the open end: blocks and pockets still match.
    gap = rail_gap(grid, tmpl, true_c + 0.5275, 0.025)
    assert gap.width == pytest.approx(0.3, abs=0.011)  # the see-through beyond the face
    assert gap.side == 1 and gap.face_end == pytest.approx(0.4, abs=0.011)
    # Moved to end where the face does, the placement is the true one.
    assert gap.face_end - gap.side * tmpl.width / 2 == pytest.approx(true_c, abs=0.011)
    # A far background that returns nothing in every other column still shows the view
    # through; with measured returns in under a third of the run, it is taken for dropout.
    beyond = np.flatnonzero(grid.s0 + (np.arange(grid.solid.shape[1]) + 0.5) * CELL > 0.4)
    grid.behind_weight[:, beyond[::2]] = 0.0
    assert rail_gap(grid, tmpl, true_c + 0.5275, 0.025).width == pytest.approx(0.3, abs=0.011)
    grid.behind_weight[:, beyond] = 0.0
    grid.behind_weight[:, beyond[::4]] = grid.through[:, beyond[::4]]
    assert rail_gap(grid, tmpl, true_c + 0.5275, 0.025).width == 0.0


def test_holes_inside_a_deck_and_dropout_do_not_end_a_face():
    grid, tmpl = _half_seen_face(face_end=0.4, seen_from=-1.0)
    c = 0.4 - 0.6
    # A 10 cm hole through the top board between solid stretches (ribbed plastic, a gap).
    top = slice(13, 14)
    hole = slice(int((c + 0.2 + 1.5) / CELL), int((c + 0.3 + 1.5) / CELL))
    grid.through[top, hole] += grid.solid[top, hole]
    grid.behind_weight[top, hole] += grid.solid[top, hole]
    grid.solid[top, hole] = 0.0
    assert rail_gap(grid, tmpl, c, 0.025).width == 0.0
    # No returns beyond the face's end (only missing-pixel through-evidence): no verdict.
    grid, tmpl = _half_seen_face(face_end=0.4, seen_from=-0.5)
    grid.behind_weight[:] = 0.0
    assert rail_gap(grid, tmpl, c + 0.5275, 0.025).width == 0.0
    # A type without full-width boards has nothing to judge by.
    stringer = get_pallet_type("gma_stringer").faces["long"]
    assert stringer.rails == ()
    assert rail_gap(grid, stringer, c, 0.025).width == 0.0


def test_epal_rails_are_its_deck_and_bottom_boards():
    assert get_pallet_type("epal").faces["long"].rails == ((0.0, 0.022), (0.122, 0.144))
    assert get_pallet_type("epal").faces["short"].rails == ((0.1, 0.122),)


def test_detector_places_a_half_seen_face_where_it_is():
    # Step 9 of an approach run: an EPAL long face under a load, its far end beyond the
    # image border. Its best-scoring placement is one block period (0.53 m) off, towards
    # the floor seen past its near end.
    frames = list(approach_frames(bench_scenario(), None, 1, get_sensor("d435"), n=40))[:10]
    f = frames[9]
    r = PalletDetector().detect(f.to_depth_frame(mount=False))
    g = f.gt[0]
    assert g["visible"] < 0.7
    errs = [
        float(np.linalg.norm(d.face_center - np.asarray(g["face_center"]))) for d in r.detections
    ]
    assert len(errs) == 1 and errs[0] < 0.01, errs
    reasons = [j.reason for j in r.rejected if j.stage == "template"]
    assert (
        "the face's full-width boards are seen through from its end (widest open run, m)" in reasons
    )
