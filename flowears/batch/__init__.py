"""``flowears batch``: one graph over many inputs and parameter points, on Dask distributed.

Every run is what ``flowears run`` writes (one run folder under ``OUT/runs/``); ``OUT/results.csv`` has one
row per run, ``OUT/summary.md`` the metrics by sweep point, ``OUT/batch.json`` the settings and seeds.
docs/batch.md describes the layout, the columns and how a batch resumes.
"""

from __future__ import annotations

from flowears.batch.inputs import BatchInput, collect_inputs, read_suite_index
from flowears.batch.plan import Job, parse_sweep, plan_jobs

__all__ = ["BatchInput", "Job", "collect_inputs", "parse_sweep", "plan_jobs", "read_suite_index"]
