"""The hand-written reference solver for the sled: generalized-alpha (:mod:`.alpha`) on 3.16.

:class:`SledDAE` is the sled of the model as a ``DAEModel``, :class:`SledAlpha` the integrator
with the whole step compiled (:mod:`.reference_kernels`), :class:`ReferenceStepper` the
stepper the runs use. The algorithm, its parameters, convergence test and accuracy are
described in :mod:`.alpha`.
"""

from __future__ import annotations

import time

import numpy as np

from skeleton_exudyn.core.errors import SolverFailure
from skeleton_exudyn.core.params import G
from skeleton_exudyn.core.stepping import SledState, StepDiagnostics
from skeleton_exudyn.model.layout import N_BODY, N_BS, N_SC, POWER_CHANNELS, Bs, Sc, Wk
from skeleton_exudyn.model.rigidbody import N_COORDS
from skeleton_exudyn.model.sled import SledModel
from skeleton_exudyn.model.start import initial_state
from skeleton_exudyn.solvers import reference_kernels as rk
from skeleton_exudyn.solvers.alpha import (
    FLOOR_TOLERANCE,
    MAX_ITERATIONS,
    TOLERANCE,
    Evaluation,
    GeneralizedAlpha,
    StepReport,
    contiguous,
)
from skeleton_exudyn.solvers.alpha_kernels import (
    N_ALG,
    N_REPORT,
    NONFINITE_C,
    NONFINITE_RESIDUAL,
    NOT_CONVERGED,
    OK,
    PROJECTION,
    Alg,
    Rep,
)
from skeleton_exudyn.solvers.base import SledStepperBase

# substeps of a step in which a contact opens or closes (compliant contact; see
# ReferenceStepper.step); 1 turns the refinement off
EVENT_SUBSTEPS = 8
# the model's query starts, put back when a step is taken again: the runner ends' and body
# points' (s, w), the centre of mass's, the body points' last query
_QUERY_STATE = (
    slice(Wk.WARM, Wk.WARM + 2 * (4 + N_BODY)),
    slice(Wk.CM_WARM, Wk.CM_WARM + 2),
    slice(Wk.BREF, Wk.BREF + 4 * N_BODY),
)
# a refined step's diagnostics key -> the power it integrates
_POWER_KEYS = {f"work_{c}": f"power_{c}" for c in POWER_CHANNELS}

# ----------------------------------------------------------------------------- the sled


