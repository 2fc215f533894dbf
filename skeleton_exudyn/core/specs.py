"""The typed start, solver and stop specs of a run, their defaults and their one check.

A scene's ``[start]``, ``[solver]`` and ``[stop]`` tables become these (``run.scene``); the
model (``model.sled.initial_state``) and both steppers (``solvers``) take them as they are.
Each spec checks its own values when it is made (``__post_init__``), once: a bad value
raises :class:`track_builder.errors.FieldError` naming the spec and the field
(``SolverSpec: field 'dt': expected ..., got ...``); the scene reader names its file and
table instead (``scene.toml: field 'solver.dt': ...``). Numbers are stored as float.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from skeleton_exudyn.core.stepping import SledState
from track_builder.fields import Fields

# Bounds of a meaningful run (each refused with the field):
# - dt: the runners' normal mode on the ice (4 contacts x 2.8e5 N/m under 115 kg: 15.7 Hz,
#   period 0.064 s) must be sampled more than once per period, or the contact and Newton
#   on it lose their meaning; 0.05 s is under that period (the thesis steps 0.01 s).
MAX_DT = 0.05  # s
# - and at least 1e-4 s, the smallest step of the step-size study of SolverSpec (the descent
#   had converged to millimetres there); smaller steps only cost time (Park City at 1e-9 s
#   would be 5 * 10^10 steps).
MIN_DT = 1e-4  # s
# - start speed: skeleton speeds exceed 130 km/h (36 m/s, thesis chapter 1); 60 m/s is
#   1.6 times that, no start is faster.
MAX_START_SPEED = 60.0  # m/s
# - heading: beyond the slip angle where the lateral friction saturates (1 / C_s = 0.4 rad
#   with the thesis's C_s = 2.5) the runners slide sideways from the first step; 0.5 rad
#   (29 deg) across the track direction is the most a start can be.
MAX_HEADING = 0.5  # rad

BACKENDS = ("exudyn", "reference")
CONTACTS = ("compliant", "bilateral")
SURFACES = ("smooth", "centroid")
NEWTON = ("full", "modified")
FRICTION_LAMBDA = ("last_step", "iterate")
# options of the reference solver only (``SolverSpec.extra``): None = a number > 0
REFERENCE_OPTIONS: dict[str, tuple[str, ...] | None] = {
    "reference_weighting": ("thesis", "consistent"),
    "reference_tol": None,
    "reference_max_iterations": None,
    "reference_floor_tol": None,
    "reference_position_tol": None,
    "reference_event_substeps": None,
}
# and of the Exudyn backend, for code only (no scene field): a numerical force Jacobian
# instead of the analytic one (true or false)
EXUDYN_OPTIONS = ("numerical_jacobian",)


def _store(spec: object, name: str, value: Any) -> None:
    object.__setattr__(spec, name, value)  # a frozen spec keeps its checked (float) value


@dataclass(frozen=True)
class StartSpec:
    """Initial state (section 4.3.1).

    station : m along the profile line.  speed : m/s along the track direction.
    lateral : m, + left, across the section from the profile line.
    heading : rad, yaw relative to the track direction (+ left).
    state : a full state (SledState) to start from instead of the one built from the four
        numbers above (section practice from a logged run); ``station`` is then its station.
    """

    station: float = 35.0
    speed: float = 40.0 / 3.6
    lateral: float = 0.0
    heading: float = 0.0
    state: SledState | None = None

    def __post_init__(self) -> None:
        f = Fields("StartSpec")
        _store(self, "station", f.number("station", self.station))
        _store(self, "lateral", f.number("lateral", self.lateral))
        speed = f.positive("speed", self.speed)
        if speed > MAX_START_SPEED:
            f.fail(
                "speed",
                f"a start speed of at most {MAX_START_SPEED:g} m/s ({3.6 * MAX_START_SPEED:g} "
                "km/h; skeleton speeds exceed 36 m/s)",
                self.speed,
            )
        _store(self, "speed", speed)
        heading = f.number("heading", self.heading)
        if abs(heading) > MAX_HEADING:
            f.fail(
                "heading",
                f"a heading within +-{MAX_HEADING} rad of the track direction (beyond it the "
                "runners slide sideways from the first step)",
                heading,
            )
        _store(self, "heading", heading)
        if self.state is not None and not isinstance(self.state, SledState):
            f.fail("state", "a SledState or None", type(self.state).__name__)


@dataclass(frozen=True)
class SolverSpec:
    """Integrator and contact settings.

    backend : "exudyn" (product) or "reference" (thesis section 3.5.1).
    dt : fixed step, s.  rho_inf : spectral radius at infinity of generalized-alpha.
    contact : "compliant" (one-sided spring-damper runners) or "bilateral" (thesis constraints).
    surface : "smooth" (bicubic surface, closest point) or "centroid" (thesis nearest centroid).
    contact_stiffness : N/m per runner end.  contact_damping : N s/m per runner end.
    friction_lambda : "last_step" or "iterate": which normal force friction uses (bilateral).
    newton_tol : Exudyn's relative Newton tolerance (residual reduction per step).
    newton : "full" (Jacobian every iteration) or "modified" (Jacobian kept while Newton
    converges). max_iterations : Newton iterations per step.
    extra : options of one backend (``REFERENCE_OPTIONS``, ``EXUDYN_OPTIONS``).

    The defaults (full Newton, 1e-4) come from a convergence study on the full Park City
    descent at dt = 0.01 (autopilot in the loop), both contact modes: the position error
    against dt = 0.001 was 0.192 m (compliant) and 0.228 m (bilateral) at 1e-4 against 0.193
    and 0.230 m at 1e-8; the runs at 1e-4 and 1e-8 differ by at most 0.7 and 1.3 mm
    (below 1 % of the time-step error) and finish 0.02 / 0.05 ms apart, with 2.0 / 1.8
    instead of 4.5 / 3.2 Newton iterations per step; at 1e-3 the difference grows to 125 /
    81 mm. Modified Newton at 1e-4 was 12 mm off (compliant).
    """

    backend: str = "exudyn"
    dt: float = 0.01
    rho_inf: float = 0.0
    contact: str = "compliant"
    surface: str = "smooth"
    contact_stiffness: float = 2.8e5
    contact_damping: float = 2000.0
    friction_lambda: str = "last_step"
    newton_tol: float = 1e-4
    newton: str = "full"
    max_iterations: int = 25
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        f = Fields("SolverSpec")
        f.choice("backend", self.backend, BACKENDS)
        dt = f.positive("dt", self.dt)
        if dt < MIN_DT:
            f.fail(
                "dt",
                f"a step of at least {MIN_DT:g} s (smaller steps change nothing but the time "
                "taken)",
                self.dt,
            )
        if dt > MAX_DT:
            f.fail(
                "dt",
                f"a step of at most {MAX_DT} s (the runners' contact mode, ~16 Hz, needs more "
                "than one step per period)",
                self.dt,
            )
        _store(self, "dt", dt)
        _store(self, "rho_inf", f.within("rho_inf", self.rho_inf, 0.0, 1.0, "a number in [0, 1]"))
        f.choice("contact", self.contact, CONTACTS)
        f.choice("surface", self.surface, SURFACES)
        _store(self, "contact_stiffness", f.positive("contact_stiffness", self.contact_stiffness))
        _store(self, "contact_damping", f.nonneg("contact_damping", self.contact_damping))
        f.choice("friction_lambda", self.friction_lambda, FRICTION_LAMBDA)
        _store(self, "newton_tol", f.positive("newton_tol", self.newton_tol))
        f.choice("newton", self.newton, NEWTON)
        f.integer("max_iterations", self.max_iterations, 1)
        _store(self, "extra", _reference_options(f, f.table("extra", self.extra)))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The settings a scene's ``[solver]`` table may give (``extra``'s options aside)."""
        return tuple(x.name for x in fields(cls) if x.name != "extra")


