"""``skeleton report``: chapter 5's figures and a summary from one run log, or two to compare.

Everything comes from the log alone (no re-simulation). The track named in the log's meta is
loaded only to draw its outline and to know its curves; the timing points are those the run
recorded in its meta (the track's when the log has none). When the track cannot be loaded the
figures are drawn without the outline, curves are taken from timing points named
"C<n> in" / "C<n> out", and the summary says so (``track_note``).

Summary (``summary.json``, SI units): ``runs`` (one entry per log: stop reason or
``cut_short``, speeds, G-load, angles, ``splits`` and ``split_speeds`` per timing point,
``curve_entry_speeds``, ``table_5_3`` against the thesis, ``lambda_weight`` with the
correlation of the normal-force sum with m g cos(roll), ``computation`` with the share of
steps slower than dt, ``energy``, ``contacts``), ``comparison`` (two logs: delta time over
station, split differences B - A) and the ``figures`` written.

Output folder (default ``<log stem>_report`` beside the log): one PNG per figure, an
``overview.png`` page and ``summary.json``. With two logs the per-run figures are prefixed
``a_`` and ``b_`` and the comparison pages (``compare_*.png``) are added. The folder is
filled only after every file has been rendered, so a failure leaves nothing partial.
"""

from skeleton_exudyn.analysis.report.build import build_report, publish, won_lost_summary
from skeleton_exudyn.analysis.report.figures import COMPARE_FIGURES, RUN_FIGURES
from skeleton_exudyn.analysis.report.summary import (
    compare_summary,
    contacts_line,
    load_run,
    summarize,
    summary_lines,
    track_info,
)

__all__ = [
    "COMPARE_FIGURES",
    "RUN_FIGURES",
    "build_report",
    "compare_summary",
    "contacts_line",
    "load_run",
    "publish",
    "summarize",
    "summary_lines",
    "track_info",
    "won_lost_summary",
]
