"""Pallet catalogue: 3D models of pallet types and the front-face templates derived from them.

A pallet type is a set of axis-aligned boxes (boards and blocks) in its *body frame*:
origin at the centre of the footprint on the floor, X along the length, Y along the width,
Z up. Its two faces are the one at X = -length/2 (``short``, as wide as the pallet's width)
and the one at Y = -width/2 (``long``, as wide as its length). The simulator renders the
boxes; the detector matches the face templates, which are the boxes flush with the face
plane seen head-on. One geometry serves both, so they cannot drift apart.

Dimensions of EPAL 1 follow the EPAL technical regulations (1200×800×144 mm; 22 mm boards,
78 mm blocks; corner blocks 145×100 mm, middle blocks 145×145 mm). Seen from the long side
the fork opening runs from the bottom board (22 mm) to the deck (122 mm): 100 mm tall,
because the cross boards above the blocks are only as wide as the blocks; the 78 mm figure
sometimes quoted is the block height. Other types are typical constructions; their
dimensions are stated in the entries below and can be replaced from YAML.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from scipy import ndimage

__all__ = [
    "BUILTIN_TYPES",
    "FaceTemplate",
    "PalletType",
    "block_pallet",
    "cell_overlap",
    "get_pallet_type",
    "load_catalogue",
    "pallet_type_from_dict",
    "stringer_pallet",
]

FACES = ("short", "long")
_FLUSH_EPS = 0.004  # a box whose side lies within this of the face plane is part of the face


@dataclass(frozen=True)
class Box:
    """Axis-aligned box in the pallet body frame, metres: (xmin, ymin, zmin, xmax, ymax, zmax)."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    part: str = "board"  # "block", "board", "stringer", "deck": for diagnostics and colours


@dataclass(frozen=True)
class FaceRect:
    """A rectangle on a face, in face coordinates: s lateral (pallet y, left positive) from the
    face centre line, h height above the pallet base."""

    s0: float
    s1: float
    h0: float
    h1: float

    @property
    def center(self) -> tuple[float, float]:
        return 0.5 * (self.s0 + self.s1), 0.5 * (self.h0 + self.h1)

    @property
    def width(self) -> float:
        return self.s1 - self.s0

    @property
    def height(self) -> float:
        return self.h1 - self.h0


@dataclass(frozen=True)
class FaceTemplate:
    """The head-on binary template of one face of one pallet type.

    ``solids`` are the rectangles of material flush with the face plane; ``pockets`` the fork
    openings; ``columns`` the s-intervals of the blocks or stringers (the load-bearing zones
    the pose refit uses).
    """

    pallet_type: str
    face: str
    width: float
    height: float
    solids: tuple[FaceRect, ...]
    pockets: tuple[FaceRect, ...]
    columns: tuple[tuple[float, float], ...]

    def raster(self, s_edges: NDArray[np.float64], h_edges: NDArray[np.float64]) -> NDArray:
        """Fraction of each cell covered by solid material (rows = h, cols = s)."""
        s_edges = np.asarray(s_edges, dtype=np.float64)
        h_edges = np.asarray(h_edges, dtype=np.float64)
        out = np.zeros((len(h_edges) - 1, len(s_edges) - 1))
        for r in self.solids:
            fs = cell_overlap(s_edges, r.s0, r.s1)
            fh = cell_overlap(h_edges, r.h0, r.h1)
            out += np.outer(fh, fs)
        # Overlapping rectangles (a block under a board) must not count twice.
        return np.clip(out, 0.0, 1.0)

    @cached_property
    def pocket_band(self) -> tuple[float, float]:
        """The h-interval shared by all pockets (where columns are solid and pockets empty)."""
        if not self.pockets:
            return (0.0, self.height)
        return (max(p.h0 for p in self.pockets), min(p.h1 for p in self.pockets))

    @cached_property
    def rails(self) -> tuple[tuple[float, float], ...]:
        """The h-intervals of boards that run across the whole face (deck and bottom boards,
        cross boards): a face is solid there from one end to the other."""
        tol = 0.01 * self.width
        out = {
            (r.h0, r.h1)
            for r in self.solids
            if r.s0 <= -self.width / 2 + tol and r.s1 >= self.width / 2 - tol
        }
        return tuple(sorted(out))

    @property
    def pocket_centers(self) -> list[tuple[float, float]]:
        return [p.center for p in self.pockets]