def _reference_options(f: Fields, extra: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in extra.items():
        if k in EXUDYN_OPTIONS:
            out[k] = f.boolean(k, v)
            continue
        if k not in REFERENCE_OPTIONS:
            known = sorted((*REFERENCE_OPTIONS, *EXUDYN_OPTIONS))
            f.fail(k, "one of " + ", ".join(known) + " (unknown key)")
        choices = REFERENCE_OPTIONS[k]
        if choices is not None:
            out[k] = f.choice(k, v, choices)
        elif k in ("reference_max_iterations", "reference_event_substeps"):
            out[k] = f.integer(k, v, 1)
        else:
            out[k] = f.positive(k, v)
    return out


@dataclass(frozen=True)
class StopSpec:
    """Stop conditions besides the time limit: finish line, distance from the ice (m)."""

    at_finish: bool = True
    max_gap: float = 1.0

    def __post_init__(self) -> None:
        f = Fields("StopSpec")
        f.boolean("at_finish", self.at_finish)
        _store(self, "max_gap", f.positive("max_gap", self.max_gap))


__all__ = [
    "BACKENDS",
    "CONTACTS",
    "EXUDYN_OPTIONS",
    "FRICTION_LAMBDA",
    "MAX_DT",
    "MAX_HEADING",
    "MAX_START_SPEED",
    "MIN_DT",
    "NEWTON",
    "REFERENCE_OPTIONS",
    "SURFACES",
    "SolverSpec",
    "StartSpec",
    "StopSpec",
]
