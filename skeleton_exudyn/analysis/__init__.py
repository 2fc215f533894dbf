"""The analysis layer: everything computed from run logs, never re-simulating.

Telemetry quantities (``telemetry``), the chapter-5 report and its figures (``report``:
summary, figures, build), run-versus-run comparisons (``compare``), exports (``export``),
coaching and section practice (``coaching``, ``practice``) and sweep reports
(``sweep_report``, from a study's results folder). What runs the simulations these read (the
sweep runner, band, calibration, the backend benchmark, a scene on both backends, the
reference run of section practice) is in ``studies``.
"""