@dataclass(frozen=True)
class PalletType:
    """A pallet model: named boxes in the body frame, and its two face templates."""

    name: str
    length: float
    width: float
    height: float
    boxes: tuple[Box, ...]
    description: str = ""
    aliases: tuple[str, ...] = field(default=())

    @cached_property
    def faces(self) -> dict[str, FaceTemplate]:
        return {f: _face_template(self, f) for f in FACES}

    def face_width(self, face: str) -> float:
        return self.width if face == "short" else self.length

    def face_depth(self, face: str) -> float:
        return self.length if face == "short" else self.width

    def T_body_pallet(self, face: str) -> NDArray[np.float64]:
        """Pose of the pallet frame of ``face`` (CONVENTIONS.md) in the body frame."""
        T = np.eye(4)
        if face == "short":
            # x = +X (into the pallet), z = +Z, y = z × x = +Y
            T[:3, :3] = np.eye(3)
            T[:3, 3] = (-self.length / 2, 0.0, self.height / 2)
        elif face == "long":
            # x = +Y, z = +Z, y = z × x = -X
            T[:3, 0] = (0.0, 1.0, 0.0)
            T[:3, 1] = (-1.0, 0.0, 0.0)
            T[:3, 2] = (0.0, 0.0, 1.0)
            T[:3, 3] = (0.0, -self.width / 2, self.height / 2)
        else:
            raise ValueError(f"face must be 'short' or 'long', got {face!r}")
        return T

    def model_points(self, spacing: float = 0.02) -> NDArray[np.float64]:
        """Points on the surfaces of the boxes (body frame), for ADD-style metrics."""
        pts = []
        for b in self.boxes:
            lo, hi = np.array(b.lo), np.array(b.hi)
            for axis in range(3):
                others = [a for a in range(3) if a != axis]
                n0 = max(2, int(np.ceil((hi[others[0]] - lo[others[0]]) / spacing)) + 1)
                n1 = max(2, int(np.ceil((hi[others[1]] - lo[others[1]]) / spacing)) + 1)
                g0, g1 = np.meshgrid(
                    np.linspace(lo[others[0]], hi[others[0]], n0),
                    np.linspace(lo[others[1]], hi[others[1]], n1),
                )
                for side in (lo[axis], hi[axis]):
                    p = np.empty((g0.size, 3))
                    p[:, axis] = side
                    p[:, others[0]] = g0.ravel()
                    p[:, others[1]] = g1.ravel()
                    pts.append(p)
        return np.unique(np.round(np.concatenate(pts), 5), axis=0)


def cell_overlap(edges: NDArray[np.float64], a: float, b: float) -> NDArray[np.float64]:
    """Share of each cell between consecutive ``edges`` that lies within [a, b]."""
    lo = np.maximum(edges[:-1], a)
    hi = np.minimum(edges[1:], b)
    return np.clip(hi - lo, 0.0, None) / np.diff(edges)


