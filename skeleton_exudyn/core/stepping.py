"""The stepping interface shared by both backends, play, scenes, logging and comparison.

A stepper owns one sled on one track. ``reset()`` puts it at the scene's start state
(position corrected onto the contacts, velocity projected, section 4.3.1) and returns that
state; ``step(m_alpha, m_hs)`` advances it by one fixed ``dt`` with the two steering
moments held constant over the step and returns the new state with the step's
diagnostics. A stepper raises :class:`skeleton_exudyn.core.errors.PhysicsError` (or a subclass)
when the run cannot go on; it never returns NaN.

Units: SI; angles in radians. Frames: N inertial (Z up), B body (x' forward, y' left,
z' up). Contacts k = 0..3 are 1 left-front, 2 right-front, 3 left-rear, 4 right-rear.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass
class SledState:
    """Kinematic state of the sled at time ``t``.

    pos : (3,) centre of mass in N, m.  quat : (4,) Euler parameters, scalar first (B -> N).
    vel : (3,) velocity of the centre of mass in N, m/s.  omega : (3,) angular velocity in N, rad/s.
    alpha : runner angle, rad.  alpha_dot : rad/s.
    """

    t: float
    pos: np.ndarray
    quat: np.ndarray
    vel: np.ndarray
    omega: np.ndarray
    alpha: float
    alpha_dot: float

    def copy(self) -> SledState:
        """A copy with its own arrays."""
        return SledState(
            self.t,
            self.pos.copy(),
            self.quat.copy(),
            self.vel.copy(),
            self.omega.copy(),
            self.alpha,
            self.alpha_dot,
        )


@dataclass
class StepDiagnostics:
    """What one step reports besides the state.

    lam : (4,) runner normal force per contact, N; positive = compression (the ice pushes the
        runner out), negative = tension (only the bilateral formulation can pull).
    delta : (4,) slip (steer) angle of each contact, rad: angle between the contact point's
        velocity and the runner direction in the tangent plane (thesis delta_k).
    iterations : Newton iterations the step took.  step_wall : wall-clock seconds of the step.
    energy : kinetic + potential energy, J (potential relative to z = 0).
    s, u : station (m along the profile line) and lateral coordinate (m, + left) of the
        centre of mass projected on the track surface.
    contact_s, contact_u : (4,) the same for the four contact points.
    gap : (4,) signed distance of each runner end from the ice, m (negative = penetration).
    beyond_wall : (4,) bool, the contact's closest point was clamped at the wall top.
    extra : backend-specific named diagnostics (floats), e.g. wall contact force.
    """

    lam: np.ndarray
    delta: np.ndarray
    iterations: int
    step_wall: float
    energy: float
    s: float
    u: float
    contact_s: np.ndarray = field(default_factory=lambda: np.zeros(4))
    contact_u: np.ndarray = field(default_factory=lambda: np.zeros(4))
    gap: np.ndarray = field(default_factory=lambda: np.zeros(4))
    beyond_wall: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=bool))
    extra: dict[str, float] = field(default_factory=dict)


@runtime_checkable
class Stepper(Protocol):
    """One sled on one track, stepped at a fixed ``dt`` (s)."""

    dt: float
    backend: str

    def reset(self) -> tuple[SledState, StepDiagnostics]:
        """Return the corrected initial state and its diagnostics (iterations = 0)."""
        ...

    def step(self, m_alpha: float, m_hs: float) -> tuple[SledState, StepDiagnostics]:
        """Advance by ``dt`` with steering moments ``m_alpha`` (N m, on alpha) and
        ``m_hs`` (N m, about body z', positive yaws left)."""
        ...
