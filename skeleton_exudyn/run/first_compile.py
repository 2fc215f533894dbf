"""The first run after an install compiles the physics kernels (Numba, ``cache=True``): say so
while it happens, with progress, and keep that time out of the run's realtime factors.

:func:`warm_kernels` looks for the kernels' entries in Numba's cache (the index file of
every compiled function of the sled model, the surface queries and, for the reference
backend, its integrator). When some are missing it prints one line, shows a bar of the
kernels compiled so far (the cache's index files appearing, polled from a thread), and takes
a few steps of the scene in a throw-away session so that the compilation happens here; the
timed run that follows finds every kernel compiled. With every kernel cached it does
nothing and costs nothing.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path
from types import ModuleType

from skeleton_exudyn.run.scene import Scene


def _kernel_modules(backend: str) -> list[ModuleType]:
    import skeleton_exudyn.model.contact as contact
    import skeleton_exudyn.model.entry_points as entry_points
    import skeleton_exudyn.model.forces as forces
    import skeleton_exudyn.model.laws as laws
    import skeleton_exudyn.model.layout as layout
    import skeleton_exudyn.model.surface_access as surface_access
    import track_builder.surface as surface

    mods = [layout, laws, surface_access, contact, forces, entry_points, surface]
    if backend == "reference":
        import skeleton_exudyn.solvers.alpha_kernels as alpha_kernels
        import skeleton_exudyn.solvers.reference_kernels as reference_kernels

        mods += [alpha_kernels, reference_kernels]
    return mods


# kernels every step of a backend calls: while their cache entries are missing, the run is
# the first after an install (the other kernels are counted for the progress bar only; some
# are used by other commands and stay uncompiled after a run)
_EVERY_STEP = {
    "exudyn": ("evaluate_nb", "step_record_nb"),
    "reference": ("evaluate_nb", "step_record_nb", "sled_step_nb"),
}
# and the contact mode's own kernels of the Exudyn backend (its user functions)
_EVERY_STEP_CONTACT = {
    "compliant": ("exudyn_force_nb",),
    "bilateral": ("exudyn_constraint_nb", "exudyn_constraint_jacobian_nb"),
}


def _index(f) -> Path | None:
    cache_file = getattr(getattr(f, "_cache", None), "_cache_file", None)
    index = getattr(cache_file, "_index_path", None)
    return None if index is None else Path(index)


def missing_kernels(
    backend: str, every_step: bool = False, contact: str = "compliant"
) -> list[Path]:
    """Index files of Numba's cache of the kernels of ``backend`` that are not there yet
    (``every_step``: of the kernels each step calls only, with the ``contact`` mode's)."""
    from numba.core.registry import CPUDispatcher

    wanted = set(_EVERY_STEP.get(backend, ()))
    if backend == "exudyn":
        wanted |= set(_EVERY_STEP_CONTACT.get(contact, ()))

    out: list[Path] = []
    for mod in _kernel_modules(backend):
        for name in dir(mod):
            f = getattr(mod, name)
            if not isinstance(f, CPUDispatcher) or f.targetoptions.get("inline") == "always":
                continue  # an inlined function is compiled inside its callers only
            if every_step and name not in wanted:
                continue
            index = _index(f)
            if index is not None and not os.path.exists(index):
                out.append(index)
    return out


def warm_kernels(scene: Scene, track, *, progress: bool = True) -> float:
    """Compile the kernels a run of ``scene`` needs if they are not cached yet; returns the
    seconds it took (0.0 when nothing was missing). ``progress``: the line and the bar on
    stderr."""
    if not missing_kernels(scene.solver.backend, every_step=True, contact=scene.solver.contact):
        return 0.0
    missing = missing_kernels(scene.solver.backend)
    from skeleton_exudyn.run.session import run_scene

    t0 = time.perf_counter()
    bar, stop = None, threading.Event()
    if progress:
        from tqdm import tqdm

        print(
            f"skeleton: compiling the physics kernels ({len(missing)} functions; the first run "
            "after an install only, cached afterwards)",
            file=sys.stderr,
        )
        bar = tqdm(total=len(missing), unit="kernel", desc="compiling", file=sys.stderr)

        def poll() -> None:
            while not stop.wait(0.25):
                bar.n = sum(1 for p in missing if p.exists())
                bar.refresh()

        threading.Thread(target=poll, daemon=True).start()
    try:
        short = replace(scene, duration=5 * scene.solver.dt, log=None)
        with tempfile.TemporaryDirectory(prefix="skeleton-compile-") as tmp:
            run_scene(short, out=Path(tmp) / "warm.npz", track=track, progress=False)
    finally:
        stop.set()
        if bar is not None:
            bar.n = sum(1 for p in missing if p.exists())
            bar.close()
    return time.perf_counter() - t0
