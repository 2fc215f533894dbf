"""The descent as a Gymnasium environment: one sled on one scene's track, either backend.

The scene is wired by the run layer (:func:`skeleton_exudyn.run.session.prepare_run`: the one
track loader and the one stepper factory). Each ``step`` is one control period
(``control_period``, default :data:`CONTROL_PERIOD` = 0.04 s, 25 Hz): the action is held for
``control_period / dt`` physics steps (``Stepper.step`` of the scene's ``dt``, unchanged), each
followed by the run loop's stop rules (:func:`skeleton_exudyn.run.session.stop_after_step`),
so an episode is the same physics as ``skeleton run`` of that scene. An episode that ends
inside a period ends at that physics step. ``control_period=dt`` gives one physics step per
``step``. The scene's own inputs are ignored: the agent steers.

Action (Box [-1, 1]^2, float32): ``[M_alpha / M_alpha_max, M_HS / M_HS_max]`` of the scene's
sled (positive M_alpha unloads contacts 1 and 4; positive M_HS yaws left), held over the
control period.

Observation (Box, float32, :data:`OBS_NAMES`, clipped to :data:`OBS_LOW` .. :data:`OBS_HIGH`),
relative to the track under the centre of mass, at the end of the control period:

* ``s`` station, m;  ``u`` lateral position, m (+ left);  ``u_dot`` its rate, m/s;
* ``heading`` body x' against the track direction in the tangent plane, rad (+ left);
* ``speed`` m/s;  ``roll`` rotation of body y' out of the horizontal, rad (+ when the left
  side is up);  ``yaw_rate`` about the surface normal, rad/s;
* ``load_1`` .. ``load_4`` runner normal forces over m g (contacts 1 LF, 2 RF, 3 LR, 4 RR);
* ``kappa_10``, ``kappa_30``, ``kappa_60`` signed plan curvature of the profile line 10, 30,
  60 m ahead, 1/m (+ left curve).

Reward of a ``step``: the sum over its physics steps of ``delta_s - time_weight * dt``
(progress in m minus a time cost, so over a descent the return is the distance minus
``time_weight`` times the time: for a finished descent, faster is more, whatever the control
period), ``- wall_penalty`` for each physics step with the sled body on a wall, and
``- stop_penalty`` once when the episode ends on a physics stop (left track, overturned,
solver failure, non-finite).

``terminated``: the finish, a physics stop, the sled at rest or past the track's end.
``truncated``: the scene's ``duration`` (s) reached (the last period may be shorter).
``info`` of ``reset`` and of the episode's last ``step``: ``t`` s, ``s`` m, ``stop_reason`` (a
run log's; None at reset), ``stop_message``, ``finished``, ``finish_time`` s (from the start,
when finished, else None: the finish line's crossing interpolated in the step, as a run's
``finish`` split); of the other steps only ``t`` and ``s`` (kept small: the vector
environments pickle and merge every info).

Seeding: ``reset(seed=...)`` seeds ``self.np_random``; the start state is drawn from it only
(lateral offset, speed and heading spread about the scene's start, ``start_noise`` scaling
them; 0 starts every episode at the scene's start exactly). Render modes: None and
``"rgb_array"`` (the play renderer, offscreen; ``metadata["render_fps"]`` = 1 / control
period).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from skeleton_exudyn.core.errors import PhysicsError
from skeleton_exudyn.core.params import G
from skeleton_exudyn.model.kinematics import rotation
from skeleton_exudyn.run.results import at_stations
from skeleton_exudyn.run.scene import Scene, load_scene, scene_with_overrides
from skeleton_exudyn.run.session import prepare_run, stop_after_step

OBS_NAMES = (
    "s",
    "u",
    "u_dot",
    "heading",
    "speed",
    "roll",
    "yaw_rate",
    "load_1",
    "load_2",
    "load_3",
    "load_4",
    "kappa_10",
    "kappa_30",
    "kappa_60",
)
AHEAD = (10.0, 30.0, 60.0)  # m, where the curvature ahead is read
# bounds of the observation (the values are clipped to them): wide enough for any state of a
# descent that has not stopped (speeds to 100 m/s, laterals to 10 m, loads to 50 m g)
OBS_LOW = np.array(
    [-1e5, -10, -50, -math.pi, 0, -math.pi, -50, -50, -50, -50, -50, -1, -1, -1], dtype=np.float32
)
OBS_HIGH = np.array(
    [1e5, 10, 50, math.pi, 100, math.pi, 50, 50, 50, 50, 50, 1, 1, 1], dtype=np.float32
)
# control period of a step, s (25 Hz): the action repeat usual for reinforcement learning on
# simulated bodies (Gymnasium's MuJoCo tasks hold an action for frame_skip = 5 steps of
# 0.01 s). It is well above the bandwidth of human manual steering (crossover frequencies of
# about 1-10 rad/s: McRuer & Jex 1967, "A review of quasi-linear pilot models"), so it does
# not limit what an athlete's steering could do; the physics dt stays the scene's.
CONTROL_PERIOD = 0.04
# physics stops that cost the stop penalty (the ends of a descent that did not get down)
PENALISED_STOPS = frozenset({"left_track", "solver_failure", "non_finite"})
# start spread at start_noise = 1 (uniform, about the scene's start): a sled is loaded at the
# start within a few cm of the centre, its speed at the 35 m mark varies by a few tenths of
# a m/s between pushes, and it points along the track within a degree or so
START_SPREAD = {"lateral": 0.05, "speed": 0.3, "heading": 0.01}  # m, m/s, rad


def resolve_scene(scene: str | Path | Scene) -> Scene:
    """A Scene from a Scene, a scene file or a shipped scene's name (``park_city``)."""
    if isinstance(scene, Scene):
        return scene
    return load_scene(scene)  # a file, else a shipped scene of that name


