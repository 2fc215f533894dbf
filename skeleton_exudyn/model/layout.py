"""Slot layouts of the kernels' flat arrays: the published contract of the compiled model.

Every flat float64 array the kernels share is laid out here, each slot named by one
``IntEnum`` (numba compiles a member to its integer constant): the parameter vector
(``Prm``), the per-contact and per-body-point scalars (``Sc``, ``Bs``), the work buffer's
blocks (``Wk``) with its control block (``Ctl``), the per-step record (``Rec``) and its power
channels (``Pw``). The solvers' compiled code reads the work buffer through the named views
at the end of this module, never by offset arithmetic of its own. The surface record a
closest-point query writes is the track builder's (``track_builder.surface.OUT_*``).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from numba import njit

from skeleton_exudyn.core.params import RUNNER_LAWS
from track_builder.surface import OUT_SIZE

NQ = 8  # generalized coordinates q = (x, y, z, e0, e1, e2, e3, alpha)


def block_layout(name: str, blocks: tuple[tuple[str, int], ...]) -> tuple[type[IntEnum], int]:
    """IntEnum of the start offsets of consecutive (name, size) blocks in one float64 buffer,
    and the buffer's size: the one place a buffer layout is written down."""
    offsets, o = [], 0
    for field, size in blocks:
        offsets.append((field, o))
        o += size
    return IntEnum(name, offsets), o


def slot_layout(name: str, fields: tuple[str, ...]) -> tuple[type[IntEnum], int]:
    """IntEnum of consecutive one-float slots ``fields`` and their count."""
    return block_layout(name, tuple((field, 1) for field in fields))


# Parameter vector of the kernels: one float64 slot per field, in this order. The one place
# the layout is defined; kernels and Python read a slot by name, ``prm[Prm.MASS]``. A new
# parameter is one row here and one entry in ``model.sled.param_vector`` (which refuses a
# vector with a field left unset).
PARAM_FIELDS: tuple[tuple[str, str], ...] = (
    ("MASS", "kg, athlete + sled"),
    ("G", "m/s^2, gravity"),
    ("IXX", "kg m^2, principal inertia about body x'"),
    ("IYY", "kg m^2, about body y'"),
    ("IZZ", "kg m^2, about body z'"),
    ("I_ALPHA", "kg m^2, runner twist alpha"),
    ("A", "m, runner half length"),
    ("B", "m, runner half spacing"),
    ("C", "m, runner depth below the centre of mass"),
    ("MU_FRONT", "Coulomb friction coefficient, front ends"),
    ("MU_REAR", "Coulomb friction coefficient, rear ends"),
    ("CS_FRONT", "cornering stiffness per rad of slip, front ends"),
    ("CS_REAR", "cornering stiffness per rad of slip, rear ends"),
    ("LAT_SAT", "bound of |C_s delta|"),
    ("DRAG", "kg/m, 0.5 rho C_D A at the altitude AIR_Z_REF"),
    ("AIR_Z_REF", "m, altitude of the reference air density"),
    ("AIR_DECAY", "1/m, the air density falls as exp(-AIR_DECAY (z - AIR_Z_REF))"),
    ("FRAME_K", "N m/rad, frame torsional stiffness on alpha"),
    ("FRAME_C", "N m s/rad, frame torsional damping on alpha"),
    ("TOE", "rad of runner steer per rad of twist"),
    ("CONTACT_K", "N/m, compliant runner contact stiffness"),
    ("CONTACT_C", "N s/m, compliant runner contact damping"),
    ("PEN_RAMP", "m, damping ramp-in depth"),
    ("FORCE_BLEND", "N, half width of the normal force's smooth max"),
    ("V_EPS", "m/s, speed scale of the smooth sign"),
    ("BUMPER_X", "m, body contact points: x' of the front pair (rear at -x)"),
    ("BUMPER_Y", "m, body contact points: half spacing"),
    ("BUMPER_Z", "m, body contact points: z' in frame B"),
    ("BUMPER_K", "N/m, body contact stiffness (0 = no body contact)"),
    ("BUMPER_C", "N s/m, body contact damping"),
    ("MU_BODY", "Coulomb friction coefficient of the body on ice"),
    ("TOE_FROM_INPUT", "share of the runner steer taken from the input's static twist"),
    ("STEER", "rad, static twist M_alpha / k_frame of the current input (set per evaluation)"),
    ("LAW", "runner-ice law: LAW_THESIS or LAW_BLADE (runner_law_nb)"),
    ("N_REF", "N, reference normal load per runner end of the blade law"),
    ("V_REF", "m/s, reference sliding speed of the blade law"),
    ("MU_LOAD_EXP", "blade law: mu ~ (N / N_ref)^-MU_LOAD_EXP"),
    ("MU_SPEED_EXP", "blade law: mu ~ (v / v_ref)^MU_SPEED_EXP"),
    ("BLADE_CS_FRONT", "blade law: lateral coefficient per rad of slip at N_ref, v_ref, front"),
    ("BLADE_CS_REAR", "blade law: the same, rear ends"),
    ("LAT_LOAD_EXP", "blade law: lateral coefficient ~ (N / N_ref)^-LAT_LOAD_EXP"),
    ("LAT_SPEED_EXP", "blade law: lateral coefficient ~ (v / v_ref)^-LAT_SPEED_EXP"),
    ("BLADE_LAT_SAT", "blade law: bound of |C_s delta| (the runner skids)"),
)
Prm = IntEnum("Prm", [(name, i) for i, (name, _) in enumerate(PARAM_FIELDS)])
Prm.__doc__ = "Slots of the kernels' parameter vector (``PARAM_FIELDS``: name, unit, meaning)."
N_PRM = len(PARAM_FIELDS)


