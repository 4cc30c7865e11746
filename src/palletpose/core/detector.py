"""The pallet detector: one call per frame, no I/O.

``PalletDetector(config).detect(frame)`` runs the stages in order — points, floor, height
band and range, voxels, clusters, outlier removal, face-normal RANSAC, template matching,
width gate, pose refit with the yaw check — and returns every detection with its pose, every
rejected candidate with the stage, value and threshold that dropped it, the floor, and the
time each stage took.
"""

from __future__ import annotations

import functools
import itertools
import time
from collections.abc import Callable, Iterator
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from palletpose.catalogue import FaceTemplate, PalletType, get_pallet_type, load_catalogue
from palletpose.config import DetectorConfig
from palletpose.core import _kernels as _k
from palletpose.core.band import LevelFrame, VoxelSet, band_points, level_frame_at, voxelize
from palletpose.core.clustering import Cluster, cluster_voxels
from palletpose.core.face_plane import (
    FACE_FIT_MAX_H,
    FacePlane,
    face_threshold,
    fit_face_planes_each,
    fit_face_planes_packed,
    fit_line_lsq,
)
from palletpose.core.floor import (
    FloorFitError,
    FloorNoise,
    TrackLost,
    estimate_floor,
    track_floor,
)
from palletpose.core.outliers import low_voxels_kept
from palletpose.core.points import PreparedFrame, prepare_frame
from palletpose.core.pose import (
    FINE_BIN,
    EdgeFit,
    PlaneRefit,
    _shifts,
    _yaw_change,
    column_cores,
    column_mask,
    edge_window,
    fit_lateral_offset,
    lateral_band,
    measure_outer_edges,
    refit_plane,
)
from palletpose.core.roi import FAR_M, FrameCache, gather_evidence
from palletpose.core.seeding import fresh_generator, fresh_words
from palletpose.core.template import (
    GENERIC_WIDTH_M,
    Evidence,
    EvidenceGrid,
    FaceFrame,
    RailGap,
    TemplateMatch,
    ViewSmear,
    classified_grid,
    classify,
    generic_template,
    load_rare_kernels,
    match_at,
    match_templates,
    prepare_kernels,
    rail_gap,
    run_arrays,
)
from palletpose.geometry import cross3, yaw_deg_of
from palletpose.types import (
    DepthFrame,
    Detection,
    DetectionResult,
    FloorEstimate,
    PointCloudFrame,
    Rejection,
)

__all__ = ["PalletDetector", "detect"]

F64 = NDArray[np.float64]
_GRID_H_MAX = 0.20  # m of face grid above the reference: every catalogue face plus margin
_FACE_POLISH_MAX_H = 0.12  # crossings below the top of the lowest catalogue face
# A refit that turns the face by more than this took another surface (polish, overlap).
_COS_10_DEG = float(np.cos(np.radians(10.0)))
_CATALOGUE_WIDTH_FIT_M = 0.06  # measured width off the type's by more: try the generic reading
_ON_DETECTED_SHARE = 0.8  # a plane this much inside a detected pallet is that pallet
# The body counted for that starts this far in front of the face: a ToF or stereo face shows
# a parallel layer of voxels 4-10 cm in front of it (flying pixels, noise), which the face
# RANSAC leaves as a plane of its own; examined, it only finds the same face again.
_ON_DETECTED_FRONT_M = 0.12
# Template agreement of a detection that settles its body's planes (the default acceptance
# score; 0.9 before): on the bench, grid, range, wall, protocol and real frames no weaker
# plane inside an accepted reading whose width fits its type gave a better one.
_SETTLED_SCORE = 0.8
_OVERLAP_SHARE = 0.2  # coplanar faces overlapping sideways by more of the narrower: one face
_RAIL_GAP_M = 0.05  # see-through across a full-width board: the face has ended there
# A weaker plane of a cluster parallel to a stronger one that was rejected, within this angle
# and offset, whose voxels are spread (no face-wide window holds this share of them) and
# sparse (fewer than this many a voxel column of its span) is that plane's depth-noise fringe.
_FRINGE_MAX_ANGLE_COS = float(np.cos(np.radians(4.0)))
_FRINGE_MAX_OFFSET_M = 0.15
_FRINGE_WINDOW_SHARE = 0.75
_FRINGE_COLUMN_DENSITY = 0.8
_OPENING_BANDS = ((0.03, 0.05), (0.05, 0.09))  # m above the base: where every pocket is open
_MIN_VOXEL_GAP_M = 0.07  # narrowest pocket any template has (half pallet 0.15) less voxels


def _settles_face(d: Detection) -> bool:
    """A detection sure enough that planes inside its body need no examination."""
    if d.score < _SETTLED_SCORE:
        return False
    nominal = d.diagnostics.get("nominal_width_m", d.face_width_m)
    return not d.diagnostics.get("width_measured") or (
        abs(d.face_width_m - nominal) <= _CATALOGUE_WIDTH_FIT_M
    )


def _deepest_alike(types: list[PalletType]) -> dict[tuple[str, str], float]:
    """For each (type, face): the largest depth among the faces that look the same head-on
    (same outline, pockets and solid raster at 2 mm)."""

    def look(t: PalletType, f: str) -> tuple:
        ft = t.faces[f]
        s_edges = np.arange(-ft.width / 2, ft.width / 2 + 1e-9, 0.002)
        h_edges = np.arange(0.0, ft.height + 1e-9, 0.002)
        raster = np.round(ft.raster(s_edges, h_edges), 3)
        return (round(ft.width, 4), round(ft.height, 4), raster.tobytes())

    faces = [(t, f) for t in types for f in ("short", "long")]
    looks = {(t.name, f): look(t, f) for t, f in faces}
    deepest: dict[tuple, float] = {}
    for t, f in faces:
        key = looks[(t.name, f)]
        deepest[key] = max(deepest.get(key, 0.0), t.face_depth(f))
    return {(t.name, f): deepest[looks[(t.name, f)]] for t, f in faces}


def _grid_rows(cell: float) -> int:
    """Rows of the evidence grid (``template.evidence_grid`` up to ``_GRID_H_MAX``)."""
    return max(1, int(np.ceil(_GRID_H_MAX / cell)))


class _Centre:
    """A candidate's centre in the input frame, computed when a rejection first needs it:
    most candidates are rejected without one (or detected) and it costs a transform each."""

    def __init__(
        self,
        lf: LevelFrame,
        level_point: Callable[[], F64],
        compiled: Callable[[], tuple[float, float, float]] | None = None,
    ) -> None:
        self._lf = lf
        self._level_point = level_point
        # The same point in one compiled call where numba is (level point and transform).
        self._compiled = compiled if _k.HAVE_NUMBA else None
        self._value: tuple[float, float, float] | None = None

    @classmethod
    def of_face(cls, lf: LevelFrame, face: FaceFrame, s: float, h: float) -> _Centre:
        """The centre ``face.point(s, h)``."""

        def compiled() -> tuple[float, float, float]:
            n0, n1 = face.normal.tolist()
            o0, o1 = face.origin_ab.tolist()
            x, y, z = _k.face_point_from_level(
                n0, n1, o0, o1, float(face.reference), float(s), float(h), lf.rows,
                float(lf.offset),
            )  # fmt: skip
            return float(x), float(y), float(z)

        return cls(lf, lambda: face.point(s, h), compiled)

    @classmethod
    def of_voxels(cls, lf: LevelFrame, cent: NDArray[np.float32]) -> _Centre:
        """The centre of the voxels ``cent`` (their float32 mean)."""
        compiled = None
        if cent.dtype == np.float32 and cent.ndim == 2 and cent.shape[1] == 3:

            def compiled() -> tuple[float, float, float]:
                x, y, z = _k.voxel_mean_from_level(cent, lf.rows, float(lf.offset))
                return float(x), float(y), float(z)

        return cls(lf, lambda: _voxel_mean(cent), compiled)

    def __call__(self) -> tuple[float, float, float]:
        if self._value is None:
            if self._compiled is not None:
                self._value = self._compiled()
            else:
                self._value = self._lf.point_from_level(self._level_point())
        return self._value


class _Stage:
    """One timed span of a stage (a plain class: a ``contextmanager`` generator costs
    several times as much, on ~50 spans a frame)."""

    __slots__ = ("_ms", "_name", "_t")

    def __init__(self, ms: dict[str, float], name: str) -> None:
        self._ms = ms
        self._name = name
        self._t = 0.0

    def __enter__(self) -> None:
        self._t = time.perf_counter()

    def __exit__(self, *exc: object) -> None:
        ms = self._ms
        ms[self._name] = ms.get(self._name, 0.0) + 1000.0 * (time.perf_counter() - self._t)


class _Timer:
    def __init__(self) -> None:
        self.ms: dict[str, float] = {}

    def stage(self, name: str) -> _Stage:
        return _Stage(self.ms, name)


