"""Run logs: one self-contained ``.npz`` per run, written as the run goes, and the one reader.

Writing (format ``skeleton-runlog/3``). While the run goes the file is a valid, uncompressed
zip that only grows: ``meta`` first (the run's JSON, written once), then one
``segment.NNNNNN`` member per flush (a structured array of the rows since the last flush),
each flush appending the new member and a fresh zip directory after it. A flush costs the
new rows plus the directory (about 60 bytes per segment), not the whole log. ``close``
compacts the file into the final layout (one array per column, ``meta`` and ``result`` as
0-d unicode arrays of JSON text, so ``json.loads(str(np.load(path)["meta"]))`` reads them,
without pickle), written to an exclusive temporary file and atomically renamed (see
:mod:`track_builder.files`), so the final log is what
``np.load`` shows as ``t``, ``pos``, ... A run cut short (Ctrl-C, SIGTERM, an error) still
closes the log with its ``stop_reason``; a run killed (SIGKILL, power) leaves the segments
of every flush but the one in progress, which :func:`read_runlog` reads (it rebuilds the
member list from the zip's local headers, with their CRCs, if the directory is cut off)
and reports as ``incomplete``. At most one flush interval (``flush_every`` steps or
``flush_seconds`` of wall time) is lost.

Arrays (N rows, one per recorded state, the initial state first):
``t, pos(N,3), quat(N,4) scalar first, vel(N,3), omega(N,3) in N, alpha, alpha_dot,
lam(N,4) normal force (+ compression), delta(N,4), m_alpha, m_hs, s, u, iterations,
step_wall, energy, gap(N,4), contact_s(N,4), contact_u(N,4), beyond_wall(N,4)``, optional
``extra_<name>`` (N,) diagnostics, plus ``meta`` (JSON object: scene, parameters, backend,
solver settings, track hash, versions) and ``result`` (JSON object: stop_reason, finished,
splits, ...; absent while running).

Reading: :func:`read_runlog` is the one reader every command uses. It checks, before
loading any array, the size of every member and the shape and dtype in its ``.npy`` header
(numeric only, never pickles; the rows of every array equal to those of ``t``; at most
``MAX_LOG_BYTES`` in all), then that ``t`` is finite and increasing and that ``meta`` is a
JSON object with the expected types. Logs of the older formats are read too:
``skeleton-runlog/2`` (meta and result as UTF-8 bytes in a ``uint8`` array) and
``skeleton-runlog/1`` (meta as a unicode array, rewritten whole at each flush); a newer
format is refused with a message saying so.

Writing follows the one ``--force`` rule (:func:`check_output`): a folder, a FIFO or device
is never replaced, an existing file only with ``force``, and never a log the run history
points to or one another run is writing (the writer holds a lock on its file). A default
name (``unique``) is never an existing one: the next free ``STEM-2``, ``-3``, ... is taken,
and ``latest`` (``runs/<scene>_<backend>.npz``) becomes a link to it.
"""

from skeleton_exudyn.run.runlog.paths import (
    check_output,
    default_log_path,
    latest_log_path,
    point_latest,
    safe_name,
    unique_log_path,
)
from skeleton_exudyn.run.runlog.reader import RunLog, join_segments, read_runlog
from skeleton_exudyn.run.runlog.schema import (
    COLUMNS,
    FORMAT,
    FORMATS_READ,
    MAX_JSON_BYTES,
    MAX_LOG_BYTES,
    MAX_SEGMENTS,
    REQUIRED,
)
from skeleton_exudyn.run.runlog.writer import RunLogWriter
from track_builder.files import OutputError

__all__ = [
    "COLUMNS",
    "FORMAT",
    "FORMATS_READ",
    "MAX_JSON_BYTES",
    "MAX_LOG_BYTES",
    "MAX_SEGMENTS",
    "REQUIRED",
    "OutputError",
    "RunLog",
    "RunLogWriter",
    "check_output",
    "default_log_path",
    "join_segments",
    "latest_log_path",
    "point_latest",
    "read_runlog",
    "safe_name",
    "unique_log_path",
]
