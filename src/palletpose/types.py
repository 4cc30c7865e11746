"""Value types shared by the core, the adapters and the tools.

Frames follow ``CONVENTIONS.md``: the camera optical frame (x right, y down, z forward) for
depth images and camera-frame clouds; transforms are named ``T_target_source``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CameraIntrinsics",
    "DepthFrame",
    "Detection",
    "DetectionResult",
    "FloorEstimate",
    "PointCloudFrame",
    "Rejection",
]

FloatArray = NDArray[np.floating[Any]]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a depth image, with optional plumb_bob distortion.

    ``distortion`` holds (k1, k2, p1, p2, k3) as in ROS ``camera_info``; all zeros means the
    image is rectified.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(
                f"intrinsics: width and height must be positive, got {self.width}x{self.height}"
            )
        for name in ("fx", "fy"):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value <= 0:
                raise ValueError(
                    f"intrinsics: {name} must be a positive finite number, got {value}"
                )
        for name in ("cx", "cy"):
            value = float(getattr(self, name))
            if not np.isfinite(value):
                raise ValueError(f"intrinsics: {name} must be finite, got {value}")
        if not -self.width <= self.cx <= 2 * self.width:
            raise ValueError(f"intrinsics: cx={self.cx} lies far outside the {self.width}-px image")
        if not -self.height <= self.cy <= 2 * self.height:
            raise ValueError(
                f"intrinsics: cy={self.cy} lies far outside the {self.height}-px image"
            )
        d = tuple(float(x) for x in self.distortion)
        if len(d) not in (4, 5, 8) and len(d) != 0:
            raise ValueError(
                f"intrinsics: distortion must have 4, 5 or 8 plumb_bob coefficients, got {len(d)}"
            )
        if not all(np.isfinite(d)):
            raise ValueError("intrinsics: distortion coefficients must be finite")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        object.__setattr__(self, "distortion", (*d, *([0.0] * (5 - len(d))))[: max(5, len(d))])

    @property
    def K(self) -> FloatArray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @functools.cached_property
    def is_distorted(self) -> bool:
        # Cached (the fields are frozen): every candidate's evidence asks.
        return any(abs(c) > 0.0 for c in self.distortion)

    @property
    def hfov_deg(self) -> float:
        return float(np.degrees(2 * np.arctan(self.width / (2 * self.fx))))

    def scaled(self, factor: float) -> CameraIntrinsics:
        """Intrinsics of the same camera at ``factor`` times the resolution."""
        return CameraIntrinsics(
            width=round(self.width * factor),
            height=round(self.height * factor),
            fx=self.fx * factor,
            fy=self.fy * factor,
            cx=(self.cx + 0.5) * factor - 0.5,
            cy=(self.cy + 0.5) * factor - 0.5,
            distortion=self.distortion,
        )


@dataclass
class DepthFrame:
    """One depth image in metres (H×W) with its intrinsics.

    Pixels that are NaN, inf, zero or negative carry no measurement.
    ``T_base_camera`` (4×4), when known, is the camera mount: it maps camera optical
    coordinates into the robot base frame (z up, floor z = 0).
    """

    depth: FloatArray
    intrinsics: CameraIntrinsics
    T_base_camera: FloatArray | None = None
    stamp_ns: int | None = None
    source: str | None = None


@dataclass
class PointCloudFrame:
    """An unorganized (N×3) or organized (H×W×3) cloud in metres.

    ``frame`` says how the cloud's axes relate to gravity: ``"optical"`` (y down, z forward,
    the default for camera clouds) or ``"z_up"`` (a base or lidar frame). ``viewpoint`` is the
    sensor origin in cloud coordinates (the origin by default), used to reason along rays.
    NaN rows carry no measurement.
    """

    points: FloatArray
    frame: str = "optical"
    T_base_cloud: FloatArray | None = None
    viewpoint: tuple[float, float, float] = (0.0, 0.0, 0.0)
    stamp_ns: int | None = None
    source: str | None = None


@dataclass
class FloorEstimate:
    """The floor (or reference) plane in the input frame: ``normal · p + offset = height``.

    ``normal`` is the unit up direction; a point's height above the floor is
    ``normal @ p + offset``.
    """

    normal: FloatArray
    offset: float
    source: (
        str  # "mount", "fitted", "tracked" (floor.track), "held" (tracked, out of view) or "given"
    )
    inliers: int = 0
    rms_m: float = 0.0
    camera_height_m: float = 0.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0

    def height(self, points: FloatArray) -> FloatArray:
        return points @ self.normal + self.offset

    def to_dict(self) -> dict[str, Any]:
        return {
            "normal": [round(float(x), 6) for x in self.normal],
            "offset": round(float(self.offset), 6),
            "source": self.source,
            "inliers": int(self.inliers),
            "rms_m": round(float(self.rms_m), 5),
            "camera_height_m": round(float(self.camera_height_m), 4),
            "pitch_deg": round(float(self.pitch_deg), 3),
            "roll_deg": round(float(self.roll_deg), 3),
        }


@dataclass
class Rejection:
    """Why a candidate was dropped: the stage, the measured value and the threshold."""

    stage: str
    reason: str
    value: float | None = None
    threshold: float | None = None
    candidate: int | None = None
    center: tuple[float, float, float] | None = None
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"stage": self.stage, "reason": self.reason}
        if self.candidate is not None:
            out["candidate"] = self.candidate
        if self.value is not None:
            out["value"] = _round(self.value)
        if self.threshold is not None:
            out["threshold"] = _round(self.threshold)
        if self.center is not None:
            out["center"] = [_round(x) for x in self.center]
        if self.details:
            out["details"] = {k: _jsonable(v) for k, v in self.details.items()}
        return out


@dataclass
class Detection:
    """One pallet face with its pose, in the frame of the input data."""

    pallet_type: str
    face: str  # "short" or "long" (or "face" for a generic, size-agnostic match)
    score: float
    face_center: FloatArray
    face_normal: FloatArray
    floor_normal: FloatArray
    yaw_deg: float
    face_width_m: float
    T_camera_pallet: FloatArray
    pockets: FloatArray  # K×3 centres of the fork openings
    diagnostics: dict[str, Any] = field(default_factory=dict)

    def to_dict(self, *, diagnostics: bool = True) -> dict[str, Any]:
        out: dict[str, Any] = {
            "pallet_type": self.pallet_type,
            "face": self.face,
            "score": round(float(self.score), 4),
            "face_center": [round(float(x), 5) for x in self.face_center],
            "face_normal": [round(float(x), 6) for x in self.face_normal],
            "yaw_deg": round(float(self.yaw_deg), 3),
            "face_width_m": round(float(self.face_width_m), 4),
            "T_camera_pallet": [[round(float(x), 6) for x in row] for row in self.T_camera_pallet],
            "pockets": [[round(float(x), 5) for x in p] for p in self.pockets],
        }
        if diagnostics and self.diagnostics:
            out["diagnostics"] = {k: _jsonable(v) for k, v in self.diagnostics.items()}
        return out


@dataclass
class DetectionResult:
    """Everything one ``detect`` call found, with its diagnostics."""

    detections: list[Detection]
    rejected: list[Rejection]
    floor: FloorEstimate | None
    timings_ms: dict[str, float]
    candidates: int = 0
    warnings: list[str] = field(default_factory=list)

    @property
    def best(self) -> Detection | None:
        """The detection to act on: the highest score, nearer first on ties."""
        if not self.detections:
            return None
        return max(self.detections, key=lambda d: (d.score, -float(np.linalg.norm(d.face_center))))

    def to_record(
        self, source: str | None = None, stamp_ns: int | None = None, *, diagnostics: bool = False
    ) -> dict[str, Any]:
        """The JSON Lines record of ``CONVENTIONS.md``."""
        rec: dict[str, Any] = {
            "source": source,
            "stamp_ns": stamp_ns,
            "detections": [d.to_dict(diagnostics=diagnostics) for d in self.detections],
            "timing_ms": {k: round(float(v), 3) for k, v in self.timings_ms.items()},
        }
        if diagnostics:
            rec["floor"] = self.floor.to_dict() if self.floor is not None else None
            rec["rejected"] = [r.to_dict() for r in self.rejected]
            if self.warnings:
                rec["warnings"] = list(self.warnings)
        return rec


def _round(x: float) -> float:
    return round(float(x), 5)


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return [_jsonable(x) for x in v.tolist()]
    if isinstance(v, (np.floating, float)):
        return round(float(v), 5)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    return v