class PalletDetector:
    """Find pallet faces in depth frames or clouds and estimate their pose.

    The detector holds its configuration and the face templates. ``detect`` has no side
    effects, so one instance can serve a stream frame after frame, unless ``floor.track`` is
    on: the detector then keeps the last floor it found and refines it on the next frame
    (frames of one moving camera). ``reset()`` forgets it; so does a frame of another size
    or kind.
    """

    def __init__(self, config: DetectorConfig | None = None) -> None:
        self.config = config or DetectorConfig()
        extra: dict[str, PalletType] = {}
        if self.config.template.catalogue_file:
            extra = load_catalogue(self.config.template.catalogue_file)
        names = list(self.config.template.types) + [
            n for n in extra if n not in self.config.template.types
        ]
        self.pallet_types: list[PalletType] = []
        for name in names:
            t = get_pallet_type(name, extra)
            if t not in self.pallet_types:
                self.pallet_types.append(t)
        self.templates: list[FaceTemplate] = [
            t.faces[f] for t in self.pallet_types for f in ("short", "long") if t.faces[f].pockets
        ]
        self._types_by_name = {t.name: t for t in self.pallet_types}
        # A window as wide as the widest face (and a margin) holds a face's voxels.
        self._fringe_window = max((t.width for t in self.templates), default=1.22) + 0.03
        self._depth_by_face = _deepest_alike(self.pallet_types)
        # Scoring kernels for every view level up front (~0.2 s once per process and template
        # set): the first frames at a new viewing angle would otherwise each pay for theirs.
        tc = self.config.template
        prepare_kernels(self.templates, tc.cell_m, _grid_rows(tc.cell_m), tc.ignore_below_m)
        load_rare_kernels(self.templates, tc, _grid_rows(tc.cell_m))
        self.reset()

    def reset(self) -> None:
        """Forget the tracked floor (``floor.track``): the next frame's floor is fitted."""
        self._floor_prior: FloorEstimate | None = None
        self._floor_noise = FloorNoise(0.0, 0.0)
        self._floor_key: tuple | None = None
        self._floor_held = 0

    def _depth_of(self, d: Detection) -> float:
        """Depth of the pallet behind a detected face (its size along the fork direction).

        Types whose faces look the same head-on (EPAL and ISO 1200×1000 long faces) cannot
        be told apart from the front, so the deepest of them bounds the body."""
        t = self._types_by_name.get(d.pallet_type)
        if t is None:
            return 0.8  # generic face: assume the shallower standard depth
        return self._depth_by_face.get((t.name, d.face), t.face_depth(d.face))

    # ------------------------------------------------------------------ public API
    def detect(self, frame: DepthFrame | PointCloudFrame) -> DetectionResult:
        """Detect pallets in one frame. Raises ``ValueError`` only for malformed input."""
        cfg = self.config
        timer = _Timer()
        t_start = time.perf_counter()
        rejected: list[Rejection] = []
        warnings: list[str] = []
        with timer.stage("points"):
            prep = prepare_frame(frame, cfg.points)
        if not prep.has_valid(3):
            warnings.append("frame holds no valid depth")
            return self._result([], rejected, None, timer, t_start, 0, warnings)
        with timer.stage("floor"):
            try:
                floor, noise = self._floor(prep, warnings)
            except FloorFitError as e:
                rejected.append(Rejection("floor", str(e)))
                return self._result([], rejected, None, timer, t_start, 0, warnings)
        lf, vp_level = level_frame_at(floor, prep.forward, prep.viewpoint)
        with timer.stage("band"):
            band = band_points(prep, floor, noise, lf, cfg.points, cfg.band)
        with timer.stage("voxels"):
            vox = voxelize(band, cfg.cluster)
        with timer.stage("clusters"):
            clusters, rej = cluster_voxels(vox, cfg.cluster)
            rejected.extend(rej)
        cache = FrameCache(prep, lf)
        detections: list[Detection] = []
        vp_ab32 = vp_level[:2].astype(np.float32)
        with timer.stage("outliers"):
            voxel_sets, packed, voxels_packed = _face_voxels_each(vox, clusters, cfg, vp_ab32)
        planes_packed: list = []
        with timer.stage("face_ransac"):
            # Every candidate's search in turn from the one generator (one compiled call,
            # drawing from its state words).
            if packed is not None:
                words = fresh_words(cfg.face.seed, "face")
                fits = fit_face_planes_packed(
                    *packed, vp_level[:2], cfg.face, words, arrays=planes_packed
                )
            else:
                fits = fit_face_planes_each(
                    [v[3] for v in voxel_sets], [v[4] for v in voxel_sets], vp_level[:2],
                    cfg.face, fresh_generator(cfg.face.seed, "face"),
                )  # fmt: skip
        # Every plane's voxels, reference and span in one compiled call (the values
        # plane_members and _plane_span give it one by one).
        sets = _plane_sets(voxels_packed, planes_packed)
        if sets is not None:
            pc_all, refs_q, spans_q, fb_q = sets
        q = -1  # the plane's index among all
        for cl, (cent, refs, idx_keep, *_), (planes, notes) in zip(
            clusters, voxel_sets, fits, strict=True
        ):
            center = _Centre.of_voxels(lf, cent)
            for reason, value, thr in notes:
                rejected.append(Rejection("face_ransac", reason, value, thr, cl.index, center()))
            in_cluster: list[Detection] = []
            rejected_planes: list[FacePlane] = []  # examined here and not detected
            for plane in planes:
                q += 1
                span = None
                if sets is not None and refs_q[q] == refs_q[q]:  # (NaN: no inliers)
                    plane_cent = pc_all[fb_q[q] : fb_q[q + 1]]
                    ref = refs_q[q]
                    span = spans_q[q]
                elif (
                    _k.HAVE_NUMBA and len(plane.inliers) and cent.dtype == refs.dtype == np.float32
                ):
                    members, plane_cent, ref = _k.plane_members(cent, refs, idx_keep, plane.inliers)
                    ref = float(ref)
                else:
                    members = idx_keep[plane.inliers]
                    plane_cent = cent[members]
                    ref = _median(refs, members)
                fringe = _noise_fringe(
                    plane, plane_cent, rejected_planes, self._fringe_window, cfg.cluster.voxel_m
                )
                if fringe is not None:
                    rejected.append(
                        Rejection(
                            "face_ransac",
                            "plane is the depth-noise fringe of a stronger parallel plane"
                            " (share of its voxels in the densest face-wide window)",
                            fringe,
                            _FRINGE_WINDOW_SHARE,
                            cl.index,
                            center(),
                        )
                    )
                    continue
                settled = [d for d in in_cluster if _settles_face(d)]
                if settled:
                    # Weaker planes of a cluster are mostly a detected pallet's own block
                    # sides and inner rows; examining them again costs a full face. Only a
                    # confident reading settles them: a doubtful one (a catalogue type whose
                    # width misfits, a low score) leaves room for a better one on them.
                    share = self._share_on_detected(lf, plane_cent, settled)
                    if share >= _ON_DETECTED_SHARE:
                        rejected.append(
                            Rejection(
                                "face_ransac",
                                "plane lies on a pallet already detected (share of its voxels)",
                                share,
                                _ON_DETECTED_SHARE,
                                cl.index,
                                center(),
                            )
                        )
                        continue
                dets, rejs = self._examine_plane(
                    cache, lf, vp_level, plane, plane_cent, ref, cl.index, timer, prep.forward,
                    span,
                )  # fmt: skip
                # Planes come strongest first; a weaker plane through the same face (a side,
                # a slant across the blocks) must not replace the face it cuts.
                for d in dets:
                    if all(np.linalg.norm(d.face_center - o.face_center) > 0.3 for o in in_cluster):
                        in_cluster.append(d)
                if not dets:
                    rejected_planes.append(plane)
                rejected.extend(rejs)
            detections.extend(in_cluster)
        detections = _suppress_inside(_suppress_duplicates(detections), self._depth_of)
        detections = _suppress_overlapping(detections)
        detections = detections[: cfg.max_detections]
        return self._result(detections, rejected, floor, timer, t_start, len(clusters), warnings)

    def _floor(self, prep: PreparedFrame, warnings: list[str]) -> tuple[FloorEstimate, FloorNoise]:
        """The frame's floor: as :func:`estimate_floor` gives it, or with ``floor.track`` on,
        refined from the previous frame's. When too little floor is near that one (docking up
        close to a load, an occluder), it is held as it was for up to ``track_hold_frames``
        frames: a fresh fit on a view without floor finds another plane. When the floor moved
        more than a frame's step, or the hold runs out, it is fitted afresh."""
        fc = self.config.floor
        if not fc.track:
            return estimate_floor(prep, fc)
        shape = prep.depth.shape if prep.depth is not None else None
        key = (prep.organized, shape, prep.intrinsics)
        mounted = fc.mode == "mount" or (fc.mode == "auto" and prep.T_base_input is not None)
        prior = self._floor_prior if self._floor_key == key and not mounted else None
        if prior is not None:
            got = track_floor(prep, fc, prior)
            if not isinstance(got, TrackLost):
                self._floor_prior, self._floor_noise, self._floor_held = got[0], got[1], 0
                return got
            if got.out_of_view and self._floor_held < fc.track_hold_frames:
                self._floor_held += 1
                warnings.append(
                    f"floor out of view ({got.reason}): holding the previous floor"
                    f" ({self._floor_held} of {fc.track_hold_frames} frames)"
                )
                return replace(prior, source="held", inliers=0), self._floor_noise
            warnings.append(f"floor track lost: {got.reason}; fitted afresh")
        self.reset()
        floor, noise = estimate_floor(prep, fc)
        if floor.source == "fitted":
            self._floor_prior, self._floor_noise, self._floor_key = floor, noise, key
        return floor, noise

    def _share_on_detected(
        self, lf: LevelFrame, cent_level: NDArray[np.float32], dets: list[Detection]
    ) -> float:
        """Share of the voxels that lie in the body of one of ``dets`` (pallet frame box)."""
        if _k.HAVE_NUMBA and cent_level.dtype == np.float32 and cent_level.flags.c_contiguous:
            # _in_body's bounds, as it computes them; the boxes in one compiled pass.
            return float(
                _k.body_share(
                    cent_level,
                    np.ascontiguousarray(lf.rows, dtype=np.float64),
                    float(lf.offset),
                    np.array([d.T_camera_pallet for d in dets], dtype=np.float64),
                    -_ON_DETECTED_FRONT_M,
                    np.array([self._depth_of(d) + 0.05 for d in dets]),
                    np.array([d.face_width_m / 2 + 0.05 for d in dets]),
                )
            )
        pts = lf.from_level(cent_level.astype(np.float64))
        on = np.zeros(len(pts), dtype=bool)
        for d in dets:
            # From in front of the face: the face's own voxels belong to it too.
            on |= _in_body(pts, d, self._depth_of(d), front=-_ON_DETECTED_FRONT_M)
        return float(on.mean()) if len(on) else 0.0

    # ------------------------------------------------------------------ stages per face
    def _examine_plane(
        self,
        cache: FrameCache,
        lf: LevelFrame,
        vp_level: F64,
        plane: FacePlane,
        inlier_cent: NDArray[np.float32],
        ref: float,
        cluster: int,
        timer: _Timer,
        forward: F64,
        span: list[float] | None = None,
    ) -> tuple[list[Detection], list[Rejection]]:
        cfg = self.config
        tc = cfg.template
        if span is None:
            origin, s_min, s_max, s_mid, gap = _plane_span(plane, inlier_cent, ref)
        else:  # (origin a, b, s_min, s_max, s_mid, gap), as _plane_span gives them
            origin = np.array(span[:2])
            s_min, s_max, s_mid, gap = span[2:]
        face = FaceFrame(plane.normal.astype(np.float64), float(plane.offset), origin, ref)
        # Evidence a little beyond the face's voxels (for its outer edges); templates may
        # hang out of that range, where the cells count as unobserved.
        s_lo = s_min - 0.15
        s_hi = s_max + 0.15
        # Bound now: the face is polished below, and the centre is that of the RANSAC face.
        center = _Centre.of_face(lf, face, s_mid, 0.07)
        if gap < _MIN_VOXEL_GAP_M:
            return [], [
                Rejection(
                    "template",
                    "no opening along the face in the pocket band (voxel pre-check, m)",
                    gap,
                    _MIN_VOXEL_GAP_M,
                    cluster,
                    center(),
                )
            ]
        with timer.stage("evidence"):
            # The face's voxels lie within the inlier band of its plane: no nearer than this.
            near_bound = abs(float(plane.normal @ vp_level[:2]) + plane.offset) - max(
                cfg.face.inlier_m, cfg.face.inlier_max_m
            )
            stride = _evidence_stride(cache.frame, inlier_cent, vp_level, tc, near_bound)
            polish = (
                float(tc.ignore_below_m),
                _FACE_POLISH_MAX_H,
                float(s_min - 0.05),
                float(s_max + 0.05),
                float(tc.solid_min_m / tc.solid_sigma),
                _COS_10_DEG,
            )
            fused = _face_evidence_compiled(cache, face, vp_level, s_lo, s_hi, stride, cfg, polish)
            if fused is not None:
                ev, face, sigma, grid, opening = fused
            else:
                ev = gather_evidence(
                    cache, face, vp_level, s_lo, s_hi, _GRID_H_MAX, stride, thresholds_of=cfg.face
                )
                # No-return pixels sit far along their rays: their range says nothing, and
                # they take the median threshold of the others.
                t_model, t_med = (
                    ev.thresholds if ev.thresholds is not None else _sample_thresholds(ev, cfg.face)
                )
                # The RANSAC plane comes from 2 cm voxels: polish it on the full-resolution
                # samples low on the face before classifying against a noise-sized band.
                face, sigma = polish_plane(
                    ev, face, t_model, vp_level, polish[0], polish[4], polish[2:4], t_med
                )
                ev = ev.recross(vp_level, face)
                grid = classified_grid(
                    ev, sigma, tc.missing_through_weight, s_lo, s_hi, _GRID_H_MAX, tc.cell_m
                )
                opening = _widest_opening(grid)
            t_solid = np.float32(tc.solid_sigma * sigma)  # the solid band, one width per face
            view = view_smear(face, vp_level, sigma, s_mid=s_mid)
        if opening < _MIN_VOXEL_GAP_M:
            return [], [
                Rejection(
                    "template",
                    "no pocket seen through between solid columns (evidence pre-check, m)",
                    opening,
                    _MIN_VOXEL_GAP_M,
                    cluster,
                    center(),
                )
            ]
        with timer.stage("template"):
            accepted, failed = match_templates(grid, self.templates, tc, view=view)
        rejected: list[Rejection] = []
        detections: list[Detection] = []

        def reject_template(m: TemplateMatch) -> Rejection:
            return Rejection(
                "template",
                m.reason,
                m.value,
                m.threshold,
                cluster,
                center(),
                {
                    "type": m.template.pallet_type,
                    "face": m.template.face,
                    "agreement": m.agreement,
                    "coverage": m.coverage,
                },
            )

        def rail_gap_of(cand: TemplateMatch) -> RailGap:
            gap = rail_gap(grid, cand.template, cand.s_center, tc.ignore_below_m)
            if gap.width >= _RAIL_GAP_M:
                rejected.append(
                    reject_template(
                        replace(
                            cand,
                            reason="the face's full-width boards are seen through from its end"
                            " (widest open run, m)",
                            value=gap.width,
                            threshold=_RAIL_GAP_M,
                        )
                    )
                )
            return gap

        def snapped(cand: TemplateMatch, gap: RailGap) -> TemplateMatch | None:
            """``cand``'s template moved to end where the face does, if it passes there."""
            t = cand.template
            moved = match_at(grid, t, gap.face_end - gap.side * t.width / 2, tc, view)
            if not moved.passed or moved.coverage < tc.min_coverage:
                return None
            if rail_gap(grid, t, moved.s_center, tc.ignore_below_m).width >= _RAIL_GAP_M:
                return None
            return moved

        def try_pose(m: TemplateMatch) -> bool:
            # Placements whose boards run on past the face's end (one block period off on a
            # face partly out of view) are dropped; if none of the others holds, they are
            # tried again moved to end where the face does.
            off: list[tuple[TemplateMatch, RailGap]] = []

            def holding() -> Iterator[TemplateMatch]:
                # Lazily: alternatives are judged only when the ones before them failed.
                for cand in [m, *m.alternatives]:
                    gap = rail_gap_of(cand)
                    if gap.width < _RAIL_GAP_M:
                        yield cand
                    else:
                        off.append((cand, gap))
                for cand, gap in off:
                    moved = snapped(cand, gap)
                    if moved is not None:
                        yield moved

            for cand in holding():
                with timer.stage("pose"):
                    det, rej = self._pose(
                        ev,
                        face,
                        cand,
                        t_solid,
                        vp_level,
                        lf,
                        plane,
                        cluster,
                        center,
                        forward,
                        sigma,
                    )
                if det is not None:
                    detections.append(det)
                    return True
                if rej is not None:
                    rejected.append(rej)
            return False

        for m in accepted:
            try_pose(m)
        if tc.generic and not _generic_discarded(detections, face, lf, grid):
            # Size-agnostic faces where no catalogue type survived every gate.
            with timer.stage("template"):
                generic = generic_template(grid, tc)
            for gt, s_center in generic:
                # Catalogue detections whose span overlaps this reading's (as the final
                # overlap suppression judges it): the generic reading is for faces no type
                # explains, and on a face partly out of view it sees only a part.
                overlapping = [
                    d
                    for d in detections
                    if (d.face_width_m + gt.width) / 2 - abs(float(lf_s(d, face, lf)) - s_center)
                    > _OVERLAP_SHARE * min(d.face_width_m, gt.width)
                ]
                # A catalogue type whose measured width is off its own by more than a few
                # centimetres, on a face whose generic reading has about that measured width,
                # is a non-standard pallet: its pockets are where the data shows them.
                misfit = [
                    d
                    for d in overlapping
                    if d.diagnostics.get("width_measured")
                    and abs(d.face_width_m - d.diagnostics.get("nominal_width_m", d.face_width_m))
                    > _CATALOGUE_WIDTH_FIT_M
                    and abs(gt.width - d.face_width_m)
                    < abs(d.diagnostics.get("nominal_width_m", d.face_width_m) - d.face_width_m)
                ]
                if overlapping and len(misfit) < len(overlapping):
                    continue
                m = match_at(grid, gt, s_center, tc, view)
                if m.passed:
                    n_before = len(detections)
                    try_pose(m)
                    if len(detections) > n_before:
                        for d in misfit:
                            detections.remove(d)
                else:
                    failed.append(m)
        if not detections:
            rejected.extend(reject_template(m) for m in failed[:2])
        return detections, rejected

    def _pose(
        self,
        ev,
        face: FaceFrame,
        m: TemplateMatch,
        t_solid: float | np.float32,
        vp_level: F64,
        lf: LevelFrame,
        plane: FacePlane,
        cluster: int,
        center: _Centre,
        forward: F64,
        sigma: float,
    ) -> tuple[Detection | None, Rejection | None]:
        cfg = self.config
        tmpl = m.template
        info = {"type": tmpl.pallet_type, "face": tmpl.face}
        # Where numba is, every compiled step in one call; judged below in the steps' order.
        fused = _pose_compiled(
            ev, face, tmpl, m.s_center, t_solid, vp_level, lf, forward, sigma, cfg
        )
        if fused is not None:
            ok, n, off, o, r_sigma, r_count = fused[:6]
            refit = None
            if ok:
                cur = FaceFrame(n, float(off), o, face.reference)
                refit = PlaneRefit(cur, float(r_sigma), int(r_count), _yaw_change(face, cur))
        else:
            refit = refit_plane(
                ev,
                face,
                tmpl,
                m.s_center,
                t_solid,
                vp_level,
                cfg.template.ignore_below_m,
                cfg.pose,
                min_sigma=sigma,
            )
        if refit is None:
            return None, Rejection(
                "pose",
                "too few samples on the columns for the refit",
                0,
                10,
                cluster,
                center(),
                info,
            )
        if abs(refit.yaw_change_deg) > cfg.pose.max_yaw_disagreement_deg:
            return None, Rejection(
                "pose",
                "refit yaw disagrees with the face-normal RANSAC (deg)",
                abs(refit.yaw_change_deg),
                cfg.pose.max_yaw_disagreement_deg,
                cluster,
                center(),
                info,
            )
        f2 = refit.face
        s_c = m.s_center
        if fused is not None:
            ds, prof_rms, n_prof, n_col, n_on, n_pk, n_behind, left, right = fused[6:15]
            s_c += float(ds)
            prof_rms, n_prof = float(prof_rms), int(n_prof)
            support = n_on / n_col if n_col >= 20 else None
            opening = n_behind / n_pk if n_pk >= 20 else None
        else:
            ev2 = ev.recross(vp_level, f2)
            # Tighter solid band for the edges: the measured spread, not the worst-case
            # threshold.
            t_fine = np.minimum(t_solid, np.maximum(0.004, 3.0 * refit.sigma_m))
            solid2, through2 = classify(ev2, t_fine / 3.0, cfg.template.missing_through_weight)
            if cfg.pose.refine_lateral:
                ds, prof_rms, n_prof = fit_lateral_offset(ev2, solid2, through2, tmpl, s_c)
                s_c += ds
            else:
                prof_rms, n_prof = float("nan"), 0
            # Judged against the sensor's noise measured on this face, not the refit's own
            # spread: a wrong model fits its columns loosely.
            support, opening = verify_face(ev2, tmpl, s_c, max(2.5 * sigma, 0.008), cfg.template)
        if support is not None and support < cfg.pose.min_column_support:
            return None, Rejection(
                "pose",
                "the columns are not on the refitted plane (share of column samples)",
                support,
                cfg.pose.min_column_support,
                cluster,
                center(),
                info,
            )
        if opening is not None and opening < cfg.pose.min_pocket_opening:
            return None, Rejection(
                "pose",
                "the pockets are not seen through at the final pose (share of pocket samples)",
                opening,
                cfg.pose.min_pocket_opening,
                cluster,
                center(),
                info,
            )
        if fused is not None:
            edges = EdgeFit(
                None if np.isnan(left) else float(left), None if np.isnan(right) else float(right)
            )
        else:
            edges = measure_outer_edges(
                ev2, solid2, through2, tmpl, s_c, cfg.width_gate.tolerance_m
            )
        width = edges.width(s_c)
        if width is not None and abs(width - tmpl.width) > cfg.width_gate.tolerance_m:
            return None, Rejection(
                "width_gate",
                "measured face width is off the type's (m)",
                width,
                tmpl.width,
                cluster,
                center(),
                {**info, "tolerance_m": cfg.width_gate.tolerance_m},
            )
        # Pose in level coordinates, then in the input frame.
        if fused is not None or _k.HAVE_NUMBA:
            if fused is not None:
                T, pockets, yaw_y, yaw_x = fused[15:]
            else:
                T, pockets, yaw_y, yaw_x = _k.pose_axes(
                    np.asarray(f2.normal, dtype=np.float64),
                    np.asarray(f2.origin_ab, dtype=np.float64),
                    float(f2.reference),
                    float(s_c),
                    tmpl.height / 2,
                    lf.rows,
                    float(lf.offset),
                    _pose_tables(tmpl, cfg)[6],
                    np.asarray(forward, dtype=np.float64),
                )
            # yaw_deg_of's arctan2 and degrees (numpy's, which libm's do not always equal)
            yaw = float(np.degrees(np.arctan2(yaw_y, yaw_x)))
            x, z, c = T[:3, 0].copy(), T[:3, 2].copy(), T[:3, 3].copy()
        else:
            n = f2.normal
            x_l = np.array([-n[0], -n[1], 0.0])
            z_l = np.array([0.0, 0.0, 1.0])
            y_l = cross3(z_l, x_l)
            c_l = f2.point(s_c, tmpl.height / 2)
            x = lf.dir_from_level(x_l)
            y = lf.dir_from_level(y_l)
            z = lf.dir_from_level(z_l)
            c = lf.from_level(c_l[None])[0]
            T = np.eye(4)
            T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, c
            pockets = np.array(
                [c + y * p.center[0] + z * (p.center[1] - tmpl.height / 2) for p in tmpl.pockets]
            ).reshape(-1, 3)
            yaw = yaw_deg_of(x, z, forward)
        det = Detection(
            pallet_type=tmpl.pallet_type,
            face=tmpl.face,
            score=float(m.agreement),
            face_center=c,
            face_normal=-x,
            floor_normal=z,
            yaw_deg=yaw,
            face_width_m=float(width) if width is not None else float(tmpl.width),
            T_camera_pallet=T,
            pockets=pockets,
            diagnostics={
                "coverage": m.coverage,
                "pockets_open": m.pockets_open,
                "columns_solid": m.columns_solid,
                "width_measured": width is not None,
                "plane_sigma_m": refit.sigma_m,
                "refit_samples": refit.samples,
                "refit_yaw_change_deg": refit.yaw_change_deg,
                "profile_rms": prof_rms,
                "column_support": support,
                # The face's blocks/stringers as lateral intervals in the pallet frame (y, m),
                # so that consumers can check a detection against depth without the catalogue.
                **_template_diagnostics(tmpl),
                "pocket_opening": opening,
                "profile_samples": n_prof,
                "face_view_angle_deg": plane.view_angle_deg,
                "cluster": cluster,
            },
        )
        return det, None

    def _result(
        self,
        detections: list[Detection],
        rejected: list[Rejection],
        floor,
        timer: _Timer,
        t_start: float,
        n_candidates: int,
        warnings: list[str],
    ) -> DetectionResult:
        timer.ms["total"] = 1000.0 * (time.perf_counter() - t_start)
        return DetectionResult(detections, rejected, floor, dict(timer.ms), n_candidates, warnings)


