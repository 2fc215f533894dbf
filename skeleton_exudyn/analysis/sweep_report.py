"""``skeleton sweep-report``: figures and sensitivities from a sweep's result table.

Reads ``results.parquet`` and ``sweep.json`` of a sweep folder (nothing is re-simulated) and
writes, into ``<folder>/report/`` by default:

* ``finish_time.png`` and ``top_speed.png``: histograms over the runs (finish time of the runs
  that finished; top speed of every run that stepped);
* ``finish_vs_parameters.png``: one panel per varied numeric parameter, its value against the
  finish time;
* ``failures_by_curve.png``: runs that did not finish, by where they stopped (the curve whose
  entry-exit span holds the stop station, else the straight after the last curve passed);
* ``summary.json``: counts, finish-time and top-speed statistics, the sensitivity table and
  the failures by curve and by stop reason.

Sensitivity: a linear least-squares fit of the finish time over the finished runs,
``T = b0 + sum_i b_i x_i``, with every varied numeric parameter at once (the sample must hold
more runs than parameters). Per parameter: ``per_unit`` = b_i (s per unit of the field),
``per_10_percent`` = b_i * 0.1 * mean(x_i) (s for a 10 % change at the mean value),
``per_10_percent_of_range`` = b_i * 0.1 * (max - min) (for a parameter centred near zero, such
as a lateral offset), the standard error of b_i, and the fit's R^2. A random or
Latin-hypercube sweep gives the sensitivities averaged over the sampled ranges; a grid gives
them along its axes.
The report folder is filled only after every file has been rendered.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from skeleton_exudyn.analysis.report import publish
from skeleton_exudyn.studies.sensitivity import sensitivity
from skeleton_exudyn.studies.sweep_file import SweepError
from skeleton_exudyn.studies.sweep_store import read_sweep_meta
from track_builder.files import (
    check_folder_target,
    make_folder,
    make_temp_dir,
    named_in,
    open_input,
)


def read_sweep(folder: str | Path) -> tuple[Any, dict[str, Any]]:
    """(results DataFrame, sweep.json dict) of a sweep folder; SweepError naming the file."""
    import pandas as pd

    folder = Path(folder)
    table, meta_path = folder / "results.parquet", folder / "sweep.json"
    for p in (table, meta_path):
        if not p.is_file():
            raise SweepError(str(p), "<file>", "a sweep folder's results (run skeleton sweep)")
    meta = read_sweep_meta(meta_path)
    try:
        with open_input(table, "results table", None, SweepError) as fh:
            df = pd.read_parquet(fh)
    except SweepError:
        raise
    except Exception as e:  # pyarrow's own error types for a damaged file
        raise SweepError(str(table), "<file>", f"a readable Parquet table ({e})") from e
    return df, meta


def axes_of(meta: dict[str, Any], df) -> list[str]:
    """The sweep's axis columns, in file order."""
    names: list[str] = []
    for r in meta.get("runs", []):
        names += [k for k in r if k != "run_id" and k not in names]
    return [n for n in names if n in df.columns]


def varied_numeric(df, axes: list[str]) -> list[str]:
    """Axes with numbers and more than one distinct value among the rows."""
    out = []
    for a in axes:
        col = df[a]
        numeric = col.map(lambda v: isinstance(v, (int, float)) and not isinstance(v, bool))
        if len(col) and numeric.all() and col.astype(float).nunique() > 1:
            out.append(a)
    return out


def curve_label(station: float, curves: list[tuple[int, float, float]]) -> str:
    """Where a station lies: "C<n>" inside a curve's entry-exit span, else "after C<n>" on
    the straight following the last curve passed ("before C1" ahead of the first)."""
    last = None
    for number, s_in, s_out in curves:
        if s_in <= station <= s_out:
            return f"C{number}"
        if station > s_out:
            last = number
    return f"after C{last}" if last is not None else "before C1"


def _curves(meta: dict[str, Any]) -> tuple[list[tuple[int, float, float]], str]:
    """Curves (number, entry, exit station m) of the sweep's track, and a note."""
    from skeleton_exudyn.run.scene import load_scene
    from skeleton_exudyn.run.session import load_scene_track

    scene = meta.get("scene")
    if not scene:
        return [], "no scene recorded in sweep.json: stops are listed by station only"
    try:
        track = load_scene_track(load_scene(scene), progress=False)
    except (OSError, ValueError) as e:
        return [], f"track not loaded ({e}): stops are listed by station only"
    return [(c.number, float(c.s_entry), float(c.s_exit)) for c in track.curves], ""


def _stats(v: np.ndarray) -> dict[str, Any]:
    v = v[np.isfinite(v)]
    if not len(v):
        return {"count": 0}
    q = np.percentile(v, [5, 50, 95])
    return {
        "count": int(len(v)),
        "mean": float(v.mean()),
        "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
        "min": float(v.min()),
        "max": float(v.max()),
        "p5": float(q[0]),
        "median": float(q[1]),
        "p95": float(q[2]),
    }


