"""Studies: one tracked run (:func:`~tracking.studies.tracked_run.run_study`), snapshot bounds, sampled variances and
their cache, bound sweeps over a scenario, and Monte Carlo studies (serial or Dask, resumable)."""
