"""Template caches keep the prepared catalogue faces only: one-off (generic) faces built for
every frame must not accumulate over a stream."""

from __future__ import annotations

import numpy as np

from palletpose.catalogue import FaceRect, FaceTemplate
from palletpose.config import TemplateConfig
from palletpose.core import template as Tm


def _generic(width: float) -> FaceTemplate:
    w = width / 2
    return FaceTemplate(
        "generic",
        "unknown",
        width,
        0.14,
        (
            FaceRect(-w, w, 0.1, 0.14),
            FaceRect(-w, -w + 0.1, 0.0, 0.14),
            FaceRect(w - 0.1, w, 0, 0.14),
        ),
        (FaceRect(-w + 0.1, w - 0.1, 0.0, 0.1),),
        ((-w, -w + 0.1), (w - 0.1, w)),
    )


def test_one_off_templates_are_not_kept():
    rng = np.random.default_rng(18)
    S = rng.uniform(0, 2, (20, 200))
    grid = Tm.EvidenceGrid(S, 2 - S, -1.0, 0.01)
    before = len(Tm._PART_ARRAYS)
    results = []
    for k in range(300):
        t = _generic(0.6 + 0.001 * k)
        Tm._part_arrays(t)  # what the compiled part checks look up
        results.append(Tm.check_parts(grid, t, 0.0, TemplateConfig(), None))
        # the same answer as a fresh template of the same geometry (nothing stale is reused)
        assert (
            Tm.check_parts(grid, _generic(0.6 + 0.001 * k), 0.0, TemplateConfig(), None)
            == results[-1]
        )
    assert len(Tm._PART_ARRAYS) == before


def test_prepared_templates_are_kept():
    from palletpose.catalogue import get_pallet_type

    face = get_pallet_type("epal").faces["short"]
    Tm.prepare_kernels([face], 0.01, 20, 0.025)
    grid = Tm.EvidenceGrid(np.ones((20, 120)), np.zeros((20, 120)), -0.6, 0.01)
    Tm.check_parts(grid, face, 0.0, TemplateConfig(), None)
    pockets, columns = Tm._part_arrays(face)
    assert Tm._PART_ARRAYS[id(face)][0] is face
    assert pockets.shape == (len(face.pockets), 4) and columns.shape == (len(face.columns), 2)
