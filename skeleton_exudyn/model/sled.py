"""The sled model on a track surface: contact kinematics, forces, Jacobians, energy (ch. 3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skeleton_exudyn.core.params import RUNNER_LAWS, G, SledParams
from skeleton_exudyn.core.specs import SolverSpec
from skeleton_exudyn.model.contact import SX, SY, SZ
from skeleton_exudyn.model.entry_points import (
    OP_EVALUATE,
    OP_KINEMATICS,
    OP_RECORD,
    point_query_nb,
    set_inputs_nb,
    sled_nb,
)
from skeleton_exudyn.model.forces import energy_nb
from skeleton_exudyn.model.laws import FORCE_BLEND, PEN_RAMP, V_EPS
from skeleton_exudyn.model.layout import (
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
    POWER_CHANNELS,
    WORK_SIZE,
    Bs,
    Ctl,
    Prm,
    Rec,
    Sc,
    Wk,
    pack_params,
)
from skeleton_exudyn.model.surface_access import surface_arrays
from track_builder.surface import OUT_S, OUT_SIZE, OUT_W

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


@dataclass(frozen=True)
class CompiledInterface:
    """How compiled code calls a :class:`SledModel`: the leading arguments of every entry
    point of ``model.entry_points`` and the views of the work buffer its callers read.

    arguments : the flat tuple (the surface's five arrays, the packed mesh's two, the work
        buffer): ``sled_nb(*arguments, q, qd, op, level, f, f_t)``.
    surface, mesh, work : the same three groups, for compiled callers that pass them on
        (the reference solver's kernels take ``(surface, mesh, work)``).
    force (8,), force_jacobian (8, 8), constraint_values (4,), constraint_jacobian (4, 8) :
        what the Exudyn entry points leave in the buffer: Q; fODE2 (-dQ/dq) + fODE2_t
        (-dQ/dqd); the gaps (m) or C_q qd (m/s); C_q. Views, valid until the next call.
    """

    arguments: tuple
    surface: tuple
    mesh: tuple
    work: np.ndarray
    force: np.ndarray
    force_jacobian: np.ndarray
    constraint_values: np.ndarray
    constraint_jacobian: np.ndarray

    def counters(self) -> dict[str, int]:
        """Evaluations so far: ``kinematics`` (each four runner-end surface queries),
        ``forces``, and the body points' surface queries ``body_queries`` made and
        ``body_skips`` skipped (the point was provably off the ice)."""
        ctl = self.work[Wk.CTL : Wk.CTL + N_CTL]
        return {
            "kinematics": int(ctl[Ctl.N_KIN]),
            "forces": int(ctl[Ctl.N_FORCE]),
            "body_queries": int(ctl[Ctl.BODY_QUERIES]),
            "body_skips": int(ctl[Ctl.BODY_SKIPS]),
        }


class SledModel:
    """The sled on one track surface: contact geometry, force laws, Jacobians, energy.

    params : SledParams.  surface : track surface with a closest-point kernel
    (``track_builder.surface.Surface``).  contact : "compliant" or "bilateral".
    surface_mode : "smooth" or "centroid" (needs ``mesh``).  contact_stiffness (N/m),
    contact_damping (N s/m): compliant law per runner end.

    Everything lives in one work buffer (``model.layout.Wk`` layout) that the compiled
    kernels read and write; evaluations are cached there on (q, qd), so value and Jacobian
    calls at the same state share one kinematics evaluation. A solver sets the step's
    inputs (``set_inputs``) and calls the entry points (``model.entry_points``) through
    ``compiled`` (a :class:`CompiledInterface`), or uses the methods below; the views the
    methods return are valid until the next evaluation.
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
        self._cm = view("CM", (OUT_SIZE,))
        self._cm_x = view("CM_X", (3,))
        self._rec = view("REC", (N_REC,))
        self._key_q = view("KEY", (2 * NQ,))[:NQ]
        self._key_qd = view("KEY", (2 * NQ,))[NQ:]
        self._args = (*sarr, *marr, wk)
        self._sarr, self._marr, self._smode = sarr, marr, smode
        self.compiled = CompiledInterface(
            arguments=self._args,
            surface=tuple(sarr),
            mesh=tuple(marr),
            work=wk,
            force=self._Q,
            force_jacobian=self._jac,
            constraint_values=self._cval,
            constraint_jacobian=self._Cq,
        )

    # -- inputs and the per-step record ---------------------------------------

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
        view in the ``model.layout.Rec`` layout); the centre of mass's surface record is
        ``cm_record()`` afterwards."""
        code = sled_nb(*self._args, _q8(q), _q8(qd), OP_RECORD, 0, 0.0, 0.0)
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
        """Surface record (OUT_SIZE,) of the centre of mass of the last step record or cm_query
        (``track_builder.surface`` OUT_* layout) and the point (3,) it belongs to, m
        (views)."""
        return self._cm, self._cm_x

    def last_station(self) -> float:
        """Station s (m) of the centre of mass at its last query."""
        return float(self._cm_warm[0])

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
        op = OP_EVALUATE if match_qd else OP_KINEMATICS  # OP_KINEMATICS: level 0
        sled_nb(*self._args, _q8(q), _q8(qd), op, level, 0.0, 0.0)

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
            dist=S[:, Sc.DIST].copy(),
            J=self._J.copy(),
            t=self._T.copy(),
            l=self._L.copy(),
            delta=S[:, Sc.DELTA].copy(),
            v_long=S[:, Sc.VLONG].copy(),
            v_lat=S[:, Sc.VLAT].copy(),
            s=S[:, Sc.S].copy(),
            w=S[:, Sc.W].copy(),
            u=S[:, Sc.U].copy(),
            beyond=S[:, Sc.BEYOND] > 0.5,
        )

    def constraint(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gaps C (4,) in m and their gradient C_q (4, 8) = n_k^T J_k."""
        gap, cq = self.constraint_fast(q)
        return gap.copy(), cq.copy()

    def constraint_fast(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`constraint`, returning the internal buffers (valid until the next call).

        Reuses the cached kinematics when q matches (C and C_q do not depend on qd)."""
        self._run(q, _ZERO8, 0, match_qd=False)
        return self._S[:, Sc.DIST], self._Cq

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
            "gap": bs[:, Bs.DIST].copy(),
            "force": bs[:, Bs.FORCE].copy() if self.prm[Prm.BUMPER_K] > 0.0 else np.zeros(4),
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

    def cm_query(self, q: np.ndarray) -> np.ndarray:
        """Closest-point record (20,) of the centre of mass (warm-started; see the kernel)."""
        # the step record's query (entry_points._cm_query), through the point query's entry
        # point (one compiled kernel fewer)
        x0, x1, x2 = float(q[0]), float(q[1]), float(q[2])
        s0, w0 = float(self._cm_warm[0]), float(self._cm_warm[1])
        point_query_nb(*self._sarr, *self._marr, self._smode, x0, x1, x2, s0, w0, self._cm)
        self._cm_warm[:] = self._cm[OUT_S], self._cm[OUT_W]
        self._cm_x[:] = x0, x1, x2
        return self._cm.copy()

    def set_cm_warm(self, s: float, w: float) -> None:
        """Start the next centre-of-mass query at (s, w), m."""
        self._cm_warm[:] = s, w


def _q8(q) -> tuple:
    """Coordinates as ``sled_nb`` takes them from every caller: a tuple of float64 (one
    compiled signature; Exudyn's user functions pass tuples)."""
    return tuple(np.asarray(q, dtype=np.float64).ravel())


_ZERO4 = np.zeros(4)
_ONE4 = np.ones(4)
_ZERO8 = np.zeros(8)
