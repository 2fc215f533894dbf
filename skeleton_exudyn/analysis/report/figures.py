"""A report's figures: chapter 5's plots of the runs, one PNG each, and the overview page."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skeleton_exudyn.analysis import telemetry as tm
from skeleton_exudyn.analysis.report.summary import Run, TrackInfo
from skeleton_exudyn.run.energy import log_energy_budget
from skeleton_exudyn.run.results import at_stations
from track_builder.files import write_atomic

CONTACT_LABELS = ("1 left front", "2 right front", "3 left rear", "4 right rear")


@dataclass(frozen=True)
class Figure:
    """One figure: file stem, title, thesis figure, number of stacked axes, drawing function.

    ``draw(axes, runs, info)`` draws into the given axes; the same function draws the
    stand-alone PNG and the overview page's panel.
    """

    name: str
    title: str
    thesis: str
    rows: int
    draw: Callable[[list, list[Run], TrackInfo], None]
    three_d: bool = False


def _outline(ax, runs: list[Run], info: TrackInfo, three_d: bool = False) -> None:
    if not info.has_outline:
        return
    grid = info.track.grid
    lo = min(float(r["s"].min()) for r in runs) - 20.0
    hi = max(float(r["s"].max()) for r in runs) + 20.0
    sel = (np.asarray(grid.s) >= lo) & (np.asarray(grid.s) <= hi)
    pts = np.asarray(grid.points)[sel]
    for edge in (pts[:, 0], pts[:, -1]):
        if three_d:
            ax.plot(edge[:, 0], edge[:, 1], edge[:, 2], color="0.6", lw=0.8)
        else:
            ax.plot(edge[:, 0], edge[:, 1], color="0.6", lw=0.8)
    if len(pts) and not three_d:
        ax.plot([], [], color="0.6", lw=0.8, label="track walls")


def _timing_marks(ax, run: Run, info: TrackInfo, three_d: bool = False) -> None:
    if not info.timing_points:
        return
    groups: dict[float, list[str]] = {}
    for name, st in info.timing_points:  # points at one station share one label
        groups.setdefault(round(st, 3), []).append(name)
    stations = list(groups)
    pos = at_stations(run.t, run["s"], stations, values=run["pos"])
    for st, p in zip(stations, pos, strict=True):
        if not np.all(np.isfinite(p)):
            continue
        if three_d:
            ax.scatter([p[0]], [p[1]], [p[2]], color="k", s=8)
        else:
            ax.plot(p[0], p[1], "k|", ms=8)
            ax.annotate(
                " / ".join(groups[st]),
                (p[0], p[1]),
                fontsize=7,
                xytext=(3, 3),
                textcoords="offset points",
            )


def draw_path_xy(axes, runs, info) -> None:
    """Path of the centre of mass seen from above (m), on the track outline."""
    ax = axes[0]
    _outline(ax, runs, info)
    for r in runs:
        ax.plot(r["pos"][:, 0], r["pos"][:, 1], lw=1.2, label=f"path {r.label}")
    _timing_marks(ax, runs[0], info)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.legend(fontsize=7, loc="best")


def draw_path_3d(axes, runs, info) -> None:
    """Path of the centre of mass in 3D (m), on the track outline."""
    ax = axes[0]
    _outline(ax, runs, info, three_d=True)
    for r in runs:
        ax.plot(r["pos"][:, 0], r["pos"][:, 1], r["pos"][:, 2], lw=1.2, label=r.label)
    _timing_marks(ax, runs[0], info, three_d=True)
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_zlabel("Z [m]")


def _curve_spans(ax, info: TrackInfo) -> None:
    lo, hi = ax.get_xlim()
    for n, s0, s1 in info.curves:
        if s1 >= lo and s0 <= hi:
            ax.axvspan(s0, s1, color="tab:blue", alpha=0.08, lw=0)
            ax.text(
                0.5 * (s0 + s1),
                0.98,
                f"C{n}",
                transform=ax.get_xaxis_transform(),
                ha="center",
                va="top",
                fontsize=7,
                color="tab:blue",
            )
    ax.set_xlim(lo, hi)


def draw_lateral(axes, runs, info) -> None:
    """Lateral position u across the section (m) over station, curves shaded."""
    ax = axes[0]
    for r in runs:
        ax.plot(r["s"], r["u"], lw=1.0, label=r.label)
    ax.axhline(0.0, color="0.5", lw=0.6)
    _curve_spans(ax, info)
    ax.set_xlabel("station s [m]")
    ax.set_ylabel("lateral position u [m] (+ left)")


def _series(
    ax,
    x: np.ndarray,
    cols: np.ndarray,
    labels: Sequence[str],
    xlabel: str,
    ylabel: str,
    total: np.ndarray | None = None,
    total_label: str = "",
    ncol: int = 4,
) -> None:
    """Columns of ``cols`` (n, k) against x, optionally a bold total, labelled axes."""
    for y, lab in zip(np.asarray(cols).T, labels, strict=True):
        ax.plot(x, y, lw=0.9, label=lab)
    if total is not None:
        ax.plot(x, total, "k", lw=1.2, label=total_label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7, ncol=ncol)


def draw_speed(axes, runs, info) -> None:
    """Velocity components and speed of the centre of mass (m/s) over time."""
    r = runs[0]
    _series(
        axes[0],
        r.t,
        r["vel"],
        ["v_X", "v_Y", "v_Z"],
        "t [s]",
        "velocity of S [m/s]",
        r.d["speed"],
        "|v|",
    )


def draw_acceleration(axes, runs, info) -> None:
    """Acceleration components and magnitude of the centre of mass (m/s^2) over time."""
    r = runs[0]
    _series(
        axes[0],
        r.t,
        r.d["acc"],
        ["a_X", "a_Y", "a_Z"],
        "t [s]",
        "acceleration of S [m/s²]",
        r.d["acc_mag"],
        "|a|",
    )


def draw_g_load(axes, runs, info) -> None:
    """Normal load in g over station."""
    ax = axes[0]
    for r in runs:
        ax.plot(r["s"], r.d["g_load"], lw=1.0, label=r.label)
    ax.axhline(1.0, color="0.5", lw=0.6, ls="--")
    _curve_spans(ax, info)
    ax.set_xlabel("station s [m]")
    ax.set_ylabel("load normal to track [g]")


def draw_angles(axes, runs, info) -> None:
    """Yaw, pitch and roll (deg) over time."""
    r = runs[0]
    series = [
        (r.d["ypr"], "angle [deg]"),
        (r.d["ypr_rate"], "rate [deg/s]"),
        (r.d["ypr_acc"], "acceleration [deg/s²]"),
    ]
    for ax, (x, lab) in zip(axes, series, strict=True):
        for i, n in enumerate(("yaw", "pitch", "roll")):
            ax.plot(r.t, np.degrees(x[:, i]), lw=0.9, label=n)
        ax.set_ylabel(lab)
    axes[0].legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("t [s]")


def draw_steering(axes, runs, info) -> None:
    """Steering moments M_alpha and M_HS (N m) over time."""
    r = runs[0]
    params = r.log.meta.get("params") or {}
    for ax, key, lab, lim in (
        (axes[0], "m_alpha", "M_α [N m]", params.get("m_alpha_max")),
        (axes[1], "m_hs", "M_HS [N m]", params.get("m_hs_max")),
    ):
        ax.plot(r.t, r[key], lw=1.0)
        if isinstance(lim, (int, float)):
            for sign in (-1, 1):
                ax.axhline(sign * lim, color="0.5", lw=0.6, ls="--")
        ax.set_ylabel(lab)
    axes[-1].set_xlabel("t [s]")


def draw_steer_angles(axes, runs, info) -> None:
    """Runner steer angles delta_k (deg) over time."""
    r = runs[0]
    _series(
        axes[0],
        r.t,
        np.degrees(r["delta"]),
        CONTACT_LABELS,
        "t [s]",
        "steer angle δ_k [deg]",
        ncol=2,
    )


def draw_lambda(axes, runs, info) -> None:
    """Normal force of each runner contact (N) over time."""
    r = runs[0]
    _series(
        axes[0],
        r.t,
        r["lam"],
        [f"λ {k}" for k in CONTACT_LABELS],
        "t [s]",
        "normal force [N] (+ compression)",
        r.d["lam_sum"],
        "Σ λ_k",
        ncol=3,
    )


def draw_lambda_weight(axes, runs, info) -> None:
    """Sum of the normal forces against m g cos(roll) (N) over time."""
    r = runs[0]
    weights = np.column_stack([r.weight_normal, r.weight_body_normal])
    _series(
        axes[0],
        r.t,
        weights,
        ["m g cos(roll) (eq. 5.1)", "m g cos(pitch) cos(roll)"],
        "t [s]",
        "force [N]",
        r.d["lam_sum"],
        "Σ λ_k",
        ncol=1,
    )
    c = tm.correlation(r.d["lam_sum"], r.weight_normal)
    axes[0].set_title(
        "correlation with eq. 5.1: " + ("n/a" if c is None else f"{c:.3f}"), fontsize=8
    )


def _per_step(
    ax, y: np.ndarray, marked: np.ndarray, marked_label: str, ylabel: str, label: str = ""
) -> None:
    """A per-step series over the step number (1, 2, ...) with some steps marked in red."""
    k = np.arange(1, len(y) + 1)
    ax.plot(k, y, lw=0.7, color="tab:blue", label=label or None)
    ax.plot(k[marked], y[marked], "r.", ms=3, label=marked_label)
    ax.set_xlabel("time step")
    ax.set_ylabel(ylabel)


def draw_energy(axes, runs, info) -> None:
    """Change of the total energy per step (J), the steps where it rises marked."""
    de = tm.energy_change(runs[0]["energy"])
    up = de > 0
    _per_step(axes[0], de, up, f"rises: {int(up.sum())}", "energy change per step [J]")
    axes[0].legend(fontsize=7)


# stacked channels of the budget figure: key, label, colour
_BUDGET_BARS = (
    ("drag", "drag", "tab:blue"),
    ("runner_friction", "runner friction", "tab:orange"),
    ("cornering_slip_front", "cornering slip, front", "tab:green"),
    ("cornering_slip_rear", "cornering slip, rear", "tab:olive"),
    ("body", "body on the walls", "tab:red"),
    ("contact_damping", "contact damping", "tab:purple"),
    ("frame_damping", "frame damping", "tab:brown"),
    ("numerical", "numerical", "tab:gray"),
)


def draw_energy_budget(axes, runs, info) -> None:
    """Energy taken per track section and channel (stacked, kJ), shares in the legend."""
    ax = axes[0]
    budget = log_energy_budget(runs[0].log)
    if budget is None or not budget["energy_budget_sections"]:
        ax.text(0.5, 0.5, "no energy columns in this log", ha="center", transform=ax.transAxes)
        return
    secs = budget["energy_budget_sections"]
    names = list(secs)
    x = np.arange(len(names))
    pos = np.zeros(len(names))
    neg = np.zeros(len(names))
    total, dissipated = budget["energy_budget"], budget["energy_dissipated"]
    for key, label, colour in _BUDGET_BARS:
        v = np.array([secs[n][key] for n in names]) / 1e3
        base = np.where(v >= 0, pos, neg)
        tag = f"{label} ({100 * total[key] / dissipated:.1f} %)" if dissipated else label
        ax.bar(x, v, bottom=base, color=colour, label=tag, width=0.8)
        pos += np.where(v >= 0, v, 0.0)
        neg += np.where(v < 0, v, 0.0)
    ax.set_xticks(x)
    ax.set_xticklabels(names, rotation=90, fontsize=7)
    ax.set_ylabel("energy taken [kJ]")
    ax.set_title(f"{budget['energy_dissipated'] / 1e3:.1f} kJ dissipated", fontsize=8)
    ax.legend(fontsize=6, ncol=2)


def draw_step_time(axes, runs, info) -> None:
    """Computation time per step (ms), the steps slower than dt marked."""
    ax = axes[0]
    r = runs[0]
    w = r["step_wall"][1:] * 1e3
    _per_step(ax, w, w > r.dt * 1e3, "longer than Δt", "computation time [ms]", "computation time")
    ax.axhline(r.dt * 1e3, color="k", lw=0.8, ls="--", label=f"Δt = {r.dt * 1e3:g} ms")
    count, share = tm.slow_steps(r["step_wall"], r.dt)
    pct = "n/a" if not math.isfinite(share) else f"{100 * share:.2f} %"
    ax.set_title(f"{count} of {len(w)} steps slower than Δt ({pct})", fontsize=8)
    ax.legend(fontsize=7)


def draw_iterations(axes, runs, info) -> None:
    """Newton iterations per step over time."""
    ax = axes[0]
    r = runs[0]
    it = r["iterations"][1:]
    ax.step(np.arange(1, len(it) + 1), it, lw=0.8, where="mid")
    ax.set_xlabel("time step")
    ax.set_ylabel("Newton iterations")


def draw_iterations_roll(axes, runs, info) -> None:
    """Newton iterations per step against the roll angle."""
    ax = axes[0]
    r = runs[0]
    ax.plot(np.degrees(r.roll[1:]), r["iterations"][1:], ".", ms=3)
    ax.set_xlabel("roll [deg]")
    ax.set_ylabel("Newton iterations")


def draw_speed_station(axes, runs, info) -> None:
    """Speed (km/h) over station, one line per run."""
    ax = axes[0]
    for r in runs:
        ax.plot(r["s"], 3.6 * r.d["speed"], lw=1.0, label=r.label)
    _curve_spans(ax, info)
    ax.set_xlabel("station s [m]")
    ax.set_ylabel("speed [km/h]")
    ax.legend(fontsize=7)


def draw_delta_time(axes, runs, info) -> None:
    """Time difference B - A (s) over the common stations of two runs."""
    ax = axes[0]
    a, b = runs
    st, d = tm.delta_time(a.t, a["s"], b.t, b["s"])
    ax.plot(st, d, "k", lw=1.2)
    ax.fill_between(st, 0, d, where=d > 0, color="tab:red", alpha=0.3, label=f"{b.label} loses")
    ax.fill_between(st, 0, d, where=d < 0, color="tab:green", alpha=0.3, label=f"{b.label} gains")
    ax.axhline(0.0, color="0.5", lw=0.6)
    if len(st):
        _curve_spans(ax, info)
    ax.set_xlabel("station s [m]")
    ax.set_ylabel(f"Δt ({b.label} − {a.label}) [s]")
    ax.legend(fontsize=7)


RUN_FIGURES = (
    Figure("path_xy", "Path from above", "Fig. 5.1/5.2", 1, draw_path_xy),
    Figure("path_3d", "Path in 3D", "Fig. 5.3", 1, draw_path_3d, three_d=True),
    Figure("lateral_u", "Lateral position over station", "", 1, draw_lateral),
    Figure("speed", "Velocity of the centre of mass", "Fig. 5.6", 1, draw_speed),
    Figure("acceleration", "Acceleration of the centre of mass", "Fig. 5.7", 1, draw_acceleration),
    Figure("g_load", "G-load normal to the track", "", 1, draw_g_load),
    Figure("angles", "Yaw, pitch, roll with rates and accelerations", "Fig. 5.8", 3, draw_angles),
    Figure("steering", "Steering inputs", "Fig. 5.5", 2, draw_steering),
    Figure("steer_angles", "Steer angles of the four contacts", "Fig. 5.10", 1, draw_steer_angles),
    Figure("lambda", "Runner normal forces and their sum", "Fig. 5.4", 1, draw_lambda),
    Figure(
        "lambda_weight",
        "Sum of normal forces vs weight normal to the track",
        "Fig. 5.15",
        1,
        draw_lambda_weight,
    ),
    Figure("energy", "Energy change per step", "Fig. 5.9", 1, draw_energy),
    Figure("energy_budget", "Energy-loss budget by track section", "", 1, draw_energy_budget),
    Figure("step_time", "Computation time per step", "Fig. 5.11/5.13", 1, draw_step_time),
    Figure("iterations", "Newton iterations per step", "Fig. 5.12/5.14", 1, draw_iterations),
    Figure(
        "iterations_roll", "Newton iterations against roll", "Fig. 5.16", 1, draw_iterations_roll
    ),
)
COMPARE_FIGURES = (
    Figure("compare_path_xy", "Paths from above", "", 1, draw_path_xy),
    Figure("compare_speed", "Speed over station", "", 1, draw_speed_station),
    Figure("compare_delta_time", "Time gained or lost over station", "", 1, draw_delta_time),
)


def _title(fig: Figure, runs: list[Run]) -> str:
    who = runs[0].label if len(runs) == 1 else " vs ".join(r.label for r in runs)
    ref = f" ({fig.thesis})" if fig.thesis else ""
    return f"{fig.title}{ref} — {who}"


def _axes(mfig, fig: Figure) -> list:
    if fig.three_d:
        return [mfig.add_subplot(1, 1, 1, projection="3d")]
    axes = [mfig.add_subplot(fig.rows, 1, 1)]
    for i in range(1, fig.rows):
        axes.append(mfig.add_subplot(fig.rows, 1, i + 1, sharex=axes[0]))
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    return axes


def render_figure(fig: Figure, runs: list[Run], info: TrackInfo, path: Path) -> None:
    """Draw one figure to a PNG file (8 in wide, 110 dpi)."""
    import matplotlib.pyplot as plt

    height = 4.5 if fig.rows == 1 else 2.3 * fig.rows + 0.8
    if fig.three_d:
        height = 6.5  # the 3D box is a cube: give it a square-ish canvas
    mfig = plt.figure(figsize=(8.0, height))
    axes = _axes(mfig, fig)
    fig.draw(axes, runs, info)
    for ax in axes:
        ax.grid(True, lw=0.3, alpha=0.5)
    mfig.suptitle(_title(fig, runs), fontsize=10)
    # fixed margins: much faster than a layout engine, and every label fits at this size
    top = 1.0 - 0.55 / height
    if fig.three_d:
        mfig.subplots_adjust(left=0.0, right=0.95, bottom=0.02, top=top)
    else:
        mfig.subplots_adjust(left=0.11, right=0.97, bottom=0.5 / height, top=top, hspace=0.08)
    # through an exclusive temporary: the caller's folder was checked by the --force rule
    write_atomic(path, lambda fh: mfig.savefig(fh, dpi=110, format="png"), force=True)
    plt.close(mfig)


def render_overview(
    images: Sequence[Path],
    path: Path,
    title: str,
    cols: int = 4,
    shrink: int = 2,
    text: Sequence[str] = (),
) -> None:
    """One page tiling already rendered figure PNGs (each shrunk by ``shrink``), with a title
    and, in the first free cell, lines of ``text``."""
    from PIL import Image, ImageDraw, ImageFont  # Pillow comes with matplotlib

    tiles = []
    for p in images:
        with Image.open(p) as im:
            tiles.append(im.convert("RGB").reduce(shrink))
    cw = max(t.width for t in tiles)
    if text:
        tiles.append(Image.new("RGB", (cw, max(tiles[0].height, 40 + 17 * len(text))), "white"))
    cols = min(cols, len(tiles))
    rows = math.ceil(len(tiles) / cols)
    row_h = [max(t.height for t in tiles[r * cols : (r + 1) * cols]) for r in range(rows)]
    lines = title.splitlines()
    head = 16 + 26 * len(lines)
    page = Image.new("RGB", (cols * cw, head + sum(row_h)), "white")
    draw = ImageDraw.Draw(page)
    y = head
    for r in range(rows):
        for c, tile in enumerate(tiles[r * cols : (r + 1) * cols]):
            page.paste(tile, (c * cw, y))
            if text and r * cols + c == len(tiles) - 1:
                font = ImageFont.load_default(size=13)
                for i, line in enumerate(text):
                    draw.text((c * cw + 20, y + 20 + 17 * i), line, fill="black", font=font)
        y += row_h[r]
    for i, line in enumerate(lines):
        font = ImageFont.load_default(size=20 if i == 0 else 14)
        draw.text((page.width // 2, 10 + 26 * i), line, fill="black", font=font, anchor="ma")
    page.save(path, format="PNG")
