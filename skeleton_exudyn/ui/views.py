"""Choosing the view of play and replay: the 3D OpenGL view, or the 2D painter's view as the
fallback when no OpenGL context can be made (said in one line on stderr)."""

from __future__ import annotations

import sys
from typing import Any

from skeleton_exudyn.ui.camera import CameraRig


def parse_size(text: str) -> tuple[int, int]:
    """``WxH`` -> (W, H) px, each 64..8192; ValueError naming ``--size`` otherwise."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise ValueError(f"--size must be WxH (e.g. 1280x720), got {text!r}") from None
    if not (64 <= w <= 8192 and 64 <= h <= 8192):
        raise ValueError(f"--size must be between 64x64 and 8192x8192, got {text!r}")
    return w, h


def make_renderer(
    kind: str,
    track: Any,
    size: tuple[int, int],
    *,
    m_alpha_max: float = 100.0,
    m_hs_max: float = 10.0,
    camera: str = "chase",
    fov: float = 90.0,
    shake: float = 0.0,
    speed_fov: float = 0.0,
    render_scale: float | str = "auto",
) -> Any:
    """A renderer of ``track`` for a window of ``size`` px: ``kind`` "gl" (3D, camera
    ``camera``, athlete's-eye field of view ``fov`` deg widening by ``speed_fov`` deg at
    40 m/s, camera shake ``shake`` m, render
    scale ``render_scale``: see :class:`skeleton_exudyn.ui.glview.GLRenderer`) or "2d"."""
    if kind == "gl":
        try:
            from skeleton_exudyn.ui.glview import GLRenderer

            return GLRenderer.from_track(
                size,
                track,
                m_alpha_max=m_alpha_max,
                m_hs_max=m_hs_max,
                camera=camera,
                rig=CameraRig(fov=fov, shake=shake, speed_fov=speed_fov),
                render_scale=render_scale,
            )
        except (ImportError, RuntimeError) as e:
            print(
                f"note: 3D view unavailable ({str(e)[:120]}); drawing the 2D view", file=sys.stderr
            )
    elif kind != "2d":
        raise ValueError(f"--renderer must be gl or 2d, got {kind!r}")
    return renderer_for(track, size, m_alpha_max, m_hs_max)


def renderer_for(
    track: Any, size: tuple[int, int], m_alpha_max: float = 100.0, m_hs_max: float = 10.0
) -> Any:
    """The 2D painter's renderer of a track object (``.grid`` section grid,
    ``.timing_points``)."""
    from skeleton_exudyn.ui.render import Renderer

    timing = list(getattr(track, "timing_points", ()) or ())
    return Renderer.from_grid(
        size, track.grid, timing=timing, m_alpha_max=m_alpha_max, m_hs_max=m_hs_max
    )
