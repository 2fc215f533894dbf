"""Scalar laws of the sled model: smooth max, damping ramp, saturation, normal and runner laws.

All C1, each returning its value with the partial derivatives the force Jacobians need; the
runner-ice law ``runner_law_nb`` is the one law of mu and C_s both solvers use.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from skeleton_exudyn.model.layout import LAW_THESIS, Prm

PEN_RAMP = 5.0e-4  # m: contact damping ramps in over the first 0.5 mm of penetration
FORCE_BLEND = 20.0  # N: half width of the quadratic blend of the normal-force smooth max
V_EPS = 0.05  # m/s: speed scale of the smooth sign of the longitudinal friction
SAT_BLEND = 0.1  # fraction of the lateral saturation bound used for its C1 blend


@njit(cache=True)
def smooth_max0_nb(x: float, eps: float) -> tuple[float, float]:
    """max(0, x) with a quadratic blend over |x| < eps: value and derivative."""
    if x <= -eps:
        return 0.0, 0.0
    if x >= eps:
        return x, 1.0
    return (x + eps) * (x + eps) / (4.0 * eps), (x + eps) / (2.0 * eps)


@njit(cache=True)
def smooth_max0_integral_nb(x: float, eps: float) -> float:
    """Integral of smooth_max0 from -inf to x (potential of the spring part)."""
    if x <= -eps:
        return 0.0
    if x < eps:
        return (x + eps) ** 3 / (12.0 * eps)
    return 2.0 * eps * eps / 3.0 + 0.5 * (x * x - eps * eps)


@njit(cache=True)
def damping_ramp_nb(pen: float, width: float) -> tuple[float, float]:
    """Damping weight r(pen) rising 0 -> 1 over pen in [0, width] (smoothstep), and r'."""
    if pen <= 0.0:
        return 0.0, 0.0
    if pen >= width:
        return 1.0, 0.0
    f = pen / width
    return f * f * (3.0 - 2.0 * f), 6.0 * f * (1.0 - f) / width


@njit(cache=True)
def saturate_nb(x: float, bound: float, blend: float) -> tuple[float, float]:
    """x limited to |x| <= bound, C1 (quadratic blend over bound -+ blend): value, slope."""
    ax = abs(x)
    sg = 1.0 if x >= 0.0 else -1.0
    lo = bound - blend
    if ax <= lo:
        return x, 1.0
    if ax >= bound + blend:
        return sg * bound, 0.0
    d = ax - lo
    return sg * (ax - d * d / (4.0 * blend)), 1.0 - d / (2.0 * blend)


@njit(cache=True)
def normal_law_nb(
    pen: float, pen_rate: float, kn: float, cn: float, ramp: float, blend: float
) -> tuple[float, float, float]:
    """Compliant normal force N (N) and its partials dN/dpen, dN/dpen_rate."""
    r, dr = damping_ramp_nb(pen, ramp)
    x = kn * pen + cn * r * pen_rate
    n, dn = smooth_max0_nb(x, blend)
    return n, dn * (kn + cn * dr * pen_rate), dn * cn * r


@njit(cache=True, inline="always")
def runner_law_nb(prm, k, nk, vlong, vlat):
    """Runner-ice law of runner end k at normal force nk (N) and sliding velocity (vlong,
    vlat) (m/s): (mu, N dmu/dN, dmu/dvlong, C_s, N dC_s/dN, bound of |C_s delta|).

    The longitudinal friction is -mu N sg(v_long) along the runner, the lateral one
    -sat(C_s delta) N across it (``forces_nb``). LAW_THESIS: mu and C_s are constants (thesis
    3.3, front/rear). LAW_BLADE: both scale with the load and the sliding speed,

        mu  = mu_ref  ((N + N_b) / (N_ref + N_b))^-e_N  (v / v_ref)^e_v,
        C_s = C_ref   ((N + N_b) / (N_ref + N_b))^-e_yN (v / v_ref)^-e_yv,

    |C_s delta| saturated at LAT_SAT (thesis) or BLADE_LAT_SAT (the runner skids);
    v = sqrt(v_long^2 + v_lat^2 + V_EPS^2), N_b the normal law's blend width (a lifted
    runner has a finite slope); the references and exponents are ``Prm`` slots (sources in
    ``core.provenance``).
    """
    front = k < 2
    if prm[Prm.LAW] == LAW_THESIS:
        mu = prm[Prm.MU_FRONT] if front else prm[Prm.MU_REAR]
        cs = prm[Prm.CS_FRONT] if front else prm[Prm.CS_REAR]
        return mu, 0.0, 0.0, cs, 0.0, prm[Prm.LAT_SAT]
    mu = prm[Prm.MU_FRONT] if front else prm[Prm.MU_REAR]
    cs = prm[Prm.BLADE_CS_FRONT] if front else prm[Prm.BLADE_CS_REAR]
    nb = prm[Prm.FORCE_BLEND]
    load = (max(nk, 0.0) + nb) / (prm[Prm.N_REF] + nb)
    share = max(nk, 0.0) / (max(nk, 0.0) + nb)  # N / (N + N_b): d ln(load) / d ln(N)
    v2 = vlong * vlong + vlat * vlat + prm[Prm.V_EPS] * prm[Prm.V_EPS]
    speed = np.sqrt(v2) / prm[Prm.V_REF]
    e_n, e_v = prm[Prm.MU_LOAD_EXP], prm[Prm.MU_SPEED_EXP]
    e_yn, e_yv = prm[Prm.LAT_LOAD_EXP], prm[Prm.LAT_SPEED_EXP]
    if e_n != 0.0:
        mu *= load ** (-e_n)
    if e_v != 0.0:
        mu *= speed**e_v
    if e_yn != 0.0:
        cs *= load ** (-e_yn)
    if e_yv != 0.0:
        cs *= speed ** (-e_yv)
    mu_n, mu_v, cs_n = -e_n * share * mu, e_v * mu * vlong / v2, -e_yn * share * cs
    return mu, mu_n, mu_v, cs, cs_n, prm[Prm.BLADE_LAT_SAT]


@njit(cache=True)
def drag_factor_nb(q, prm) -> float:
    """rho(z) C_D A / 2 (kg/m) at the altitude z = q[2] of the centre of mass."""
    return prm[Prm.DRAG] * np.exp(-prm[Prm.AIR_DECAY] * (q[2] - prm[Prm.AIR_Z_REF]))
