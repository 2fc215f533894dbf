"""Comparisons of two run logs: one scene's on both backends, or any two runs.

The logs of a scene on both backends are run by :mod:`skeleton_exudyn.studies.backends`;
here they are only read. Both ways go through :func:`compare_logs`: the two logs are put on
common instants (the coarser log's times inside the overlap, the other log linearly
interpolated) and on common stations for the speed, and the differences (B - A) of position,
speed, yaw/pitch/roll and the normal-force sum are reported as max and RMS over the overlap
and at its end, with the split-time differences, the per-step cost, realtime factor and
Newton iterations of each. ``write_plots`` draws the overlays (path from above, speed over
station, normal-force sum over time, differences over time) as PNG files.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from skeleton_exudyn.analysis import telemetry as tm
from skeleton_exudyn.run.energy import budget_difference, log_energy_budget
from skeleton_exudyn.run.results import at_stations, crossings
from skeleton_exudyn.run.runlog import RunLog, read_runlog
from track_builder.files import check_folder_target, make_folder

if TYPE_CHECKING:
    from skeleton_exudyn.studies.backends import BackendRuns


# --- numbers -------------------------------------------------------------------------------


def _stats(diff: np.ndarray) -> dict[str, float]:
    """max |d|, RMS and end value of a difference series (n,)."""
    d = np.asarray(diff, dtype=float)
    return {
        "max": float(np.max(np.abs(d))),
        "rms": float(np.sqrt(np.mean(d * d))),
        "end": float(d[-1]),
    }


def _interp_rows(x_new: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Linear interpolation of the rows of y (n, ...) given at x (n,) onto x_new (m,)."""
    y = np.asarray(y, dtype=float)
    flat = y.reshape(len(y), -1)
    out = np.column_stack([np.interp(x_new, x, flat[:, j]) for j in range(flat.shape[1])])
    return out.reshape((len(x_new),) + y.shape[1:])


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angle differences into (-pi, pi], rad."""
    return np.arctan2(np.sin(angle), np.cos(angle))


def run_cost(log: RunLog) -> dict[str, Any]:
    """Per-step cost, realtime factor and Newton iterations of one log (stepped rows only)."""
    wall = np.asarray(log["step_wall"][1:], dtype=float)
    its = np.asarray(log["iterations"][1:], dtype=float)
    t = log["t"]
    sim = float(t[-1] - t[0])
    total = float(wall.sum())
    dt = log.dt
    return {
        "steps": int(len(wall)),
        "dt": dt,
        "step_us_mean": float(1e6 * wall.mean()) if len(wall) else None,
        "step_us_median": float(1e6 * np.median(wall)) if len(wall) else None,
        "step_us_max": float(1e6 * wall.max()) if len(wall) else None,
        "realtime_factor": sim / total if total > 0 else None,
        "slow_steps": int(np.count_nonzero(wall > dt)) if np.isfinite(dt) else None,
        "iterations_mean": float(its.mean()) if len(its) else None,
        "iterations_max": int(its.max()) if len(its) else None,
    }


def _splits(log: RunLog) -> dict[str, float]:
    splits = log.result.get("splits")
    if isinstance(splits, dict) and splits:
        return {str(k): float(v) for k, v in splits.items() if v is not None}
    found = crossings(log, log.meta.get("timing_points") or [])
    return {k: v for k, v in found.items() if v is not None}


def run_summary(log: RunLog, label: str) -> dict[str, Any]:
    """What is reported of one run beside the differences."""
    speed = tm.speed(log["vel"])
    return {
        "label": label,
        "log": str(log.path),
        "backend": log.meta.get("backend"),
        "contact": (log.meta.get("solver") or {}).get("contact"),
        "stop_reason": log.result.get("stop_reason"),
        "finished": log.result.get("finished"),
        "final_t": float(log["t"][-1]),
        "final_s": float(log["s"][-1]),
        "final_speed": float(speed[-1]),
        "max_speed": float(speed.max()),
        "splits": _splits(log),
        **run_cost(log),
    }


def compare_logs(a: RunLog, b: RunLog, labels: tuple[str, str] = ("A", "B")) -> dict[str, Any]:
    """Differences B - A of two runs (see module docstring); SI units, angles in degrees.

    Raises ValueError when the runs share no time interval.
    """
    ta, tb = np.asarray(a["t"], dtype=float), np.asarray(b["t"], dtype=float)
    t0, t1 = max(ta[0], tb[0]), min(ta[-1], tb[-1])
    if not t1 > t0:
        raise ValueError(
            f"{a.path} and {b.path} share no time interval "
            f"([{ta[0]:g}, {ta[-1]:g}] s vs [{tb[0]:g}, {tb[-1]:g}] s)"
        )
    # the coarser log's instants inside the overlap; the other is interpolated onto them
    rate_a = len(ta) / max(ta[-1] - ta[0], 1e-12)
    rate_b = len(tb) / max(tb[-1] - tb[0], 1e-12)
    base = ta if rate_a <= rate_b else tb
    t = base[(base >= t0 - 1e-12) & (base <= t1 + 1e-12)]

    def on_t(log: RunLog, tt: np.ndarray, name: str) -> np.ndarray:
        return _interp_rows(t, tt, log[name])

    pos_a, pos_b = on_t(a, ta, "pos"), on_t(b, tb, "pos")
    speed_a = np.linalg.norm(on_t(a, ta, "vel"), axis=1)
    speed_b = np.linalg.norm(on_t(b, tb, "vel"), axis=1)
    ypr_a = _interp_rows(t, ta, tm.yaw_pitch_roll(a["quat"]))
    ypr_b = _interp_rows(t, tb, tm.yaw_pitch_roll(b["quat"]))
    lam_a = np.interp(t, ta, tm.lambda_sum(a["lam"]))
    lam_b = np.interp(t, tb, tm.lambda_sum(b["lam"]))
    dang = np.degrees(_wrap(ypr_b - ypr_a))
    diffs: dict[str, Any] = {
        "position_m": _stats(np.linalg.norm(pos_b - pos_a, axis=1)),
        "lateral_u_m": _stats(np.interp(t, tb, b["u"]) - np.interp(t, ta, a["u"])),
        "station_s_m": _stats(np.interp(t, tb, b["s"]) - np.interp(t, ta, a["s"])),
        "speed_mps": _stats(speed_b - speed_a),
        "yaw_deg": _stats(dang[:, 0]),
        "pitch_deg": _stats(dang[:, 1]),
        "roll_deg": _stats(dang[:, 2]),
        "lambda_sum_N": _stats(lam_b - lam_a),
    }
    # speed over station: both speeds where each first reaches the stations both reached
    lo, hi = max(a["s"][0], b["s"][0]), min(np.max(a["s"]), np.max(b["s"]))
    if hi > lo:
        stations = np.linspace(lo, hi, max(2, int((hi - lo) / 0.5) + 1))
        va = at_stations(ta, a["s"], stations, tm.speed(a["vel"]))
        vb = at_stations(tb, b["s"], stations, tm.speed(b["vel"]))
        ok = np.isfinite(va) & np.isfinite(vb)
        diffs["speed_on_station_mps"] = _stats(vb[ok] - va[ok])
        common_s = [float(lo), float(hi)]
    else:
        common_s = None
    ra, rb = run_summary(a, labels[0]), run_summary(b, labels[1])
    split_diff = {n: rb["splits"][n] - ra["splits"][n] for n in ra["splits"] if n in rb["splits"]}
    return {
        "a": ra,
        "b": rb,
        "common_time": [float(t[0]), float(t[-1])],
        "common_stations": common_s,
        "samples": int(len(t)),
        "differences": diffs,
        "split_differences": split_diff,
        "energy_difference": budget_difference(log_energy_budget(a), log_energy_budget(b)),
    }


# --- plots ---------------------------------------------------------------------------------


def _draw_lambda_sum(axes, runs, info) -> None:
    ax = axes[0]
    for r in runs:
        ax.plot(r.t, r.d["lam_sum"], lw=1.0, label=r.label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("Σ λ_k, normal force sum [N]")
    ax.legend(fontsize=7)


def _draw_differences(axes, runs, info) -> None:
    a, b = runs
    t = a.t[(a.t >= b.t[0]) & (a.t <= b.t[-1])]
    dpos = np.linalg.norm(_interp_rows(t, b.t, b["pos"]) - _interp_rows(t, a.t, a["pos"]), axis=1)
    dv = np.interp(t, b.t, b.d["speed"]) - np.interp(t, a.t, a.d["speed"])
    droll = np.degrees(_wrap(np.interp(t, b.t, b.roll) - np.interp(t, a.t, a.roll)))
    for ax, y, name in zip(
        axes, (dpos, dv, droll), ("|Δ position| [m]", "Δ speed [m/s]", "Δ roll [deg]"), strict=True
    ):
        ax.plot(t, y, lw=1.0)
        ax.set_ylabel(name)
    axes[-1].set_xlabel("t [s]")


def write_plots(
    log_a: str | Path,
    log_b: str | Path,
    out: str | Path,
    labels: tuple[str, str],
    track: Any = None,
) -> list[str]:
    """Overlay PNGs of two run logs in ``out``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    from skeleton_exudyn.analysis.report.figures import (
        Figure,
        draw_path_xy,
        draw_speed_station,
        render_figure,
    )
    from skeleton_exudyn.analysis.report.summary import load_run, track_info

    runs = [load_run(log_a, labels[0]), load_run(log_b, labels[1])]
    info = track_info(runs[0].log, track=track, load=track is None)
    out = Path(out)
    make_folder(out)
    figures = [
        Figure("compare_path", "Path from above", "Fig. 5.1/5.2", 1, draw_path_xy),
        Figure("compare_speed_station", "Speed over station", "", 1, draw_speed_station),
        Figure("compare_lambda_sum", "Normal-force sum over time", "Fig. 5.4", 1, _draw_lambda_sum),
        Figure("compare_differences", "Differences B - A over time", "", 3, _draw_differences),
    ]
    paths = []
    for fig in figures:
        path = out / f"{fig.name}.png"
        render_figure(fig, runs, info, path)
        paths.append(str(path))
    return paths


