"""Head-up display of the 3D view: every text on a dark translucent panel, so it reads on
sky, ice and wall alike (speed, g-load, delta to the ghost, splits, moments, minimap, status).
"""

from __future__ import annotations

import math

import numpy as np
import pygame

from skeleton_exudyn.ui.render import ViewState, _delta_colour, _TrackMap, moment_bar

PANEL = (12, 16, 28, 170)  # RGBA of the backing panels
TEXT = (245, 247, 250)
DIM = (190, 200, 215)
LATE = (255, 70, 60)
AHEAD, BEHIND = (70, 230, 100), (255, 90, 80)  # delta colours on a dark panel
BAR_COLOURS = ((70, 75, 90), (90, 170, 255), TEXT)  # moment bars: back, fill, tick
CAMERA_NAMES = {"eye": "athlete's eye", "chase": "chase", "top": "top view"}


class Hud:
    """Draws the HUD of a picture of ``size`` (px).

    line_xy : (K, 2) horizontal profile-line points of the track (for the minimap), m.
    m_alpha_max, m_hs_max : steering moment limits, N m (bar scales).
    """

    def __init__(
        self,
        size: tuple[int, int],
        line_xy: np.ndarray,
        m_alpha_max: float = 100.0,
        m_hs_max: float = 10.0,
    ) -> None:
        pygame.font.init()
        self.size = size
        h = size[1]
        scale = max(0.6, h / 720.0)
        self.small = pygame.font.Font(None, int(26 * scale))
        self.big = pygame.font.Font(None, int(58 * scale))
        self.mid = pygame.font.Font(None, int(36 * scale))
        self.scale = scale
        self.m_alpha_max, self.m_hs_max = m_alpha_max, m_hs_max
        self.map = _TrackMap(line_xy, int(min(200, h // 3.2)))
        self._cache: dict[tuple, pygame.Surface] = {}

    def _kept(self, key: tuple, make) -> pygame.Surface:
        """The surface of ``key``, made by ``make()`` when not kept. The least recently used
        one goes when 512 are kept (emptying the whole cache instead re-rendered every text
        and panel of the HUD in one frame, every second or two: the numbers change each
        frame)."""
        cache = self._cache
        surf = cache.pop(key, None)
        if surf is None:
            if len(cache) >= 512:
                del cache[next(iter(cache))]
            surf = make()
        cache[key] = surf  # the most recently used last
        return surf

    def _render(self, font: pygame.font.Font, text: str, colour) -> pygame.Surface:
        return self._kept((id(font), text, colour), lambda: font.render(text, True, colour))

    def panel(self, surface: pygame.Surface, rect: pygame.Rect) -> None:
        """A dark translucent panel under ``rect`` (one layer per size, kept)."""

        def make() -> pygame.Surface:
            layer = pygame.Surface(rect.size, pygame.SRCALPHA)
            layer.fill(PANEL)
            return layer

        surface.blit(self._kept(("panel", rect.size), make), rect.topleft)

    def text(
        self,
        surface: pygame.Surface,
        lines: list[tuple[str, tuple[int, int, int], pygame.font.Font]],
        xy: tuple[int, int],
        anchor: str = "topleft",
        pad: int = 6,
    ) -> pygame.Rect:
        """Lines of (text, colour, font) on one panel at ``xy`` (its ``anchor`` corner)."""
        surfs = [self._render(f, t, c) for t, c, f in lines if t]
        if not surfs:
            return pygame.Rect(xy, (0, 0))
        w = max(s.get_width() for s in surfs) + 2 * pad
        h = sum(s.get_height() for s in surfs) + 2 * pad
        rect = pygame.Rect(0, 0, w, h)
        setattr(rect, anchor, xy)
        self.panel(surface, rect)
        y = rect.top + pad
        for s in surfs:
            surface.blit(s, (rect.left + pad, y))
            y += s.get_height()
        return rect

    def _bar(self, surface, label: str, value: float, limit: float, xy) -> None:
        x, y = xy
        k = self.scale
        width, height = int(170 * k), int(12 * k)
        txt = self._render(self.small, f"{label} {value:+6.1f} N m", TEXT)
        rect = pygame.Rect(
            x - 6, y - 5, width + txt.get_width() + 22, max(height, txt.get_height()) + 10
        )
        self.panel(surface, rect)
        moment_bar(surface, (x, y, width, height), value, limit, BAR_COLOURS)
        surface.blit(txt, (x + width + 10, y + (height - txt.get_height()) // 2))

    def draw(
        self, surface: pygame.Surface, view: ViewState, camera: str, show_map: bool = True
    ) -> None:
        """Paint the HUD of ``view`` (the ``camera`` named in the status line)."""
        w, h = self.size
        speed = float(np.linalg.norm(view.vel)) * 3.6
        m = int(10 * self.scale)
        top = self.text(
            surface,
            [
                (f"{speed:5.1f} km/h", TEXT, self.big),
                (f"{view.g_load:4.2f} g", TEXT, self.mid),
                (f"t {view.t:6.2f} s   s {view.s:7.1f} m", DIM, self.small),
            ],
            (m, m),
        )
        split_lines = []
        for name, t in view.splits[-6:]:
            d = view.ghost_splits.get(name)
            if d is None:
                split_lines.append((f"{name:>9}  {t:6.2f} s", TEXT, self.small))
            else:
                col = _hud_delta_colour(d)
                split_lines.append((f"{name:>9}  {t:6.2f} s  {d:+.2f}", col, self.small))
        if split_lines:
            self.text(surface, split_lines, (m, top.bottom + m))
        if view.delta is not None and math.isfinite(view.delta):
            self.text(
                surface,
                [(f"{view.delta:+.2f} s", _hud_delta_colour(view.delta), self.big)],
                (w // 2, m),
                anchor="midtop",
            )
        if view.message:
            self.text(
                surface, [(view.message, (255, 230, 90), self.big)], (w // 2, h // 3), "center"
            )
        bar_y = h - int(52 * self.scale)
        self._bar(surface, "M_alpha", view.m_alpha, self.m_alpha_max, (m + 6, bar_y))
        self._bar(
            surface, "M_HS   ", view.m_hs, self.m_hs_max, (m + 6, bar_y + int(26 * self.scale))
        )
        status = f"{view.play_speed:g}x  {view.label}  |  {CAMERA_NAMES.get(camera, camera)} (C)"
        if view.paused:
            status += "  PAUSED"
        lines = [(status, TEXT, self.small)]
        if view.late:
            lines.insert(0, (f"behind by {view.lag * 1e3:.0f} ms", LATE, self.small))
        self.text(surface, lines, (w - m, h - m), anchor="bottomright")
        if show_map:
            at = (w - self.map.box - m, m)
            self.panel(
                surface, pygame.Rect(at[0] - 4, at[1] - 4, self.map.box + 8, self.map.box + 8)
            )
            self.map.draw(
                surface, view.pos[:2], at, None if view.ghost_pos is None else view.ghost_pos[:2]
            )


def _hud_delta_colour(delta: float) -> tuple[int, int, int]:
    """The 2D view's delta rule (ahead / behind / even) in colours that read on a dark panel."""
    base = _delta_colour(delta)
    if base[1] > base[0] + 50:
        return AHEAD
    if base[0] > base[1] + 50:
        return BEHIND
    return DIM