class SkeletonDescentEnv(gym.Env):
    """A skeleton descent of ``scene`` (path, shipped name or Scene); see the module docstring.

    backend : "exudyn" | "reference" (default: the scene's).  dt : s (default: the scene's).
    duration : time limit, s (default: the scene's).  control_period : s a step's action is held,
    a whole multiple of dt (default :data:`CONTROL_PERIOD`; None = dt: one physics step).
    start_noise : scale of the start spread (:data:`START_SPREAD`).  time_weight : m/s.
    wall_penalty, stop_penalty : reward units (m).  render_size : (width, height) px of
    ``rgb_array`` frames.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1.0 / CONTROL_PERIOD)}

    def __init__(
        self,
        scene: str | Path | Scene = "park_city_autopilot",
        render_mode: str | None = None,
        *,
        backend: str | None = None,
        dt: float | None = None,
        duration: float | None = None,
        control_period: float | None = CONTROL_PERIOD,
        start_noise: float = 1.0,
        time_weight: float = 10.0,
        wall_penalty: float = 0.1,
        stop_penalty: float = 100.0,
        render_size: tuple[int, int] = (480, 320),
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if not (math.isfinite(start_noise) and start_noise >= 0):
            raise ValueError(f"start_noise must be a number >= 0, got {start_noise!r}")
        sc = resolve_scene(scene)
        over: dict[str, Any] = {}
        if backend is not None:
            over["solver.backend"] = backend
        if dt is not None:
            over["solver.dt"] = dt
        if duration is not None:
            over["scene.duration"] = duration
        if over:
            sc = scene_with_overrides(sc, over)
        self.scene = sc
        self.repeat = physics_steps(control_period, float(sc.solver.dt))  # before the build
        self.setup = prepare_run(sc, progress=False)
        self.track, self.stepper = self.setup.track, self.setup.stepper
        self.dt = float(self.stepper.dt)
        self.finish_station = self.setup.finish_station  # m, where an episode finishes
        self.control_period = self.repeat * self.dt
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=round(1.0 / self.control_period))
        self.start_noise = float(start_noise)
        self.time_weight, self.wall_penalty = float(time_weight), float(wall_penalty)
        self.stop_penalty = float(stop_penalty)
        self.render_size = render_size
        p = sc.params
        self._scale = np.array([p.m_alpha_max, p.m_hs_max], dtype=float)
        self._weight = float(p.mass) * G
        self._time_cost = self.time_weight * self.dt
        # the curvature of the profile line is linear between these knots (curvature_knots)
        self._k_s, self._k_k = self.track.centerline.curvature_knots()
        self._ahead = np.asarray(AHEAD)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)
        self._view = None
        self.state = self.diag = None
        self._stop: tuple[str, str] | None = None
        self._finish_time: float | None = None
        self._last_action = np.zeros(2)

    # -- gymnasium API ------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a descent from the scene's start, spread by draws of ``self.np_random``."""
        super().reset(seed=seed)
        base = self.scene.start
        k = self.start_noise
        draw = self.np_random.uniform(-1.0, 1.0, size=3)
        self.stepper.start = replace(
            base,
            lateral=base.lateral + k * START_SPREAD["lateral"] * float(draw[0]),
            speed=base.speed + k * START_SPREAD["speed"] * float(draw[1]),
            heading=base.heading + k * START_SPREAD["heading"] * float(draw[2]),
        )
        self.state, self.diag = self.stepper.reset()
        self._s0 = float(self.diag.s)
        self._speed = float(np.linalg.norm(self.state.vel))
        self._stop = None
        self._finish_time = None
        self._last_action = np.zeros(2)
        return self._observe(), self._info()

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control period with the action's moments held; see the module docstring."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        if self._stop is not None:
            raise RuntimeError("the episode has ended: call reset()")
        a = np.clip(np.asarray(action, dtype=float).reshape(2), -1.0, 1.0)
        self._last_action = a
        m_alpha, m_hs = float(a[0] * self._scale[0]), float(a[1] * self._scale[1])
        stepper, sc = self.stepper, self.scene
        reward = 0.0
        for _ in range(self.repeat):
            s_before, t_before = self.diag.s, self.state.t
            try:
                state, diag = stepper.step(m_alpha, m_hs)
            except PhysicsError as e:
                self._stop = (e.reason, str(e))
                reward -= self.stop_penalty
                break
            prev_speed, self._speed = self._speed, float(np.linalg.norm(state.vel))
            self.state, self.diag = state, diag
            reward += (float(diag.s) - float(s_before)) - self._time_cost
            if diag.extra.get("wall_contacts", 0.0) > 0:
                reward -= self.wall_penalty
            self._stop = stop_after_step(
                stepper,
                state,
                diag,
                prev_speed,
                finish_station=self.finish_station,
                max_gap=sc.stop.max_gap,
                duration=sc.duration,
            )
            if self._stop is not None:
                if self._stop[0] in PENALISED_STOPS:
                    reward -= self.stop_penalty
                elif self._stop[0] == "finish":
                    ts, ss = np.array([t_before, state.t]), np.array([s_before, diag.s])
                    at = at_stations(ts, ss, [self.finish_station])
                    self._finish_time = float(at[0])
                break
        if self._stop is None:
            info = {"t": float(self.state.t), "s": float(self.diag.s)}
            return self._observe(), reward, False, False, info
        truncated = self._stop[0] == "time_limit"
        return self._observe(), reward, not truncated, truncated, self._info()

    def render(self) -> np.ndarray | None:
        """An (H, W, 3) uint8 picture of the athlete's view ("rgb_array"), else None."""
        if self.render_mode != "rgb_array" or self.state is None:
            return None
        from skeleton_exudyn.ui.offscreen import OffscreenView, ViewState

        if self._view is None:
            p = self.scene.params
            self._view = OffscreenView(self.track, self.render_size, p.m_alpha_max, p.m_hs_max)
        st = self.state
        m = self._last_action * self._scale
        view = ViewState(
            t=st.t, pos=st.pos, quat=st.quat, vel=st.vel, s=float(self.diag.s),
            m_alpha=float(m[0]), m_hs=float(m[1]), label="gymnasium",
        )  # fmt: skip
        return self._view.frame(view)

    # -- observation ------------------------------------------------------------------
    def _cm_record(self) -> np.ndarray:
        """Surface record of the centre of mass (track_builder.surface OUT_* layout)."""
        rec, point = self.stepper.model.cm_record()
        if np.array_equal(point, self.state.pos):
            return rec
        c = self.track.surface.closest(self.state.pos[None, :])
        r = np.zeros(20)
        r[3:6], r[6:9], r[9:12] = c.normal[0], c.t_s[0], c.t_w[0]
        r[12], r[13], r[14] = c.s[0], c.w[0], c.u[0]
        return r

    def _observe(self) -> np.ndarray:
        st, diag = self.state, self.diag
        rec = self._cm_record()
        n, t_s, t_w = rec[3:6], rec[6:9], rec[9:12]
        rot = rotation(st.quat)  # columns: body x', y', z' in N
        x_b, y_b, z_b = rot[:, 0], rot[:, 1], rot[:, 2]
        s = float(diag.s)
        kappa = np.interp(s + self._ahead, self._k_s, self._k_k, left=0.0, right=0.0)
        obs = np.empty(len(OBS_NAMES), dtype=np.float64)
        obs[0], obs[1] = s, float(diag.u)
        obs[2] = float(st.vel @ t_w)
        obs[3] = math.atan2(float(x_b @ t_w), float(x_b @ t_s))
        obs[4] = self._speed
        obs[5] = math.atan2(float(y_b[2]), float(z_b[2]))
        obs[6] = float(st.omega @ n)
        obs[7:11] = np.asarray(diag.lam, dtype=float) / self._weight
        obs[11:14] = kappa
        return np.clip(obs, OBS_LOW, OBS_HIGH).astype(np.float32)

    def _info(self) -> dict[str, Any]:
        reason = self._stop[0] if self._stop is not None else None
        finished = reason == "finish"
        return {
            "t": float(self.state.t),
            "s": float(self.diag.s),
            "stop_reason": reason,
            "stop_message": self._stop[1] if self._stop is not None else "",
            "finished": finished,
            "finish_time": self._finish_time if finished else None,
        }


def physics_steps(control_period: float | None, dt: float) -> int:
    """Physics steps of dt (s) in a control period (s; None = dt); refused unless a whole
    multiple of dt."""
    if control_period is None:
        return 1
    n = round(control_period / dt) if math.isfinite(control_period) else 0
    if n < 1 or abs(n * dt - control_period) > 1e-9 * max(1.0, control_period / dt):
        raise ValueError(
            f"control_period must be a whole multiple (>= 1) of dt = {dt:g} s, "
            f"got {control_period!r}"
        )
    return n


__all__ = [
    "AHEAD",
    "CONTROL_PERIOD",
    "OBS_HIGH",
    "OBS_LOW",
    "OBS_NAMES",
    "PENALISED_STOPS",
    "START_SPREAD",
    "SkeletonDescentEnv",
    "physics_steps",
    "resolve_scene",
]
