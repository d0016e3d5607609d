"""The batch summary: one row per (model, joint), as OUT/batch_summary.csv and .json.

Every joint of every model given is listed exactly once, including joints without a scan
(``no-scan``) and models that do not load (one row, joint empty, ``failed`` with the error naming the
file). Timings live here only, never in a job's own files (those are byte-reproducible).

Columns (``COLUMNS``):

- model, joint, folder: the model as given, the joint id, the job folder under OUT (model/joint);
- status: ``ok`` (program written), ``refused`` (outputs written, no program: see refusals),
  ``failed`` (error holds the one-line reason), ``no-scan`` (no scan by the naming rule),
  ``no-joint`` (a model without joints: one row, joint empty);
- reused: 1 when the job's outputs were already complete from an earlier run (resume), so it did
  not run; its verdicts come from its manifest and its timings are empty;
- refused, process_tolerances_met, construction_tolerances_met: the verdicts (1/0);
- volume_mm3, fill_duration_s: the planned fill volume and the robot's time along the joint;
- profiles, profiles_usable, waypoints;
- job_s: the job's wall time on its worker, job_cpu_s its CPU time (the worker process's); load_s,
  perceive_s, plan_s, write_s: its stages (wall time);
- job_hash: the content hash of the job's inputs; error; refusals (``; ``-joined).

Example::

    from bimadapt.batch.summary import read_summary
    rows = read_summary("out/batch_summary.json")["rows"]
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path

from ..errors import EXIT_OK, EXIT_REFUSED

COLUMNS = ("model", "joint", "folder", "status", "reused", "refused", "process_tolerances_met",
           "construction_tolerances_met", "volume_mm3", "fill_duration_s", "profiles", "profiles_usable", "waypoints",
           "job_s", "job_cpu_s", "load_s", "perceive_s", "plan_s", "write_s", "job_hash", "error", "refusals")
STATUSES = ("ok", "refused", "failed", "no-scan", "no-joint")
SUMMARY_FORMAT = "bimadapt-batch-summary"


@dataclass(frozen=True, eq=False)
class BatchSummary:
    """What a batch did: its rows (dicts with COLUMNS), the files written and the run's figures.

    rows : tuple of dict, one per (model, joint), in the order of the models given, joints by id.
    wall_s : the batch's wall time, s. engine : 'serial', 'local:N' or the scheduler address.
    """

    rows: tuple
    csv_path: Path
    json_path: Path
    wall_s: float
    engine: str
    ran: int
    reused: int

    def count(self, status: str) -> int:
        return sum(1 for r in self.rows if r["status"] == status)

    @property
    def counts(self) -> dict:
        return {s: self.count(s) for s in STATUSES}

    @property
    def exit_code(self) -> int:
        """0 when no job was refused or failed, else 1 (no-scan and no-joint rows do not count)."""
        return EXIT_REFUSED if self.count("refused") or self.count("failed") else EXIT_OK

    def lines(self) -> list[str]:
        c = self.counts
        return [f"{len(self.rows)} row(s): {c['ok']} ok, {c['refused']} refused, {c['failed']} failed, "
                f"{c['no-scan']} without a scan, {c['no-joint']} model(s) without joints; {self.ran} job(s) run, "
                f"{self.reused} reused, {self.wall_s:.1f} s on {self.engine}", f"summary: {self.csv_path}, {self.json_path}"]


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "; ".join(str(x) for x in v)
    return str(v)


def normal_row(row: dict) -> dict:
    """``row`` with every column present (missing ones None), and nothing else."""
    return {k: row.get(k) for k in COLUMNS}


def write_summary(out_dir, rows, *, wall_s: float, engine: str, ran: int, reused: int) -> BatchSummary:
    """Write OUT/batch_summary.csv and .json (atomically); returns the BatchSummary."""
    from .. import __version__
    from ..atomic import write_text
    from ..jsonio import json_ready as _finite

    out = Path(out_dir)
    rows = tuple(normal_row(r) for r in rows)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([_cell(r[k]) for k in COLUMNS])
    csv_path = write_text(out / "batch_summary.csv", buf.getvalue())
    summary = BatchSummary(rows, csv_path, out / "batch_summary.json", wall_s, engine, ran, reused)
    doc = {"format": SUMMARY_FORMAT, "version": 1, "bimadapt": __version__, "engine": engine, "wall_s": wall_s,
           "jobs_run": ran, "jobs_reused": reused, "counts": summary.counts, "columns": list(COLUMNS), "rows": list(rows)}
    write_text(summary.json_path, json.dumps(_finite(doc), indent=1, allow_nan=False) + "\n")
    write_batch_bcf(out, rows)
    return summary


def write_batch_bcf(out_dir, rows) -> Path | None:
    """OUT/batch_summary.bcfzip: one BCF for the whole run, every job's issues.bcfzip merged (one topic
    per refused joint or joint beyond its construction tolerances); None and no file when none has any."""
    from ..execute.bcf import BATCH_BCF_NAME, BCF_NAME, merge_bcf

    out = Path(out_dir)
    found = [out / r["folder"] / BCF_NAME for r in rows if r.get("folder") and r.get("status") in ("ok", "refused")]
    path = merge_bcf(found, out / BATCH_BCF_NAME, project="bimadapt batch")
    if path is None:
        (out / BATCH_BCF_NAME).unlink(missing_ok=True)  # none now: no stale file from an earlier run
    return path


def read_summary(path) -> dict:
    """The JSON summary as a dict; OutputError naming the file when it is missing or not one."""
    from ..errors import OutputError
    from ..jsonio import read_json

    return read_json(path, OutputError, missing="{path}: no batch summary",
                     unreadable="{path}: not a readable batch summary ({exc})", not_object="{path}: not a batch summary")
