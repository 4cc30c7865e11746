"""Stage 6: evidence on the face plane and front-face template matching.

Every ray (pixel, or cloud point seen from the viewpoint) that crosses a candidate face plane
leaves evidence at its crossing (s lateral, h height): *solid* when its surface lies on the
plane, *through* when it ends well behind the plane (a fork pocket, or beyond the pallet),
nothing when it stops in front (an occluder) or has no measurement. The crossing is a
function of the ray alone, so depth noise moves a sample between classes but never shifts it
sideways. A 2D grid of solid/through counts is then matched against each pallet type's
binary face template by sliding it along the plane: agreement over the observed cells, and
per-part checks (every observed pocket open, every observed column solid) that carry the
reason when they fail.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from palletpose.catalogue import FaceRect, FaceTemplate, cell_overlap
from palletpose.config import TemplateConfig
from palletpose.core import _kernels as _k

__all__ = [
    "GENERIC_WIDTH_M",
    "Evidence",
    "EvidenceGrid",
    "FaceFrame",
    "RailGap",
    "TemplateMatch",
    "ViewSmear",
    "agreement_at",
    "check_parts",
    "classified_grid",
    "classify",
    "evidence_grid",
    "generic_template",
    "load_rare_kernels",
    "match_at",
    "match_templates",
    "rail_gap",
    "ray_crossings",
    "run_arrays",
]

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]


@dataclass
class FaceFrame:
    """A face hypothesis in level coordinates: vertical plane, lateral origin, base height."""

    normal: F64  # unit (a, b) normal towards the sensor
    offset: float
    origin_ab: F64  # the point of the plane where s = 0
    reference: float  # height of the surface the pallet stands on

    @property
    def lateral(self) -> F64:
        return np.array([self.normal[1], -self.normal[0]])

    def kernel_args(self, viewpoint: F64) -> tuple[F64, F64, float, F64, F64, float]:
        """The viewpoint and the plane as the compiled evidence kernels take them: (viewpoint,
        normal, offset, origin, lateral, reference), float64."""
        return (
            np.asarray(viewpoint, np.float64),
            np.asarray(self.normal, np.float64),
            float(self.offset),
            np.asarray(self.origin_ab, np.float64),
            np.asarray(self.lateral, np.float64),
            float(self.reference),
        )

    def point(self, s: float, h: float) -> F64:
        """Level coordinates of face point (s, h above the reference)."""
        # origin + lateral * s in Python floats: the same products and sums as numpy's.
        n0, n1 = self.normal.tolist()
        o0, o1 = self.origin_ab.tolist()
        s = float(s)
        return np.array([o0 + n1 * s, o1 + -n0 * s, self.reference + h])


@dataclass
class Evidence:
    """Ray samples near one face: crossing (s, h), signed distance of the measured point."""

    s: F32
    h: F32
    dist: F32
    rng: F32
    # Level coordinates of the measured points (for refits), N×3; the evidence gather gives
    # them column-major (each coordinate contiguous, for the compiled loops).
    level: F32
    # Pixels with no return, placed far along their rays: they only ever count as weak
    # evidence that the ray passed through (a pocket into darkness, open space behind).
    missing: NDArray[np.bool_] | None = None
    # Each sample's inlier threshold and their median, when the gather computed them too
    # (``gather_evidence(..., thresholds_of=...)``); not carried by subsets and recrossings.
    thresholds: tuple[NDArray[np.float64], float] | None = None

    def subset(self, mask: NDArray[np.bool_]) -> Evidence:
        return Evidence(
            self.s[mask],
            self.h[mask],
            self.dist[mask],
            self.rng[mask],
            self.level[mask],
            None if self.missing is None else self.missing[mask],
        )

    def recross(self, viewpoint: F64, face: FaceFrame) -> Evidence:
        """The same samples against another face plane."""
        return ray_crossings(self.level, self.rng, viewpoint, face, self.missing)


def ray_crossings(
    level: F32,
    rng: F32,
    viewpoint: F64,
    face: FaceFrame,
    missing: NDArray[np.bool_] | None = None,
) -> Evidence:
    """Crossing of each viewpoint→point ray with the face plane, and the point's distance."""
    contiguous = level.flags.c_contiguous or level.flags.f_contiguous
    if _k.HAVE_NUMBA and level.dtype == np.float32 and contiguous:
        s, h, d = _k.ray_crossings(level, *face.kernel_args(viewpoint))
        return Evidence(s, h, d, rng, level, missing)
    n = face.normal.astype(np.float32)
    off = np.float32(face.offset)
    f_q = level[:, 0] * n[0] + level[:, 1] * n[1] + off
    f_o = np.float32(viewpoint[0] * face.normal[0] + viewpoint[1] * face.normal[1] + face.offset)
    denom = f_o - f_q
    ok = denom > 1e-6  # the ray heads away from the sensor side of the plane
    lam = np.where(ok, f_o / np.where(ok, denom, 1.0), np.float32(0.0)).astype(np.float32)
    o = viewpoint.astype(np.float32)
    ca = o[0] + lam * (level[:, 0] - o[0]) - np.float32(face.origin_ab[0])
    cb = o[1] + lam * (level[:, 1] - o[1]) - np.float32(face.origin_ab[1])
    lat = face.lateral.astype(np.float32)
    s = ca * lat[0] + cb * lat[1]
    h = o[2] + lam * (level[:, 2] - o[2]) - np.float32(face.reference)
    s = np.where(ok, s, np.float32(np.nan))
    h = np.where(ok, h, np.float32(np.nan))
    return Evidence(
        s.astype(np.float32), h.astype(np.float32), f_q.astype(np.float32), rng, level, missing
    )


def classify(ev: Evidence, sigma: NDArray | float, missing_weight: float = 0.0) -> tuple[F32, F32]:
    """Soft (solid, through) weights of each sample from its distance to the plane.

    A sample on the plane has a Gaussian likelihood with the measured noise ``sigma``; one that
    ended more than two sigmas behind it passed through, with the remaining weight. Samples in
    front of the plane (occluders) or barely behind it give little evidence either way, so
    depth noise blurs the evidence instead of flipping it.
    """
    if _k.HAVE_NUMBA and np.ndim(sigma) == 0:
        missing = ev.missing if ev.missing is not None else np.zeros(len(ev.dist), dtype=bool)
        return _k.classify_weights(ev.dist, missing, float(sigma), float(missing_weight))
    z = ev.dist / np.asarray(sigma, dtype=np.float32)
    w_solid = np.where(np.abs(z) < 3.0, np.exp(-0.5 * z * z), 0.0).astype(np.float32)
    w_through = np.where(z < -2.0, 1.0 - w_solid, 0.0).astype(np.float32)
    if ev.missing is not None:
        w_solid[ev.missing] = 0.0
        w_through[ev.missing] = missing_weight
    return w_solid, w_through


@dataclass
class EvidenceGrid:
    """Solid and through counts on a grid of the face plane (rows = h, cols = s)."""

    solid: F64
    through: F64
    s0: float  # lateral coordinate of the left edge of column 0
    cell: float
    # Σ through-weight × depth behind the plane of measured samples (not missing ones), and
    # their weight: the mean depth at which seen-through rays end.
    behind_sum: F64 | None = None
    behind_weight: F64 | None = None

    @cached_property
    def integrals(self) -> tuple[F64, F64, F64]:
        """Integral images of solid, through and observed (weight > 0.25) cells."""
        if _k.HAVE_NUMBA:
            return _k.part_integrals(
                np.ascontiguousarray(self.solid, dtype=np.float64),
                np.ascontiguousarray(self.through, dtype=np.float64),
            )
        return (
            _integral(self.solid),
            _integral(self.through),
            _integral(((self.solid + self.through) > 0.25).astype(np.float64)),
        )

    def col_center(self, k: NDArray | int) -> NDArray | float:
        return self.s0 + (np.asarray(k) + 0.5) * self.cell


