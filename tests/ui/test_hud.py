"""The HUD's text cache: texts that change every frame do not push out the steady ones."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
import pygame

from skeleton_exudyn.ui.hud import Hud
from skeleton_exudyn.ui.render import ViewState


def test_steady_texts_and_panels_stay_rendered_while_the_numbers_change():
    pygame.init()
    surface = pygame.Surface((640, 360))
    line = np.stack([np.linspace(0, 100, 50), np.zeros(50)], axis=1)
    hud = Hud((640, 360), line)
    view = dict(pos=np.zeros(3), quat=np.array([1.0, 0, 0, 0]), s=0.0, label="autopilot")
    kept = {}
    for i in range(2000):  # t, speed and s change every frame: 3 new texts a frame
        v = ViewState(t=0.01 * i, vel=np.array([20.0 + 0.01 * i, 0, 0]), **view)
        hud.draw(surface, v, "chase")
        if i == 10:  # the steady ones: status line, moment labels, panels of fixed size
            kept = {k: s for k, s in hud._cache.items() if "autopilot" in str(k)}
            kept.update({k: s for k, s in hud._cache.items() if "M_alpha" in str(k)})
            box = (hud.map.box + 8, hud.map.box + 8)  # the minimap's panel
            kept.update({k: s for k, s in hud._cache.items() if k == ("panel", box)})
    assert len(hud._cache) <= 512 and len(kept) == 3
    # still the surfaces rendered in frame 10 (a cache emptied when full rendered them again
    # every ~2 s, in one frame)
    assert all(hud._cache.get(k) is s for k, s in kept.items())