class SledDAE:
    """The sled of :class:`skeleton_exudyn.model.sled.SledModel` as a :class:`DAEModel`.

    Coordinates ``x = (p, e, alpha)`` (8,). ``bilateral``: constraints are the four runner
    gaps (m) and the Euler-parameter normalization; multiplier k of a gap is minus its
    normal force (``C_x^T lambda`` enters with a plus sign on the left, so a supporting
    runner has lambda < 0), and friction is ``W |lambda|``, written ``W diag(sgn lambda)
    lambda`` with the signs of the current iterate (step 2 of 3.5.1). ``compliant``: only the
    normalization is a constraint, the normal forces are in f. The inertia terms (mass matrix
    with the ``G_l^T I G_l`` block, quadratic velocity vector of eq. 3.14) come from
    :mod:`skeleton_exudyn.model.rigidbody`; every other force, the gaps and their Jacobians from
    the sled model's kernel. Both are evaluated in compiled code
    (:func:`reference_kernels.sled_evaluate_nb`), which the compiled step calls too. The
    steering moments ``m_alpha``, ``m_hs`` (N m) are set per step with :meth:`set_inputs`.
    dt (s): the integrator's step, over which the gaps' convective terms are differenced.
    ``settings`` is the compiled kernels' settings vector (``alpha_kernels.Alg`` slots), shared
    with the integrator.
    """

    n_coords = N_COORDS

    def __init__(self, model: SledModel, dt: float) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0, got {dt!r}")
        self.model, self.params = model, model.params
        self.bilateral = model.contact == "bilateral"
        self.n_constraints = 5 if self.bilateral else 1
        p = model.params
        self.settings = np.zeros(N_ALG)
        self.settings[Alg.BILATERAL] = float(self.bilateral)
        self.settings[Alg.H] = dt  # the gaps' convective term differences over one step
        self.settings[[Alg.MASS, Alg.IALPHA]] = p.mass, p.i_alpha
        self.settings[Alg.INERTIA : Alg.INERTIA + 3] = np.asarray(p.inertia, dtype=float)
        self.m_alpha = self.m_hs = 0.0
        compiled = model.compiled
        self._margs = compiled.surface, compiled.mesh, compiled.work

    def set_inputs(self, m_alpha: float, m_hs: float) -> None:
        """Steering moments of the next evaluations, N m (M_alpha on alpha, M_HS about z')."""
        self.m_alpha, self.m_hs = float(m_alpha), float(m_hs)
        self.model.set_inputs(self.m_alpha, self.m_hs)

    def kernel_arguments(self) -> tuple:
        """(surface arrays, packed mesh arrays, work buffer): how compiled code calls the model."""
        return self._margs

    def constraints(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gaps (m) and normalization, with their Jacobian (m, 8)."""
        c = np.empty(self.n_constraints)
        cx = np.empty((self.n_constraints, N_COORDS))
        rk.sled_constraints_nb(*self._margs, self.bilateral, contiguous(x), c, cx)
        return c, cx

    def normal_forces(self, lam: np.ndarray) -> np.ndarray:
        """Runner normal forces (4,) of the multipliers, N (+ compression)."""
        return -np.asarray(lam[:4])

    def evaluate(self, t: float, x: np.ndarray, xd: np.ndarray, lam: np.ndarray) -> Evaluation:
        """Terms of 3.16 at (x, xd) with the multipliers ``lam`` of the current iterate."""
        n, m = N_COORDS, self.n_constraints
        mass, fx, fxd = np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
        f, conv, w = np.empty(n), np.empty(m), np.empty((n, m))
        x, xd = contiguous(x), contiguous(xd)
        rk.sled_evaluate_nb(
            *self._margs, self.settings, x, xd, contiguous(lam), mass, f, fx, fxd, conv, w
        )
        _, cx = self.constraints(x)
        return Evaluation(mass, f, fx, fxd, cx, conv, w)


class SledAlpha(GeneralizedAlpha):
    """:class:`GeneralizedAlpha` for the sled with the whole step compiled
    (:func:`reference_kernels.sled_step_nb`); same settings, same algorithm."""

    def __init__(self, model: SledDAE, dt: float, rho_inf: float = 0.0, **kw) -> None:
        super().__init__(model, dt, rho_inf, **kw)
        settings = model.settings
        algo = self._prm_a
        keep = [Alg.BILATERAL, Alg.MASS, Alg.IALPHA, *range(Alg.INERTIA, Alg.INERTIA + 3)]
        algo[keep] = settings[keep]
        model.settings = self._prm_a = algo  # one vector for the model and the algorithm
        self._hist = np.zeros(self.max_iterations + 1)
        self._report = np.zeros(N_REPORT)

    def set_step(self, dt: float) -> None:
        """Step size of the following steps, s (the Newmark expansions' h; the step-n terms
        of 3.19 do not depend on it, so the step size may change between any two steps)."""
        self.dt = float(dt)
        self._prm_a[Alg.H] = self.dt

    def snapshot(self) -> tuple:
        """The integrator's state (t, x, x_dot, x_ddot, lambda, step-n terms), copies."""
        old = self._old.copy()
        return self.t, self.x.copy(), self.xd.copy(), self.xdd.copy(), self.lam.copy(), old

    def restore(self, snap: tuple) -> None:
        """Back to a :meth:`snapshot`."""
        self.t, x, xd, xdd, lam, old = snap
        self.x, self.xd, self.xdd, self.lam = x.copy(), xd.copy(), xdd.copy(), lam.copy()
        self._old[:] = old

    def step(self) -> tuple[StepReport, None]:
        """Advance by dt; raise :class:`SolverFailure` when Newton does not converge."""
        dae: SledDAE = self.model
        x, xd, xdd, lam = self.x.copy(), self.xd.copy(), self.xdd.copy(), self.lam.copy()
        code = rk.sled_step_nb(
            *dae.kernel_arguments(), self._prm_a, self._old, x, xd, xdd, lam, self._hist,
            self._report,
        )  # fmt: skip
        rep = self._report
        k = int(rep[Rep.ITER])
        self.residuals = self._hist[: k + 1].tolist()
        t1 = self.t + self.dt
        if code != OK:
            raise SolverFailure(_failure_message(code, k, float(rep[Rep.RES]), self), t1)
        self.t, self.x, self.xd, self.xdd, self.lam = t1, x, xd, xdd, lam
        report = StepReport(
            k,
            float(rep[Rep.RES]),
            int(rep[Rep.PROJ]),
            rep[Rep.FLOOR] > 0.5,
            int(rep[Rep.FD]),
        )
        return report, None


def _failure_message(code: int, k: int, res: float, integ: GeneralizedAlpha) -> str:
    if code == NOT_CONVERGED:
        return (
            f"Newton did not converge in {integ.max_iterations} iterations "
            f"(scaled residual {res:.3g} > {integ.tol:g})"
        )
    if code == NONFINITE_RESIDUAL:
        return f"non-finite residual in Newton iteration {k}"
    if code == NONFINITE_C:
        return "constraint value is not finite"
    if code == PROJECTION:
        return (
            f"position correction did not reach max |C| <= {integ.position_tol:g} in "
            f"{integ.max_projections} Gauss-Newton iterations"
        )
    return "singular iteration matrix or non-finite correction"


class ReferenceStepper(SledStepperBase):
    """One sled on one track stepped by :class:`GeneralizedAlpha` (``stepping.Stepper``).

    The constructor of :class:`SledStepperBase` (the set-up of its own in ``_setup``):
    surface : track surface with a closest-point kernel.  params : SledParams.
    start : StartSpec.  solver : SolverSpec (dt, rho_inf, contact, surface, contact law).
    mesh : triangle mesh for the centroid mode.  finish_station : m (the run loop stops).
    The thesis's tolerance 1e-12 and k_max = 20 are used; ``solver.extra`` may set
    ``reference_tol``, ``reference_max_iterations``, ``reference_floor_tol``,
    ``reference_position_tol``, ``reference_weighting`` ("thesis" or "consistent", see
    :class:`GeneralizedAlpha`) and ``reference_event_substeps`` (the event refinement's
    substeps, EVENT_SUBSTEPS; 1 turns it off; see :meth:`step`).
    """

    backend = "reference"

    def _setup(self) -> None:
        self.dae = SledDAE(self.model, self.dt)
        extra = dict(self.solver.extra or {})
        self.integrator = SledAlpha(
            self.dae,
            self.dt,
            self.solver.rho_inf,
            tol=float(extra.get("reference_tol", TOLERANCE)),
            max_iterations=int(extra.get("reference_max_iterations", MAX_ITERATIONS)),
            position_tol=float(extra.get("reference_position_tol", 1e-12)),
            weighting=str(extra.get("reference_weighting", "thesis")),
            floor_tol=float(extra.get("reference_floor_tol", FLOOR_TOLERANCE)),
        )
        self.event_substeps = int(extra.get("reference_event_substeps", EVENT_SUBSTEPS))
        # bilateral gaps stay closed: no touchdowns to refine
        self._refine = self.event_substeps > 1 and not self.dae.bilateral
        work = self.model.compiled.work
        self._runner_gap = work[Wk.S : Wk.S + 4 * N_SC].reshape(4, N_SC)[:, Sc.DIST]
        self._body_gap = work[Wk.BS : Wk.BS + N_BODY * N_BS].reshape(N_BODY, N_BS)[:, Bs.DIST]
        self._contacts = np.zeros(4 + N_BODY, dtype=bool)
        self._hold_steps = int(np.ceil(self.contact_period() / self.dt - 1e-9))
        self._hold = 0  # steps still to refine after the last touchdown
        self.refined_steps = 0  # steps taken again as substeps
        self._ready = False

    def reset(self) -> tuple[SledState, StepDiagnostics]:
        """Corrected start state (section 4.3.1) with x_ddot_0, lambda_0 from eq. 3.16."""
        q0, qd0 = initial_state(self.model, self.surface, self.start)
        self.model.reset_warm(q0)
        self.dae.set_inputs(0.0, 0.0)
        guess = np.zeros(self.dae.n_constraints)
        if self.dae.bilateral:
            guess[:4] = -0.25 * self.params.mass * G  # supporting runners: lambda < 0
        try:
            self.integrator.initialize(0.0, q0, qd0, guess)
        except SolverFailure as exc:
            raise SolverFailure(f"initial accelerations: {exc}", 0.0, self.start.station) from exc
        self._contacts = self._contact_state()
        self.refined_steps = self._hold = 0
        self._ready = True
        self.last_report = StepReport(0, 0.0, 0)
        return self._finish(self.last_report, 0.0)

    def step(self, m_alpha: float, m_hs: float) -> tuple[SledState, StepDiagnostics]:
        """Advance by dt with M_alpha (N m, on alpha) and M_HS (N m, about body z').

        Event refinement (compliant contact, ``event_substeps`` > 1): a step in which a
        runner end or body point touches down or lifts off (the sign of its gap differs
        between the step's ends), or whose Newton iteration fails, is taken again from its
        start as ``event_substeps`` steps of dt / event_substeps (:meth:`_refined_step`), and
        so are the steps of one contact period (:meth:`contact_period`) after a touchdown,
        while dt does not resolve the contact's oscillation either (the main descent's sled:
        6.4 steps of 0.01 s a period; with the touchdown steps alone refined, the steps
        after them left -541 J over the descent). Log rows stay at dt; a step without
        events is the plain step, bit for bit. Why: at dt = 0.01 each unresolved landing of
        the main descent left ~30 J that no force did (+637 J, 1.5 % of the dissipated
        energy, second order in dt); refined, the same descent closes to 0.2 %.
        """
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        ma, mh = self._check_inputs(m_alpha, m_hs, self.integrator.t)
        self.dae.set_inputs(ma, mh)
        t0 = time.perf_counter()
        snap = self._save() if self._refine else None
        work = contacts = None
        try:
            if snap is not None and self._hold > 0:
                # within a contact period after a touchdown: the contact's oscillation
                # needs the small step as much as the touchdown itself
                event, self._hold = True, self._hold - 1
            else:
                try:
                    report, _ = self.integrator.step()
                    if snap is not None:
                        contacts = self._contact_state()
                    event = contacts is not None and not np.array_equal(contacts, self._contacts)
                except SolverFailure:
                    if snap is None:
                        raise
                    event = True
            if event:
                report, work = self._refined_step(snap, ma, mh)
                contacts = None  # the refined step's end state, not the plain step's
            if snap is not None:
                if contacts is None:
                    contacts = self._contact_state()
                if np.any(contacts & ~self._contacts):  # a touchdown in this step
                    self._hold = self._hold_steps
                self._contacts = contacts
        except SolverFailure as exc:
            s = self.model.last_station()
            raise SolverFailure(str(exc).split(": ", 1)[-1], exc.t, s) from exc
        wall = time.perf_counter() - t0
        self.last_report = report
        return self._finish(report, wall, work)

    # -- event refinement ---------------------------------------------------------------
    def contact_period(self) -> float:
        """Period of a runner end's (or body point's) contact oscillation, s: 2 pi sqrt(m / 4 k)
        with a quarter of the sled's mass on the softer of the runner and body contacts."""
        k = self.solver.contact_stiffness
        if self.params.bumper_stiffness > 0.0:
            k = min(k, self.params.bumper_stiffness)
        return 2.0 * np.pi * np.sqrt(0.25 * self.params.mass / k)

    def _contact_state(self) -> np.ndarray:
        """(8,) bool: runner ends, then body points, in contact (gap < 0) at the model's
        last evaluation (after a step: its end state)."""
        return np.concatenate((self._runner_gap < 0.0, self._body_gap < 0.0))

    def _save(self) -> tuple:
        """Integrator state and the model's query starts at the step's start."""
        work = self.model.compiled.work
        return self.integrator.snapshot(), [work[sl].copy() for sl in _QUERY_STATE]

    def _refined_step(self, snap: tuple, ma: float, mh: float) -> tuple[StepReport, dict]:
        """The step again from its start as ``event_substeps`` equal substeps.

        Returns the combined report and the work of every power channel over the step
        (``work_<channel>``, J: the trapezoidal rule over the substeps' end powers, which
        the run's energy ledger uses instead of its trapezoid over the whole step; the
        powers change within the step where a contact opens or closes).
        """
        integ, model = self.integrator, self.model
        istate, query = snap
        integ.restore(istate)
        work_buf = model.compiled.work
        for sl, saved in zip(_QUERY_STATE, query, strict=True):
            work_buf[sl] = saved
        model.invalidate()
        t_end = istate[0] + self.dt
        n = self.event_substeps
        h = self.dt / n
        p0 = model.power_channels(integ.x, integ.xd, ma, mh)
        work = dict.fromkeys(_POWER_KEYS, 0.0)
        iterations = fd = 0
        res, at_floor = 0.0, False
        integ.set_step(h)
        try:
            for _ in range(n):
                rep, _ = integ.step()
                p1 = model.power_channels(integ.x, integ.xd, ma, mh)
                for key, pkey in _POWER_KEYS.items():
                    work[key] += 0.5 * h * (p0[pkey] + p1[pkey])
                p0 = p1
                iterations += rep.iterations
                fd += rep.fd_jacobians
                res, at_floor = max(res, rep.residual), at_floor or rep.at_floor
        finally:
            integ.set_step(self.dt)
            self.dae.set_inputs(ma, mh)
        integ.t = t_end  # the step's end on the scene's time grid, not a sum of substeps
        self.refined_steps += 1
        work["substeps"] = float(n)
        return StepReport(iterations, res, rep.projections, at_floor, fd), work

    @property
    def _t(self) -> float:
        return self.integrator.t

    def _finish(
        self, report: StepReport, wall: float, work: dict[str, float] | None = None
    ) -> tuple[SledState, StepDiagnostics]:
        """State and diagnostics at the integrator's state (the base's record and stop rules);
        ``work``: a refined step's channel work and substeps (:meth:`_refined_step`)."""
        it = self.integrator
        normal = self.dae.normal_forces(it.lam) if self.dae.bilateral else None
        self.model.set_inputs(self.dae.m_alpha, self.dae.m_hs, normal)
        extra = {
            "residual": report.residual,
            "projections": float(report.projections),
            "at_floor": float(report.at_floor),
            "fd_jacobians": float(report.fd_jacobians),
            "ep_lambda": float(it.lam[-1]),
        }
        if work:
            extra.update(work)
        return self._finish_step(
            it.t,
            np.ascontiguousarray(it.x),
            np.ascontiguousarray(it.xd),
            report.iterations,
            wall,
            extra,
        )