def pack_params(values: dict) -> np.ndarray:
    """The parameter vector (N_PRM,) from {Prm field: value}; every field must be given."""
    missing = [f.name for f in Prm if f not in values]
    unknown = [k for k in values if not isinstance(k, Prm)]
    if missing or unknown:
        raise ValueError(f"parameter vector: missing fields {missing}, unknown keys {unknown}")
    prm = np.empty(N_PRM)
    for field, value in values.items():
        prm[field] = float(value)
    return prm


# Per-contact scalars (the S block, (4, N_SC)): gap (m, + above the ice), surface
# coordinates s, w, u (m), clamped at the wall top (1/0), slip angle (rad), sliding velocity
# along and across the runner (m/s), query iterations, penetration rate (m/s)
Sc, N_SC = slot_layout(
    "Sc", ("DIST", "S", "W", "U", "BEYOND", "DELTA", "VLONG", "VLAT", "ITER", "PEN_RATE")
)
Sc.__doc__ = "Slots of a runner end's contact scalars (rows of the work buffer's S block)."

# Per-body-point scalars (the BS block, (4, N_BS)): gap (m), penetration rate (m/s), normal
# force (N), clamped at the wall top (1/0), query iterations
Bs, N_BS = slot_layout("Bs", ("DIST", "PEN_RATE", "FORCE", "BEYOND", "ITER"))
Bs.__doc__ = "Slots of a body contact point's scalars (rows of the work buffer's BS block)."
N_BODY = 4  # body contact points: left-front, right-front, left-rear, right-rear

MODE_COMPLIANT, MODE_BILATERAL = 0, 1

# runner-ice laws (laws.runner_law_nb): the index of the name in core.params.RUNNER_LAWS
LAW_THESIS, LAW_BLADE = RUNNER_LAWS.index("thesis"), RUNNER_LAWS.index("blade")

SURF_SMOOTH, SURF_CENTROID = 0, 1  # surface query: bicubic closest point, nearest centroid


# Control block of the work buffer (one float each): the inputs of the current step, the
# modes, and the evaluation cache's state (the cache lives in the buffer, read by the kernels).
Ctl, N_CTL = block_layout(
    "Ctl",
    (
        ("M_ALPHA", 1),  # N m, steering moment on alpha
        ("M_HS", 1),  # N m, head moment about body z'
        ("CONTACT", 1),  # MODE_COMPLIANT or MODE_BILATERAL
        ("SURFACE", 1),  # SURF_SMOOTH or SURF_CENTROID
        ("KIN_OK", 1),  # 1: kinematics in the buffer belong to KEY
        ("FORCE_LEVEL", 1),  # forces evaluated at KEY: 0 none, 1 Q, 2 Q and Jacobians
        ("N_KIN", 1),  # kinematics evaluations so far
        ("N_FORCE", 1),  # force evaluations so far
        ("BODY_QUERIES", 1),  # body-point surface queries made
        ("BODY_SKIPS", 1),  # body-point queries skipped (point provably off the ice)
    ),
)