def classified_grid(
    ev: Evidence,
    sigma: float,
    missing_weight: float,
    s_lo: float,
    s_hi: float,
    h_max: float,
    cell: float,
) -> EvidenceGrid:
    """:func:`classify` then :func:`evidence_grid`, in one compiled pass when numba is there."""
    if not _k.HAVE_NUMBA:
        solid, through = classify(ev, sigma, missing_weight)
        return evidence_grid(ev, solid, through, s_lo, s_hi, h_max, cell)
    ncol = max(1, int(np.ceil((s_hi - s_lo) / cell)))
    nrow = max(1, int(np.ceil(h_max / cell)))
    missing = ev.missing if ev.missing is not None else np.zeros(len(ev.s), dtype=bool)
    S, B, Bd, Bw = _k.evidence_grid(
        ev.s, ev.h, ev.dist, missing, float(sigma), float(missing_weight), s_lo, cell, nrow, ncol
    )
    return EvidenceGrid(S, B, s_lo, cell, Bd, Bw)


def evidence_grid(
    ev: Evidence,
    solid: NDArray,
    through: NDArray,
    s_lo: float,
    s_hi: float,
    h_max: float,
    cell: float,
) -> EvidenceGrid:
    ncol = max(1, int(np.ceil((s_hi - s_lo) / cell)))
    nrow = max(1, int(np.ceil(h_max / cell)))
    ci = np.floor((ev.s - np.float32(s_lo)) / np.float32(cell))
    ri = np.floor(ev.h / np.float32(cell))
    inside = (ci >= 0) & (ci < ncol) & (ri >= 0) & (ri < nrow)
    idx = (ri * ncol + ci)[inside].astype(np.int64)
    size = nrow * ncol
    S = np.bincount(idx, weights=solid[inside], minlength=size).reshape(nrow, ncol)
    B = np.bincount(idx, weights=through[inside], minlength=size).reshape(nrow, ncol)
    t_in = through[inside]
    if ev.missing is not None:
        t_in = np.where(ev.missing[inside], 0.0, t_in)
    depth = np.maximum(-ev.dist[inside], 0.0)
    Bd = np.bincount(idx, weights=t_in * depth, minlength=size).reshape(nrow, ncol)
    Bw = np.bincount(idx, weights=t_in, minlength=size).reshape(nrow, ncol)
    return EvidenceGrid(S, B, s_lo, cell, Bd, Bw)


@dataclass
class TemplateMatch:
    template: FaceTemplate
    s_center: float  # face-centre lateral coordinate of the best offset
    agreement: float
    coverage: float
    pockets_open: list[float | None]
    columns_solid: list[float | None]
    passed: bool
    reason: str = ""
    value: float | None = None
    threshold: float | None = None
    details: dict = field(default_factory=dict)
    # Other templates that also pass here, best first: tried when this one fails a later gate
    # (a 1.0 m face type scoring best on a 1.2 m face fails the width gate, say).
    alternatives: list[TemplateMatch] = field(default_factory=list)


def _template_maps(
    tmpl: FaceTemplate, cell: float, nrow: int, ignore_below: float
) -> tuple[F64, F64]:
    ncol = int(np.ceil(tmpl.width / cell - 1e-9))
    s_edges = -tmpl.width / 2 + cell * np.arange(ncol + 1)
    h_edges = cell * np.arange(nrow + 1)
    T = tmpl.raster(s_edges, h_edges)
    hc = 0.5 * (h_edges[:-1] + h_edges[1:])
    sc = 0.5 * (s_edges[:-1] + s_edges[1:])
    care = (
        (hc[:, None] >= ignore_below)
        & (hc[:, None] <= tmpl.height)
        & (sc[None, :] <= tmpl.width / 2)
    )
    # Cells cut by an edge are uncertain at grid resolution: leave them out.
    sharp = np.minimum(T, 1.0 - T) < 0.25
    w = (care & sharp).astype(np.float64)
    return np.round(T), w


@dataclass(frozen=True)
class ViewSmear:
    """Where depth noise smears surfaces behind the face into its plane.

    A surface a distance d behind the plane shows its crossings d·tan offset from the edge
    it adjoins; with noise sigma, samples within about two sigmas of the plane count as solid.
    So horizontal surfaces behind a pocket's lower edge (bottom boards, the floor) look solid
    for ``dh`` above it when the sensor looks down, and the visible side faces of the blocks
    look solid for ``ds`` beside them when it looks from the side (``side`` +1: the +s sides
    are visible). Those bands carry no evidence about the template and are not scored.
    """

    dh: float = 0.0
    ds: float = 0.0
    side: int = 1

    def quantized(self, cell: float) -> tuple[int, int, int]:
        """Band widths in cells, rounded up to a few levels so that template maps are built
        once per level and reused frame after frame."""
        dh = _level(math.ceil(self.dh / cell - 0.25))
        ds = _level(math.ceil(self.ds / cell - 0.25))
        return dh, ds, self.side if ds else 1


_LEVELS = (0, 1, 2, 3, 5, 8, 12)


def _level(n: int) -> int:
    for lv in _LEVELS:
        if n <= lv:
            return lv
    return _LEVELS[-1]


# Small integer ids of template geometries: identical faces of different types (EPAL and ISO
# long) share maps, and a cache key is cheap to hash. Keyed by the template object's id, with
# the object kept alive in the value so that an id is never reused while its entry lives.
_GEOMETRY_IDS: dict[tuple, int] = {}
_TEMPLATE_GEOMETRY: dict[int, tuple[FaceTemplate, int]] = {}
_BASE_MAPS: dict[tuple, tuple[F64, F64]] = {}


def _geometry_id(tmpl: FaceTemplate) -> int:
    hit = _TEMPLATE_GEOMETRY.get(id(tmpl))
    if hit is not None and hit[0] is tmpl:
        return hit[1]
    if len(_TEMPLATE_GEOMETRY) > 1024:  # bounded, whatever templates a caller brings
        _clear_template_caches()
    geom = (tmpl.solids, tmpl.pockets, tmpl.width, tmpl.height)
    gid = _GEOMETRY_IDS.setdefault(geom, len(_GEOMETRY_IDS))
    _TEMPLATE_GEOMETRY[id(tmpl)] = (tmpl, gid)
    return gid


def template_maps(
    tmpl: FaceTemplate,
    cell: float,
    nrow: int,
    ignore_below: float,
    view: ViewSmear | None = None,
) -> tuple[F64, F64]:
    """The template's binary map T and its scoring weights w on a grid of ``cell``
    (uncached: for one-off templates such as the generic ones)."""
    q = view.quantized(cell) if view is not None else (0, 0, 1)
    if _k.HAVE_NUMBA:
        # One compiled pass (generic templates are new on every face): the same maps.
        bands = _smear_bands(tmpl, q[0] * cell, q[1] * cell, q[2]) if q[0] or q[1] else []
        return _k.template_maps_of(
            np.array([(r.s0, r.s1, r.h0, r.h1) for r in tmpl.solids], np.float64).reshape(-1, 4),
            np.array(bands, np.float64).reshape(-1, 4),
            float(tmpl.width),
            float(tmpl.height),
            float(cell),
            nrow,
            int(np.ceil(tmpl.width / cell - 1e-9)),
            float(ignore_below),
        )
    T, w = _template_maps(tmpl, cell, nrow, ignore_below)
    if q[0] or q[1]:
        w = w * (1.0 - smear_mask(tmpl, cell, nrow, q[0] * cell, q[1] * cell, q[2]))
    return T, w


def _maps_at(
    tmpl: FaceTemplate, gid: int, cell: float, nrow: int, ignore_below: float, q: tuple
) -> tuple[F64, F64]:
    base_key = (gid, cell, nrow, ignore_below)
    base = _BASE_MAPS.get(base_key)
    if base is None:
        base = _BASE_MAPS[base_key] = _template_maps(tmpl, cell, nrow, ignore_below)
        base[0].setflags(write=False)
        base[1].setflags(write=False)
    T, w = base
    if q[0] or q[1]:
        w = w * (1.0 - smear_mask(tmpl, cell, nrow, q[0] * cell, q[1] * cell, q[2]))
    return T, w


