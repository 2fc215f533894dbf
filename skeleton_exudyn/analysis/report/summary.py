"""A report's data and numbers: the runs and the track it reads, and each run's summary."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skeleton_exudyn.analysis import telemetry as tm
from skeleton_exudyn.core.params import G, SledParams
from skeleton_exudyn.run.energy import budget_difference, log_energy_budget
from skeleton_exudyn.run.results import at_stations, contact_counts, crossings
from skeleton_exudyn.run.runlog import RunLog, read_runlog
from skeleton_exudyn.run.session import load_log_track

_CURVE_POINT = re.compile(r"^C(\d+) (in|out)$")


# --- the data a report is made of ---------------------------------------------------------


@dataclass
class Run:
    """One run log with its derived quantities (see :func:`telemetry.derived`)."""

    log: RunLog
    label: str
    d: dict[str, np.ndarray]
    dt: float
    mass: float
    mass_source: str

    def __getitem__(self, name: str) -> np.ndarray:
        return self.log[name]

    @property
    def t(self) -> np.ndarray:
        """Time of each row, s."""
        return self.log["t"]

    @property
    def roll(self) -> np.ndarray:
        """Roll angle of each row, rad."""
        return self.d["ypr"][:, 2]

    @property
    def weight_normal(self) -> np.ndarray:
        """Thesis eq. 5.1, m g cos(roll), N."""
        return tm.weight_normal(self.roll, self.mass)

    @property
    def weight_body_normal(self) -> np.ndarray:
        """Weight along the body normal z', m g cos(pitch) cos(roll), N (includes the slope)."""
        return tm.weight_normal(self.roll, self.mass) * np.cos(self.d["ypr"][:, 1])


def load_run(path: str | Path, label: str | None = None) -> Run:
    """Read a run log (raises RunLogError naming the file) and derive its telemetry."""
    log = read_runlog(path)
    params = log.meta.get("params") or {}
    if isinstance(params, dict) and isinstance(params.get("mass"), (int, float)):
        mass, source = float(params["mass"]), "log meta params.mass"
    else:
        mass, source = SledParams().mass, "default SledParams().mass (not in the log)"
    return Run(log, label or Path(path).stem, tm.derived(log), float(log.dt), mass, source)


@dataclass
class TrackInfo:
    """What a report uses of the track: outline, timing points, curve intervals."""

    track: Any = None
    note: str = ""
    timing_points: list[tuple[str, float]] = field(default_factory=list)
    curves: list[tuple[int, float, float]] = field(default_factory=list)  # number, s in, s out

    @property
    def has_outline(self) -> bool:
        """True when the track (with its section grid) is known, so its outline can be drawn."""
        return self.track is not None and getattr(self.track, "grid", None) is not None

    @property
    def curve_entries(self) -> dict[str, float]:
        """Timing-point name ``C<n> in`` -> entry station of curve n, m."""
        return {f"C{n} in": s0 for n, s0, _ in self.curves}


def track_info(
    log: RunLog, track: Any = None, load: bool = True, progress: bool = False
) -> TrackInfo:
    """The track of a log: ``track`` if given, else ``load_track(meta["track"])`` if ``load``.

    Timing points come from the log's meta (those the run used), else from the track; curves
    from ``track.curves``, else from timing points named "C<n> in" / "C<n> out".
    """
    note = ""
    name = log.meta.get("track") or log.meta.get("track_name")
    if track is None and load and name:
        track, note = load_log_track(log.meta, progress)
        if track is None:
            note += "; figures drawn without the track outline"
    elif track is None:
        note = (
            "no track named in the log" if not name else f"track {name!r} not loaded"
        ) + "; figures drawn without the track outline"
    if track is not None:
        want = log.meta.get("track_hash")
        have = getattr(track, "spec_hash", None)
        if want and have and want != have:
            note = (
                f"track {name!r} has changed since the run (hash {have[:12]} vs "
                f"{want[:12]} in the log); outline drawn from the current spec"
            )
    # the timing points the run used (in its meta) win over the track's current ones
    if log.meta.get("timing_points"):
        tps = [(str(n), float(s)) for n, s in log.meta["timing_points"]]
    elif track is not None and getattr(track, "timing_points", None):
        tps = [(str(n), float(s)) for n, s in track.timing_points]
    else:
        tps = []
    curves: list[tuple[int, float, float]] = []
    if track is not None and getattr(track, "curves", None):
        curves = [(int(c.number), float(c.s_entry), float(c.s_exit)) for c in track.curves]
    else:
        ends: dict[int, dict[str, float]] = {}
        for n, s in tps:
            m = _CURVE_POINT.match(n)
            if m:
                ends.setdefault(int(m.group(1)), {})[m.group(2)] = s
        curves = [
            (k, v["in"], v["out"]) for k, v in sorted(ends.items()) if "in" in v and "out" in v
        ]
    return TrackInfo(track, note, tps, curves)