def _pose_tables(tmpl: FaceTemplate, cfg: DetectorConfig) -> tuple:
    """The template's arrays and bounds the pose steps pass the compiled calls (kept per
    template and configuration: a template's are built once, not for every pose)."""
    tc, pc = cfg.template, cfg.pose
    key = (id(tmpl), tc.ignore_below_m, cfg.width_gate.tolerance_m, pc.refine_lateral)
    hit = _POSE_TABLES.get(key)
    if hit is not None and hit[0] is tmpl:
        return hit[1]
    lat_h0, lat_h1 = lateral_band(tmpl)
    edge_h0, edge_h1, win, nbin = edge_window(tmpl, cfg.width_gate.tolerance_m)
    table = (
        np.array(column_cores(tmpl), dtype=np.float64).reshape(-1, 2),  # refit_plane's
        np.asarray(tmpl.columns, np.float64).reshape(-1, 2),
        (float(lat_h0), float(lat_h1)),
        *_share_cores(tmpl, tc.ignore_below_m),
        (float(win), nbin, float(edge_h0), float(edge_h1)),
        np.array([p.center for p in tmpl.pockets], dtype=np.float64).reshape(-1, 2),
    )
    if len(_POSE_TABLES) > 256:
        _POSE_TABLES.clear()
    _POSE_TABLES[key] = (tmpl, table)
    return table


