"""The play modules keep to their seams: pacing runs without pygame."""

from __future__ import annotations

import subprocess
import sys


def test_frame_pacing_imports_no_pygame():
    code = (
        "import sys; import skeleton_exudyn.ui.pacing as p; "
        "p.Pacer(0.01); p.FrameGC(); p.FrameTimes().stats(); "
        "print('pygame' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
