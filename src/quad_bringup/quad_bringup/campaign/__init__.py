"""Monte-Carlo flight campaigns: dispersed sim-loop flights on Dask, records in Parquet, a report.

``spec`` (YAML campaign specs and distributions), ``draws`` (a run's parameters from (seed, index)),
``runner`` (Dask LocalCluster or a cluster, records as they finish, resume), ``report`` (statistics,
figures, report.html), ``replay`` (one run again with plots and an MCAP bag), ``cli`` (``./quad campaign``).
See docs/campaign.md.
"""
