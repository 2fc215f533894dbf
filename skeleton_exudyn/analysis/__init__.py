"""The analysis layer: everything computed from run logs, never re-simulating.

Telemetry quantities (``telemetry``), the chapter-5 report and its figures (``report``),
run-versus-run and backend comparisons (``compare``), exports (``export``), the backend
benchmark (``bench``), coaching and section practice (``coaching``, ``practice``) and sweep
reports (``sweep_report``, from a study's results folder).
"""