_POSE_TABLES: dict[tuple, tuple[FaceTemplate, tuple]] = {}


def _pose_compiled(
    ev, face: FaceFrame, tmpl: FaceTemplate, s_center: float, t_solid, vp_level: F64,
    lf: LevelFrame, forward: F64, sigma: float, cfg: DetectorConfig,
) -> tuple | None:  # fmt: skip
    """``PalletDetector._pose``'s compiled steps in one call (``_kernels.pose_measure``), with
    the arguments the steps one by one pass them; None where those take another path (no
    numba, float64 samples, no samples)."""
    contiguous = ev.level.flags.c_contiguous or ev.level.flags.f_contiguous
    if not (_k.HAVE_NUMBA and len(ev.s) and contiguous):
        return None
    if not (ev.s.dtype == ev.h.dtype == ev.dist.dtype == ev.level.dtype == np.float32):
        return None
    refit_cols, lat_cols, (lat_h0, lat_h1), share_cols, share_pockets, edge, centers = _pose_tables(
        tmpl, cfg
    )
    win, nbin, edge_h0, edge_h1 = edge
    f32 = np.float32
    missing = ev.missing if ev.missing is not None else np.zeros(len(ev.s), bool)
    return _k.pose_measure(
        ev.level, ev.s, ev.h, ev.dist, missing,
        np.asarray(vp_level, dtype=np.float64),
        np.asarray(face.normal, dtype=np.float64), float(face.offset),
        np.asarray(face.origin_ab, dtype=np.float64), float(face.reference),
        refit_cols, float(s_center), float(t_solid), float(cfg.template.ignore_below_m),
        float(tmpl.height - 0.005), cfg.pose.iterations, float(sigma),
        float(cfg.template.missing_through_weight),
        bool(cfg.pose.refine_lateral), lat_cols, lat_h0, lat_h1, 0.025, _shifts(0.025),
        FINE_BIN,
        share_cols, f32(tmpl.height - 0.005), f32(tmpl.pocket_band[1]), share_pockets,
        f32(max(2.5 * sigma, 0.008)),
        tmpl.width / 2, win, nbin, edge_h0, edge_h1,
        tmpl.height / 2, lf.rows, float(lf.offset), centers,
        np.asarray(forward, dtype=np.float64),
    )  # fmt: skip


