"""Typed, validated detector configuration: one section per pipeline stage.

Defaults suit a RealSense D435 at 0.8–4 m. Load from YAML with ``DetectorConfig.from_yaml``;
print with ``palletpose config``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

__all__ = [
    "BandConfig",
    "ClusterConfig",
    "DetectorConfig",
    "FaceConfig",
    "FloorConfig",
    "OutlierConfig",
    "PointsConfig",
    "PoseConfig",
    "TemplateConfig",
    "WidthGateConfig",
]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class PointsConfig(_Section):
    """Stage 1: depth image to points."""

    depth_min_m: float = Field(0.3, ge=0.0, description="range pass-through: nearest depth kept")
    depth_max_m: float = Field(6.0, gt=0.0, description="range pass-through: farthest depth kept")
    detect_stride: int = Field(
        2, ge=1, le=8, description="pixel stride of the detection pass (refinement is full-res)"
    )
    mm_guard_m: float = Field(
        50.0,
        gt=0.0,
        description="a depth image whose median exceeds this is taken for millimetres passed "
        "as metres and refused",
    )

    @model_validator(mode="after")
    def _range(self) -> PointsConfig:
        if self.depth_max_m <= self.depth_min_m:
            raise ValueError("depth_max_m must exceed depth_min_m")
        return self


class FloorConfig(_Section):
    """Stage 2a: the floor plane, from the mount or fitted."""

    mode: str = Field("auto", description="auto (mount if given, else fit), fit, or mount")
    max_tilt_deg: float = Field(
        45.0, gt=0.0, le=89.0, description="largest angle between the floor normal and camera -y"
    )
    lower_fraction: float = Field(
        0.6, gt=0.05, le=1.0, description="fit on this lower share of the image rows"
    )
    inlier_m: float = Field(0.02, gt=0.0, description="RANSAC inlier distance at 1 m")
    inlier_quadratic: float = Field(
        0.004, ge=0.0, description="added inlier distance per m² of range (stereo noise)"
    )
    iterations: int = Field(64, ge=4, le=4096)
    min_inliers: int = Field(200, ge=10)
    sample_points: int = Field(3000, ge=100, description="points the RANSAC draws from")
    seed: int = Field(0, description="seed of the floor RANSAC")
    track: bool = Field(
        False,
        description="frames of one moving camera: refine the previous frame's floor instead of"
        " a fresh RANSAC fit (faster, steadier up close); fits afresh when it does not hold",
    )
    track_max_step_deg: float = Field(
        3.0, gt=0.0, le=45.0, description="largest floor tilt change between frames kept tracked"
    )
    track_max_step_m: float = Field(
        0.05, gt=0.0, description="largest camera height change between frames kept tracked"
    )
    track_hold_frames: int = Field(
        15,
        ge=0,
        description="frames the tracked floor is kept when no floor is in view (docking close"
        " to a load); 0 never",
    )

    @field_validator("mode")
    @classmethod
    def _mode(cls, v: str) -> str:
        if v not in ("auto", "fit", "mount"):
            raise ValueError("mode must be auto, fit or mount")
        return v


class BandConfig(_Section):
    """Stage 2b: height band above the floor (or above a given reference such as a beam)."""

    min_m: float = Field(0.01, description="lowest height kept, above the reference")
    max_m: float = Field(0.20, description="highest height kept, above the reference")
    reference_heights_m: list[float] = Field(
        default_factory=lambda: [0.0],
        description="heights of the surfaces pallets stand on (floor = 0; add rack beams)",
    )
    noise_margin_sigma: float = Field(
        3.0, ge=0.0, description="raise min_m by this many floor-height noise sigmas at range"
    )

    @model_validator(mode="after")
    def _order(self) -> BandConfig:
        if self.max_m <= self.min_m:
            raise ValueError("max_m must exceed min_m")
        if not self.reference_heights_m:
            raise ValueError("reference_heights_m needs at least one height")
        return self


class ClusterConfig(_Section):
    """Stages 3–4: voxel downsample and Euclidean clustering."""

    voxel_m: float = Field(0.02, gt=0.002, le=0.2, description="voxel leaf size")
    tolerance_m: float = Field(0.04, gt=0.0, description="largest gap inside one cluster")
    min_voxels: int = Field(8, ge=1)
    max_voxels: int = Field(20000, ge=10)
    min_extent_m: float = Field(0.25, ge=0.0, description="clusters narrower than this are dropped")


class OutlierConfig(_Section):
    """Stage 5a: statistical outlier removal per candidate."""

    enabled: bool = True
    neighbours: int = Field(8, ge=2, le=64)
    std_ratio: float = Field(2.5, gt=0.0)


class FaceConfig(_Section):
    """Stage 5b: face-normal RANSAC for the vertical plane that faces the sensor."""

    max_angle_deg: float = Field(
        45.0,
        gt=0.0,
        le=89.0,
        description="largest angle between the face normal and the viewing direction",
    )
    inlier_m: float = Field(0.02, gt=0.0, description="inlier distance floor (thesis: 0.02)")
    inlier_quadratic: float = Field(
        0.00417, ge=0.0, description="range-adaptive term ×z² (thesis: 0.00417)"
    )
    inlier_max_m: float = Field(0.08, gt=0.0, description="inlier distance ceiling")
    iterations: int = Field(96, ge=4, le=4096)
    min_inliers: int = Field(12, ge=3, description="voxels on the face plane")
    max_planes: int = Field(3, ge=1, le=10, description="planes tried per candidate")
    seed: int = Field(1, description="seed of the face RANSAC")


class TemplateConfig(_Section):
    """Stage 6: front-face template matching on a 2D grid in the face plane."""

    types: list[str] = Field(
        default_factory=lambda: [
            "epal",
            "iso_1200x1000",
            "half_800x600",
            "gma_block",
            "gma_stringer",
        ],
        description="catalogue entries to match (names or aliases)",
    )
    catalogue_file: str | None = Field(None, description="YAML with user-defined pallet types")
    generic: bool = Field(
        True,
        description="also accept size-agnostic block faces (three columns, two pockets) "
        "that no catalogue entry fits",
    )
    cell_m: float = Field(0.01, gt=0.002, le=0.05, description="grid cell size")
    min_score: float = Field(0.8, ge=0.0, le=1.0, description="agreement needed to accept")
    min_coverage: float = Field(0.35, ge=0.0, le=1.0, description="observed share of the face")
    min_pocket_open: float = Field(
        0.6, ge=0.0, le=1.0, description="seen-through share of a pocket"
    )
    min_column_solid: float = Field(0.6, ge=0.0, le=1.0, description="solid share of a column")
    solid_min_m: float = Field(
        0.005, gt=0.0, description="narrowest band around the face plane that counts as solid"
    )
    solid_sigma: float = Field(
        3.0,
        gt=0.0,
        description="solid band in measured sigmas of the face samples (capped by the "
        "range-adaptive face threshold)",
    )
    missing_through_weight: float = Field(
        0.3,
        ge=0.0,
        le=1.0,
        description="weight of a pixel without a return as evidence that its ray passed the "
        "face (pockets into darkness); a measured sample weighs 1",
    )
    ignore_below_m: float = Field(
        0.025, ge=0.0, description="rows this close to the floor are not scored (floor noise)"
    )
    pixels_per_cell: float = Field(
        2.0,
        ge=0.0,
        description="near faces of a depth image are sampled every k-th row and column, with "
        "k the largest stride that keeps this many pixels per grid cell along each axis at "
        "the face's nearest point; 0 samples every pixel",
    )


class WidthGateConfig(_Section):
    """Stage 7: measured face width against the type's."""

    tolerance_m: float = Field(0.10, ge=0.0, description="largest width mismatch")


