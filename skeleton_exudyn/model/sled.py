"""The sled model on a track surface: contact kinematics, forces, Jacobians, energy (ch. 3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skeleton_exudyn.core.params import RUNNER_LAWS, G, SledParams
from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.model.kernels import (
    B_DIST,
    B_FORCE,
    FORCE_BLEND,
    MODE_BILATERAL,
    MODE_COMPLIANT,
    N_BODY,
    N_BS,
    N_CTL,
    N_POWER,
    N_PRM,
    N_REC,
    N_SC,
    NQ,
    PEN_RAMP,
    POWER_CHANNELS,
    S_BEYOND,
    S_DELTA,
    S_DIST,
    S_S,
    S_U,
    S_VLAT,
    S_VLONG,
    S_W,
    SX,
    SY,
    SZ,
    V_EPS,
    WORK_SIZE,
    Ctl,
    Prm,
    Rec,
    Wk,
    cm_query_nb,
    energy_nb,
    evaluate_nb,
    pack_params,
    point_query_nb,
    set_inputs_nb,
    step_record_nb,
    surface_arrays,
)
from track_builder.surface import OUT_NORMAL, OUT_POINT, OUT_S, OUT_TS, OUT_U, OUT_W

# ---------------------------------------------------------------- the model


@dataclass
class Contacts:
    """Kinematics of the four runner ends at one (q, qd); arrays (4, ...) in frame N.

    p, v : points (m) and velocities (m/s).  n : surface normals (out of the ice).
    c : closest surface points, m.  dist : signed gaps (p - c) . n, m (+ above the ice).
    J : (4, 3, 8) dp/dq.  t, l : runner and lateral directions in the tangent plane.
    delta : slip angles, rad.  v_long, v_lat : m/s.  s, w, u : surface coordinates, m.
    beyond : bool, the closest point was clamped at the wall top.
    """

    p: np.ndarray
    v: np.ndarray
    n: np.ndarray
    c: np.ndarray
    dist: np.ndarray
    J: np.ndarray
    t: np.ndarray
    l: np.ndarray
    delta: np.ndarray
    v_long: np.ndarray
    v_lat: np.ndarray
    s: np.ndarray
    w: np.ndarray
    u: np.ndarray
    beyond: np.ndarray


def param_vector(
    params: SledParams, contact_stiffness: float, contact_damping: float
) -> np.ndarray:
    """The kernels' parameter vector (N_PRM,) from SledParams and the contact law (SI)."""
    ixx, iyy, izz = params.inertia
    values = {
        Prm.MASS: params.mass,
        Prm.G: G,
        Prm.IXX: ixx,
        Prm.IYY: iyy,
        Prm.IZZ: izz,
        Prm.I_ALPHA: params.i_alpha,
        Prm.A: params.a,
        Prm.B: params.b,
        Prm.C: params.c,
        Prm.MU_FRONT: params.mu_front,
        Prm.MU_REAR: params.mu_rear,
        Prm.CS_FRONT: params.cs_front,
        Prm.CS_REAR: params.cs_rear,
        Prm.LAT_SAT: params.lateral_saturation,
        Prm.DRAG: 0.5 * params.cd * params.area * params.air_density,
        Prm.AIR_Z_REF: params.air_z_ref,
        Prm.AIR_DECAY: params.air_density_decay,
        Prm.FRAME_K: params.frame_stiffness,
        Prm.FRAME_C: params.frame_damping,
        Prm.TOE: params.toe_per_alpha,
        Prm.CONTACT_K: contact_stiffness,
        Prm.CONTACT_C: contact_damping,
        Prm.PEN_RAMP: PEN_RAMP,
        Prm.FORCE_BLEND: FORCE_BLEND,
        Prm.V_EPS: V_EPS,
        Prm.BUMPER_X: params.bumper_x,
        Prm.BUMPER_Y: params.bumper_y,
        Prm.BUMPER_Z: params.bumper_z,
        Prm.BUMPER_K: params.bumper_stiffness,
        Prm.BUMPER_C: params.bumper_damping,
        Prm.MU_BODY: params.mu_body,
        Prm.TOE_FROM_INPUT: params.toe_from_input,
        Prm.STEER: 0.0,
        Prm.LAW: RUNNER_LAWS.index(params.runner_law),
        Prm.N_REF: 0.25 * params.mass * G,
        Prm.V_REF: params.law_speed_ref,
        Prm.MU_LOAD_EXP: params.mu_load_exponent,
        Prm.MU_SPEED_EXP: params.mu_speed_exponent,
        Prm.BLADE_CS_FRONT: params.blade_cs_front,
        Prm.BLADE_CS_REAR: params.blade_cs_rear,
        Prm.LAT_LOAD_EXP: params.lateral_load_exponent,
        Prm.LAT_SPEED_EXP: params.lateral_speed_exponent,
        Prm.BLADE_LAT_SAT: params.blade_lateral_saturation,
    }
    return pack_params(values)


