"""The pygame window of play and replay and the keys both loops share (quit, pause,
restart, play speed, seek)."""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from typing import Any

import pygame


class LoopKeys:
    """What the loop's own keys asked for in one frame."""

    def __init__(self) -> None:
        self.quit = self.pause = self.restart = False
        self.speed = 0
        self.seek = 0


def loop_keys(events: Iterable[pygame.event.Event], sinks: Sequence[Any] = ()) -> LoopKeys:
    """The loop keys of ``events``; every event is handed to the ``handle_event`` of each of
    ``sinks`` first (an input device, the 3D view's camera key)."""
    keys = LoopKeys()
    for ev in events:
        for sink in sinks:
            handle = getattr(sink, "handle_event", None)
            if handle is not None:
                handle(ev)
        if ev.type == pygame.QUIT:
            keys.quit = True
        elif ev.type == pygame.KEYDOWN:
            k = ev.key
            if k in (pygame.K_ESCAPE, pygame.K_q):
                keys.quit = True
            elif k in (pygame.K_p, pygame.K_SPACE):
                keys.pause = not keys.pause
            elif k == pygame.K_r:
                keys.restart = True
            elif k in (pygame.K_PLUS, pygame.K_EQUALS, pygame.K_KP_PLUS):
                keys.speed += 1
            elif k in (pygame.K_MINUS, pygame.K_KP_MINUS):
                keys.speed -= 1
            elif k == pygame.K_LEFT:
                keys.seek -= 1
            elif k == pygame.K_RIGHT:
                keys.seek += 1
    return keys


def open_window(size: tuple[int, int], title: str = "Skeleton") -> pygame.Surface:
    """Initialise pygame's display and fonts (not audio) and open the window."""
    pygame.display.init()
    pygame.font.init()
    pygame.display.set_caption(title)
    return pygame.display.set_mode(size)


def close_window() -> None:
    """Close the window (pygame's display)."""
    pygame.display.quit()


def post_quit(signum: int) -> None:
    """Ask the loop to end at its next frame, as the window's close button does (a signal
    handler: Ctrl-C, SIGTERM, SIGHUP)."""
    pygame.event.post(pygame.event.Event(pygame.QUIT))


def headless() -> bool:
    """True when pygame draws to no screen (SDL_VIDEODRIVER dummy or offscreen, or the
    driver SDL chose once the display is open)."""
    if os.environ.get("SDL_VIDEODRIVER", "") in ("dummy", "offscreen"):
        return True
    return bool(pygame.display.get_init()) and pygame.display.get_driver() in (
        "dummy",
        "offscreen",
    )