def kernel_of(T: F64, w: F64) -> _Kernel:
    """A template map and its weights as scoring rectangles."""
    return _Kernel(
        T.shape[1], _rects_of(w * (2 * T - 1)), _rects_of(w * (1 - T)), _rects_of(w), float(w.sum())
    )


def template_kernel(
    tmpl: FaceTemplate,
    cell: float,
    nrow: int,
    ignore_below: float,
    view: ViewSmear | None = None,
) -> _Kernel:
    """The scoring kernel of a template on a grid and at a view level, cached: identical
    faces of different types (EPAL and ISO long) share one."""
    q = view.quantized(cell) if view is not None else (0, 0, 1)
    return _kernel_at(tmpl, cell, nrow, ignore_below, q)


def _kernel_at(
    tmpl: FaceTemplate, cell: float, nrow: int, ignore_below: float, q: tuple
) -> _Kernel:
    gid = _geometry_id(tmpl)
    key = (gid, cell, nrow, ignore_below, q)
    hit = _KERNELS.get(key)
    if hit is None:
        if len(_KERNELS) > 8192:
            _clear_template_caches()
        hit = _KERNELS[key] = kernel_of(*_maps_at(tmpl, gid, cell, nrow, ignore_below, q))
    return hit


@dataclass(frozen=True)
class _PackedKernels:
    """The distinct kernels of a template list in flat tables, for one compiled scoring call:
    rectangles of kernel u are rows ``starts[u]:starts[u + 1]`` of ``boxes`` and ``vals``."""

    unique_of: list[int]  # template index -> distinct kernel index
    boxes: NDArray[np.int64]
    vals: F64
    starts: NDArray[np.int64]
    widths: NDArray[np.int64]
    totals: F64


def _pack(kernels: list[_Kernel]) -> _PackedKernels:
    first: dict[int, int] = {}
    unique: list[_Kernel] = []
    for kern in kernels:
        if id(kern) not in first:
            first[id(kern)] = len(unique)
            unique.append(kern)
    return _PackedKernels(
        [first[id(k)] for k in kernels],
        np.ascontiguousarray(np.concatenate([k.boxes for k in unique]).reshape(-1, 5)),
        np.ascontiguousarray(np.concatenate([k.vals for k in unique])),
        np.cumsum([0] + [len(k.vals) for k in unique]).astype(np.int64),
        np.array([k.width_cells for k in unique], dtype=np.int64),
        np.array([k.total for k in unique], dtype=np.float64),
    )


# The kernels of a whole template list for one grid shape and view level, in one lookup.
# The templates live in the value, so their ids cannot be reused while it does.
_LIST_KERNELS: dict[
    tuple, tuple[tuple[FaceTemplate, ...], list[_Kernel], _PackedKernels | None, int]
] = {}


def _kernels_of(
    templates: list[FaceTemplate],
    cell: float,
    nrow: int,
    ignore_below: float,
    view: ViewSmear | None,
) -> tuple[list[_Kernel], _PackedKernels | None, int]:
    """The kernels of ``templates`` at the grid shape and view level, their packed table
    (None when the list is empty), and the columns templates may hang out of a grid by
    (``_template_pad``), from one cache lookup."""
    q = view.quantized(cell) if view is not None else (0, 0, 1)
    key = (tuple(id(t) for t in templates), cell, nrow, ignore_below, q)
    hit = _LIST_KERNELS.get(key)
    if hit is None:
        hit = _LIST_KERNELS[key] = _list_entry(templates, cell, nrow, ignore_below, q)
    return hit[1], hit[2], hit[3]


def _template_pad(templates: list[FaceTemplate], cell: float) -> int:
    """Columns by which templates may hang out of the grid (a pallet half out of view):
    the widest one's width in cells."""
    return max((math.ceil(t.width / cell - 1e-9) for t in templates), default=0)


def _list_entry(
    templates: list[FaceTemplate], cell: float, nrow: int, ignore_below: float, q: tuple
) -> tuple[tuple[FaceTemplate, ...], list[_Kernel], _PackedKernels | None, int]:
    kernels = [_kernel_at(t, cell, nrow, ignore_below, q) for t in templates]
    pad = _template_pad(templates, cell)
    return tuple(templates), kernels, _pack(kernels) if kernels else None, pad


def _clear_template_caches() -> None:
    # Together: kernel keys hold geometry ids, and list entries hold kernels.
    _GEOMETRY_IDS.clear()
    _TEMPLATE_GEOMETRY.clear()
    _BASE_MAPS.clear()
    _KERNELS.clear()
    _LIST_KERNELS.clear()
    _PARTS_TABLES.clear()


def view_levels() -> list[tuple[int, int, int]]:
    """Every quantized view level :meth:`ViewSmear.quantized` can return."""
    out = []
    for dh in _LEVELS:
        for ds in _LEVELS:
            for side in (1, -1) if ds else (1,):
                out.append((dh, ds, side))
    return out


def prepare_kernels(
    templates: list[FaceTemplate], cell: float, nrow: int, ignore_below: float
) -> int:
    """Build the kernels of ``templates`` for every view level now (tens of milliseconds),
    so that no frame pays for a level it is the first to need; returns how many exist."""
    if len(_PREPARED) > 1024:  # bounded, however many catalogues a process builds
        _PREPARED.clear()
        _PART_ARRAYS.clear()
    for t in templates:
        _PREPARED[id(t)] = t
    for q in view_levels():
        key = (tuple(id(t) for t in templates), cell, nrow, ignore_below, q)
        if key not in _LIST_KERNELS:
            _LIST_KERNELS[key] = _list_entry(templates, cell, nrow, ignore_below, q)
    return len(_KERNELS)


_RARE_LOADED = False


def load_rare_kernels(templates: list[FaceTemplate], config: TemplateConfig, nrow: int) -> None:
    """Load (or, the first time after an install, compile) the compiled code of the paths a
    stream takes only now and then, once per process: a placement judged on its own (generic
    templates) and the rail-gap check. Otherwise the first frame to need them pays for it
    mid-stream (~15 ms from numba's cache, ~1 s compiling)."""
    global _RARE_LOADED
    if _RARE_LOADED or not _k.HAVE_NUMBA or not templates:
        return
    zeros = np.zeros((nrow, 8))
    grid = EvidenceGrid(zeros, zeros.copy(), -0.04, config.cell_m, zeros.copy(), zeros.copy())
    match_at(grid, templates[0], 0.0, config, ViewSmear(config.cell_m, config.cell_m))
    rail_gap(grid, templates[0], 0.0, config.ignore_below_m)
    _RARE_LOADED = True


def _smear_bands(
    tmpl: FaceTemplate, dh: float, ds: float, side: int
) -> list[tuple[float, float, float, float]]:
    """The face rectangles (s0, s1, h0, h1) that smeared surfaces reach: ``dh`` above each
    pocket's floor, ``ds`` beside its visible side."""
    bands: list[tuple[float, float, float, float]] = []
    for p in tmpl.pockets:
        if dh > 0:
            bands.append((p.s0, p.s1, p.h0, p.h0 + dh))
        if ds > 0:
            bands.append(
                (p.s0, p.s0 + ds, p.h0, p.h1) if side > 0 else (p.s1 - ds, p.s1, p.h0, p.h1)
            )
    return bands


def smear_mask(tmpl: FaceTemplate, cell: float, nrow: int, dh: float, ds: float, side: int) -> F64:
    """1 on the template cells that noise-smeared surfaces behind the face can reach."""
    ncol = int(np.ceil(tmpl.width / cell - 1e-9))
    s_edges = -tmpl.width / 2 + cell * np.arange(ncol + 1)
    h_edges = cell * np.arange(nrow + 1)
    m = np.zeros((nrow, ncol))
    for s0, s1, h0, h1 in _smear_bands(tmpl, dh, ds, side):
        np.maximum(m, np.outer(cell_overlap(h_edges, h0, h1), cell_overlap(s_edges, s0, s1)), out=m)
    return (m > 0.3).astype(np.float64)


