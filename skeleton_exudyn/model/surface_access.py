"""Surface access of the kernels: the closest-point query and the packed arrays of a surface.

The smooth surface's five arrays (``Surface.arrays``) and a triangle mesh's nine arrays
(``TrackMesh.arrays``, packed into two) are what every entry point takes first.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.extending import overload

from skeleton_exudyn.model.layout import SURF_CENTROID, SURF_SMOOTH
from track_builder.mesh import centroid_lookup_nb
from track_builder.surface import closest_point_nb

MESH_HEADER = 5  # mi[:5] = faces F, stations K, section points I, s bins, w bins


def pack_mesh(arrays: tuple) -> tuple[np.ndarray, np.ndarray]:
    """``TrackMesh.arrays`` (centroids, normals, tangents, bitangents (F, 3), s (K,), w (I,),
    u (K, I), s_bins, w_bins) packed into one float64 and one int64 array (``mesh_tuple_nb``
    unpacks them as views): two kernel arguments instead of nine."""
    cen, nor, tan, bit, s, w, u, sb, wb = arrays
    mf = np.concatenate([np.ravel(a) for a in (cen, nor, tan, bit, s, w, u)]).astype(np.float64)
    head = [len(cen), len(s), len(w), len(sb), len(wb)]
    mi = np.concatenate([np.array(head), sb, wb]).astype(np.int64)
    return mf, mi


@njit(cache=True, inline="always")
def _mesh_views(mf, mi):
    """The mesh arrays (as ``TrackMesh.arrays``) as views of ``pack_mesh``'s two arrays."""
    f, k, n, nsb, nwb = mi[0], mi[1], mi[2], mi[3], mi[4]
    cen = mf[0 : 3 * f].reshape((f, 3))
    nor = mf[3 * f : 6 * f].reshape((f, 3))
    tan = mf[6 * f : 9 * f].reshape((f, 3))
    bit = mf[9 * f : 12 * f].reshape((f, 3))
    o = 12 * f
    s = mf[o : o + k]
    w = mf[o + k : o + k + n]
    u = mf[o + k + n : o + k + n + k * n].reshape((k, n))
    sb = mi[MESH_HEADER : MESH_HEADER + nsb]
    wb = mi[MESH_HEADER + nsb : MESH_HEADER + nsb + nwb]
    return cen, nor, tan, bit, s, w, u, sb, wb


def mesh_tuple_nb(mf, mi):
    """The mesh arrays (as ``TrackMesh.arrays``) as views of ``pack_mesh``'s two arrays;
    None for the smooth surface's runs (``mf``, ``mi`` None: no mesh).

    In compiled code the choice is made by type: a kernel compiled for a smooth run has no
    mesh code in it (see ``surface_query_nb``)."""
    return None if mf is None else _mesh_views.py_func(mf, mi)


@overload(mesh_tuple_nb, inline="always")
def _mesh_tuple_typed(mf, mi):
    if isinstance(mf, types.NoneType):
        return lambda mf, mi: None
    return lambda mf, mi: _mesh_views(mf, mi)


def surface_query_nb(sarr, marr, smode, x0, x1, x2, s0, w0, out):
    """The surface's closest-point query of (x0, x1, x2) started at (s0, w0) into out (OUT_*):
    ``closest_point_nb`` on the bicubic surface (sarr = ``Surface.arrays``) or, smode
    SURF_CENTROID, the thesis's nearest triangle centroid (marr = ``TrackMesh.arrays``).

    ``marr`` None (a smooth run) is the bicubic surface whatever ``smode``; in compiled code
    that is decided by the type, so a smooth run's kernels never compile the centroid lookup
    (seconds of a first run's compile)."""
    if marr is not None and smode == SURF_CENTROID:
        return centroid_lookup_nb(marr, x0, x1, x2, s0, w0, out)
    return closest_point_nb(sarr, x0, x1, x2, s0, w0, out)


@overload(surface_query_nb, inline="always")
def _surface_query_typed(sarr, marr, smode, x0, x1, x2, s0, w0, out):
    if isinstance(marr, types.NoneType):

        def smooth(sarr, marr, smode, x0, x1, x2, s0, w0, out):
            return closest_point_nb(sarr, x0, x1, x2, s0, w0, out)

        return smooth

    def either(sarr, marr, smode, x0, x1, x2, s0, w0, out):
        if smode == SURF_CENTROID:
            return centroid_lookup_nb(marr, x0, x1, x2, s0, w0, out)
        return closest_point_nb(sarr, x0, x1, x2, s0, w0, out)

    return either


# the packed mesh of the smooth surface's runs: none (the kernels are compiled without it)
EMPTY_MESH = (None, None)


def surface_arrays(surface, mesh=None, mode: str = "smooth") -> tuple[tuple, tuple, int]:
    """The kernels' surface arguments: (Surface.arrays, packed mesh, SURF_* mode).

    ``mode`` "smooth": closest point on the bicubic surface; "centroid": the thesis's
    nearest triangle centroid of ``mesh`` (a ``TrackMesh``).
    """
    if mode == "centroid":
        if mesh is None:
            raise ValueError("surface mode 'centroid' needs the track's triangle mesh")
        return tuple(surface.arrays), pack_mesh(tuple(mesh.arrays)), SURF_CENTROID
    return tuple(surface.arrays), EMPTY_MESH, SURF_SMOOTH
