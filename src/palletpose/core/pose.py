"""Stages 7–8: width gate, pose refit on the block/stringer zones, yaw check, pose assembly.

The refit uses only samples that lie on the face plane inside the template's columns (blocks
or stringers), so pockets, loads and the floor cannot tilt it; a Tukey-weighted total least
squares line in the floor plane gives yaw and distance. The lateral position comes from the
column edges next to the pockets: the seen-through share of fine (2 mm) bins along the pocket
band is fitted with the template's step profile shifted by a sub-millimetre offset. The outer
edges, which a neighbouring pallet or a wall can hide, serve only the width gate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from palletpose.catalogue import FaceTemplate
from palletpose.config import PoseConfig
from palletpose.core import _kernels as _k
from palletpose.core.face_plane import fit_line_lsq
from palletpose.core.template import Evidence, FaceFrame

__all__ = [
    "EdgeFit",
    "PlaneRefit",
    "column_cores",
    "column_mask",
    "edge_window",
    "fit_lateral_offset",
    "lateral_band",
    "measure_outer_edges",
    "refit_plane",
]

F64 = NDArray[np.float64]
FINE_BIN = 0.002


@dataclass
class PlaneRefit:
    face: FaceFrame
    sigma_m: float  # robust spread of the column samples about the plane
    samples: int
    yaw_change_deg: float


def column_cores(tmpl: FaceTemplate, margin: float = 0.01) -> list[tuple[float, float]]:
    """The template's columns less a margin each side (at most a quarter of the column)."""
    return [(a + mg, b - mg) for a, b in tmpl.columns for mg in (min(margin, 0.25 * (b - a)),)]


def column_mask(
    s_rel: NDArray, h: NDArray, tmpl: FaceTemplate, h_lo: float, margin: float = 0.01
) -> NDArray[np.bool_]:
    m = np.zeros(len(s_rel), dtype=bool)
    for lo, hi in column_cores(tmpl, margin):
        m |= (s_rel >= lo) & (s_rel <= hi)
    return m & (h >= h_lo) & (h <= tmpl.height - 0.005)


def refit_plane(
    ev: Evidence,
    face: FaceFrame,
    tmpl: FaceTemplate,
    s_center: float,
    t_solid: float,
    viewpoint: F64,
    h_lo: float,
    config: PoseConfig,
    min_sigma: float = 1e-4,
) -> PlaneRefit | None:
    """Robust refit of the face plane on the column samples.

    ``min_sigma`` (the face noise measured while polishing) bounds the robust scale from
    below: on quantized depth most samples share a few values, their MAD can be zero and the
    Tukey weights would lock the plane onto one disparity level."""
    cur = face
    sel = None
    sigma = float("nan")
    contiguous = ev.level.flags.c_contiguous or ev.level.flags.f_contiguous
    if _k.HAVE_NUMBA and len(ev.s) and contiguous:
        cols = np.array(column_cores(tmpl), dtype=np.float64).reshape(-1, 2)
        ok, n, off, o, sigma, count = _k.refit_columns(
            ev.level,
            ev.s,
            ev.h,
            ev.dist,
            np.asarray(viewpoint, dtype=np.float64),
            np.asarray(face.normal, dtype=np.float64),
            float(face.offset),
            np.asarray(face.origin_ab, dtype=np.float64),
            float(face.reference),
            cols,
            float(s_center),
            float(t_solid),
            float(h_lo),
            float(tmpl.height - 0.005),
            config.iterations,
            float(min_sigma),
        )
        if not ok:
            return None
        cur = FaceFrame(n, float(off), o, face.reference)
        return PlaneRefit(cur, float(sigma), int(count), _yaw_change(face, cur))
    for it in range(config.iterations):
        e = ev.recross(viewpoint, cur) if it else ev
        on = np.abs(e.dist) <= t_solid
        sel = on & column_mask(e.s - s_center, e.h, tmpl, h_lo)
        if sel.sum() < 10:
            return None
        ab = ev.level[sel, :2].astype(np.float64)
        res = ab @ cur.normal + cur.offset
        med = float(np.median(res))
        sigma = max(1.4826 * float(np.median(np.abs(res - med))), min_sigma)
        u = (res - med) / (4.685 * sigma)
        w = np.where(np.abs(u) < 1, (1 - u**2) ** 2, 0.0)
        if w.sum() < 5:
            w = np.ones(len(res))
        n, off = fit_line_lsq(ab, viewpoint[:2], w)
        # Keep the lateral origin on the new plane, nearest to the old one.
        o = cur.origin_ab
        o_new = o - n * (n @ o + off)
        cur = FaceFrame(n, off, o_new, cur.reference)
    assert sel is not None
    return PlaneRefit(cur, sigma, int(sel.sum()), _yaw_change(face, cur))