def _part_fraction(
    grid: EvidenceGrid, rect: FaceRect, s_center: float, h_lo: float, want: str
) -> tuple[float, float]:
    """(observed share, solid-or-through share) of the cells well inside ``rect``."""
    c = grid.cell
    s0 = s_center + rect.s0 + c
    s1 = s_center + rect.s1 - c
    if s1 <= s0:
        s0 = s1 = s_center + 0.5 * (rect.s0 + rect.s1)
    k0 = int(np.floor((s0 - grid.s0) / c))
    k1 = int(np.floor((s1 - grid.s0) / c)) + 1
    r0 = int(np.floor(max(rect.h0, h_lo) / c + 0.5))
    r1 = int(np.floor(rect.h1 / c - 0.5)) + 1
    nrow, ncol = grid.solid.shape
    if r1 <= r0:
        r1 = r0 + 1
    r0, r1 = max(0, min(r0, nrow)), max(0, min(r1, nrow))
    total = max(1, (k1 - k0) * (r1 - r0))
    k0c, k1c = max(0, k0), min(ncol, k1)
    if k1c <= k0c or r1 <= r0:
        return 0.0, 0.0
    S, B, K = grid.integrals
    observed = _box(K, r0, r1, k0c, k1c) / total
    s_sum = _box(S, r0, r1, k0c, k1c)
    b_sum = _box(B, r0, r1, k0c, k1c)
    tot = s_sum + b_sum
    if tot <= 0:
        return observed, 0.0
    return observed, (b_sum if want == "through" else s_sum) / tot


def _box(ii: F64, r0: int, r1: int, c0: int, c1: int) -> float:
    return float(ii[r1, c1] - ii[r0, c1] - ii[r1, c0] + ii[r0, c0])


@dataclass(frozen=True)
class RailGap:
    """The widest see-through run across a face's full-width boards from one end of a
    template placement in (see :func:`rail_gap`): its width (m), which end (+1: the high-s
    end) and the lateral coordinate where the face, by that run, ends."""

    width: float
    side: int = 0
    face_end: float = float("nan")


def rail_gap(grid: EvidenceGrid, tmpl: FaceTemplate, s_center: float, h_lo: float) -> RailGap:
    """See-through across the face's full-width boards (:attr:`FaceTemplate.rails`) from an
    end of the template's span in, by measured returns.

    A face's deck or cross board runs from one end to the other, so rays that pass the plane
    there mark space beyond the face's end. A template placed one block period off on a face
    partly out of view matches its blocks and pockets as well as the true placement, but its
    boards run on through that space. A run counts when no solid column lies between it and
    that end of the span (holes inside a deck, ribbed plastic, do not end the face). Cells
    without returns count only inside a run that measured returns show seen through over at
    least a third (dropout alone is no view through); rows below ``h_lo`` do not count."""
    if grid.behind_weight is None or not tmpl.rails:
        return RailGap(0.0)
    c = grid.cell
    ncol = grid.solid.shape[1]
    # (math's floor and ceil: numpy's on a scalar cost a ufunc call each, same values)
    k0 = max(0, math.floor((s_center - tmpl.width / 2 - grid.s0) / c))
    k1 = min(ncol, math.ceil((s_center + tmpl.width / 2 - grid.s0) / c))
    best = RailGap(0.0)
    for h0, h1 in tmpl.rails:
        r0 = max(math.ceil(max(h0, h_lo) / c - 1e-9), 0)
        r1 = min(math.floor(h1 / c + 1e-9), grid.solid.shape[0])
        if r1 <= r0 or k1 <= k0:
            continue
        if _k.HAVE_NUMBA:
            width, side, at = _k.rail_run(
                grid.solid, grid.through, grid.behind_weight, r0, r1, k0, k1, best.width, c
            )
            if side:
                best = RailGap(width, side, grid.s0 + (k0 + at) * c)
            continue
        S = grid.solid[r0:r1, k0:k1].sum(axis=0)
        B = grid.behind_weight[r0:r1, k0:k1].sum(axis=0)
        T = grid.through[r0:r1, k0:k1].sum(axis=0)
        solid = (S > T) & (S > 0.25)
        # Seen through, by measured returns or by none (a far background often returns
        # nothing); a run needs measured ones over a third of it, so dropout alone is no run.
        open_ = ~solid & (T > 0.25)
        seen = (B > S) & (B > 0.25)
        v, starts, ends = run_arrays(open_)
        for a, b in zip(starts[v].tolist(), ends[v].tolist(), strict=True):
            width = (b - a) * c
            if width <= best.width or 3 * int(seen[a:b].sum()) < b - a:
                continue
            if not solid[b:].any():  # from the high-s end in: the face ends at column a
                best = RailGap(width, 1, grid.s0 + (k0 + a) * c)
            elif not solid[:a].any():
                best = RailGap(width, -1, grid.s0 + (k0 + b) * c)
    return best


def check_parts(
    grid: EvidenceGrid,
    tmpl: FaceTemplate,
    s_center: float,
    config: TemplateConfig,
    view: ViewSmear | None = None,
) -> tuple[list[float | None], list[float | None], str, float | None, float | None]:
    """Pocket openness and column solidity; the first failure as (reason, value, threshold)."""
    h_lo = config.ignore_below_m
    if _k.HAVE_NUMBA:
        return _check_parts_compiled(grid, tmpl, s_center, config, view)
    pocket_vals: list[float | None] = []
    col_vals: list[float | None] = []
    fail: tuple[int, int, float] = (0, -1, float("nan"))  # (kind, part, value): _part_failure
    seen_pockets = 0
    for i, p in enumerate(tmpl.pockets):
        if view is not None:
            # Leave out the bands that noise-smeared surfaces behind the face reach.
            s0 = p.s0 + (view.ds if view.side > 0 else 0.0)
            s1 = p.s1 - (view.ds if view.side < 0 else 0.0)
            h0 = min(p.h0 + view.dh, p.h1 - 0.02)
            if s1 - s0 < 0.04:
                s0, s1 = p.s0, p.s1
            p = FaceRect(s0, s1, h0, p.h1)
        obs, frac = _part_fraction(grid, p, s_center, h_lo, "through")
        if obs < 0.3:
            pocket_vals.append(None)
            continue
        seen_pockets += 1
        pocket_vals.append(frac)
        if frac < config.min_pocket_open and not fail[0]:
            fail = (1, i, frac)
        # The upper half on its own: a pocket shorter than the template's (a deck board where
        # the opening should be) must not pass on the strength of its open lower part.
        upper = FaceRect(p.s0, p.s1, 0.5 * (max(p.h0, h_lo) + p.h1), p.h1)
        obs_u, frac_u = _part_fraction(grid, upper, s_center, h_lo, "through")
        if obs_u >= 0.3 and frac_u < config.min_pocket_open and not fail[0]:
            fail = (2, i, frac_u)
    band_lo, band_hi = tmpl.pocket_band
    seen_cols = 0
    for i, (a, b) in enumerate(tmpl.columns):
        rect = FaceRect(a, b, band_lo, band_hi)
        obs, frac = _part_fraction(grid, rect, s_center, h_lo, "solid")
        if obs < 0.3:
            col_vals.append(None)
            continue
        seen_cols += 1
        col_vals.append(frac)
        if frac < config.min_column_solid and not fail[0]:
            fail = (3, i, frac)
    if not fail[0]:
        if seen_pockets < 1:
            fail = (4, -1, float(seen_pockets))
        elif seen_cols < 2:
            fail = (5, -1, float(seen_cols))
    return pocket_vals, col_vals, *_part_failure(*fail, config)


def _part_failure(
    kind: int, i: int, value: float, config: TemplateConfig
) -> tuple[str, float | None, float | None]:
    """(reason, value, threshold) of a part check's first failure; kind 0: none, 1 pocket not
    open, 2 its upper half not open, 3 column not solid, 4 no pocket observed, 5 fewer than
    two columns observed (``_kernels.check_parts`` uses the same codes)."""
    if kind == 1:
        reason = f"pocket {i + 1} is not open (seen-through share)"
        return reason, float(value), config.min_pocket_open
    if kind == 2:
        reason = f"pocket {i + 1} is not open in its upper half (seen-through share)"
        return reason, float(value), config.min_pocket_open
    if kind == 3:
        return f"column {i + 1} is not solid (solid share)", float(value), config.min_column_solid
    if kind == 4:
        return "no pocket observed", float(value), 1.0
    if kind == 5:
        return "fewer than two columns observed", float(value), 2.0
    return "", None, None


