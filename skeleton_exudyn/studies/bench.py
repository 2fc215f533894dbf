"""``skeleton bench``: what a step and the whole run loop cost, on both backends.

Headline (``descent``): the full Park City descent (``scenes/park_city_autopilot.toml``,
autopilot in the loop, the run log written as in ``skeleton run``) for each backend and
contact mode: microseconds per step and realtime factor of the stepping alone and of the
whole loop (inputs + stepping + log), wall clock and CPU time (the CPU time is what to
compare on a shared machine), Newton iterations per step, and for the Exudyn backend the
breakdown: the user functions (compiled kernels included) and the kernels alone, Exudyn's
own work, the per-step record (diagnostics and stop rules), autopilot and log. Exudyn's
floor: the same system with user functions that return constant arrays (what the model
cannot go below) and the ratio of the step to it. Start-up: a new process (warm numba
cache) from its start to the first step of the descent.

Further cases (``cases``): a straight (straight_incline), a curve (banked_curve, started in
its arc at the equilibrium wall height for 25 m/s) and the Park City start (35 m, 40 km/h),
each with the compliant and the bilateral runner contact and its floor. A shipped track
that is missing is replaced by the synthetic standard straight (``track_builder.synthetic``,
10 % down), and the output says so.

Steering authority: on the straight at 20 and 35 m/s, started 0.35 m right of the centre,
1 s of full positive input (M_alpha alone, M_HS alone, both) with the descent scenes' sled
(a = 0.35, runner steer from the input, body contact): mean yaw rate about the ice normal
over that second, rad/s, the lateral displacement against the same second without input,
m, and whether a body point touched the side wall.

``machine``: CPU model, cores, load average before and after, package versions: timings
from a loaded machine are noisy (take the minimum of repeated runs).

Every stepper is built by :func:`skeleton_exudyn.run.session.make_stepper` from a scene of
the case (the Exudyn options ``timers`` and ``floor`` passed through); the Exudyn-only
measures (one ``SolveDynamic``, the force kernel's cost) are the stepper's own benchmark
hooks.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from skeleton_exudyn.core.errors import PhysicsError
from skeleton_exudyn.core.params import G, SledParams
from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.run.runlog import RunLogWriter
from skeleton_exudyn.run.scene import SHIPPED_SCENES, Scene, load_scene
from skeleton_exudyn.run.session import (
    RunSession,
    load_scene_track,
    load_track,
    make_input,
    make_stepper,
    run_meta,
)
from skeleton_exudyn.run.versions import versions
from track_builder.surface import Surface
from track_builder.synthetic import standard_grid, straight_path

CURVE_SPEED = 25.0
CURVE_STATION = 150.0  # m, inside the banked_curve arc


@dataclass(frozen=True)
class SurfaceOnly:
    """A track that is a surface alone (no mesh, no finish): the synthetic straight."""

    surface: Surface
    mesh: None = None
    finish_station: float | None = None


@dataclass
class Case:
    """One bench case: a track (or a surface alone), a start and where the track came from."""

    name: str
    track: Any
    start: StartSpec
    note: str = ""

    @property
    def surface(self) -> Surface:
        return self.track.surface


def _synthetic_straight() -> SurfaceOnly:
    """The standard straight section, 800 m at 10 % down, when no shipped track is built."""
    return SurfaceOnly(Surface(standard_grid(1601, 0.5, straight_path(np.arctan(0.1)))))


def _cases() -> list[Case]:
    out: list[Case] = []
    specs = [
        ("straight", "straight_incline", StartSpec()),
        ("curve", "banked_curve", None),
        ("park_city_start", "park_city", StartSpec()),
    ]
    for label, name, start in specs:
        try:
            track = load_track(name, progress=True)
            note = f"track {name}"
        except Exception as exc:  # noqa: BLE001 - any failure to build: fall back, say so
            track = _synthetic_straight()
            note = f"track {name} not available ({type(exc).__name__}): synthetic straight"
            start = start or StartSpec()
        if start is None:
            bank = np.arctan(CURVE_SPEED**2 / (G * 25.0))
            start = StartSpec(
                station=CURVE_STATION,
                speed=CURVE_SPEED,
                lateral=track.surface.lateral_at_bank(CURVE_STATION, bank),
            )
        out.append(Case(label, track, start, note))
    return out


def _params(contact: str) -> SledParams:
    # with bilateral contacts the runner-toe coupling drives alpha away in curves (the four
    # constraints fix alpha, the toe then steers): bench it as the thesis does, without toe
    return SledParams() if contact == "compliant" else SledParams(toe_per_alpha=0.0)


def _stepper(
    backend: str,
    case: Case,
    contact: str,
    solver: SolverSpec | None = None,
    params: SledParams | None = None,
    start: StartSpec | None = None,
    **options: Any,
):
    """The case's stepper through the one :func:`make_stepper` (``options``: Exudyn's)."""
    solver = replace(solver or SolverSpec(contact=contact), backend=backend)
    scene = Scene(
        track=case.name,
        name=f"bench {case.name}",
        params=params or _params(contact),
        start=start or case.start,
        solver=solver,
    )
    return make_stepper(scene, case.track, **options)


def _measure(stepper, steps: int, progress=None) -> dict:
    """Run ``steps`` steps; per-step numbers (the first 5 steps warm caches, not counted)."""
    stepper.reset()
    for _ in range(5):
        stepper.step(0.0, 0.0)
    walls, solves, iters = [], [], []
    stop = None
    for _ in range(steps):
        t0 = time.perf_counter()
        try:
            _, diag = stepper.step(0.0, 0.0)
        except PhysicsError as exc:
            stop = exc.reason
            break
        walls.append(time.perf_counter() - t0)
        solves.append(diag.step_wall)
        iters.append(diag.iterations)
        if progress is not None:
            progress.update(1)
    n = len(walls)
    if n == 0:
        return {"steps": 0, "stop_reason": stop}
    wall = float(np.sum(walls))
    return {
        "steps": n,
        "us_per_step": 1e6 * wall / n,
        "solver_us_per_step": 1e6 * float(np.mean(solves)),
        "median_us_per_step": 1e6 * float(np.median(walls)),
        "iterations_per_step": float(np.mean(iters)),
        "realtime_factor": n * stepper.dt / wall,
        "stop_reason": stop,
    }


STEER_SPEEDS = (20.0, 35.0)  # m/s
STEER_LATERAL = -0.35  # m: start right of the centre, so the left turn has the floor's width
# the steering-authority rows measure the thesis runner law's authority, the one the chosen
# toe_per_alpha was set to (core.provenance); under the blade law's stiff runners the same
# full input turns the sled into the side wall within the second
DESCENT_SLED = SledParams(a=0.35, toe_from_input=1.0, bumper_stiffness=2.8e5, runner_law="thesis")


def _steering(case: Case, speed: float, params: SledParams = DESCENT_SLED) -> dict:
    """Yaw rate (rad/s) and lateral displacement (m) after 1 s of full input (see above)."""
    start = replace(case.start, speed=speed, lateral=STEER_LATERAL)
    inputs = {
        "none": (0.0, 0.0),
        "m_alpha": (params.m_alpha_max, 0.0),
        "m_hs": (0.0, params.m_hs_max),
        "both": (params.m_alpha_max, params.m_hs_max),
    }
    end = {}
    for name, (ma, mh) in inputs.items():
        st = _stepper("exudyn", case, "compliant", params=params, start=start)
        state, diag = st.reset()
        rates, wall = [], 0.0
        for _ in range(round(1.0 / st.dt)):
            state, diag = st.step(ma, mh)
            normal = case.surface.closest(state.pos[None, :]).normal[0]
            rates.append(float(state.omega @ normal))
            wall = max(wall, diag.extra.get("wall_force", 0.0))
        end[name] = (float(np.mean(rates)), diag.u, wall > 0.0)
    return {
        name: {
            "yaw_rate": end[name][0],
            "lateral": end[name][1] - end["none"][1],
            "wall_contact": end[name][2],
        }
        for name in ("m_alpha", "m_hs", "both")
    }


def _floor(case: Case, contact: str, steps: int) -> dict:
    """The same Exudyn system with constant user functions: Exudyn's own cost per step."""
    return _floor_of(_stepper("exudyn", case, contact, floor=True, timers=True), steps)


