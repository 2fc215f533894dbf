"""Generalized-alpha on an index-3 DAE (thesis section 3.5.1): the reference solver's integrator.

The integrator :class:`GeneralizedAlpha` solves, per step, the weighted residual 3.19 for
the unknowns ``(x_ddot_{n+1}, lambda_{n+1})`` with the Newmark expansions 3.17/3.18 giving
``x_{n+1}`` and ``x_dot_{n+1}``; after every Newton update the positions are corrected onto
``C(x) = 0`` by Gauss-Newton and the velocities onto ``C_x x_dot = 0`` in one step, both
with the Moore-Penrose pseudo-inverse ``C_x^+ = C_x^T (C_x C_x^T)^-1`` (full row rank).

Parameters from ``rho_inf`` (Chung & Hulbert 1993, eqs. 25, 17, 20):
``alpha_m = (2 rho - 1) / (rho + 1)``, ``alpha_f = rho / (rho + 1)``,
``gamma = 1/2 - alpha_m + alpha_f``, ``beta = (1 - alpha_m + alpha_f)^2 / 4``.
Sign convention: the paper weights ``a_{n+1-alpha_m} = (1 - alpha_m) a_{n+1} + alpha_m a_n``
and ``F_{n+1-alpha_f}`` alike, which is exactly how eq. 3.19 weights ``M x_ddot`` (by
alpha_m) and the forces, constraint forces and convective terms (by alpha_f); so the
paper's alpha_m, alpha_f enter 3.19 unchanged (rho_inf = 0: alpha_m = -1, alpha_f = 0,
gamma = 3/2, beta = 1; rho_inf = 1: the trapezoidal rule).

Newton iteration matrix: the one of step 5 of 3.5.1 plus the force Jacobians through the
Newmark expansions, ``(1 - alpha_f)(-f_x beta dt^2 - f_x_dot gamma dt)`` in the upper left
block (without them a compliant contact of 2.8e5 N/m makes the iteration diverge at
dt = 0.01). Geometric stiffness of the constraint forces is left out (quasi-Newton).
When a correction does not decrease the scaled residual (a runner end touching down or
lifting off between two iterates makes plain Newton cycle), the correction is halved, down
to 1/16, before a new one is computed; every residual evaluation counts as an iteration.
For the sled with bilateral contact, a correction that decreases the scaled residual by
less than half is followed by corrections with the finite-difference Jacobian of the whole
residual map (Newmark expansions, corrections and convective terms included): the iteration
matrix leaves out how the gaps' convective terms change with x, which is large where a
runner crosses a jump of the surface curvature (the track's sections are C1: up to 12 1/m
between neighbouring patches on the Park City floor-to-wall transitions).

The sled's step runs compiled (:class:`~.reference.SledAlpha`, :mod:`.reference_kernels`:
Newton loop, residual, corrections, model evaluation through the model's kernel); the generic
:class:`GeneralizedAlpha` shares its residual, iteration matrix, step-n terms and dense
solve. The gaps' convective terms ``(C_q x_dot)_q x_dot`` are the central difference of C_q
over the step's own displacement, ``+- dt x_dot``: second order in dt, and continuous across
the curvature jumps (see ``reference_kernels._gap_convective``).

Event refinement (:class:`~.reference.ReferenceStepper`): with compliant contacts a step in
which a contact opens or closes, and the steps of one contact period after a touchdown, are
taken as substeps of dt / 8 (:meth:`SledAlpha.set_step` between any two steps: the step-n
terms of 3.19 do not depend on h); the integrator itself is unchanged.

Accuracy: the algorithmic accelerations of generalized-alpha lag the true ones,
``x_ddot_{n+1} ~ x_ddot(t_{n+1} + (alpha_m - alpha_f) dt)`` (one whole step at rho_inf = 0).
3.19 multiplies them with ``M_{n+1}`` and ``M_n``, so when M depends on the configuration
(the Euler-parameter block of the sled) the residual carries an O(dt) error and rotations
converge with first order only; a constant M (pendulum in Cartesian coordinates, the
translations) keeps second order. ``weighting="consistent"`` evaluates M and C_x at the
instant the forces are weighted to and is second order throughout; the thesis form stays the
default because it is the algorithm being reproduced. Measured on the sled: Exudyn's
generalized-alpha at rho_inf = 0 gives the "consistent" numbers (banked-curve entry, 2.5 s:
6 um and 1.5e-4 deg apart), the thesis form differs by 3 mm and 0.07 deg at dt = 0.01 and
ten times less at dt = 0.001.

Convergence test (tolerance 1e-12, k_max = 20 as in the thesis), scaled: each block of the
residual (force rows, constraint rows) is divided by the size of the terms it sums, the
largest row of ``|M| |x_ddot| + |C_x^T - W| |lambda| + |f|`` (and of the step-n terms; for
the constraint rows ``|C_x| (|x_ddot| + |f| / diag M) + |convective|``, the second term
being the acceleration scale of the applied forces, since C_x x_ddot is near zero while the
sled slides along the ice), so the test is
``max |r| <= tol * (size of what was summed)``: unit-free, and 1e-12 stays about 5000 times
above the rounding floor of the sum whatever the force scale (1 N or 10 kN).
The sled's terms carry evaluation noise well above that (closest points on the spline
surface: normals to about 1e-12, so the convective term of the gaps to about 1e-9 m/s^2,
and the normal's rounding at 2 km from the origin; compliant normal forces
k_n * gap to about 1e-8 N), which puts the reachable scaled residual at 1e-11 .. 7e-8. An
iteration that has stopped improving (residual above half its best so far, after two
corrections at least) with a scaled residual at or below ``floor_tol`` (1e-6: 1e-5 m/s^2 in
the constraint rows, a few mN in the force rows of the sled) is accepted "at the noise
floor" and reported as such (``StepReport.at_floor``); anything else is iterated up to k_max
and then raises :class:`SolverFailure`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from skeleton_exudyn.core.errors import SolverFailure
from skeleton_exudyn.solvers import alpha_kernels as ak
from skeleton_exudyn.solvers.alpha_kernels import Alg

TOLERANCE = 1e-12
MAX_ITERATIONS = 20
FLOOR_TOLERANCE = 1e-6
MIN_DAMPING = 1.0 / 16.0  # smallest fraction of a Newton correction tried
WEIGHTINGS = ("thesis", "consistent")


@dataclass(frozen=True)
class AlphaParameters:
    """Generalized-alpha parameters in the Chung-Hulbert convention (see module docstring)."""

    alpha_m: float
    alpha_f: float
    beta: float
    gamma: float

    @classmethod
    def from_rho_inf(cls, rho_inf: float) -> AlphaParameters:
        """Parameters for spectral radius ``rho_inf`` in [0, 1] (eqs. 25, 17, 20)."""
        rho = float(rho_inf)
        if not 0.0 <= rho <= 1.0:
            raise ValueError(f"rho_inf must be in [0, 1], got {rho_inf!r}")
        am = (2.0 * rho - 1.0) / (rho + 1.0)
        af = rho / (rho + 1.0)
        return cls(am, af, 0.25 * (1.0 - am + af) ** 2, 0.5 - am + af)


@dataclass
class Evaluation:
    """Everything the integrator needs at one (t, x, x_dot, lambda); n coordinates, m constraints.

    mass : (n, n).  force : (n,) generalized forces without the lambda-linear ones (applied
    forces plus quadratic velocity terms).  force_x, force_xd : (n, n) their Jacobians.
    c_x : (m, n) constraint Jacobian.  convective : (m,) ``(C_x x_dot)_x x_dot``.
    w : (n, m) the thesis's W: forces linear in lambda are ``W lambda``, with the sign rule of
    step 2 already applied for the lambda given.
    """

    mass: np.ndarray
    force: np.ndarray
    force_x: np.ndarray
    force_xd: np.ndarray
    c_x: np.ndarray
    convective: np.ndarray
    w: np.ndarray


@runtime_checkable
class DAEModel(Protocol):
    """A constrained mechanical system ``M x_ddot + (C_x^T - W) lambda = f``, ``C(x) = 0``."""

    n_coords: int
    n_constraints: int

    def constraints(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """C (m,) and C_x (m, n) at positions x (n,)."""
        ...

    def evaluate(self, t: float, x: np.ndarray, xd: np.ndarray, lam: np.ndarray) -> Evaluation:
        """All terms of 3.16 at time t (s)."""
        ...


@dataclass
class StepReport:
    """What one step of the integrator did.

    iterations : Newton corrections (step 5 of 3.5.1) before the residual met the tolerance.
    residual : final scaled residual (see module docstring).
    projections : Gauss-Newton position corrections in the accepted iterate.
    at_floor : the step was accepted at the model's noise floor (``floor_tol``), not at tol.
    fd_jacobians : corrections made with the finite-difference Jacobian (sled, bilateral).
    """

    iterations: int
    residual: float
    projections: int
    at_floor: bool = False
    fd_jacobians: int = 0


class GeneralizedAlpha:
    """Generalized-alpha time stepping of a :class:`DAEModel` exactly as thesis 3.5.1.

    State after :meth:`initialize` / :meth:`step`: ``t`` (s), ``x``, ``xd``, ``xdd`` (n,),
    ``lam`` (m,). ``position_tol`` is the bound on max |C| of the Gauss-Newton correction
    (units of C). ``weighting``: "thesis" weights ``M x_ddot`` and ``C_x x_ddot`` as 3.19
    (``(1 - alpha_m) M_{n+1} x_ddot_{n+1} + alpha_m M_n x_ddot_n``); "consistent" weights the
    accelerations alone and evaluates M and C_x at the force instant,
    ``((1 - alpha_f) M_{n+1} + alpha_f M_n)((1 - alpha_m) x_ddot_{n+1} + alpha_m x_ddot_n)``.
    Both are the same for a constant M; for a configuration-dependent M (Euler parameters)
    only "consistent" keeps second order when rho_inf < 1 (module docstring).
    """

    def __init__(
        self,
        model: DAEModel,
        dt: float,
        rho_inf: float = 0.0,
        *,
        tol: float = TOLERANCE,
        max_iterations: int = MAX_ITERATIONS,
        position_tol: float = 1e-12,
        max_projections: int = 12,
        weighting: str = "thesis",
        floor_tol: float = FLOOR_TOLERANCE,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0, got {dt!r}")
        if not tol > 0:
            raise ValueError(f"tol must be > 0, got {tol!r}")
        if max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations!r}")
        if weighting not in WEIGHTINGS:
            raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
        self.model, self.dt, self.weighting = model, float(dt), weighting
        self.params = AlphaParameters.from_rho_inf(rho_inf)
        self.tol, self.max_iterations = float(tol), int(max_iterations)
        self.floor_tol = max(float(floor_tol), self.tol)
        self.position_tol, self.max_projections = float(position_tol), int(max_projections)
        self.n, self.m = int(model.n_coords), int(model.n_constraints)
        self._prm_a = algorithm_settings(self)
        self._old = np.zeros(ak.old_layout(self.n, self.m)[-1])
        self.t = 0.0
        self.x = self.xd = self.xdd = np.zeros(self.n)
        self.lam = np.zeros(self.m)
        self.residuals: list[float] = []  # scaled residual of each iterate of the last step
        # (force rows, constraint rows, their sizes) of the last iterate: where a residual sits
        self.last_rows: tuple[np.ndarray, np.ndarray, float, float] | None = None

    # -- constraint corrections (step 3) ------------------------------------------------
    def project_positions(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """Gauss-Newton onto C(x) = 0: returns corrected x, C_x there, corrections made."""
        if self.m == 0:
            return x, np.zeros((0, self.n)), 0
        for i in range(self.max_projections + 1):
            c, cx = self.model.constraints(x)
            if not np.all(np.isfinite(c)):
                raise SolverFailure("constraint value is not finite", self.t)
            if np.max(np.abs(c)) <= self.position_tol:
                return x, cx, i
            if i == self.max_projections:
                break
            x = x - cx.T @ _solve(cx @ cx.T, c, self.t)
        raise SolverFailure(
            f"position correction left max |C| = {np.max(np.abs(c)):.3g} after "
            f"{self.max_projections} Gauss-Newton iterations",
            self.t,
        )

    def project_velocities(self, xd: np.ndarray, cx: np.ndarray) -> np.ndarray:
        """One-step correction onto C_x x_dot = 0 with the pseudo-inverse of C_x."""
        if self.m == 0:
            return xd
        return xd - cx.T @ _solve(cx @ cx.T, cx @ xd, self.t)

    # -- start (eq. 3.16) ---------------------------------------------------------------
    def initialize(
        self, t0: float, x0: np.ndarray, xd0: np.ndarray, lam_guess: np.ndarray | None = None
    ) -> Evaluation:
        """Correct (x0, xd0) onto the constraints and solve 3.16 for x_ddot_0 and lambda_0.

        W depends on the signs of lambda (step 2), so 3.16 is re-solved until the signs
        used in W are those of the solution (at most 10 times).
        """
        self.t = float(t0)
        x, cx, _ = self.project_positions(np.array(x0, dtype=float))
        xd = self.project_velocities(np.array(xd0, dtype=float), cx)
        lam = np.zeros(self.m) if lam_guess is None else np.array(lam_guess, dtype=float)
        n = self.n
        for _ in range(10):
            ev = self.model.evaluate(self.t, x, xd, lam)
            a = np.zeros((n + self.m, n + self.m))
            a[:n, :n] = ev.mass
            a[:n, n:] = ev.c_x.T - ev.w
            a[n:, :n] = ev.c_x
            sol = _solve(a, np.concatenate([ev.force, -ev.convective]), self.t)
            new_lam = sol[n:]
            same = np.array_equal(np.signbit(new_lam), np.signbit(lam))
            lam = new_lam
            if same:
                break
        ev = self.model.evaluate(self.t, x, xd, lam)
        self.x, self.xd, self.xdd, self.lam = x, xd, sol[:n], lam
        self._store_old(ev)
        return ev

    def _store_old(self, ev: Evaluation) -> None:
        """Keep the step-n terms of 3.19 (fixed during the next step's iteration)."""
        self._ev_n, self._xdd_n = ev, self.xdd
        ak.store_old_nb(
            self._prm_a, ev.mass, ev.force, ev.c_x, ev.convective, ev.w, self.xdd, self.lam,
            self._old,
        )  # fmt: skip

    # -- one step (3.5.1 steps 1-6) -----------------------------------------------------
    def step(self) -> tuple[StepReport, Evaluation]:
        """Advance by dt; raise :class:`SolverFailure` when Newton does not converge."""
        h, p, n, m = self.dt, self.params, self.n, self.m
        t1 = self.t + h
        # step 1: initial guesses
        xdd, lam = self.xdd.copy(), self.lam.copy()
        x_pred = self.x + h * self.xd + h * h * (0.5 - p.beta) * self.xdd
        xd_pred = self.xd + h * (1.0 - p.gamma) * self.xdd
        a = np.zeros((n + m, n + m))
        r, sizes = np.empty(n + m), np.empty(2)
        mw, cw = np.empty((n, n)), np.empty((m, n))
        res, theta = np.inf, 1.0
        base: tuple[np.ndarray, np.ndarray, float] | None = None
        d = np.zeros(n + m)
        self.residuals = []
        for k in range(self.max_iterations + 1):
            # step 3: Newmark expansions 3.17/3.18, then the constraint corrections
            x, cx, nproj = self.project_positions(x_pred + p.beta * h * h * xdd)
            xd = self.project_velocities(xd_pred + p.gamma * h * xdd, cx)
            # step 2 (sign rule for mu and C_s) is applied by the model when it builds W
            ev = self.model.evaluate(t1, x, xd, lam)
            # step 4: residual of 3.19
            res = ak.residual_nb(
                self._prm_a, ev.mass, ev.force, contiguous(cx), ev.convective, ev.w, xdd, lam,
                self._old, r, mw, cw, sizes,
            )  # fmt: skip
            self.residuals.append(res)
            self.last_rows = (r[:n].copy(), r[n:].copy(), float(sizes[0]), float(sizes[1]))
            if not np.isfinite(res):
                raise SolverFailure(f"non-finite residual in Newton iteration {k}", t1)
            # converged; or stalled at the noise floor of the model's evaluations
            at_floor = (
                res > self.tol
                and k >= 2
                and res <= self.floor_tol
                and res > 0.5 * min(self.residuals[:-1])
            )
            if res <= self.tol or at_floor:
                self.t, self.x, self.xd, self.xdd, self.lam = t1, x, xd, xdd, lam
                self._store_old(ev)
                return StepReport(k, float(res), nproj, at_floor), ev
            if k == self.max_iterations:
                break
            if base is not None and res > base[2] and theta > MIN_DAMPING:
                # no decrease (a contact switching on or off between iterates): halve the
                # last correction instead of cycling between two states
                theta *= 0.5
                xdd, lam = base[0] + theta * d[:n], base[1] + theta * d[n:]
                continue
            # step 5: correction with the iteration matrix
            ak.matrix_nb(self._prm_a, ev.force_x, ev.force_xd, contiguous(cx), ev.w, mw, cw, a)
            d = _solve(a, -r, t1)
            base, theta = (xdd, lam, res), 1.0
            xdd = xdd + d[:n]
            lam = lam + d[n:]
        raise SolverFailure(
            f"Newton did not converge in {self.max_iterations} iterations "
            f"(scaled residual {res:.3g} > {self.tol:g})",
            t1,
        )


def algorithm_settings(integ: GeneralizedAlpha) -> np.ndarray:
    """The compiled kernels' settings vector (ak.N_ALG,) of an integrator."""
    p = integ.params
    prm = np.zeros(ak.N_ALG)
    prm[[Alg.AM, Alg.AF, Alg.BETA, Alg.GAMMA]] = p.alpha_m, p.alpha_f, p.beta, p.gamma
    prm[[Alg.H, Alg.TOL, Alg.FLOOR, Alg.KMAX]] = (
        integ.dt,
        integ.tol,
        integ.floor_tol,
        integ.max_iterations,
    )
    prm[[Alg.PTOL, Alg.PMAX]] = integ.position_tol, integ.max_projections
    prm[Alg.CONSISTENT] = float(integ.weighting == "consistent")
    prm[Alg.MIN_DAMP] = MIN_DAMPING
    return prm


def contiguous(a: np.ndarray) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (what the compiled kernels take)."""
    return np.ascontiguousarray(a, dtype=np.float64)


def _solve(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    out = np.empty_like(b, dtype=np.float64)
    if not ak.solve_nb(contiguous(a), contiguous(b), out):
        raise SolverFailure("singular iteration matrix or non-finite correction", t)
    return out