def _part_arrays(tmpl: FaceTemplate) -> tuple[F64, F64]:
    hit = _PART_ARRAYS.get(id(tmpl))
    if hit is None or hit[0] is not tmpl:
        pockets = np.array([(p.s0, p.s1, p.h0, p.h1) for p in tmpl.pockets], np.float64)
        columns = np.array(tmpl.columns, np.float64)
        hit = (tmpl, pockets.reshape(-1, 4), columns.reshape(-1, 2))
        # Only prepared (catalogue) templates are kept: a generic reading is built anew for
        # every face, and keeping those would grow the table over a stream.
        if _PREPARED.get(id(tmpl)) is tmpl:
            if len(_PART_ARRAYS) > 1024:
                _PART_ARRAYS.clear()
            _PART_ARRAYS[id(tmpl)] = hit
    return hit[1], hit[2]


# Pocket and column tables per prepared template, keyed by id with the template kept alive.
_PART_ARRAYS: dict[int, tuple[FaceTemplate, F64, F64]] = {}
# The templates given to prepare_kernels (the detectors' catalogues), by id.
_PREPARED: dict[int, FaceTemplate] = {}


def _view_args(view: ViewSmear | None) -> F64:
    """A view smear as the compiled part checks take it: (ds, dh, side, on)."""
    v = (view.ds, view.dh, float(view.side), 1.0) if view is not None else (0.0, 0.0, 1.0, 0.0)
    return np.array(v, np.float64)


def _check_parts_compiled(
    grid: EvidenceGrid,
    tmpl: FaceTemplate,
    s_center: float,
    config: TemplateConfig,
    view: ViewSmear | None,
) -> tuple[list[float | None], list[float | None], str, float | None, float | None]:
    pockets, columns = _part_arrays(tmpl)
    S, B, K = grid.integrals
    band_lo, band_hi = tmpl.pocket_band
    pv, cv, kind, i, value = _k.check_parts(
        S,
        B,
        K,
        float(grid.s0),
        float(grid.cell),
        pockets,
        columns,
        float(band_lo),
        float(band_hi),
        _view_args(view),
        float(s_center),
        float(config.ignore_below_m),
        float(config.min_pocket_open),
        float(config.min_column_solid),
    )
    return _part_results(pv, cv, kind, i, value, config)


def _part_results(
    pv: F64, cv: F64, kind: int, i: int, value: float, config: TemplateConfig
) -> tuple[list[float | None], list[float | None], str, float | None, float | None]:
    """``check_parts``' result from the compiled check's shares (NaN: not observed) and its
    first failure (``_part_failure``'s codes)."""
    # NaN (not observed) is None; x != x tells NaN on the list's Python floats.
    pocket_vals = [None if x != x else x for x in pv.tolist()]
    col_vals = [None if x != x else x for x in cv.tolist()]
    return pocket_vals, col_vals, *_part_failure(int(kind), int(i), float(value), config)


def _low_agreement(
    tmpl: FaceTemplate, s_center: float, ag: float, cov: float, config: TemplateConfig
) -> TemplateMatch:
    """A candidate rejected before its parts are checked: its agreement is too low."""
    m = TemplateMatch(tmpl, s_center, ag, cov, [], [], False)
    m.reason, m.value, m.threshold = "template agreement too low", ag, config.min_score
    return m


def _checked_match(
    tmpl: FaceTemplate,
    s_center: float,
    ag: float,
    cov: float,
    parts: tuple[list[float | None], list[float | None], str, float | None, float | None],
) -> TemplateMatch:
    """A candidate with its part checks (``check_parts``' result): passed, or failed with
    the first failure's reason."""
    pockets, cols, reason, value, thr = parts
    m = TemplateMatch(tmpl, s_center, ag, cov, pockets, cols, False)
    if reason:
        m.reason, m.value, m.threshold = reason, value, thr
    else:
        m.passed = True
    return m


def agreement_at(
    grid: EvidenceGrid,
    tmpl: FaceTemplate,
    s_center: float,
    config: TemplateConfig,
    view: ViewSmear | None = None,
) -> tuple[float, float]:
    """Agreement and coverage of one template placed at ``s_center``."""
    nrow = grid.solid.shape[0]
    kern = kernel_of(*template_maps(tmpl, grid.cell, nrow, config.ignore_below_m, view))
    pad = kern.width_cells
    k = round((s_center - tmpl.width / 2 - grid.s0) / grid.cell) + pad
    ncol = grid.solid.shape[1] + 2 * pad
    if not 0 <= k < ncol - kern.width_cells + 1:
        return 0.0, 0.0
    integrals = _grid_integrals(grid, nrow, pad)
    if _k.HAVE_NUMBA:
        # That offset alone: the rectangles moved k columns, one shift (the same sums, and
        # the compiled signature of the full scores).
        I_a, I_k = integrals
        boxes = kern.boxes.copy()
        boxes[:, 2:4] += k
        ag1, cov1 = _k.template_scores(I_a.integral, I_k.integral, boxes, kern.vals, 1, kern.total)
        return float(ag1[0]), float(cov1[0])
    ag, cov = _scores(integrals, ncol, kern)
    return float(ag[k]), float(cov[k])


@dataclass(frozen=True)
class _Rects:
    """Weighted axis-aligned rectangles of a template map, in cells (half-open)."""

    r0: NDArray[np.intp]
    r1: NDArray[np.intp]
    c0: NDArray[np.intp]
    c1: NDArray[np.intp]
    val: F64


def match_at(
    grid: EvidenceGrid,
    tmpl: FaceTemplate,
    s_center: float,
    config: TemplateConfig,
    view: ViewSmear | None = None,
) -> TemplateMatch:
    """``tmpl`` judged at one placement: agreement and coverage, the part checks, and
    ``passed`` or the first failure (a part check, then the agreement)."""
    pockets, cols, reason, value, thr = check_parts(grid, tmpl, s_center, config, view)
    ag, cov = agreement_at(grid, tmpl, s_center, config, view)
    m = TemplateMatch(tmpl, s_center, ag, cov, pockets, cols, False)
    if reason:
        m.reason, m.value, m.threshold = reason, value, thr
    elif ag < config.min_score:
        m.reason, m.value, m.threshold = "template agreement too low", ag, config.min_score
    else:
        m.passed = True
    return m


def _rects_of(X: F64) -> _Rects:
    """Decompose a piecewise-constant map into rectangles: bands of identical rows, each
    split into runs of equal value (zero runs dropped)."""
    nr, nc = X.shape
    if nr == 0 or nc == 0:
        z = np.zeros(0, dtype=np.intp)
        return _Rects(z, z, z, z, np.zeros(0))
    if _k.HAVE_NUMBA:
        return _Rects(*_k.map_rects(np.ascontiguousarray(X, dtype=np.float64)))
    new_band = np.ones(nr, dtype=bool)
    new_band[1:] = np.any(X[1:] != X[:-1], axis=1)
    starts = np.flatnonzero(new_band)
    ends = np.append(starts[1:], nr)
    B = X[starts]
    change = np.ones(B.shape, dtype=bool)
    change[:, 1:] = B[:, 1:] != B[:, :-1]
    bi, c0 = np.nonzero(change)  # row-major: runs of a band in order
    c1 = np.empty_like(c0)
    c1[:-1] = c0[1:]
    last = np.ones(len(bi), dtype=bool)
    last[:-1] = bi[1:] != bi[:-1]
    c1[last] = nc
    val = B[bi, c0]
    keep = val != 0
    return _Rects(
        starts[bi[keep]].astype(np.intp),
        ends[bi[keep]].astype(np.intp),
        c0[keep].astype(np.intp),
        c1[keep].astype(np.intp),
        val[keep].astype(np.float64),
    )


