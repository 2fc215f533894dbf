"""Autopilot: steering moments from the sled's state relative to the track.

A cascade controller in the local tangent plane of the ice under the centre of mass:

* the outer loop turns the lateral error ``u - u*(s)`` and its rate into a desired heading
  of the velocity relative to the track direction, clipped to ``heading_max``;
* the inner loop turns the heading error and the yaw-rate error into one normalized steering
  command ``c`` in [-1, 1] (+ = yaw left), with a feedforward yaw rate from the curvature
  ahead, ``r_ff = v kappa(s + v t_look) (n . Z)`` (a sled circling at roll phi yaws about the
  tilted normal at v/R cos phi);
* ``c`` drives both steering inputs: M_alpha = c M_alpha_max (frame twist -> runner steer),
  M_HS = c M_HS_max (head).

The target line ``u*(s)`` is by default the floor centre on straights and, in curves, the
height on the outer wall where the wall's inclination equals the equilibrium roll
atan(v^2 kappa / g) at the current speed (``Track.equilibrium_u``), looked up ahead so the
sled rises into the curve and comes down at its exit; or a user line from a CSV file
(``station,u`` per row, m). Everything is a pure function of the inputs: deterministic.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import SceneError
from .inputs import InputSource
from .params import G, SledParams
from .stepping import SledState, StepDiagnostics


@dataclass(frozen=True)
class AutopilotGains:
    """Gains of the cascade controller (SI; command c is dimensionless in [-1, 1]).

    k_u : rad of desired heading per m of lateral error.  k_ud : rad per m/s of lateral rate.
    heading_max : rad, bound on the desired heading.  k_psi : command per rad of heading error.
    k_r : command per rad/s of yaw-rate error.  lookahead : s, how far ahead the target line
    and the curvature are read.  feedforward : scale of the curvature feedforward (0 = off).
    assist : share of the autopilot when mixed with a human (1 = autopilot only).
    """

    k_u: float = 0.25
    k_ud: float = 0.12
    heading_max: float = 0.12
    k_psi: float = 6.0
    k_r: float = 1.5
    lookahead: float = 0.4
    feedforward: float = 1.0
    assist: float = 1.0


class Autopilot:
    """Input source that steers the sled along a target line (see module docstring)."""

    def __init__(self, track, params: SledParams, gains: AutopilotGains | None = None,
                 line: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.track, self.params = track, params
        self.gains = gains or AutopilotGains()
        self.line = line
        self._warm: np.ndarray | None = None
        self.last: dict[str, float] = {}

    @classmethod
    def from_options(cls, track, params: SledParams, options: dict[str, Any], *,
                     dt: float = 0.01, where: str = "<scene>") -> Autopilot:
        """Build from a scene's ``[inputs.autopilot]`` table: gain names and ``line`` (CSV)."""
        known = {f.name for f in fields(AutopilotGains)}
        gains = AutopilotGains()
        line = None
        for k, v in options.items():
            if k == "line":
                line = read_line(Path(v), where)
            elif k in known:
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise SceneError(where, f"inputs.autopilot.{k}", "a number", v)
                gains = replace(gains, **{k: float(v)})
            else:
                raise SceneError(where, f"inputs.autopilot.{k}",
                                 "one of " + ", ".join(sorted(known | {"line"})))
        return cls(track, params, gains, line)

    def target(self, s: float, speed: float) -> float:
        """Target lateral position u*(s), m (+ left), for a sled at ``speed`` m/s."""
        if self.line is not None:
            return float(np.interp(s, self.line[0], self.line[1]))
        return float(self.track.equilibrium_u(s, speed))

    def __call__(self, t: float, state: SledState, diag: StepDiagnostics) -> tuple[float, float]:
        g = self.gains
        warm = self._warm
        c = self.track.surface.closest(state.pos[None, :], warm)
        self._warm = np.array([[c.s[0], c.w[0]]])
        n, t_s = c.normal[0], c.t_s[0]
        lat = np.cross(n, t_s)
        v = state.vel
        speed = float(np.linalg.norm(v))
        s, u = float(c.s[0]), float(c.u[0])
        x_body = _body_x(state.quat)
        psi_v = float(np.arctan2(v @ lat, v @ t_s))          # direction of travel vs track
        psi_b = float(np.arctan2(x_body @ lat, x_body @ t_s))  # body axis vs track
        u_dot = float(v @ c.t_w[0])
        ahead = s + speed * g.lookahead
        u_star = self.target(ahead, speed)
        u_star_rate = (u_star - self.target(s, speed)) / max(g.lookahead, 1e-6)
        err, err_rate = u - u_star, u_dot - u_star_rate
        heading_des = float(np.clip(-g.k_u * err - g.k_ud * err_rate, -g.heading_max,
                                    g.heading_max))
        kappa = float(self.track.centerline.curvature(np.array([ahead]))[0])
        r_ff = g.feedforward * speed * kappa * float(n[2])
        r = float(state.omega @ n)
        # the body is steered so that its axis leads the velocity by the heading error
        cmd = g.k_psi * (heading_des - psi_v) - g.k_r * (r - r_ff) \
            - 0.5 * g.k_psi * (psi_b - psi_v)
        cmd = float(np.clip(cmd, -1.0, 1.0))
        self.last = {"s": s, "u": u, "u_star": u_star, "heading_des": heading_des,
                     "psi_v": psi_v, "psi_b": psi_b, "r": r, "r_ff": r_ff, "cmd": cmd}
        return cmd * self.params.m_alpha_max, cmd * self.params.m_hs_max


