"""Scene files (TOML): track, sled parameters, start state, solver settings, inputs, stops.

A scene is validated completely before anything runs: an unknown key, a wrong type or an
out-of-range value raises :class:`SceneError` naming the file, the field and what was
expected.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class StartSpec:
    """Initial state (section 4.3.1).

    station : m along the profile line.  speed : m/s along the track direction.
    lateral : m, + left, across the section from the profile line.
    heading : rad, yaw relative to the track direction (+ left).
    """

    station: float = 35.0
    speed: float = 40.0 / 3.6
    lateral: float = 0.0
    heading: float = 0.0


@dataclass(frozen=True)
class SolverSpec:
    """Integrator and contact settings.

    backend : "exudyn" (product) or "reference" (thesis section 3.5.1).
    dt : fixed step, s.  rho_inf : spectral radius at infinity of generalized-alpha.
    contact : "compliant" (one-sided spring-damper runners) or "bilateral" (thesis constraints).
    surface : "smooth" (bicubic surface, closest point) or "centroid" (thesis nearest centroid).
    contact_stiffness : N/m per runner end.  contact_damping : N s/m per runner end.
    friction_lambda : "last_step" or "iterate": which normal force friction uses (bilateral).
    newton_tol : residual tolerance.  max_iterations : Newton iterations per step.
    """

    backend: str = "exudyn"
    dt: float = 0.01
    rho_inf: float = 0.0
    contact: str = "compliant"
    surface: str = "smooth"
    contact_stiffness: float = 2.8e5
    contact_damping: float = 2000.0
    friction_lambda: str = "last_step"
    newton_tol: float = 1e-8
    max_iterations: int = 25
    extra: dict = field(default_factory=dict)