# --- commands ------------------------------------------------------------------------------


def compare_backends(runs: BackendRuns) -> dict[str, Any]:
    """The comparison of one scene's logs on both backends (the first backend is A), with
    the plots written beside the logs (run by :func:`studies.backends.run_backends`)."""
    a, b = runs.logs
    comparison = compare_logs(read_runlog(a), read_runlog(b), runs.backends)
    comparison["plots"] = write_plots(a, b, runs.out, runs.backends, track=runs.track)
    comparison["scene"] = runs.scene
    return comparison


def compare_files(
    log_a: str | Path, log_b: str | Path, out: str | Path | None = None, *, force: bool = False
) -> dict[str, Any]:
    """Compare two existing run logs (A = reference of the differences) and plot them into
    ``out`` (a non-empty folder only with ``force``)."""
    a, b = read_runlog(log_a), read_runlog(log_b)
    incomplete = [str(x.path) for x in (a, b) if x.incomplete]
    la, lb = Path(log_a).stem, Path(log_b).stem
    labels = (la, lb) if la != lb else (f"A {la}", f"B {lb}")
    comparison = compare_logs(a, b, labels)
    out = Path(out or Path("compare") / f"{Path(log_a).stem}_vs_{Path(log_b).stem}")
    check_folder_target(out, force=force, what="comparison")
    comparison["plots"] = write_plots(log_a, log_b, out, labels)
    comparison["incomplete"] = incomplete  # logs of runs that were killed (no result)
    return comparison