def verify_face(
    ev, tmpl: FaceTemplate, s_c: float, band: float, tc
) -> tuple[float | None, float | None]:
    """At the final pose: the share of column samples on the plane, and of pocket samples that
    end behind it (or have no return). None where too few samples to judge."""
    h_lo = tc.ignore_below_m
    if _k.HAVE_NUMBA and ev.s.dtype == ev.h.dtype == ev.dist.dtype == np.float32:
        return _face_shares_compiled(ev, tmpl, s_c, band, h_lo)
    measured = ~ev.missing if ev.missing is not None else np.ones(len(ev.s), bool)
    s = ev.s - np.float32(s_c)
    cols = column_mask(s, ev.h, tmpl, h_lo) & measured & (ev.h <= tmpl.pocket_band[1])
    support = float(np.mean(np.abs(ev.dist[cols]) <= band)) if cols.sum() >= 20 else None
    in_pocket = np.zeros(len(s), bool)
    for s0, s1, h0, h1 in _pocket_cores(tmpl, h_lo):
        in_pocket |= (s >= s0) & (s <= s1) & (ev.h >= h0) & (ev.h <= h1)
    n = int(in_pocket.sum())
    if n < 20:
        return support, None
    behind = (ev.dist[in_pocket] < -band) | ~measured[in_pocket]
    return support, float(np.mean(behind))


def _plane_span(
    plane: FacePlane, inlier_cent: NDArray[np.floating], ref: float
) -> tuple[F64, float, float, float, float]:
    """A face plane's frame origin (its voxels' mean (a, b) moved onto the plane) and the
    voxels' lateral coordinates from there: least, greatest, median, and the widest gap in
    the pocket band (3-9 cm above ``ref``)."""
    if _k.HAVE_NUMBA and inlier_cent.dtype == np.float32 and inlier_cent.flags.c_contiguous:
        # In one compiled call (numpy's values: its BLAS products included).
        origin, s_min, s_max, s_mid, gap = _k.plane_span(
            inlier_cent,
            np.asarray(plane.normal, dtype=np.float64),
            float(plane.offset),
            np.float32(ref),
            np.float32(0.03),
            np.float32(0.09),
        )
        return origin, float(s_min), float(s_max), float(s_mid), float(gap)
    ab64 = inlier_cent[:, :2].astype(np.float64)
    c_ab = ab64.mean(axis=0)
    origin = c_ab - plane.normal * (plane.normal @ c_ab + plane.offset)
    s_vox = (ab64 - origin) @ plane.lateral
    gap = _widest_pocket_gap(s_vox, inlier_cent[:, 2] - np.float32(ref))
    return origin, float(s_vox.min()), float(s_vox.max()), _median(s_vox), gap


def _noise_fringe(
    plane: FacePlane,
    cent_level: NDArray[np.float32],
    rejected: list[FacePlane],
    window_m: float,
    voxel_m: float = 0.02,
) -> float | None:
    """The share of ``plane``'s voxels in its densest window ``window_m`` wide, when the plane
    is the depth-noise fringe of one of the cluster's ``rejected`` (stronger) planes; else None.

    A wall or a rack front seen by a stereo camera is thick with depth noise. Once its plane
    is taken, the voxels left in front of it and behind it form parallel planes of scattered
    voxels along the whole structure: each one costs a full face examination (metres wide) and
    never holds a pallet. A pallet face is compact: its plane's voxels lie within a face-wide
    window (of the planes that gave a detection on the benchmark frames at least 98 % of them,
    on the range frames of ``benchmarks/range_reach.py`` at least 96 %), or, a row of faces,
    densely. So a plane parallel to a rejected one (within 4 deg and 15 cm) counts as its
    fringe only when less than 75 % of its voxels fall in any window as wide as the widest
    catalogue face and it has fewer than 0.8 voxels a voxel column of its span. On 234
    simulated scenes of pallets before walls, single ones and rows of 2–4
    (``benchmarks/wall_fringe.py``), no detection changes.
    """
    if not rejected or len(cent_level) < 2:
        return None
    n = plane.normal
    parallel = [o for o in rejected if abs(float(o.normal @ n)) >= _FRINGE_MAX_ANGLE_COS]
    if not parallel:  # (before the centroid: most planes have none)
        return None
    if _k.HAVE_NUMBA and cent_level.dtype == np.float32 and cent_level.flags.c_contiguous:
        share = _k.fringe_share(
            cent_level,
            np.asarray(plane.lateral, dtype=np.float64),
            np.array([o.normal for o in parallel], dtype=np.float64),
            np.array([o.offset for o in parallel], dtype=np.float64),
            _FRINGE_MAX_OFFSET_M,
            _FRINGE_COLUMN_DENSITY,
            float(window_m),
            float(voxel_m),
            _FRINGE_WINDOW_SHARE,
        )
        return share if share >= 0 else None
    ab = cent_level[:, :2].astype(np.float64)
    centre = ab.mean(axis=0)
    if all(abs(float(o.normal @ centre) + o.offset) > _FRINGE_MAX_OFFSET_M for o in parallel):
        return None
    s = np.sort(ab @ plane.lateral)
    span = float(s[-1] - s[0])
    if len(s) >= _FRINGE_COLUMN_DENSITY * max(span, window_m) / voxel_m:
        return None  # dense: a row of faces, or one seen close
    ends = np.searchsorted(s, s + window_m, side="right")
    share = float(np.max(ends - np.arange(len(s)))) / len(s)
    return share if share < _FRINGE_WINDOW_SHARE else None


def _face_voxels_each(
    vox: VoxelSet, clusters: list[Cluster], cfg: DetectorConfig, vp_ab32: NDArray[np.float32]
) -> tuple[list[tuple], tuple[NDArray, NDArray, NDArray] | None, tuple | None]:
    """:func:`_face_voxels` of each cluster. Where numba is, in one compiled call: each
    cluster's (centroids, references, kept indices), the kept voxels' centroids and ranges
    concatenated with their bounds (for ``fit_face_planes_packed``), and the clusters'
    centroids, references and kept indices concatenated with their bounds (for
    ``_kernels.plane_sets``); else the full tuples and None, None."""
    if not (_k.HAVE_NUMBA and vox.centroid.dtype == vox.reference.dtype == np.float32) or not (
        clusters
    ):
        return [_face_voxels(vox, cl, cfg, vp_ab32) for cl in clusters], None, None
    # (Python's running sum: np.cumsum converting a short list costs several times it.)
    bounds = np.array([0, *itertools.accumulate(len(cl.voxels) for cl in clusters)], np.int64)
    cent, refs, idx, face, rng, kb = _k.face_voxels_each(
        vox.centroid,
        vox.reference,
        np.concatenate([cl.voxels for cl in clusters]),
        bounds,
        np.float32(FACE_FIT_MAX_H),
        cfg.outliers.neighbours,
        float(cfg.outliers.std_ratio),
        cfg.outliers.enabled,
        vp_ab32[0],
        vp_ab32[1],
    )
    b, k = bounds.tolist(), kb.tolist()
    # (The face voxels go to the RANSAC packed: no per-cluster views of them.)
    sets = [
        (cent[b[c] : b[c + 1]], refs[b[c] : b[c + 1]], idx[k[c] : k[c + 1]])
        for c in range(len(clusters))
    ]
    return sets, (face, rng, kb), (cent, refs, bounds, idx, kb)


# A template's figures, rounded once (by id; the entry keeps its template alive).
_TEMPLATE_FIGURES: dict[int, tuple[FaceTemplate, tuple]] = {}