@dataclass(frozen=True)
class _Kernel:
    """A template's scoring maps as rectangles: numerator terms on the occupancy-weighted and
    the known maps, and the denominator on the known map."""

    width_cells: int
    a: _Rects  # coefficients w(2T-1) on known*occ
    k: _Rects  # coefficients w(1-T) on known
    d: _Rects  # coefficients w on known
    total: float
    # All rectangles in one table for the compiled scorer: (r0, r1, c0, c1, term), values.
    boxes: NDArray[np.int64] = field(init=False, repr=False)
    vals: F64 = field(init=False, repr=False)

    def __post_init__(self) -> None:
        parts = [(self.a, 0), (self.k, 1), (self.d, 2)]
        boxes = np.concatenate(
            [np.column_stack([r.r0, r.r1, r.c0, r.c1, np.full(len(r.val), t)]) for r, t in parts]
        ).astype(np.int64)
        object.__setattr__(self, "boxes", np.ascontiguousarray(boxes.reshape(-1, 5)))
        object.__setattr__(self, "vals", np.concatenate([r.val for r, _ in parts]))


# Kernels by (geometry id, cell, rows, ignore_below, view level).
_KERNELS: dict[tuple, _Kernel] = {}


class _BandSums:
    """An integral image, summed over rectangles at every horizontal shift."""

    def __init__(self, integral: F64) -> None:
        self.integral = integral

    def sums(self, rs: _Rects, nk: int) -> F64:
        """Σ val · (sum of the map over each rectangle shifted right by k), for k < nk."""
        if len(rs.val) == 0:
            return np.zeros(nk)
        prof = self.integral[rs.r1] - self.integral[rs.r0]  # column profiles, one per rect
        # Windows of nk columns starting at each rectangle's edges: contiguous row copies.
        win = np.lib.stride_tricks.sliding_window_view(prof, nk, axis=1)
        rows = np.arange(len(rs.val))
        return rs.val @ (win[rows, rs.c1] - win[rows, rs.c0])


def _integral(M: F64) -> F64:
    out = np.zeros((M.shape[0] + 1, M.shape[1] + 1))
    np.cumsum(np.cumsum(M, axis=0), axis=1, out=out[1:, 1:])
    return out


def _grid_integrals(grid: EvidenceGrid, nrow: int, pad: int) -> tuple[_BandSums, _BandSums]:
    """Integral images of known*occ and known, padded by ``pad`` unknown columns each side."""
    if _k.HAVE_NUMBA:
        Ia, Ik = _k.grid_integrals(grid.solid, grid.through, nrow, pad)
        return _BandSums(Ia), _BandSums(Ik)
    S = grid.solid[:nrow]
    K = S + grid.through[:nrow]
    known = np.clip(K / 0.5, 0.0, 1.0)  # half a sample's weight makes a cell fully observed
    with np.errstate(invalid="ignore", divide="ignore"):
        occ_known = np.where(K > 0, S / K, 0.0) * known
    if pad:
        occ_known = np.pad(occ_known, ((0, 0), (pad, pad)))
        known = np.pad(known, ((0, 0), (pad, pad)))
    return _BandSums(_integral(occ_known)), _BandSums(_integral(known))


def _scores(
    integrals: tuple[_BandSums, _BandSums], ncol_padded: int, kern: _Kernel
) -> tuple[F64, F64]:
    """Agreement and coverage of a template's kernel at every offset of the padded grid.

    agreement = Σ w·known·(T·occ + (1−T)(1−occ)) / Σ w·known, as rectangle sums on integral
    images: the cost per offset is a few lookups per template rectangle.
    """
    I_a, I_k = integrals
    nk = ncol_padded - kern.width_cells + 1
    if nk <= 0:
        return np.zeros(0), np.zeros(0)
    if _k.HAVE_NUMBA:
        return _k.template_scores(I_a.integral, I_k.integral, kern.boxes, kern.vals, nk, kern.total)
    num = I_a.sums(kern.a, nk) + I_k.sums(kern.k, nk)
    den = I_k.sums(kern.d, nk)
    with np.errstate(invalid="ignore", divide="ignore"):
        agreement = np.where(den > 1e-9, num / den, 0.0)
    coverage = den / kern.total if kern.total > 0 else np.zeros_like(den)
    return agreement, coverage


def _peaks(score: F64, radius: int, count: int) -> list[int]:
    """Indices of up to ``count`` local maxima, each the best within ``radius``."""
    sc = score.copy()
    out: list[int] = []
    for _ in range(count):
        k = int(np.argmax(sc))
        if not np.isfinite(sc[k]):
            break
        out.append(k)
        sc[max(0, k - radius) : k + radius + 1] = -np.inf
    return out


def match_templates(
    grid: EvidenceGrid,
    templates: list[FaceTemplate],
    config: TemplateConfig,
    max_matches: int = 4,
    view: ViewSmear | None = None,
) -> tuple[list[TemplateMatch], list[TemplateMatch]]:
    """Accepted (non-overlapping) matches, best first, and the best rejected one per region."""
    nrow = grid.solid.shape[0]
    cands: list[tuple[float, int, int, float, float]] = []  # (rank, template, offset, ag, cov)
    per_t: list[tuple[F64, F64]] = []
    # Templates may hang out of the grid (a pallet half out of view) by up to their width.
    kernels, packed, pad = _kernels_of(templates, grid.cell, nrow, config.ignore_below_m, view)
    radius = max(2, round(0.05 / grid.cell))
    if _k.HAVE_NUMBA and packed is not None:
        # Every distinct kernel scored and ranked, the candidates listed in the order the loop
        # below lists them (template by template, each one's peaks in rank order) and judged,
        # in one compiled call.
        widths, pockets, p_start, columns, c_start, bands = _parts_table(templates)
        found, nks, AG, COV, Is, Ib, Io, tix, offs, cand, *judged = _k.match_grid(
            np.ascontiguousarray(grid.solid, dtype=np.float64),
            np.ascontiguousarray(grid.through, dtype=np.float64),
            pad,
            packed.boxes,
            packed.vals,
            packed.starts,
            packed.widths,
            packed.totals,
            float(config.min_coverage),
            radius,
            6,
            np.asarray(packed.unique_of, dtype=np.int64),
            float(grid.s0),
            float(grid.cell),
            widths,
            pockets,
            p_start,
            columns,
            c_start,
            bands,
            _view_args(view),
            float(config.ignore_below_m),
            float(config.min_pocket_open),
            float(config.min_column_solid),
            float(config.min_score),
            max_matches,
            _MAX_ALTERNATIVES,
        )
        if found:
            grid.__dict__["integrals"] = (Is, Ib, Io)  # EvidenceGrid.integrals, as computed
            return _matches_of(grid, templates, config, pad, tix, offs, cand, *judged)
        nks_l = nks.tolist()  # no candidate: the scores tell the best coverage seen
        for u in packed.unique_of:
            nk = max(nks_l[u], 0)
            per_t.append((AG[u, :nk], COV[u, :nk]))
    else:
        integrals = _grid_integrals(grid, nrow, pad)
        ncol = grid.solid.shape[1] + 2 * pad
        seen: dict[int, tuple[F64, F64]] = {}
        for ti, kern in enumerate(kernels):
            if id(kern) not in seen:  # identical faces of different types share their scores
                seen[id(kern)] = _scores(integrals, ncol, kern)
            ag, cov = seen[id(kern)]
            per_t.append((ag, cov))
            # Rank with the unobserved share counted as chance (0.5): a template that hangs out
            # of the view explains less than one that is seen whole.
            rank = np.where(cov >= config.min_coverage, ag * cov + 0.5 * (1.0 - cov), -np.inf)
            for k in _peaks(rank, radius=radius, count=6):
                cands.append((float(rank[k]), ti, k, float(ag[k]), float(cov[k])))
    accepted, rejected = _judge_candidates_py(
        grid, templates, config, max_matches, view, pad, cands
    )
    if not cands:
        best_cov = max((float(c.max()) for _, c in per_t if len(c)), default=0.0)
        rejected.append(
            TemplateMatch(
                templates[0] if templates else FaceTemplate("none", "short", 0, 0, (), (), ()),
                grid.s0,
                0.0,
                best_cov,
                [],
                [],
                False,
                "face too little observed for any template (coverage)",
                best_cov,
                config.min_coverage,
            )
        )
    return accepted, rejected