def _floor_of(st, steps: int) -> dict:
    """Exudyn's floor (a stepper built with ``floor=True, timers=True``): solver us per
    step, CPU us per step."""
    st.reset()
    c0 = time.process_time()
    for _ in range(steps):
        try:
            st.step(0.0, 0.0)
        except PhysicsError:
            break  # constant forces: the sled drifts off; the steps until then count
    n = max(st.timers.steps, 1)
    return {
        "steps": st.timers.steps,
        "solver_us_per_step": 1e6 * st.timers.solve / n,
        "cpu_us_per_step": 1e6 * (time.process_time() - c0) / n,
    }


def _solve_dynamic(case: Case, contact: str, steps: int) -> dict:
    """The alternative to one SolveSteps per step: one SolveDynamic over all steps with the
    inputs read in a pre-step function (no per-step diagnostics; what stepping from Python
    costs on top is the difference to the stepper's solver time)."""
    st = _stepper("exudyn", case, contact)
    st.reset()
    calls, wall = st.solve_dynamic(steps, lambda t: (0.0, 0.0))  # where live input is read
    return {
        "steps": calls,
        "solver_us_per_step": 1e6 * wall / steps,
        "realtime_factor": steps * st.dt / wall,
    }


def _profile(case: Case, contact: str) -> dict:
    """Where a step's time goes: model evaluations per step and the cost of one."""
    st = _stepper("exudyn", case, contact)
    st.reset()
    m = st.model
    n0 = m.compiled.counters()["kinematics"]
    for _ in range(50):
        st.step(0.0, 0.0)
    per_step = (m.compiled.counters()["kinematics"] - n0) / 50
    q, qd = st.coordinates()
    reps = 2000
    lam = m.normal_force_values() if st.bilateral else None
    t0 = time.perf_counter()
    for i in range(reps):
        qd[0] += 1e-12 * (1 if i % 2 else -1)  # a new state each call: no cache hit
        m.evaluate(q, qd, 0.0, 0.0, lam)
    evaluate_us = 1e6 * (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        m.cm_query(q)
    query_us = 1e6 * (time.perf_counter() - t0) / reps
    return {
        "model_evaluations_per_step": per_step,
        "evaluate_us": evaluate_us,
        "cm_query_us": query_us,
    }


def _friction_lambda(case: Case, steps: int) -> dict:
    """Bilateral friction with last step's multipliers vs the current Newton iterate."""
    out = {}
    for mode in ("last_step", "iterate"):
        solver = SolverSpec(contact="bilateral", friction_lambda=mode)
        st = _stepper("exudyn", case, "bilateral", solver)
        st.reset()
        iters, lam = [], []
        s = None
        try:
            for _ in range(steps):
                s, d = st.step(0.0, 0.0)
                iters.append(d.iterations)
                lam.append(d.lam)
        except PhysicsError as exc:
            out[mode] = {"stop_reason": exc.reason}
            continue
        out[mode] = {
            "speed": float(np.linalg.norm(s.vel)),
            "pos": s.pos.tolist(),
            "iterations_per_step": float(np.mean(iters)),
            "lam": np.array(lam),
        }
    if all("lam" in v for v in out.values()):
        a, b = out["last_step"], out["iterate"]
        out["speed_difference"] = abs(a["speed"] - b["speed"])
        out["position_difference"] = float(np.linalg.norm(np.subtract(a["pos"], b["pos"])))
        out["max_normal_force_difference"] = float(np.max(np.abs(a["lam"] - b["lam"])))
    for v in out.values():
        if isinstance(v, dict):
            v.pop("lam", None)
    return out


DESCENT_SCENE = SHIPPED_SCENES / "park_city_autopilot.toml"


def _machine() -> dict:
    """CPU model, cores, platform, package versions and load average."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        **versions(("python", "numpy", "numba", "exudyn", "skeleton")),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


def _descent(backend: str, contact: str, duration: float | None, folder: str) -> dict:
    """The descent scene run as ``skeleton run`` runs it (RunSession, log written), timed."""
    scene = load_scene(DESCENT_SCENE).with_overrides(
        backend=backend, contact=contact, duration=duration
    )
    track = load_scene_track(scene, progress=False)
    # the Exudyn stepper's breakdown of a step's time (StepTimers)
    stepper = make_stepper(scene, track, **({"timers": True} if backend == "exudyn" else {}))
    source = make_input(scene, track, stepper)
    writer = RunLogWriter(
        Path(folder) / f"{backend}_{contact}.npz", run_meta(scene, track, backend), force=True
    )
    session = RunSession(
        stepper,
        source,
        writer,
        scene.duration,
        track.finish_station if scene.stop.at_finish else None,
        scene.stop.max_gap,
    )
    c0 = time.process_time()
    while session.advance() is None:
        pass
    cpu = time.process_time() - c0
    arrays = writer.arrays()
    writer.close({"stop_reason": session.stop_reason})
    n = max(session.steps, 1)
    sim = float(session.state.t)
    out = {
        "steps": session.steps,
        "sim_time": sim,
        "stop_reason": session.stop_reason,
        "final_s": float(session.diag.s),
        "step_us": 1e6 * session.step_wall / n,
        "loop_us": 1e6 * session.loop_wall / n,
        "loop_cpu_us": 1e6 * cpu / n,
        "realtime_factor": sim / session.step_wall if session.step_wall > 0 else None,
        "loop_realtime_factor": sim / session.loop_wall if session.loop_wall > 0 else None,
        "iterations_per_step": float(np.mean(arrays["iterations"][1:])) if session.steps else 0.0,
        "breakdown_us": {
            "autopilot": 1e6 * session.input_wall / n,
            "stepping": 1e6 * session.step_wall / n,
            "log": 1e6 * session.log_wall / n,
        },
    }
    tm = getattr(stepper, "timers", None)
    if tm is not None and tm.steps:
        m = stepper.model
        # read before the kernel's own timing adds to the counter
        evals = m.compiled.counters()["kinematics"] / tm.steps
        kernel = stepper.force_kernel_us()
        out["breakdown_us"].update(
            {
                "user_functions": 1e6 * tm.user_functions / tm.steps,
                "kernel": evals * kernel,
                "exudyn": 1e6 * (tm.solve - tm.user_functions) / tm.steps,
                "diagnostics": 1e6 * tm.record / tm.steps,
            }
        )
        out["user_function_calls_per_step"] = tm.calls / tm.steps
        out["kernel_evaluations_per_step"] = evals
        out["kernel_us_per_evaluation"] = kernel
        counts = m.compiled.counters()
        out["body_queries"], out["body_queries_skipped"] = (
            counts["body_queries"],
            counts["body_skips"],
        )
    return out


def _descent_floor(contact: str, steps: int) -> dict:
    """Exudyn's floor at the descent's start (same sled and solver settings)."""
    scene = load_scene(DESCENT_SCENE).with_overrides(backend="exudyn", contact=contact)
    track = load_scene_track(scene, progress=False)
    return _floor_of(make_stepper(scene, track, floor=True, timers=True), steps)


STARTUP_CODE = """
import time, sys
from skeleton_exudyn.run.scene import load_scene
from skeleton_exudyn.run.session import load_scene_track, make_input, make_stepper
scene = load_scene(sys.argv[1])
track = load_scene_track(scene, progress=False)
st = make_stepper(scene, track)
src = make_input(scene, track, st)
state, diag = st.reset()
st.step(*src(state.t, state, diag))
"""


def _startup(repeats: int = 2) -> dict:
    """Seconds from a new process's start to its first step of the descent (warm caches:
    the first run fills numba's and the track's cache, the minimum of the others counts)."""
    walls = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-c", STARTUP_CODE, str(DESCENT_SCENE)],
            check=True,
            capture_output=True,
        )
        walls.append(time.perf_counter() - t0)
    return {"seconds_to_first_step": min(walls[1:]), "cold_or_first": walls[0]}


def run_descent_bench(
    backends: list[str], duration: float | None = None, floor_steps: int = 300
) -> dict:
    """The headline numbers (module docstring): descent, floor, ratio, start-up."""
    out: dict = {"scene": str(DESCENT_SCENE), "runs": {}, "floor": {}}
    with tempfile.TemporaryDirectory() as folder:
        for be in backends:
            for contact in ("compliant", "bilateral"):
                out["runs"][f"{be}/{contact}"] = _descent(be, contact, duration, folder)
    if "exudyn" in backends:
        for contact in ("compliant", "bilateral"):
            fl = out["floor"][contact] = _descent_floor(contact, floor_steps)
            run = out["runs"][f"exudyn/{contact}"]
            run["floor_ratio"] = run["step_us"] / fl["solver_us_per_step"]
    out["startup"] = _startup()
    return out


def run_bench(
    steps: int = 500,
    backend: str = "exudyn",
    quiet: bool = False,
    *,
    descent: bool = True,
    duration: float | None = None,
    cases: bool = True,
) -> dict:
    """All bench numbers as one dict (see the module docstring). duration : s of the
    descent (None: the whole descent); steps : steps per further case."""
    backends = ["exudyn", "reference"] if backend == "both" else [backend]
    result: dict = {"machine": _machine(), "dt": SolverSpec().dt, "steps": steps}
    if descent:
        result["descent"] = run_descent_bench(backends, duration)
    result["cases"], result["notes"] = {}, {}
    if not cases:
        result["machine"]["load_average_after"] = _machine()["load_average"]
        return result
    cases = _cases()
    contacts = ("compliant", "bilateral")
    total = len(backends) * len(cases) * len(contacts) * steps
    with tqdm(total=total, file=sys.stderr, disable=quiet, desc="bench") as bar:
        for case in cases:
            result["notes"][case.name] = case.note
            for contact in contacts:
                for be in backends:
                    key = f"{case.name}/{contact}/{be}"
                    try:
                        st = _stepper(be, case, contact)
                    except ImportError as exc:
                        result["cases"][key] = {"error": f"backend not available: {exc}"}
                        continue
                    result["cases"][key] = _measure(st, steps, bar)
                if "exudyn" in backends:
                    result["cases"][f"{case.name}/{contact}/exudyn_floor"] = _floor(
                        case, contact, min(steps, 300)
                    )
                    if case.name == "straight":
                        result["cases"][f"{case.name}/{contact}/exudyn_solve_dynamic"] = (
                            _solve_dynamic(case, contact, steps)
                        )
        if "exudyn" in backends:
            result["profile"] = {
                f"{c.name}/{k}": _profile(c, k) for c in cases[:2] for k in contacts
            }
            result["friction_lambda"] = {
                c.name: _friction_lambda(c, min(steps, 500)) for c in cases[:2]
            }
            result["steering"] = {f"{v:g}": _steering(cases[0], v) for v in STEER_SPEEDS}
    result["machine"]["load_average_after"] = _machine()["load_average"]
    return result