class AssistedInput:
    """A human input mixed with the autopilot: (1 - a) human + a autopilot, a = assist level."""

    def __init__(self, human: InputSource, autopilot: Autopilot, assist: float) -> None:
        if not 0.0 <= assist <= 1.0:
            raise ValueError(f"assist must be in [0, 1], got {assist!r}")
        self.human, self.autopilot, self.assist = human, autopilot, assist

    def __call__(self, t: float, state: SledState, diag: StepDiagnostics) -> tuple[float, float]:
        ha, hh = self.human(t, state, diag)
        aa, ah = self.autopilot(t, state, diag)
        a = self.assist
        return (1 - a) * ha + a * aa, (1 - a) * hh + a * ah


def read_line(path: Path, where: str = "<scene>") -> tuple[np.ndarray, np.ndarray]:
    """Read a target line: CSV rows ``station,u`` (m, stations increasing; header optional)."""
    if not path.is_file():
        raise SceneError(where, "inputs.autopilot.line", "an existing CSV file", str(path))
    rows: list[tuple[float, float]] = []
    with open(path, newline="") as fh:
        for j, row in enumerate(csv.reader(fh)):
            if not row or row[0].strip().startswith("#"):
                continue
            try:
                rows.append((float(row[0]), float(row[1])))
            except (ValueError, IndexError) as e:
                if j == 0:
                    continue  # header
                raise SceneError(str(path), f"row {j + 1}", "two numbers: station, u") from e
    arr = np.array(rows)
    if len(arr) < 2 or np.any(np.diff(arr[:, 0]) <= 0):
        raise SceneError(str(path), "station", "at least two rows with increasing stations")
    return arr[:, 0], arr[:, 1]


def _body_x(quat: np.ndarray) -> np.ndarray:
    """The body x' axis in frame N from Euler parameters (scalar first)."""
    e0, e1, e2, e3 = quat
    return np.array([e0 * e0 + e1 * e1 - e2 * e2 - e3 * e3, 2 * (e1 * e2 + e0 * e3),
                     2 * (e1 * e3 - e0 * e2)])


def equilibrium_roll(speed: float, curvature: float) -> float:
    """Roll angle (rad) at which a sled at ``speed`` circles at ``curvature`` unaided."""
    return float(np.arctan(speed * speed * abs(curvature) / G))
