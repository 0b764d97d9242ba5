"""The estimator's compiled inner loops (numba, ``cache=True``): one loop over the points
where the numpy path makes a dozen passes and temporaries.

Each kernel names the numpy code it replaces, which stays the reference
(:mod:`egrasp_drake.estimation.kernels` selects the path).  The arithmetic is the reference's,
operation by operation (numba does not contract or reorder floating-point operations without
``fastmath``); the exceptions are dot products numpy hands to BLAS, noted where they occur.
Imported only when the compiled path is first used: importing numba takes about 0.6 s.
``python -m egrasp_drake.estimation.warm_up`` compiles and caches them ahead of the first
estimate.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_INF = np.inf


@njit(cache=True)
def within_ball(points, c, reach2):
    """The rows of ``points`` (N, 3) with |p - c|^2 <= ``reach2``, in order: ``GraspEstimator
    ._near`` (|p|^2 - 2 p.c + |c|^2 there too; numpy's p.c is a BLAS product)."""
    n = points.shape[0]
    cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
    keep = np.empty(n, dtype=np.bool_)
    count = 0
    for i in range(n):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        d2 = (x * x + y * y + z * z) - 2.0 * (x * c[0] + y * c[1] + z * c[2]) + cc
        keep[i] = d2 <= reach2
        count += keep[i]
    out = np.empty((count, 3))
    j = 0
    for i in range(n):
        if keep[i]:
            out[j, 0], out[j, 1], out[j, 2] = points[i, 0], points[i, 1], points[i, 2]
            j += 1
    return out


@njit(cache=True)
def within_ellipsoid(points, centre, ball2, M):
    """P_r: the rows p of ``points`` (N, 3) with |p - centre|^2 <= ``ball2`` and
    |(p - centre) M|^2 <= 1, returned as (p - centre) + centre: ``GraspEstimator
    ._neighbourhood`` (M = R / (radii + r); numpy's products are BLAS ones)."""
    n = points.shape[0]
    rel = np.empty((n, 3))
    count = 0
    for i in range(n):
        x = points[i, 0] - centre[0]
        y = points[i, 1] - centre[1]
        z = points[i, 2] - centre[2]
        if x * x + y * y + z * z > ball2:
            continue
        q0 = x * M[0, 0] + y * M[1, 0] + z * M[2, 0]
        q1 = x * M[0, 1] + y * M[1, 1] + z * M[2, 1]
        q2 = x * M[0, 2] + y * M[1, 2] + z * M[2, 2]
        if q0 * q0 + q1 * q1 + q2 * q2 <= 1.0:
            rel[count, 0], rel[count, 1], rel[count, 2] = x, y, z
            count += 1
    out = np.empty((count, 3))
    for j in range(count):
        for a in range(3):
            out[j, a] = rel[j, a] + centre[a]
    return out


@njit(cache=True)
def _dense(key):
    """Whether the non-negative ints ``key`` span few enough values for a counting pass (a
    table of ``key.max() + 1`` entries, at most about 4 per key)."""
    return key.size > 0 and key.max() < 4 * key.size + 4096


@njit(cache=True)
def _stable_order(key):
    """``np.argsort(key, kind="stable")`` of non-negative ints: a counting sort where they
    span few values, else numba's merge sort."""
    n = key.size
    if not _dense(key):
        return np.argsort(key, kind="mergesort")
    pos = np.zeros(key.max() + 2, dtype=np.int64)
    for i in range(n):
        pos[key[i] + 1] += 1
    for c in range(1, pos.size):
        pos[c] += pos[c - 1]
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[pos[key[i]]] = i
        pos[key[i]] += 1
    return order


@njit(cache=True)
def column_mads(key, h, min_points):
    """The MAD (times 1.4826) of ``h`` about its (upper) median in each group of equal ``key``
    (ints >= 0) holding at least ``min_points`` entries, in key order: ``Surroundings
    .height_noise``'s two sorts by (column, value)."""
    order = _stable_order(key)
    n = key.size
    out = np.empty(n)
    vals = np.empty(n)
    n_out = 0
    start = 0
    while start < n:
        stop = start + 1
        while stop < n and key[order[stop]] == key[order[start]]:
            stop += 1
        count = stop - start
        if count >= min_points:
            v = vals[:count]
            for i in range(count):
                v[i] = h[order[start + i]]
            v.sort()
            half = count // 2
            med = v[half]
            # the deviations |v - med| rise both ways from the median: the half-th smallest
            # is the half-th taken by merging the two runs
            left, right = half - 1, half
            dev = 0.0
            for _ in range(half + 1):
                if right < count and (left < 0 or v[right] - med <= med - v[left]):
                    dev = abs(v[right] - med)
                    right += 1
                else:
                    dev = abs(v[left] - med)
                    left -= 1
            out[n_out] = 1.4826 * dev
            n_out += 1
        start = stop
    return out[:n_out]


@njit(cache=True)
def cell_maxima(key, h):
    """(cells, top): the distinct ``key`` values (ints >= 0), ascending, and the largest ``h``
    of each: ``Surroundings._height_map``'s argsort and ``maximum.reduceat``."""
    n = key.size
    if _dense(key):
        seen = np.zeros(key.max() + 1, dtype=np.bool_)
        best = np.empty(key.max() + 1)
        for i in range(n):
            k = key[i]
            if not seen[k]:
                seen[k] = True
                best[k] = h[i]
            elif h[i] > best[k]:
                best[k] = h[i]
        cells = np.flatnonzero(seen)
        return cells.astype(np.int64), best[cells]
    order = np.argsort(key)
    cells = np.empty(n, dtype=np.int64)
    top = np.empty(n)
    m = -1
    for i in range(n):
        k = key[order[i]]
        v = h[order[i]]
        if m < 0 or k != cells[m]:
            m += 1
            cells[m] = k
            top[m] = v
        elif v > top[m]:
            top[m] = v
    return cells[: m + 1], top[: m + 1]


@njit(cache=True)
def _kth(values, k):
    """The ``k``-th smallest (0-based, ``k`` < ``values.size``) of ``values``, which it leaves
    as they are: near either end (the robust ranges' 1st-2nd percentiles), by keeping the
    ``k + 1`` smallest (or largest) in a sorted buffer as the values pass, else by a sort of a
    copy (numba's ``np.partition`` is slower than either)."""
    n = values.size
    if n - 1 - k < k:
        return -_kth_small(-values, n - 1 - k) if n - 1 - k < 32 else np.sort(values)[k]
    return _kth_small(values, k) if k < 32 else np.sort(values)[k]


@njit(cache=True)
def _kth_small(values, k):
    """``_kth`` by a sorted buffer of the ``k + 1`` smallest values seen."""
    buf = np.empty(k + 1)
    filled = 0
    for x in values:
        if filled <= k:
            i = filled
            filled += 1
        elif x < buf[k]:
            i = k
        else:
            continue
        while i > 0 and buf[i - 1] > x:
            buf[i] = buf[i - 1]
            i -= 1
        buf[i] = x
    return buf[k]


@njit(cache=True)
def _kth_of(part, k, out):
    """``out[i]``: the ``k[i]``-th smallest of ``part`` (+inf beyond its size)."""
    for i in range(k.size):
        out[i] = _kth(part, k[i]) if k[i] < part.size else _INF


@njit(cache=True)
def masked_kth(mask, values, k):
    """:func:`egrasp_drake.estimation.kernels.masked_kth` (``k`` (n, p)); its numpy path sorts
    every row."""
    n, m = mask.shape
    out = np.empty(k.shape)
    buf = np.empty(m)
    for r in range(n):
        count = 0
        for j in range(m):
            if mask[r, j]:
                buf[count] = values[r, j]
                count += 1
        _kth_of(buf[:count], k[r], out[r])
    return out


@njit(cache=True)
def row_kth(values, k):
    """:func:`egrasp_drake.estimation.kernels.masked_kth` without a mask."""
    out = np.empty(k.shape)
    for r in range(values.shape[0]):
        _kth_of(values[r], k[r], out[r])
    return out


@njit(cache=True, inline="always")
def _clip(t0, t1, q, d, lo, hi):
    """``hand._clip_to_slab`` for one segment."""
    d_safe = 1e-200 if abs(d) < 1e-12 else d
    ta = (lo - q) / d_safe
    tb = (hi - q) / d_safe
    return max(t0, min(ta, tb)), min(t1, max(ta, tb))


@njit(cache=True, inline="always")
def _segment_box(q0, q1, q2, d0, d1, d2, L, x_lo, x_hi, y_lo, y_hi, z_lo, z_hi, c):
    """``hand.segment_box_shifts`` for one segment: the slab bounds already inflated by ``c``
    (x_lo = x_range[0] - c, ...), the z range not."""
    t0, t1 = _clip(0.0, L, q0, d0, x_lo, x_hi)
    t0, t1 = _clip(t0, t1, q1, d1, y_lo, y_hi)
    if not t0 <= t1:
        return _INF, -_INF
    za = q2 + t0 * d2
    zb = q2 + t1 * d2
    return min(za, zb) - z_hi - c, max(za, zb) - z_lo + c


@njit(cache=True)
def housing_lo(T, D, L, x_lo, x_hi, y_lo, y_hi, z_lo, z_hi, c):
    """(n,): the smallest shift at which any of the target's columns (points T (n, 3, m) in the
    hands' frames, down D (n, 3) by L (m,)) meets the housing: ``HandPlacer._housing_shift``'s
    ``segment_box_shifts(...)[0].min(axis=1)``."""
    n, m = T.shape[0], T.shape[2]
    out = np.empty(n)
    for k in range(n):
        best = _INF
        d0, d1, d2 = D[k, 0], D[k, 1], D[k, 2]
        for j in range(m):
            lo, _ = _segment_box(
                T[k, 0, j], T[k, 1, j], T[k, 2, j], d0, d1, d2, L[j],
                x_lo, x_hi, y_lo, y_hi, z_lo, z_hi, c,
            )  # fmt: skip
            best = min(best, lo)
        out[k] = best
    return out


@njit(cache=True)
def sweep_extent(Q, D, L, shifts, y_lo, y_hi, tip_offset, finger_length, c, quantile):
    """(x_lo, x_hi), each (n,): ``HandModel.sweep_extent`` (with ``sweep_segments``): the
    ``quantile`` and 1 - ``quantile`` of the x_G the segments span within the fingers' sweep,
    NaN where none enters it."""
    n, m = Q.shape[0], Q.shape[2]
    x_lo = np.empty(n)
    x_hi = np.empty(n)
    lows = np.empty(m)
    highs = np.empty(m)
    for k in range(n):
        tip = shifts[k] + tip_offset
        z_lo, z_hi = tip - finger_length - c, tip + c
        d0, d1, d2 = D[k, 0], D[k, 1], D[k, 2]
        count = 0
        for j in range(m):
            t0, t1 = _clip(0.0, L[j], Q[k, 1, j], d1, y_lo, y_hi)
            t0, t1 = _clip(t0, t1, Q[k, 2, j], d2, z_lo, z_hi)
            if t0 <= t1:
                xa = Q[k, 0, j] + t0 * d0
                xb = Q[k, 0, j] + t1 * d0
                lows[count] = min(xa, xb)
                # (negated: the quantile's largest is the smallest of the negatives)
                highs[count] = -max(xa, xb)
                count += 1
        if count == 0:
            x_lo[k] = np.nan
            x_hi[k] = np.nan
            continue
        i = int(np.floor(quantile * max(count - 1, 0)))
        x_lo[k] = _kth(lows[:count], i)
        x_hi[k] = -_kth(highs[:count], i)
    return x_lo, x_hi


@njit(cache=True)
def free_shift(
    loc, o_local, D, L, openings, s_top, s_lo,
    finger_thickness, pad_width, housing, tip, finger_length, c, max_steps,
):  # fmt: skip
    """(n,): ``HandModel.free_shift`` after the plane limit: the pairs of ``_pairs`` (obstacles
    ``loc`` (n, 3, M) in the hands' frames, less their origins ``o_local``), their intervals
    of ``forbidden_shifts`` and the step-down search of ``highest_free``, one hand at a time."""
    n, M = loc.shape[0], loc.shape[2]
    hx, hy, hz = 0.5 * housing[0], 0.5 * housing[1], housing[2]
    half_y = max(0.5 * pad_width, 0.5 * housing[1]) + c
    col_z_lo, col_z_hi = tip - finger_length, tip
    hou_z_lo, hou_z_hi = tip - finger_length - hz, tip - finger_length
    py = 0.5 * pad_width
    out = np.empty(n)
    lo_buf = np.empty(2 * M)
    hi_buf = np.empty(2 * M)
    for k in range(n):
        d0, d1, d2 = D[k, 0], D[k, 1], D[k, 2]
        spread = np.hypot(d0, d1)
        half_x = max(0.5 * openings[k] + finger_thickness, 0.5 * housing[0]) + c
        col_x = 0.5 * openings[k] + finger_thickness
        s, lo_k = s_top[k], s_lo[k]
        count = 0
        for j in range(M):
            reach = spread * L[j]
            q0 = loc[k, 0, j] - o_local[k, 0]
            q1 = loc[k, 1, j] - o_local[k, 1]
            if not (abs(q0) <= half_x + reach and abs(q1) <= half_y + reach):
                continue
            q2 = loc[k, 2, j] - o_local[k, 2]
            for box in range(2):
                if box == 0:
                    lo, hi = _segment_box(
                        q0, q1, q2, d0, d1, d2, L[j], -col_x - c, col_x + c, -py - c, py + c,
                        col_z_lo, col_z_hi, c,
                    )  # fmt: skip
                else:
                    lo, hi = _segment_box(
                        q0, q1, q2, d0, d1, d2, L[j], -hx - c, hx + c, -hy - c, hy + c,
                        hou_z_lo, hou_z_hi, c,
                    )  # fmt: skip
                # (highest_free's active intervals: those that can hold an s in [s_lo, s_top])
                if hi >= lo_k and lo <= s:
                    lo_buf[count] = lo
                    hi_buf[count] = hi
                    count += 1
        stuck = True
        for _ in range(max_steps + 1):
            step = _INF
            for i in range(count):
                if lo_buf[i] <= s and hi_buf[i] >= s:
                    step = min(step, lo_buf[i])
            if step == _INF:
                stuck = False
                break
            if _ == max_steps:
                break
            s = step - 1e-7
            if s < lo_k:
                s = -_INF
        if stuck:
            s = -_INF
        out[k] = s if (np.isfinite(s) and s >= lo_k) else np.nan
    return out


@njit(cache=True)
def _cells(points, frame, cell):
    """(i, j): the ``cell``-wide cells of the plane (columns ``frame`` (3, 2)) holding each
    point, counted from the lowest, as numpy's ``floor(points @ frame / cell)`` less its
    minimum (that product is a BLAS one), and the width of the j axis."""
    n = points.shape[0]
    i = np.empty(n, dtype=np.int64)
    j = np.empty(n, dtype=np.int64)
    for r in range(n):
        x, y, z = points[r, 0], points[r, 1], points[r, 2]
        i[r] = np.int64(np.floor((x * frame[0, 0] + y * frame[1, 0] + z * frame[2, 0]) / cell))
        j[r] = np.int64(np.floor((x * frame[0, 1] + y * frame[1, 1] + z * frame[2, 1]) / cell))
    i_lo, j_lo = i.min(), j.min()
    i -= i_lo
    j -= j_lo
    return i, j, j.max() + 1, i_lo, j_lo


@njit(cache=True)
def _heights(points, normal, offset):
    """``points @ normal + offset`` (numpy's product is a BLAS one)."""
    n = points.shape[0]
    h = np.empty(n)
    for r in range(n):
        h[r] = (
            points[r, 0] * normal[0] + points[r, 1] * normal[1] + points[r, 2] * normal[2]
        ) + offset
    return h


@njit(cache=True)
def height_noise(points, normal, offset, frame, cell, min_points):
    """``Surroundings.height_noise`` after its checks: the lower decile (numpy's linear
    quantile) of the per-column MADs of the heights, 0 with fewer than 3 columns."""
    h = _heights(points, normal, offset)
    i, j, width, _, _ = _cells(points, frame, cell)
    spreads = column_mads(i * width + j, h, min_points)
    m = spreads.size
    if m < 3:
        return 0.0
    spreads.sort()
    # numpy's "linear" quantile: index (m - 1) q, interpolated as its _lerp does
    v = (m - 1) * 0.1
    lo = int(np.floor(v))
    g = v - lo
    a, b = spreads[lo], spreads[min(lo + 1, m - 1)]
    diff = b - a
    return b - diff * (1.0 - g) if g >= 0.5 else a + diff * g


@njit(cache=True)
def support_obstacles(pts, normal, offset, sigma, band, clearance, frame, cell, map_cell, top):
    """``Surroundings.from_cloud`` with a support, after it: (points, columns, n_support,
    n_raised_cells) -- the band's raised cells kept, the height map of what rests on the
    support (``_height_map``) and, after it, the points higher than ``top`` as they are."""
    n = pts.shape[0]
    h = _heights(pts, normal, offset)
    keep = np.empty(n, dtype=np.bool_)
    for r in range(n):
        keep[r] = not h[r] <= band
    n_cells = 0
    if 4.0 * sigma > clearance and not keep.all():
        # an obstacle lower than the band: a cell whose mean height noise cannot explain
        sel = np.flatnonzero(~keep & (h >= -band))
        if sel.size:
            i, j, width, _, _ = _cells(pts[sel], frame, cell)
            key = i * width + j
            size = key.max() + 1
            count = np.zeros(size, dtype=np.int64)
            total = np.zeros(size)
            for r in range(sel.size):
                count[key[r]] += 1
                total[key[r]] += h[sel[r]]
            raised = np.empty(size, dtype=np.bool_)
            for c in range(size):
                cnt = max(count[c], 1)
                raised[c] = total[c] / cnt > 4.0 * sigma / np.sqrt(cnt)
                n_cells += raised[c] and count[c] > 0
            for r in range(sel.size):
                if raised[key[r]] and h[sel[r]] >= 0.0:
                    keep[sel[r]] = True
    resting = keep & (h <= top)
    n_high = 0
    for r in range(n):
        n_high += keep[r] and not resting[r]
    rest = np.flatnonzero(resting)
    m = 0
    if rest.size:
        i, j, width, i_lo, j_lo = _cells(pts[rest], frame / map_cell, 1.0)
        cells, top_h = cell_maxima(i * width + j, h[rest])
        m = cells.size
    out = np.empty((m + n_high, 3))
    cols = np.empty(m + n_high)
    for c in range(m):
        th = max(top_h[c], 0.0)
        u = ((cells[c] // width) + i_lo + 0.5) * map_cell
        v = ((cells[c] % width) + j_lo + 0.5) * map_cell
        for a in range(3):
            out[c, a] = (u * frame[a, 0] + v * frame[a, 1]) + (th - offset) * normal[a]
        cols[c] = th
    c = m
    for r in range(n):
        if keep[r] and not resting[r]:
            out[c, 0], out[c, 1], out[c, 2] = pts[r, 0], pts[r, 1], pts[r, 2]
            cols[c] = 0.0
            c += 1
    return out, cols, n - keep.sum(), n_cells


@njit(cache=True)
def robust_range(T, axis, half_open, y_half, z_lo, z_hi, no_band):
    """``placement._robust_range``: (lo, hi, count) of coordinate ``axis`` of the points T
    (n, 3, m) with |x| < half_open, |y| <= y_half and (unless ``no_band``) z in [z_lo, z_hi]."""
    n, m = T.shape[0], T.shape[2]
    lo = np.empty(n)
    hi = np.empty(n)
    count = np.empty(n, dtype=np.int64)
    buf = np.empty(m)
    for k in range(n):
        c = 0
        for j in range(m):
            z = T[k, 2, j]
            if (
                abs(T[k, 1, j]) <= y_half
                and abs(T[k, 0, j]) < half_open[k]
                and (no_band or (z >= z_lo[k] and z <= z_hi[k]))
            ):
                buf[c] = T[k, axis, j]
                c += 1
        count[k] = c
        if c == 0:
            lo[k] = _INF
            hi[k] = _INF
            continue
        i_lo = int(0.02 * max(c - 1, 0))
        lo[k] = _kth(buf[:c], i_lo)
        hi[k] = _kth(buf[:c], max(c - 1 - i_lo, 0))
    return lo, hi, count


@njit(cache=True)
def ransac_plane3(scored, idx, thr, up, cos_tilt, use_tilt):
    """``cloud.ransac_plane`` for three-point samples, after its draw ``idx`` (k, 3): (status,
    normal, offset, count) of the best hypothesis, the first of the most inliers; status 1
    when every sample is degenerate, 2 when none is within the tilt (numpy's sums of three
    are einsum's and BLAS's)."""
    n_pts, k = scored.shape[0], idx.shape[0]
    span = 0.0
    for a in range(3):
        lo, hi = _INF, -_INF
        for i in range(n_pts):
            lo = min(lo, scored[i, a])
            hi = max(hi, scored[i, a])
        span = max(span, hi - lo)
    scale = max(span, thr)
    normals = np.empty((k, 3))
    offsets = np.empty(k)
    ok = np.empty(k, dtype=np.bool_)
    any_ok = False
    for h in range(k):
        p0, p1, p2 = scored[idx[h, 0]], scored[idx[h, 1]], scored[idx[h, 2]]
        a0, a1, a2 = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
        b0, b1, b2 = p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]
        c0 = a1 * b2 - a2 * b1
        c1 = a2 * b0 - a0 * b2
        c2 = a0 * b1 - a1 * b0
        norm = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        inv = max(norm, 1e-300)
        n0, n1, n2 = c0 / inv, c1 / inv, c2 / inv
        m0 = (p0[0] + p1[0] + p2[0]) / 3.0
        m1 = (p0[1] + p1[1] + p2[1]) / 3.0
        m2 = (p0[2] + p1[2] + p2[2]) / 3.0
        normals[h, 0], normals[h, 1], normals[h, 2] = n0, n1, n2
        offsets[h] = -(n0 * m0 + n1 * m1 + n2 * m2)
        ok[h] = norm > 1e-9 * scale * scale
        any_ok |= ok[h]
    if not any_ok:
        return 1, normals[0], 0.0, 0
    if use_tilt:
        any_ok = False
        for h in range(k):
            ok[h] &= abs(normals[h, 0] * up[0] + normals[h, 1] * up[1] + normals[h, 2] * up[2]) >= (
                cos_tilt
            )
            any_ok |= ok[h]
        if not any_ok:
            return 2, normals[0], 0.0, 0
    best, best_count = -1, -1
    for h in range(k):
        if not ok[h]:
            continue
        n0, n1, n2, d = normals[h, 0], normals[h, 1], normals[h, 2], offsets[h]
        count = 0
        for i in range(n_pts):
            count += abs(scored[i, 0] * n0 + scored[i, 1] * n1 + scored[i, 2] * n2 + d) <= thr
        if count > best_count:
            best, best_count = h, count
    return 0, normals[best].copy(), offsets[best], best_count
