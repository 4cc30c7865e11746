"""Compiled inner loops (numba), used when numba is installed (``pip install 'palletpose[fast]'``).

Each kernel fuses several numpy passes into one loop; the numpy code paths in the stage
modules compute the same values and remain the fallback (``tests/core/test_kernels.py``
compares them). Set ``PALLETPOSE_NO_NUMBA=1`` to force the fallback (for comparison or
debugging). Kernels are compiled on first use and cached on disk by numba (``cache=True``).

By stage: points ``count_valid``, ``lattice_above``, ``lattice_median``; floor
``lattice_pixels``, ``pixel_points``, ``floor_ranges``, ``floor_by_range``,
``floor_hypotheses``, ``msac_costs``, ``floor_lowest``, ``floor_seeds``,
``floor_refine_pick`` (``refine_floor``, ``floor_scores``, ``floor_final_noise``),
``floor_noise_about``; band ``band_select`` (rows out of the band's reach skipped),
``band_keep``, ``band_compact``; voxels ``voxel_keys``, ``radix_order``, ``voxel_reduce``; clusters
``cluster_cells``; outliers ``face_voxels`` (``sor_keep_low``, ``knn_mean_distances``); face
RANSAC ``face_planes_each`` (every candidate in one call: ``face_planes``,
``face_line_ransac``, ``msac_costs``); pre-checks ``column_means``, ``face_voxel_span``;
evidence ``face_roi`` (``quad_row_bounds``), ``gather_crossings`` (with the samples'
thresholds; ``face_thresholds`` on their own), ``polish_face`` (``em_face_line``),
``ray_crossings``, ``evidence_grid``, ``widest_opening``, ``widest_band_gap``; template
``grid_integrals``, ``score_templates`` (``template_scores``, ``rank_peaks``),
``check_parts`` (``part_integrals``), ``clean_states``, ``generic_runs``, ``rail_run``, and
the one-off (generic) templates' ``template_maps_of`` and ``map_rects``; pose
``refit_columns``, ``classify_weights``, ``lateral_offset`` (``lateral_sse``),
``pose_axes``, ``fine_profile``, ``outer_edge``, ``face_shares``; and ``median``,
``median_at`` (a quickselect with branch-free partitions, from 256 values between two pivots
of a sample, which every kernel's median uses) and ``column_means32`` (rejection centres).
Sums that must match numpy's follow its order (pairwise along a contiguous axis, row by row
along axis 0).

The hottest per-sample loops are written to vectorize (``njit_exact_vec``, ``njit_vec``):
branch-free, over contiguous arrays, and without numba's division check (which alone keeps a
loop scalar). The evidence gather returns the level coordinates column-major (an F-ordered
N×3 array) for that reason. Most such loops keep the scalar arithmetic exactly; where not,
the values differ in the last bits and the outcomes are the same (``benchmarks/
compare_records.py --atol``): the EM rounds (``_em_sums``) and the floor's least squares
reassociate their sums, the EM, the evidence grid and ``classify_weights`` take a float64
polynomial exponential (rounded to float32 for the weights: within two float32 ulps of
numpy's), and ``face_roi`` multiplies without numpy's fused small matrix product (the poses
agree to ~1e-10 m; the tests compare to 1e-12 or to the ulp). numba raises on a scalar
division by zero where numpy gives NaN, so such divisions are guarded in the loops that keep
numba's check. The depth is read as given (no sanitized copy): every pass over it takes a
value outside (0, inf) as no measurement. Ray slopes come as ``rx`` (1×W, or H×W with
distortion) and ``ry`` (H×1, or H×W), indexed ``rx[r or 0, c]``, ``ry[r, c or 0]``.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = [
    "HAVE_NUMBA",
    "band_compact",
    "band_keep",
    "band_select",
    "body_share",
    "check_parts",
    "classify_weights",
    "clean_states",
    "cluster_cells",
    "cluster_verdicts",
    "column_means",
    "column_means32",
    "count_valid",
    "em_face_line",
    "evidence_grid",
    "face_evidence",
    "face_line_ransac",
    "face_planes",
    "face_planes_each",
    "face_point_from_level",
    "face_roi",
    "face_shares",
    "face_thresholds",
    "face_voxel_span",
    "face_voxels",
    "face_voxels_each",
    "fine_profile",
    "floor_by_range",
    "floor_final_noise",
    "floor_fit_image",
    "floor_fit_samples",
    "floor_hypotheses",
    "floor_lowest",
    "floor_noise_about",
    "floor_ranges",
    "floor_refine_pick",
    "floor_samples",
    "floor_samples_image",
    "floor_scores",
    "floor_seeds",
    "fringe_share",
    "gather_crossings",
    "generic_alternations",
    "generic_runs",
    "grid_integrals",
    "inlier_rms",
    "knn_mean_distances",
    "lateral_of",
    "lateral_offset",
    "lateral_sse",
    "lattice_above",
    "lattice_median",
    "lattice_pixels",
    "level_axes",
    "map_rects",
    "match_grid",
    "median",
    "median_at",
    "msac_costs",
    "numpy_arange",
    "outer_edge",
    "part_integrals",
    "pcg_choice",
    "pcg_integers",
    "pixel_points",
    "plane_members",
    "plane_sets",
    "plane_span",
    "point_from_level",
    "polish_face",
    "polish_face_ranges",
    "pose_axes",
    "pose_measure",
    "quad_row_bounds",
    "radix_order",
    "rail_run",
    "rank_peaks",
    "ray_crossings",
    "refine_floor",
    "refit_columns",
    "score_templates",
    "sor_keep_low",
    "template_maps_of",
    "template_scores",
    "voxel_keys",
    "voxel_mean_from_level",
    "voxel_reduce",
    "widest_band_gap",
    "widest_opening",
]

HAVE_NUMBA = False
if os.environ.get("PALLETPOSE_NO_NUMBA", "") not in ("1", "true", "yes"):
    try:
        import numba

        HAVE_NUMBA = True
    except ImportError:  # the optional 'fast' extra is not installed
        HAVE_NUMBA = False

if HAVE_NUMBA:
    njit = numba.njit(cache=True, nogil=True, fastmath=False)
    # Small helpers whose call would cost more than their body on the hottest loops.
    njit_inline = numba.njit(cache=True, nogil=True, fastmath=False, inline="always")
    # Loops written to vectorize: sums may be reassociated and products fused, and a float
    # division by zero gives inf/NaN instead of raising (the check alone keeps a loop scalar).
    # Their values differ from numpy's in the last bits only (see the tests' tolerances).
    _VEC_FLAGS = {"reassoc", "contract", "arcp", "nsz"}
    njit_vec = numba.njit(cache=True, nogil=True, fastmath=_VEC_FLAGS, error_model="numpy")
    # Branch-free loops whose arithmetic must stay as written (no fused or reordered
    # operations): only the division check goes, so their values are the scalar loop's.
    njit_exact_vec = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
    njit_exact_vec_inline = numba.njit(
        cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always"
    )
    njit_vec_inline = numba.njit(
        cache=True, nogil=True, fastmath=_VEC_FLAGS, error_model="numpy", inline="always"
    )

    @njit
    def _select_scratch(a, k):  # pragma: no cover - compiled
        """The k-th smallest of ``a`` (no NaN), reordering ``a`` so that a[:k] holds the k
        smallest. Quickselect with branch-free partitions (into < pivot, then == pivot):
        twice numba's own selection, whose branches mispredict on noisy data. Returns
        (settled, value); not settled (a pathological order) the caller falls back."""
        lo = 0
        hi = len(a)
        rounds = 0
        while hi - lo > 24:
            rounds += 1
            if rounds > 128:
                return False, a[k]
            x0 = a[lo]
            x1 = a[(lo + hi) >> 1]
            x2 = a[hi - 1]
            if x1 < x0:
                x0, x1 = x1, x0
            if x2 < x1:
                x1 = x2
                if x1 < x0:
                    x1 = x0
            p = x1  # median of three
            j = lo
            for i in range(lo, hi):
                v = a[i]
                a[i] = a[j]
                a[j] = v
                j += v < p
            if k < j:
                hi = j
                continue
            j2 = j
            for i in range(j, hi):
                v = a[i]
                a[i] = a[j2]
                a[j2] = v
                j2 += v <= p
            if k < j2:
                return True, p
            lo = j2
        for i in range(lo + 1, hi):
            v = a[i]
            j = i - 1
            while j >= lo and a[j] > v:
                a[j + 1] = a[j]
                j -= 1
            a[j + 1] = v
        return True, a[k]

    @njit
    def _median_within(a, lo, hi):  # pragma: no cover - compiled
        """``np.median(a)`` of values without NaN when its middle value(s) lie in [lo, hi]:
        one pass swaps the values there to the front of ``a`` (branch-free, as the
        partitions; ``a`` keeps its values, reordered) and counts those below, the selection
        runs on them. Returns (settled, value); not settled (the middle outside the bounds,
        NaN bounds) the caller selects on all."""
        n = len(a)
        if n == 0 or not (lo <= hi):
            return False, 0.0
        below = 0
        nm = 0
        for i in range(n):
            v = a[i]
            a[i] = a[nm]
            a[nm] = v
            nm += (v >= lo) & (v <= hi)
            below += v < lo
        k = n >> 1
        even = (n & 1) == 0
        r = k - below
        if r < (1 if even else 0) or r >= nm:
            return False, 0.0
        mid = a[:nm]
        settled, b = _select_scratch(mid, r)
        if not settled:
            return False, 0.0
        if not even:
            return True, b
        top = mid[0]
        for i in range(1, r):
            if mid[i] > top:
                top = mid[i]
        return True, (top + b) / 2

    @njit
    def _median_bracketed(a):  # pragma: no cover - compiled
        """``np.median(a)`` (``a`` has no NaN and 64 values or more) within two pivots
        taken from a strided sample of 64 (``_median_within``: one pass swaps the values
        between them, a quarter typically, to the front and the selection runs on those).
        Returns (settled, value); not settled (the median outside the bracket, 1 call in ~20)
        the caller selects on all (``a`` reordered)."""
        n = len(a)
        k = n >> 1
        m = 64
        step = n // m
        smp = np.empty(m)
        for t in range(m):
            smp[t] = a[t * step + (step >> 1)]
        c = (k * m) // n
        i_lo = max(c - 8, 0)
        i_hi = min(c + 8, m - 1)
        _, lo = _select_scratch(smp, i_lo)
        _, hi = _select_scratch(smp[i_lo:], i_hi - i_lo)
        return _median_within(a, lo, hi)

    @njit
    def _median_scratch(a):  # pragma: no cover - compiled
        """``np.median(a)`` (the same value, numba's expression for the mean of the middle
        two), reordering ``a``."""
        n = len(a)
        for i in range(n):
            if a[i] != a[i]:
                return np.median(a)  # NaN: as numba's own median has it
        if n == 0:
            return np.median(a)
        k = n >> 1
        if n >= 256:
            settled, v = _median_bracketed(a)
            if settled:
                return v
        settled, b = _select_scratch(a, k)
        if not settled:
            return np.median(a)  # the plain selection (same value)
        if n & 1:
            return b
        m = a[0]
        for i in range(1, k):
            if a[i] > m:
                m = a[i]
        return (m + b) / 2

    @njit
    def _median_hinted(a, lo, hi):  # pragma: no cover - compiled
        """``_median_scratch(a)`` (``a`` reordered), first within the bounds [lo, hi] of a
        hint (``_median_within``; NaN bounds: no hint). Values with a NaN go to
        ``_median_scratch`` in their own order, as numba's median takes them."""
        for i in range(len(a)):
            if a[i] != a[i]:
                return _median_scratch(a)
        settled, v = _median_within(a, lo, hi)
        if settled:
            return v
        return _median_scratch(a)

    # numpy's PCG64 and the draws of its Generator that the detector makes, on the bit
    # generator's state as six words (``seeding.generator_words``: state high and low, inc
    # high and low, has_uint32, uinteger): the same values, and the same state after them.
    # Passing a Generator costs numba ~7 us of typing a call; its words cost nothing.
    _PCG_MUL_HI = np.uint64(0x2360ED051FC65DA4)
    _PCG_MUL_LO = np.uint64(0x4385DF649FCCF645)
    _LOW32 = np.uint64(0xFFFFFFFF)

    @njit_inline
    def _mul_hi64(a, b):  # pragma: no cover - compiled
        """The high 64 bits of the 128-bit product of ``a`` and ``b`` (uint64)."""
        a0 = a & _LOW32
        a1 = a >> np.uint64(32)
        b0 = b & _LOW32
        b1 = b >> np.uint64(32)
        p00 = a0 * b0
        p01 = a0 * b1
        p10 = a1 * b0
        mid = (p00 >> np.uint64(32)) + (p01 & _LOW32) + (p10 & _LOW32)
        return a1 * b1 + (p01 >> np.uint64(32)) + (p10 >> np.uint64(32)) + (mid >> np.uint64(32))

    @njit_inline
    def _pcg_next64(w):  # pragma: no cover - compiled
        """PCG64's next output (a step of its 128-bit LCG, then XSL-RR)."""
        hi = w[0]
        lo = w[1]
        new_lo = lo * _PCG_MUL_LO
        new_hi = _mul_hi64(lo, _PCG_MUL_LO) + lo * _PCG_MUL_HI + hi * _PCG_MUL_LO
        lo2 = new_lo + w[3]
        hi2 = new_hi + w[2] + (np.uint64(1) if lo2 < new_lo else np.uint64(0))
        w[0] = hi2
        w[1] = lo2
        x = hi2 ^ lo2
        r = hi2 >> np.uint64(58)
        return (x >> r) | (x << ((np.uint64(64) - r) & np.uint64(63)))

    @njit_inline
    def _pcg_next32(w):  # pragma: no cover - compiled
        """PCG64's next 32 bits: the low half of an output, its high half kept for the next."""
        if w[4] != 0:
            w[4] = np.uint64(0)
            return w[5]
        v = _pcg_next64(w)
        w[4] = np.uint64(1)
        w[5] = v >> np.uint64(32)
        return v & _LOW32

    @njit_inline
    def _pcg_bounded(w, top):  # pragma: no cover - compiled
        """A value in [0, top] (0 <= top < 2**32 - 1), as numpy's Lemire rejection draws it
        (none drawn for ``top`` 0)."""
        if top == 0:
            return 0
        span = np.uint64(top) + np.uint64(1)
        m = _pcg_next32(w) * span
        left = m & _LOW32
        if left < span:
            threshold = ((np.uint64(0x100000000) - span) & _LOW32) % span
            while left < threshold:
                m = _pcg_next32(w) * span
                left = m & _LOW32
        return np.int64(m >> np.uint64(32))

    @njit
    def pcg_integers(w, high, count):  # pragma: no cover - compiled
        """``Generator.integers(0, high, count)`` (1 <= high <= 2**32 - 1) from the words."""
        out = np.empty(count, np.int64)
        for i in range(count):
            out[i] = _pcg_bounded(w, high - 1)
        return out

    @njit
    def pcg_choice(w, pop, size):  # pragma: no cover - compiled
        """``Generator.choice(pop, size, replace=False)`` (shuffled; pop < 2**32 - 1): a tail
        shuffle of the population when it is over 10 000 and ``size`` over a fiftieth of it,
        else Floyd's algorithm with numpy's hash set, then a shuffle."""
        if pop > 10000 and size > pop // 50:
            idx = np.arange(pop)
            for i in range(pop - 1, max(pop - size, 1) - 1, -1):
                j = _pcg_bounded(w, i)
                t = idx[j]
                idx[j] = idx[i]
                idx[i] = t
            return idx[pop - size :].copy()
        mask = np.uint64(1.2 * size)
        for sh in (1, 2, 4, 8, 16, 32):
            mask |= mask >> np.uint64(sh)
        empty = np.uint64(0xFFFFFFFFFFFFFFFF)
        seen = np.full(mask + np.uint64(1), empty, np.uint64)
        out = np.empty(size, np.int64)
        for j in range(pop - size, pop):
            val = np.uint64(_pcg_bounded(w, j))
            loc = val & mask
            while seen[loc] != empty and seen[loc] != val:
                loc = (loc + np.uint64(1)) & mask
            if seen[loc] == empty:
                seen[loc] = val
                out[j - pop + size] = np.int64(val)
            else:  # drawn before: j itself (not drawn yet: Floyd)
                loc = np.uint64(j) & mask
                while seen[loc] != empty:
                    loc = (loc + np.uint64(1)) & mask
                seen[loc] = np.uint64(j)
                out[j - pop + size] = j
        for i in range(size - 1, 0, -1):
            j = _pcg_bounded(w, i)
            t = out[j]
            out[j] = out[i]
            out[i] = t
        return out

    @njit
    def count_valid(d, limit):  # pragma: no cover - compiled
        """Pixels of ``d`` in (0, inf), counted row by row until there are ``limit``: from
        the bottom row up, where a camera sees the floor (the top rows often see nothing)."""
        H, W = d.shape
        n = 0
        for r in range(H - 1, -1, -1):
            for c in range(W):
                v = d[r, c]
                n += 1 if v > 0 and v < np.inf else 0
            if n >= limit:
                break
        return n

    @njit_inline
    def _in_band(z, xs, ys, m02, m12, m22, offset, dmin, dmax, hmin, hmax):  # pragma: no cover
        """Whether depth ``z`` on the ray of slopes (xs, ys) is in range and in the band
        (without branches; NaN and inf fail the range test)."""
        h = (xs * z) * m02 + (ys * z) * m12 + z * m22 + offset
        return (z >= dmin) & (z <= dmax) & (h >= hmin) & (h <= hmax)

    @njit_inline
    def _band_row_mask(
        depth, r, rx, xr, ry, sy, keep, W, stride, m02, m12, m22, offset, dmin, dmax, hmin, hmax
    ):  # pragma: no cover - compiled
        """``keep[j]``: whether pixel (r, stride·j) is in range and in the band. The loops
        vectorize with the row's y slope hoisted (separable slopes) and stride 2, the
        default, as a constant: 1.7x the loop with the stride and the y slope's column
        taken at run time."""
        nj = (W + stride - 1) // stride
        if sy == 0:
            yr = ry[r, 0]
            if stride == 2:
                for j in range(nj):
                    z = depth[r, 2 * j]
                    xs = rx[xr, 2 * j]
                    keep[j] = _in_band(z, xs, yr, m02, m12, m22, offset, dmin, dmax, hmin, hmax)
            else:
                for j in range(nj):
                    z = depth[r, stride * j]
                    xs = rx[xr, stride * j]
                    keep[j] = _in_band(z, xs, yr, m02, m12, m22, offset, dmin, dmax, hmin, hmax)
        else:
            for j in range(nj):
                c = stride * j
                keep[j] = _in_band(
                    depth[r, c], rx[xr, c], ry[r, c], m02, m12, m22, offset, dmin, dmax, hmin, hmax
                )

    @njit
    def band_select(
        depth, rx, ry, row_bounds, stride, M, offset, dmin, dmax, hmin, hmax
    ):  # pragma: no cover - compiled
        """Strided pixels in range and in the height band: level coordinates (a, b, h),
        range, row and column. ``rx``, ``ry``: the rays' slopes (``points.ray_slopes``: 1×W
        and H×1 when separable). ``M`` (3×3) holds the level axes as columns; ``row_bounds``
        (H×4: the least and greatest x and y slope of each row's rays) skips the rows whose
        pixels cannot reach the band at any depth in range (above the horizon, mostly).
        Each row in two passes: which pixels are in the band (vectorized), then those
        pixels' coordinates (the same expressions: the same values)."""
        H, W = depth.shape
        sx = rx.shape[0] > 1  # rx holds one row of slopes, or one per image row
        sy = 1 if ry.shape[1] > 1 else 0
        cap = ((H + stride - 1) // stride) * ((W + stride - 1) // stride)
        level = np.empty((cap, 3), np.float32)
        rng = np.empty(cap, np.float32)
        rows = np.empty(cap, np.int64)
        cols = np.empty(cap, np.int64)
        keep = np.empty((W + stride - 1) // stride, np.bool_)
        # The level axes as locals (through M they would be loaded again after each store).
        m00, m01, m02 = M[0, 0], M[0, 1], M[0, 2]
        m10, m11, m12 = M[1, 0], M[1, 1], M[1, 2]
        m20, m21, m22 = M[2, 0], M[2, 1], M[2, 2]
        n = 0
        for r in range(0, H, stride):
            # h = z (x_slope M02 + y_slope M12 + M22) + offset: its bounds over the row's
            # slopes and the depth range, with a margin far above the rounding of h.
            ax = row_bounds[r, 0] * m02
            bx = row_bounds[r, 1] * m02
            ay = row_bounds[r, 2] * m12
            by = row_bounds[r, 3] * m12
            g_lo = min(ax, bx) + min(ay, by) + m22
            g_hi = max(ax, bx) + max(ay, by) + m22
            h_lo = offset + min(dmin * g_lo, dmax * g_lo)
            h_hi = offset + max(dmin * g_hi, dmax * g_hi)
            if h_hi < hmin - 1e-3 or h_lo > hmax + 1e-3:
                continue
            xr = r if sx else 0
            # NaN and inf depths fail the range test: no measurement.
            _band_row_mask(
                depth, r, rx, xr, ry, sy, keep, W, stride, m02, m12, m22, offset,
                dmin, dmax, hmin, hmax,
            )  # fmt: skip
            for j in range(len(keep)):
                if keep[j]:
                    c = stride * j
                    z = depth[r, c]
                    x = rx[xr, c] * z
                    y = ry[r, c * sy] * z
                    level[n, 0] = x * m00 + y * m10 + z * m20
                    level[n, 1] = x * m01 + y * m11 + z * m21
                    level[n, 2] = x * m02 + y * m12 + z * m22 + offset
                    rng[n] = np.sqrt(x * x + y * y + z * z)
                    rows[n] = r
                    cols[n] = c
                    n += 1
        return level[:n], rng[:n], rows[:n], cols[:n]

    @njit
    def msac_costs(pts, normals, offsets, thresh):  # pragma: no cover - compiled
        """Truncated-quadratic cost and inlier count of each hypothesis: planes for N×3 points
        (the floor), lines for N×2 points (the face RANSAC)."""
        K = normals.shape[0]
        N, D = pts.shape
        # Hypotheses innermost: each keeps its own running sum, added in point order as
        # before, and the loop over them vectorizes (a sum over points cannot, exactly).
        n0 = np.ascontiguousarray(normals[:, 0])
        n1 = np.ascontiguousarray(normals[:, 1])
        n2 = np.ascontiguousarray(normals[:, 2]) if D == 3 else np.zeros(K)
        o = np.ascontiguousarray(offsets)
        cost = np.zeros(K)
        count = np.zeros(K, np.int64)
        for i in range(N):
            x = pts[i, 0]
            y = pts[i, 1]
            t = thresh[i]
            tt = t * t
            if D == 3:
                z = pts[i, 2]
                for k in range(K):
                    d = abs(x * n0[k] + y * n1[k] + z * n2[k] + o[k])
                    inlier = d <= t
                    cost[k] += d * d if inlier else tt
                    count[k] += inlier
            else:
                for k in range(K):
                    d = abs(x * n0[k] + y * n1[k] + o[k])
                    inlier = d <= t
                    cost[k] += d * d if inlier else tt
                    count[k] += inlier
        return cost, count

    @njit
    def _plane32(vp, fn, foff, origin, lat, ref):  # pragma: no cover - compiled
        """The float32 constants of a face plane's ray crossings: (f_o, n0, n1, off, o0, o1,
        o2, g0, g1, l0, l1, ref); f_o is the viewpoint's signed distance."""
        return (
            np.float32(vp[0] * fn[0] + vp[1] * fn[1] + foff),
            np.float32(fn[0]),
            np.float32(fn[1]),
            np.float32(foff),
            np.float32(vp[0]),
            np.float32(vp[1]),
            np.float32(vp[2]),
            np.float32(origin[0]),
            np.float32(origin[1]),
            np.float32(lat[0]),
            np.float32(lat[1]),
            np.float32(ref),
        )

    @njit_exact_vec_inline
    def _crossing32(pl, a, b, c):  # pragma: no cover - compiled
        """The viewpoint→(a, b, c) ray against the plane ``pl`` (:func:`_plane32`), in float32
        and without a branch (so that loops over it vectorize): the point's signed distance,
        whether the ray crosses the plane on the sensor's side, and the crossing (s, h),
        meaningless where it does not (den 0 gives inf or NaN, not an error)."""
        f_q = a * pl[1] + b * pl[2] + pl[3]
        den = pl[0] - f_q
        lam = pl[0] / den
        ca = pl[4] + lam * (a - pl[4]) - pl[7]
        cb = pl[5] + lam * (b - pl[5]) - pl[8]
        return f_q, den > 1e-6, ca * pl[9] + cb * pl[10], pl[6] + lam * (c - pl[6]) - pl[11]

    @njit
    def ray_crossings(level, vp, fn, foff, origin, lat, ref):  # pragma: no cover - compiled
        """Crossing (s, h) of each viewpoint→point ray with the face plane (NaN where the ray
        heads away from the sensor side) and the point's signed distance, float32."""
        N = level.shape[0]
        s_out = np.empty(N, np.float32)
        h_out = np.empty(N, np.float32)
        d_out = np.empty(N, np.float32)
        _ray_crossings_into(level, _plane32(vp, fn, foff, origin, lat, ref), s_out, h_out, d_out)
        return s_out, h_out, d_out

    @njit_exact_vec
    def _ray_crossings_into(level, pl, s_out, h_out, d_out):  # pragma: no cover - compiled
        """``ray_crossings``' loop (``_crossing32``): it vectorizes on column-major ``level``
        (as the evidence gather gives it)."""
        nan = np.float32(np.nan)
        for i in range(level.shape[0]):
            f_q, ok, s, h = _crossing32(pl, level[i, 0], level[i, 1], level[i, 2])
            d_out[i] = f_q
            s_out[i] = s if ok else nan
            h_out[i] = h if ok else nan

    @njit
    def lateral_sse(p, w, edges, centers, shifts, cols, d0, d1, fine_bin):  # pragma: no cover
        """Weighted mean squared misfit of a fine solid-share profile ``p`` (weights ``w``,
        bin ``edges`` relative to the face centre) against the columns' step profile shifted
        by each of ``shifts``; bins whose ``centers`` leave [d0, d1] do not count.

        Bin by bin, every shift at once (``_overlap_row``, ``_sse_row``: loops over the
        shifts, which vectorize): each shift's sums still run in bin order and each bin's
        overlap in column order, so the values are those of a shift-by-shift pass. A column
        that a bin cannot reach at any shift is skipped (it would add 0.0 at each)."""
        nbin = len(p)
        J = len(shifts)
        sh_lo = np.inf
        sh_hi = -np.inf
        for j in range(J):
            sh_lo = min(sh_lo, shifts[j])
            sh_hi = max(sh_hi, shifts[j])
        acc = np.zeros(J)
        wsum = np.zeros(J)
        row = np.empty(J)
        for b in range(nbin):
            for j in range(J):
                row[j] = 0.0
            e0 = edges[b]
            e1 = edges[b + 1]
            for q in range(cols.shape[0]):
                a = cols[q, 0]
                z = cols[q, 1]
                # A bin's margin: the overlap test itself decides at the ends.
                if e1 - sh_lo < a - fine_bin or e0 - sh_hi > z + fine_bin:
                    continue
                _overlap_row(e0, e1, shifts, a, z, row)
            _sse_row(p[b], w[b], centers[b], shifts, d0, d1, fine_bin, row, acc, wsum)
        out = np.empty(J)
        for j in range(J):
            out[j] = acc[j] / max(wsum[j], 1e-9)
        return out

    @njit
    def lateral_offset(
        s, h, solid, through, s_center, cols, h0, h1, search_m, shifts, fine_bin
    ):  # pragma: no cover - compiled
        """``pose.fit_lateral_offset`` after its pocket band (h0, h1) is set, for two or more
        ``cols``: the fine profile, its misfit at each of ``shifts`` (``lateral_sse``), the
        best shift refined on a parabola; (offset, residual rms, samples). numpy's steps as
        it has them: elementwise in its order, the samples' count a pairwise sum."""
        d0 = 0.5 * (cols[0, 0] + cols[0, 1])
        d1 = 0.5 * (cols[cols.shape[0] - 1, 0] + cols[cols.shape[0] - 1, 1])
        s_lo = s_center + d0 - search_m
        nbin = int(np.ceil((d1 - d0 + 2 * search_m) / fine_bin))
        S, B = fine_profile(s, h, solid, through, s_lo, nbin, h0, h1, fine_bin)
        n = np.empty(nbin)
        p = np.empty(nbin)
        w = np.empty(nbin)
        centers = np.empty(nbin)
        edges = np.empty(nbin + 1)
        for b in range(nbin):
            n[b] = S[b] + B[b]
            p[b] = S[b] / n[b] if n[b] > 0 else 0.0
            w[b] = np.sqrt(n[b])
            centers[b] = s_lo + (np.float64(b) + 0.5) * fine_bin - s_center
        for b in range(nbin + 1):
            edges[b] = s_lo + np.float64(b) * fine_bin - s_center
        sse = lateral_sse(p, w, edges, centers, shifts, cols, d0, d1, fine_bin)
        i = 0
        for j in range(1, len(sse)):
            if sse[j] < sse[i]:
                i = j
        off = shifts[i]
        if 0 < i < len(shifts) - 1:
            a = sse[i - 1]
            bb = sse[i]
            c = sse[i + 1]
            den = a - 2 * bb + c
            if den > 1e-12:
                off += 0.001 * 0.5 * (a - c) / den
        return off, np.sqrt(sse[i]), int(_numpy_sum(n))

    @njit_exact_vec
    def _overlap_row(e0, e1, shifts, a, z, row):  # pragma: no cover - compiled
        """``row[j]`` += the overlap of the bin [e0, e1) shifted by ``-shifts[j]`` with the
        interval [a, z] (zero where they do not overlap)."""
        for j in range(len(shifts)):
            sh = shifts[j]
            ov = min(e1 - sh, z) - max(e0 - sh, a)
            row[j] += ov if ov > 0 else 0.0

    @njit_exact_vec
    def _sse_row(pb, wb, cb, shifts, d0, d1, fine_bin, row, acc, wsum):  # pragma: no cover
        """One bin's terms of every shift's misfit sums (``row``: its overlap at each shift;
        a bin whose centre ``cb`` leaves [d0, d1] at a shift adds 0.0 there)."""
        for j in range(len(shifts)):
            c = cb - shifts[j]
            inside = (c >= d0) & (c <= d1)
            r = pb - row[j] / fine_bin
            acc[j] += wb * r * r if inside else 0.0
            wsum[j] += wb if inside else 0.0

    @njit
    def fine_profile(s, h, solid, through, s_lo, nbin, h0, h1, fine_bin):  # pragma: no cover
        """``pose._fine_profile``: solid and through weight per fine bin along s of the
        samples with h0 <= h <= h1, one pass (numpy's float32 comparisons and bin index,
        float64 sums in sample order as bincount's)."""
        S = np.zeros(nbin)
        B = np.zeros(nbin)
        lo = np.float32(h0)
        hi = np.float32(h1)
        s0 = np.float32(s_lo)
        fb = np.float32(fine_bin)
        for i in range(len(s)):
            if not (h[i] >= lo and h[i] <= hi):
                continue
            k = np.floor((s[i] - s0) / fb)
            if not (k >= 0 and k < nbin):
                continue
            S[int(k)] += np.float64(solid[i])
            B[int(k)] += np.float64(through[i])
        return S, B

    @njit
    def outer_edge(
        s, h, solid, through, s_lo, nbin, h0, h1, fine_bin, inside_is_right
    ):  # pragma: no cover - compiled
        """One side of ``pose.measure_outer_edges``: the step fit of the fine profile
        (numpy's cumulative sums, first minimum, pairwise sums of the masked bins); NaN
        where no step is found."""
        S, B = fine_profile(s, h, solid, through, s_lo, nbin, h0, h1, fine_bin)
        n = S + B
        p = np.zeros(nbin)
        for k in range(nbin):
            if n[k] > 0:
                p[k] = S[k] / n[k]
        if _numpy_sum(n) < 8 or nbin < 2:
            return np.nan
        a = np.zeros(nbin + 1)
        b = np.zeros(nbin + 1)
        for k in range(nbin):
            a[k + 1] = a[k] + n[k] * (p[k] * p[k])
            q = 1.0 - p[k]
            b[k + 1] = b[k] + n[k] * (q * q)
        best = 1
        best_cost = np.inf
        for k in range(1, nbin):
            c = a[k] + (b[nbin] - b[k]) if inside_is_right else b[k] + (a[nbin] - a[k])
            if c < best_cost:
                best_cost = c
                best = k
        e = s_lo + best * fine_bin
        n_o = np.empty(nbin)
        np_o = np.empty(nbin)
        n_i = np.empty(nbin)
        np_i = np.empty(nbin)
        ko = 0
        ki = 0
        for k in range(nbin):
            c = s_lo + (k + 0.5) * fine_bin
            outside = c < e if inside_is_right else c > e
            if outside:
                n_o[ko] = n[k]
                np_o[ko] = n[k] * p[k]
                ko += 1
            else:
                n_i[ki] = n[k]
                np_i[ki] = n[k] * p[k]
                ki += 1
        no = _numpy_sum(n_o[:ko])
        ni = _numpy_sum(n_i[:ki])
        if no < 8 or ni < 8:
            return np.nan
        p_out = _numpy_sum(np_o[:ko]) / no
        p_in = _numpy_sum(np_i[:ki]) / ni
        return e if (p_out < 0.35 and p_in > 0.65) else np.nan

    @njit_exact_vec
    def _flag_interval(s, h, sc, s0, s1, h0, h1, flag):  # pragma: no cover - compiled
        """``flag[i] |=`` whether sample i lies in [s0, s1] (s relative to ``sc``, float32)
        x [h0, h1]."""
        for i in range(len(s)):
            si = s[i] - sc
            flag[i] |= (si >= s0) & (si <= s1) & (h[i] >= h0) & (h[i] <= h1)

    @njit_exact_vec
    def _share_counts(
        h, dist, missing, in_col, in_pk, col_lo, h_top, band_hi, band
    ):  # pragma: no cover - compiled
        """``face_shares``' four counts from the samples' interval flags."""
        nb = -band
        n_col = 0
        n_on = 0
        n_pk = 0
        n_behind = 0
        for i in range(len(h)):
            hi = h[i]
            c = in_col[i] & (hi >= col_lo) & (hi <= h_top) & (~missing[i]) & (hi <= band_hi)
            n_col += c
            n_on += c & (abs(dist[i]) <= band)
            p = in_pk[i]
            n_pk += p
            n_behind += p & ((dist[i] < nb) | missing[i])
        return n_col, n_on, n_pk, n_behind

    @njit
    def face_shares(
        s, h, dist, missing, s_c, cols, h_top, band_hi, pockets, band
    ):  # pragma: no cover - compiled
        """``detector.verify_face``'s counts: (column samples, those on the plane, pocket
        samples, those behind it or without a return). ``cols`` rows are (lo, hi, h_lo) and
        ``pockets`` rows (s lo, s hi, h lo, h hi), bounds as numpy compares them with the
        float32 samples (float32)."""
        # Interval by interval over all samples, then the counts: branch-free loops that
        # vectorize (integer counts: the same in any order).
        N = len(s)
        sc = np.float32(s_c)
        in_col = np.zeros(N, np.bool_)
        in_pk = np.zeros(N, np.bool_)
        for k in range(cols.shape[0]):
            _flag_interval(s, h, sc, cols[k, 0], cols[k, 1], -np.inf, np.inf, in_col)
        for k in range(pockets.shape[0]):
            _flag_interval(
                s, h, sc, pockets[k, 0], pockets[k, 1], pockets[k, 2], pockets[k, 3], in_pk
            )
        n_col, n_on, n_pk, n_behind = _share_counts(
            h, dist, missing, in_col, in_pk, cols[0, 2] if cols.shape[0] else 0.0, h_top,
            band_hi, band,
        )  # fmt: skip
        return n_col, n_on, n_pk, n_behind

    @njit_inline
    def _face_threshold(r, inlier_m, quad, t_max):  # pragma: no cover - compiled
        """``face_plane.face_threshold`` of one range ``r`` (float64)."""
        return min(max(inlier_m + quad * r * r, inlier_m), t_max)

    @njit_exact_vec
    def _gather_row(
        drow,
        xrow,
        yrow,
        y0,
        sy,
        M,
        offset,
        far,
        f_o,
        vp,
        fn,
        foff,
        origin,
        lat,
        ref,
        s_lo,
        s_hi,
        h_max,
        inlier_m,
        quad,
        t_max,
        rs,
        rh,
        rd,
        rg,
        rt,
        ra,
        rb,
        rl,
        rm,
        rk,
    ):  # pragma: no cover - compiled
        """``gather_crossings``'s values for the lattice pixels of one row (depth ``drow``,
        slopes ``xrow`` and ``yrow``, or ``y0`` for the whole row unless ``sy``), with ``rk``
        marking those whose rays cross the face within its bounds; the same arithmetic as a
        pixel at a time (no fused or reordered operations)."""
        # The constants as locals: read through the arrays, they would be loaded again after
        # every store to the outputs (which the compiler cannot tell apart from them).
        m00, m01, m02 = M[0, 0], M[0, 1], M[0, 2]
        m10, m11, m12 = M[1, 0], M[1, 1], M[1, 2]
        m20, m21, m22 = M[2, 0], M[2, 1], M[2, 2]
        n0, n1 = fn[0], fn[1]
        v0, v1, v2 = vp[0], vp[1], vp[2]
        g0, g1 = origin[0], origin[1]
        t0, t1 = lat[0], lat[1]
        for j in range(len(drow)):
            z = drow[j]
            # NaN, inf, <= 0: no measurement (without branches: the loop vectorizes)
            missing = (z <= 0) | (z != z) | (z == np.inf)
            zz = far if missing else np.float64(z)
            x = xrow[j] * zz
            y = (yrow[j] if sy else y0) * zz
            la = x * m00 + y * m10 + zz * m20
            lb = x * m01 + y * m11 + zz * m21
            lh = x * m02 + y * m12 + zz * m22 + offset
            f_q = la * n0 + lb * n1 + foff
            den = f_o - f_q
            lam = f_o / den  # inf or NaN where den is 0: such pixels are dropped below
            ca = v0 + lam * (la - v0) - g0
            cb = v1 + lam * (lb - v1) - g1
            s = ca * t0 + cb * t1
            h = v2 + lam * (lh - v2) - ref
            out = (s < s_lo) | (s > s_hi) | (h < -0.02) | (h > h_max)
            rk[j] = (den > 1e-6) & (~out)
            rs[j] = s
            rh[j] = h
            rd[j] = f_q
            g = np.float32(np.sqrt(x * x + y * y + zz * zz))
            rg[j] = g
            # the stored float32 range, as face_thresholds reads it
            rt[j] = _face_threshold(np.float64(g), inlier_m, quad, t_max)
            ra[j] = la
            rb[j] = lb
            rl[j] = lh
            rm[j] = missing

    @njit
    def gather_crossings(
        depth,
        rx,
        ry,
        r0,
        r1,
        c0,
        c1,
        stride,
        row_lo,
        row_hi,
        M,
        offset,
        far,
        vp,
        fn,
        foff,
        origin,
        lat,
        ref,
        s_lo,
        s_hi,
        h_max,
        inlier_m,
        quad,
        t_max,
        keep_t=True,
    ):  # pragma: no cover - compiled
        """ROI pixels (every ``stride``-th row and column) whose rays cross the face plane
        within [s_lo, s_hi] × [-0.02, h_max]: crossing (s, h), signed distance, range, level
        coordinates, and no-return flag; and, as ``face_thresholds`` gives them from the
        ranges, each sample's inlier threshold and their median (in the same pass: the
        samples are not read again). Row r is scanned over columns
        [row_lo[r - r0], row_hi[r - r0]) only (bounds that hold every such pixel). Slopes as
        ``band_select`` takes them. Without ``keep_t`` the thresholds are not kept (an empty
        array; ``polish_face_ranges`` takes them from the ranges), only their median."""
        sx = rx.shape[0] > 1
        sy = 1 if ry.shape[1] > 1 else 0
        cap = ((r1 - r0 + stride - 1) // stride) * ((c1 - c0 + stride - 1) // stride)
        s_out = np.empty(cap, np.float32)
        h_out = np.empty(cap, np.float32)
        d_out = np.empty(cap, np.float32)
        g_out = np.empty(cap, np.float32)
        lv_t = np.empty((3, cap), np.float32)  # coordinate-major: see the return
        miss = np.empty(cap, np.bool_)
        t_out = np.empty(cap if keep_t else 0)
        valid = np.empty(cap)
        nv = 0
        f_o = vp[0] * fn[0] + vp[1] * fn[1] + foff
        # One row's values, computed for every lattice pixel of its span by a loop without
        # branches (so that it vectorizes), then the pixels that cross the face taken in order.
        W = (c1 - c0 + stride - 1) // stride + 1
        rs = np.empty(W, np.float32)
        rh = np.empty(W, np.float32)
        rd = np.empty(W, np.float32)
        rg = np.empty(W, np.float32)
        rt = np.empty(W)
        ra = np.empty(W, np.float32)
        rb = np.empty(W, np.float32)
        rl = np.empty(W, np.float32)
        rm = np.empty(W, np.bool_)
        rk = np.empty(W, np.bool_)
        n = 0
        for r in range(r0, r1, stride):
            # the first column of the stride lattice at or after the row's bound
            lo = c0 + ((max(row_lo[r - r0], c0) - c0 + stride - 1) // stride) * stride
            hi = min(row_hi[r - r0], c1)
            if hi <= lo:
                continue
            m = (hi - lo + stride - 1) // stride
            xr = r if sx else 0
            hi = lo + m * stride
            y0 = ry[r, 0]
            # Two calls for two layouts: contiguous rows (unit stride, the usual lattice), whose
            # loads vectorize, and strided ones.
            if stride == 1:
                yrow = ry[r, lo:hi] if sy else ry[r, 0:1]
                _gather_row(
                    depth[r, lo:hi], rx[xr, lo:hi], yrow, y0, sy, M, offset, far, f_o, vp, fn,
                    foff, origin, lat, ref, s_lo, s_hi, h_max, inlier_m, quad, t_max, rs, rh,
                    rd, rg, rt, ra, rb, rl, rm, rk,
                )  # fmt: skip
            else:
                yrow_s = ry[r, lo:hi:stride] if sy else ry[r, 0:1:1]
                _gather_row(
                    depth[r, lo:hi:stride], rx[xr, lo:hi:stride], yrow_s, y0, sy, M, offset,
                    far, f_o, vp, fn, foff, origin, lat, ref, s_lo, s_hi, h_max, inlier_m,
                    quad, t_max, rs, rh, rd, rg, rt, ra, rb, rl, rm, rk,
                )  # fmt: skip
            for j in range(m):
                if not rk[j]:
                    continue
                s_out[n] = rs[j]
                h_out[n] = rh[j]
                d_out[n] = rd[j]
                g_out[n] = rg[j]
                lv_t[0, n] = ra[j]
                lv_t[1, n] = rb[j]
                lv_t[2, n] = rl[j]
                miss[n] = rm[j]
                t = rt[j]
                if keep_t:
                    t_out[n] = t
                valid[nv] = t
                nv += not rm[j]
                n += 1
        # The level coordinates as an (n, 3) array in column-major order: each coordinate
        # contiguous, so that the loops over the samples (recrossings, refits) vectorize.
        lv = np.empty((3, n), np.float32)
        for a in range(3):
            for i in range(n):
                lv[a, i] = lv_t[a, i]
        t_med = 0.02
        if n > 0:
            t_med = _median_scratch(valid[:nv]) if nv > 0 else 0.0
            if nv < n and keep_t:
                for i in range(n):
                    if miss[i]:
                        t_out[i] = t_med
        return (
            s_out[:n],
            h_out[:n],
            d_out[:n],
            g_out[:n],
            lv.T,
            miss[:n],
            t_out[:n] if keep_t else t_out,
            t_med,
        )

    @njit
    def numpy_arange(start, stop, step):  # pragma: no cover - compiled
        """``np.arange(start, stop, step)`` for floats, with numpy's values: the length
        ceil((stop - start) / step), then start, start + step, and from the third on
        start + i * ((start + step) - start) (numpy's fill; numba's arange multiplies
        ``step`` itself)."""
        n = max(int(np.ceil((stop - start) / step)), 0)
        out = np.empty(n)
        if n > 0:
            out[0] = start
        if n > 1:
            second = start + step
            out[1] = second
            delta = second - start
            for i in range(2, n):
                out[i] = start + i * delta
        return out

    @njit
    def face_evidence(
        depth,
        rx,
        ry,
        stride,
        rows,
        M,
        offset,
        far,
        intr,
        vp,
        fn,
        foff,
        origin,
        lat,
        ref,
        s_lo,
        s_hi,
        h_max,
        thresholds,
        polish,
        missing_weight,
        cell,
        r0s,
        r1s,
    ):  # pragma: no cover - compiled
        """A face's evidence in one call, the compiled steps of ``detector._examine_plane``
        in its order: ``face_roi`` and ``gather_crossings`` (``roi.gather_evidence``),
        ``polish_face`` (``detector.polish_plane``), ``ray_crossings`` against the polished
        plane (``Evidence.recross``), ``evidence_grid`` (``template.classified_grid``) and
        ``widest_opening`` (``detector._widest_opening``), each with the arguments those
        pass it. ``intr``: (fx, fy, cx, cy, width, height); ``thresholds``: the face
        config's (inlier_m, quadratic, max_m); ``polish``: (h_lo, h_max, s0, s1,
        sigma_floor, cos_max). Returns (done, ...): not done (the face's rectangle out of
        view, or no samples) the caller takes those steps one by one."""
        fx, fy, cx, cy, width, height = intr
        status, r0, r1, c0, c1, row_lo, row_hi = face_roi(
            fn[0], fn[1], origin[0], origin[1], ref, s_lo, s_hi, h_max, rows, offset,
            fx, fy, cx, cy, width, height, 2,
        )  # fmt: skip
        e32 = np.empty(0, np.float32)
        grid0 = np.empty((0, 0))
        if status == 0:
            return (
                False, e32, e32, e32, e32, np.empty((3, 0), np.float32).T,
                np.empty(0, np.bool_), 0, fn, foff, origin, 0.0, grid0, grid0, grid0, grid0, 0.0,
            )  # fmt: skip
        inlier_m, quad, t_max = thresholds
        s, h, d, g, lv, miss, _, t_med = gather_crossings(
            depth, rx, ry, r0, r1, c0, c1, stride, row_lo, row_hi, M, offset, far, vp, fn,
            foff, origin, lat, ref, s_lo, s_hi, h_max, inlier_m, quad, t_max, False,
        )  # fmt: skip
        if len(s) == 0:
            return (
                False, e32, e32, e32, e32, lv, miss, 0, fn, foff, origin, 0.0, grid0, grid0,
                grid0, grid0, 0.0,
            )  # fmt: skip
        t_med = float(t_med)
        bin_w = max(0.002, t_med / 8.0)
        edges = numpy_arange(-t_med, t_med + bin_w, bin_w)
        p_h_lo, p_h_max, p_s0, p_s1, sigma_floor, cos_max = polish
        pst, pn, poff, po, sigma = polish_face_ranges(
            s, h, d, lv, miss, g, thresholds, t_med, edges, p_h_lo, p_h_max, p_s0, p_s1, vp,
            fn, foff, origin, ref, sigma_floor, cos_max,
        )  # fmt: skip
        sigma = float(sigma)
        if pst == 0:
            nf, of, og = fn, foff, origin
        else:
            nf, of, og = pn, float(poff), po
        lat2 = np.empty(2)
        lat2[0] = nf[1]
        lat2[1] = -nf[0]
        s2, h2, d2 = ray_crossings(lv, vp, nf, of, og, lat2, ref)
        ncol = max(1, int(np.ceil((s_hi - s_lo) / cell)))
        nrow = max(1, int(np.ceil(h_max / cell)))
        S, B, Bd, Bw = evidence_grid(
            s2, h2, d2, miss, sigma, missing_weight, s_lo, cell, nrow, ncol
        )
        opening = widest_opening(S, B, r0s, r1s, cell)
        return True, s2, h2, d2, g, lv, miss, pst, nf, of, og, sigma, S, B, Bd, Bw, opening

    @njit
    def _floor_noise(res, rng, mask, hint):  # pragma: no cover - compiled
        """The floor's height noise c0 + c2 z² from the residuals ``res`` of the samples under
        ``mask`` (in range order): the MAD of each of 6 equal range bins, regressed on their
        mean squared range. ``hint`` (6 × 2: each bin's median and MAD of the last call, NaN
        for none) brackets the medians' selections and is updated: the refinement's rounds
        and seeds move them by a fraction of a MAD (the values are np.median's either way)."""
        # The masked residuals and ranges in one pass without a branch (each written, kept by
        # the count): the inliers are scattered, and a branch on each mispredicted.
        N = len(mask)
        r = np.empty(N)
        z = np.empty(N)
        m = 0
        for i in range(N):
            r[m] = res[i]
            z[m] = rng[i]
            m += 1 if mask[i] else 0
        r = r[:m]
        z = z[:m]
        if m < 50:
            return 1.4826 * _median_scratch(np.abs(r)) if m > 0 else 0.0, 0.0
        per = m // 6
        x = np.empty(6)
        ss = np.empty(6)
        dev = np.empty(per)
        for b in range(6):
            rb = r[b * per : (b + 1) * per]
            h_med = hint[b, 0]
            h_mad = hint[b, 1]
            w = 0.5 * h_mad + 1e-6
            med = _median_hinted(rb, h_med - w, h_med + w)  # (reorders the bin)
            for i in range(per):
                dev[i] = abs(rb[i] - med)
            mad = _median_hinted(dev, 0.75 * h_mad - 1e-7, 1.25 * h_mad + 1e-7)
            hint[b, 0] = med
            hint[b, 1] = mad
            ss[b] = 1.4826 * mad
            zb = z[b * per : (b + 1) * per].mean()
            x[b] = zb * zb
        xm = x.mean()
        sm = ss.mean()
        sxx = ((x - xm) ** 2).sum()
        c2 = ((x - xm) * (ss - sm)).sum() / sxx if sxx > 0 else 0.0
        c0 = sm - c2 * xm
        return max(0.0, c0), max(0.0, c2)

    @njit
    def _no_hint():  # pragma: no cover - compiled
        """A ``_floor_noise`` hint that brackets nothing."""
        return np.full((6, 2), np.nan)

    @njit_vec
    def _floor_lsq_soa(px, py, pz, mask, w, up):  # pragma: no cover - compiled
        """Weighted least-squares plane (normal turned to ``up``, offset) of the points
        (coordinates ``px``, ``py``, ``pz`` as contiguous arrays) under ``mask``: the masked
        sums in branch-free loops that vectorize (reassociated: the plane agrees with the
        ordered sums' to ~1e-16); NaN without inliers, as numpy's division gives."""
        sw = 0.0
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        for i in range(px.shape[0]):
            wi = w[i] if mask[i] else 0.0
            sw += wi
            c0 += wi * px[i]
            c1 += wi * py[i]
            c2 += wi * pz[i]
        if sw == 0.0:  # no inliers: NaN, as the array division gave (no error)
            c0 = c1 = c2 = np.nan
        else:
            c0 /= sw
            c1 /= sw
            c2 /= sw
        s00 = 0.0
        s01 = 0.0
        s02 = 0.0
        s11 = 0.0
        s12 = 0.0
        s22 = 0.0
        # without inliers the sums stay 0, as the masked loop's do (0 * NaN would not)
        for i in range(px.shape[0] if sw != 0.0 else 0):
            wi = w[i] if mask[i] else 0.0
            d0, d1, d2 = px[i] - c0, py[i] - c1, pz[i] - c2
            s00 += wi * d0 * d0
            s01 += wi * d0 * d1
            s02 += wi * d0 * d2
            s11 += wi * d1 * d1
            s12 += wi * d1 * d2
            s22 += wi * d2 * d2
        C = np.empty((3, 3))
        C[0, 0] = s00
        C[0, 1] = s01
        C[0, 2] = s02
        C[1, 1] = s11
        C[1, 2] = s12
        C[2, 2] = s22
        C[1, 0] = s01
        C[2, 0] = s02
        C[2, 1] = s12
        _, vecs = np.linalg.eigh(C)
        n = vecs[:, 0].copy()
        if n[0] * up[0] + n[1] * up[1] + n[2] * up[2] < 0:
            n = -n
        return n, -(n[0] * c0 + n[1] * c1 + n[2] * c2)

    @njit_exact_vec
    def _floor_tighten(res, rng, thresh, c0, c2, mask, w):  # pragma: no cover - compiled
        """``refine_floor``'s mask and weights from the residuals ``res`` and the noise model
        (c0, c2), without branches; returns the mask's count."""
        cnt = 0
        for i in range(res.shape[0]):
            sig = c0 + c2 * rng[i] * rng[i]
            m = abs(res[i]) <= min(thresh[i], 0.004 + 3.0 * sig)
            mask[i] = m
            w[i] = 1.0 / (sig + 0.002) ** 2
            cnt += m
        return cnt

    @njit
    def _coordinates(pts):  # pragma: no cover - compiled
        """The x, y and z columns of an N×3 array as contiguous arrays (for loops that
        vectorize)."""
        N = pts.shape[0]
        px = np.empty(N)
        py = np.empty(N)
        pz = np.empty(N)
        for i in range(N):
            px[i] = pts[i, 0]
            py[i] = pts[i, 1]
            pz[i] = pts[i, 2]
        return px, py, pz

    @njit
    def _floor_first_fit(px, py, pz, thresh, n0, off0, up, mask, w):  # pragma: no cover
        """``refine_floor``'s start: ``mask`` the hypothesis (n0, off0)'s inliers within
        ``thresh``, and their least-squares plane under the weights ``w`` (ones)."""
        a0, a1, a2 = n0[0], n0[1], n0[2]
        for i in range(len(px)):
            mask[i] = abs(px[i] * a0 + py[i] * a1 + pz[i] * a2 + off0) <= thresh[i]
        return _floor_lsq_soa(px, py, pz, mask, w, up)

    @njit
    def _floor_refine_from(px, py, pz, rng, thresh, mask, w, n, off, up, hint):  # pragma: no cover
        """``refine_floor`` after its first fit (n, off) on ``mask``: three rounds of
        tightening to the measured noise and reweighting (``mask`` and ``w`` updated), then
        the final plane; (normal, offset, c0, c2) with the noise that set the last mask."""
        N = len(px)
        res = np.empty(N)
        c0 = 0.0
        c2 = 0.0
        for it in range(3):
            if it > 0:
                n, off = _floor_lsq_soa(px, py, pz, mask, w, up)
            for i in range(N):
                res[i] = px[i] * n[0] + py[i] * n[1] + pz[i] * n[2] + off
            c0, c2 = _floor_noise(res, rng, mask, hint)
            cnt = _floor_tighten(res, rng, thresh, c0, c2, mask, w)
            if cnt < 3:
                for i in range(N):
                    mask[i] = abs(res[i]) <= thresh[i]
        n, off = _floor_lsq_soa(px, py, pz, mask, w, up)
        return n, off, c0, c2

    @njit
    def refine_floor(pts, rng, thresh, n0, off0, up, final):  # pragma: no cover - compiled
        """Floor refinement of ``floor._refine_floor`` (points sorted by range): normal,
        offset, inlier mask, noise coefficients (c0, c2) that set the last mask, and those
        of the final plane on it (NaN unless ``final``: ``floor_final_noise`` gives them).
        The points' coordinates as contiguous arrays, for the loops that vectorize."""
        N = pts.shape[0]
        px, py, pz = _coordinates(pts)
        mask = np.empty(N, np.bool_)
        w = np.ones(N)
        n, off = _floor_first_fit(px, py, pz, thresh, n0, off0, up, mask, w)
        hint = _no_hint()
        n, off, c0, c2 = _floor_refine_from(px, py, pz, rng, thresh, mask, w, n, off, up, hint)
        f0 = f2 = np.nan
        if final:
            f0, f2 = _final_noise(pts, rng, mask, n, off, hint)
        return n, off, mask, c0, c2, f0, f2

    @njit
    def floor_final_noise(pts, rng, mask, n, off):  # pragma: no cover - compiled
        """``refine_floor``'s noise about its final plane (n, off) on its inliers."""
        return _final_noise(pts, rng, mask, n, off, _no_hint())

    @njit
    def _final_noise(pts, rng, mask, n, off, hint):  # pragma: no cover - compiled
        """``floor_final_noise`` with the refinement's ``hint`` (``_floor_noise``)."""
        N = pts.shape[0]
        res = np.empty(N)
        a0, a1, a2 = n[0], n[1], n[2]
        for i in range(N):
            res[i] = pts[i, 0] * a0 + pts[i, 1] * a1 + pts[i, 2] * a2 + off
        return _floor_noise(res, rng, mask, hint)

    @njit
    def floor_noise_about(pts, rng, thresh, n, off):  # pragma: no cover - compiled
        """``floor.noise_about_plane`` on range-sorted samples, the plane (n, off) fixed:
        (c0, c2, inliers, rms); c0 = c2 = 0 with fewer than ``min_inliers`` (checked by the
        caller on the returned count)."""
        N = pts.shape[0]
        res = np.empty(N)
        mask = np.empty(N, np.bool_)
        for i in range(N):
            res[i] = pts[i, 0] * n[0] + pts[i, 1] * n[1] + pts[i, 2] * n[2] + off
            mask[i] = abs(res[i]) <= thresh[i]
        tight = np.empty(N, np.bool_)
        hint = _no_hint()
        for _ in range(3):
            c0, c2 = _floor_noise(res, rng, mask, hint)
            cnt = 0
            for i in range(N):
                sig = c0 + c2 * rng[i] * rng[i]
                tight[i] = abs(res[i]) <= min(thresh[i], 0.004 + 3.0 * sig)
                cnt += tight[i]
            if cnt < 3:
                break
            mask[:] = tight
        c0, c2 = _floor_noise(res, rng, mask, hint)
        cnt = 0
        ss = 0.0
        for i in range(N):
            if mask[i]:
                cnt += 1
                ss += res[i] * res[i]
        return c0, c2, cnt, np.sqrt(ss / cnt) if cnt else 0.0

    @njit
    def floor_seeds(n, off, order, best, count, cos_max, off_tol):  # pragma: no cover
        """``floor._fit_floor``'s refinement seeds: ``best``, then hypotheses in ``order``
        (ascending cost) that differ from every seed so far in tilt (cosine below
        ``cos_max``) or offset (more than ``off_tol``), up to ``count``."""
        seeds = np.empty(count, np.int64)
        seeds[0] = best
        m = 1
        for k in order:
            if m == count:
                break
            if k == best:
                continue
            distinct = True
            for t in range(m):
                j = seeds[t]
                dot = n[k, 0] * n[j, 0] + n[k, 1] * n[j, 1] + n[k, 2] * n[j, 2]
                if dot >= cos_max and abs(off[k] - off[j]) <= off_tol:
                    distinct = False
                    break
            if distinct:
                seeds[m] = k
                m += 1
        return seeds[:m]

    @njit
    def floor_hypotheses(pts, idx, up, cos_min):  # pragma: no cover - compiled
        """``floor._fit_floor``'s plane hypotheses through the point triples ``idx``: unit
        normals turned to ``up`` (numpy's cross products and norms), those tilted less than
        ``cos_min`` allows, and each one's first point (its offset is numpy's, by the caller)."""
        K = idx.shape[0]
        nrm = np.empty((K, 3))
        anchor = np.empty((K, 3))
        u0, u1, u2 = up[0], up[1], up[2]
        m = 0
        for k in range(K):
            i, j, q = idx[k, 0], idx[k, 1], idx[k, 2]
            a0, a1, a2 = pts[i, 0], pts[i, 1], pts[i, 2]
            b0, b1, b2 = pts[j, 0] - a0, pts[j, 1] - a1, pts[j, 2] - a2
            c0, c1, c2 = pts[q, 0] - a0, pts[q, 1] - a1, pts[q, 2] - a2
            x = b1 * c2 - b2 * c1
            y = b2 * c0 - b0 * c2
            z = b0 * c1 - b1 * c0
            norm = np.sqrt(x * x + y * y + z * z)
            if not norm > 1e-9:
                continue
            x /= norm
            y /= norm
            z /= norm
            if x * u0 + y * u1 + z * u2 < 0:
                x *= -1.0
                y *= -1.0
                z *= -1.0
            if not x * u0 + y * u1 + z * u2 >= cos_min:
                continue
            nrm[m, 0], nrm[m, 1], nrm[m, 2] = x, y, z
            anchor[m, 0], anchor[m, 1], anchor[m, 2] = a0, a1, a2
            m += 1
        return nrm[:m], anchor[:m]

    @njit
    def floor_lowest(n, off, counts, best, vp, cos_par):  # pragma: no cover - compiled
        """``floor._fit_floor``'s check of the best hypothesis: a parallel one (cosine
        ``cos_par``) with 60 % of its inliers and more than 5 cm lower replaces it."""
        b0, b1, b2 = n[best, 0], n[best, 1], n[best, 2]
        lowest = best
        h_low = off[best] + (b0 * vp[0] + b1 * vp[1] + b2 * vp[2])
        h_best = h_low
        for k in range(len(off)):
            if counts[k] >= 0.6 * counts[best] and (
                n[k, 0] * b0 + n[k, 1] * b1 + n[k, 2] * b2 >= cos_par
            ):
                h = off[k] + (n[k, 0] * vp[0] + n[k, 1] * vp[1] + n[k, 2] * vp[2])
                if h > h_low or (h == h_low and k < lowest):
                    lowest = k
                    h_low = h
        return lowest if h_low > h_best + 0.05 else best

    @njit
    def floor_refine_pick(
        pts, rng, thresh, n, off, seeds, up, vp, cos_par, order, cos_same, h_same
    ):  # pragma: no cover - compiled
        """``floor._fit_floor`` from its seeds on: each seed refined (``refine_floor``)
        unless its first fit agrees with a kept seed's (``floor._distinct_seeds``: tilt
        cosine ``cos_same`` or more and viewpoint heights within ``h_same``), the refined
        planes scored by the first one's noise model (``floor_scores``), the best taken
        unless a parallel, well-supported plane lies more than 5 cm below it, and the noise
        about the winner; its inlier mask back in the points' own ``order``, and the seeds
        kept."""
        S0 = len(seeds)
        N = pts.shape[0]
        px, py, pz = _coordinates(pts)
        hint = _no_hint()  # the noise's bin medians, round to round and seed to seed
        normals = np.empty((S0, 3))
        offsets = np.empty(S0)
        masks = np.empty((S0, N), np.bool_)
        fits = np.empty((S0, 3))
        heights = np.empty(S0)
        kept = np.empty(S0, np.int64)
        c0 = 0.0
        c2 = 0.0
        S = 0
        for t in range(S0):
            k = seeds[t]
            mask = np.empty(N, np.bool_)
            w = np.ones(N)
            nn, oo = _floor_first_fit(px, py, pz, thresh, n[k].copy(), off[k], up, mask, w)
            h = oo + (nn[0] * vp[0] + nn[1] * vp[1] + nn[2] * vp[2])
            same = False
            for j in range(S):
                dot = nn[0] * fits[j, 0] + nn[1] * fits[j, 1] + nn[2] * fits[j, 2]
                if dot >= cos_same and abs(h - heights[j]) <= h_same:
                    same = True
                    break
            if same:
                continue
            fits[S] = nn
            heights[S] = h
            nn, oo, a0, a2 = _floor_refine_from(px, py, pz, rng, thresh, mask, w, nn, oo, up, hint)
            normals[S] = nn
            offsets[S] = oo
            masks[S] = mask
            kept[S] = k
            if S == 0:
                c0 = a0
                c2 = a2
            S += 1
        normals = normals[:S]
        offsets = offsets[:S]
        scores = floor_scores(pts, rng, c0, c2, normals, offsets)
        pick = np.argmax(scores)
        for k in range(S):
            hk = offsets[k] + (
                normals[k, 0] * vp[0] + normals[k, 1] * vp[1] + normals[k, 2] * vp[2]
            )
            hp = offsets[pick] + (
                normals[pick, 0] * vp[0] + normals[pick, 1] * vp[1] + normals[pick, 2] * vp[2]
            )
            par = (
                normals[k, 0] * normals[pick, 0]
                + normals[k, 1] * normals[pick, 1]
                + normals[k, 2] * normals[pick, 2]
            )
            if hk > hp + 0.05 and par >= cos_par and scores[k] >= 0.3 * scores[pick]:
                pick = k
        f0, f2 = _final_noise(pts, rng, masks[pick], normals[pick], offsets[pick], hint)
        out = np.zeros(N, np.bool_)
        for i in range(N):
            out[order[i]] = masks[pick, i]
        return normals[pick].copy(), offsets[pick], out, f0, f2, kept[:S]

    @njit
    def floor_scores(pts, rng, c0, c2, normals, offsets):  # pragma: no cover - compiled
        """``floor._fit_floor``'s score of each refined plane: the summed inverse-variance
        weights (numpy's pairwise sum) of the samples within 4 mm + 3 sigma of it, sigma
        from the first plane's noise model (c0 + c2 z²)."""
        N = pts.shape[0]
        S = offsets.shape[0]
        sig = np.empty(N)
        for i in range(N):
            sig[i] = c0 + c2 * (rng[i] * rng[i])
        scores = np.empty(S)
        w = np.empty(N)
        for t in range(S):
            a0, a1, a2, o = normals[t, 0], normals[t, 1], normals[t, 2], offsets[t]
            m = 0
            for i in range(N):
                # Each weight written, kept by the count: no branch on the scattered inliers.
                g = sig[i] + 0.002
                w[m] = 1.0 / (g * g)
                m += (
                    1
                    if abs(pts[i, 0] * a0 + pts[i, 1] * a1 + pts[i, 2] * a2 + o)
                    <= 0.004 + 3.0 * sig[i]
                    else 0
                )
            scores[t] = _numpy_sum(w[:m])
        return scores

    @njit
    def grid_integrals(S, B, nrow, pad):  # pragma: no cover - compiled
        """Integral images of known*occ and known over the first ``nrow`` rows of the solid
        ``S`` and through ``B`` grids, padded by ``pad`` unknown columns each side (see
        ``template._grid_integrals``)."""
        ncol = S.shape[1] + 2 * pad
        Ia = np.zeros((nrow + 1, ncol + 1))
        Ik = np.zeros((nrow + 1, ncol + 1))
        # Same summation order as numpy's cumsum down the rows, then along them.
        for r in range(nrow):
            for c in range(ncol):
                cc = c - pad
                known = 0.0
                occ_known = 0.0
                if 0 <= cc < S.shape[1]:
                    s = S[r, cc]
                    k = s + B[r, cc]
                    known = min(max(k / 0.5, 0.0), 1.0)
                    if k > 0:
                        occ_known = (s / k) * known
                Ia[r + 1, c + 1] = Ia[r, c + 1] + occ_known
                Ik[r + 1, c + 1] = Ik[r, c + 1] + known
        for r in range(1, nrow + 1):
            for c in range(1, ncol + 1):
                Ia[r, c] += Ia[r, c - 1]
                Ik[r, c] += Ik[r, c - 1]
        return Ia, Ik

    @njit
    def part_integrals(S, B):  # pragma: no cover - compiled
        """Integral images of the solid ``S``, through ``B`` and observed (S + B > 0.25)
        grids (``template.EvidenceGrid.integrals``; numpy's cumsum order)."""
        nr, nc = S.shape
        Is = np.zeros((nr + 1, nc + 1))
        Ib = np.zeros((nr + 1, nc + 1))
        Io = np.zeros((nr + 1, nc + 1))
        for r in range(nr):
            for c in range(nc):
                Is[r + 1, c + 1] = Is[r, c + 1] + S[r, c]
                Ib[r + 1, c + 1] = Ib[r, c + 1] + B[r, c]
                Io[r + 1, c + 1] = Io[r, c + 1] + (1.0 if S[r, c] + B[r, c] > 0.25 else 0.0)
        for r in range(1, nr + 1):
            for c in range(1, nc + 1):
                Is[r, c] += Is[r, c - 1]
                Ib[r, c] += Ib[r, c - 1]
                Io[r, c] += Io[r, c - 1]
        return Is, Ib, Io

    @njit
    def rank_peaks(ag, cov, min_cov, radius, count):  # pragma: no cover - compiled
        """Rank ag·cov + 0.5(1 − cov) where cov ≥ min_cov, and up to ``count`` greedy peaks,
        each the best within ``radius`` (see ``template._peaks``)."""
        n = len(ag)
        rank = np.empty(n)
        for k in range(n):
            rank[k] = ag[k] * cov[k] + 0.5 * (1.0 - cov[k]) if cov[k] >= min_cov else -np.inf
        sc = rank.copy()
        out = np.full(count, -1, np.int64)
        for j in range(count):
            best = -1
            bv = -np.inf
            for k in range(n):
                if sc[k] > bv:
                    bv = sc[k]
                    best = k
            if best < 0:
                break
            out[j] = best
            for k in range(max(0, best - radius), min(n, best + radius + 1)):
                sc[k] = -np.inf
        return rank, out

    @njit_exact_vec_inline
    def _soft_weights(d, sig):  # pragma: no cover - compiled
        """``template.classify``'s (solid, through) float32 weights of a sample ``d`` from
        the plane with noise ``sig`` (float32): exp(-z²/2) within 3 sigma (the float32
        exponent, its exponential in float64 rounded to float32), and 1 - that beyond 2
        sigma behind."""
        z = d / sig
        e = np.float32(-0.5) * z * z
        zero = np.float32(0.0)
        w_s = np.float32(_exp_neg(max(np.float64(e), -40.0))) if abs(z) < 3.0 else zero
        return w_s, (np.float32(1.0) - w_s if z < -2.0 else zero)

    @njit_exact_vec
    def classify_weights(dist, missing, sigma, missing_weight):  # pragma: no cover - compiled
        """``template.classify`` for a scalar ``sigma``: (solid, through) float32 weights,
        ``_soft_weights`` (within two float32 ulps of numpy's)."""
        N = len(dist)
        ws = np.empty(N, np.float32)
        wt = np.empty(N, np.float32)
        sig = np.float32(sigma)
        zero = np.float32(0.0)
        mw = np.float32(missing_weight)
        for i in range(N):
            w_s, w_t = _soft_weights(dist[i], sig)
            ws[i] = zero if missing[i] else w_s
            wt[i] = mw if missing[i] else w_t
        return ws, wt

    @njit_exact_vec
    def _grid_weights(
        s, h, dist, sigma, s_lo, cell, nrow, ncol, cell_of, ws, wt, wd
    ):  # pragma: no cover - compiled
        """``evidence_grid``'s per-sample terms, without branches (the loop vectorizes): each
        sample's cell (-1 outside the grid), its solid and through weights
        (``_soft_weights``) and the through weight times the depth behind."""
        sig = np.float32(sigma)
        lo = np.float32(s_lo)
        c32 = np.float32(cell)
        nc = np.float32(ncol)
        zero = np.float32(0.0)
        for i in range(len(s)):
            ci = np.floor((s[i] - lo) / c32)
            ri = np.floor(h[i] / c32)
            inside = (ci >= 0) & (ci < ncol) & (ri >= 0) & (ri < nrow)
            cell_of[i] = np.int64(ri * nc + ci) if inside else -1
            w_s, w_t = _soft_weights(dist[i], sig)
            ws[i] = w_s
            wt[i] = w_t
            d = -dist[i] if -dist[i] > 0 else zero
            wd[i] = w_t * d

    @njit
    def evidence_grid(
        s, h, dist, missing, sigma, missing_weight, s_lo, cell, nrow, ncol
    ):  # pragma: no cover - compiled
        """``template.classify`` and ``template.evidence_grid`` fused: solid, through, and
        through-weighted depth behind the plane and its weight, per cell (float32 weights
        summed in float64, as numpy's bincount does)."""
        S = np.zeros(nrow * ncol)
        B = np.zeros(nrow * ncol)
        Bd = np.zeros(nrow * ncol)
        Bw = np.zeros(nrow * ncol)
        N = len(s)
        cell_of = np.empty(N, np.int64)
        ws = np.empty(N, np.float32)
        wt = np.empty(N, np.float32)
        wd = np.empty(N, np.float32)
        _grid_weights(s, h, dist, sigma, s_lo, cell, nrow, ncol, cell_of, ws, wt, wd)
        mw = np.float32(missing_weight)
        # The sums in sample order (as numpy's bincount adds them).
        for i in range(N):
            k = cell_of[i]
            if k < 0:
                continue
            if missing[i]:
                B[k] += mw
                continue
            S[k] += ws[i]
            B[k] += wt[i]
            Bd[k] += wd[i]
            Bw[k] += wt[i]
        return (
            S.reshape(nrow, ncol),
            B.reshape(nrow, ncol),
            Bd.reshape(nrow, ncol),
            Bw.reshape(nrow, ncol),
        )

    @njit
    def _part_fraction(
        S, B, K, g_s0, c, rs0, rs1, rh0, rh1, s_center, h_lo, want_through
    ):  # pragma: no cover - compiled
        """(observed share, through or solid share) of a rectangle: ``template._part_fraction``
        on integral images (S solid, B through, K observed)."""
        nrow = S.shape[0] - 1
        ncol = S.shape[1] - 1
        s0 = s_center + rs0 + c
        s1 = s_center + rs1 - c
        if s1 <= s0:
            s0 = s_center + 0.5 * (rs0 + rs1)
            s1 = s0
        k0 = int(np.floor((s0 - g_s0) / c))
        k1 = int(np.floor((s1 - g_s0) / c)) + 1
        r0 = int(np.floor(max(rh0, h_lo) / c + 0.5))
        r1 = int(np.floor(rh1 / c - 0.5)) + 1
        if r1 <= r0:
            r1 = r0 + 1
        r0 = max(0, min(r0, nrow))
        r1 = max(0, min(r1, nrow))
        total = max(1, (k1 - k0) * (r1 - r0))
        k0c = max(0, k0)
        k1c = min(ncol, k1)
        if k1c <= k0c or r1 <= r0:
            return 0.0, 0.0
        obs = (K[r1, k1c] - K[r0, k1c] - K[r1, k0c] + K[r0, k0c]) / total
        ss = S[r1, k1c] - S[r0, k1c] - S[r1, k0c] + S[r0, k0c]
        bs = B[r1, k1c] - B[r0, k1c] - B[r1, k0c] + B[r0, k0c]
        tot = ss + bs
        if tot <= 0:
            return obs, 0.0
        return obs, (bs if want_through else ss) / tot

    @njit
    def check_parts(
        S,
        B,
        K,
        g_s0,
        cell,
        pockets,
        columns,
        band_lo,
        band_hi,
        view,
        s_center,
        h_lo,
        min_open,
        min_solid,
    ):  # pragma: no cover - compiled
        """``template.check_parts`` on the grid's integral images: pocket and column shares
        (NaN: not observed) and the first failure as (kind, index, value): kind 0 none,
        1 pocket not open, 2 pocket's upper half not open, 3 column not solid, 4 no pocket
        observed, 5 fewer than two columns observed. ``view`` is (ds, dh, side, used)."""
        P = pockets.shape[0]
        C = columns.shape[0]
        pv = np.full(P, np.nan)
        cv = np.full(C, np.nan)
        kind = 0
        idx = -1
        value = np.nan
        seen_p = 0
        for i in range(P):
            ps0, ps1, ph0, ph1 = pockets[i, 0], pockets[i, 1], pockets[i, 2], pockets[i, 3]
            if view[3] > 0:
                a = ps0 + (view[0] if view[2] > 0 else 0.0)
                b = ps1 - (view[0] if view[2] < 0 else 0.0)
                h0 = min(ph0 + view[1], ph1 - 0.02)
                if b - a < 0.04:
                    a = ps0
                    b = ps1
                ps0, ps1, ph0 = a, b, h0
            obs, frac = _part_fraction(
                S, B, K, g_s0, cell, ps0, ps1, ph0, ph1, s_center, h_lo, True
            )
            if obs < 0.3:
                continue
            seen_p += 1
            pv[i] = frac
            if frac < min_open and kind == 0:
                kind, idx, value = 1, i, frac
            uh0 = 0.5 * (max(ph0, h_lo) + ph1)
            obs_u, frac_u = _part_fraction(
                S, B, K, g_s0, cell, ps0, ps1, uh0, ph1, s_center, h_lo, True
            )
            if obs_u >= 0.3 and frac_u < min_open and kind == 0:
                kind, idx, value = 2, i, frac_u
        seen_c = 0
        for i in range(C):
            obs, frac = _part_fraction(
                S,
                B,
                K,
                g_s0,
                cell,
                columns[i, 0],
                columns[i, 1],
                band_lo,
                band_hi,
                s_center,
                h_lo,
                False,
            )
            if obs < 0.3:
                continue
            seen_c += 1
            cv[i] = frac
            if frac < min_solid and kind == 0:
                kind, idx, value = 3, i, frac
        if kind == 0:
            if seen_p < 1:
                kind, value = 4, float(seen_p)
            elif seen_c < 2:
                kind, value = 5, float(seen_c)
        return pv, cv, kind, idx, value

    @njit
    def examine_candidates(
        rank,
        tidx,
        offs,
        ags,
        S,
        B,
        K,
        g_s0,
        cell,
        pad,
        widths,
        pockets,
        p_start,
        columns,
        c_start,
        bands,
        view,
        h_lo,
        min_open,
        min_solid,
        min_score,
        max_matches,
        max_alternatives,
    ):  # pragma: no cover - compiled
        """``template.match_templates``' pass over its candidates (template ``tidx``, offset
        ``offs``, agreement ``ags``), best ``rank`` first (a stable order, as Python's sort):
        each either taken as a match, as an alternative of an earlier match whose span it
        overlaps, as a rejected one (its agreement too low, or a part check failed), or
        passed over. Returns, for the candidates kept, in the order they were judged: their
        index, role (1 match, 2 alternative, 3 agreement too low, 4 parts failed), the match
        an alternative belongs to (its rank among the matches), and the part checks'
        (pocket shares, column shares, failure kind, index, value; ``check_parts``)."""
        M = rank.shape[0]
        order = np.argsort(-rank, kind="mergesort")
        PM = 1
        CM = 1
        for t in range(widths.shape[0]):
            PM = max(PM, p_start[t + 1] - p_start[t])
            CM = max(CM, c_start[t + 1] - c_start[t])
        kept = np.empty(M, np.int64)
        role = np.empty(M, np.int64)
        owner_of = np.full(M, -1, np.int64)
        pv_out = np.full((M, PM), np.nan)
        cv_out = np.full((M, CM), np.nan)
        kinds = np.zeros(M, np.int64)
        fail_i = np.full(M, -1, np.int64)
        values = np.full(M, np.nan)
        t0s = np.empty(max_matches)
        t1s = np.empty(max_matches)
        n_alt = np.zeros(max_matches, np.int64)
        rej_s = np.empty(M)
        n_acc = 0
        n_rej = 0
        n_kept = 0
        examined = 0
        for q in range(M):
            c = order[q]
            t = tidx[c]
            w = widths[t]
            half = w / 2
            s_center = g_s0 + (offs[c] - pad) * cell + half
            lo = s_center - half
            hi = s_center + half
            owner = -1
            for a in range(n_acc):
                if min(hi, t1s[a]) - max(lo, t0s[a]) > 0.25 * min(w, t1s[a] - t0s[a]):
                    owner = a
                    break
            ag = ags[c]
            if owner >= 0 and (ag < min_score or n_alt[owner] >= max_alternatives):
                continue
            examined += 1
            if examined > 4 * max_matches + 8:
                break
            near_rejected = False
            for r in range(n_rej):
                if abs(rej_s[r] - s_center) < 0.3:
                    near_rejected = True
                    break
            if ag < min_score:
                if owner < 0 and not near_rejected:
                    rej_s[n_rej] = s_center
                    n_rej += 1
                    kept[n_kept] = c
                    role[n_kept] = 3
                    n_kept += 1
                continue
            P0 = p_start[t]
            C0 = c_start[t]
            pv, cv, kind, i, value = check_parts(
                S,
                B,
                K,
                g_s0,
                cell,
                pockets[P0 : p_start[t + 1]],
                columns[C0 : c_start[t + 1]],
                bands[t, 0],
                bands[t, 1],
                view,
                s_center,
                h_lo,
                min_open,
                min_solid,
            )
            if kind == 0 and owner >= 0:
                n_alt[owner] += 1
                owner_of[n_kept] = owner
                role[n_kept] = 2
            elif kind == 0:
                if n_acc >= max_matches:
                    continue
                t0s[n_acc] = lo
                t1s[n_acc] = hi
                n_acc += 1
                role[n_kept] = 1
            elif owner < 0 and not near_rejected:
                rej_s[n_rej] = s_center
                n_rej += 1
                role[n_kept] = 4
            else:
                continue
            kept[n_kept] = c
            pv_out[n_kept, : len(pv)] = pv
            cv_out[n_kept, : len(cv)] = cv
            kinds[n_kept] = kind
            fail_i[n_kept] = i
            values[n_kept] = value
            n_kept += 1
        k = n_kept
        return (
            kept[:k],
            role[:k],
            owner_of[:k],
            pv_out[:k],
            cv_out[:k],
            kinds[:k],
            fail_i[:k],
            values[:k],
        )

    @njit
    def clean_states(state, max_gap, max_rib, max_crack):  # pragma: no cover - compiled
        """``template._clean_states``: four passes (gap, rib, crack, gap), each judging the
        runs as they stood before it."""
        st = state.copy()
        n = len(st)
        starts = np.empty(n + 1, np.int64)
        for rule in range(4):
            nr = 0
            for k in range(n):
                if k == 0 or st[k] != st[k - 1]:
                    starts[nr] = k
                    nr += 1
            starts[nr] = n
            if nr < 3:
                continue
            vals = np.empty(nr, np.int64)
            for r in range(nr):
                vals[r] = st[starts[r]]
            for r in range(1, nr - 1):
                left = vals[r - 1]
                if left != vals[r + 1] or left == 0:
                    continue
                v = vals[r]
                length = starts[r + 1] - starts[r]
                if rule == 0 or rule == 3:
                    ok = v == 0 and length <= max_gap
                elif rule == 1:
                    ok = v == 1 and left == -1 and length <= max_rib
                else:
                    ok = v == -1 and left == 1 and length <= max_crack
                if ok:
                    for k in range(starts[r], starts[r + 1]):
                        st[k] = left
        return st

    @njit_inline
    def _band_sums(S, B, r0, r1, c):  # pragma: no cover - compiled
        """Sums of column ``c`` of ``S`` and ``B`` over rows [r0, r1), row by row (numpy's
        order for ``sum(axis=0)`` of a row band)."""
        s = 0.0
        t = 0.0
        for r in range(r0, r1):
            s += S[r, c]
            t += B[r, c]
        return s, t

    @njit
    def generic_runs(solid, through, r0, r1, max_gap, max_rib, max_crack):  # pragma: no cover
        """``template.generic_template``'s runs: each column's state from the rows [r0, r1)
        (solid 1, through -1, unknown 0; the sums in numpy's row order), cleaned as
        ``clean_states`` does, as runs (value, start, end)."""
        ncol = solid.shape[1]
        state = np.zeros(ncol, np.int8)
        r1 = min(r1, solid.shape[0])
        for c in range(ncol):
            S, B = _band_sums(solid, through, r0, r1, c)
            if S + B > 0.25:
                state[c] = 1 if S >= B else -1
        st = clean_states(state, max_gap, max_rib, max_crack)
        nr = 0
        for k in range(ncol):
            if k == 0 or st[k] != st[k - 1]:
                nr += 1
        vals = np.empty(nr, np.int64)
        starts = np.empty(nr, np.int64)
        ends = np.empty(nr, np.int64)
        j = -1
        for k in range(ncol):
            if k == 0 or st[k] != st[k - 1]:
                j += 1
                vals[j] = st[k]
                starts[j] = k
                if j > 0:
                    ends[j - 1] = k
        if nr > 0:
            ends[nr - 1] = ncol
        return vals, starts, ends

    @njit
    def generic_alternations(vals, starts, ends, cell):  # pragma: no cover - compiled
        """``template.generic_template``'s scan of the runs (``generic_runs``): the maximal
        alternations solid, through, solid, ... (pockets 0.1–0.9 m, columns 0.03–0.45 m)
        that can be a face (three or more columns with pockets up to 0.65 m, or two around
        one opening of 0.35–0.9 m; outer columns 0.03–0.45 m), as runs [i, j) of each, in
        the order the scan finds them."""
        n = len(vals)
        out_i = np.empty(n, np.int64)
        out_j = np.empty(n, np.int64)
        m = 0
        i = 0
        while i < n:
            if vals[i] != 1:
                i += 1
                continue
            j = i + 1
            while j + 1 < n and vals[j] == -1 and vals[j + 1] == 1:
                pw = (ends[j] - starts[j]) * cell
                cw = (ends[j + 1] - starts[j + 1]) * cell
                if not (0.1 <= pw <= 0.9 and 0.03 <= cw <= 0.45):
                    break
                j += 2
            n_cols = (j - i + 1) // 2
            widest = -np.inf
            first_gap = 0.0
            for q in range(i + 1, j, 2):
                w = (ends[q] - starts[q]) * cell
                if q == i + 1:
                    first_gap = w
                widest = max(widest, w)
            two_sided = n_cols == 2 and 0.35 <= first_gap <= 0.9
            if (n_cols >= 3 and widest <= 0.65) or two_sided:
                first_w = (ends[i] - starts[i]) * cell
                last_w = (ends[j - 1] - starts[j - 1]) * cell
                if 0.03 <= first_w <= 0.45 and 0.03 <= last_w <= 0.45:
                    out_i[m] = i
                    out_j[m] = j
                    m += 1
            i = j if j > i + 1 else i + 1
        return out_i[:m], out_j[:m]

    @njit
    def _add_box_sums(out, integ, r0, r1, c0, c1, v, nk):  # pragma: no cover - compiled
        """``out[k] += v * (sum of integ's box [r0, r1) x [c0 + k, c1 + k))`` for k < nk; rows
        as slices, so that the loop over shifts vectorizes."""
        a = integ[r1, c1 : c1 + nk]
        b = integ[r0, c1 : c1 + nk]
        c = integ[r1, c0 : c0 + nk]
        d = integ[r0, c0 : c0 + nk]
        for k in range(nk):
            out[k] += v * (a[k] - b[k] - c[k] + d[k])

    @njit
    def template_scores(Ia, Ik, boxes, vals, nk, total):  # pragma: no cover - compiled
        """Agreement and coverage of a template at every shift k < nk, from rectangle sums
        on the integral images of known*occ (``Ia``) and known (``Ik``). Each box row is
        (r0, r1, c0, c1, term): term 0 adds to the numerator on Ia, 1 to the numerator on Ik,
        2 to the denominator on Ik."""
        num = np.zeros(nk)
        den = np.zeros(nk)
        for i in range(boxes.shape[0]):
            r0, r1, c0, c1, term = boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3], boxes[i, 4]
            # One branch per box, not per shift: the shift loop then has fixed operands.
            if term == 0:
                _add_box_sums(num, Ia, r0, r1, c0, c1, vals[i], nk)
            elif term == 1:
                _add_box_sums(num, Ik, r0, r1, c0, c1, vals[i], nk)
            else:
                _add_box_sums(den, Ik, r0, r1, c0, c1, vals[i], nk)
        ag = np.zeros(nk)
        cov = np.zeros(nk)
        for k in range(nk):
            if den[k] > 1e-9:
                ag[k] = num[k] / den[k]
            if total > 0:
                cov[k] = den[k] / total
        return ag, cov

    @njit
    def score_templates(
        Ia, Ik, boxes, vals, starts, widths, totals, ncol, min_cov, radius, count
    ):  # pragma: no cover - compiled
        """``template_scores`` and ``rank_peaks`` for every kernel of a packed table (rows
        ``starts[u]:starts[u + 1]``): offsets per kernel, and agreement, coverage, rank and
        peaks as rows (rank -inf and peak -1 past a kernel's offsets), and each peak's
        (rank, agreement, coverage) (zeros for no peak)."""
        U = len(widths)
        nks = np.empty(U, np.int64)
        nmax = 0
        for u in range(U):
            nks[u] = ncol - widths[u] + 1
            nmax = max(nmax, nks[u])
        AG = np.zeros((U, nmax))
        COV = np.zeros((U, nmax))
        RANK = np.full((U, nmax), -np.inf)
        PEAKS = np.full((U, count), -1, np.int64)
        PV = np.zeros((U, count, 3))
        for u in range(U):
            nk = nks[u]
            if nk <= 0:
                continue
            b = boxes[starts[u] : starts[u + 1]]
            v = vals[starts[u] : starts[u + 1]]
            ag, cov = template_scores(Ia, Ik, b, v, nk, totals[u])
            rank, peaks = rank_peaks(ag, cov, min_cov, radius, count)
            AG[u, :nk] = ag
            COV[u, :nk] = cov
            RANK[u, :nk] = rank
            PEAKS[u] = peaks
            for j in range(count):
                k = peaks[j]
                if k >= 0:
                    PV[u, j, 0] = rank[k]
                    PV[u, j, 1] = ag[k]
                    PV[u, j, 2] = cov[k]
        return nks, AG, COV, RANK, PEAKS, PV

    @njit
    def match_grid(
        S,
        B,
        pad,
        boxes,
        vals,
        starts,
        widths,
        totals,
        min_cov,
        radius,
        count,
        unique_of,
        s0,
        cell,
        t_widths,
        pockets,
        p_start,
        columns,
        c_start,
        bands,
        view,
        h_lo,
        min_open,
        min_solid,
        min_score,
        max_matches,
        max_alternatives,
    ):  # pragma: no cover - compiled
        """``template.match_templates``' compiled steps in one call: ``grid_integrals`` of the
        solid ``S`` and through ``B`` grids, ``score_templates``, the candidates template by
        template (``unique_of``: each template's kernel) and peak by peak, and, where there
        are any, ``part_integrals`` and ``examine_candidates`` on them. Returns (found, nks,
        AG, COV, the part integrals, the candidates' template, offset and (rank, agreement,
        coverage), then ``examine_candidates``' values; empty where none is found)."""
        Ia, Ik = grid_integrals(S, B, S.shape[0], pad)
        ncol = S.shape[1] + 2 * pad
        nks, AG, COV, _, PEAKS, PV = score_templates(
            Ia, Ik, boxes, vals, starts, widths, totals, ncol, min_cov, radius, count
        )
        T = len(unique_of)
        n = 0
        for t in range(T):
            for j in range(count):
                n += PEAKS[unique_of[t], j] >= 0
        tix = np.empty(n, np.int64)
        offs = np.empty(n, np.int64)
        cand = np.empty((n, 3))
        m = 0
        for t in range(T):
            u = unique_of[t]
            for j in range(count):
                if PEAKS[u, j] >= 0:
                    tix[m] = t
                    offs[m] = PEAKS[u, j]
                    cand[m, 0] = PV[u, j, 0]
                    cand[m, 1] = PV[u, j, 1]
                    cand[m, 2] = PV[u, j, 2]
                    m += 1
        e0 = np.zeros((0, 0))
        ei = np.zeros(0, np.int64)
        ef = np.zeros(0)
        if n == 0:
            return (
                False, nks, AG, COV, e0, e0, e0, tix, offs, cand, ei, ei, ei, e0, e0, ei, ei,
                ef,
            )  # fmt: skip
        Is, Ib, Io = part_integrals(S, B)
        rank = np.ascontiguousarray(cand[:, 0])
        ags = np.ascontiguousarray(cand[:, 1])
        kept, role, owner, pv, cv, kinds, fail_i, fail_v = examine_candidates(
            rank, tix, offs, ags, Is, Ib, Io, s0, cell, pad, t_widths, pockets, p_start,
            columns, c_start, bands, view, h_lo, min_open, min_solid, min_score, max_matches,
            max_alternatives,
        )  # fmt: skip
        return (
            True, nks, AG, COV, Is, Ib, Io, tix, offs, cand, kept, role, owner, pv, cv, kinds,
            fail_i, fail_v,
        )  # fmt: skip

    @njit
    def _line_fit(ab, w, toward):  # pragma: no cover - compiled
        """Weighted total-least-squares line (``face_plane.fit_line_lsq``)."""
        ws = 0.0
        ca = 0.0
        cb = 0.0
        for i in range(ab.shape[0]):
            ws += w[i]
            ca += w[i] * ab[i, 0]
            cb += w[i] * ab[i, 1]
        return _line_fit_about(ab, w, toward, ca / ws, cb / ws)

    @njit
    def _line_fit_about(ab, w, toward, ca, cb):  # pragma: no cover - compiled
        """:func:`_line_fit` given the weighted centroid (ca, cb)."""
        sxx = 0.0
        syy = 0.0
        sxy = 0.0
        for i in range(ab.shape[0]):
            da = ab[i, 0] - ca
            db = ab[i, 1] - cb
            sxx += w[i] * da * da
            syy += w[i] * db * db
            sxy += w[i] * da * db
        theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
        n = np.array([-np.sin(theta), np.cos(theta)])
        if n[0] * (toward[0] - ca) + n[1] * (toward[1] - cb) < 0:
            n = -n
        return n, -(n[0] * ca + n[1] * cb)

    @njit_vec_inline
    def _exp_neg(e):  # pragma: no cover - compiled
        """exp(e) for e in [-40, 0], to about 1e-15 relative, without a branch or a call (so
        that a loop over it vectorizes): e = k ln 2 + f, |f| <= ln 2 / 2, Taylor in f, 2^k
        from its bits."""
        k = np.floor(e * 1.4426950408889634 + 0.5)
        f = e - k * 0.6931471803691238 - k * 1.9082149292705877e-10
        p = 1.0 / 6227020800.0
        for c in (
            479001600.0,
            39916800.0,
            3628800.0,
            362880.0,
            40320.0,
            5040.0,
            720.0,
            120.0,
            24.0,
            6.0,
            2.0,
            1.0,
            1.0,
        ):
            p = p * f + 1.0 / c
        return p * np.int64(np.int64(k + 1023.0) << np.int64(52)).view(np.float64)

    @njit_vec
    def _em_sums(pa, pb, a0, a1, off, inv_s, W, g_k, bg_k, c_a, c_b):  # pragma: no cover
        """One E step of ``em_face_line`` and the M step's sums, in one vectorized pass over
        the samples' coordinates (``pa``, ``pb``: contiguous, which interleaved pairs are not
        for the vector loads): window count, and the responsibilities' sum, sum of r d²,
        first and second moments of (a, b) about (c_a, c_b)."""
        nwin = 0.0
        rs = 0.0
        rdd = 0.0
        ra = 0.0
        rb = 0.0
        saa = 0.0
        sbb = 0.0
        sab = 0.0
        for i in range(pa.shape[0]):
            di = pa[i] * a0 + pb[i] * a1 + off
            w = 1.0 if abs(di) <= W else 0.0
            u = di * inv_s
            # Beyond 9 sigma a sample behind the plane weighs < 1e-17 of the background's,
            # and one in front weighs exactly 1 either way.
            g = g_k * _exp_neg(max(-0.5 * u * u, -40.0))
            bg = bg_k if di < 0 else 0.0
            r = w * g / (g + bg + 1e-300)
            x = pa[i] - c_a
            y = pb[i] - c_b
            nwin += w
            rs += r
            rdd += r * di * di
            ra += r * x
            rb += r * y
            saa += r * x * x
            sbb += r * y * y
            sab += r * x * y
        return nwin, rs, rdd, ra, rb, saa, sbb, sab

    @njit
    def em_face_line(
        ab, n0, off0, sigma0, W, sigma_floor, toward, face_n, cos_max, iters
    ):  # pragma: no cover - compiled
        """EM of ``detector._em_face_line``: a Gaussian face about the line against a
        background uniform behind it; weighted total-least-squares refit each round
        (``_em_rounds``, on the coordinates as contiguous arrays)."""
        N = ab.shape[0]
        pa = np.empty(N)
        pb = np.empty(N)
        for i in range(N):
            pa[i] = ab[i, 0]
            pb[i] = ab[i, 1]
        return _em_rounds(pa, pb, n0, off0, sigma0, W, sigma_floor, toward, face_n, cos_max, iters)

    @njit
    def _em_rounds(
        pa, pb, n0, off0, sigma0, W, sigma_floor, toward, face_n, cos_max, iters
    ):  # pragma: no cover - compiled
        """``em_face_line`` on the samples' coordinates ``pa``, ``pb``. Each round is one
        vectorized pass (``_em_sums``); the moments are taken about the last round's
        centroid, which the new one differs from by millimetres."""
        N = pa.shape[0]
        n = n0.copy()
        off = off0
        sigma = sigma0
        pi = 0.5
        norm = 1.0 / np.sqrt(2.0 * np.pi)
        c_a = 0.0
        c_b = 0.0
        for i in range(N):
            c_a += pa[i]
            c_b += pb[i]
        if N > 0:
            c_a /= N
            c_b /= N
        for _ in range(iters):
            nwin, rs, rdd, ra, rb, saa, sbb, sab = _em_sums(
                pa, pb, n[0], n[1], off, 1.0 / sigma, W, pi * norm / sigma, (1.0 - pi) / W, c_a, c_b
            )
            if nwin < 20:
                break
            if rs < 10:
                break
            pi = min(max(rs / nwin, 0.05), 0.95)
            new_sigma = max(np.sqrt(rdd / rs), sigma_floor)
            ma = ra / rs
            mb = rb / rs
            sxx = saa - ra * ma
            syy = sbb - rb * mb
            sxy = sab - ra * mb
            ca = c_a + ma
            cb = c_b + mb
            theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
            n2 = np.array([-np.sin(theta), np.cos(theta)])
            if n2[0] * (toward[0] - ca) + n2[1] * (toward[1] - cb) < 0:
                n2 = -n2
            off2 = -(n2[0] * ca + n2[1] * cb)
            if n2[0] * face_n[0] + n2[1] * face_n[1] < cos_max:
                break  # a different surface took over
            moved = abs(off2 - off) + abs(n2[0] * n[1] - n2[1] * n[0])
            settled = abs(new_sigma - sigma) < 0.02 * sigma
            n = n2
            off = off2
            sigma = new_sigma
            c_a = ca
            c_b = cb
            if moved < 1e-5 and settled:
                break
        return n, off, sigma

    @njit
    def face_line_ransac(ab, thr, ii, jj, vp, cos_gate, min_len, min_inliers):  # pragma: no cover
        """One round of ``face_plane.fit_face_planes``: line hypotheses through point pairs
        (ii, jj) facing the viewpoint within the gate, the MSAC best, two refits on its
        inliers. Returns (status, value, normal, offset, inlier mask); status 0 found, 1 all
        pairs too short (value: longest), 2 none within the gate (value: smallest angle,
        deg), 3 too few inliers (value: count); the best hypothesis' anchor point; and for
        status 0 the inliers' span along the line and the view angle from their centre."""
        N = ab.shape[0]
        K = len(ii)
        nrm = np.empty((K, 2))
        offs = np.empty(K)
        src = np.empty(K, np.int64)
        nk = 0
        longest = 0.0
        best_cos = -np.inf
        any_ok = False
        for t in range(K):
            i = ii[t]
            j = jj[t]
            dx = ab[j, 0] - ab[i, 0]
            dy = ab[j, 1] - ab[i, 1]
            length = np.sqrt(dx * dx + dy * dy)
            longest = max(longest, length)
            if length < min_len:
                continue
            any_ok = True
            dx /= length
            dy /= length
            n0, n1 = -dy, dx
            tx = vp[0] - (ab[i, 0] + ab[j, 0]) / 2
            ty = vp[1] - (ab[i, 1] + ab[j, 1]) / 2
            tn = np.sqrt(tx * tx + ty * ty) + 1e-12
            tx /= tn
            ty /= tn
            c = n0 * tx + n1 * ty
            if c < 0:
                n0, n1 = -n0, -n1
                c = -c
            best_cos = max(best_cos, c)
            if c >= cos_gate:
                nrm[nk, 0] = n0
                nrm[nk, 1] = n1
                offs[nk] = -(n0 * ab[i, 0] + n1 * ab[i, 1])
                src[nk] = i
                nk += 1
        mask = np.zeros(N, np.bool_)
        empty = np.zeros(2)
        if not any_ok:
            return 1, longest, empty, 0.0, mask, empty, 0.0, 0.0
        if nk == 0:
            deg = np.degrees(np.arccos(min(max(best_cos, -1.0), 1.0)))
            return 2, deg, empty, 0.0, mask, empty, 0.0, 0.0
        cost, count = msac_costs(ab, nrm[:nk], offs[:nk], thr)
        b = 0
        for t in range(1, nk):
            if cost[t] < cost[b]:
                b = t
        anchor = np.array([ab[src[b], 0], ab[src[b], 1]])
        if count[b] < min_inliers:
            return 3, float(count[b]), empty, 0.0, mask, anchor, 0.0, 0.0
        n = nrm[b].copy()
        off = offs[b]
        for i in range(N):
            mask[i] = abs(ab[i, 0] * n[0] + ab[i, 1] * n[1] + off) <= thr[i]
        w = np.empty(N)
        for _ in range(2):
            for i in range(N):
                w[i] = 1.0 if mask[i] else 0.0
            n, off = _line_fit(ab, w, vp)
            cnt = 0
            for i in range(N):
                mask[i] = abs(ab[i, 0] * n[0] + ab[i, 1] * n[1] + off) <= thr[i]
                cnt += mask[i]
            if cnt < 3:
                break
        # The plane's extent along itself and the angle from its inliers' centre to the
        # viewpoint (the gates ``fit_face_planes`` applies).
        lo = np.inf
        hi = -np.inf
        cx = 0.0
        cy = 0.0
        cnt = 0
        for i in range(N):
            if mask[i]:
                p = ab[i, 0] * n[1] - ab[i, 1] * n[0]
                lo = min(lo, p)
                hi = max(hi, p)
                cx += ab[i, 0]
                cy += ab[i, 1]
                cnt += 1
        if cnt > 0:
            span = hi - lo
            cx /= cnt
            cy /= cnt
        else:
            span = 0.0
            cx, cy = anchor[0], anchor[1]
        tx = vp[0] - cx
        ty = vp[1] - cy
        cos_v = (n[0] * tx + n[1] * ty) / (np.sqrt(tx * tx + ty * ty) + 1e-12)
        ang = np.degrees(np.arccos(min(max(cos_v, -1.0), 1.0)))
        return 0, 0.0, n, off, mask, anchor, span, ang

    @njit
    def face_planes(
        level,
        rng,
        words,
        inlier_m,
        quad,
        t_max,
        max_planes,
        iterations,
        vp,
        cos_gate,
        min_len,
        min_inliers,
        min_span,
        max_angle,
    ):  # pragma: no cover - compiled
        """``face_plane.fit_face_planes``' rounds in one call, drawing the pairs from PCG64's
        state ``words`` (moved on) as the numpy path draws them from its Generator.
        Returns (normals P×2, offsets, view angles, inliers flat, their bounds P + 1, note
        kinds, note values): kinds 0 too few voxels, 1 pairs too short, 2 none within the
        angle gate, 3 too few inliers, 4 normal outside the gate, 5 narrower than a face."""
        N = level.shape[0]
        ab_all = np.empty((N, 2))
        thr_all = np.empty(N)
        for v in range(N):
            ab_all[v, 0] = level[v, 0]
            ab_all[v, 1] = level[v, 1]
            t = inlier_m + quad * np.float64(rng[v]) ** 2
            thr_all[v] = min(max(t, inlier_m), t_max)
        remaining = np.arange(N)
        nrem = N
        normals = np.empty((max_planes, 2))
        offsets = np.empty(max_planes)
        angles = np.empty(max_planes)
        flat = np.empty(N, np.int64)
        bounds = np.zeros(max_planes + 1, np.int64)
        kinds = np.empty(max_planes + 1, np.int64)
        values = np.empty(max_planes + 1)
        n_planes = 0
        n_notes = 0
        for _ in range(max_planes):
            if nrem < min_inliers:
                if n_planes == 0:
                    kinds[n_notes] = 0
                    values[n_notes] = float(nrem)
                    n_notes += 1
                break
            ab = np.empty((nrem, 2))
            thr = np.empty(nrem)
            for m in range(nrem):
                ab[m, 0] = ab_all[remaining[m], 0]
                ab[m, 1] = ab_all[remaining[m], 1]
                thr[m] = thr_all[remaining[m]]
            ii = pcg_integers(words, nrem, iterations)
            jj = pcg_integers(words, nrem, iterations)
            status, value, normal, offset, mask, _, span, ang = face_line_ransac(
                ab, thr, ii, jj, vp, cos_gate, min_len, min_inliers
            )
            if status == 1 or status == 2 or (status == 3 and n_planes == 0):
                kinds[n_notes] = status
                values[n_notes] = value
                n_notes += 1
            if status != 0:
                break
            count = 0
            for m in range(nrem):
                count += mask[m]
            if span >= min_span and ang <= max_angle and count >= min_inliers:
                normals[n_planes, 0] = normal[0]
                normals[n_planes, 1] = normal[1]
                offsets[n_planes] = offset
                angles[n_planes] = ang
                b = bounds[n_planes]
                for m in range(nrem):
                    if mask[m]:
                        flat[b] = remaining[m]
                        b += 1
                bounds[n_planes + 1] = b
                n_planes += 1
            elif n_planes == 0:
                kinds[n_notes] = 4 if ang > max_angle else 5
                values[n_notes] = ang if ang > max_angle else span
                n_notes += 1
            k = 0
            for m in range(nrem):
                if not mask[m]:
                    remaining[k] = remaining[m]
                    k += 1
            nrem = k
        return (
            normals[:n_planes],
            offsets[:n_planes],
            angles[:n_planes],
            flat[: bounds[n_planes]],
            bounds[: n_planes + 1],
            kinds[:n_notes],
            values[:n_notes],
        )

    @njit
    def face_planes_each(
        level,
        rng,
        bounds,
        words,
        inlier_m,
        quad,
        t_max,
        max_planes,
        iterations,
        vp,
        cos_gate,
        min_len,
        min_inliers,
        min_span,
        max_angle,
    ):  # pragma: no cover - compiled
        """``face_planes`` on each candidate in turn, rows ``bounds[c]:bounds[c + 1]`` of
        ``level`` and ``rng``, drawing from ``words`` in that order (one call a frame). Returns the
        planes (normals, offsets, angles), their inliers (indices into their candidate's
        rows) flat with per-plane bounds, the notes (kinds, values), and each candidate's
        plane and note counts."""
        C = len(bounds) - 1
        P = max_planes
        normals = np.empty((C * P, 2))
        offsets = np.empty(C * P)
        angles = np.empty(C * P)
        flat = np.empty(max(bounds[C], 1), np.int64)
        fb = np.zeros(C * P + 1, np.int64)
        kinds = np.empty(C * (P + 1), np.int64)
        values = np.empty(C * (P + 1))
        n_planes = np.zeros(C, np.int64)
        n_notes = np.zeros(C, np.int64)
        k = 0
        m = 0
        for c in range(C):
            lo, hi = bounds[c], bounds[c + 1]
            nr, of, an, fl, bd, kd, vl = face_planes(
                level[lo:hi], rng[lo:hi], words, inlier_m, quad, t_max, max_planes,
                iterations, vp, cos_gate, min_len, min_inliers, min_span, max_angle,
            )  # fmt: skip
            for q in range(len(of)):
                normals[k, 0] = nr[q, 0]
                normals[k, 1] = nr[q, 1]
                offsets[k] = of[q]
                angles[k] = an[q]
                b = fb[k]
                for t in range(bd[q], bd[q + 1]):
                    flat[b] = fl[t]
                    b += 1
                fb[k + 1] = b
                k += 1
            for q in range(len(kd)):
                kinds[m] = kd[q]
                values[m] = vl[q]
                m += 1
            n_planes[c] = len(of)
            n_notes[c] = len(kd)
        return (
            normals[:k], offsets[:k], angles[:k], flat[: fb[k]], fb[: k + 1], kinds[:m],
            values[:m], n_planes, n_notes,
        )  # fmt: skip

    @njit
    def face_thresholds(rng, missing, inlier_m, quad, t_max):  # pragma: no cover - compiled
        """Range-dependent inlier threshold of each sample (``face_plane.face_threshold``),
        no-return samples given the median of the others; and the median of them all."""
        N = len(rng)
        t = np.empty(N)
        valid = np.empty(N)
        nv = 0
        for i in range(N):
            t[i] = _face_threshold(np.float64(rng[i]), inlier_m, quad, t_max)
            if not missing[i]:
                valid[nv] = t[i]
                nv += 1
        if N == 0:
            return t, 0.02
        fill = _median_scratch(valid[:nv]) if nv > 0 else 0.0
        if nv < N:
            for i in range(N):
                if missing[i]:
                    t[i] = fill
        # With the no-return samples at the others' median, the median of all is that median
        # (its copies fill the middle of the order): no second selection.
        return t, fill

    @njit_exact_vec
    def _refit_band_crossed(level, pl, t32, lo, top, sc, sr, take):  # pragma: no cover
        """``refit_columns``' selection against the plane ``pl``: ``take`` whether a sample
        lies within ``t32`` of it and its ray crosses it between ``lo`` and ``top``; ``sr``
        its crossing's lateral offset from ``sc`` (float32, as ``_crossing32`` gives it)."""
        for i in range(level.shape[0]):
            f_q, crossed, si, hi = _crossing32(pl, level[i, 0], level[i, 1], level[i, 2])
            take[i] = (abs(f_q) <= t32) & crossed & (hi >= lo) & (hi <= top)
            sr[i] = si - sc

    @njit_exact_vec
    def _refit_band_given(s, h, d, t32, lo, top, sc, sr, take):  # pragma: no cover - compiled
        """The first round's selection, on the evidence's own crossings (s, h, d)."""
        for i in range(len(s)):
            take[i] = (abs(d[i]) <= t32) & (h[i] >= lo) & (h[i] <= top)
            sr[i] = s[i] - sc

    @njit_exact_vec
    def _refit_in_columns(sr, c32, take, inside):  # pragma: no cover - compiled
        """``take`` kept where ``sr`` lies in one of the intervals ``c32`` (float32 bounds),
        column by column (``inside``: scratch)."""
        for i in range(len(sr)):
            inside[i] = False
        for q in range(c32.shape[0]):
            c0 = c32[q, 0]
            c1 = c32[q, 1]
            for i in range(len(sr)):
                inside[i] = inside[i] | ((sr[i] >= c0) & (sr[i] <= c1))
        for i in range(len(sr)):
            take[i] = take[i] & inside[i]

    @njit
    def refit_columns(
        level,
        s0,
        h0,
        d0,
        vp,
        fn,
        foff,
        origin,
        ref,
        cols,
        s_center,
        t_solid,
        h_lo,
        h_top,
        iters,
        min_sigma,
    ):  # pragma: no cover - compiled
        """``pose.refit_plane``: Tukey-weighted line refits on the samples on the plane inside
        the template's columns. ``cols`` holds the column intervals with their margins
        applied. Returns (ok, normal, offset, origin, sigma, samples)."""
        N = level.shape[0]
        n = np.array([fn[0], fn[1]])
        off = foff
        org = np.array([origin[0], origin[1]])
        s = s0
        h = h0
        d = d0
        t32 = np.float32(t_solid)
        sc = np.float32(s_center)
        lo = np.float32(h_lo)
        top = np.float32(h_top)
        sigma = np.nan
        count = 0
        picked = np.empty(N, np.int64)  # the selected samples, ascending (no second pass)
        # Which samples a round takes, in passes without branches (they vectorize): on the
        # plane within the solid band, crossing it between the heights, inside a column.
        sr = np.empty(N, np.float32)
        take = np.empty(N, np.bool_)
        inside = np.empty(N, np.bool_)
        c32 = np.empty((cols.shape[0], 2), np.float32)
        for q in range(cols.shape[0]):
            c32[q, 0] = np.float32(cols[q, 0])
            c32[q, 1] = np.float32(cols[q, 1])
        for it in range(iters):
            if it:
                # ``ray_crossings`` against the current plane.
                pl = _plane32(vp, n, off, org, np.array([n[1], -n[0]]), ref)
                _refit_band_crossed(level, pl, t32, lo, top, sc, sr, take)
            else:
                _refit_band_given(s, h, d, t32, lo, top, sc, sr, take)
            _refit_in_columns(sr, c32, take, inside)
            count = 0
            for i in range(N):
                picked[count] = i
                count += take[i]
            if count < 10:
                return False, n, off, org, sigma, count
            ab = np.empty((count, 2))
            res = np.empty(count)
            for j in range(count):
                i = picked[j]
                ab[j, 0] = level[i, 0]
                ab[j, 1] = level[i, 1]
                res[j] = ab[j, 0] * n[0] + ab[j, 1] * n[1] + off
            med = _median_scratch(res.copy())
            sigma = max(1.4826 * _median_scratch(np.abs(res - med)), min_sigma)
            w = np.empty(count)
            wsum = 0.0
            for j in range(count):
                u = (res[j] - med) / (4.685 * sigma)
                w[j] = (1.0 - u * u) ** 2 if abs(u) < 1 else 0.0
                wsum += w[j]
            if wsum < 5:
                for j in range(count):
                    w[j] = 1.0
            n, off = _line_fit(ab, w, vp[:2])
            k = n[0] * org[0] + n[1] * org[1] + off
            org = np.array([org[0] - n[0] * k, org[1] - n[1] * k])
        return True, n, off, org, sigma, count

    @njit_inline
    def _polish_flag(ad, hi, si, t, W, h_lo, h_max, s0, s1):  # pragma: no cover - compiled
        """One sample's ``_polish_flags`` value from its |distance| ``ad``, height ``hi``,
        lateral ``si`` and threshold ``t`` (without branches)."""
        can = (
            (ad <= W + 0.05)
            & (hi >= h_lo - 0.03)
            & (hi <= h_max + 0.03)
            & (si >= s0 - 0.05)
            & (si <= s1 + 0.05)
        )
        on = (ad <= W) & (hi >= h_lo) & (hi <= h_max) & (si >= s0) & (si <= s1) & (ad <= t)
        return np.int8(can) + np.int8(can & on)

    @njit_exact_vec
    def _polish_flags(s, h, dist, t_model, W, h_lo, h_max, s0, s1, flag):  # pragma: no cover
        """``polish_face``'s first selection without branches: 1 for a sample that can
        matter (within the window and the face's extent, with margins), 2 for one the
        first fit takes (within them without the margins and within its threshold)."""
        for i in range(len(s)):
            flag[i] = _polish_flag(abs(dist[i]), h[i], s[i], t_model[i], W, h_lo, h_max, s0, s1)

    @njit_exact_vec
    def _polish_flags_ranges(
        s, h, dist, rng, missing, t_med, inlier_m, quad, t_max, W, h_lo, h_max, s0, s1, flag
    ):  # pragma: no cover - compiled
        """``_polish_flags`` with each threshold from the sample's range (``_face_threshold``
        of the float32 range, as ``gather_crossings`` has it; ``t_med`` without a return)."""
        for i in range(len(s)):
            t = _face_threshold(np.float64(rng[i]), inlier_m, quad, t_max)
            t = t_med if missing[i] else t
            flag[i] = _polish_flag(abs(dist[i]), h[i], s[i], t, W, h_lo, h_max, s0, s1)

    @njit_exact_vec
    def _polish_on_face(la, lb, lh, lm, pl, h_lo, h_max, s0, s1, onf):  # pragma: no cover
        """Whether each sample (level a, b, h; ``lm`` no return) crosses the plane ``pl``
        within [h_lo, h_max] x [s0, s1] (``_crossing32``, without branches)."""
        for m in range(len(la)):
            _, ok, sm, hm = _crossing32(pl, la[m], lb[m], lh[m])
            inside = (hm >= h_lo) & (hm <= h_max) & (sm >= s0) & (sm <= s1)
            onf[m] = (~lm[m]) & ok & inside

    @njit
    def polish_face(
        s,
        h,
        dist,
        level,
        missing,
        t_model,
        t_med,
        edges,
        h_lo,
        h_max,
        s0,
        s1,
        vp,
        fn,
        foff,
        origin,
        ref,
        sigma_floor,
        cos_max,
    ):  # pragma: no cover - compiled
        """``detector.polish_plane`` in one pass: (status, normal, offset, origin, sigma);
        status 0: the input plane stands, 1: the plane (normal, offset, origin) as it is,
        2: with the origin moved onto the final plane."""
        # The samples that can matter (a margin covers the plane's small moves) and which of
        # them the first fit takes (flag 1 and 2), in a pass that vectorizes.
        flag = np.empty(len(s), np.int8)
        _polish_flags(s, h, dist, t_model, 3.0 * t_med, h_lo, h_max, s0, s1, flag)
        return _polish_flagged(
            s, h, dist, level, missing, flag, t_med, edges, h_lo, h_max, s0, s1, vp, fn, foff,
            origin, ref, sigma_floor, cos_max,
        )  # fmt: skip

    @njit
    def polish_face_ranges(
        s,
        h,
        dist,
        level,
        missing,
        rng,
        thresholds,
        t_med,
        edges,
        h_lo,
        h_max,
        s0,
        s1,
        vp,
        fn,
        foff,
        origin,
        ref,
        sigma_floor,
        cos_max,
    ):  # pragma: no cover - compiled
        """``polish_face`` with each sample's threshold taken from its range ``rng`` as
        ``gather_crossings`` computes it (``thresholds``: inlier_m, quadratic, max_m; a sample
        without a return: ``t_med``), for a gather that did not keep them."""
        inlier_m, quad, t_max = thresholds
        flag = np.empty(len(s), np.int8)
        _polish_flags_ranges(
            s, h, dist, rng, missing, t_med, inlier_m, quad, t_max, 3.0 * t_med, h_lo, h_max,
            s0, s1, flag,
        )  # fmt: skip
        return _polish_flagged(
            s, h, dist, level, missing, flag, t_med, edges, h_lo, h_max, s0, s1, vp, fn, foff,
            origin, ref, sigma_floor, cos_max,
        )  # fmt: skip

    @njit
    def _polish_flagged(
        s,
        h,
        dist,
        level,
        missing,
        flag,
        t_med,
        edges,
        h_lo,
        h_max,
        s0,
        s1,
        vp,
        fn,
        foff,
        origin,
        ref,
        sigma_floor,
        cos_max,
    ):  # pragma: no cover - compiled
        """``polish_face`` after its first selection ``flag``: those samples in order, their
        level coordinates as contiguous arrays and the histogram of the first fit's
        distances, the first fit, then the EM rounds."""
        W = 3.0 * t_med
        N = len(s)
        nb = len(edges) - 1
        idx = np.empty(N, np.int64)
        sel = np.empty(N, np.bool_)
        la = np.empty(N, np.float32)
        lb = np.empty(N, np.float32)
        lh = np.empty(N, np.float32)
        lm = np.empty(N, np.bool_)
        hist = np.zeros(nb, np.int64)
        M = 0
        nsel = 0
        e_lo = edges[0]  # locals: through the array, loaded again after each store
        e_hi = edges[nb]
        inv_w = nb / (e_hi - e_lo) if e_hi > e_lo else 0.0
        for i in range(N):
            f = flag[i]
            if f == 0:
                continue
            idx[M] = i
            la[M] = level[i, 0]
            lb[M] = level[i, 1]
            lh[M] = level[i, 2]
            lm[M] = missing[i]
            on = f == 2
            sel[M] = on
            if on:
                nsel += 1
                x = dist[i]
                if x >= e_lo and x <= e_hi:
                    # searchsorted(edges, x, "right") - 1: the last edge at or below x,
                    # from the arithmetic guess moved onto it (equal bins, so a step at
                    # most; the comparisons with the edges themselves decide).
                    bi = min(int((x - e_lo) * inv_w), nb)
                    while bi < nb and edges[bi + 1] <= x:
                        bi += 1
                    while bi > 0 and edges[bi] > x:
                        bi -= 1
                    if bi >= nb:
                        bi = nb - 1
                    hist[bi] += 1
            M += 1
        n = np.array([fn[0], fn[1]])
        off = foff
        org = np.array([origin[0], origin[1]])
        if nsel < 20:
            return 0, n, off, org, max(t_med / 2.0, sigma_floor)
        best = 0
        bv = -1
        for b in range(nb):
            v = 2 * hist[b] + (hist[b - 1] if b > 0 else 0) + (hist[b + 1] if b + 1 < nb else 0)
            if v > bv:
                bv = v
                best = b
        mode = 0.5 * (edges[best] + edges[best + 1])
        ab = np.empty((nsel, 2))
        w = np.empty(nsel)
        j = 0
        for m in range(M):
            if sel[m]:
                i = idx[m]
                ab[j, 0] = la[m]
                ab[j, 1] = lb[m]
                u = (dist[i] - mode) / (1.5 * t_med)
                w[j] = (1.0 - u * u) ** 2 if abs(u) < 1 else 0.0
                j += 1
        n1, off1 = _line_fit(ab, w, vp[:2])
        status = 0
        if n1[0] * fn[0] + n1[1] * fn[1] >= cos_max:
            status = 1
            n = n1
            off = off1
            k = n[0] * org[0] + n[1] * org[1] + off
            org = np.array([org[0] - n[0] * k, org[1] - n[1] * k])
        sigma = max(t_med / 3.0, sigma_floor)
        # The samples on the face (against the refitted plane, as ``ray_crossings`` has them:
        # a pass that vectorizes), then their coordinates and the spread in front of the plane.
        onf = np.empty(M, np.bool_)
        if status == 1:
            pl = _plane32(vp, n, off, org, np.array([n[1], -n[0]]), ref)
            _polish_on_face(la[:M], lb[:M], lh[:M], lm[:M], pl, h_lo, h_max, s0, s1, onf)
        else:
            for m in range(M):
                i = idx[m]
                onf[m] = (not lm[m]) and h[i] >= h_lo and h[i] <= h_max and s[i] >= s0
                onf[m] = onf[m] and s[i] <= s1
        pa = np.empty(M)
        pb = np.empty(M)
        front = np.empty(M)
        non = 0
        nf = 0
        nx = n[0]
        ny = n[1]
        for m in range(M):
            if onf[m]:
                a = np.float64(la[m])
                b = np.float64(lb[m])
                pa[non] = a
                pb[non] = b
                d0 = a * nx + b * ny + off
                if d0 > 0 and d0 <= W:
                    front[nf] = d0
                    nf += 1
                non += 1
        if non < 20:
            return status, n, off, org, sigma
        if nf >= 20:
            sigma_floor = max(sigma_floor, 0.5 * _median_scratch(front[:nf]) / 0.6745)
        n2, off2, sig2 = _em_rounds(
            pa[:non], pb[:non], n, off, sigma, W, sigma_floor, vp[:2], fn, cos_max, 6
        )
        # The origin moved onto the final plane (numpy's dot, as detector.polish_plane had it).
        k = np.dot(n2, org) + off2
        return 2, n2, off2, org - n2 * k, sig2

    @njit
    def _pairwise_mean(b, k):  # pragma: no cover - compiled
        """Mean of ``b[:k]`` (k <= 128) summed in numpy's order (``_numpy_leaf_sum``)."""
        return _numpy_leaf_sum(b, 0, k) / k

    @njit
    def _numpy_leaf_sum(b, lo, n):  # pragma: no cover - compiled
        """numpy's pairwise sum of ``b[lo:lo + n]`` for n <= 128: eight running sums."""
        if n < 8:
            res = 0.0
            for i in range(lo, lo + n):
                res += b[i]
            return res
        r0, r1, r2, r3 = b[lo], b[lo + 1], b[lo + 2], b[lo + 3]
        r4, r5, r6, r7 = b[lo + 4], b[lo + 5], b[lo + 6], b[lo + 7]
        i = 8
        while i < n - n % 8:
            r0 += b[lo + i]
            r1 += b[lo + i + 1]
            r2 += b[lo + i + 2]
            r3 += b[lo + i + 3]
            r4 += b[lo + i + 4]
            r5 += b[lo + i + 5]
            r6 += b[lo + i + 6]
            r7 += b[lo + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += b[lo + i]
            i += 1
        return res

    @njit
    def _numpy_sum(b):  # pragma: no cover - compiled
        """``np.sum(b)`` in numpy's pairwise order: blocks of up to 128 summed as above, and
        above that the two halves (the first a multiple of 8) added. Without recursion (a
        cached recursive kernel is not safe in numba): an explicit stack, in the same order."""
        lo_s = np.empty(64, np.int64)
        n_s = np.empty(64, np.int64)
        state = np.empty(64, np.int64)
        left = np.empty(64)
        lo_s[0] = 0
        n_s[0] = len(b)
        state[0] = 0
        top = 1
        ret = 0.0
        returned = False
        while top > 0:
            i = top - 1
            if returned:
                if state[i] == 1:  # the left half is in: the right one next
                    left[i] = ret
                    state[i] = 2
                    h = n_s[i] // 2
                    h -= h % 8
                    lo_s[top] = lo_s[i] + h
                    n_s[top] = n_s[i] - h
                    state[top] = 0
                    top += 1
                    returned = False
                else:
                    ret = left[i] + ret
                    top -= 1
                continue
            if n_s[i] <= 128:
                ret = _numpy_leaf_sum(b, lo_s[i], n_s[i])
                top -= 1
                returned = True
                continue
            state[i] = 1
            h = n_s[i] // 2
            h -= h % 8
            lo_s[top] = lo_s[i]
            n_s[top] = h
            state[top] = 0
            top += 1
        return ret

    @njit
    def column_means(a):  # pragma: no cover - compiled
        """``a.mean(axis=0)`` of a C-contiguous N×D array: numpy sums each column row by row
        (sequentially along axis 0 for D >= 2; one column is contiguous, and pairwise)."""
        n, D = a.shape
        out = np.zeros(D)
        if D == 1:
            out[0] = _numpy_sum(a[:, 0]) / n if n else np.nan
            return out
        for i in range(n):
            for d in range(D):
                out[d] += a[i, d]
        for d in range(D):
            out[d] = out[d] / n if n else np.nan  # numpy's mean of nothing (no error)
        return out

    @njit
    def column_means32(a):  # pragma: no cover - compiled
        """``a.mean(axis=0)`` of a float32 N×D array (D >= 2): numpy's float32 sums along
        axis 0, row by row, divided in float32."""
        n, D = a.shape
        out = np.zeros(D, np.float32)
        for i in range(n):
            for d in range(D):
                out[d] += a[i, d]
        for d in range(D):
            out[d] = out[d] / np.float32(n) if n else np.float32(np.nan)
        return out

    @njit
    def sor_keep_low(cent, refs, max_h, k, std_ratio, enabled):  # pragma: no cover - compiled
        """The voxels a candidate's face fit keeps: those at most ``max_h`` (float32) above
        their reference, less the statistical outliers among them (``outliers.
        statistical_outlier_mask``: k-NN mean distances, numpy's mean and std)."""
        n = cent.shape[0]
        keep = np.zeros(n, np.bool_)
        idx = np.empty(n, np.int64)
        m = 0
        for v in range(n):
            if cent[v, 2] - refs[v] <= max_h:
                idx[m] = v
                m += 1
        if m == 0:
            return keep
        if not enabled or m <= k + 1:
            for t in range(m):
                keep[idx[t]] = True
            return keep
        pts = np.empty((m, 3))
        for t in range(m):
            for a in range(3):
                pts[t, a] = cent[idx[t], a]
        mean_d = knn_mean_distances(pts, k)
        mu = _numpy_sum(mean_d) / m
        sq = np.empty(m)
        for t in range(m):
            d = mean_d[t] - mu
            sq[t] = d * d
        lim = mu + std_ratio * np.sqrt(_numpy_sum(sq) / m)
        for t in range(m):
            keep[idx[t]] = mean_d[t] <= lim
        return keep

    @njit
    def face_voxels(
        centroid, reference, voxels, max_h, k, std_ratio, enabled, vp_a, vp_b
    ):  # pragma: no cover - compiled
        """A candidate's voxels (centroids, references) and those its face fit keeps
        (``sor_keep_low``): their indices, centroids and horizontal range from the viewpoint
        (float32, as numpy computes it)."""
        n = len(voxels)
        cent = np.empty((n, 3), np.float32)
        refs = np.empty(n, np.float32)
        for m in range(n):
            v = voxels[m]
            cent[m, 0] = centroid[v, 0]
            cent[m, 1] = centroid[v, 1]
            cent[m, 2] = centroid[v, 2]
            refs[m] = reference[v]
        keep = sor_keep_low(cent, refs, max_h, k, std_ratio, enabled)
        nk = 0
        for m in range(n):
            nk += keep[m]
        idx = np.empty(nk, np.int64)
        face = np.empty((nk, 3), np.float32)
        rng = np.empty(nk, np.float32)
        j = 0
        for m in range(n):
            if keep[m]:
                idx[j] = m
                face[j, 0] = cent[m, 0]
                face[j, 1] = cent[m, 1]
                face[j, 2] = cent[m, 2]
                da = cent[m, 0] - vp_a
                db = cent[m, 1] - vp_b
                rng[j] = np.sqrt(da * da + db * db)
                j += 1
        return cent, refs, idx, face, rng

    @njit
    def face_voxels_each(
        centroid, reference, voxels, bounds, max_h, k, std_ratio, enabled, vp_a, vp_b
    ):  # pragma: no cover - compiled
        """``face_voxels`` of each candidate (its voxels ``voxels[bounds[c]:bounds[c + 1]]``)
        in one call: the outputs concatenated, with the bounds of each candidate's kept
        voxels (its centroids, references and bounds as the input's)."""
        V = len(voxels)
        C = len(bounds) - 1
        cent = np.empty((V, 3), np.float32)
        refs = np.empty(V, np.float32)
        idx = np.empty(V, np.int64)
        face = np.empty((V, 3), np.float32)
        rng = np.empty(V, np.float32)
        kb = np.zeros(C + 1, np.int64)
        for c in range(C):
            lo, hi = bounds[c], bounds[c + 1]
            ce, re, ix, fa, rg = face_voxels(
                centroid, reference, voxels[lo:hi], max_h, k, std_ratio, enabled, vp_a, vp_b
            )
            cent[lo:hi] = ce
            refs[lo:hi] = re
            m = kb[c]
            nk = len(ix)
            idx[m : m + nk] = ix
            face[m : m + nk] = fa
            rng[m : m + nk] = rg
            kb[c + 1] = m + nk
        return cent, refs, idx[: kb[C]], face[: kb[C]], rng[: kb[C]], kb

    @njit
    def _keep_smallest(best2, k, d2):  # pragma: no cover - compiled
        """Insert ``d2`` into the ascending k smallest ``best2`` (it is below the last)."""
        t = k - 1
        while t > 0 and best2[t - 1] > d2:
            best2[t] = best2[t - 1]
            t -= 1
        best2[t] = d2

    @njit_inline
    def _scan_side(P, Q, m, step, best2, k):  # pragma: no cover - compiled
        """From point m of the sweep outwards by ``step`` (+1 up, -1 down), until the gap along
        the sweep direction ``Q`` alone exceeds the k-th squared distance in ``best2`` (with a
        relative slack far above the rounding of Q: see ``knn_mean_distances``)."""
        slack = 1.0 + 1e-9  # stop only clearly past the k-th: rounding cannot drop a point
        x, y, z, q = P[m, 0], P[m, 1], P[m, 2], Q[m]
        end = P.shape[0] if step > 0 else -1
        j = m + step
        kth = best2[k - 1]
        while j != end:
            g = Q[j] - q
            if g * g > kth * slack:
                break
            dx = P[j, 0] - x
            dy = P[j, 1] - y
            dz = P[j, 2] - z
            d2 = dx * dx + dy * dy + dz * dz
            if k <= 16:
                # Branch-free: d2 passed down the ascending k by min/max (the same k
                # smallest, in order; one above the k-th falls off the end). Whether a
                # candidate gets in is a coin toss the branch predictor loses.
                for t in range(k):
                    lo = min(best2[t], d2)
                    d2 = max(best2[t], d2)
                    best2[t] = lo
            elif d2 < kth:
                _keep_smallest(best2, k, d2)
            kth = best2[k - 1]
            j += step

    @njit
    def _sweep_direction(pts, k, ndir):  # pragma: no cover - compiled
        """The unit direction (in the plane of the two largest extents, as axis indices A, B
        and weights ua, ub) of the ``knn_mean_distances`` sweep: of ``ndir`` directions, the
        one whose projections put the fewest pairs within a neighbour radius of each other
        (a histogram of bins as wide as the k-NN radius of points spread evenly over the
        box, pairs counted in adjacent bins). A face seen at 45° to both axes sweeps along
        its diagonal, not across a strip as wide as its extent along the other axis."""
        n = pts.shape[0]
        lo = np.empty(3)
        hi = np.empty(3)
        for a in range(3):
            lo[a] = pts[:, a].min()
            hi[a] = pts[:, a].max()
        ext = hi - lo
        A = 0
        for a in range(1, 3):
            if ext[a] > ext[A]:
                A = a
        B = 1 if A == 0 else 0
        for a in range(3):
            if a != A and ext[a] > ext[B]:
                B = a
        span = ext[A] + ext[B]
        w = np.sqrt(k * ext[A] * ext[B] / (np.pi * n))
        w = max(w, span / (4 * n), 1e-9)  # at most 4n + 2 bins (a line has no area)
        nb = int(span / w) + 2
        cnt = np.zeros(nb, np.int64)
        best_cost = np.inf
        ua = 1.0
        ub = 0.0
        for t in range(ndir):
            th = np.pi * t / ndir
            ca = np.cos(th)
            sb = np.sin(th)
            base = min(ca * lo[A], ca * hi[A]) + min(sb * lo[B], sb * hi[B])
            cnt[:] = 0
            for i in range(n):
                q = ca * pts[i, A] + sb * pts[i, B]
                cnt[min(max(int((q - base) / w), 0), nb - 1)] += 1
            cost = 0
            for b in range(nb):
                c3 = cnt[b] + (cnt[b - 1] if b > 0 else 0) + (cnt[b + 1] if b + 1 < nb else 0)
                cost += cnt[b] * c3
            if cost < best_cost:
                best_cost = cost
                ua = ca
                ub = sb
        return A, B, ua, ub

    @njit
    def knn_mean_distances(pts, k):  # pragma: no cover - compiled
        """Mean distance of each point to its ``k`` nearest others (exact, as a k-d tree).

        A sweep along a direction in the plane of the two largest extents
        (``_sweep_direction``: 0.83x the sweep along the largest axis on the bench's
        clusters): from each point upwards, then downwards, until the gap along that
        direction alone exceeds the k-th distance found. Squared distances are kept (the
        same k nearest) and rooted once; one side at a time keeps the branches predictable
        (1.5x the alternating sweep), and up to k = 16 a candidate joins the k nearest
        without a branch (``_scan_side``; 1.6x). The projections are put in order by
        ``stable_order`` (numpy's stable argsort when it gives up): any order of equal
        projections gives the same distances.

        A projection off the axes is rounded: a gap along it may exceed the points' true
        distance by a few ulps of their coordinates (c, the largest magnitude), at most
        ~3e-15 c. The sweep's relative slack (1e-9 of the squared k-th distance) covers that
        unless the k-th distance is below ~6e-6 c; a point whose k-th distance is below
        1e-5 c gets its k nearest by a scan over all points instead (never, on voxels)."""
        n = pts.shape[0]
        A, B, ua, ub = _sweep_direction(pts, k, 4)
        tiny = 0.0  # squared k-th distance below which the sweep's slack may not hold
        if not (ua == 1.0 and ub == 0.0):
            c = 0.0
            for i in range(n):
                c = max(c, abs(pts[i, A]), abs(pts[i, B]))
            tiny = 1e-10 * c * c
        Q0 = np.empty(n)
        for i in range(n):
            Q0[i] = ua * pts[i, A] + ub * pts[i, B]
        done, order = stable_order(Q0)
        if not done:
            order = np.argsort(Q0, kind="mergesort")
        P = np.empty((n, 3))
        Q = np.empty(n)
        for m in range(n):
            o = order[m]
            for a in range(3):
                P[m, a] = pts[o, a]
            Q[m] = Q0[o]
        out = np.empty(n)
        best2 = np.empty(k)
        best = np.empty(k)
        for m in range(n):
            for t in range(k):
                best2[t] = np.inf
            _scan_side(P, Q, m, 1, best2, k)
            _scan_side(P, Q, m, -1, best2, k)
            if best2[k - 1] < tiny:
                _scan_all(P, m, best2, k)
            for t in range(k):
                best[t] = np.sqrt(best2[t])
            out[order[m]] = _pairwise_mean(best, k)
        return out

    @njit
    def _scan_all(P, m, best2, k):  # pragma: no cover - compiled
        """``best2``: the k smallest squared distances from point m to the others of ``P``,
        ascending (the same values whatever the order the points are offered in)."""
        for t in range(k):
            best2[t] = np.inf
        x, y, z = P[m, 0], P[m, 1], P[m, 2]
        for j in range(P.shape[0]):
            if j == m:
                continue
            dx = P[j, 0] - x
            dy = P[j, 1] - y
            dz = P[j, 2] - z
            d2 = dx * dx + dy * dy + dz * dz
            if d2 < best2[k - 1]:
                _keep_smallest(best2, k, d2)

    @njit
    def widest_opening(S, B, r0s, r1s, cell):  # pragma: no cover - compiled
        """``detector._widest_opening`` on the solid ``S`` and through ``B`` grids, bands of
        rows [r0s[i], r1s[i]) (same row order of summation as numpy's ``sum(axis=0)``)."""
        nr, nc = S.shape
        col_open = np.zeros(nc, np.bool_)
        col_solid = np.zeros(nc, np.bool_)
        for i in range(len(r0s)):
            a, b = r0s[i], min(r1s[i], nr)
            for c in range(nc):
                s, t = _band_sums(S, B, a, b, c)
                if t > s and t > 0.25:
                    col_open[c] = True
                if s > t and s > 0.25:
                    col_solid[c] = True
        first = -1
        last = -1
        any_open = False
        for c in range(nc):
            if col_solid[c]:
                if first < 0:
                    first = c
                last = c
            any_open = any_open or col_open[c]
        if first < 0 or not any_open:
            return 0.0
        best = -1
        c = 0
        while c < nc:
            if col_open[c]:
                start = c
                while c < nc and col_open[c]:
                    c += 1
                if start > first and c <= last and c - start > best:
                    best = c - start
            else:
                c += 1
        return float(best) * cell if best >= 0 else 0.0

    @njit
    def rail_run(S, T, B, r0, r1, k0, k1, best_w, cell):  # pragma: no cover - compiled
        """``template.rail_gap`` on one rail, rows [r0, r1) and columns [k0, k1) of the solid
        ``S``, through ``T`` and behind-weight ``B`` grids (numpy's row order of summation):
        the widest open run wider than ``best_w`` with measured returns seen through over a
        third of it and no solid column between it and an end of the span, as (width, side,
        column where the face ends, relative to k0); (-1, 0, 0) if none."""
        n = k1 - k0
        solid = np.empty(n, np.bool_)
        open_ = np.empty(n, np.bool_)
        seen = np.empty(n, np.bool_)
        for j in range(n):
            s = 0.0
            t = 0.0
            b = 0.0
            for r in range(r0, r1):
                s += S[r, k0 + j]
                t += T[r, k0 + j]
                b += B[r, k0 + j]
            solid[j] = s > t and s > 0.25
            open_[j] = not solid[j] and t > 0.25
            seen[j] = b > s and b > 0.25
        # solid columns at or after each column, and before it
        first_solid = n
        last_solid = -1
        for j in range(n):
            if solid[j]:
                if first_solid == n:
                    first_solid = j
                last_solid = j
        out_w = -1.0
        side = 0
        at = 0
        j = 0
        while j < n:
            if not open_[j]:
                j += 1
                continue
            a = j
            while j < n and open_[j]:
                j += 1
            b = j
            width = (b - a) * cell
            if width <= best_w or width <= out_w:
                continue
            cnt = 0
            for q in range(a, b):
                cnt += seen[q]
            if 3 * cnt < b - a:
                continue
            if last_solid < b:  # nothing solid from b on: the face ends at column a
                out_w, side, at = width, 1, a
            elif first_solid >= a:
                out_w, side, at = width, -1, b
        return out_w, side, at

    @njit
    def _overlap_into(out, edges, a, b):  # pragma: no cover - compiled
        """``catalogue.cell_overlap(edges, a, b)`` into ``out``."""
        for i in range(len(edges) - 1):
            out[i] = max(min(edges[i + 1], b) - max(edges[i], a), 0.0) / (edges[i + 1] - edges[i])

    @njit
    def _rect_coverage(rects, s_edges, h_edges, take_max):  # pragma: no cover - compiled
        """Each cell's share covered by the rectangles (s0, s1, h0, h1) in ``rects``, summed
        over them in order (numpy's ``+=`` of their outer products) or, with ``take_max``,
        the largest (``np.maximum``)."""
        ncol = len(s_edges) - 1
        nrow = len(h_edges) - 1
        fs = np.empty(ncol)
        fh = np.empty(nrow)
        out = np.zeros((nrow, ncol))
        for q in range(rects.shape[0]):
            _overlap_into(fs, s_edges, rects[q, 0], rects[q, 1])
            _overlap_into(fh, h_edges, rects[q, 2], rects[q, 3])
            for r in range(nrow):
                for c in range(ncol):
                    v = fh[r] * fs[c]
                    out[r, c] = max(out[r, c], v) if take_max else out[r, c] + v
        return out

    @njit
    def template_maps_of(
        solids, bands, width, height, cell, nrow, ncol, ignore_below
    ):  # pragma: no cover - compiled
        """``template.template_maps`` of a template whose solid rectangles (s0, s1, h0, h1)
        are the rows of ``solids``, with the view's smear ``bands`` (rows likewise; none: no
        smear): the rounded map T and the weights w, as numpy computes them."""
        s_edges = np.empty(ncol + 1)
        for i in range(ncol + 1):
            s_edges[i] = -width / 2 + cell * i
        h_edges = np.empty(nrow + 1)
        for i in range(nrow + 1):
            h_edges[i] = cell * i
        R = _rect_coverage(solids, s_edges, h_edges, False)  # the raster: shares summed
        M = _rect_coverage(bands, s_edges, h_edges, True)  # the smear: the largest share
        T = np.empty((nrow, ncol))
        w = np.empty((nrow, ncol))
        for r in range(nrow):
            hc = 0.5 * (h_edges[r] + h_edges[r + 1])
            for c in range(ncol):
                sc = 0.5 * (s_edges[c] + s_edges[c + 1])
                t = min(max(R[r, c], 0.0), 1.0)
                care = hc >= ignore_below and hc <= height and sc <= width / 2
                sharp = min(t, 1.0 - t) < 0.25
                wv = 1.0 if care and sharp else 0.0
                if bands.shape[0]:
                    wv = wv * (1.0 - (1.0 if M[r, c] > 0.3 else 0.0))
                T[r, c] = np.rint(t)
                w[r, c] = wv
        return T, w

    @njit
    def map_rects(X):  # pragma: no cover - compiled
        """``template._rects_of``: bands of identical rows, each split into runs of equal
        value, zero runs dropped: (r0, r1, c0, c1, value) arrays, row-major."""
        nr, nc = X.shape
        r0 = np.empty(nr * nc, np.int64)
        r1 = np.empty(nr * nc, np.int64)
        c0 = np.empty(nr * nc, np.int64)
        c1 = np.empty(nr * nc, np.int64)
        val = np.empty(nr * nc)
        m = 0
        a = 0
        while a < nr:
            b = a + 1
            while b < nr:
                same = True
                for c in range(nc):
                    if X[b, c] != X[a, c]:
                        same = False
                        break
                if not same:
                    break
                b += 1
            c = 0
            while c < nc:
                e = c + 1
                while e < nc and X[a, e] == X[a, c]:
                    e += 1
                if X[a, c] != 0:
                    r0[m], r1[m], c0[m], c1[m], val[m] = a, b, c, e, X[a, c]
                    m += 1
                c = e
            a = b
        return r0[:m], r1[:m], c0[:m], c1[:m], val[:m]

    @njit
    def widest_band_gap(s, h, lo, hi):  # pragma: no cover - compiled
        """``detector._widest_pocket_gap``: widest step between sorted ``s`` of the samples
        with ``lo <= h <= hi`` (inf with fewer than two), without the sort: the m values in
        m equal buckets over their range, the widest step is between a bucket's greatest
        and the next filled one's least (the same two values a sort puts side by side, and
        the same subtraction). A step within one bucket is at most its width, (max - min) /
        m, less than the widest, which is at least (max - min) / (m - 1)."""
        m = 0
        for i in range(len(h)):
            if h[i] >= lo and h[i] <= hi:
                m += 1
        if m < 2:
            return np.inf
        v = np.empty(m, s.dtype)
        j = 0
        for i in range(len(h)):
            if h[i] >= lo and h[i] <= hi:
                v[j] = s[i]
                j += 1
        v_lo = v[0]
        v_hi = v[0]
        for i in range(m):
            v_lo = min(v_lo, v[i])
            v_hi = max(v_hi, v[i])
        if not v_hi > v_lo:
            return 0.0  # all equal: every step is zero
        scale = np.float64(m) / (np.float64(v_hi) - np.float64(v_lo))
        b_lo = np.full(m, v_hi)
        b_hi = np.full(m, v_lo)
        filled = np.zeros(m, np.bool_)
        for i in range(m):
            x = v[i]
            b = min(int((np.float64(x) - np.float64(v_lo)) * scale), m - 1)
            b_lo[b] = min(b_lo[b], x)
            b_hi[b] = max(b_hi[b], x)
            filled[b] = True
        best = v[0] - v[0]  # zero, in the values' type
        prev = b_hi[0]  # bucket 0 holds the least value
        for b in range(1, m):
            if filled[b]:
                d = b_lo[b] - prev
                if d > best:
                    best = d
                prev = b_hi[b]
        return float(best)

    @njit
    def face_voxel_span(s_vox, z, ref, lo, hi):  # pragma: no cover - compiled
        """A face's voxels along it: least, greatest and median lateral coordinate, and the
        widest gap between them in the pocket band (``widest_band_gap`` of the heights
        ``z - ref``, float32 as numpy computes them)."""
        s_min = s_vox.min()
        s_max = s_vox.max()
        s_mid = _median_scratch(s_vox.copy())
        h = np.empty(len(z), np.float32)
        for i in range(len(z)):
            h[i] = z[i] - ref
        return s_min, s_max, s_mid, widest_band_gap(s_vox, h, lo, hi)

    @njit
    def _rows_dot(d, v):  # pragma: no cover - compiled
        """``d @ v`` (N×K by K) as numpy computes it: BLAS, whose fused multiply-adds a plain
        loop would not repeat; numpy takes one row as a vector dot (as here), more as gemv."""
        if d.shape[0] == 1:
            out = np.empty(1)
            out[0] = np.dot(d[0], v)
            return out
        return np.dot(d, v)

    @njit
    def _ab_of(cent):  # pragma: no cover - compiled
        """The (a, b) columns of voxel centroids as float64 (``cent[:, :2].astype(float)``)."""
        ab = np.empty((cent.shape[0], 2))
        for i in range(cent.shape[0]):
            ab[i, 0] = cent[i, 0]
            ab[i, 1] = cent[i, 1]
        return ab

    @njit
    def plane_span(cent, normal, offset, ref, lo, hi):  # pragma: no cover - compiled
        """A face plane's set-up from its voxel centroids ``cent`` (float32 N×3), as
        ``detector._examine_plane`` computes it in numpy: the centroids' mean (a, b) moved onto
        the plane (the face frame's origin), then ``face_voxel_span`` of the lateral
        coordinates from there (least, greatest, median, widest pocket-band gap)."""
        n = cent.shape[0]
        ab = _ab_of(cent)
        c_ab = column_means(ab)
        k = np.dot(normal, c_ab) + offset
        origin = np.empty(2)
        origin[0] = c_ab[0] - normal[0] * k
        origin[1] = c_ab[1] - normal[1] * k
        for i in range(n):
            ab[i, 0] = ab[i, 0] - origin[0]
            ab[i, 1] = ab[i, 1] - origin[1]
        lat = np.empty(2)
        lat[0] = normal[1]
        lat[1] = -normal[0]
        s_min, s_max, s_mid, gap = face_voxel_span(_rows_dot(ab, lat), cent[:, 2], ref, lo, hi)
        return origin, s_min, s_max, s_mid, gap

    @njit
    def fringe_share(
        cent, lat, normals, offsets, off_max, density, window, voxel, share_max
    ):  # pragma: no cover - compiled
        """``detector._noise_fringe`` after its parallel planes (``normals``, ``offsets``) are
        chosen: the share of the voxels ``cent`` (float32 N×3) in the densest window ``window``
        wide along ``lat``, or -1 where the plane is no fringe of them (none within ``off_max``
        of the voxels' mean, dense enough, or a share of ``share_max`` or more)."""
        n = cent.shape[0]
        ab = _ab_of(cent)
        c = column_means(ab)
        near = False
        for j in range(len(offsets)):
            d = np.dot(normals[j], c) + offsets[j]
            if not abs(d) > off_max:
                near = True
                break
        if not near:
            return -1.0
        s = np.sort(_rows_dot(ab, lat))
        span = s[n - 1] - s[0]
        if n >= density * max(span, window) / voxel:
            return -1.0  # dense: a row of faces, or one seen close
        ends = np.searchsorted(s, s + window, side="right")
        best = 0
        for i in range(n):
            if ends[i] - i > best:
                best = ends[i] - i
        share = float(best) / n
        return share if share < share_max else -1.0

    @njit
    def body_share(cent, rows, offset, T, front, back, half_w):  # pragma: no cover - compiled
        """``PalletDetector._share_on_detected``: the share of the level-frame voxels ``cent``
        (float32 N×3; ``LevelFrame.from_level`` by ``rows`` and ``offset``) inside any of the
        pallet boxes ``detector._in_body`` gives for the poses ``T`` (D×4×4) with the bounds
        ``front``, ``back`` (D,) and ``half_w`` (D,)."""
        n = cent.shape[0]
        if n == 0:
            return 0.0
        q = np.empty((n, 3))
        for i in range(n):
            q[i, 0] = cent[i, 0]
            q[i, 1] = cent[i, 1]
            q[i, 2] = cent[i, 2]
            q[i, 2] -= offset
        pts = np.dot(q, rows)
        on = np.zeros(n, np.bool_)
        d = np.empty((n, 3))
        for k in range(T.shape[0]):
            R = np.ascontiguousarray(T[k, :3, :3])
            for i in range(n):
                for a in range(3):
                    d[i, a] = pts[i, a] - T[k, a, 3]
            p = np.dot(d, R)
            for i in range(n):
                inside = (
                    (p[i, 0] > front)
                    & (p[i, 0] < back[k])
                    & (abs(p[i, 1]) < half_w[k])
                    & (abs(p[i, 2]) < 0.2)
                )
                on[i] = on[i] | inside
        m = 0
        for i in range(n):
            m += on[i]
        return m / n

    @njit
    def inlier_rms(pts, normal, offset, inliers):  # pragma: no cover - compiled
        """``floor._estimate``'s count and rms of the residuals ``(pts @ normal)[inliers] +
        offset`` (numpy's BLAS product and pairwise mean)."""
        r = _rows_dot(pts, normal)
        sq = np.empty(len(r))
        m = 0
        for i in range(len(r)):
            v = r[i] + offset
            sq[m] = v * v
            m += 1 if inliers[i] else 0
        if m == 0:
            return 0, 0.0
        return m, np.sqrt(_numpy_sum(sq[:m]) / m)

    @njit
    def level_axes(normal, forward, viewpoint, offset):  # pragma: no cover - compiled
        """``band.level_frame``'s axes (forward ``e_a``, left ``e_b``, up ``e_h``) from the
        floor ``normal`` and the viewing direction, and the ``viewpoint`` in level
        coordinates (``LevelFrame.to_level``), as numpy computes them: its norms and products
        are BLAS dots, the cross products ``geometry.cross3``'s."""
        up = normal / np.sqrt(np.dot(normal, normal))
        f = forward - up * np.dot(forward, up)
        if np.sqrt(np.dot(f, f)) < 1e-6:  # looking straight down: any horizontal axis
            f = np.array(_cross3(up[0], up[1], up[2], 1.0, 0.0, 0.0))
            if np.sqrt(np.dot(f, f)) < 1e-6:
                f = np.array(_cross3(up[0], up[1], up[2], 0.0, 1.0, 0.0))
        f = f / np.sqrt(np.dot(f, f))
        left = np.array(_cross3(up[0], up[1], up[2], f[0], f[1], f[2]))
        cols = np.empty((3, 3))
        for i in range(3):
            cols[i, 0] = f[i]
            cols[i, 1] = left[i]
            cols[i, 2] = up[i]
        return f, left, up, _point_to_level(viewpoint, cols, offset)

    @njit
    def _point_to_level(p, cols, offset):  # pragma: no cover - compiled
        """``LevelFrame.to_level`` of one float64 point ``p`` (3,): numpy's BLAS product of
        a 1×3 by the axes as columns ``cols``, then the height ``offset``."""
        q = np.empty((1, 3))
        for d in range(3):
            q[0, d] = p[d]
        c = np.dot(q, cols)[0]
        c[2] += offset
        return c

    @njit
    def point_from_level(q, rows, offset):  # pragma: no cover - compiled
        """``LevelFrame.from_level`` of one level point ``q`` (3,): its height less ``offset``,
        times ``rows`` (numpy's BLAS product of a 1×3 by a 3×3), as three floats."""
        p = np.empty((1, 3))
        p[0, 0] = q[0]
        p[0, 1] = q[1]
        p[0, 2] = q[2]
        p[0, 2] -= offset
        r = np.dot(p, rows)
        return r[0, 0], r[0, 1], r[0, 2]

    @njit
    def face_point_from_level(n0, n1, o0, o1, reference, s, h, rows, offset):  # pragma: no cover
        """``point_from_level`` of ``template.FaceFrame.point(s, h)`` (a face with normal
        (n0, n1), origin (o0, o1) and ``reference``; its sums in the same order)."""
        q = np.empty(3)
        q[0] = o0 + n1 * s
        q[1] = o1 + -n0 * s
        q[2] = reference + h
        return point_from_level(q, rows, offset)

    @njit
    def voxel_mean_from_level(cent, rows, offset):  # pragma: no cover - compiled
        """``point_from_level`` of the float32 mean of the voxels ``cent`` (numpy's
        ``mean(axis=0)``, ``column_means32``)."""
        m = column_means32(cent)
        q = np.empty(3)
        for d in range(3):
            q[d] = np.float64(m[d])
        return point_from_level(q, rows, offset)

    @njit
    def lateral_of(p, cols, offset, n, origin):  # pragma: no cover - compiled
        """``detector.lf_s``: the input-frame point ``p`` (3,) in level coordinates
        (``LevelFrame.to_level``: numpy's BLAS product by ``cols``, then the height offset),
        and its lateral coordinate on the face with normal ``n`` and ``origin`` (numpy's dot
        of the lateral axis (n1, -n0) with the offset from the origin)."""
        c = _point_to_level(p, cols, offset)
        lat = np.empty(2)
        lat[0] = n[1]
        lat[1] = -n[0]
        r = np.empty(2)
        r[0] = c[0] - origin[0]
        r[1] = c[1] - origin[1]
        return np.dot(lat, r)

    @njit_inline
    def _cross3(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
        """``geometry.cross3`` of two 3-vectors given as floats (its products and order)."""
        return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0

    @njit
    def pose_axes(n, origin, reference, s_c, half_h, rows, offset, pocket_centers, forward):
        """``PalletDetector._pose``'s pose from the final face (level normal ``n``, ``origin``,
        ``reference``) at lateral ``s_c``: T (4×4, pallet axes and the face centre ``half_h``
        above the reference), the pockets' centres (``pocket_centers``: (s, h) in the face),
        and the two arguments of the yaw's arctan2 (``geometry.yaw_deg_of`` about the floor
        normal from ``forward``: numpy's arctan2 is not libm's, so the caller takes it). Level
        directions to the input frame as numpy's products by ``rows`` (BLAS)."""
        x_l = np.array([-n[0], -n[1], 0.0])
        z_l = np.array([0.0, 0.0, 1.0])
        y0, y1, y2 = _cross3(z_l[0], z_l[1], z_l[2], x_l[0], x_l[1], x_l[2])
        y_l = np.array([y0, y1, y2])
        s = s_c
        c_l = np.array([origin[0] + n[1] * s, origin[1] + -n[0] * s, reference + half_h])
        x = np.dot(x_l, rows)
        y = np.dot(y_l, rows)
        z = np.dot(z_l, rows)
        c0, c1, c2 = point_from_level(c_l, rows, offset)
        c = np.array([c0, c1, c2])
        T = np.eye(4)
        for k in range(3):
            T[k, 0] = x[k]
            T[k, 1] = y[k]
            T[k, 2] = z[k]
            T[k, 3] = c[k]
        P = pocket_centers.shape[0]
        pockets = np.empty((P, 3))
        for j in range(P):
            dh = pocket_centers[j, 1] - half_h
            for k in range(3):
                pockets[j, k] = c[k] + y[k] * pocket_centers[j, 0] + z[k] * dh
        # signed_angle_about(forward, x, z): both projected onto the floor, about its normal.
        nz = np.sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
        ax = z / (nz if nz > 0 else 1.0)
        a = forward - ax * np.dot(forward, ax)
        b = x - ax * np.dot(x, ax)
        r0, r1, r2 = _cross3(a[0], a[1], a[2], b[0], b[1], b[2])
        return T, pockets, np.dot(ax, np.array([r0, r1, r2])), np.dot(a, b)

    @njit
    def pose_measure(
        level,
        s,
        h,
        dist,
        missing,
        vp,
        fn,
        foff,
        origin,
        ref,
        refit_cols,
        s_center,
        t_solid,
        h_lo,
        h_top,
        iters,
        min_sigma,
        missing_weight,
        lateral,
        lat_cols,
        lat_h0,
        lat_h1,
        search_m,
        shifts,
        fine_bin,
        share_cols,
        share_top,
        share_band_hi,
        share_pockets,
        share_band,
        half_width,
        edge_win,
        edge_nbin,
        edge_h0,
        edge_h1,
        half_h,
        rows,
        offset,
        pocket_centers,
        forward,
    ):  # pragma: no cover - compiled
        """``PalletDetector._pose``'s compiled steps in one call, as it calls them:
        ``refit_columns``, the samples against the refitted face (``ray_crossings``), their
        weights in the tighter solid band (``classify_weights``), the lateral offset
        (``lateral_offset``; none unless ``lateral``), the final pose's shares
        (``face_shares``), both outer edges (``outer_edge``) and the pose (``pose_axes``).
        The caller judges them in its order. Returns (ok, normal, offset, origin, sigma,
        samples, lateral offset, profile rms, profile samples, the four share counts, left
        and right edge (NaN: none), T, pockets, yaw sine and cosine terms); not ok: the
        refit found too few samples (the rest unset)."""
        ok, n, off, org, sigma, count = refit_columns(
            level, s, h, dist, vp, fn, foff, origin, ref, refit_cols, s_center, t_solid,
            h_lo, h_top, iters, min_sigma,
        )  # fmt: skip
        nan = np.nan
        if not ok:
            return (
                False, n, off, org, sigma, count, 0.0, nan, 0, 0, 0, 0, 0, nan, nan,
                np.zeros((4, 4)), np.zeros((0, 3)), 0.0, 0.0,
            )  # fmt: skip
        lat = np.empty(2)
        lat[0] = n[1]
        lat[1] = -n[0]
        s2, h2, d2 = ray_crossings(level, vp, n, off, org, lat, ref)
        t_fine = min(t_solid, max(0.004, 3.0 * sigma))
        solid, through = classify_weights(d2, missing, t_fine / 3.0, missing_weight)
        ds = 0.0
        prof_rms = nan
        n_prof = 0
        if lateral:
            if lat_cols.shape[0] >= 2:
                ds, prof_rms, n_prof = lateral_offset(
                    s2, h2, solid, through, s_center, lat_cols, lat_h0, lat_h1, search_m,
                    shifts, fine_bin,
                )  # fmt: skip
        s_c = s_center + ds
        n_col, n_on, n_pk, n_behind = face_shares(
            s2, h2, d2, missing, s_c, share_cols, share_top, share_band_hi, share_pockets,
            share_band,
        )  # fmt: skip
        left = outer_edge(
            s2, h2, solid, through, (s_c + -half_width) - edge_win, edge_nbin, edge_h0,
            edge_h1, fine_bin, True,
        )  # fmt: skip
        right = outer_edge(
            s2, h2, solid, through, (s_c + half_width) - edge_win, edge_nbin, edge_h0,
            edge_h1, fine_bin, False,
        )  # fmt: skip
        T, pockets, yaw_y, yaw_x = pose_axes(
            n, org, ref, s_c, half_h, rows, offset, pocket_centers, forward
        )
        return (
            True, n, off, org, sigma, count, ds, prof_rms, n_prof, n_col, n_on, n_pk,
            n_behind, left, right, T, pockets, yaw_y, yaw_x,
        )  # fmt: skip

    @njit
    def cluster_verdicts(
        order, bounds, extents, centroid, min_voxels, max_voxels, min_extent
    ):  # pragma: no cover - compiled
        """``clustering.cluster_voxels``' gates on the groups ``cluster_cells`` gave, for those
        of ``min_voxels`` or more: their labels, verdicts (0 kept, 1 more than ``max_voxels``,
        2 narrower than ``min_extent``) and, for the rejected, their voxels' float32 mean
        (numpy's ``mean(axis=0)``)."""
        G = len(bounds) - 1
        m = 0
        for k in range(G):
            if bounds[k + 1] - bounds[k] >= min_voxels:
                m += 1
        ks = np.empty(m, np.int64)
        verdict = np.zeros(m, np.int8)
        centres = np.zeros((m, 3), np.float32)
        j = 0
        for k in range(G):
            n = bounds[k + 1] - bounds[k]
            if n < min_voxels:
                continue
            ks[j] = k
            if n > max_voxels:
                verdict[j] = 1
            elif np.float64(extents[k]) < min_extent:
                verdict[j] = 2
            if verdict[j]:
                c = np.zeros(3, np.float32)
                for i in range(bounds[k], bounds[k + 1]):
                    v = order[i]
                    for d in range(3):
                        c[d] += centroid[v, d]
                for d in range(3):
                    centres[j, d] = c[d] / np.float32(n)
            j += 1
        return ks, verdict, centres

    @njit
    def plane_members(cent, refs, idx_keep, inliers):  # pragma: no cover - compiled
        """A face plane's voxels among its cluster's: their indices ``idx_keep[inliers]``,
        centroids ``cent[...]`` and references' median (``median_at``)."""
        n = len(inliers)
        members = np.empty(n, np.int64)
        pc = np.empty((n, cent.shape[1]), cent.dtype)
        for i in range(n):
            v = idx_keep[inliers[i]]
            members[i] = v
            for d in range(cent.shape[1]):
                pc[i, d] = cent[v, d]
        return members, pc, _median_scratch(refs[members])

    @njit
    def plane_sets(
        cent, refs, cb, idx, kb, normals, offsets, flat, fb, n_planes, lo, hi
    ):  # pragma: no cover - compiled
        """``plane_members`` and ``plane_span`` of every face plane of every candidate in one
        call: candidate c's voxels ``cent[cb[c]:cb[c + 1]]`` (references ``refs[...]``) and
        kept indices ``idx[kb[c]:kb[c + 1]]``; its ``n_planes[c]`` planes in order, plane q's
        inliers ``flat[fb[q]:fb[q + 1]]``. Returns the members' centroids concatenated (as the
        inliers), each plane's reference median (float64 of its value) and span (origin a,
        b, least, greatest and median lateral coordinate, widest pocket-band gap; NaN for a
        plane without inliers)."""
        P = len(normals)
        pc_all = np.empty((fb[P], cent.shape[1]), cent.dtype)
        ref_out = np.full(P, np.nan)
        spans = np.full((P, 6), np.nan)
        q = 0
        for c in range(len(n_planes)):
            ce = cent[cb[c] : cb[c + 1]]
            re = refs[cb[c] : cb[c + 1]]
            ik = idx[kb[c] : kb[c + 1]]
            for _ in range(n_planes[c]):
                inl = flat[fb[q] : fb[q + 1]]
                if len(inl) > 0:
                    _, pc, ref = plane_members(ce, re, ik, inl)
                    pc_all[fb[q] : fb[q + 1]] = pc
                    ref_out[q] = ref
                    origin, s_min, s_max, s_mid, gap = plane_span(
                        pc, normals[q], offsets[q], np.float32(ref), lo, hi
                    )
                    spans[q, 0] = origin[0]
                    spans[q, 1] = origin[1]
                    spans[q, 2] = s_min
                    spans[q, 3] = s_max
                    spans[q, 4] = s_mid
                    spans[q, 5] = gap
                q += 1
        return pc_all, ref_out, spans

    @njit
    def lattice_pixels(depth, r0, step):  # pragma: no cover - compiled
        """Rows and columns of the valid pixels of the lattice ``depth[r0::step, ::step]``,
        in ``np.nonzero``'s (row-major) order."""
        H, W = depth.shape
        cap = ((H - r0 + step - 1) // step) * ((W + step - 1) // step)
        rr = np.empty(cap, np.int64)
        cc = np.empty(cap, np.int64)
        n = 0
        for r in range(r0, H, step):
            for c in range(0, W, step):
                if depth[r, c] > 0 and depth[r, c] < np.inf:
                    rr[n] = r
                    cc[n] = c
                    n += 1
        return rr[:n], cc[:n]

    @njit
    def pixel_points(depth, rx, ry, rr, cc):  # pragma: no cover - compiled
        """``PreparedFrame.points_at(rr, cc)`` (float32 products) as float64; slopes as
        ``band_select`` takes them."""
        sx = 1 if rx.shape[0] > 1 else 0
        sy = 1 if ry.shape[1] > 1 else 0
        out = np.empty((len(rr), 3))
        for i in range(len(rr)):
            r = rr[i]
            c = cc[i]
            z = depth[r, c]
            out[i, 0] = rx[r * sx, c] * z
            out[i, 1] = ry[r, c * sy] * z
            out[i, 2] = z
        return out

    @njit
    def floor_ranges(pts, vp, inlier_m, quad):  # pragma: no cover - compiled
        """``floor._range_and_threshold``: each point's range and inlier distance."""
        N = pts.shape[0]
        rng = np.empty(N)
        thr = np.empty(N)
        for i in range(N):
            d0 = pts[i, 0] - vp[0]
            d1 = pts[i, 1] - vp[1]
            d2 = pts[i, 2] - vp[2]
            rng[i] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            thr[i] = inlier_m + quad * (rng[i] * rng[i])
        return rng, thr

    @njit_exact_vec
    def stable_order(x):  # pragma: no cover - compiled
        """``np.argsort(x, kind="stable")`` of finite values spread over an interval (the
        floor samples' ranges): a counting sort into four buckets a value (a monotone key;
        index order within a bucket; fewer moves than one bucket a value: 26 against 34 us
        for 3000 ranges), then one insertion pass, as values are out of order only within
        their bucket (equal values keep their index order). Returns (done, order); not done
        (a value not finite, all equal, or so many in a few buckets that the pass would take
        more than 32 moves a value) the caller sorts with numpy."""
        n = len(x)
        order = np.empty(n, np.int64)
        if n < 2:
            for i in range(n):
                order[i] = i
            return True, order
        lo = x[0]
        hi = x[0]
        nonfinite = 0.0  # NaN once any value is NaN or infinite
        for i in range(n):
            v = x[i]
            nonfinite += v * 0.0
            lo = min(lo, v)
            hi = max(hi, v)
        if nonfinite != 0.0 or not hi > lo:
            return False, order
        nb = 4 * n
        scale = (nb - 1) / (hi - lo)
        key = np.empty(n, np.int32)
        start = np.zeros(nb + 1, np.int32)
        for i in range(n):
            k = min(np.int32((x[i] - lo) * scale), nb - 1)
            key[i] = k
            start[k + 1] += 1
        for k in range(nb):
            start[k + 1] += start[k]
        xs = np.empty(n)
        for i in range(n):
            k = key[i]
            j = start[k]
            order[j] = i
            xs[j] = x[i]
            start[k] = j + 1
        moves = 0
        for j in range(1, n):
            v = xs[j]
            if xs[j - 1] <= v:
                continue
            t = order[j]
            m = j - 1
            while m >= 0 and xs[m] > v:
                xs[m + 1] = xs[m]
                order[m + 1] = order[m]
                m -= 1
            moves += j - 1 - m
            if moves > 32 * n:
                return False, order
            xs[m + 1] = v
            order[m + 1] = t
        return True, order

    @njit
    def floor_samples(depth, rx, ry, rr, cc, pick, vp, inlier_m, quad):  # pragma: no cover
        """``floor._sample_floor_points`` after its draw and ``floor._ranged`` in one call:
        the pixels ``rr[pick]``, ``cc[pick]`` (all of them for an empty ``pick``) as points
        (``pixel_points``), their ranges and thresholds (``floor_ranges``), and those in
        range order (``stable_order``, or numba's merge sort, stable as numpy's, where it
        gives up; ``floor_by_range``)."""
        if len(pick):
            rr = rr[pick]
            cc = cc[pick]
        pts = pixel_points(depth, rx, ry, rr, cc)
        rng_pts, thresh = floor_ranges(pts, vp, inlier_m, quad)
        done, order = stable_order(rng_pts)
        if not done:
            order = np.argsort(rng_pts, kind="mergesort")
        pts_r, rng_r, thr_r = floor_by_range(pts, rng_pts, thresh, order)
        return pts, rng_pts, thresh, order, pts_r, rng_r, thr_r

    @njit
    def floor_samples_image(
        depth, rx, ry, r0, step, sample_points, words, vp, inlier_m, quad, min_samples
    ):  # pragma: no cover - compiled
        """``floor._sampled_and_ranged`` of a depth image in one call, drawing from PCG64's
        ``words`` (moved on) as it draws from its Generator: the lattice's valid pixels, the
        sample of them, and ``floor_samples`` when there are at least ``min_samples``.
        Returns (the sample count, then ``floor_samples``' values; empty below that)."""
        rr, cc = lattice_pixels(depth, r0, step)
        pick = np.empty(0, np.int64)
        if len(rr) > sample_points:
            pick = pcg_choice(words, len(rr), sample_points)
        n_pts = len(pick) if len(pick) else len(rr)
        if n_pts < min_samples:
            rr = rr[:0]
            cc = cc[:0]
            pick = pick[:0]
        pts, rng_pts, thresh, order, pts_r, rng_r, thr_r = floor_samples(
            depth, rx, ry, rr, cc, pick, vp, inlier_m, quad
        )
        return n_pts, pts, rng_pts, thresh, order, pts_r, rng_r, thr_r

    @njit
    def floor_fit_image(
        depth,
        rx,
        ry,
        r0,
        step,
        sample_points,
        iterations,
        words,
        vp,
        inlier_m,
        quad,
        up,
        cos_tilt,
        min_inliers,
        cos_par,
        cos_seed,
        cos_same,
        h_same,
    ):  # pragma: no cover - compiled
        """``floor.estimate_floor``'s fit of a depth image in one call, drawing from PCG64's
        ``words`` (moved on) as the numpy steps draw from its Generator: the samples
        (``floor_samples_image``), the hypotheses' point triples (``floor._fit_floor``), then
        ``floor_fit_samples``. Returns its values; status 3: fewer samples (the last value)
        than ``min_inliers`` or 3."""
        n_pts, pts, _, thresh, order, pts_r, rng_r, thr_r = floor_samples_image(
            depth, rx, ry, r0, step, sample_points, words, vp, inlier_m, quad,
            max(3, min_inliers),
        )  # fmt: skip
        if n_pts < max(3, min_inliers):
            return 3, np.zeros(3), 0.0, np.zeros(0, np.bool_), 0.0, 0.0, 0, 0.0, n_pts, np.zeros(0)
        idx = pcg_integers(words, n_pts, 3 * iterations).reshape((iterations, 3))
        return floor_fit_samples(
            pts, thresh, order, pts_r, rng_r, thr_r, idx, vp, up, cos_tilt, min_inliers,
            cos_par, cos_seed, cos_same, h_same,
        )  # fmt: skip

    @njit
    def floor_fit_samples(
        pts,
        thresh,
        order,
        pts_r,
        rng_r,
        thr_r,
        idx,
        vp,
        up,
        cos_tilt,
        min_inliers,
        cos_par,
        cos_seed,
        cos_same,
        h_same,
    ):  # pragma: no cover - compiled
        """``floor._fit_floor`` after its draws, and ``floor._estimate``'s inlier count and
        rms, in one call: the samples ``pts`` with their thresholds, their range ``order`` and
        the range-sorted copies (``floor_samples``' values), the hypotheses through the point
        triples ``idx`` (``floor_hypotheses``), their offsets (numpy's einsum, in its order of
        the products), ``msac_costs``, ``floor_lowest``, ``floor_seeds`` (the costs in stable
        order), ``floor_refine_pick`` and ``inlier_rms``. Returns (status, normal, offset,
        inlier mask (the samples' order), c0, c2, inliers, rms, best count, the offsets of
        the seeds refined): status 1, no near-horizontal hypothesis; 2, the best one's
        inliers (the best count) fewer than ``min_inliers``."""
        n, a = floor_hypotheses(pts, idx, up, cos_tilt)
        z3 = np.zeros(3)
        no_mask = np.zeros(0, np.bool_)
        none = np.zeros(0)
        if len(n) == 0:
            return 1, z3, 0.0, no_mask, 0.0, 0.0, 0, 0.0, 0, none
        off = np.empty(len(n))
        for k in range(len(n)):
            # -np.einsum("ij,ij->i", n, a): its loop pairs the first and third products
            off[k] = -((n[k, 0] * a[k, 0] + n[k, 2] * a[k, 2]) + n[k, 1] * a[k, 1])
        cost, counts = msac_costs(pts, n, off, thresh)
        best = np.argmin(cost)
        best_count = counts[best]
        if best_count < min_inliers:
            return 2, z3, 0.0, no_mask, 0.0, 0.0, 0, 0.0, best_count, none
        best = floor_lowest(n, off, counts, best, vp, cos_par)
        seeds = floor_seeds(n, off, np.argsort(cost, kind="mergesort"), best, 3, cos_seed, 0.01)
        normal, offset, mask, c0, c2, kept = floor_refine_pick(
            pts_r, rng_r, thr_r, n, off, seeds, up, vp, cos_par, order, cos_same, h_same
        )
        count, rms = inlier_rms(pts, normal, offset, mask)
        return 0, normal, offset, mask, c0, c2, count, rms, best_count, off[kept]

    @njit
    def floor_by_range(pts, rng, thr, order):  # pragma: no cover - compiled
        """``floor._by_range``: points, ranges and inlier distances in ``order``."""
        N = pts.shape[0]
        p = np.empty((N, 3))
        r = np.empty(N)
        t = np.empty(N)
        for k in range(N):
            i = order[k]
            p[k, 0] = pts[i, 0]
            p[k, 1] = pts[i, 1]
            p[k, 2] = pts[i, 2]
            r[k] = rng[i]
            t[k] = thr[i]
        return p, r, t

    @njit
    def median(x):  # pragma: no cover - compiled
        """``np.median`` of a 1-D array without numpy's per-call overhead (same value)."""
        return _median_scratch(x.copy())

    @njit
    def median_at(x, idx):  # pragma: no cover - compiled
        """``np.median(x[idx])``."""
        return _median_scratch(x[idx])

    @njit
    def voxel_keys(q, voxel):  # pragma: no cover - compiled
        """Integer key of each point's ``voxel`` m cell (``band.voxelize``'s, float32 floor)."""
        N = q.shape[0]
        ijk = np.empty((N, 3), np.int64)
        for i in range(N):
            for d in range(3):
                ijk[i, d] = np.int64(np.floor(q[i, d] / voxel))
        lo = np.empty(3, np.int64)
        hi = np.empty(3, np.int64)
        for d in range(3):
            lo[d] = ijk[0, d]
            hi[d] = ijk[0, d]
            for i in range(1, N):
                lo[d] = min(lo[d], ijk[i, d])
                hi[d] = max(hi[d], ijk[i, d])
        d1 = hi[1] - lo[1] + 1
        d2 = hi[2] - lo[2] + 1
        key = np.empty(N, np.int64)
        for i in range(N):
            key[i] = ((ijk[i, 0] - lo[0]) * d1 + (ijk[i, 1] - lo[1])) * d2 + (ijk[i, 2] - lo[2])
        return key

    @njit
    def _find(parent, x):  # pragma: no cover - compiled
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    @njit
    def cluster_cells(ab, tol):  # pragma: no cover - compiled
        """``clustering.cluster_voxels``' grouping: the 8-connected components of the
        occupied ``tol`` cells of the voxels' (a, b), labelled as ``scipy.ndimage.label``
        does (in raster order of first occurrence). Returns (order, bounds, extent): the
        voxels grouped by label, each group in voxel order (a stable sort by label), the
        group bounds into ``order`` (labels + 1), and each group's larger span in a or b."""
        V = ab.shape[0]
        t = np.float32(tol)
        ci = np.empty(V, np.int64)
        cj = np.empty(V, np.int64)
        for v in range(V):
            ci[v] = np.int64(np.floor(ab[v, 0] / t))
            cj[v] = np.int64(np.floor(ab[v, 1] / t))
        i0 = ci.min()
        j0 = cj.min()
        R = ci.max() - i0 + 1
        C = cj.max() - j0 + 1
        cell = np.full(R * C, -1, np.int64)  # provisional label of each occupied cell
        for v in range(V):
            cell[(ci[v] - i0) * C + (cj[v] - j0)] = 0
        parent = np.empty(R * C, np.int64)
        nprov = 0
        for r in range(R):
            for c in range(C):
                k = r * C + c
                if cell[k] < 0:
                    continue
                lab = -1
                # The four neighbours already scanned (up-left, up, up-right, left).
                for dr, dc in ((-1, -1), (-1, 0), (-1, 1), (0, -1)):
                    rr = r + dr
                    cc = c + dc
                    if rr < 0 or cc < 0 or cc >= C:
                        continue
                    q = cell[rr * C + cc]
                    if q < 0:
                        continue
                    if lab < 0:
                        lab = _find(parent, q)
                    else:
                        a = _find(parent, q)
                        if a != lab:
                            # Keep the smaller root (the earlier in raster order).
                            if a < lab:
                                parent[lab] = a
                                lab = a
                            else:
                                parent[a] = lab
                if lab < 0:
                    parent[nprov] = nprov
                    lab = nprov
                    nprov += 1
                cell[k] = lab
        # Final labels in order of first raster occurrence (each root's own order).
        final = np.full(nprov, -1, np.int64)
        n = 0
        for p in range(nprov):
            root = _find(parent, p)
            if final[root] < 0:
                final[root] = n
                n += 1
            final[p] = final[root]
        lab_of = np.empty(V, np.int64)
        counts = np.zeros(n, np.int64)
        for v in range(V):
            lv = final[cell[(ci[v] - i0) * C + (cj[v] - j0)]]
            lab_of[v] = lv
            counts[lv] += 1
        bounds = np.zeros(n + 1, np.int64)
        for g in range(n):
            bounds[g + 1] = bounds[g] + counts[g]
        fill = bounds[:n].copy()
        order = np.empty(V, np.int64)
        for v in range(V):
            g = lab_of[v]
            order[fill[g]] = v
            fill[g] += 1
        extent = np.zeros(n, np.float32)
        for g in range(n):
            first = order[bounds[g]]
            amin = ab[first, 0]
            amax = amin
            bmin = ab[first, 1]
            bmax = bmin
            for m in range(bounds[g] + 1, bounds[g + 1]):
                v = order[m]
                amin = min(amin, ab[v, 0])
                amax = max(amax, ab[v, 0])
                bmin = min(bmin, ab[v, 1])
                bmax = max(bmax, ab[v, 1])
            extent[g] = max(amax - amin, bmax - bmin)
        return order, bounds, extent

    @njit
    def radix_order(key):  # pragma: no cover - compiled
        """``np.argsort(key, kind="stable")`` of non-negative integer keys: an LSD radix sort
        by 11-bit digits (two passes for keys below 2**22: the voxel keys of a band), all the
        digits' histograms counted in one read of the keys. Twice numpy's sort here."""
        N = key.shape[0]
        kmax = 0
        for i in range(N):
            kmax = max(kmax, key[i])
        B = 11
        R = 1 << B
        mask = R - 1
        P = 1
        while (kmax >> (B * P)) > 0:
            P += 1
        cnt = np.zeros((P, R + 1), np.int64)
        for i in range(N):
            k = key[i]
            for p in range(P):
                cnt[p, ((k >> (B * p)) & mask) + 1] += 1
        for p in range(P):
            for b in range(R):
                cnt[p, b + 1] += cnt[p, b]
        perm = np.empty(N, np.int64)
        tmp = np.empty(N, np.int64)
        for i in range(N):
            d = key[i] & mask
            j = cnt[0, d]
            perm[j] = i
            cnt[0, d] = j + 1
        for p in range(1, P):
            for i in range(N):
                v = perm[i]
                d = (key[v] >> (B * p)) & mask
                j = cnt[p, d]
                tmp[j] = v
                cnt[p, d] = j + 1
            perm, tmp = tmp, perm
        return perm

    @njit
    def voxel_reduce(q, key, perm, reference):  # pragma: no cover - compiled
        """Voxels in key order (``perm`` sorts ``key``): point counts, centroids (float64
        sums in point order, as ``np.bincount``), each point's voxel, and each voxel's
        reference (its last point's)."""
        N = q.shape[0]
        inv = np.empty(N, np.intp)
        V = 0
        for j in range(N):
            if j == 0 or key[perm[j]] != key[perm[j - 1]]:
                V += 1
            inv[perm[j]] = V - 1
        count = np.zeros(V, np.int64)
        sums = np.zeros((V, 3))
        ref = np.zeros(V, np.float32)
        for i in range(N):
            v = inv[i]
            count[v] += 1
            for d in range(3):
                sums[v, d] += np.float64(q[i, d])
            ref[v] = reference[i]
        cent = np.empty((V, 3), np.float32)
        for v in range(V):
            for d in range(3):
                cent[v, d] = sums[v, d] / count[v]
        return cent, count, inv, ref

    @njit
    def face_roi(
        n0, n1, o0, o1, ref, s_lo, s_hi, h_max, rows, offset, fx, fy, cx, cy, width, height, pad
    ):  # pragma: no cover - compiled
        """``roi._project_roi`` and ``quad_row_bounds`` of the face rectangle [s_lo, s_hi] x
        [-0.02, h_max] (plane normal (n0, n1), origin (o0, o1), base height ``ref``) for an
        undistorted camera (level axes ``rows``, level offset ``offset``): (status, r0, r1,
        c0, c1, row_lo, row_hi); status 0 out of view, 1 a corner behind the camera (the
        whole image, every column of each row), 2 the rectangle's projection."""
        u = np.empty(4)
        v = np.empty(4)
        zs = np.empty(4)
        k = 0
        # corners in quad_row_bounds' order: (s_lo, lo), (s_lo, hi), (s_hi, hi), (s_hi, lo)
        for s, hh in ((s_lo, -0.02), (s_lo, h_max), (s_hi, h_max), (s_hi, -0.02)):
            q0 = o0 + n1 * s
            q1 = o1 + -n0 * s
            q2 = (ref + hh) - offset
            x = q0 * rows[0, 0] + q1 * rows[1, 0] + q2 * rows[2, 0]
            y = q0 * rows[0, 1] + q1 * rows[1, 1] + q2 * rows[2, 1]
            z = q0 * rows[0, 2] + q1 * rows[1, 2] + q2 * rows[2, 2]
            zs[k] = z
            u[k] = fx * x / z if z != 0 else 0.0
            v[k] = fy * y / z if z != 0 else 0.0
            u[k] += cx
            v[k] += cy
            k += 1
        empty = np.empty(0, np.int64)
        behind = 0
        for k in range(4):
            behind += zs[k] <= 0.05
        if behind == 4:
            return 0, 0, 0, 0, 0, empty, empty
        if behind > 0:
            lo = np.full(height, 0, np.int64)
            hi = np.full(height, width, np.int64)
            return 1, 0, height, 0, width, lo, hi
        c0 = max(0, np.int64(np.floor(u.min())) - pad)
        c1 = min(width, np.int64(np.ceil(u.max())) + 1 + pad)
        r0 = max(0, np.int64(np.floor(v.min())) - pad)
        r1 = min(height, np.int64(np.ceil(v.max())) + 1 + pad)
        if c1 <= c0 or r1 <= r0:
            return 0, 0, 0, 0, 0, empty, empty
        lo, hi = quad_row_bounds(u, v, r0, r1, 2)
        return 2, r0, r1, c0, c1, lo, hi

    @njit
    def quad_row_bounds(u, v, r0, r1, pad):  # pragma: no cover - compiled
        """Column bounds [lo, hi) per row r0..r1-1 of the convex quadrilateral u, v (vertices
        in order), widened by ``pad`` pixels across and along the rows; lo > hi: none."""
        nr = r1 - r0
        lo = np.empty(nr, np.int64)
        hi = np.empty(nr, np.int64)
        K = len(u)
        for k in range(nr):
            y0 = r0 + k - pad
            y1 = r0 + k + pad
            xmin = np.inf
            xmax = -np.inf
            for a in range(K):
                b = (a + 1) % K
                if y0 <= v[a] <= y1:
                    xmin = min(xmin, u[a])
                    xmax = max(xmax, u[a])
                for y in (y0, y1):
                    if (v[a] - y) * (v[b] - y) < 0:  # the edge crosses the band's border
                        x = u[a] + (u[b] - u[a]) * (y - v[a]) / (v[b] - v[a])
                        xmin = min(xmin, x)
                        xmax = max(xmax, x)
            if xmin > xmax:
                lo[k] = 1
                hi[k] = 0
            else:
                lo[k] = np.int64(np.floor(xmin)) - pad
                hi[k] = np.int64(np.ceil(xmax)) + 1 + pad
        return lo, hi

    @njit
    def band_keep(hh, rng, refs, c0, c2, k_sigma, min_m, max_m):  # pragma: no cover - compiled
        """``band._per_reference``'s choice in float32, as numpy computes it there: each
        point's first reference whose band [max(min_m, k·(c0 + c2·r²)), max_m] holds it
        (NaN: none)."""
        N = len(hh)
        ref_of = np.empty(N, np.float32)
        for i in range(N):
            r = rng[i]
            lo = max(min_m, k_sigma * (c0 + c2 * (r * r)))
            ref_of[i] = np.nan
            for j in range(len(refs)):
                rel = hh[i] - refs[j]
                if rel >= lo and rel <= max_m:
                    ref_of[i] = refs[j]
                    break
        return ref_of

    @njit
    def band_compact(level, rng, rows, cols, ref_of):  # pragma: no cover - compiled
        """The points of ``band_keep``'s bands (non-NaN ``ref_of``), in order."""
        n = 0
        for i in range(len(ref_of)):
            n += not np.isnan(ref_of[i])
        lv = np.empty((n, 3), level.dtype)
        rg = np.empty(n, rng.dtype)
        rr = np.empty(n, rows.dtype)
        cc = np.empty(n, cols.dtype)
        rf = np.empty(n, ref_of.dtype)
        j = 0
        for i in range(len(ref_of)):
            if not np.isnan(ref_of[i]):
                lv[j, 0] = level[i, 0]
                lv[j, 1] = level[i, 1]
                lv[j, 2] = level[i, 2]
                rg[j] = rng[i]
                rr[j] = rows[i]
                cc[j] = cols[i]
                rf[j] = ref_of[i]
                j += 1
        return lv, rg, rr, cc, rf

    @njit
    def lattice_above(d, step, guard):  # pragma: no cover - compiled
        """Whether the median of :func:`lattice_median` exceeds ``guard``, from counts alone:
        0 no, 1 yes, -1 undecided (the two middle values straddle it). One pass, no
        selection: a frame in metres is told from one in millimetres by counting."""
        H, W = d.shape
        n = 0
        above = 0
        for r in range(0, H, step):
            for c in range(0, W, step):
                x = d[r, c]
                if x > 0 and x < np.inf:
                    n += 1
                    above += x > guard
        if n == 0:
            return 0  # NaN median: not above
        below = n - above  # values <= guard
        k = n >> 1
        if n & 1:
            return 1 if below <= k else 0  # the k-th smallest is above iff at most k are not
        # the mean of the (k-1)-th and k-th smallest: both above, both not, or straddling
        if below <= k - 1:
            return 1
        if below >= k + 1:
            return 0
        return -1

    @njit
    def lattice_median(d, step):  # pragma: no cover - compiled
        """``np.median`` of the finite positive values of ``d[::step, ::step]`` (NaN if
        none)."""
        H, W = d.shape
        v = np.empty(((H + step - 1) // step) * ((W + step - 1) // step), d.dtype)
        n = 0
        for r in range(0, H, step):
            for c in range(0, W, step):
                x = d[r, c]
                if x > 0 and x < np.inf:
                    v[n] = x
                    n += 1
        return _median_scratch(v[:n]) if n > 0 else np.nan

else:  # keep the names importable; callers check HAVE_NUMBA first
    band_select = msac_costs = gather_crossings = None  # type: ignore[assignment]
    refine_floor = template_scores = em_face_line = None  # type: ignore[assignment]
    ray_crossings = lateral_sse = grid_integrals = rank_peaks = None  # type: ignore[assignment]
    lateral_offset = pose_axes = face_planes_each = None  # type: ignore[assignment]
    polish_face = face_line_ransac = evidence_grid = face_thresholds = None  # type: ignore[assignment]
    polish_face_ranges = None  # type: ignore[assignment]
    refit_columns = check_parts = clean_states = None  # type: ignore[assignment]
    part_integrals = classify_weights = face_roi = None  # type: ignore[assignment]
    knn_mean_distances = face_evidence = numpy_arange = None  # type: ignore[assignment]
    face_voxels_each = floor_samples = floor_fit_samples = None  # type: ignore[assignment]
    pcg_integers = pcg_choice = floor_fit_image = match_grid = None  # type: ignore[assignment]
    pose_measure = level_axes = floor_samples_image = None  # type: ignore[assignment]
    score_templates = generic_alternations = None  # type: ignore[assignment]
    widest_opening = widest_band_gap = rail_run = None  # type: ignore[assignment]
    template_maps_of = map_rects = None  # type: ignore[assignment]
    lattice_pixels = pixel_points = floor_by_range = floor_ranges = None  # type: ignore[assignment]
    median = median_at = voxel_keys = voxel_reduce = radix_order = None  # type: ignore[assignment]
    quad_row_bounds = band_keep = band_compact = lattice_median = None  # type: ignore[assignment]
    lattice_above = fine_profile = floor_noise_about = None  # type: ignore[assignment]
    plane_span = fringe_share = body_share = inlier_rms = None  # type: ignore[assignment]
    point_from_level = cluster_verdicts = plane_members = None  # type: ignore[assignment]
    face_point_from_level = voxel_mean_from_level = lateral_of = None  # type: ignore[assignment]
    plane_sets = None  # type: ignore[assignment]
    floor_seeds = floor_scores = count_valid = floor_final_noise = None  # type: ignore[assignment]
