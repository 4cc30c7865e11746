"""Node parameters mirror the detector config; the colcon package's files stay in sync."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import yaml

from palletpose.config import DetectorConfig
from palletpose.ros import MessageError
from palletpose.ros.params import (
    NodeParams,
    config_from_params,
    config_to_params,
    node_params,
    params_yaml,
)

PKG = Path(__file__).resolve().parents[2] / "ros2" / "palletpose_ros"


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_config_params_round_trip() -> None:
    cfg = DetectorConfig()
    cfg.points.depth_max_m = 4.5
    cfg.band.reference_heights_m = [0.0, 1.2]
    p = config_to_params(cfg)
    assert p["detector.points.depth_max_m"] == 4.5
    assert p["detector.template.catalogue_file"] == ""  # ROS parameters cannot be null
    back = config_from_params(p)
    assert back == cfg and back.template.catalogue_file is None


def test_a_node_tracks_the_floor_unless_told_not_to() -> None:
    # A node serves one camera's stream: floor.track is on by default, and a parameter
    # (or an explicit config) still decides.
    assert config_from_params({}).floor.track is True
    assert config_to_params()["detector.floor.track"] is True  # what the rclpy node declares
    assert config_from_params({"detector.points.depth_max_m": 4.0}).floor.track is True
    assert config_from_params({"detector.floor.track": False}).floor.track is False
    assert config_from_params(config_to_params(DetectorConfig())).floor.track is False
    shipped = yaml.safe_load((PKG / "config" / "params.yaml").read_text())
    assert shipped["palletpose"]["ros__parameters"]["detector"]["floor"]["track"] is True


def test_bad_parameters_name_the_parameter() -> None:
    with pytest.raises(MessageError) as e:
        config_from_params({"detector.points.depth_min_m": -1.0})
    assert str(e.value).startswith("parameters: invalid config: detector.points.depth_min_m")
    with pytest.raises(MessageError) as e:
        node_params({"input": "lidar"})
    assert str(e.value) == "parameters: input: Value error, input must be depth or cloud"


def test_params_yaml_of_the_package_is_complete_and_valid() -> None:
    shipped = yaml.safe_load((PKG / "config" / "params.yaml").read_text())
    generated = yaml.safe_load(params_yaml())
    assert set(_flatten(shipped["palletpose"]["ros__parameters"])) == set(
        _flatten(generated["palletpose"]["ros__parameters"])
    ), "regenerate with: python -m palletpose.ros.params > ros2/palletpose_ros/config/params.yaml"
    flat = _flatten(shipped["palletpose"]["ros__parameters"])
    config_from_params(flat)
    node_params({k: v for k, v in flat.items() if not k.startswith("detector.")})


def test_package_files_parse() -> None:
    for f in ("launch/palletpose.launch.py", "palletpose_ros/node.py", "setup.py"):
        ast.parse((PKG / f).read_text(), filename=f)
    xml = (PKG / "package.xml").read_text()
    assert "<name>palletpose_ros</name>" in xml and "<build_type>ament_python</build_type>" in xml
    assert (PKG / "resource" / "palletpose_ros").is_file()
    assert NodeParams().input == "depth"