def _judge_candidates_py(
    grid: EvidenceGrid,
    templates: list[FaceTemplate],
    config: TemplateConfig,
    max_matches: int,
    view: ViewSmear | None,
    pad: int,
    cands: list[tuple[float, int, int, float, float]],
) -> tuple[list[TemplateMatch], list[TemplateMatch]]:
    """``match_templates``' pass over its candidates (rank, template, offset, agreement,
    coverage), best rank first: each either taken as a match, as an alternative of an earlier
    match whose span it overlaps, as the rejected one of its region, or passed over.
    ``_kernels.match_grid`` takes the same pass compiled."""
    cands = sorted(cands, key=lambda x: -x[0])
    accepted: list[TemplateMatch] = []
    rejected: list[TemplateMatch] = []
    taken: list[tuple[float, float]] = []
    examined = 0
    for _rank, ti, k, ag, cov in cands:
        tmpl = templates[ti]
        half = tmpl.width / 2
        s_center = grid.s0 + (k - pad) * grid.cell + half
        span = (s_center - half, s_center + half)
        owner = None
        for a, (t0, t1) in zip(accepted, taken, strict=True):
            if min(span[1], t1) - max(span[0], t0) > 0.25 * min(tmpl.width, t1 - t0):
                owner = a
                break
        if owner is not None and (
            ag < config.min_score or len(owner.alternatives) >= _MAX_ALTERNATIVES
        ):
            continue
        examined += 1
        if examined > 4 * max_matches + 8:
            break
        if ag < config.min_score:
            if owner is None and not any(abs(r.s_center - s_center) < 0.3 for r in rejected):
                rejected.append(_low_agreement(tmpl, s_center, ag, cov, config))
            continue
        m = _checked_match(tmpl, s_center, ag, cov, check_parts(grid, tmpl, s_center, config, view))
        if m.passed and owner is not None:
            owner.alternatives.append(m)
        elif m.passed:
            if len(accepted) < max_matches:
                accepted.append(m)
                taken.append(span)
        elif owner is None and not any(abs(r.s_center - m.s_center) < 0.3 for r in rejected):
            rejected.append(m)
    return accepted, rejected


def _matches_of(
    grid: EvidenceGrid,
    templates: list[FaceTemplate],
    config: TemplateConfig,
    pad: int,
    tix: NDArray[np.int64],
    offs: NDArray[np.int64],
    cand: F64,
    kept: NDArray[np.int64],
    role: NDArray[np.int64],
    owner: NDArray[np.int64],
    pv: F64,
    cv: F64,
    kinds: NDArray[np.int64],
    fail_i: NDArray[np.int64],
    fail_v: F64,
) -> tuple[list[TemplateMatch], list[TemplateMatch]]:
    """The matches of ``match_templates``' compiled pass over its candidates (each one's
    template ``tix``, offset ``offs`` and (rank, agreement, coverage) ``cand``), from
    ``_kernels.examine_candidates``' values: only the candidates it keeps become matches."""
    accepted: list[TemplateMatch] = []
    rejected: list[TemplateMatch] = []
    offs_l, tix_l, vals_l = offs.tolist(), tix.tolist(), cand.tolist()
    for j, (c, r) in enumerate(zip(kept.tolist(), role.tolist(), strict=True)):
        tmpl = templates[tix_l[c]]
        s_center = grid.s0 + (offs_l[c] - pad) * grid.cell + tmpl.width / 2
        _rank, ag, cov = vals_l[c]
        if r == 3:
            rejected.append(_low_agreement(tmpl, s_center, ag, cov, config))
            continue
        parts = _part_results(
            pv[j, : len(tmpl.pockets)],
            cv[j, : len(tmpl.columns)],
            kinds[j],
            fail_i[j],
            fail_v[j],
            config,
        )
        m = _checked_match(tmpl, s_center, ag, cov, parts)
        if r == 1:
            accepted.append(m)
        elif r == 2:
            accepted[int(owner[j])].alternatives.append(m)
        else:
            rejected.append(m)
    return accepted, rejected


def _parts_table(
    templates: list[FaceTemplate],
) -> tuple[F64, F64, NDArray[np.int64], F64, NDArray[np.int64], F64]:
    """The templates' widths, pockets and columns packed for ``examine_candidates``: pocket
    rows (s0, s1, h0, h1) and column rows (s0, s1) with each template's start, and pocket
    bands; one cache entry per template list (which it keeps alive)."""
    key = tuple(id(t) for t in templates)
    hit = _PARTS_TABLES.get(key)
    if hit is None:
        parts = [_part_arrays(t) for t in templates]
        p_start = np.cumsum([0] + [len(p) for p, _ in parts]).astype(np.int64)
        c_start = np.cumsum([0] + [len(c) for _, c in parts]).astype(np.int64)
        table = (
            np.array([t.width for t in templates], np.float64),
            np.ascontiguousarray(np.concatenate([p for p, _ in parts]).reshape(-1, 4)),
            p_start,
            np.ascontiguousarray(np.concatenate([c for _, c in parts]).reshape(-1, 2)),
            c_start,
            np.array([t.pocket_band for t in templates], np.float64).reshape(-1, 2),
        )
        if len(_PARTS_TABLES) > 64:
            _PARTS_TABLES.clear()
        hit = _PARTS_TABLES[key] = (tuple(templates), table)
    return hit[1]


_PARTS_TABLES: dict[tuple[int, ...], tuple[tuple[FaceTemplate, ...], tuple]] = {}
_MAX_ALTERNATIVES = 3  # other passing templates kept per match


