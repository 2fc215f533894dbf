"""Calibration of scene parameters from timing data (``skeleton calibrate CALIB.toml``).

A calibration file (TOML)::

    [calibrate]
    scene = "../park_city_autopilot.toml"   # relative to this file, or a shipped scene's name
    budget = 60                             # optional: most runs to spend (default 40 + 15 n)

    [fit]                                   # dotted scene fields with bounds (start optional)
    "sled.mu_rear" = { low = 0.004, high = 0.02, start = 0.012 }
    "sled.cd" = { low = 0.25, high = 0.6 }

    [[target]]                              # a time (s from the run's start) and/or a speed
    point = "split1"                        # a timing point of the track, or "finish"
    speed = 12.611
    sd = 0.2                                # one sd for each value of the table, or:
    [[target]]
    from = "C1 in"                          # a time between two timing points
    to = "C4 in"
    time = 9.127
    sd = 0.1
    # a target with both: time_sd and speed_sd instead of sd

The fit is a bounded Levenberg-Marquardt least-squares fit of the weighted residuals
(simulated - measured) / sd. Why this method: the objective is a handful of smooth functions
of a few parameters (split times and speeds), each evaluation is a full descent (seconds),
and the noise of one descent (autopilot corrections, the step size) is small against the
parameter effects if the finite-difference step is large enough (5 % of each range). A
Jacobian by forward differences is then one batch of n runs that the sweep runner evaluates
in parallel, the trial steps for three damping values are a second batch, and the method
converges in a few iterations, where a surrogate or evolution strategy would need many more
descents for the same few parameters. The Jacobian at the optimum gives the uncertainty
(covariance (J^T W J)^-1, W = diag(1/sd^2)) and the correlations; a pair with |r| > 0.95 or
a near-singular J^T W J is reported as a pair the targets cannot tell apart.

A calibrated parameter is no longer evidence for the comparison it was fitted to: after a fit
to a split time, that split agreeing with the measurement says nothing about the model.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skeleton_exudyn.core.errors import SceneError
from skeleton_exudyn.run.scene import (
    Scene,
    load_scene,
    read_toml,
    scene_with_overrides,
    shipped_scene,
)
from track_builder.fields import Fields

CALIB_KEYS = {"scene", "budget", "scheduler"}
FD_STEP = 0.05  # forward-difference step, share of each parameter's range
CORR_LIMIT = 0.95
COND_LIMIT = 1e10


class CalibrationError(SceneError):
    """A calibration file is malformed: names the file and the field."""


@dataclass(frozen=True)
class FitParam:
    """One fitted scene field (dotted name) with its bounds and start value."""

    name: str
    low: float
    high: float
    start: float

    def to_unit(self, v: float) -> float:
        return (v - self.low) / (self.high - self.low)

    def from_unit(self, u: float) -> float:
        return self.low + u * (self.high - self.low)


@dataclass(frozen=True)
class Target:
    """One measured value: ``kind`` "time" (s from the start at ``point``), "speed" (m/s at
    ``point``) or "split" (s from ``start`` to ``point``)."""

    label: str
    kind: str
    point: str
    value: float
    sd: float
    start: str | None = None

    def simulated(self, row: Mapping[str, Any]) -> float:
        """The simulated value of this target in a result row (NaN if not reached)."""
        if self.kind == "speed":
            return _num_or_nan(row.get(f"speed.{self.point}"))
        t = _num_or_nan(row.get(f"split.{self.point}"))
        if self.point == "finish" and not math.isfinite(t) and row.get("finished"):
            t = _num_or_nan(row.get("sim_time"))  # a track without a "finish" timing point
        if self.kind == "split":
            t -= _num_or_nan(row.get(f"split.{self.start}"))
        return t


@dataclass(frozen=True)
class CalibSpec:
    """A validated calibration file."""

    path: Path | None
    base: Scene
    params: tuple[FitParam, ...]
    targets: tuple[Target, ...]
    budget: int
    scheduler: str | None = None
    raw: dict = field(default_factory=dict)

    @property
    def where(self) -> str:
        return str(self.path or "<calibration>")


def load_calibration(path: str | Path) -> CalibSpec:
    """Read and validate a calibration file (CalibrationError naming file and field)."""
    path = Path(path)
    where = str(path)
    raw = read_toml(path, "calibration", CalibrationError)
    return calibration_from_dict(raw, where, base_dir=path.parent, path=path)


def calibration_from_dict(
    raw: dict[str, Any],
    where: str = "<calibration>",
    *,
    base_dir: Path | None = None,
    path: Path | None = None,
) -> CalibSpec:
    """Validate a calibration given as nested dictionaries (the parsed TOML)."""
    for k in raw:
        if k not in ("calibrate", "fit", "target"):
            raise CalibrationError(where, k, "one of calibrate, fit, target (unknown table)")
    cal = raw.get("calibrate")
    if not isinstance(cal, dict):
        raise CalibrationError(where, "calibrate", "a [calibrate] table with scene", cal)
    for k in cal:
        if k not in CALIB_KEYS:
            raise CalibrationError(where, f"calibrate.{k}", "one of " + ", ".join(CALIB_KEYS))
    base = _base_scene(where, cal.get("scene"), base_dir)
    fit = raw.get("fit")
    if not isinstance(fit, dict) or not fit:
        raise CalibrationError(where, "fit", "a [fit] table with at least one field", fit)
    params = tuple(_param(where, base, k, v) for k, v in fit.items())
    probe = {p.name: p.start for p in params}
    try:
        scene_with_overrides(base, probe)
    except SceneError as e:
        raise CalibrationError(where, f"fit.{e.field}", e.expected, e.got) from e
    tlist = raw.get("target")
    if not isinstance(tlist, list) or not tlist:
        raise CalibrationError(where, "target", "at least one [[target]] table", tlist)
    targets: list[Target] = []
    for j, t in enumerate(tlist):
        targets += _targets(where, j, t)
    labels = [t.label for t in targets]
    for j, lb in enumerate(labels):
        if lb in labels[:j]:
            raise CalibrationError(where, "target", f"targets measured once each ({lb} twice)")
    n = len(params)
    budget = cal.get("budget", 40 + 15 * n)
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 2 * (n + 1):
        raise CalibrationError(
            where, "calibrate.budget", f"an integer >= {2 * (n + 1)} (two batches of runs)", budget
        )
    sched = cal.get("scheduler")
    if sched is not None and not isinstance(sched, str):
        raise CalibrationError(where, "calibrate.scheduler", "an address string", sched)
    return CalibSpec(path, base, params, tuple(targets), budget, sched, raw)


def _base_scene(where: str, ref: Any, base_dir: Path | None) -> Scene:
    if not isinstance(ref, str) or not ref:
        raise CalibrationError(where, "calibrate.scene", "a scene file path or shipped name", ref)
    cand = [(base_dir or Path(".")) / ref, shipped_scene(ref)]
    for p in cand:
        if p is not None and p.is_file():
            return load_scene(p)
    raise CalibrationError(where, "calibrate.scene", "an existing scene file", ref)


def _param(where: str, base: Scene, name: str, v: Any) -> FitParam:
    fld = f"fit.{name}"
    if not isinstance(v, dict):
        raise CalibrationError(where, fld, "a table { low, high, start? }", v)
    for k in v:
        if k not in ("low", "high", "start"):
            raise CalibrationError(where, f"{fld}.{k}", "one of low, high, start")
    for k in ("low", "high"):
        if k not in v:
            raise CalibrationError(where, f"{fld}.{k}", "a number (required)")
    lo, hi = (_number(where, f"{fld}.{k}", v[k]) for k in ("low", "high"))
    if not hi > lo:
        raise CalibrationError(where, f"{fld}.high", f"a number > low = {lo:g}", v["high"])
    start = _number(where, f"{fld}.start", v["start"]) if "start" in v else 0.5 * (lo + hi)
    if not lo <= start <= hi:
        raise CalibrationError(where, f"{fld}.start", f"a number in [{lo:g}, {hi:g}]", start)
    for probe in (lo, hi):
        try:
            scene_with_overrides(base, {name: probe})
        except SceneError as e:
            raise CalibrationError(
                where, fld, f"a scene field the scene accepts at {probe:g} ({e.expected})", name
            ) from e
    return FitParam(name, lo, hi, start)


def _targets(where: str, j: int, t: Any) -> list[Target]:
    fld = f"target[{j}]"
    if not isinstance(t, dict):
        raise CalibrationError(where, fld, "a table", t)
    allowed = {"point", "from", "to", "time", "speed", "sd", "time_sd", "speed_sd", "label"}
    for k in t:
        if k not in allowed:
            raise CalibrationError(where, f"{fld}.{k}", "one of " + ", ".join(sorted(allowed)))
    label = t.get("label")
    if label is not None and (not isinstance(label, str) or not label):
        raise CalibrationError(where, f"{fld}.label", "a non-empty string", label)
    if "point" in t and ("from" in t or "to" in t):
        raise CalibrationError(where, f"{fld}.point", "either point or from + to, not both")
    if "point" not in t and not ("from" in t and "to" in t):
        raise CalibrationError(where, f"{fld}.point", "a timing point (or from + to)")
    for k in ("point", "from", "to"):
        if k in t and (not isinstance(t[k], str) or not t[k]):
            raise CalibrationError(where, f"{fld}.{k}", "a timing point name", t[k])
    kinds = [k for k in ("time", "speed") if k in t]
    if not kinds:
        raise CalibrationError(where, f"{fld}.time", "a time and/or a speed (missing)")
    if "from" in t and "speed" in t:
        raise CalibrationError(where, f"{fld}.speed", "no speed with from + to (a time only)")
    if "from" in t and t["from"] == t["to"]:
        raise CalibrationError(
            where, f"{fld}.to", "a timing point other than 'from' (a time between two)", t["to"]
        )
    out = []
    for k in kinds:
        value = _number(where, f"{fld}.{k}", t[k])
        if value <= 0:
            raise CalibrationError(where, f"{fld}.{k}", "a number > 0", t[k])
        sd_key = f"{k}_sd" if f"{k}_sd" in t else "sd"
        if sd_key not in t:
            raise CalibrationError(where, f"{fld}.sd", "the measurement's sd > 0 (missing)")
        if len(kinds) == 2 and sd_key == "sd":
            raise CalibrationError(where, f"{fld}.sd", "time_sd and speed_sd (time and speed)")
        sd = _number(where, f"{fld}.{sd_key}", t[sd_key])
        if sd <= 0:
            raise CalibrationError(where, f"{fld}.{sd_key}", "a number > 0", t[sd_key])
        if sd < MIN_RELATIVE_SD * value:
            raise CalibrationError(
                where,
                f"{fld}.{sd_key}",
                f"an sd of at least {MIN_RELATIVE_SD:g} of the value "
                f"({MIN_RELATIVE_SD * value:.3g})",
                t[sd_key],
            )
        if "from" in t:
            lb = label or f"{t['from']} -> {t['to']} time"
            out.append(Target(lb, "split", t["to"], value, sd, start=t["from"]))
        else:
            lb = (label + f" {k}") if (label and len(kinds) == 2) else label
            out.append(Target(lb or f"{t['point']} {k}", k, t["point"], value, sd))
    return out


# No measurement of a time or speed is better than a millionth of its value (race timing
# resolves 1 ms in tens of seconds, 1e-5); a smaller sd only makes the weighted residuals
# overflow the least-squares algebra ("SVD did not converge" at sd = 1e-300).
MIN_RELATIVE_SD = 1e-6


def _number(where: str, fld: str, v: Any) -> float:
    return Fields(where, CalibrationError).number(fld, v)


def _num_or_nan(v: Any) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x if math.isfinite(x) else math.nan


def check_targets(spec: CalibSpec, timing_points: Sequence[str]) -> None:
    """Every target names a timing point of the scene's track (CalibrationError otherwise)."""
    known = set(timing_points)
    raw = spec.raw.get("target", [])
    for j, t in enumerate(raw):
        for k in ("point", "from", "to"):
            if k == "point" and t.get(k) == "finish" and "speed" not in t:
                continue  # the finish time exists on every track (the run's end)
            if k in t and t[k] not in known:
                raise CalibrationError(
                    spec.where, f"target[{j}].{k}", f"a timing point of the track {sorted(known)}"
                )


