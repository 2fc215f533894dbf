"""Linear sensitivity of a study's outcome to its varied inputs (least squares over its runs).

The fit ``y = b0 + sum_i b_i x_i`` with every varied input at once; the sweep report and the
band rank the inputs by it (see :mod:`skeleton_exudyn.analysis.sweep_report`).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def sensitivity(x: np.ndarray, y: np.ndarray, names: list[str]) -> dict[str, Any]:
    """Linear least-squares fit y = b0 + x @ b (see the module docstring).

    x : (n, p) parameter values.  y : (n,) finish times, s.  Needs n > p + 1 for standard
    errors; with n <= p the fit is not made (``parameters`` empty, ``note`` says why).
    """
    n, p = x.shape
    if p == 0 or n <= p:
        return {
            "runs": n,
            "r2": None,
            "parameters": {},
            "note": f"{n} finished runs for {p} parameters",
        }
    design = np.column_stack([np.ones(n), x])
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    resid = y - design @ coef
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(resid @ resid) / ss_tot if ss_tot > 0 else None
    stderr = np.full(p + 1, np.nan)
    if n > p + 1:
        sigma2 = float(resid @ resid) / (n - p - 1)
        cov = sigma2 * np.linalg.pinv(design.T @ design)
        stderr = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    params = {}
    for j, name in enumerate(names):
        mean = float(x[:, j].mean())
        b = float(coef[j + 1])
        params[name] = {
            "per_unit": b,
            "per_10_percent": b * 0.1 * mean,
            "per_10_percent_of_range": b * 0.1 * float(np.ptp(x[:, j])),
            "stderr_per_unit": None if not np.isfinite(stderr[j + 1]) else float(stderr[j + 1]),
            "mean": mean,
            "low": float(x[:, j].min()),
            "high": float(x[:, j].max()),
        }
    note = "" if n > p + 1 else f"{n} runs for {p} parameters: exact fit, no standard errors"
    return {"runs": n, "r2": r2, "intercept": float(coef[0]), "parameters": params, "note": note}