def _yaw_change(face: FaceFrame, cur: FaceFrame) -> float:
    a, b = face.normal, cur.normal
    if a.dtype == b.dtype == np.float64:
        # The cross term in Python floats (numpy's float64 products, without its scalars).
        a0, a1 = a.tolist()
        b0, b1 = b.tolist()
        return float(np.degrees(np.arctan2(a0 * b1 - a1 * b0, a @ b)))
    return float(np.degrees(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)))


def _fine_profile(
    ev: Evidence,
    solid: NDArray,
    through: NDArray,
    s_lo: float,
    nbin: int,
    h0: float,
    h1: float,
) -> tuple[F64, F64]:
    """Solid share and sample count per fine bin along s, over heights h0..h1."""
    if _k.HAVE_NUMBA and ev.s.dtype == np.float32 and ev.h.dtype == np.float32:
        S, B = _k.fine_profile(ev.s, ev.h, solid, through, float(s_lo), nbin, h0, h1, FINE_BIN)
    else:
        rows = (ev.h >= h0) & (ev.h <= h1)
        k = np.floor((ev.s - np.float32(s_lo)) / np.float32(FINE_BIN))
        ok = rows & (k >= 0) & (k < nbin)
        ki = k[ok].astype(np.int64)
        S = np.bincount(ki, weights=solid[ok], minlength=nbin)
        B = np.bincount(ki, weights=through[ok], minlength=nbin)
    n = S + B
    # Divided only where there are samples (no 0/0 to silence; the others stay 0).
    p = np.divide(S, n, out=np.zeros(S.shape), where=n > 0)  # (empty bincounts are int)
    return p, n


_SHIFTS: dict[float, F64] = {}


def _shifts(search_m: float) -> F64:
    """The lateral fit's trial shifts, 1 mm apart within ±``search_m`` (one array per value)."""
    out = _SHIFTS.get(search_m)
    if out is None:
        if len(_SHIFTS) > 64:
            _SHIFTS.clear()
        out = _SHIFTS[search_m] = np.arange(-search_m, search_m + 1e-9, 0.001)
        out.flags.writeable = False
    return out


def lateral_band(tmpl: FaceTemplate) -> tuple[float, float]:
    """The heights (h0, h1) of the pocket band whose profile :func:`fit_lateral_offset` fits:
    the band less a centimetre each side, above 3 cm (the whole band where that leaves none)."""
    band_lo, band_hi = tmpl.pocket_band
    h0 = max(band_lo + 0.01, 0.03)
    h1 = band_hi - 0.01
    if h1 <= h0:
        h0, h1 = band_lo, band_hi
    return h0, h1


def edge_window(tmpl: FaceTemplate, tol: float) -> tuple[float, float, float, int]:
    """:func:`measure_outer_edges`' band (h0, h1), its window's half width about each nominal
    edge (the width gate's tolerance and 4 cm) and the window's fine bins."""
    band_lo, band_hi = tmpl.pocket_band
    h0 = max(band_lo + 0.01, 0.03)
    h1 = max(h0 + 0.01, band_hi - 0.01)
    win = tol + 0.04
    return h0, h1, win, int(np.ceil(2 * win / FINE_BIN))