# --- the fit -------------------------------------------------------------------------------

Evaluate = Callable[[list[dict[str, float]]], list[Mapping[str, Any]]]


@dataclass
class CalibResult:
    """Fitted values, their sd and correlations, residuals, runs used and warnings."""

    fitted: dict[str, float]
    uncertainty: dict[str, float]
    residuals: dict[str, float]
    runs: int
    warnings: list[str]
    correlation: dict[str, dict[str, float]]
    cost: float
    iterations: int
    history: list[dict[str, Any]]

    def as_json(self) -> dict[str, Any]:
        return {
            "fitted": self.fitted,
            "uncertainty": self.uncertainty,
            "residuals": self.residuals,
            "runs": self.runs,
            "warnings": self.warnings,
            "correlation": self.correlation,
            "chi2": self.cost,
            "iterations": self.iterations,
        }


class _Budget(Exception):
    pass


def fit(
    params: Sequence[FitParam],
    targets: Sequence[Target],
    evaluate: Evaluate,
    *,
    budget: int,
    max_iterations: int = 20,
    fd_step: float = FD_STEP,
    on_step: Callable[[dict[str, Any]], None] | None = None,
) -> CalibResult:
    """Bounded Levenberg-Marquardt fit of ``params`` to ``targets``.

    ``on_step`` is called with each accepted point (iteration, values, chi2, runs so far).

    ``evaluate`` runs one batch of scenes (a list of {field: value}) and returns one result
    row per entry (columns ``split.<point>``, ``speed.<point>``). Works in unit coordinates
    (each range mapped to [0, 1]); each iteration evaluates the trial steps for three damping
    values as one batch and, at an accepted point, the n forward differences as another.
    """
    n = len(params)
    sd = np.array([t.sd for t in targets])
    value = np.array([t.value for t in targets])
    used = 0
    history: list[dict[str, Any]] = []

    def run(units: list[np.ndarray]) -> list[np.ndarray]:
        nonlocal used
        if used + len(units) > budget:
            raise _Budget
        rows = evaluate([_values(params, u) for u in units])
        used += len(units)
        return [np.array([t.simulated(r) for t in targets]) for r in rows]

    def weighted(sim: np.ndarray) -> np.ndarray:
        return (sim - value) / sd

    def jacobian(u: np.ndarray, r0: np.ndarray) -> np.ndarray:
        steps = [fd_step if u[i] + fd_step <= 1.0 else -fd_step for i in range(n)]
        pts = [u + steps[i] * np.eye(n)[i] for i in range(n)]
        sims = run(pts)
        jac = np.zeros((len(targets), n))
        for i, s in enumerate(sims):
            col = (weighted(s) - r0) / steps[i]
            jac[:, i] = np.where(np.isfinite(col), col, 0.0)
        return jac

    warnings: list[str] = []
    u = np.array([p.to_unit(p.start) for p in params])
    r = weighted(run([u])[0])
    if not np.all(np.isfinite(r)):
        missing = [t.label for t, x in zip(targets, r, strict=True) if not np.isfinite(x)]
        raise CalibrationError(
            "<calibration>", "fit", f"a start where the run reaches every target (not: {missing})"
        )
    cost = float(r @ r)

    def accept(it_: int) -> None:
        history.append({"iteration": it_, "values": _values(params, u), "chi2": cost})
        if on_step is not None:
            on_step({**history[-1], "runs": used})

    accept(0)
    lam = 1e-2
    jac = None
    it = 0
    try:
        jac = jacobian(u, r)
        for it in range(1, max_iterations + 1):
            jtj, g = jac.T @ jac, jac.T @ r
            damp = np.diag(np.maximum(np.diag(jtj), 1e-12))
            lams = (lam * 0.1, lam, lam * 10.0)
            trials = []
            for lm in lams:
                step = -np.linalg.lstsq(jtj + lm * damp, g, rcond=None)[0]
                trials.append(np.clip(u + step, 0.0, 1.0))
            sims = run(trials)
            costs = []
            for s in sims:
                rr = weighted(s)
                costs.append(float(rr @ rr) if np.all(np.isfinite(rr)) else math.inf)
            best = int(np.argmin(costs))
            if costs[best] < cost:
                moved = float(np.max(np.abs(trials[best] - u)))
                gain = (cost - costs[best]) / max(cost, 1e-12)
                u, cost, lam = trials[best], costs[best], max(lams[best] * 0.3, 1e-6)
                r = weighted(sims[best])
                accept(it)
                jac = jacobian(u, r)
                if moved < 1e-3 or gain < 1e-4:
                    break
            else:
                lam *= 100.0
                if lam > 1e8:
                    break
    except _Budget:
        warnings.append(f"stopped at the run budget ({budget} runs) before convergence")
    fitted = _values(params, u)
    scale = np.array([p.high - p.low for p in params])
    sdev, corr, more = _uncertainty(params, jac, scale)
    warnings += more
    for p in params:
        x = p.to_unit(fitted[p.name])
        if x <= 1e-3 or x >= 1 - 1e-3:
            warnings.append(f"{p.name} ended at a bound ({fitted[p.name]:g}): widen its range")
    if len(targets) < n:
        warnings.append(f"{len(targets)} target values for {n} parameters: underdetermined")
    sim = r * sd + value
    residuals = {t.label: float(s - t.value) for t, s in zip(targets, sim, strict=True)}
    return CalibResult(fitted, sdev, residuals, used, warnings, corr, cost, it, history)