def _template_diagnostics(tmpl: FaceTemplate) -> dict:
    """A detection's template figures: its columns (lateral intervals in the pallet frame),
    pocket band, height and width, rounded to 0.1 mm; fresh lists every call."""
    hit = _TEMPLATE_FIGURES.get(id(tmpl))
    if hit is None or hit[0] is not tmpl:
        if len(_TEMPLATE_FIGURES) > 4096:
            _TEMPLATE_FIGURES.clear()
        figures = (
            tuple((round(a, 4), round(b, 4)) for a, b in tmpl.columns),
            (round(tmpl.pocket_band[0], 4), round(tmpl.pocket_band[1], 4)),
            round(tmpl.height, 4),
            round(tmpl.width, 4),
        )
        hit = _TEMPLATE_FIGURES[id(tmpl)] = (tmpl, figures)
    columns, band, height, width = hit[1]
    return {
        "columns": [[a, b] for a, b in columns],
        "pocket_band": [band[0], band[1]],
        "face_height_m": height,
        "nominal_width_m": width,
    }


def _plane_sets(
    voxels_packed: tuple | None, planes_packed: list
) -> tuple[NDArray[np.float32], list[float], list[list[float]], list[int]] | None:
    """``_kernels.plane_sets`` of the packed clusters' voxels (``_face_voxels_each``) and
    planes (``fit_face_planes_packed``'s arrays): the planes' voxel centroids concatenated,
    and each plane's reference, span and bounds into them, as Python floats (NaN for a plane
    without inliers); None where those are not packed."""
    if voxels_packed is None or not planes_packed:
        return None
    cent, refs, bounds, idx, kb = voxels_packed
    normals, offsets, flat, fb, n_planes = planes_packed
    if cent.dtype != np.float32 or refs.dtype != np.float32 or not len(normals):
        return None
    pc_all, ref_q, spans = _k.plane_sets(
        cent, refs, bounds, idx, kb, normals, offsets, flat, fb, n_planes,
        np.float32(0.03), np.float32(0.09),
    )  # fmt: skip
    return pc_all, ref_q.tolist(), spans.tolist(), fb.tolist()


def _face_voxels(
    vox: VoxelSet, cl: Cluster, cfg: DetectorConfig, vp_ab32: NDArray[np.float32]
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.intp], NDArray, NDArray]:
    """A candidate's voxel centroids and references, and the voxels its face fit takes (low
    in the band, no statistical outliers): their indices, centroids and horizontal range."""
    if _k.HAVE_NUMBA and vox.centroid.dtype == vox.reference.dtype == np.float32:
        return _k.face_voxels(
            vox.centroid,
            vox.reference,
            cl.voxels,
            np.float32(FACE_FIT_MAX_H),  # compared in float32, as numpy compares float32
            cfg.outliers.neighbours,
            float(cfg.outliers.std_ratio),
            cfg.outliers.enabled,
            vp_ab32[0],
            vp_ab32[1],
        )
    cent = vox.centroid[cl.voxels]
    refs = vox.reference[cl.voxels]
    keep = low_voxels_kept(cent, refs, FACE_FIT_MAX_H, cfg.outliers)
    face_cent = cent[keep]
    # Horizontal range of the kept voxels (np.linalg.norm's value, written out: for the
    # cluster's voxels only, not the whole band).
    d_ab = face_cent[:, :2] - vp_ab32
    face_rng = np.sqrt(d_ab[:, 0] * d_ab[:, 0] + d_ab[:, 1] * d_ab[:, 1])
    return cent, refs, np.flatnonzero(keep), face_cent, face_rng


def _voxel_mean(cent: NDArray[np.float32]) -> NDArray[np.float32]:
    """``cent.mean(axis=0)`` (compiled where numba is: numpy's float32 order)."""
    if _k.HAVE_NUMBA and cent.dtype == np.float32 and cent.ndim == 2 and cent.shape[1] >= 2:
        return _k.column_means32(cent)
    return cent.mean(axis=0)


def _pocket_cores(tmpl: FaceTemplate, h_lo: float) -> list[tuple[float, float, float, float]]:
    """Each pocket's core (s0, s1, h0, h1): away from its sides (block faces seen at a yaw), its
    floor (surfaces behind smear in from below) and its top (the deck)."""
    cores = []
    for p in tmpl.pockets:
        h0 = max(p.h0, h_lo)
        dh, ds = 0.25 * (p.h1 - h0), 0.2 * (p.s1 - p.s0)
        cores.append((p.s0 + ds, p.s1 - ds, h0 + dh, p.h1 - dh))
    return cores


def _share_cores(tmpl: FaceTemplate, h_lo: float) -> tuple[NDArray, NDArray]:
    """``_kernels.face_shares``' column rows (lo, hi, h_lo) and pocket cores (s lo, s hi, h lo,
    h hi) of a template, float32 (the bounds numpy compares the float32 samples with)."""
    f32 = np.float32
    cols = np.array([(lo, hi, h_lo) for lo, hi in column_cores(tmpl)], dtype=f32).reshape(-1, 3)
    return cols, np.array(_pocket_cores(tmpl, h_lo), dtype=f32).reshape(-1, 4)


def _face_shares_compiled(
    ev, tmpl: FaceTemplate, s_c: float, band: float, h_lo: float
) -> tuple[float | None, float | None]:
    """:func:`verify_face` in one compiled pass; its bounds are those numpy compares the
    float32 samples with (each Python float rounded to float32)."""
    f32 = np.float32
    cols, pockets = _share_cores(tmpl, h_lo)
    missing = ev.missing if ev.missing is not None else np.zeros(len(ev.s), bool)
    n_col, n_on, n_pk, n_behind = _k.face_shares(
        ev.s,
        ev.h,
        ev.dist,
        missing,
        float(s_c),
        cols,
        f32(tmpl.height - 0.005),
        f32(tmpl.pocket_band[1]),
        pockets,
        f32(band),
    )
    support = n_on / n_col if n_col >= 20 else None
    return support, (n_behind / n_pk if n_pk >= 20 else None)


def _median(x: NDArray, idx: NDArray[np.intp] | None = None) -> float:
    """``np.median(x[idx])`` (of all of ``x`` without ``idx``); compiled when numba is there,
    where numpy's call costs more than the small arrays' median itself."""
    if _k.HAVE_NUMBA and len(x) and (idx is None or len(idx)):
        return float(_k.median(x) if idx is None else _k.median_at(x, idx))
    return float(np.median(x if idx is None else x[idx]))


def _evidence_stride(
    frame: PreparedFrame,
    inlier_cent: NDArray[np.float32],
    vp_level: F64,
    tc,
    near_bound: float = 0.0,
) -> int:
    """Pixel stride of a face's evidence: the largest that keeps ``tc.pixels_per_cell``
    pixels per grid cell along each axis at the face's nearest voxel. Up close a cell spans
    many pixels that add cost but no resolution (a face at 1 m: 4×4 D435 pixels per cell).
    ``near_bound`` (m) is a range no voxel is nearer than: beyond it, no per-voxel work."""
    intr = frame.intrinsics
    if not frame.organized or intr is None or tc.pixels_per_cell <= 0 or not len(inlier_cent):
        return 1
    cell_px = tc.cell_m * min(intr.fx, intr.fy)  # a cell's pixels at 1 m
    if near_bound > 0 and cell_px / near_bound < 2 * tc.pixels_per_cell:
        return 1
    # Range, not depth: a pixel's footprint is at most range / focal length.
    d = inlier_cent.astype(np.float64) - vp_level
    near = float(np.sqrt(np.min(np.einsum("ij,ij->i", d, d))))
    px_per_cell = cell_px / max(near, 1e-3)
    return int(min(8, max(1, np.floor(px_per_cell / tc.pixels_per_cell))))


def _face_evidence_compiled(
    cache: FrameCache,
    face: FaceFrame,
    vp_level: F64,
    s_lo: float,
    s_hi: float,
    stride: int,
    cfg: DetectorConfig,
    polish: tuple[float, float, float, float, float, float],
) -> tuple[Evidence, FaceFrame, float, EvidenceGrid, float] | None:
    """``_examine_plane``'s evidence steps in one compiled call (``_kernels.face_evidence``):
    the gather with its thresholds, the polish, the samples against the polished plane, their
    grid and its widest opening, with the values the steps one by one give. None where those
    take another path (no numba, a cloud, a distorted camera) or find nothing to polish (the
    face out of view, no samples): the caller takes the steps one by one."""
    frame, lf = cache.frame, cache.lf
    intr = frame.intrinsics
    if not _k.HAVE_NUMBA or not frame.organized or intr is None or intr.is_distorted:
        return None
    assert frame.depth is not None and frame.rays is not None
    fc, tc = cfg.face, cfg.template
    rx, ry = frame.slopes()
    r0s, r1s = _opening_rows(tc.cell_m)
    (done, s, h, d, g, lv, miss, status, n, off, o, sigma, S, B, Bd, Bw, opening) = (
        _k.face_evidence(
            frame.depth,
            rx,
            ry,
            stride,
            lf.rows,
            lf.columns,
            float(lf.offset),
            FAR_M,
            (
                float(intr.fx),
                float(intr.fy),
                float(intr.cx),
                float(intr.cy),
                int(intr.width),
                int(intr.height),
            ),
            *face.kernel_args(vp_level),
            float(s_lo),
            float(s_hi),
            _GRID_H_MAX,
            (float(fc.inlier_m), float(fc.inlier_quadratic), float(fc.inlier_max_m)),
            polish,
            float(tc.missing_through_weight),
            float(tc.cell_m),
            r0s,
            r1s,
        )
    )
    if not done:
        return None
    if status != 0:
        face = FaceFrame(n, float(off), o, face.reference)
    ev = Evidence(s, h, d, g, lv, miss)
    grid = EvidenceGrid(S, B, float(s_lo), float(tc.cell_m), Bd, Bw)
    return ev, face, float(sigma), grid, float(opening)


