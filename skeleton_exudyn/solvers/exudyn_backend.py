"""The product backend: the sled model (``model/``) stepped by Exudyn's generalized-alpha.

Items: an Euler-parameter rigid body (NodeRigidBodyEP + ObjectRigidBody) and a one-coordinate
NodeGenericODE2 for alpha; every applied force (gravity, drag, friction, steering, frame
torsion and, for ``compliant``, the runner normal forces) in one ObjectGenericODE2 force user
function with a Jacobian user function; for ``bilateral`` the four runner constraints in one
ObjectConnectorCoordinateVector with constraint and Jacobian user functions. Each user
function is one compiled call on the model's work buffer (``model.entry_points.exudyn_*``; the
evaluation cache is in the buffer, the Jacobian is formed only in the Jacobian function).

Stepping is one ``SolveSteps`` per call at a fixed dt so that the steering inputs can change
every step; state, diagnostics and stop rules come from the compiled step record shared
with the reference solver (``SledStepperBase._finish_step``). Exudyn's renderer is never
started, it writes no files and its console output is off.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time

import numpy as np

from skeleton_exudyn.core.errors import SolverFailure
from skeleton_exudyn.core.params import SledParams
from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.core.stepping import SledState, StepDiagnostics
from skeleton_exudyn.model.entry_points import (
    OP_FORCE,
    OP_FORCE_JACOBIAN,
    OP_GAP_RATES,
    OP_GAPS,
    OP_KINEMATICS,
    sled_nb,
)
from skeleton_exudyn.model.rigidbody import quadratic_velocity, sled_mass_matrix
from skeleton_exudyn.model.start import initial_state
from skeleton_exudyn.solvers.base import SledStepperBase


@contextlib.contextmanager
def _quiet_stdio():
    """Silence C-level stdout/stderr for the block (Exudyn's solver set-up prints there)."""
    fds = []
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        devnull = os.open(os.devnull, os.O_WRONLY)
        for fd in (1, 2):
            fds.append((fd, os.dup(fd)))
            os.dup2(devnull, fd)
        os.close(devnull)
    except OSError:
        pass
    try:
        yield
    finally:
        for fd, saved in fds:
            os.dup2(saved, fd)
            os.close(saved)


class StepTimers:
    """Wall-clock seconds accumulated by a stepper built with ``timers=True`` (for
    ``skeleton bench``): ``solve`` (Exudyn's SolveSteps, user functions included),
    ``user_functions`` (inside the Python user functions, compiled kernels included),
    ``record`` (state, diagnostics and stop rules after the solve), call counts ``calls``."""

    def __init__(self) -> None:
        self.solve = self.user_functions = self.record = 0.0
        self.calls = 0
        self.steps = 0

    def as_dict(self) -> dict[str, float]:
        """Totals, s, and counts."""
        return {
            "solve": self.solve,
            "user_functions": self.user_functions,
            "record": self.record,
            "calls": float(self.calls),
            "steps": float(self.steps),
        }


class ExudynStepper(SledStepperBase):
    """One sled on one track surface, stepped by Exudyn (implements ``stepping.Stepper``).

    surface : track surface with a closest-point kernel.  params : SledParams.
    start : StartSpec.  solver : SolverSpec.  mesh : triangle mesh for the centroid mode.
    finish_station : m, not used for stopping here (the run loop stops at the finish).

    Friction in ``bilateral`` uses ``solver.friction_lambda``: "last_step" (default) = the
    multipliers of the previous step (read after each step), "iterate" = the current Newton
    iterate from ``mbs.systemData.GetAECoordinates()`` (zero at a step's first residual).
    Measured (``skeleton bench``): straight_incline 1.0 vs 4.0 Newton iterations per step,
    positions 1e-7 m apart after 5 s; banked_curve arc 3.0 vs 5.0 iterations per step,
    6e-5 m and at most 1.6 N of normal force apart after 5 s. The compliant contact has no
    lag: its friction uses the normal force of the same iterate.

    Known limitation: with ``bilateral`` contacts the runner-toe extension
    (``params.toe_per_alpha`` > 0) is unstable in a banked arc: the four constraints fix
    alpha to the surface's twist, the toe turns that into steering, and alpha runs away
    (left the track after 1.4 s at 25 m/s, R = 25 m). With toe 0 the arc is stable (roll
    within 1.1 degrees of the equilibrium of its path). With ``compliant`` contacts and the
    default toe the roll does not settle in the arc (entered at its start: 6 to 13 degrees
    rms, mean up to 10 degrees above equilibrium at 20-30 m/s); with toe 0 it settles
    within 1 degree.

    Stepping: one ``SolveSteps`` per call at fixed dt. A step Newton cannot take (an impact:
    the contact set cycles between two iterates) is redone from its start in 8, then 32
    sub-steps (``extra["step_retry"]``) before SolverFailure is raised.
    """

    backend = "exudyn"

    def __init__(
        self,
        surface,
        params: SledParams,
        start: StartSpec,
        solver: SolverSpec,
        *,
        mesh=None,
        finish_station: float | None = None,
        timers: bool = False,
        floor: bool = False,
    ) -> None:
        """timers : accumulate a StepTimers breakdown in ``self.timers`` (costs two clock
        reads per user-function call). floor : the same Exudyn system with user functions
        that return constant arrays (the start state's forces and constraint Jacobian):
        Exudyn's own cost per step, what the model cannot go below (``skeleton bench``)."""
        super().__init__(surface, params, start, solver, mesh=mesh, finish_station=finish_station)
        self.use_iterate = self.bilateral and solver.friction_lambda == "iterate"
        self.timers = StepTimers() if timers else None
        self.floor = floor
        self._m_alpha = 0.0
        self._m_hs = 0.0
        self._lam = np.zeros(4)  # normal force, + compression (last step)
        self._ref = np.zeros(8)
        self._t = 0.0
        self._retries = 0
        self._built = False

    # -- model ---------------------------------------------------------------
    def _user_functions(self, q0: np.ndarray, qd0: np.ndarray) -> tuple:
        """(force, force Jacobian, constraint, constraint Jacobian) user functions: one
        compiled call each on the model's work buffer (its evaluation cache lives there)."""
        compiled = self.model.compiled
        args = compiled.arguments
        if self.floor:
            self.model.set_inputs(0.0, 0.0, self._lam if self.bilateral else None)
            sled_nb(*args, tuple(q0 - self._ref), tuple(qd0), OP_FORCE, 0, 0.0, 0.0)
            sled_nb(*args, tuple(q0), tuple(qd0), OP_KINEMATICS, 0, 0.0, 0.0)
            fq, cj = compiled.force.copy(), compiled.constraint_jacobian.copy()
            fj, c0 = np.zeros((8, 8)), np.zeros(4)
            return (
                lambda mbs, t, item, q, q_t: fq,
                lambda mbs, t, item, q, q_t, f, f_t: fj,
                lambda mbs, t, item, q, q_t, vel: c0,
                lambda mbs, t, item, q, q_t, vel: cj,
            )
        ex_nb = sled_nb
        q_out, jac_out = compiled.force, compiled.force_jacobian
        c_out, cq_out = compiled.constraint_values, compiled.constraint_jacobian
        if self.use_iterate:
            model, index = self.model, self._ae_index

            def force(mbs, t, item, q, q_t):
                ae = mbs.systemData.GetAECoordinates()
                model.set_inputs(self._m_alpha, self._m_hs, -np.asarray(ae)[index])
                ex_nb(*args, tuple(q), tuple(q_t), OP_FORCE, 0, 0.0, 0.0)
                return q_out

            def force_jac(mbs, t, item, q, q_t, f, f_t):
                ae = mbs.systemData.GetAECoordinates()
                model.set_inputs(self._m_alpha, self._m_hs, -np.asarray(ae)[index])
                ex_nb(*args, tuple(q), tuple(q_t), OP_FORCE_JACOBIAN, 0, f, f_t)
                return jac_out

        else:

            def force(mbs, t, item, q, q_t):
                ex_nb(*args, tuple(q), tuple(q_t), OP_FORCE, 0, 0.0, 0.0)
                return q_out

            def force_jac(mbs, t, item, q, q_t, f, f_t):
                ex_nb(*args, tuple(q), tuple(q_t), OP_FORCE_JACOBIAN, 0, f, f_t)
                return jac_out

        def constraint(mbs, t, item, q, q_t, vel):
            ex_nb(*args, tuple(q), tuple(q_t), OP_GAP_RATES if vel else OP_GAPS, 0, 0.0, 0.0)
            return c_out

        def constraint_jac(mbs, t, item, q, q_t, vel):
            ex_nb(*args, tuple(q), tuple(q_t), OP_KINEMATICS, 0, 0.0, 0.0)
            return cq_out

        funcs = (force, force_jac, constraint, constraint_jac)
        if self.timers is not None:
            funcs = tuple(self._timed(f) for f in funcs)
        return funcs

    def _timed(self, fn):
        timers, clock = self.timers, time.perf_counter

        def timed(*a):
            t0 = clock()
            out = fn(*a)
            timers.user_functions += clock() - t0
            timers.calls += 1
            return out

        return timed

    def _build(self, q0: np.ndarray, qd0: np.ndarray) -> None:
        import exudyn as exu
        from exudyn.itemInterface import (
            MarkerNodeCoordinates,
            NodeGenericODE2,
            NodeRigidBodyEP,
            ObjectConnectorCoordinateVector,
            ObjectGenericODE2,
            ObjectRigidBody,
        )

        # Exudyn's warnings and progress text go to the console; off once for the process
        # (redirecting the file descriptors around every step cost about 11 us per step)
        exu.config.printToConsole = False
        p = self.params
        self.SC = exu.SystemContainer()
        mbs = self.mbs = self.SC.AddSystem()
        self._ref[:7] = q0[:7]
        self.model.set_reference(self._ref)
        n_rb = mbs.AddNode(
            NodeRigidBodyEP(referenceCoordinates=list(q0[:7]), initialVelocities=list(qd0[:7]))
        )
        n_al = mbs.AddNode(
            NodeGenericODE2(
                numberOfODE2Coordinates=1,
                referenceCoordinates=[0.0],
                initialCoordinates=[float(q0[7])],
                initialCoordinates_t=[float(qd0[7])],
            )
        )
        ix, iy, iz = p.inertia
        mbs.AddObject(
            ObjectRigidBody(mass=p.mass, inertia=[ix, iy, iz, 0.0, 0.0, 0.0], nodeNumber=n_rb)
        )
        # the rigid body carries its own mass matrix: the generic object adds only I_alpha
        mass = np.zeros((8, 8))
        mass[7, 7] = p.i_alpha
        force, force_jac, constraint, constraint_jac = self._uf = self._user_functions(q0, qd0)
        self.o_force = mbs.AddObject(
            ObjectGenericODE2(
                nodeNumbers=[n_rb, n_al],
                massMatrix=mass,
                forceUserFunction=force,
                jacobianUserFunction=(
                    0 if self.solver.extra.get("numerical_jacobian") else force_jac
                ),
            )
        )
        self.o_con = None
        if self.bilateral:
            m0 = mbs.AddMarker(MarkerNodeCoordinates(nodeNumber=n_rb))
            m1 = mbs.AddMarker(MarkerNodeCoordinates(nodeNumber=n_al))
            self.o_con = mbs.AddObject(
                ObjectConnectorCoordinateVector(
                    markerNumbers=[m0, m1],
                    scalingMarker0=np.zeros((4, 7)),
                    scalingMarker1=np.zeros((4, 1)),
                    constraintUserFunction=constraint,
                    jacobianUserFunction=constraint_jac,
                )
            )
        mbs.Assemble()
        if self.use_iterate:
            self._ae_index[:] = np.array(mbs.systemData.GetObjectLTGAE(self.o_con), dtype=int)
        self.n_rb, self.n_al = n_rb, n_al

        s = self.settings = exu.SimulationSettings()
        ti = s.timeIntegration
        ti.numberOfSteps = 1
        ti.endTime = self.dt
        ti.adaptiveStep = False
        ti.automaticStepSize = False
        ti.verboseMode = 0
        ti.generalizedAlpha.spectralRadius = float(self.solver.rho_inf)
        ti.generalizedAlpha.computeInitialAccelerations = False  # set in reset()
        ti.newton.relativeTolerance = float(self.solver.newton_tol)
        ti.newton.maxIterations = int(self.solver.max_iterations)
        ti.newton.useModifiedNewton = self.solver.newton == "modified"
        # Exudyn writes no files: no solution, sensor or restart file
        s.solution.file.write = False
        s.solution.sensors.active = False
        s.solution.restart.write = False
        s.linearSolver.solverType = exu.LinearSolverType.EXUdense
        self.exu = exu
        self.solver_obj = exu.MainSolverImplicitSecondOrder()
        self._built = True

    # -- state ---------------------------------------------------------------
    def _coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        sd = self.mbs.systemData
        q = np.array(sd.GetODE2Coordinates())  # rigid body (7) then alpha (1): node order
        q += self._ref
        qd = np.array(sd.GetODE2Coordinates_t())
        return q, qd

    def coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """Current (q, qd) (8,) each: centre of mass, Euler parameters, alpha; their rates."""
        return self._coordinates()

    # -- Stepper -------------------------------------------------------------
    def reset(self) -> tuple[SledState, StepDiagnostics]:
        """Build the Exudyn system at the corrected start state and return it."""
        q0, qd0 = initial_state(self.model, self.surface, self.start)
        self._t = 0.0
        self._m_alpha = self._m_hs = 0.0
        self._lam[:] = 0.0
        self.model.set_inputs(0.0, 0.0, self._lam if self.bilateral else None)
        acc0, lam0 = self._initial_accelerations(q0, qd0)
        if self.bilateral:
            self._lam[:] = lam0
        if self.use_iterate:
            self._ae_index = np.zeros(4, dtype=int)  # filled after Assemble
        self.model.set_inputs(0.0, 0.0, self._lam if self.bilateral else None)
        self._build(q0, qd0)
        self.mbs.systemData.SetODE2Coordinates_tt(list(acc0), self.exu.ConfigurationType.Initial)
        try:
            with _quiet_stdio():
                self.solver_obj.InitializeSolver(self.mbs, self.settings)
        except Exception as exc:  # Exudyn raises RuntimeError / its own types
            raise SolverFailure(f"Exudyn could not initialize: {exc}", 0.0) from exc
        self.model.reset_warm(q0)
        self.model.cm_query(q0)
        return self._finish_step(0.0, q0, qd0, 0, 0.0, {"step_retry": 0.0})

    def _initial_accelerations(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """Accelerations (8,) and runner normal forces (4,) of eq. 3.16 at the initial state.

        Exudyn cannot form the convective terms of user-function constraints, so its own
        initial accelerations would be inconsistent with them and generalized-alpha would
        start with a multiplier spike; these are handed to it instead. Bilateral: the
        friction's normal forces are iterated to a fixed point (three passes).
        """
        m, p = self.model, self.params
        mm = sled_mass_matrix(q[3:7], p.mass, np.asarray(p.inertia), p.i_alpha)
        rows = [np.concatenate([np.zeros(3), 2.0 * q[3:7], [0.0]])]
        rhs_c = [-2.0 * qd[3:7] @ qd[3:7]]
        if self.bilateral:
            _, cq = m.constraint(q)
            rows = list(cq) + rows
            rhs_c = list(-m.constraint_gamma(q, qd)) + rhs_c
        a = np.array(rows)
        na = len(rows)
        big = np.zeros((8 + na, 8 + na))
        big[:8, :8] = mm
        big[:8, 8:] = a.T
        big[8:, :8] = a
        lam = np.zeros(4)
        for _ in range(3 if self.bilateral else 1):
            rhs = np.zeros(8 + na)
            rhs[:8] = m.generalized_forces(q, qd, 0.0, 0.0, lam if self.bilateral else None)
            rhs[3:7] += quadratic_velocity(q[3:7], qd[3:7], np.asarray(p.inertia))
            rhs[8:] = rhs_c
            sol = np.linalg.lstsq(big, rhs, rcond=None)[0]
            if self.bilateral:
                # a supporting contact pushes along +n: the multiplier of C is negative
                lam = -sol[8:12]
        return sol[:8], lam

    def step(self, m_alpha: float, m_hs: float) -> tuple[SledState, StepDiagnostics]:
        """Advance by dt with M_alpha (N m, on alpha) and M_HS (N m, about body z')."""
        if not self._built:
            raise RuntimeError("call reset() before step()")
        self._m_alpha, self._m_hs = self._check_inputs(m_alpha, m_hs, self._t)
        model = self.model
        # the friction of a bilateral step uses the last step's normal forces
        model.set_inputs(self._m_alpha, self._m_hs, self._lam if self.bilateral else None)
        sol = self.solver_obj
        it = sol.it
        n0 = it.newtonStepsCount
        it.startTime = self._t
        it.endTime = self._t + self.dt
        t0 = time.perf_counter()
        state0 = self.mbs.systemData.GetSystemState()
        self._retries = 0
        ok = self._solve()
        if not ok:
            # an impact Newton cannot take in one step (the contact set cycles between two
            # iterates): redo the step from its start in 8, then 32 sub-steps
            for sub in (8, 32):
                self.mbs.systemData.SetSystemState(state0)
                it.maxStepSize = it.minStepSize = self.dt / sub
                it.startTime = self._t
                it.endTime = self._t + self.dt
                ok = self._solve()
                self._retries += 1
                if ok:
                    break
            it.maxStepSize = it.minStepSize = self.dt
        t1 = time.perf_counter()
        wall = t1 - t0
        if not ok:
            raise SolverFailure(
                f"Newton did not converge: {sol.GetErrorString()}", self._t, model.last_station()
            )
        self._t += self.dt
        q, qd = self._coordinates()
        if self.bilateral:
            lam_exu = self.mbs.GetObjectOutput(self.o_con, self.exu.OutputVariableType.Force)
            self._lam[:] = lam_exu
            np.negative(self._lam, out=self._lam)
            model.set_inputs(self._m_alpha, self._m_hs, self._lam)
        iters = int(it.newtonStepsCount - n0)
        out = self._finish_step(self._t, q, qd, iters, wall, {"step_retry": float(self._retries)})
        if self.timers is not None:
            self.timers.solve += wall
            self.timers.record += time.perf_counter() - t1
            self.timers.steps += 1
        return out

    # -- benchmark hooks (``skeleton bench``) ------------------------------------
    def force_kernel_us(self, reps: int = 2000) -> float:
        """Microseconds of one kinematics + force evaluation inside the compiled force
        function at the current state: the call's own overhead, measured on cache hits,
        taken off. The state is left as it was; the model's evaluation counter grows (read it
        before)."""
        sd = self.mbs.systemData
        q, qd = tuple(sd.GetODE2Coordinates()), tuple(sd.GetODE2Coordinates_t())
        args, model = self.model.compiled.arguments, self.model
        sled_nb(*args, q, qd, OP_FORCE, 0, 0.0, 0.0)
        t0 = time.perf_counter()
        for _ in range(reps):
            sled_nb(*args, q, qd, OP_FORCE, 0, 0.0, 0.0)
        hit = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(reps):
            model.invalidate()
            sled_nb(*args, q, qd, OP_FORCE, 0, 0.0, 0.0)
        miss = time.perf_counter() - t0
        return 1e6 * max(miss - hit, 0.0) / reps

    def solve_dynamic(self, steps: int, inputs) -> tuple[int, float]:
        """``steps`` steps from the reset state in one ``exu.SolveDynamic`` (no per-step
        record), the inputs ``inputs(t) -> (M_alpha, M_HS)`` read in a pre-step function:
        what stepping from Python costs on top of one solve. (pre-step calls, wall s)."""
        calls = 0

        def pre_step(mbs, t):
            nonlocal calls
            self.model.set_inputs(*inputs(t), self._lam if self.bilateral else None)
            calls += 1
            return True

        self.mbs.SetPreStepUserFunction(pre_step)
        ti = self.settings.timeIntegration
        ti.numberOfSteps = steps
        ti.endTime = steps * self.dt
        t0 = time.perf_counter()
        self.exu.SolveDynamic(
            self.mbs, self.settings, solverType=self.exu.DynamicSolverType.GeneralizedAlpha
        )
        return calls, time.perf_counter() - t0

    def _solve(self) -> bool:
        try:
            return self.solver_obj.SolveSteps(self.mbs, self.settings) is not False
        except Exception as exc:  # noqa: BLE001 - Exudyn raises plain RuntimeError
            if "onvergence" in str(exc) or "Newton" in str(exc):
                return False
            raise SolverFailure(
                f"Exudyn raised: {exc}", self._t, self.model.last_station()
            ) from exc
