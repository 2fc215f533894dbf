"""The fast paths of a track build give exactly the numbers of the direct formulas."""

import numpy as np
from scipy.special import gammaln, xlog1py, xlogy

from track_builder.bezier import bernstein_matrix, bezier
from track_builder.sections import (
    N_SIDE,
    G,
    equilibrium_u_many,
    equilibrium_u_speeds,
    parametric_section,
    section_u,
    standard_section,
    wall_inclination,
)
from track_builder.surface import _straddle
from track_builder.synthetic import standard_grid, wavy_path


def _direct_bernstein(n: int, u: np.ndarray) -> np.ndarray:
    i = np.arange(n + 1, dtype=float)[None, :]
    u = np.clip(u, 0.0, 1.0)[:, None]
    logc = gammaln(n + 1) - gammaln(i + 1) - gammaln(n - i + 1)
    return np.exp(logc + xlogy(i, u) + xlog1py(n - i, -u))


def test_bernstein_matrix_is_the_direct_formula_bit_for_bit() -> None:
    u = np.concatenate([[0.0, 1.0, 1e-300, 1.0 - 1e-16], np.random.default_rng(0).random(200)])
    for n in (1, 2, 7, 60, 300):
        assert np.array_equal(bernstein_matrix(n, u), _direct_bernstein(n, u))


def test_banded_bezier_matches_the_full_basis() -> None:
    # degree > 300 takes the banded product; its dropped terms are below 1e-30
    n = 900
    ctrl = np.sin(np.linspace(0.0, 3.0, n + 1))
    u = np.linspace(0.0, 1.0, 2001)
    full = _direct_bernstein(n, u) @ ctrl
    assert np.allclose(bezier(ctrl, u), full, rtol=0.0, atol=1e-13)
    assert bezier(ctrl, np.array([0.0, 1.0])).tolist() == [ctrl[0], ctrl[-1]]


def _direct_straddle(geom: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The indicator as first written: per window, min over its neighbours of the squared
    difference of second divided differences (numpy, same operations)."""
    h0 = (x[1:-1] - x[:-2])[:, None, None]
    h1 = (x[2:] - x[1:-1])[:, None, None]
    g = geom[..., :3]
    d2 = ((g[2:] - g[1:-1]) / h1 - (g[1:-1] - g[:-2]) / h0) / (h0 + h1)
    gap = np.sum((d2[1:] - d2[:-1]) ** 2, axis=2)  # between windows m and m + 1
    out = np.empty(d2.shape[:2])
    out[0], out[-1] = gap[0], gap[-1]
    out[1:-1] = np.minimum(gap[:-1], gap[1:])
    return out


def test_straddle_table_is_the_per_window_indicator() -> None:
    grid = standard_grid(60, 0.3, wavy_path())
    f = np.concatenate([grid.points, grid.u[..., None]], axis=2)
    assert np.array_equal(_straddle(f, grid.s, 0), _direct_straddle(f, grid.s))
    ft = f.transpose(1, 0, 2)
    assert np.array_equal(_straddle(f, grid.w, 1), _direct_straddle(ft, grid.w))


def _equilibrium_direct(sec, u, kappa, slope, v) -> float:
    """One section, by the definition: the first crossing of the outer wall's inclination."""
    if kappa == 0.0:
        return 0.0
    um, ang = wall_inclination(sec, "right" if kappa > 0 else "left", u)
    psi = np.arctan(v * v * abs(kappa) / (G * np.cos(slope)))
    above = np.nonzero(ang >= psi)[0]
    if len(above) == 0:
        return float(u[:N_SIDE][0] if kappa > 0 else u[-1])  # the wall top
    k = int(above[0])
    if k == 0:
        return float(um[0])
    f = np.clip((psi - ang[k - 1]) / max(ang[k] - ang[k - 1], 1e-12), 0.0, 1.0)
    return float(um[k - 1] + f * (um[k] - um[k - 1]))


def test_equilibrium_speeds_table_is_each_speed_by_definition() -> None:
    rng = np.random.default_rng(5)
    radii = rng.uniform(12.0, 60.0, 24)
    secs = [
        parametric_section(r, 30.0, 1.4, d)
        for r, d in zip(radii, ["left", "right"] * 12, strict=True)
    ]
    sec = np.stack(secs + [standard_section()])
    u = np.stack([section_u(x) for x in sec])
    kappa = np.array(
        [
            (1.0 if d == "left" else -1.0) / r
            for r, d in zip(radii, ["left", "right"] * 12, strict=True)
        ]
        + [0.0]
    )
    slope = rng.uniform(-0.2, 0.0, len(sec))
    speeds = [6.0, 18.0, 30.0, 44.0]
    table = equilibrium_u_speeds(sec, u, kappa, slope, speeds)
    assert table.shape == (4, len(sec))
    for j, v in enumerate(speeds):
        assert np.array_equal(table[j], equilibrium_u_many(sec, u, kappa, slope, v))
        want = [_equilibrium_direct(sec[k], u[k], kappa[k], slope[k], v) for k in range(len(sec))]
        assert np.allclose(table[j], want, rtol=0.0, atol=1e-12)
    assert table[:, -1].tolist() == [0.0] * 4  # a straight