def fit_lateral_offset(
    ev: Evidence,
    solid: NDArray,
    through: NDArray,
    tmpl: FaceTemplate,
    s_center: float,
    search_m: float = 0.025,
) -> tuple[float, float, int]:
    """Sub-millimetre lateral offset of the template from its interior column edges.

    Returns (offset to add to s_center, residual rms of the profile fit, samples used).
    """
    h0, h1 = lateral_band(tmpl)
    cols = tmpl.columns
    if len(cols) < 2:
        return 0.0, float("nan"), 0
    if _k.HAVE_NUMBA and ev.s.dtype == np.float32 and ev.h.dtype == np.float32:
        off, rms, n_prof = _k.lateral_offset(
            ev.s,
            ev.h,
            solid,
            through,
            float(s_center),
            np.asarray(cols, np.float64),
            float(h0),
            float(h1),
            float(search_m),
            _shifts(search_m),
            FINE_BIN,
        )
        return float(off), float(rms), int(n_prof)
    # Interior domain: from the middle of the first column to the middle of the last.
    d0 = 0.5 * (cols[0][0] + cols[0][1])
    d1 = 0.5 * (cols[-1][0] + cols[-1][1])
    s_lo = s_center + d0 - search_m
    nbin = int(np.ceil((d1 - d0 + 2 * search_m) / FINE_BIN))
    p, n = _fine_profile(ev, solid, through, s_lo, nbin, h0, h1)
    centers = s_lo + (np.arange(nbin) + 0.5) * FINE_BIN - s_center
    edges = s_lo + np.arange(nbin + 1) * FINE_BIN - s_center
    w = np.sqrt(n)
    shifts = _shifts(search_m)
    # Within the pocket band the template is solid exactly on its columns: the expected solid
    # share of each bin is its overlap with the shifted columns (all shifts at once).
    e0 = edges[:-1][None, :] - shifts[:, None]
    e1 = edges[1:][None, :] - shifts[:, None]
    tau = np.zeros_like(e0)
    for a, b in cols:
        tau += np.clip(np.minimum(e1, b) - np.maximum(e0, a), 0.0, None)
    tau /= FINE_BIN
    c = centers[None, :] - shifts[:, None]
    ww = w[None, :] * ((c >= d0) & (c <= d1))
    sse = np.sum(ww * (p[None, :] - tau) ** 2, axis=1) / np.maximum(ww.sum(axis=1), 1e-9)
    i = int(np.argmin(sse))
    off = float(shifts[i])
    if 0 < i < len(shifts) - 1:
        a, b, c = sse[i - 1], sse[i], sse[i + 1]
        den = a - 2 * b + c
        if den > 1e-12:
            off += 0.001 * 0.5 * (a - c) / den
    return off, float(np.sqrt(sse[i])), int(n.sum())


@dataclass
class EdgeFit:
    left: float | None  # lateral position of the outer left edge (None: not observed)
    right: float | None

    def width(self, s_center: float) -> float | None:
        if self.left is not None and self.right is not None:
            return self.right - self.left
        if self.left is not None:
            return 2 * (s_center - self.left)
        if self.right is not None:
            return 2 * (self.right - s_center)
        return None


def measure_outer_edges(
    ev: Evidence,
    solid: NDArray,
    through: NDArray,
    tmpl: FaceTemplate,
    s_center: float,
    tol: float,
) -> EdgeFit:
    """Outer face edges from a step fit, where the outside is seen through."""
    h0, h1, win, nbin = edge_window(tmpl, tol)
    out: list[float | None] = []
    compiled = _k.HAVE_NUMBA and ev.s.dtype == np.float32 and ev.h.dtype == np.float32
    for side in (-1, 1):
        e0 = s_center + side * tmpl.width / 2
        s_lo = e0 - win
        if compiled:
            e = _k.outer_edge(
                ev.s, ev.h, solid, through, float(s_lo), nbin, h0, h1, FINE_BIN, side < 0
            )
            out.append(None if np.isnan(e) else float(e))
            continue
        p, n = _fine_profile(ev, solid, through, s_lo, nbin, h0, h1)
        centers = s_lo + (np.arange(nbin) + 0.5) * FINE_BIN
        inside_is_right = side < 0
        target_in = 1.0
        w = n
        if w.sum() < 8:
            out.append(None)
            continue
        # cost(e) = sum_{outside of e} w p^2 + sum_{inside} w (1-p)^2, via cumulative sums.
        a = np.concatenate([[0.0], np.cumsum(w * p**2)])
        b = np.concatenate([[0.0], np.cumsum(w * (target_in - p) ** 2)])
        ks = np.arange(1, nbin)
        cost = a[ks] + (b[-1] - b[ks]) if inside_is_right else b[ks] + (a[-1] - a[ks])
        best = int(ks[np.argmin(cost)])
        e = s_lo + best * FINE_BIN
        # The step must be real: open on the outside, solid inside, both observed.
        o_m = (centers < e) if inside_is_right else (centers > e)
        i_m = ~o_m
        no, ni = n[o_m].sum(), n[i_m].sum()
        if no < 8 or ni < 8:
            out.append(None)
            continue
        p_out = float(np.sum(n[o_m] * p[o_m]) / no)
        p_in = float(np.sum(n[i_m] * p[i_m]) / ni)
        out.append(e if (p_out < 0.35 and p_in > 0.65) else None)
    return EdgeFit(out[0], out[1])
