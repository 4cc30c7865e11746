"""Smoke test of ``benchmarks/compare_configs.py``: structure and errors, never time."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from _scripts import load_script

from palletpose.bench import STAGES, prepare_frames


@pytest.fixture(scope="module")
def cc():
    return load_script("compare_configs")


def test_parse_config(cc, tmp_path: Path) -> None:
    name, cfg = cc.parse_config("near=points.depth_max_m=4.0,points.detect_stride=3")
    assert name == "near"
    assert (cfg.points.depth_max_m, cfg.points.detect_stride) == (4.0, 3)
    assert cc.parse_config("base=")[1] == cc.DetectorConfig()
    y = tmp_path / "c.yaml"
    y.write_text("floor:\n  track: true\n")
    assert cc.parse_config(f"t={y}")[1].floor.track is True


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("noname", "expected NAME="),
        ("x=points.depth_max_m", "expected section.field=value"),
        ("x=points.detect_stride=99", "config x:"),
    ],
)
def test_parse_config_errors(cc, spec: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        cc.parse_config(spec)


def test_compare_structure(cc, tmp_path: Path) -> None:
    fs = prepare_frames("tof", 2, seed=0, scale=0.5)
    configs = [cc.parse_config("a="), cc.parse_config("b=points.detect_stride=3")]
    res = cc.compare(fs, configs, repeat=2, warmup=1)
    assert list(res) == ["a", "b"]
    assert res["a"]["ratio_to_baseline"] == 1.0  # each frame against itself
    for r in res.values():
        assert set(r["stages_ms"]) == set(STAGES)
        assert all(math.isfinite(r[k]) for k in ("median_ms", "p95_ms", "p99_ms"))
        assert r["p99_ms"] >= r["median_ms"] > 0
        assert 0.0 <= r["recall"] <= 1.0
    out = tmp_path / "cmp.json"
    assert (
        cc.main(["--preset", "tof", "--frames", "2", "--scale", "0.5", "--json", str(out), "a="])
        == 0
    )
    assert set(json.loads(out.read_text())["tof"]) == {"a"}


def test_main_rejects_bad_input(cc, capsys) -> None:
    assert cc.main(["a=", "a="]) == 2
    assert "names must differ" in capsys.readouterr().err
    assert cc.main(["--preset", "nope", "--frames", "1", "a="]) == 2
    assert "--preset nope" in capsys.readouterr().err