def run_arrays(state: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Runs of equal values: (value, start, end) arrays, ends exclusive (int8 or bool)."""
    n = len(state)
    if n == 0:
        z = np.zeros(0, dtype=np.intp)
        return z.astype(state.dtype), z, z
    # (np.r_ would do, at several times the cost of the comparison on these short arrays)
    change = np.empty(n, dtype=bool)
    change[0] = True
    np.not_equal(state[1:], state[:-1], out=change[1:])
    starts = np.flatnonzero(change)
    ends = np.empty_like(starts)
    ends[:-1] = starts[1:]
    ends[-1] = n
    return state[starts], starts, ends


def _runs(state: NDArray[np.int8]) -> list[tuple[int, int, int]]:
    v, a, b = run_arrays(state)
    return list(zip(v.tolist(), a.tolist(), b.tolist(), strict=True))


def _clean_states(
    state: NDArray[np.int8], max_gap: int, max_rib: int, max_crack: int
) -> NDArray[np.int8]:
    """Bridge short unknown gaps, and absorb thin ribs and cracks into their surroundings.

    Real faces have ribs in the pockets (plastic pallets: solid runs up to ``max_rib``
    cells), recesses and cracks in the blocks (open runs up to ``max_crack``, narrower than
    any pocket) and dropout (unknown runs up to ``max_gap``). Each rule looks at the runs as
    they stood before it: a run between two runs of one known state that is short enough
    takes their state.
    """
    if _k.HAVE_NUMBA:
        return _k.clean_states(np.ascontiguousarray(state), max_gap, max_rib, max_crack)
    st = state.copy()
    for rule in ("gap", "rib", "crack", "gap"):
        v, a, b = run_arrays(st)
        if len(v) < 3:
            continue
        mid, left, right = v[1:-1], v[:-2], v[2:]
        length = (b - a)[1:-1]
        ok = (left == right) & (left != 0)
        if rule == "gap":
            ok &= (mid == 0) & (length <= max_gap)
        elif rule == "rib":
            ok &= (mid == 1) & (left == -1) & (length <= max_rib)
        else:
            ok &= (mid == -1) & (left == 1) & (length <= max_crack)
        for i in np.flatnonzero(ok):
            st[a[i + 1] : b[i + 1]] = left[i]
    return st


def generic_template(
    grid: EvidenceGrid, config: TemplateConfig
) -> list[tuple[FaceTemplate, float]]:
    """Size-agnostic block faces read off the evidence: columns and pockets low on the face.

    A face qualifies when, 3–5.5 cm above the base (inside every catalogue pocket, EPAL's and
    a GMA notch's alike), seen-through runs (pockets, 0.1–0.65 m wide) alternate with solid
    runs (columns, 0.03–0.45 m) for at least three columns, and solid material covers the
    pockets above (the deck). The template built from those runs is then checked like a
    catalogue one.
    """
    c = grid.cell
    r0 = round(0.03 / c)
    r1 = max(r0 + 1, round(0.055 / c))
    max_gap, max_rib, max_crack = max(1, round(0.03 / c)), int(0.025 / c), int(0.06 / c)
    if _k.HAVE_NUMBA and grid.solid.flags.c_contiguous and grid.through.flags.c_contiguous:
        v, a, b = _k.generic_runs(grid.solid, grid.through, r0, r1, max_gap, max_rib, max_crack)
        # The scan below, compiled: most faces hold no alternation that can be one.
        found: list[tuple[FaceTemplate, float]] = []
        for i, j in zip(*(x.tolist() for x in _k.generic_alternations(v, a, b, c)), strict=True):
            seq = list(zip(v[i:j].tolist(), a[i:j].tolist(), b[i:j].tolist(), strict=True))
            t = _template_from_runs(grid, seq, r0, r1)
            if t is not None:
                found.append(t)
        return found
    else:
        S = grid.solid[r0:r1].sum(axis=0)
        B = grid.through[r0:r1].sum(axis=0)
        K = S + B
        state = np.full(len(K), 0, dtype=np.int8)  # 0 unknown, 1 solid, -1 through
        state[(K > 0.25) & (S >= B)] = 1
        state[(K > 0.25) & (S < B)] = -1
        state = _clean_states(state, max_gap=max_gap, max_rib=max_rib, max_crack=max_crack)
        runs = _runs(state)
    out: list[tuple[FaceTemplate, float]] = []
    i = 0
    while i < len(runs):
        # Find maximal alternations solid, through, solid, ...
        if runs[i][0] != 1:
            i += 1
            continue
        seq = [runs[i]]
        j = i + 1
        while j + 1 < len(runs) and runs[j][0] == -1 and runs[j + 1][0] == 1:
            pw = (runs[j][2] - runs[j][1]) * c
            cw = (runs[j + 1][2] - runs[j + 1][1]) * c
            if not (0.1 <= pw <= 0.9 and 0.03 <= cw <= 0.45):
                break
            seq.extend([runs[j], runs[j + 1]])
            j += 2
        cols = seq[0::2]
        widths = [(r[2] - r[1]) * c for r in seq[1::2]]
        # Three or more columns with pockets up to 0.65 m; or two columns around one opening
        # of 0.35–0.9 m whose middle support is set back from the face (plastic pallets).
        two_sided = len(cols) == 2 and 0.35 <= widths[0] <= 0.9
        if (len(cols) >= 3 and max(widths) <= 0.65) or two_sided:
            first_w = (cols[0][2] - cols[0][1]) * c
            last_w = (cols[-1][2] - cols[-1][1]) * c
            if 0.03 <= first_w <= 0.45 and 0.03 <= last_w <= 0.45:
                t = _template_from_runs(grid, seq, r0, r1)
                if t is not None:
                    out.append(t)
        i = j if j > i + 1 else i + 1
    return out


_MAX_RECESS_M = 0.25  # deepest set-back of a middle support seen between two blocks
# A size-agnostic face's height when its deck's top is not seen (solid up to the grid's top: a
# load stands flush on it): the catalogue's block faces' (EPAL, ISO, half pallets).
_NOMINAL_FACE_HEIGHT_M = 0.144
GENERIC_WIDTH_M = (0.45, 1.7)  # outer width of a size-agnostic face read off the evidence


def _template_from_runs(
    grid: EvidenceGrid, seq: list[tuple[int, int, int]], r0: int, r1: int
) -> tuple[FaceTemplate, float] | None:
    """The template read off an alternation of runs, and its centre's lateral coordinate."""
    c = grid.cell
    left = grid.s0 + seq[0][1] * c
    right = grid.s0 + seq[-1][2] * c
    width = right - left
    if not GENERIC_WIDTH_M[0] <= width <= GENERIC_WIDTH_M[1]:
        return None
    mid = 0.5 * (left + right)
    pockets_s = [(grid.s0 + r[1] * c - mid, grid.s0 + r[2] * c - mid) for r in seq[1::2]]
    if len(pockets_s) == 1:
        # One opening between two blocks: the forks go either side of its middle support,
        # which must be there, set back from the face (a plastic pallet's recessed foot): rays
        # through the middle end shortly behind the plane. A pallet missing its middle block
        # shows the next block row, far behind.
        a, b = pockets_s[0]
        m, gap = 0.5 * (a + b), 0.05 * (b - a)
        if grid.behind_sum is None or grid.behind_weight is None:
            return None
        k0 = max(0, int(np.floor((mid + m - 2 * gap - grid.s0) / c)))
        k1 = int(np.ceil((mid + m + 2 * gap - grid.s0) / c))

        def depth_behind(h0: float, h1: float) -> float:
            ra, rb = round(h0 / c), max(round(h0 / c) + 1, round(h1 / c))
            w = grid.behind_weight[ra:rb, k0:k1].sum()
            return float(grid.behind_sum[ra:rb, k0:k1].sum() / w) if w >= 1.0 else np.inf

        # The support must be a vertical surface: the same depth low and high in the opening
        # (a horizontal one, like a bottom board seen from above, recedes with height).
        d_low, d_high = depth_behind(0.025, 0.035), depth_behind(0.05, 0.06)
        if not (max(d_low, d_high) <= _MAX_RECESS_M and abs(d_low - d_high) <= 0.04):
            return None
        pockets_s = [(a, m - gap), (m + gap, b)]
    # Pocket bottom/top from the vertical profile inside the pockets: open rows.
    nrow = grid.solid.shape[0]
    cols_idx = np.concatenate([np.arange(r[1], r[2]) for r in seq[1::2]])
    S = grid.solid[:, cols_idx].sum(axis=1)
    B = grid.through[:, cols_idx].sum(axis=1)
    open_row = B > S
    rows = np.arange(nrow)
    band_rows = rows[r0:r1]
    if not open_row[band_rows].mean() > 0.5:
        return None
    top = r1
    while top < nrow and open_row[top]:
        top += 1
    bottom = r0
    while bottom > 0 and open_row[bottom - 1]:
        bottom -= 1
    # Deck: solid rows directly above the pockets.
    deck_top = top
    while deck_top < nrow and S[deck_top] > B[deck_top]:
        deck_top += 1
    if deck_top - top < 1:
        return None  # nothing over the pockets: a gap between cartons, not a pallet
    h_pocket_lo = bottom * c if bottom > 0 else 0.0
    h_pocket_hi = top * c
    # Solid to the grid's top: the deck's top is not seen (a load flush with the face); the
    # height up to there would put the face centre centimetres high (2.8 cm on a 0.144 m face).
    height = deck_top * c
    if deck_top >= nrow:
        height = max(_NOMINAL_FACE_HEIGHT_M, h_pocket_hi + c)
    solids = [FaceRect(-width / 2, width / 2, h_pocket_hi, height)]
    if h_pocket_lo > 0:
        solids.append(FaceRect(-width / 2, width / 2, 0.0, h_pocket_lo))
    cols_s = [(grid.s0 + r[1] * c - mid, grid.s0 + r[2] * c - mid) for r in seq[0::2]]
    for a, b in cols_s:
        solids.append(FaceRect(a, b, 0.0, height))
    pockets = tuple(FaceRect(a, b, h_pocket_lo, h_pocket_hi) for a, b in pockets_s)
    tmpl = FaceTemplate(
        "generic",
        "unknown",
        round(width, 4),
        round(height, 4),
        tuple(solids),
        pockets,
        tuple((round(a, 4), round(b, 4)) for a, b in cols_s),
    )
    return tmpl, mid