class PoseConfig(_Section):
    """Stage 8: pose refit on the block/stringer zones and the yaw consistency check."""

    max_yaw_disagreement_deg: float = Field(5.0, gt=0.0)
    iterations: int = Field(3, ge=1, le=20, description="reweighting rounds of the refit")
    refine_lateral: bool = Field(True, description="sub-cell lateral refinement on column edges")
    min_column_support: float = Field(
        0.6, ge=0.0, le=1.0, description="share of column samples on the final plane"
    )
    min_pocket_opening: float = Field(
        0.5, ge=0.0, le=1.0, description="share of pocket samples seen through at the final pose"
    )


class DetectorConfig(_Section):
    """All stages of the detector."""

    points: PointsConfig = Field(default_factory=PointsConfig)
    floor: FloorConfig = Field(default_factory=FloorConfig)
    band: BandConfig = Field(default_factory=BandConfig)
    cluster: ClusterConfig = Field(default_factory=ClusterConfig)
    outliers: OutlierConfig = Field(default_factory=OutlierConfig)
    face: FaceConfig = Field(default_factory=FaceConfig)
    template: TemplateConfig = Field(default_factory=TemplateConfig)
    width_gate: WidthGateConfig = Field(default_factory=WidthGateConfig)
    pose: PoseConfig = Field(default_factory=PoseConfig)
    max_detections: int = Field(20, ge=1)

    @classmethod
    def from_yaml(cls, path: str | Path) -> DetectorConfig:
        """Load a config from YAML; errors name the file and the field."""
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except OSError as e:
            raise ValueError(f"{path}: cannot read config: {e.strerror or e}") from None
        except yaml.YAMLError as e:
            raise ValueError(f"{path}: not valid YAML: {e}") from None
        return cls.from_dict(data, where=str(path))

    @classmethod
    def from_dict(cls, data: Any, where: str = "config") -> DetectorConfig:
        if not isinstance(data, dict):
            raise ValueError(f"{where}: expected a mapping of stage sections")
        try:
            return cls.model_validate(data)
        except ValidationError as e:
            msgs = []
            for err in e.errors():
                loc = ".".join(str(x) for x in err["loc"])
                msgs.append(f"{loc}: {err['msg']}")
            raise ValueError(f"{where}: invalid config: " + "; ".join(msgs)) from None

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)
