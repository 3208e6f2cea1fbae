"""Studies: a scenario run many times over a design of parameter values (grid, random, Latin
hypercube, Sobol'), on Dask, into a durable folder of Parquet tables (``cosim sweep``).

``spec`` (sweep files and ``--vary`` flags), ``design`` (the cases), ``runner`` (one case of a
scenario: the master on the native backend, reduced to a row of ``cosim run``'s summary
metrics), ``engine`` (batches of cases as Dask tasks, or in this process), ``store`` (the
folder: ``sweep.json``, ``cases.parquet/``, ``signals/``), ``driver`` (all of it in order,
resumable), ``report`` (``summary.md``, plots, sensitivity). See docs/sweep.md.
"""
