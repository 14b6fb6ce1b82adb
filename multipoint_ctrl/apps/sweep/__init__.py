"""Sweeps of scenarios on a Dask cluster: the scenario space, its records and the runner (``[sweep]`` extra)."""