# --- summary -------------------------------------------------------------------------------


def _f(x: Any) -> float | None:
    """A JSON-safe float (None for nan/inf/None)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def summarize(run: Run, info: TrackInfo) -> dict[str, Any]:
    """The numbers of one run (SI units; angles in degrees where the key says ``_deg``)."""
    log, d = run.log, run.d
    t, s = log["t"], log["s"]
    names = [n for n, _ in info.timing_points]
    stations = [st for _, st in info.timing_points]
    times = crossings(log, info.timing_points)
    speeds_at = at_stations(t, s, stations, values=d["speed"])
    split_speeds = {n: _f(v) for n, v in zip(names, speeds_at, strict=True)}
    entries = info.curve_entries
    entry_speed = at_stations(t, s, list(entries.values()), values=d["speed"])
    entry_speeds = {n: _f(v) for n, v in zip(entries, entry_speed, strict=True)}
    # Table 5.3 uses the curve entries; a timing point of the same name wins
    speeds_for_table = {**entry_speeds, **{k: v for k, v in split_speeds.items() if v is not None}}
    times_for_table = dict(times)
    for n, st in entries.items():
        if n not in times_for_table:
            times_for_table[n] = _f(at_stations(t, s, [st])[0])
    count, share = tm.slow_steps(log["step_wall"], run.dt)
    de = tm.energy_change(log["energy"])
    stepping = float(np.sum(log["step_wall"][1:]))
    its = log["iterations"][1:]
    ypr_deg = np.degrees(d["ypr"])
    result = log.result or {}
    return {
        "log": str(log.path),
        "label": run.label,
        "name": log.meta.get("name"),
        "backend": log.meta.get("backend"),
        "track": log.meta.get("track"),
        "track_outline": info.has_outline,
        "track_note": info.note,
        "rows": len(log),
        "steps": len(log) - 1,
        "dt": _f(run.dt),
        "duration": float(t[-1] - t[0]),
        "cut_short": not result,
        "incomplete": log.incomplete,
        "stop_reason": result.get("stop_reason"),
        "finished": result.get("finished"),
        "start_station": float(s[0]),
        "final_station": float(s[-1]),
        "speed": {
            "max": float(d["speed"].max()),
            "mean": float(d["speed"].mean()),
            "final": float(d["speed"][-1]),
            "max_kmh": 3.6 * float(d["speed"].max()),
        },
        "acceleration_max": float(d["acc_mag"].max()),
        "g_load": {
            "max": float(d["g_load"].max()),
            "min": float(d["g_load"].min()),
            "mean": float(d["g_load"].mean()),
        },
        "angles_deg": {
            "roll_max_abs": float(np.abs(ypr_deg[:, 2]).max()),
            "pitch_mean": float(ypr_deg[:, 1].mean()),
            "yaw_change": float(ypr_deg[-1, 0] - ypr_deg[0, 0]),
        },
        "splits": {n: _f(times[n]) for n in names},
        "split_speeds": split_speeds,
        "curve_entry_speeds": entry_speeds,
        "table_5_3": {
            **tm.table_5_3(times_for_table, speeds_for_table),
            "note": "curve entries are the timing points 'C1 in' and 'C4 in' (start "
            "of each entry clothoid); the thesis counted cross-sections "
            "500 and 2800; percentages are 100 (run - reference) / "
            "reference",
        },
        "lambda_weight": {
            "correlation": tm.correlation(d["lam_sum"], run.weight_normal),
            "mean_lambda_sum": float(d["lam_sum"].mean()),
            "mean_weight_normal": float(run.weight_normal.mean()),
            "correlation_body_normal": tm.correlation(d["lam_sum"], run.weight_body_normal),
            "mean_weight_body_normal": float(run.weight_body_normal.mean()),
            "mass": run.mass,
            "mass_source": run.mass_source,
            "g": G,
        },
        "computation": {
            "slow_steps": count,
            "slow_share": _f(share),
            "mean_step_wall": _f(np.mean(log["step_wall"][1:])) if len(log) > 1 else None,
            "max_step_wall": _f(np.max(log["step_wall"][1:])) if len(log) > 1 else None,
            "realtime_factor": _f((t[-1] - t[0]) / stepping) if stepping > 0 else None,
            "mean_iterations": _f(its.mean()) if len(its) else None,
            "max_iterations": int(its.max()) if len(its) else None,
        },
        "energy": {
            "total_change": float(log["energy"][-1] - log["energy"][0]),
            "rising_steps": int(np.count_nonzero(de > 0)),
            "max_rise_per_step": _f(de.max()) if len(de) else None,
        },
        "contacts": contact_counts(
            log["lam"],
            log.arrays.get("gap"),
            log.arrays.get("beyond_wall"),
            body_wall_force=log.arrays.get("extra_wall_force"),
        ),
        "energy_budget": log_energy_budget(log),
    }


def compare_summary(a: Run, b: Run, info: TrackInfo) -> dict[str, Any]:
    """Run B against run A: delta time over station, split differences (B - A), s."""
    st, dtime = tm.delta_time(a.t, a["s"], b.t, b["s"])
    ta = crossings(a.log, info.timing_points)
    tb = crossings(b.log, info.timing_points)
    track_a, track_b = (r.log.meta.get("track_hash") or r.log.meta.get("track") for r in (a, b))
    return {
        "a": a.label,
        "b": b.label,
        "same_track": track_a == track_b,
        "common_stations": [float(st[0]), float(st[-1])] if len(st) else None,
        "delta_time_final": _f(dtime[-1]) if len(st) else None,
        "delta_time_max_loss": _f(dtime.max()) if len(st) else None,
        "delta_time_max_gain": _f(-dtime.min()) if len(st) else None,
        "split_differences": {
            n: (tb[n] - ta[n] if ta[n] is not None and tb[n] is not None else None)
            for n, _ in info.timing_points
        },
        "max_speed_difference": float(b.d["speed"].max() - a.d["speed"].max()),
        "energy_difference": budget_difference(log_energy_budget(a.log), log_energy_budget(b.log)),
    }


def summary_lines(r: dict[str, Any], max_splits: int = 14) -> list[str]:
    """The key numbers of one run's summary as short text lines (for the overview page)."""
    state = "cut short (no result)" if r["cut_short"] else str(r["stop_reason"])
    lines = [
        f"{r['label']}  [{r['backend']}]  {state}",
        f"{r['steps']} steps, {r['duration']:.2f} s, s {r['start_station']:.1f} -> "
        f"{r['final_station']:.1f} m",
        f"top speed {r['speed']['max']:.2f} m/s ({r['speed']['max_kmh']:.1f} km/h), "
        f"max load {r['g_load']['max']:.2f} g",
        "",
    ]
    reached = [(n, t) for n, t in r["splits"].items() if t is not None]
    lines += [f"{n:<12s} {t:8.3f} s" for n, t in reached[:max_splits]]
    if len(reached) > max_splits:
        lines.append(f"... {len(reached) - max_splits} more in summary.json")
    tab = r["table_5_3"]
    if tab["time_c1_c4"] is not None:
        pc, pt = tab["percent_vs_competition"], tab["percent_vs_thesis_simulation"]
        lines += [
            "",
            f"C1 in -> C4 in {tab['time_c1_c4']:.3f} s: {pc['time_c1_c4']:+.1f} % vs "
            f"9.127, {pt['time_c1_c4']:+.1f} % vs 10.534",
        ]
    if tab["speed_c1"] is not None:
        pc, pt = tab["percent_vs_competition"], tab["percent_vs_thesis_simulation"]
        lines.append(
            f"speed at C1 in {tab['speed_c1']:.3f} m/s: {pc['speed_c1']:+.1f} % vs "
            f"12.611, {pt['speed_c1']:+.1f} % vs 12.470"
        )
    c = r["lambda_weight"]["correlation"]
    comp = r["computation"]
    share = comp["slow_share"]
    lines += [
        "",
        "corr(sum lambda, m g cos roll): " + ("n/a" if c is None else f"{c:.3f}"),
        f"steps slower than dt: {comp['slow_steps']}"
        + ("" if share is None else f" ({100 * share:.2f} %)"),
    ]
    lines.append(contacts_line(r["contacts"]))
    eb = r.get("energy_budget")
    if eb is not None:
        sh = eb["energy_shares"]
        lines.append(
            f"energy taken {eb['energy_dissipated'] / 1e3:.1f} kJ: drag "
            f"{100 * sh['drag']:.0f} %, runner friction {100 * sh['runner_friction']:.0f} %, "
            f"cornering {100 * sh['cornering_slip']:.0f} %, other "
            f"{100 * (1 - sh['drag'] - sh['runner_friction'] - sh['cornering_slip']):.1f} %"
        )
    return lines


def contacts_line(c: dict) -> str:
    """Lift-offs, tension, wall-top and body-on-wall step counts in one line."""
    text = (
        f"steps with a runner lifted {c['lift_off_steps']}, in tension "
        f"{c['tension_steps']}, at the wall top {c['wall_steps']}"
    )
    if "body_wall_steps" in c:
        text += f", body on the wall {c['body_wall_steps']}"
    return text
