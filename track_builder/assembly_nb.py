"""Numba loops of the assembly: section placement and polyline arc lengths.

Each loop does the same floating-point operations, in the same order, as the numpy
expression it replaces (no fast-math), so the grids it builds are bit-for-bit those of the
array code; it only skips the (K, 80, 3) temporaries.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False)
def place_nb(c, lv, uv, yz, out):
    """out (K, I, 3) = C + y L + z U per section k: c, lv, uv (K, 3), yz (K, I, 2), m."""
    for k in range(yz.shape[0]):
        for i in range(yz.shape[1]):
            y = yz[k, i, 0]
            z = yz[k, i, 1]
            for d in range(3):
                out[k, i, d] = (c[k, d] + y * lv[k, d]) + z * uv[k, d]


@njit(cache=True, fastmath=False)
def polyline_cum_nb(sec, idx, out):
    """out (K, n): arc length along each section sec (K, I, 2) from the origin through its
    points idx (n,) in order: |p_idx0| then the running sum of the step lengths, m."""
    for k in range(sec.shape[0]):
        p0 = sec[k, idx[0], 0]
        p1 = sec[k, idx[0], 1]
        acc = np.sqrt(p0 * p0 + p1 * p1)
        out[k, 0] = acc
        for j in range(1, idx.shape[0]):
            a0 = sec[k, idx[j], 0] - sec[k, idx[j - 1], 0]
            a1 = sec[k, idx[j], 1] - sec[k, idx[j - 1], 1]
            acc = acc + np.sqrt(a0 * a0 + a1 * a1)
            out[k, j] = acc
