"""The first-run compile step: once a run has compiled the kernels every step calls, later
runs find them cached and do nothing (no line, no warm-up, 0 s)."""

from __future__ import annotations

from pathlib import Path

from skeleton_exudyn.run.first_compile import _index, missing_kernels, warm_kernels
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


def _run_signatures(scene, out) -> None:
    track = load_scene_track(scene, progress=False)
    run_scene(scene, out=out, track=track, progress=False)


def test_the_compile_plan_has_the_signatures_a_run_calls(tmp_path) -> None:
    """The first run compiles by signature, in two processes: each signature of the plan is
    one a run calls (a wrong one would compile a kernel no run uses, and the run would
    compile the right one again, on one core)."""
    from dataclasses import replace

    from skeleton_exudyn.run.first_compile import _kernel, _plan

    incline = load_scene(SCENES / "straight_incline.toml")
    cases = [
        (load_scene(SCENES / "park_city_autopilot.toml"), True),
        (incline.with_overrides(contact="bilateral"), False),
        (incline.with_overrides(backend="reference"), False),
        # the thesis's nearest-centroid surface: the kernels typed with the packed mesh
        (replace(incline, solver=replace(incline.solver, surface="centroid")), False),
    ]
    for i, (scene, autopilot) in enumerate(cases):
        scene = replace(scene, duration=5 * scene.solver.dt, log=None)
        _run_signatures(scene, tmp_path / f"{i}.npz")
        solver = scene.solver
        background, here = _plan(solver.backend, solver.contact, autopilot, solver.surface)
        assert background and here
        for module, name, sig, after in background + here:
            f = _kernel(module, name)
            # a kernel the run called from Python has its signatures loaded; one only
            # compiled code calls (linked into its callers) has them in its cache index
            sigs = f.signatures or [key[0] for key in f._cache._cache_file._load_index()]
            assert sig in sigs, (scene.solver.backend, name, sig, sigs)
            for prerequisite in after:  # waited for by its cache entry: it has one
                assert _index(_kernel(*prerequisite)) is not None


def test_stopping_the_compile_leaves_no_process(tmp_path, monkeypatch) -> None:
    """Leaving the compile early (an error, Ctrl-C during the track build) ends the
    background process; it compiles into the cache of the environment it was given."""
    from skeleton_exudyn.run.first_compile import KernelCompile

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    scene = load_scene(SCENES / "straight_incline.toml")
    with KernelCompile(scene, [], progress=False) as started:
        proc = started.proc
        assert proc is not None and proc.poll() is None
    assert proc.poll() is not None  # ended, not left running
    assert started.proc is None