def _face_template(pt: PalletType, face: str) -> FaceTemplate:
    solids: list[FaceRect] = []
    for b in pt.boxes:
        if face == "short" and b.lo[0] <= -pt.length / 2 + _FLUSH_EPS:
            solids.append(FaceRect(b.lo[1], b.hi[1], b.lo[2], b.hi[2]))
        elif face == "long" and b.lo[1] <= -pt.width / 2 + _FLUSH_EPS:
            solids.append(FaceRect(-b.hi[0], -b.lo[0], b.lo[2], b.hi[2]))
    width = pt.face_width(face)
    # Rasterize at 2 mm to find the pockets: empty regions at least 60 mm wide and 40 mm tall.
    res = 0.002
    s_edges = np.arange(-width / 2, width / 2 + res / 2, res)
    h_edges = np.arange(0.0, pt.height + res / 2, res)
    tmp = FaceTemplate(pt.name, face, width, pt.height, tuple(solids), (), ())
    mask = tmp.raster(s_edges, h_edges) > 0.5
    labels, _ = ndimage.label(~mask)
    # Snap pocket bounds to the exact edges of the solids (the raster is only 2 mm).
    s_marks = np.array(sorted({-width / 2, width / 2, *(x for r in solids for x in (r.s0, r.s1))}))
    h_marks = np.array(sorted({0.0, pt.height, *(x for r in solids for x in (r.h0, r.h1))}))

    def snap(x: float, marks: NDArray[np.float64]) -> float:
        return round(float(marks[np.argmin(np.abs(marks - x))]), 5)

    pockets: list[FaceRect] = []
    for i, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        comp = labels[sl] == i
        # Keep the columns of the component that are open over a fork's height; this trims
        # thin floor-level strips (between bottom boards) off a notch.
        tall = comp.sum(axis=0) * res >= 0.03
        if tall.sum() * res < 0.06:
            continue
        cols = np.flatnonzero(tall) + sl[1].start
        rows_open = comp[:, tall].mean(axis=1) >= 0.5
        rows = np.flatnonzero(rows_open) + sl[0].start
        if cols[0] == 0 or cols[-1] == len(s_edges) - 2 or h_edges[rows[0]] > 0.05:
            continue  # touches the face's side (not enclosed) or floats high (a deck gap)
        s0, s1 = snap(s_edges[cols[0]], s_marks), snap(s_edges[cols[-1] + 1], s_marks)
        h0, h1 = snap(h_edges[rows[0]], h_marks), snap(h_edges[rows[-1] + 1], h_marks)
        pockets.append(FaceRect(s0, s1, h0, h1))
    pockets.sort(key=lambda p: p.s0)
    # Columns: the solid s-intervals between and beside the pockets, in the pocket band.
    columns: list[tuple[float, float]] = []
    if pockets:
        bounds = [-width / 2] + [x for p in pockets for x in (p.s0, p.s1)] + [width / 2]
        for k in range(0, len(bounds), 2):
            if bounds[k + 1] - bounds[k] > 1e-3:
                columns.append((round(float(bounds[k]), 5), round(float(bounds[k + 1]), 5)))
    return FaceTemplate(
        pt.name, face, width, pt.height, tuple(solids), tuple(pockets), tuple(columns)
    )


def _spread(total: float, widths: Sequence[float]) -> list[tuple[float, float]]:
    """Place boards of ``widths`` across ``total`` with the outer ones flush and equal gaps."""
    widths = list(widths)
    if len(widths) == 1:
        return [(-widths[0] / 2, widths[0] / 2)]
    gap = (total - sum(widths)) / (len(widths) - 1)
    if gap < -1e-9:
        raise ValueError(f"boards {widths} do not fit in {total} m")
    out, pos = [], -total / 2
    for w in widths:
        out.append((pos, pos + w))
        pos += w + gap
    return out