def summarize(df, meta: dict[str, Any]) -> dict[str, Any]:
    """The report's numbers (summary.json without the figure list)."""
    axes = axes_of(meta, df)
    varied = varied_numeric(df, axes)
    fin = df[df["finished"].astype(bool)]
    finish = fin["sim_time"].to_numpy(float)
    sens = sensitivity(fin[varied].to_numpy(float).reshape(len(fin), len(varied)), finish, varied)
    failed = df[~df["finished"].astype(bool)]
    curves, note = _curves(meta) if len(failed) else ([], "")
    by_curve: dict[str, int] = {}
    for s in failed["final_s"].to_numpy(float):
        label = (
            "no steps (error)"
            if not np.isfinite(s)
            else (curve_label(float(s), curves) if curves else f"{10 * math.floor(s / 10):.0f} m")
        )
        by_curve[label] = by_curve.get(label, 0) + 1
    return {
        "name": meta.get("name"),
        "runs": int(len(df)),
        "finished": int(len(fin)),
        "not_finished": int(len(failed)),
        "stop_reasons": {str(k): int(v) for k, v in df["stop_reason"].value_counts().items()},
        "axes": axes,
        "varied": varied,
        "finish_time": _stats(finish),
        "top_speed": _stats(df["max_speed"].to_numpy(float)),
        "sensitivity": sens,
        "failures_by_curve": by_curve,
        "failures_note": note,
    }


def sweep_report(
    folder: str | Path, out: str | Path | None = None, *, force: bool = False
) -> dict[str, Any]:
    """Write the report of a sweep folder (see the module docstring); returns the summary.
    An existing non-empty ``out`` is written into only with ``force``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    df, meta = read_sweep(folder)
    summary = summarize(df, meta)
    out = Path(out) if out is not None else Path(folder) / "report"
    replace = check_folder_target(out, force=force, what="report")
    make_folder(out.parent)
    tmp = make_temp_dir(out)
    figures = []
    try:
        fin = df[df["finished"].astype(bool)]

        def save(fig, name: str) -> None:
            fig.savefig(tmp / name, dpi=110)
            plt.close(fig)
            figures.append(name)

        fig, ax = plt.subplots(figsize=(7, 4))
        ax.hist(fin["sim_time"], bins=_bins(len(fin)), color="tab:blue")
        ax.set(
            xlabel="finish time, s",
            ylabel="runs",
            title=f"{summary['name']}: finish time ({len(fin)} of {len(df)} finished)",
        )
        save(fig, "finish_time.png")

        fig, ax = plt.subplots(figsize=(7, 4))
        speeds = df["max_speed"].dropna() * 3.6
        ax.hist(speeds, bins=_bins(len(speeds)), color="tab:orange")
        ax.set(xlabel="top speed, km/h", ylabel="runs", title=f"{summary['name']}: top speed")
        save(fig, "top_speed.png")

        varied = summary["varied"]
        if varied:
            cols = min(3, len(varied))
            rows = math.ceil(len(varied) / cols)
            fig, axs = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows), squeeze=False)
            sens = summary["sensitivity"]["parameters"]
            for ax, name in zip(axs.flat, varied, strict=False):
                ax.scatter(fin[name], fin["sim_time"], s=10)
                if name in sens:
                    ax.set_title(f"{sens[name]['per_10_percent']:+.3f} s per 10 %", fontsize=9)
                ax.set(xlabel=name, ylabel="finish time, s")
            for ax in list(axs.flat)[len(varied) :]:
                ax.set_visible(False)
            fig.tight_layout()
            save(fig, "finish_vs_parameters.png")

        by_curve = summary["failures_by_curve"]
        if by_curve:  # no chart when every run finished (an empty one says nothing)
            fig, ax = plt.subplots(figsize=(7, 4))
            ax.bar(list(by_curve), list(by_curve.values()), color="tab:red")
            ax.set(
                ylabel="runs not finished",
                title=f"{summary['name']}: where runs stopped "
                f"({summary['not_finished']} of {summary['runs']})",
            )
            save(fig, "failures_by_curve.png")

        publish(tmp, out, figures, summary, replace=replace)
    except OSError as e:
        raise named_in(e, out, tmp) from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return summary


def format_summary(summary: dict[str, Any]) -> str:
    """The report's result as text: runs, finish time, the sensitivity table (s per unit and
    per 10 % of each varied field) and where unfinished runs stopped."""
    lines = [
        f"{summary['name']}: {summary['runs']} runs, {summary['finished']} finished, "
        f"{summary['not_finished']} not finished"
    ]
    ft = summary["finish_time"]
    if ft.get("count"):
        lines.append(
            f"  finish time {ft['median']:.3f} s median, {ft['p5']:.3f} - {ft['p95']:.3f} s "
            f"(5-95 %), {ft['min']:.3f} - {ft['max']:.3f} s"
        )
    sens = summary["sensitivity"]
    if sens["parameters"]:
        r2 = "n/a" if sens["r2"] is None else f"{sens['r2']:.3f}"
        lines.append(
            f"  sensitivity of the finish time (linear fit of {sens['runs']} runs, R^2 {r2}):"
        )
        lines.append(f"  {'field':<28s} {'s per unit':>12s} {'+- sd':>10s} {'s per 10 %':>11s}")
        for name, p in sens["parameters"].items():
            sd = "" if p["stderr_per_unit"] is None else f"{p['stderr_per_unit']:.3g}"
            lines.append(
                f"  {name:<28.28s} {p['per_unit'] + 0.0:12.4g} {sd:>10s} "
                f"{p['per_10_percent'] + 0.0:+11.4f}"
            )
    if sens.get("note"):
        lines.append(f"  note: {sens['note']}")
    for where, n in summary["failures_by_curve"].items():
        lines.append(f"  stopped at {where}: {n}")
    return "\n".join(lines)


def _bins(n: int) -> int:
    return max(5, min(40, int(math.sqrt(max(n, 1))) * 2))