# The flat work buffer of the kernels (float64 offsets). The model's views, the Exudyn
# user functions' outputs and the per-step record all live here, so a kernel call passes
# one buffer instead of thirty arrays.
Wk, WORK_SIZE = block_layout(
    "Wk",
    (
        ("ROT", 9),
        ("GL", 12),
        ("P", 12),
        ("V", 12),
        ("N", 12),
        ("C", 12),
        ("T", 12),
        ("L", 12),
        ("J", 96),
        ("S", 4 * N_SC),
        ("QOUT", OUT_SIZE),  # the last surface query's record (track_builder.surface OUT_*)
        ("Q", 8),
        ("DQQ", 64),
        ("DQQD", 64),
        ("NF", 4),
        ("DNQ", 32),
        ("DNQD", 32),
        ("W", 32),
        ("CQ", 32),
        ("BP", 12),
        ("BV", 12),
        ("BN", 12),
        ("BJ", 96),
        ("BS", 4 * N_BS),
        ("PRM", N_PRM),  # parameter vector (Prm layout)
        ("CTL", N_CTL),  # control block (Ctl layout)
        ("LAM", 4),  # normal forces the bilateral friction uses, N
        ("WARM", 2 * (4 + N_BODY)),  # (s, w) starts of the runner ends, then the body points
        ("CM_WARM", 2),  # (s, w) start of the centre-of-mass query
        ("KEY", 2 * NQ),  # (q, qd) of the kinematics in the buffer
        ("REF", NQ),  # Exudyn's reference coordinates (its force function's q excludes them)
        ("QX", 2 * NQ),  # full (q, qd) of the current user-function call
        ("JAC", NQ * NQ),  # Exudyn's force Jacobian, fODE2 (-dQ/dq) + fODE2_t (-dQ/dqd)
        ("CVAL", 4),  # constraint values (or their velocity level) for Exudyn
        ("BREF", 4 * N_BODY),  # per body point: position (3) and gap at its last query
        ("CM", OUT_SIZE),  # surface record of the centre of mass (track_builder.surface OUT_*)
        ("CM_X", 3),  # the point that record belongs to, m
        ("REC", 48),  # the per-step record (Rec layout)
    ),
)

# dissipated power channels (W, >= 0: energy taken out of the sled; the input: work put in)
POWER_CHANNELS = (
    "drag",
    "runner_friction",
    "cornering_front",
    "cornering_rear",
    "body_friction",
    "damping_runners",
    "damping_body",
    "frame_damping",
    "input",
)
Pw, N_POWER = slot_layout("Pw", tuple(c.upper() for c in POWER_CHANNELS))
Pw.__doc__ = "Slots of the power channels (``POWER_CHANNELS``, the record's POWER block)."

# The per-step record written by sled_nb's OP_RECORD (offsets inside the REC block).
Rec, N_REC = block_layout(
    "Rec",
    (
        ("STOP", 1),  # STOP_* code, 0 = the step is fine
        ("STOP_VALUE", 1),  # contact number, tilt (deg) or centre-of-mass gap (m)
        ("OMEGA", 3),  # angular velocity in N, rad/s
        ("LAM", 4),  # runner normal forces, N (+ compression)
        ("DELTA", 4),  # slip angles, rad
        ("S", 1),  # station of the centre of mass, m
        ("U", 1),  # lateral coordinate of the centre of mass, m
        ("CONTACT_S", 4),
        ("CONTACT_U", 4),
        ("GAP", 4),  # runner gaps, m
        ("BEYOND", 4),  # 1.0 = closest point clamped at the wall top
        ("TENSION", 1),  # runners in tension
        ("QUERY_FAILURES", 1),  # runner queries that did not converge
        ("CM_GAP", 1),  # signed distance of the centre of mass from the surface, m
        ("WALL_FORCE", 1),  # sum of the body points' normal forces, N
        ("WALL_CONTACTS", 1),  # body points in contact
        ("ENERGY", 1),  # J
        ("POWER", N_POWER),  # W per POWER_CHANNELS entry (power_channels_nb)
    ),
)
assert N_REC <= 48

STOP_OK, STOP_NON_FINITE, STOP_BEYOND, STOP_OVERTURNED, STOP_CM_FAR = range(5)
MAX_CM_DISTANCE = 1.0  # m: centre of mass farther than this from the surface = left the track
MIN_UPRIGHT = 0.5  # cos of the largest angle between body z' and the surface normal (60 deg)


