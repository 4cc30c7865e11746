"""ROS parameters that mirror the detector config, plus the node's own.

Detector sections become dotted parameters under ``detector`` (``detector.points.depth_min_m``),
so a ROS 2 params YAML nests exactly like the config YAML. ROS parameters cannot be null:
an empty string stands for ``None`` (``detector.template.catalogue_file: ""``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from palletpose.config import DetectorConfig
from palletpose.ros.errors import MessageError

__all__ = [
    "NodeParams",
    "config_from_params",
    "config_to_params",
    "node_params",
    "params_yaml",
    "ros_default_config",
    "split_params",
]

PREFIX = "detector."


class NodeParams(BaseModel):
    """The node's own parameters (topics are relative: remap them in the launch file)."""

    model_config = ConfigDict(extra="forbid")

    input: str = Field("depth", description="depth (image + camera_info) or cloud (PointCloud2)")
    depth_topic: str = "depth/image_rect_raw"
    camera_info_topic: str = "depth/camera_info"
    cloud_topic: str = "points"
    cloud_up: str = Field("optical", description="clouds: optical (y down) or z_up")
    depth_scale: float = Field(0.001, gt=0.0, description="metres per unit of 16UC1 images")
    base_frame: str = Field("base_link", description="robot base frame for T_base_camera")
    use_tf: bool = Field(True, description="look up T_base_camera in TF (else fit the floor)")
    tf_timeout_s: float = Field(0.05, ge=0.0)
    sync_slop_s: float = Field(0.05, gt=0.0, description="approximate-time sync window")
    sync_queue: int = Field(10, ge=1)
    publish_tf: bool = Field(True, description="broadcast a TF frame per pallet")
    pallet_frame_prefix: str = "pallet_"
    pose_min_score: float = Field(0.0, ge=0.0, le=1.0, description="score to publish the pose")
    detections_topic: str = "~/detections"
    pose_topic: str = "~/pose"
    markers_topic: str = "~/markers"
    diagnostics_topic: str = "/diagnostics"
    warmup: bool = Field(
        True,
        description="run every detector path once at start-up (palletpose warmup, ~1 s once"
        " the code is cached): no compile stall on the first frame that takes a rare path",
    )

    @field_validator("input")
    @classmethod
    def _input(cls, v: str) -> str:
        if v not in ("depth", "cloud"):
            raise ValueError("input must be depth or cloud")
        return v

    @field_validator("cloud_up")
    @classmethod
    def _up(cls, v: str) -> str:
        if v not in ("optical", "z_up"):
            raise ValueError("cloud_up must be optical or z_up")
        return v


# Where a node's defaults differ from the library's: a node serves the stream of one camera,
# so the floor is tracked (a mount from TF still takes precedence).
_ROS_DEFAULTS = {"floor": {"track": True}}


def ros_default_config() -> DetectorConfig:
    """The detector config a node starts from: the library's, with ``floor.track`` on."""
    return DetectorConfig.model_validate(_ROS_DEFAULTS)


def _flatten(d: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = "" if v is None else v
    return out


def config_to_params(cfg: DetectorConfig | None = None) -> dict[str, Any]:
    """``{"detector.points.depth_min_m": 0.3, ...}`` for every field of ``cfg`` (default:
    :func:`ros_default_config`, what the node declares)."""
    cfg = cfg or ros_default_config()
    return _flatten(cfg.model_dump(mode="json"), PREFIX)


def config_from_params(params: Mapping[str, Any]) -> DetectorConfig:
    """A config from dotted ``detector.*`` parameters (others are ignored); fields not
    given keep :func:`ros_default_config`'s values."""
    defaults = DetectorConfig().model_dump(mode="json")
    data: dict[str, Any] = {k: dict(v) for k, v in _ROS_DEFAULTS.items()}
    for key, value in params.items():
        if not key.startswith(PREFIX):
            continue
        parts = key[len(PREFIX) :].split(".")
        node = data
        ref: Any = defaults
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            ref = ref.get(p, {}) if isinstance(ref, dict) else {}
        leaf = parts[-1]
        if value == "" and isinstance(ref, dict) and ref.get(leaf, "") is None:
            value = None  # "" stands for None
        if isinstance(value, tuple):
            value = list(value)
        node[leaf] = value
    try:
        return DetectorConfig.from_dict(data, where="parameters")
    except ValueError as e:
        raise MessageError(
            str(e).replace("invalid config: ", "invalid config: detector.")
        ) from None


def node_params(params: Mapping[str, Any]) -> NodeParams:
    own = {k: v for k, v in params.items() if not k.startswith(PREFIX)}
    try:
        return NodeParams.model_validate(own)
    except ValidationError as e:
        msgs = [f"{'.'.join(str(x) for x in err['loc'])}: {err['msg']}" for err in e.errors()]
        raise MessageError("parameters: " + "; ".join(msgs)) from None


def split_params(params: Mapping[str, Any]) -> tuple[NodeParams, DetectorConfig]:
    return node_params(params), config_from_params(params)


def params_yaml(
    node_name: str = "palletpose",
    cfg: DetectorConfig | None = None,
    node: NodeParams | None = None,
) -> str:
    """A ROS 2 params file with every parameter at its default (or the given) value."""
    nested: dict[str, Any] = dict((node or NodeParams()).model_dump(mode="json"))
    nested["detector"] = _none_to_empty((cfg or ros_default_config()).model_dump(mode="json"))
    return yaml.safe_dump({node_name: {"ros__parameters": nested}}, sort_keys=False)


def _none_to_empty(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _none_to_empty(v) for k, v in d.items()}
    return "" if d is None else d


if __name__ == "__main__":  # python -m palletpose.ros.params > ros2/.../config/params.yaml
    print(params_yaml(), end="")