def _values(params: Sequence[FitParam], u: np.ndarray) -> dict[str, float]:
    return {p.name: float(p.from_unit(float(x))) for p, x in zip(params, u, strict=True)}


def _uncertainty(
    params: Sequence[FitParam], jac: np.ndarray | None, scale: np.ndarray
) -> tuple[dict[str, float], dict[str, dict[str, float]], list[str]]:
    """sd per parameter and correlations from (J^T W J)^-1 in physical units; warnings for a
    near-singular matrix (naming the parameters of its weakest direction) and for pairs with
    |r| > 0.95."""
    names = [p.name for p in params]
    if jac is None:
        nan = {k: math.nan for k in names}
        return nan, {}, ["no Jacobian at the optimum: no uncertainty"]
    jp = jac / scale  # d(weighted residual) / d(physical value)
    a = jp.T @ jp
    warnings: list[str] = []
    # condition and weakest direction in unit coordinates (each range mapped to [0, 1]), so
    # that neither depends on the parameters' units
    wu, vu = np.linalg.eigh(jac.T @ jac)
    cond_u = wu[-1] / wu[0] if wu[0] > 0 else math.inf
    if not math.isfinite(cond_u) or cond_u > COND_LIMIT:
        weak = np.abs(vu[:, 0])
        idx = np.argsort(-weak)
        involved = [names[i] for i in idx if weak[i] > 0.1 * weak.max()]
        warnings.append(
            "the targets cannot tell apart "
            + " and ".join(involved or names)
            + f" (J^T W J near-singular, condition {cond_u:.2g}): only a combination is fitted"
        )
    cov = np.linalg.pinv(a, rcond=1e-12)
    sdev = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    corr: dict[str, dict[str, float]] = {k: {} for k in names}
    for i in range(len(names)):
        for j in range(len(names)):
            rij = cov[i, j] / (sdev[i] * sdev[j]) if sdev[i] > 0 and sdev[j] > 0 else math.nan
            corr[names[i]][names[j]] = float(rij)
            if j > i and math.isfinite(rij) and abs(rij) > CORR_LIMIT:
                warnings.append(
                    f"{names[i]} and {names[j]} cannot be told apart by these targets "
                    f"(correlation {rij:+.3f})"
                )
    return dict(zip(names, map(float, sdev), strict=True)), corr, warnings


