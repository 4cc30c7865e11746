"""``benchmarks/compare_records.py``: bit-for-bit and tolerance comparisons on real records."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import numpy as np
import pytest
from _scripts import load_script

from palletpose.bench import prepare_frames


@pytest.fixture(scope="module")
def cr():
    return load_script("compare_records")


def test_near_differences(cr) -> None:
    a = [(("epal", "long"), np.array([1.0, 2.0, np.nan]))]
    assert cr._near_differences(a, a) == (True, 0.0)
    b = [(("epal", "long"), np.array([1.0, 2.0 + 3e-9, np.nan]))]
    same, worst = cr._near_differences(a, b)
    assert same and math.isclose(worst, 3e-9, rel_tol=1e-6)
    # a value that became NaN, another type, another count: outcomes that differ
    assert cr._near_differences(a, [(("epal", "long"), np.array([1.0, np.nan, np.nan]))]) == (
        True,
        math.inf,
    )
    assert cr._near_differences(a, [(("iso", "long"), a[0][1])]) == (False, math.inf)
    assert cr._near_differences(a, []) == (False, math.inf)


def test_save_and_compare_round_trip(cr, tmp_path: Path, monkeypatch, capsys) -> None:
    """Records of a few small frames, saved and compared with themselves (exit 0), then with a
    pose moved by 1 mm: bit for bit they differ, within 1e-2 they agree, within 1e-4 not."""
    fs = prepare_frames("tof", 4, seed=0, scale=0.5)
    monkeypatch.setattr(cr, "_frames", lambda preset, n, cache: fs)
    ref = tmp_path / "ref.pkl"
    assert cr.main(["save", str(ref), "--presets", "tof", "--frames", "4"]) == 0
    assert cr.main(["compare", str(ref)]) == 0
    assert cr.main(["compare", str(ref), "--atol", "1e-9"]) == 0
    with ref.open("rb") as f:
        saved = pickle.load(f)
    frame = next(i for i, r in enumerate(saved["tof"]) if r[2])  # a frame with a detection
    _, rejs, near_dets, near_rejs = saved["tof"][frame]
    key, values = near_dets[0]
    moved = values.copy()
    moved[3] += 0.001  # the pose's x translation
    saved["tof"][frame] = (["changed"], rejs, [(key, moved), *near_dets[1:]], near_rejs)
    with ref.open("wb") as f:
        pickle.dump(saved, f)
    capsys.readouterr()
    assert cr.main(["compare", str(ref)]) == 1
    assert cr.main(["compare", str(ref), "--atol", "1e-2"]) == 0
    assert cr.main(["compare", str(ref), "--atol", "1e-4"]) == 1
    assert "values beyond 0.0001 in 1" in capsys.readouterr().out