def _sample_thresholds(ev, config) -> tuple[NDArray, float]:
    """Inlier threshold of each evidence sample from its range (no-return samples: the
    median of the others), and the median threshold."""
    if _k.HAVE_NUMBA:
        missing = ev.missing if ev.missing is not None else np.zeros(len(ev.rng), dtype=bool)
        t, t_med = _k.face_thresholds(
            ev.rng, missing, config.inlier_m, config.inlier_quadratic, config.inlier_max_m
        )
        return t, float(t_med)
    t = face_threshold(ev.rng, config)
    if ev.missing is not None and ev.missing.any():
        t[ev.missing] = np.median(t[~ev.missing]) if (~ev.missing).any() else 0
    return t, float(np.median(t)) if len(t) else 0.02


def polish_plane(
    ev,
    face: FaceFrame,
    t_model: NDArray,
    vp_level: F64,
    h_lo: float,
    sigma_floor: float,
    s_range: tuple[float, float],
    t_med: float | None = None,
) -> tuple[FaceFrame, float]:
    """Refine the voxel RANSAC plane on the full-resolution face samples and measure the
    face's depth noise; return (plane, sigma).

    Samples whose rays cross the plane within the face's extent and below the lowest deck are
    a mixture: the face itself (Gaussian about the plane) and what lies behind it, seen through
    the pockets (bottom boards, the floor; spread out, and only behind). A first fit about the
    mode of the distances corrects the voxel plane; then a few EM rounds weight each sample by
    its responsibility to the face (Gaussian) against a background that is uniform *behind*
    the plane, refitting the plane by weighted total least squares and sigma from the weighted
    residuals. Because the background has no mass in front of the face, noise that is large
    next to the pocket depth (a stereo camera at 4 m) cannot drag the plane backwards, and
    quantized depth cannot collapse it onto one disparity level.
    """
    cur = face
    if np.ndim(t_model) == 0:
        t_model = np.full(len(ev.s), float(t_model))
    if t_med is None:
        t_med = float(np.median(t_model)) if len(t_model) else 0.02
    bin_w = max(0.002, t_med / 8.0)
    W = 3.0 * t_med  # half-width of the window the mixture lives in
    if _k.HAVE_NUMBA and len(ev.s):
        status, n, off, o, sigma = _k.polish_face(
            ev.s,
            ev.h,
            ev.dist,
            ev.level if ev.level.flags.f_contiguous else np.ascontiguousarray(ev.level),
            ev.missing if ev.missing is not None else np.zeros(len(ev.s), dtype=bool),
            np.ascontiguousarray(t_model, dtype=np.float64),
            t_med,
            np.arange(-t_med, t_med + bin_w, bin_w),
            float(h_lo),
            _FACE_POLISH_MAX_H,
            float(s_range[0]),
            float(s_range[1]),
            np.asarray(vp_level, dtype=np.float64),
            np.asarray(face.normal, dtype=np.float64),
            float(face.offset),
            np.asarray(face.origin_ab, dtype=np.float64),
            float(face.reference),
            float(sigma_floor),
            _COS_10_DEG,
        )
        if status == 0:
            return face, float(sigma)
        # (status 2: the origin came back moved onto the final plane)
        return FaceFrame(n, float(off), o, face.reference), float(sigma)
    # Work on the samples that can matter (a margin covers the plane's small moves).
    sub = (
        (np.abs(ev.dist) <= W + 0.05)
        & (ev.h >= h_lo - 0.03)
        & (ev.h <= _FACE_POLISH_MAX_H + 0.03)
        & (ev.s >= s_range[0] - 0.05)
        & (ev.s <= s_range[1] + 0.05)
    )
    ev = ev.subset(sub)
    t_model = t_model[sub] if np.ndim(t_model) else t_model

    def pick(e) -> NDArray[np.bool_]:
        return (
            (np.abs(e.dist) <= W)
            & (e.h >= h_lo)
            & (e.h <= _FACE_POLISH_MAX_H)
            & (e.s >= s_range[0])
            & (e.s <= s_range[1])
        )

    def refit(e, idx, w) -> FaceFrame | None:
        ab = e.level[idx, :2].astype(np.float64)
        n, off = fit_line_lsq(ab, vp_level[:2], w)
        if n @ face.normal < _COS_10_DEG:
            return None  # a different surface took over
        o = cur.origin_ab
        return FaceFrame(n, off, o - n * (n @ o + off), cur.reference)

    sel = pick(ev) & (np.abs(ev.dist) <= t_model)
    if sel.sum() < 20:
        return cur, max(t_med / 2, sigma_floor)
    d = ev.dist[sel]
    edges = np.arange(-t_med, t_med + bin_w, bin_w)
    hist, _ = np.histogram(d, bins=edges)
    k = int(np.argmax(np.convolve(hist, [1, 2, 1], mode="same")))
    mode = 0.5 * (edges[k] + edges[k + 1])
    u = (d - mode) / (1.5 * t_med)
    f1 = refit(ev, np.flatnonzero(sel), np.where(np.abs(u) < 1, (1 - u**2) ** 2, 0.0))
    if f1 is not None:
        cur = f1
        ev = ev.recross(vp_level, cur)
    sigma = max(t_med / 3.0, sigma_floor)
    # The plane now moves by millimetres: keep the samples' crossings (which pixels lie on
    # the face) and update only their distances, a line's worth of arithmetic per round.
    on_face = (ev.h >= h_lo) & (ev.h <= _FACE_POLISH_MAX_H)
    on_face &= (ev.s >= s_range[0]) & (ev.s <= s_range[1])
    if ev.missing is not None:
        on_face &= ~ev.missing
    if on_face.sum() < 20:
        return cur, sigma
    ab_all = ev.level[on_face, :2].astype(np.float64)
    n, off = cur.normal, cur.offset
    # Quantized depth (disparity steps) puts the face on a few discrete levels, and a Gaussian
    # can collapse onto one of them. The spread in front of the plane, where nothing but the
    # face's own noise lies (median of a half-normal: 0.6745 sigma), bounds sigma from below.
    d0 = ab_all[:, 0] * n[0] + ab_all[:, 1] * n[1] + off
    front = d0[(d0 > 0) & (d0 <= W)]
    if len(front) >= 20:
        sigma_floor = max(sigma_floor, 0.5 * float(np.median(front)) / 0.6745)
    n, off, sigma = _em_face_line(
        ab_all, n, off, sigma, W, sigma_floor, vp_level[:2], face.normal, _COS_10_DEG
    )
    o = cur.origin_ab
    return FaceFrame(n, off, o - n * (n @ o + off), cur.reference), sigma


def _em_face_line(
    ab_all: F64,
    n: F64,
    off: float,
    sigma: float,
    W: float,
    sigma_floor: float,
    toward: F64,
    face_n: F64,
    cos_max: float,
    iters: int = 6,
) -> tuple[F64, float, float]:
    """EM rounds of :func:`polish_plane` on fixed samples (level a, b); (normal, offset, sigma)."""
    if _k.HAVE_NUMBA:
        n2, off2, s2 = _k.em_face_line(
            np.ascontiguousarray(ab_all, dtype=np.float64),
            np.asarray(n, dtype=np.float64),
            float(off),
            float(sigma),
            float(W),
            float(sigma_floor),
            np.asarray(toward, dtype=np.float64),
            np.asarray(face_n, dtype=np.float64),
            float(cos_max),
            iters,
        )
        return n2, float(off2), float(s2)
    pi = 0.5
    for _ in range(iters):
        d_all = ab_all[:, 0] * n[0] + ab_all[:, 1] * n[1] + off
        win = np.abs(d_all) <= W  # the window moves with the plane
        if win.sum() < 20:
            break
        ab = ab_all[win]
        d = d_all[win]
        g = pi * np.exp(-0.5 * (d / sigma) ** 2) / (np.sqrt(2 * np.pi) * sigma)
        bg = (1.0 - pi) * np.where(d < 0, 1.0 / W, 0.0)
        r = g / (g + bg + 1e-300)
        rs = float(r.sum())
        if rs < 10:
            break
        pi = float(np.clip(rs / len(d), 0.05, 0.95))
        new_sigma = max(float(np.sqrt(np.sum(r * d * d) / rs)), sigma_floor)
        n2, off2 = fit_line_lsq(ab, toward, r)
        if n2 @ face_n < cos_max:
            break  # a different surface took over
        moved = abs(off2 - off) + abs(float(n2 @ np.array([n[1], -n[0]])))
        settled = abs(new_sigma - sigma) < 0.02 * sigma
        n, off, sigma = n2, off2, new_sigma
        if moved < 1e-5 and settled:
            break
    return n, off, sigma


