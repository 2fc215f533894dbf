"""The view options of ``skeleton play`` and ``skeleton replay``: renderer, window size,
camera, field of view, camera shake and render scale (``--renderer gl|2d --size WxH --camera
eye|chase|top --fov DEG --shake M --render-scale auto|1|0.75|0.5``)."""

from __future__ import annotations

import argparse
from typing import Any

CAMERA_CHOICES = ("eye", "chase", "top")


def add_view_options(p: argparse.ArgumentParser) -> None:
    """Register the view options on a play or replay parser."""
    p.add_argument(
        "--renderer",
        choices=["gl", "2d"],
        default="gl",
        help="3D OpenGL view (default; falls back to 2d when no OpenGL context can be made) "
        "or the 2D painter's view",
    )
    p.add_argument("--size", default="1280x720", help="window size WxH, px (default 1280x720)")
    p.add_argument(
        "--camera", choices=CAMERA_CHOICES, default="chase", help="first camera (C switches)"
    )
    p.add_argument("--fov", type=float, default=90.0, help="athlete's-eye field of view, deg")
    p.add_argument("--shake", type=float, default=0.0, help="camera shake, m at 30 m/s (0 = none)")
    p.add_argument(
        "--speed-fov",
        type=float,
        default=0.0,
        help="degrees the field of view widens at 40 m/s, for the sense of speed (default 0)",
    )
    p.add_argument(
        "--render-scale",
        choices=["auto", "1", "0.75", "0.5"],
        default="auto",
        help="share of the window's size the 3D view renders, scaled up to the window; "
        "auto: lowered while a picture takes more than 12 ms (default)",
    )


def window_size(args: argparse.Namespace) -> tuple[int, int]:
    """The ``--size`` option as (W, H) px (ValueError naming it when malformed)."""
    from skeleton_exudyn.ui.views import parse_size

    return parse_size(args.size)


def view_from_args(
    args: argparse.Namespace, track: Any, size: tuple[int, int], m_alpha_max: float, m_hs_max: float
) -> Any:
    """The renderer the options ask for (the 2D one, with one line on stderr, when the 3D
    view cannot start)."""
    from skeleton_exudyn.ui.views import make_renderer

    if not 20.0 <= args.fov <= 150.0:
        raise ValueError(f"--fov must be in [20, 150] deg, got {args.fov}")
    if not 0.0 <= args.speed_fov <= 40.0:
        raise ValueError(f"--speed-fov must be in [0, 40] deg, got {args.speed_fov}")
    if not 0.0 <= args.shake <= 1.0:
        raise ValueError(f"--shake must be in [0, 1] m, got {args.shake}")
    return make_renderer(
        args.renderer,
        track,
        size,
        m_alpha_max=m_alpha_max,
        m_hs_max=m_hs_max,
        camera=args.camera,
        fov=args.fov,
        shake=args.shake,
        speed_fov=args.speed_fov,
        render_scale="auto" if args.render_scale == "auto" else float(args.render_scale),
    )
