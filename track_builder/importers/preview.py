"""Preview PNG of an import: the fitted line over the data, residuals coloured, and (for a
point cloud) fitted cross-sections over the points near them; where data was thin shows as
sparse dots or gaps."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..centerline import CenterLine
from ..files import write_atomic


def write_fit_preview(
    line: CenterLine,
    path: str | Path,
    *,
    xy: np.ndarray,
    station: np.ndarray,
    plan_residual: np.ndarray,
    z_residual: np.ndarray,
    title: str,
    sections: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] | None = None,
    descents: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    force: bool = False,
) -> Path:
    """Write the fit preview; xy (n, 2) data points (m) with their stations (n,) and plan and
    elevation residuals (n,) m; sections: (station, points yz (m, 2), fitted yz (80, 2),
    residuals (m,)) in the section plane, m; descents: (stations (n,), each descent's line
    (k, n, 3) and the fused line (n, 3)), m, drawn in the plan and as their elevations'
    differences from the fused line. An existing file at ``path`` is refused unless
    ``force`` (:func:`track_builder.files.write_atomic`). Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    ncol = 3 if not sections else 3 + min(len(sections), 3)
    fig = plt.figure(figsize=(5 * ncol, 5.0), dpi=100)
    ax = fig.add_subplot(1, ncol, 1)
    s = np.arange(line.s0, line.s_end, 0.25)
    p = line.xy(s)
    lim = max(float(np.percentile(np.abs(plan_residual), 99)), 1e-3)
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=np.abs(plan_residual), s=3, cmap="viridis", vmax=lim)
    if descents is not None:
        for k, ln in enumerate(descents[1]):
            ax.plot(ln[:, 0], ln[:, 1], "-", color="0.6", lw=0.5, label=None if k else "descents")
    ax.plot(p[:, 0], p[:, 1], "r-", lw=0.6, label="fitted line")
    for c in line.curves:
        q = line.xy([c.s_entry, c.s_exit])
        ax.plot(q[:, 0], q[:, 1], "k+", ms=8)
    fig.colorbar(sc, ax=ax, label="|plan residual|, m")
    ax.set_aspect("equal")
    ax.set_xlabel("X, m")
    ax.set_ylabel("Y, m")
    ax.set_title(f"{title}: plan (+ curve ends)")
    ax.legend(fontsize=8)
    ax = fig.add_subplot(1, ncol, 2)
    ax.plot(station, np.abs(plan_residual) * 100, ".", ms=2)
    for c in line.curves:
        ax.axvspan(c.s_entry, c.s_exit, color="0.9")
    ax.set_xlabel("station, m")
    ax.set_ylabel("|plan residual|, cm")
    ax.set_title("plan residuals (curves shaded)")
    ax = fig.add_subplot(1, ncol, 3)
    ax.plot(station, z_residual * 100, ".", ms=2, color="tab:green")
    if descents is not None:
        for k, ln in enumerate(descents[1]):
            dz = (ln[:, 2] - descents[2][:, 2]) * 100
            ax.plot(descents[0], dz, "-", color="0.6", lw=0.5, label=None if k else "descents")
        ax.legend(fontsize=8)
    ax.set_xlabel("station, m")
    ax.set_ylabel("elevation residual, cm")
    ax.set_title("elevation residuals")
    for k, (st, pts, fit, res) in enumerate((sections or [])[:3]):
        ax = fig.add_subplot(1, ncol, 4 + k)
        sc = ax.scatter(pts[:, 0], pts[:, 1], c=np.abs(res) * 100, s=2, cmap="magma_r", vmax=5)
        ax.plot(fit[:, 0], fit[:, 1], "c-", lw=1.2)
        fig.colorbar(sc, ax=ax, label="|residual|, cm")
        ax.set_aspect("equal")
        ax.set_xlabel("y (left), m")
        ax.set_ylabel("z (up), m")
        ax.set_title(f"section at s = {st:.0f} m")
    fig.tight_layout()
    fmt = path.suffix.lstrip(".").lower() or "png"  # as savefig(path) chose by the suffix
    try:
        write_atomic(path, lambda fh: fig.savefig(fh, format=fmt), force=force, what="preview")
    finally:
        plt.close(fig)
    return path
