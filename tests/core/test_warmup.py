"""palletpose warmup: the compiled code of every path a stream takes is there afterwards."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from palletpose import DetectorConfig, PalletDetector
from palletpose.bench import jit_signatures
from palletpose.core import _kernels as K
from palletpose.warmup import warm_up


@pytest.mark.skipif(not K.HAVE_NUMBA, reason="numba is not installed (extra 'fast')")
def test_a_tracked_approach_and_clouds_compile_nothing_after_the_warm_up():
    from palletpose.core.points import prepare_frame
    from palletpose.sim.sensors import get_sensor
    from palletpose.sim.trajectory import approach_frames
    from palletpose.types import PointCloudFrame

    report = warm_up()
    assert report.compiled and report.frames >= 7
    assert report.signatures_after == jit_signatures()
    before = jit_signatures()
    sensor = get_sensor("tof")
    frames = list(approach_frames(None, None, 3, sensor, n=8))
    tracked = PalletDetector(DetectorConfig.model_validate({"floor": {"track": True}}))
    fitted = PalletDetector()
    found = 0
    for f in frames:
        found += len(tracked.detect(f.to_depth_frame(mount=False)).detections) > 0
        fitted.detect(f.to_depth_frame(mount=True))
    # the first frame as a camera cloud (every third valid pixel back-projected)
    df = frames[0].to_depth_frame(mount=False)
    rr, cc = np.nonzero(df.depth[::3, ::3] > 0)
    cloud = prepare_frame(df, DetectorConfig().points).points_at(3 * rr, 3 * cc)
    fitted.detect(PointCloudFrame(cloud.astype(np.float32)))
    assert found >= 4  # the run saw its pallet: the paths were the detector's usual ones
    assert jit_signatures() == before


def test_warmup_command_reports_and_rejects_a_bad_config(tmp_path):
    from palletpose.cli import _register, app

    _register()
    runner = CliRunner()
    ok = runner.invoke(app, ["warmup"])
    assert ok.exit_code == 0, ok.output
    assert "frames in" in ok.output
    bad = tmp_path / "bad.yaml"
    bad.write_text("face: {max_angle_deg: -5}\n")
    res = runner.invoke(app, ["warmup", "--config", str(bad)])
    assert res.exit_code == 1
    assert "bad.yaml" in res.output and "max_angle_deg" in res.output
