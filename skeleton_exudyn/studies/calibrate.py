"""Calibration of scene parameters from timing data (``skeleton calibrate CALIB.toml``).

The calibration file is read by :mod:`skeleton_exudyn.studies.calibration_file`.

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
from dataclasses import dataclass
from typing import Any

import numpy as np

from skeleton_exudyn.studies.calibration_file import (
    CalibrationError,
    CalibSpec,
    FitParam,
    Target,
    check_targets,
)

FD_STEP = 0.05  # forward-difference step, share of each parameter's range
CORR_LIMIT = 0.95
COND_LIMIT = 1e10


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
    from skeleton_exudyn.studies.sweep import prepare_tracks, run_batch
    from skeleton_exudyn.studies.sweep_cluster import sweep_client
    from skeleton_exudyn.studies.sweep_file import make_runs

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


__all__ = ["CalibResult", "CalibrationInterrupted", "calibrate", "fit"]