# ---------------------------------------------------------------- named views of the buffer
# The blocks of the work buffer as arrays of their shape (views: writes go to the buffer).
# The model's own kernels and the solvers' compiled code read the buffer only through these.


@njit(cache=True, inline="always")
def common_views(work):
    """prm, warm (8, 2), rot (3, 3), gl (3, 4) and the query record of the work buffer."""
    return (
        work[Wk.PRM : Wk.PRM + N_PRM],
        work[Wk.WARM : Wk.WARM + 2 * (4 + N_BODY)].reshape((4 + N_BODY, 2)),
        work[Wk.ROT : Wk.ROT + 9].reshape((3, 3)),
        work[Wk.GL : Wk.GL + 12].reshape((3, 4)),
        work[Wk.QOUT : Wk.QOUT + 20],
    )


@njit(cache=True, inline="always")
def rows3(work, offset):
    """The (4, 3) block of the work buffer at ``offset``."""
    return work[offset : offset + 12].reshape((4, 3))


@njit(cache=True, inline="always")
def runner_views(work):
    """P, V, N, C, T, L (4, 3), J (4, 3, 8), S (4, N_SC), Cq (4, 8) of the work buffer."""
    p, v, n, c = rows3(work, Wk.P), rows3(work, Wk.V), rows3(work, Wk.N), rows3(work, Wk.C)
    t, tl = rows3(work, Wk.T), rows3(work, Wk.L)
    j = work[Wk.J : Wk.J + 96].reshape((4, 3, 8))
    s = work[Wk.S : Wk.S + 4 * N_SC].reshape((4, N_SC))
    return p, v, n, c, t, tl, j, s, work[Wk.CQ : Wk.CQ + 32].reshape((4, 8))


@njit(cache=True, inline="always")
def body_views(work):
    """BP, BV, BN (4, 3), BJ (4, 3, 8), BS (4, N_BS), BREF (4, 4) of the work buffer."""
    bj = work[Wk.BJ : Wk.BJ + 96].reshape((4, 3, 8))
    bs = work[Wk.BS : Wk.BS + 4 * N_BS].reshape((4, N_BS))
    bref = work[Wk.BREF : Wk.BREF + 4 * N_BODY].reshape((N_BODY, 4))
    return rows3(work, Wk.BP), rows3(work, Wk.BV), rows3(work, Wk.BN), bj, bs, bref


@njit(cache=True)
def control(work):
    """The control block (N_CTL,) (``Ctl`` slots)."""
    return work[Wk.CTL : Wk.CTL + N_CTL]


@njit(cache=True)
def runner_scalars(work):
    """The runner ends' contact scalars S (4, N_SC) (``Sc`` slots)."""
    return work[Wk.S : Wk.S + 4 * N_SC].reshape((4, N_SC))


@njit(cache=True)
def constraint_jacobian(work):
    """The gaps' gradients C_q = n_k^T J_k (4, 8) of the last kinematics."""
    return work[Wk.CQ : Wk.CQ + 4 * NQ].reshape((4, NQ))


@njit(cache=True)
def generalized_force(work):
    """The applied generalized forces Q (8,) of the last force evaluation."""
    return work[Wk.Q : Wk.Q + NQ]


@njit(cache=True)
def force_jacobians(work):
    """dQ/dq and dQ/dqd (8, 8) of the last force evaluation (level 2)."""
    return (
        work[Wk.DQQ : Wk.DQQ + NQ * NQ].reshape((NQ, NQ)),
        work[Wk.DQQD : Wk.DQQD + NQ * NQ].reshape((NQ, NQ)),
    )


@njit(cache=True)
def friction_matrix(work):
    """W (8, 4) = dQ_friction / dN_k of the last force evaluation."""
    return work[Wk.W : Wk.W + 4 * NQ].reshape((NQ, 4))


@njit(cache=True)
def friction_normal_forces(work):
    """The normal forces (4,), N, the bilateral friction uses (the LAM block, an input)."""
    return work[Wk.LAM : Wk.LAM + 4]


@njit(cache=True)
def warm_starts(work):
    """The (s, w) starts of the surface queries, flat (2 (4 + N_BODY),): runner ends, then
    body points."""
    return work[Wk.WARM : Wk.WARM + 2 * (4 + N_BODY)]