# --- running on the sweep runner -----------------------------------------------------------


class CalibrationInterrupted(KeyboardInterrupt):
    """A stop signal ended the fit: ``best`` is the last accepted point (``iteration``,
    ``values``, ``chi2``, ``runs``) or None before the first; it is not a fit."""

    def __init__(self, best: dict[str, Any] | None) -> None:
        self.best = best
        super().__init__("calibration interrupted")


def calibrate(
    spec: CalibSpec,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = False,
    on_step: Callable[[dict[str, Any]], None] | None = None,
) -> CalibResult:
    """Fit ``spec`` with every batch of runs on the sweep runner (Dask; ``workers=0``: in
    this process). One cluster serves every batch; ``on_step`` as in :func:`fit`."""
    from skeleton_exudyn.run.sweep import make_runs, prepare_tracks, run_batch, sweep_client

    probe = make_runs(spec.base, [{p.name: p.start for p in spec.params}])
    check_targets(spec, prepare_tracks(probe))
    scheduler = scheduler or spec.scheduler
    best: list[dict[str, Any]] = []

    def step(h: dict[str, Any]) -> None:
        best[:] = [h]
        if on_step is not None:
            on_step(h)

    def evaluate_with(client):
        def evaluate(batch: list[dict[str, float]]) -> list[Mapping[str, Any]]:
            df = run_batch(spec.base, batch, workers=workers, client=client, progress=progress)
            if df.attrs.get("interrupted"):  # the batch is partial: the fit must not go on
                raise CalibrationInterrupted(best[0] if best else None)
            rows = {tuple(sorted(_key(r, batch[0]).items())): r for r in df.to_dict("records")}
            return [rows.get(tuple(sorted(_key(b, b).items())), {}) for b in batch]

        return evaluate

    try:
        if workers == 0 and not scheduler:
            return fit(
                spec.params, spec.targets, evaluate_with(None), budget=spec.budget, on_step=step
            )
        with sweep_client(workers=workers, scheduler=scheduler) as client:
            return fit(
                spec.params, spec.targets, evaluate_with(client), budget=spec.budget, on_step=step
            )
    except CalibrationInterrupted:
        raise
    except KeyboardInterrupt as e:  # between batches (or in the cluster's start-up)
        raise CalibrationInterrupted(best[0] if best else None) from e


def _key(row: Mapping[str, Any], like: Mapping[str, Any]) -> dict[str, float]:
    return {k: round(float(row[k]), 12) for k in like}


__all__ = [
    "CalibResult",
    "CalibSpec",
    "CalibrationError",
    "CalibrationInterrupted",
    "FitParam",
    "Target",
    "calibrate",
    "calibration_from_dict",
    "check_targets",
    "fit",
    "load_calibration",
]