def body_points(params: SledParams, alpha: float = 0.0) -> np.ndarray:
    """Runner-end positions b_k(alpha) (4, 3) in frame B, m."""
    a, b, c = params.a, params.b, params.c
    return np.column_stack([SX * a * np.cos(alpha / 2), SY * b, -c + SZ * a * np.sin(alpha / 2)])


class SledModel:
    """The sled on one track surface: contact geometry, force laws, Jacobians, energy.

    params : SledParams.  surface : track surface with a closest-point kernel
    (``track_builder.surface.Surface``).  contact : "compliant" or "bilateral".
    surface_mode : "smooth" or "centroid" (needs ``mesh``).  contact_stiffness (N/m),
    contact_damping (N s/m): compliant law per runner end.

    Everything lives in one work buffer (``model.kernels.Wk`` layout) that the compiled
    kernels read and write; evaluations are cached there on (q, qd), so value and Jacobian
    calls at the same state share one kinematics evaluation. A solver sets the step's
    inputs (``set_inputs``) and calls the kernels with ``kernel_arguments``, or uses the
    methods below; the views the methods return are valid until the next evaluation.
    """

    nq: int = NQ

    def __init__(
        self,
        params: SledParams,
        surface,
        *,
        contact: str = "compliant",
        surface_mode: str = "smooth",
        contact_stiffness: float = SolverSpec.contact_stiffness,
        contact_damping: float = SolverSpec.contact_damping,
        mesh=None,
    ) -> None:
        if contact not in ("compliant", "bilateral"):
            raise ValueError(f"contact must be 'compliant' or 'bilateral', got {contact!r}")
        if surface_mode not in ("smooth", "centroid"):
            raise ValueError(f"surface_mode must be 'smooth' or 'centroid', got {surface_mode!r}")
        if not contact_stiffness > 0 or not contact_damping >= 0:
            raise ValueError("contact_stiffness must be > 0 and contact_damping >= 0")
        self.params, self.surface, self.mesh = params, surface, mesh
        self.contact, self.surface_mode = contact, surface_mode
        self.mode = MODE_COMPLIANT if contact == "compliant" else MODE_BILATERAL
        self.contact_stiffness, self.contact_damping = contact_stiffness, contact_damping
        sarr, marr, smode = surface_arrays(surface, mesh, surface_mode)
        self._work = wk = np.zeros(WORK_SIZE)

        def view(name: str, shape: tuple[int, ...]) -> np.ndarray:
            o = Wk[name]
            return wk[o : o + int(np.prod(shape))].reshape(shape)

        self.prm = view("PRM", (N_PRM,))
        self.prm[:] = param_vector(params, contact_stiffness, contact_damping)
        self._ctl = view("CTL", (N_CTL,))
        self._ctl[Ctl.CONTACT] = self.mode
        self._ctl[Ctl.SURFACE] = smode
        self.warm = view("WARM", (4 + N_BODY, 2))  # (s, w) starts: runner ends, then body points
        self._cm_warm = view("CM_WARM", (2,))
        self._lam = view("LAM", (4,))
        self._ref = view("REF", (NQ,))
        self._bref = view("BREF", (N_BODY, 4))
        self._bref[:, 3] = -1.0
        self._rot, self._gl = view("ROT", (3, 3)), view("GL", (3, 4))
        self._P, self._V, self._N = view("P", (4, 3)), view("V", (4, 3)), view("N", (4, 3))
        self._C, self._T, self._L = view("C", (4, 3)), view("T", (4, 3)), view("L", (4, 3))
        self._J, self._S = view("J", (4, 3, 8)), view("S", (4, N_SC))
        self._Q, self._dQq = view("Q", (8,)), view("DQQ", (8, 8))
        self._dQqd, self._Nf = view("DQQD", (8, 8)), view("NF", (4,))
        self._dNq, self._dNqd = view("DNQ", (4, 8)), view("DNQD", (4, 8))
        self._W, self._Cq = view("W", (8, 4)), view("CQ", (4, 8))
        self._BP, self._BS = view("BP", (4, 3)), view("BS", (4, N_BS))
        self._jac = view("JAC", (NQ, NQ))
        self._cval = view("CVAL", (4,))
        self._cm = view("CM", (20,))
        self._cm_x = view("CM_X", (3,))
        self._rec = view("REC", (N_REC,))
        self._key_q = view("KEY", (2 * NQ,))[:NQ]
        self._key_qd = view("KEY", (2 * NQ,))[NQ:]
        self._args = (*sarr, *marr, wk)
        self._sarr, self._marr, self._smode = sarr, marr, smode

    # -- the compiled interface ----------------------------------------------
    @property
    def kernel_arguments(self) -> tuple:
        """The leading arguments of every entry point of ``model.kernels`` (the surface's
        and mesh's arrays, then the work buffer): ``exudyn_force_nb(*args, q, qd)``."""
        return self._args

    @property
    def kernel_argument_groups(self) -> tuple[tuple, tuple, np.ndarray]:
        """The same arguments grouped for compiled callers: (the surface's five arrays, the
        packed mesh's two, the work buffer)."""
        return tuple(self._sarr), tuple(self._marr), self._work

    @property
    def kin_evaluations(self) -> int:
        """Kinematics evaluations (each four runner-end surface queries) so far."""
        return int(self._ctl[Ctl.N_KIN])

    @property
    def body_query_counts(self) -> tuple[int, int]:
        """(body-point surface queries made, skipped because the point was off the ice)."""
        return int(self._ctl[Ctl.BODY_QUERIES]), int(self._ctl[Ctl.BODY_SKIPS])

    def set_inputs(self, m_alpha: float, m_hs: float, lam: np.ndarray | None = None) -> None:
        """The step's inputs for every following evaluation: M_alpha, M_HS (N m) and, for
        the bilateral friction, the normal forces lam (4,), N (+ compression)."""
        if lam is not None:
            lam = np.ascontiguousarray(lam, dtype=np.float64)
            set_inputs_nb(self._work, float(m_alpha), float(m_hs), lam, True)
        else:
            bilateral = self.mode == MODE_BILATERAL
            set_inputs_nb(self._work, float(m_alpha), float(m_hs), _ZERO4, bilateral)

    def set_reference(self, ref: np.ndarray) -> None:
        """Reference coordinates (8,) the Exudyn force functions add to their q."""
        self._ref[:] = ref

    def invalidate(self) -> None:
        """Forget the cached evaluation (after the warm starts were changed from outside)."""
        self._ctl[Ctl.KIN_OK] = 0.0

    def step_record(self, q: np.ndarray, qd: np.ndarray) -> tuple[int, np.ndarray]:
        """The per-step record at the step's end state: (STOP_* code, record (N_REC,), a
        view in the ``model.kernels.Rec`` layout); the centre of mass's surface record is
        ``cm_record()`` afterwards."""
        code = step_record_nb(*self._args, q, qd)
        return int(code), self._rec

    def power_channels(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        m_alpha: float,
        m_hs: float,
        lam: np.ndarray | None = None,
    ) -> dict[str, float]:
        """Power of each non-conservative force at (q, qd) with these inputs, W, keyed
        ``power_<channel>`` (``POWER_CHANNELS``; >= 0 = dissipated, ``power_input`` = the
        athlete's work rate): the step record's POWER block, the one kernel the steppers'
        diagnostics use too. Sets the inputs (as :meth:`set_inputs`)."""
        self.set_inputs(float(m_alpha), float(m_hs), lam)
        q = np.ascontiguousarray(q, dtype=np.float64)
        qd = np.ascontiguousarray(qd, dtype=np.float64)
        _, rec = self.step_record(q, qd)
        power = rec[Rec.POWER : Rec.POWER + N_POWER]
        return {f"power_{c}": float(v) for c, v in zip(POWER_CHANNELS, power, strict=True)}

    def cm_record(self) -> tuple[np.ndarray, np.ndarray]:
        """Surface record (20,) of the centre of mass of the last step record or cm_query
        (``track_builder.surface`` OUT_* layout) and the point (3,) it belongs to, m
        (views)."""
        return self._cm, self._cm_x

    def last_station(self) -> float:
        """Station s (m) of the centre of mass at its last query."""
        return float(self._cm_warm[0])

    def exudyn_outputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Views the Exudyn kernels write: Q (8,), the force Jacobian (8, 8), constraint
        values (4,) and C_q (4, 8)."""
        return self._Q, self._jac, self._cval, self._Cq

    def force_terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Q (8,), dQ/dq, dQ/dqd (8, 8) and W (8, 4) of the last evaluation (views)."""
        return self._Q, self._dQq, self._dQqd, self._W

    # -- kinematics ---------------------------------------------------------
    def reset_warm(self, q: np.ndarray) -> None:
        """Start the contact and CM queries from the station of the centre of mass."""
        q = np.asarray(q, dtype=np.float64)
        s, w = self._start_guess(q[:3])
        self.warm[:, 0], self.warm[:, 1] = s, w
        self.warm[:4, 1] += SY * self.params.b
        self.warm[4:, 1] += SY * self.params.bumper_y
        self._cm_warm[:] = s, w
        self._bref[:, 3] = -1.0
        self.invalidate()

    def _start_guess(self, x: np.ndarray) -> tuple[float, float]:
        seed = getattr(self.surface, "seed", None)
        if seed is not None:
            sw = np.asarray(seed(np.asarray(x, dtype=np.float64).reshape(1, 3)))[0]
            return float(sw[0]), float(sw[1])
        grid = getattr(self.surface, "grid", None)
        if grid is None:
            return float(self._cm_warm[0]), float(self._cm_warm[1])
        d = np.linalg.norm(grid.points - x, axis=2)
        k, i = np.unravel_index(int(np.argmin(d)), d.shape)
        return float(grid.s[k]), float(grid.w[i])

    def _run(self, q, qd, level: int, match_qd: bool = True) -> None:
        q = np.ascontiguousarray(q, dtype=np.float64)
        qd = np.ascontiguousarray(qd, dtype=np.float64)
        evaluate_nb(*self._args, q, qd, level, match_qd)

    def evaluate(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        m_alpha: float = 0.0,
        m_hs: float = 0.0,
        lam: np.ndarray | None = None,
        want_jac: bool = True,
    ) -> None:
        """Evaluate kinematics and forces into the work buffer (cached on the inputs)."""
        ctl = self._ctl
        level = int(ctl[Ctl.FORCE_LEVEL])
        same = (
            ctl[Ctl.M_ALPHA] == m_alpha
            and ctl[Ctl.M_HS] == m_hs
            and (
                np.array_equal(self._lam, lam)
                if lam is not None
                else self.mode == MODE_COMPLIANT or not self._lam.any()
            )
        )
        self.set_inputs(m_alpha, m_hs, lam)
        if same:
            ctl[Ctl.FORCE_LEVEL] = level  # same inputs: the cached forces still hold
        self._run(q, qd, 2 if want_jac else 1)

    def contacts(self, q: np.ndarray, qd: np.ndarray) -> Contacts:
        """Contact kinematics (copies) at (q, qd); updates ``warm``."""
        self._run(q, qd, 0)
        S = self._S
        return Contacts(
            p=self._P.copy(),
            v=self._V.copy(),
            n=self._N.copy(),
            c=self._C.copy(),
            dist=S[:, S_DIST].copy(),
            J=self._J.copy(),
            t=self._T.copy(),
            l=self._L.copy(),
            delta=S[:, S_DELTA].copy(),
            v_long=S[:, S_VLONG].copy(),
            v_lat=S[:, S_VLAT].copy(),
            s=S[:, S_S].copy(),
            w=S[:, S_W].copy(),
            u=S[:, S_U].copy(),
            beyond=S[:, S_BEYOND] > 0.5,
        )

    def constraint(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gaps C (4,) in m and their gradient C_q (4, 8) = n_k^T J_k."""
        gap, cq = self.constraint_fast(q)
        return gap.copy(), cq.copy()

    def constraint_fast(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`constraint`, returning the internal buffers (valid until the next call).

        Reuses the cached kinematics when q matches (C and C_q do not depend on qd)."""
        self._run(q, _ZERO8, 0, match_qd=False)
        return self._S[:, S_DIST], self._Cq

    def constraint_gamma(self, q: np.ndarray, qd: np.ndarray, h: float = 1e-6) -> np.ndarray:
        """Convective term (C_q qd)_q qd (4,), m/s^2: central difference of C_q along qd."""
        q = np.asarray(q, dtype=np.float64)
        qd = np.asarray(qd, dtype=np.float64)
        warm = self.warm.copy()
        scale = h / max(1.0, float(np.linalg.norm(qd)))
        _, cp = self.constraint(q + scale * qd)
        self.warm[:] = warm
        _, cm = self.constraint(q - scale * qd)
        self.warm[:] = warm
        self.invalidate()
        return (cp - cm) @ qd / (2.0 * scale)

    # -- forces -------------------------------------------------------------
    def normal_forces(
        self, q: np.ndarray, qd: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Compliant normal forces N (4,) in N and dN/dq, dN/dqd (4, 8)."""
        if self.mode != MODE_COMPLIANT:
            raise ValueError("normal_forces is defined for the compliant contact only")
        self.evaluate(q, qd)
        return self._Nf.copy(), self._dNq.copy(), self._dNqd.copy()

    def generalized_forces(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        m_alpha: float,
        m_hs: float,
        lam: np.ndarray | None = None,
    ) -> np.ndarray:
        """All applied generalized forces Q (8,): N on x, y, z; N m on e and alpha.

        For ``bilateral`` the friction uses |lam| (4,), lam = normal force (+ compression).
        """
        self._check_lam(lam)
        self.evaluate(q, qd, m_alpha, m_hs, lam, want_jac=False)
        return self._Q.copy()

    def force_jacobians(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        m_alpha: float,
        m_hs: float,
        lam: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """dQ/dq and dQ/dqd (8, 8), main terms (no dJ/dq, dn/dq geometric terms)."""
        self._check_lam(lam)
        self.evaluate(q, qd, m_alpha, m_hs, lam)
        return self._dQq.copy(), self._dQqd.copy()

    def friction_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """W (8, 4) = dQ_friction / dN_k (thesis eq. 3.12), friction directions at (q, qd)."""
        self.evaluate(
            q, qd, 0.0, 0.0, _ONE4 if self.mode == MODE_BILATERAL else None, want_jac=False
        )
        return self._W.copy()

    def last_scalars(self) -> np.ndarray:
        """Per-contact scalars (4, N_SC) of the last kinematics evaluation (a view; S_* layout)."""
        return self._S

    def contact_normals(self) -> np.ndarray:
        """Surface normals (4, 3) at the runners' closest points, last evaluation (a view)."""
        return self._N

    def normal_force_values(self) -> np.ndarray:
        """Normal forces (4,) of the last evaluation, N (compliant law, or |lam|)."""
        return self._Nf.copy()

    def body_contact(self) -> dict[str, np.ndarray]:
        """Body contact points of the last evaluation (copies): ``points`` (4, 3) m in N,
        ``gap`` (4,) m (a lower bound for a point off the ice whose query was skipped),
        ``force`` (4,) N normal force (zero without body contact)."""
        bs = self._BS
        return {
            "points": self._BP.copy(),
            "gap": bs[:, B_DIST].copy(),
            "force": bs[:, B_FORCE].copy() if self.prm[Prm.BUMPER_K] > 0.0 else np.zeros(4),
        }

    def body_contact_extra(self) -> dict[str, float]:
        """Per-step diagnostics of the body contact (last evaluation): ``wall_force`` (sum
        of the body points' normal forces, N) and ``wall_contacts`` (points in contact)."""
        force = self.body_contact()["force"]
        return {
            "wall_force": float(force.sum()),
            "wall_contacts": float(np.count_nonzero(force > 0.0)),
        }

    def _check_lam(self, lam) -> None:
        if self.mode == MODE_BILATERAL and lam is None:
            raise ValueError("bilateral contact: pass lam (4,), the normal forces, N")

    # -- energy and stations -------------------------------------------------
    def energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Kinetic + gravity + frame spring (+ compliant contact spring) energy, J (z = 0)."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        qd = np.ascontiguousarray(qd, dtype=np.float64)
        if self.mode == MODE_COMPLIANT or self.prm[Prm.BUMPER_K] > 0.0:
            self._run(q, qd, 0)
        return float(energy_nb(q, qd, self.prm, self._S, self.mode, self._BS))

    def surface_point(self, x: np.ndarray, s0: float, w0: float) -> np.ndarray:
        """Closest-point query record (20,) of point x (3,) started at (s0, w0)."""
        out = np.zeros(20)
        point_query_nb(
            *self._sarr,
            *self._marr,
            self._smode,
            float(x[0]),
            float(x[1]),
            float(x[2]),
            float(s0),
            float(w0),
            out,
        )
        return out

    def cm_station(self, q: np.ndarray) -> tuple[float, float]:
        """Station s and lateral u (m) of the centre of mass projected on the surface."""
        out = self.cm_query(q)
        return float(out[OUT_S]), float(out[OUT_U])

    def cm_query(self, q: np.ndarray) -> np.ndarray:
        """Closest-point record (20,) of the centre of mass (warm-started; see the kernel)."""
        cm_query_nb(*self._args, float(q[0]), float(q[1]), float(q[2]))
        return self._cm.copy()

    def set_cm_warm(self, s: float, w: float) -> None:
        """Start the next centre-of-mass query at (s, w), m."""
        self._cm_warm[:] = s, w


_ZERO4 = np.zeros(4)
_ONE4 = np.ones(4)
_ZERO8 = np.zeros(8)


# ---------------------------------------------------------------- initial state


def static_gap(
    model: SledModel, normal: np.ndarray, speed: float = 0.0, kappa_s: float = 0.0
) -> float:
    """Gap (m, negative = penetration) of each runner end carrying a quarter of the normal
    load m (g n_z + v^2 kappa_s) (weight plus centripetal term of a path of normal
    curvature kappa_s, 1/m) for the compliant contact; 0 for bilateral."""
    if model.mode == MODE_BILATERAL:
        return 0.0
    load = model.params.mass * max(G * float(normal[2]) + speed * speed * kappa_s, 0.0) / 4.0
    return -load / model.contact_stiffness


def _track_rotation_rate(surface, s: float, w: float, speed: float) -> np.ndarray:
    """Angular velocity (3,) in N, rad/s, of the surface frame (t_s, t_w, n) carried along s
    at fixed w at ``speed`` m/s: what a sled following the track turns at."""
    if getattr(surface, "evaluate", None) is None:
        return np.zeros(3)
    h = 0.05
    ev = surface.evaluate(np.array([s - h, s + h]), np.array([w, w]))
    frames = [np.column_stack([ev.t_s[i], ev.t_w[i], ev.normal[i]]) for i in range(2)]
    rate = (frames[1] - frames[0]) / (2 * h) @ (0.5 * (frames[0] + frames[1])).T
    omega_s = 0.5 * np.array(
        [rate[2, 1] - rate[1, 2], rate[0, 2] - rate[2, 0], rate[1, 0] - rate[0, 1]]
    )
    ds_dt = speed / max(float(np.linalg.norm(ev.point[1] - ev.point[0]) / (2 * h)), 1e-9)
    return omega_s * ds_dt


def initial_state(model: SledModel, surface, start: StartSpec) -> tuple[np.ndarray, np.ndarray]:
    """Initial (q0, qd0) (8,) at ``start`` (StartSpec), section 4.3.1.

    The centre of mass is put c above the surface point at (start.station, start.lateral),
    body z' along the normal, x' along the track tangent turned by start.heading; a
    Gauss-Newton iteration (pseudo-inverse) moves q onto the contacts (bilateral: C = 0;
    compliant: the static penetration under weight and centripetal load) and the unit
    quaternion. The velocity, start.speed along the track tangent with the angular velocity
    of the track frame along s (zero on a straight, v / R about the curve axis in an arc),
    is projected (pseudo-inverse) onto C_q qd = 0, e . e_dot = 0.
    """
    if start.state is not None:
        return given_state(model, start.state)
    from skeleton_exudyn.model.kinematics import from_matrix, g_global

    evaluate = getattr(surface, "evaluate", None)
    grid = getattr(surface, "grid", None)
    w0 = start.lateral
    if evaluate is not None:
        w0 = surface.w_at_lateral(start.station, start.lateral)
        guess = np.asarray(evaluate(np.array([start.station]), np.array([w0])).point)[0]
    elif grid is not None:
        guess = grid.point_at(start.station, start.lateral)
    else:
        guess = np.array([start.station, start.lateral, 0.0])
    out = model.surface_point(guess, start.station, w0)
    c, n, ts = (
        out[OUT_POINT : OUT_POINT + 3],
        out[OUT_NORMAL : OUT_NORMAL + 3],
        out[OUT_TS : OUT_TS + 3],
    )
    ts = ts - (ts @ n) * n
    ts /= np.linalg.norm(ts)
    ys = np.cross(n, ts)
    ch, sh = np.cos(start.heading), np.sin(start.heading)
    xb = ch * ts + sh * ys
    yb = np.cross(n, xb)
    rot = np.column_stack([xb, yb, n])
    q = np.zeros(8)
    q[3:7] = from_matrix(rot)
    # normal curvature of the path along s from the smooth surface (the centroid lookup's
    # record holds a face index in that slot)
    kappa = (
        float(np.asarray(evaluate(np.array([out[OUT_S]]), np.array([out[OUT_W]])).kappa_s)[0])
        if evaluate is not None
        else 0.0
    )
    target = static_gap(model, n, start.speed, kappa)
    q[:3] = c + n * (model.params.c - target)
    model.reset_warm(q)
    model.set_cm_warm(out[OUT_S], out[OUT_W])
    for _ in range(30):
        dist, cq = model.constraint(q)
        e = q[3:7]
        r = np.concatenate([dist - target, [e @ e - 1.0]])
        if np.max(np.abs(r)) < 1e-12:
            break
        a = np.vstack([cq, np.concatenate([np.zeros(3), 2.0 * e, [0.0]])])
        q -= np.linalg.pinv(a) @ r
    else:
        raise ValueError(f"initial position did not converge at station {start.station} m")
    q[3:7] /= np.linalg.norm(q[3:7])
    # velocity along the track tangent at the centre of mass, projected
    outc = model.cm_query(q)
    tc = outc[6:9] - (outc[6:9] @ outc[3:6]) * outc[3:6]
    tc /= np.linalg.norm(tc)
    qd = np.zeros(8)
    qd[:3] = start.speed * tc
    omega = _track_rotation_rate(surface, float(outc[12]), float(outc[13]), start.speed)
    qd[3:7] = g_global(q[3:7]).T @ omega / 4.0
    _, cq = model.constraint(q)
    a = np.vstack([cq, np.concatenate([np.zeros(3), q[3:7], [0.0]])])
    qd -= np.linalg.pinv(a) @ (a @ qd)
    model.invalidate()
    return q, qd


def given_state(model: SledModel, state) -> tuple[np.ndarray, np.ndarray]:
    """(q0, qd0) (8,) of a given state (SledState: pos m, quat, vel m/s, omega rad/s in N,
    alpha rad, alpha_dot rad/s), e.g. interpolated from a run log.

    The quaternion is normalised and its rate made consistent with omega and e . e_dot = 0.
    Bilateral contacts: the position is moved onto C = 0 and the velocity projected onto
    C_q qd = 0 (pseudo-inverse, as in :func:`initial_state`), since an interpolated state is
    slightly off the constraints; a compliant state is used as it is (its penetration and
    normal velocity are part of the state).
    """
    from skeleton_exudyn.model.kinematics import g_global

    q = np.zeros(8)
    q[:3] = np.asarray(state.pos, dtype=float)
    e = np.asarray(state.quat, dtype=float)
    norm = float(np.linalg.norm(e))
    if not (np.all(np.isfinite(q[:3])) and np.isfinite(norm) and norm > 0.5):
        raise ValueError(f"given start state is not usable: pos {state.pos}, quat {state.quat}")
    q[3:7] = e / norm
    q[7] = float(state.alpha)
    qd = np.zeros(8)
    qd[:3] = np.asarray(state.vel, dtype=float)
    qd[3:7] = g_global(q[3:7]).T @ np.asarray(state.omega, dtype=float) / 4.0
    qd[7] = float(state.alpha_dot)
    model.reset_warm(q)
    model.cm_query(q)
    if model.mode == MODE_BILATERAL:
        for _ in range(30):
            dist, cq = model.constraint(q)
            r = np.concatenate([dist, [q[3:7] @ q[3:7] - 1.0]])
            if np.max(np.abs(r)) < 1e-12:
                break
            a = np.vstack([cq, np.concatenate([np.zeros(3), 2.0 * q[3:7], [0.0]])])
            q -= np.linalg.pinv(a) @ r
        else:
            raise ValueError("given start state could not be put on the runner constraints")
        q[3:7] /= np.linalg.norm(q[3:7])
        _, cq = model.constraint(q)
        a = np.vstack([cq, np.concatenate([np.zeros(3), q[3:7], [0.0]])])
        qd -= np.linalg.pinv(a) @ (a @ qd)
    model.invalidate()
    return q, qd