@functools.lru_cache(maxsize=8)
def _opening_rows(cell: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Grid rows [r0, r1) of the opening bands at this cell size."""
    rows = [
        (round(h0 / cell), max(round(h0 / cell) + 1, round(h1 / cell))) for h0, h1 in _OPENING_BANDS
    ]
    r0s, r1s = np.array(rows, dtype=np.int64).T
    return np.ascontiguousarray(r0s), np.ascontiguousarray(r1s)


def _widest_opening(grid) -> float:
    """Widest seen-through run low on the face that has solid cells on both sides.

    Every template has a pocket 3–9 cm above its base: a run of columns whose rays pass the
    plane there, flanked by solid columns. Planes without one (carton sides, walls, slabs)
    skip template matching.
    """
    c = grid.cell
    r0s, r1s = _opening_rows(c)
    if _k.HAVE_NUMBA:
        return _k.widest_opening(grid.solid, grid.through, r0s, r1s, float(c))
    col_open = np.zeros(grid.solid.shape[1], dtype=bool)
    col_solid = np.zeros_like(col_open)
    for r0, r1 in zip(r0s.tolist(), r1s.tolist(), strict=True):
        S = grid.solid[r0:r1].sum(axis=0)
        B = grid.through[r0:r1].sum(axis=0)
        col_open |= (B > S) & (B > 0.25)
        col_solid |= (S > B) & (S > 0.25)
    if not col_open.any() or not col_solid.any():
        return 0.0
    n = len(col_solid)
    first, last = int(np.argmax(col_solid)), n - 1 - int(np.argmax(col_solid[::-1]))
    # Runs of open columns [start, end) with a solid column left of start and at or after end.
    v, starts, ends = run_arrays(col_open)
    starts, ends = starts[v], ends[v]
    flanked = (starts > first) & (ends <= last)
    return float((ends - starts)[flanked].max()) * c if flanked.any() else 0.0


def _widest_pocket_gap(s: NDArray, h: NDArray) -> float:
    """Widest run without face voxels in the pocket band, between voxels on both sides.

    A pallet face shows its pockets as holes in the plane's voxels 3–9 cm above the base; a
    wall, slab or carton side does not, and is dropped before any per-pixel work. Holes from
    dropout or occlusion pass, so the check only spares work, never a pallet.
    """
    if _k.HAVE_NUMBA:
        # The bounds in h's own precision, as numpy compares them.
        return _k.widest_band_gap(s, h, h.dtype.type(0.03), h.dtype.type(0.09))
    band = (h >= 0.03) & (h <= 0.09)
    if band.sum() < 2:
        return float("inf")  # nothing to judge by: let the full test decide
    ss = np.sort(s[band])
    return float(np.max(np.diff(ss)))


def lf_s(d: Detection, face: FaceFrame, lf: LevelFrame) -> float:
    """Lateral coordinate of a detection's centre on ``face``."""
    if _k.HAVE_NUMBA:  # one compiled call, the same products
        return float(
            _k.lateral_of(
                np.asarray(d.face_center, dtype=np.float64),
                lf.columns,
                float(lf.offset),
                np.asarray(face.normal, dtype=np.float64),
                np.asarray(face.origin_ab, dtype=np.float64),
            )
        )
    c = lf.to_level(np.asarray(d.face_center, dtype=np.float64)[None])[0]
    return float(face.lateral @ (c[:2] - face.origin_ab))


def view_smear(
    face: FaceFrame, vp_level: F64, sigma: float, s_mid: float, k: float = 2.0
) -> ViewSmear:
    """How far noise smears surfaces behind ``face`` into its plane, seen from the sensor."""
    # In Python floats: numpy's calls cost more than this arithmetic on 2- and 3-vectors.
    n0, n1 = face.normal.tolist()
    # face.point(s_mid, 0.06), its sums written out
    o0, o1 = face.origin_ab.tolist()
    s = float(s_mid)
    c0, c1, c2 = o0 + n1 * s, o1 + -n0 * s, float(face.reference + 0.06)
    v0, v1, v2 = np.asarray(vp_level, dtype=np.float64).tolist()
    r0, r1, r2 = c0 - v0, c1 - v1, c2 - v2
    r_in = -(n0 * r0 + n1 * r1)  # along the face's inward normal
    if r_in <= 1e-6:
        return ViewSmear()
    tan_down = max(0.0, -r2 / r_in)
    r_s = n1 * r0 - n0 * r1  # along the face's lateral axis (n1, -n0)
    tan_side = abs(r_s) / r_in
    return ViewSmear(dh=k * sigma * tan_down, ds=k * sigma * tan_side, side=1 if r_s < 0 else -1)


def _generic_discarded(dets: list[Detection], face: FaceFrame, lf: LevelFrame, grid) -> bool:
    """Whether every size-agnostic reading the evidence ``grid`` can hold would be dropped as
    overlapping a catalogue detection of its face (``_examine_plane``'s rule), so that the
    generic pass can be skipped with no change to its outcome.

    A reading lies inside the grid and is at least ``GENERIC_WIDTH_M[0]`` wide; it is
    dropped when it overlaps, by more than ``_OVERLAP_SHARE`` of the narrower, a detection
    whose width fits its type (no generic reading can replace that one). The overlap is
    smallest for the narrowest reading pushed to the grid's far end from the detection.
    """
    g0 = grid.s0
    g1 = grid.s0 + grid.solid.shape[1] * grid.cell
    gw = GENERIC_WIDTH_M[0] - 1e-3  # the template's width is rounded to 0.1 mm
    for d in dets:
        nominal = d.diagnostics.get("nominal_width_m", d.face_width_m)
        if d.diagnostics.get("width_measured") and (
            abs(d.face_width_m - nominal) > _CATALOGUE_WIDTH_FIT_M
        ):
            continue  # a misfit: a generic reading may replace it
        ds = lf_s(d, face, lf)
        reach = max(ds - g0, g1 - ds)  # from the detection's centre to the far grid end
        worst = d.face_width_m / 2 + gw - reach
        if worst > _OVERLAP_SHARE * min(d.face_width_m, gw) + 1e-3:
            return True
    return False


def _suppress_duplicates(dets: list[Detection], radius: float = 0.3) -> list[Detection]:
    """One detection per pallet face: the best-scoring one within ``radius``."""
    out: list[Detection] = []
    for d in sorted(dets, key=lambda d: -d.score):
        if all(np.linalg.norm(d.face_center - o.face_center) > radius for o in out):
            out.append(d)
    return out


def _suppress_overlapping(dets: list[Detection]) -> list[Detection]:
    """Two faces in one plane cannot overlap sideways: keep the better-observed one.

    A template narrower than the face it sits on can match across one of its pockets and hang
    out into unobserved space; the face it overlaps explains the same evidence better.
    """

    def quality(d: Detection) -> float:
        return d.score * float(d.diagnostics.get("coverage", 1.0))

    keep: list[Detection] = []
    for b in sorted(dets, key=quality, reverse=True):
        clash = False
        for a in keep:
            if a.face_normal @ b.face_normal < _COS_10_DEG:
                continue
            off = b.face_center - a.face_center
            if abs(off @ a.face_normal) > 0.1:
                continue  # parallel but not coplanar (a pallet behind another)
            lateral = abs(off @ a.T_camera_pallet[:3, 1])
            overlap = (a.face_width_m + b.face_width_m) / 2 - lateral
            if overlap > _OVERLAP_SHARE * min(a.face_width_m, b.face_width_m):
                clash = True
                break
        if not clash:
            keep.append(b)
    return [d for d in dets if any(d is k for k in keep)]


def _in_body(pts: F64, d: Detection, depth: float, front: float) -> NDArray[np.bool_]:
    """Which camera-frame points lie in the box of detection ``d``'s pallet: from ``front``
    behind its face to ``depth`` + 5 cm, its width + 5 cm each side, 0.2 m about its
    mid-height origin."""
    # The rigid inverse (R^T (p - t)) written out: np.linalg.inv costs several times more.
    T = np.asarray(d.T_camera_pallet, dtype=np.float64)
    p = (pts - T[:3, 3]) @ T[:3, :3]
    return (
        (p[:, 0] > front)
        & (p[:, 0] < depth + 0.05)
        & (np.abs(p[:, 1]) < d.face_width_m / 2 + 0.05)
        & (np.abs(p[:, 2]) < 0.2)
    )


def _suppress_inside(dets: list[Detection], depth_of) -> list[Detection]:
    """Drop faces that lie inside another detected pallet's body.

    Seen at pallet height and at a yaw, the inner block rows of a pallet, or its side, look
    like faces of their own through the pockets. A face whose centre falls within the box of
    a detected pallet (behind that pallet's face, within its depth and width) belongs to it.
    When two faces each lie inside the other's box, the better-observed one stays.
    """

    def inside(b: Detection, a: Detection) -> bool:
        """Whether b's face (its centre, or most of its front edge) lies in a's body."""
        y_b = b.T_camera_pallet[:3, 1]
        ts = np.linspace(-0.4, 0.4, 5) * b.face_width_m
        hit = _in_body(b.face_center + ts[:, None] * y_b, a, depth_of(a), front=0.03)
        return bool(hit[2]) or int(hit.sum()) >= 3

    def quality(d: Detection) -> float:
        return d.score * float(d.diagnostics.get("coverage", 1.0))

    keep = []
    for b in dets:
        drop = False
        for a in dets:
            if a is b or not inside(b, a):
                continue
            if not inside(a, b) or quality(a) > quality(b):
                drop = True
                break
        if not drop:
            keep.append(b)
    return keep


def detect(
    frame: DepthFrame | PointCloudFrame, config: DetectorConfig | None = None
) -> DetectionResult:
    """One-shot: build a detector from ``config`` and run it on ``frame``."""
    return PalletDetector(config).detect(frame)