def block_pallet(
    name: str,
    length: float,
    width: float,
    *,
    block_x: Sequence[float],
    block_y: Sequence[float],
    block_height: float = 0.078,
    top_thickness: float = 0.022,
    cross_thickness: float = 0.022,
    bottom_thickness: float = 0.022,
    top_boards: Sequence[float] | None = None,
    bottom: str = "length",
    description: str = "",
    aliases: Iterable[str] = (),
) -> PalletType:
    """A block pallet: a grid of blocks, cross boards over each block row, a deck, a base.

    ``block_x``/``block_y`` are the block sizes along X (length) and Y (width), outer ones
    flush with the edges. ``top_boards`` are the deck board widths across Y (boards run along
    X); ``None`` gives a closed deck. ``bottom`` is where the bottom boards run: ``"length"``
    (along X under each block row, as EPAL), ``"width"``, ``"perimeter"`` (both outer rings
    plus the middle) or ``"none"``. A zero ``cross_thickness`` puts the deck on the blocks.
    """
    xs = _spread(length, block_x)
    ys = _spread(width, block_y)
    z0 = bottom_thickness if bottom != "none" else 0.0
    z1 = z0 + block_height
    z2 = z1 + cross_thickness
    z3 = z2 + top_thickness
    boxes: list[Box] = []
    if bottom in ("length", "perimeter"):
        for y0, y1 in ys:
            boxes.append(Box((-length / 2, y0, 0.0), (length / 2, y1, z0), "board"))
    if bottom in ("width", "perimeter"):
        for x0, x1 in xs:
            boxes.append(Box((x0, -width / 2, 0.0), (x1, width / 2, z0), "board"))
    if bottom not in ("length", "width", "perimeter", "none"):
        raise ValueError(f"bottom must be length, width, perimeter or none, got {bottom!r}")
    for x0, x1 in xs:
        for y0, y1 in ys:
            boxes.append(Box((x0, y0, z0), (x1, y1, z1), "block"))
    if cross_thickness > 0:
        for x0, x1 in xs:
            boxes.append(Box((x0, -width / 2, z1), (x1, width / 2, z2), "board"))
    if top_boards is None:
        boxes.append(Box((-length / 2, -width / 2, z2), (length / 2, width / 2, z3), "deck"))
    else:
        for y0, y1 in _spread(width, top_boards):
            boxes.append(Box((-length / 2, y0, z2), (length / 2, y1, z3), "deck"))
    return PalletType(name, length, width, z3, tuple(boxes), description, tuple(aliases))


def stringer_pallet(
    name: str,
    length: float,
    width: float,
    *,
    stringers: int = 3,
    stringer_width: float = 0.038,
    stringer_height: float = 0.089,
    deck_thickness: float = 0.016,
    top_boards: int = 7,
    bottom_boards: int = 3,
    board_width: float = 0.140,
    notch_width: float = 0.229,
    notch_height: float = 0.038,
    description: str = "",
    aliases: Iterable[str] = (),
) -> PalletType:
    """A stringer pallet: stringers along X, deck boards across them (along Y).

    The outer stringers carry two notches (partial four-way entry) centred at ±length/4;
    ``notch_width = 0`` gives a two-way pallet.
    """
    ys = _spread(width, [stringer_width] * stringers)
    z0 = deck_thickness
    z1 = z0 + stringer_height
    z2 = z1 + deck_thickness
    boxes: list[Box] = []
    for x0, x1 in _spread(length, [board_width] * bottom_boards):
        boxes.append(Box((x0, -width / 2, 0.0), (x1, width / 2, z0), "board"))
    notches = (
        [
            (-length / 4 - notch_width / 2, -length / 4 + notch_width / 2),
            (length / 4 - notch_width / 2, length / 4 + notch_width / 2),
        ]
        if notch_width > 0
        else []
    )
    for y0, y1 in ys:
        if notches:
            # The stringer is split into full-height pieces and short pieces over the notches.
            cuts = [-length / 2] + [x for n in notches for x in n] + [length / 2]
            for k in range(0, len(cuts) - 1):
                a, b = cuts[k], cuts[k + 1]
                zlo = z0 + notch_height if k % 2 == 1 else z0
                boxes.append(Box((a, y0, zlo), (b, y1, z1), "stringer"))
        else:
            boxes.append(Box((-length / 2, y0, z0), (length / 2, y1, z1), "stringer"))
    for x0, x1 in _spread(length, [board_width] * top_boards):
        boxes.append(Box((x0, -width / 2, z1), (x1, width / 2, z2), "deck"))
    return PalletType(name, length, width, z2, tuple(boxes), description, tuple(aliases))


