"""The first-run compile step: once a run has compiled the kernels every step calls, later
runs find them cached and do nothing (no line, no warm-up, 0 s)."""

from __future__ import annotations

from pathlib import Path

from skeleton_exudyn.run.first_compile import missing_kernels, warm_kernels
from skeleton_exudyn.run.scene import load_scene
from skeleton_exudyn.run.session import load_scene_track, run_scene

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def test_nothing_happens_once_the_kernels_are_cached(tmp_path, capsys) -> None:
    scene = load_scene(SCENES / "straight_incline.toml").with_overrides(duration=0.05)
    track = load_scene_track(scene, progress=False)
    run_scene(scene, out=tmp_path / "a.npz", track=track, progress=False)  # compiles if needed
    assert missing_kernels("exudyn", every_step=True) == []
    capsys.readouterr()
    assert warm_kernels(scene, track, progress=True) == 0.0
    assert capsys.readouterr().err == ""
    # kernels other commands use may stay uncompiled: they do not make every run warm up
    assert len(missing_kernels("exudyn")) >= len(missing_kernels("exudyn", every_step=True))


def test_the_every_step_kernels_exist() -> None:
    """The names the first-run check looks for are compiled kernels (a rename would make it
    look for nothing and never warm up)."""
    from numba.core.registry import CPUDispatcher

    import skeleton_exudyn.model.entry_points as entry_points
    import skeleton_exudyn.solvers.reference_kernels as reference_kernels
    from skeleton_exudyn.run import first_compile

    names = {n for v in first_compile._EVERY_STEP.values() for n in v}
    names |= {n for v in first_compile._EVERY_STEP_CONTACT.values() for n in v}
    for n in names:
        f = getattr(entry_points, n, None) or getattr(reference_kernels, n, None)
        assert isinstance(f, CPUDispatcher), n


def test_inlined_functions_are_not_waited_for() -> None:
    """A function numba inlines into its callers never gets a cache entry of its own: the
    first-run check and its progress bar must not count it (it would never arrive)."""
    from numba.core.registry import CPUDispatcher

    import track_builder.surface as surface
    from skeleton_exudyn.run import first_compile

    inlined = [
        f
        for f in vars(surface).values()
        if isinstance(f, CPUDispatcher) and f.targetoptions.get("inline") == "always"
    ]
    assert inlined
    waited_for = set(first_compile.missing_kernels("exudyn"))
    assert not any(first_compile._index(f) in waited_for for f in inlined)
