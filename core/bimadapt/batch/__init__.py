"""Headless batch over many models and joints on Dask distributed (``bimadapt batch``).

One job per joint that has a scan; each writes what ``adapt`` writes under OUT/<model>/<joint>/,
reproducibly, with a manifest written last; a summary table lists every joint. See docs/batch.md.

- jobs.py: the naming rules (``safe_name``, ``find_scan``), the job hash and manifest, ``run_job``;
- run.py: ``run_batch`` (serial, a LocalCluster, or an existing scheduler) and ``plan_jobs``;
- summary.py: ``BatchSummary`` and the CSV/JSON summary.

Example::

    from bimadapt.batch import run_batch
    summary = run_batch(["ifc_samples/specimen_butt_joint.ifc"], "scans", "out/batch", workers=0)
    print("\\n".join(summary.lines()))
"""

from __future__ import annotations

from .jobs import BatchOptions, Job, complete_result, find_scan, run_job, safe_name
from .run import BatchArgumentError, plan_jobs, run_batch
from .summary import COLUMNS, BatchSummary, read_summary

__all__ = ["BatchOptions", "Job", "complete_result", "find_scan", "run_job", "safe_name", "BatchArgumentError",
           "plan_jobs", "run_batch", "COLUMNS", "BatchSummary", "read_summary"]