def _builtin() -> dict[str, PalletType]:
    types = [
        block_pallet(
            "epal",
            1.2,
            0.8,
            block_x=[0.145, 0.145, 0.145],
            block_y=[0.100, 0.145, 0.100],
            top_boards=[0.145, 0.100, 0.145, 0.100, 0.145],
            bottom="length",
            description="EPAL/EUR 1, 1200×800×144 mm (EPAL technical regulations)",
            aliases=("eur", "eur1", "epal1"),
        ),
        block_pallet(
            "iso_1200x1000",
            1.2,
            1.0,
            block_x=[0.145, 0.145, 0.145],
            block_y=[0.145, 0.145, 0.145],
            top_boards=[0.145, 0.120, 0.145, 0.120, 0.145, 0.120, 0.145],
            bottom="perimeter",
            description="ISO 6780 1200×1000×144 mm block pallet, perimeter base (typical build)",
            aliases=("iso1", "fin"),
        ),
        block_pallet(
            "half_800x600",
            0.8,
            0.6,
            block_x=[0.145, 0.145, 0.145],
            block_y=[0.100, 0.100, 0.100],
            top_boards=[0.145, 0.100, 0.145],
            bottom="length",
            description="Half pallet 800×600×144 mm (EPAL 6 style, typical build)",
            aliases=("epal6", "half"),
        ),
        stringer_pallet(
            "gma_stringer",
            1.219,
            1.016,
            description="GMA 48×40 in stringer pallet, notched, 121 mm tall (typical build)",
            aliases=("gma", "gma48x40"),
        ),
        block_pallet(
            "gma_block",
            1.219,
            1.016,
            block_x=[0.140, 0.140, 0.140],
            block_y=[0.140, 0.140, 0.140],
            block_height=0.089,
            top_thickness=0.019,
            cross_thickness=0.019,
            bottom_thickness=0.019,
            top_boards=[0.140] * 7,
            bottom="perimeter",
            description="GMA 48×40 in block pallet, 146 mm tall (typical build)",
            aliases=("gma_block48x40",),
        ),
    ]
    return {t.name: t for t in types}


BUILTIN_TYPES: dict[str, PalletType] = _builtin()


def get_pallet_type(name: str, extra: Mapping[str, PalletType] | None = None) -> PalletType:
    """Look a type up by name or alias (case-insensitive)."""
    pool = {**BUILTIN_TYPES, **(extra or {})}
    key = name.lower()
    for t in pool.values():
        if t.name.lower() == key or key in (a.lower() for a in t.aliases):
            return t
    raise ValueError(f"unknown pallet type {name!r}; known: {', '.join(sorted(pool))}")


def pallet_type_from_dict(d: Mapping[str, Any], where: str = "pallet type") -> PalletType:
    """Build a type from a YAML mapping (``kind: block`` or ``kind: stringer``; sizes in m)."""
    d = dict(d)
    try:
        name = str(d.pop("name"))
        kind = str(d.pop("kind", "block"))
        length = float(d.pop("length"))
        width = float(d.pop("width"))
    except KeyError as e:
        raise ValueError(f"{where}: missing field {e.args[0]!r}") from None
    where = f"{where} {name!r}"
    if not (0.2 <= length <= 3.0 and 0.2 <= width <= 3.0):
        raise ValueError(f"{where}: length and width must be in metres (0.2–3 m)")
    try:
        if kind == "block":
            return block_pallet(name, length, width, **d)
        if kind == "stringer":
            return stringer_pallet(name, length, width, **d)
    except TypeError as e:
        raise ValueError(f"{where}: {e}") from None
    raise ValueError(f"{where}: kind must be 'block' or 'stringer', got {kind!r}")


def load_catalogue(path: str | Path) -> dict[str, PalletType]:
    """Load user-defined pallet types from a YAML file (a list under ``pallet_types``)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ValueError(f"{path}: cannot read pallet types: {e}") from None
    items = data.get("pallet_types") if isinstance(data, dict) else data
    if not isinstance(items, list):
        raise ValueError(f"{path}: expected a list under 'pallet_types'")
    out = {}
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise ValueError(f"{path}: pallet_types[{i}] must be a mapping")
        t = pallet_type_from_dict(item, where=f"{path}: pallet_types[{i}]")
        out[t.name] = t
    return out
