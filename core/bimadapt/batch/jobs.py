"""One job per joint that has a scan: the naming rules, the job's content hash and its manifest.

A building is hundreds of models and thousands of joints, each with its scan; ``bimadapt batch``
runs ``adapt`` once per (model, joint) and must find the scans, place the outputs, and know on a
rerun which jobs are already done. Three rules do that:

- **Folder names.** A joint id may hold characters unsafe in a path (a USD prim path
  ``/World/Joints/J1``, an IFC GlobalId's ``$``). ``safe_name``: drop leading and trailing ``/``,
  replace every character other than ``A-Z a-z 0-9 . _ -`` by ``_``, and a leading ``.`` by ``_``
  (an empty result is ``_``). ``/World/Joints/J1`` -> ``World_Joints_J1``, ``0bqxiE3c1L39JWEdM$$aFU``
  -> ``0bqxiE3c1L39JWEdM__aFU``. The same rule names the model's folder (its file stem), the scan
  files and the output folders. Two joints of one model whose names collide (also when they differ
  only in case, for case-insensitive file systems) fail with an error naming both.
- **Scans.** The scan of joint J of model M is ``SCANS/<safe M stem>/<safe J>.npz`` if that file
  exists, else ``SCANS/<safe J>.npz``; a joint with neither is listed as ``no-scan``.
- **Outputs.** ``OUT/<safe M stem>/<safe J>/`` holds what ``adapt`` writes, made reproducible
  (``adapt(..., reproducible=True)``: same inputs, same bytes), and ``manifest.json``, written last
  and atomically: the job's hash and every output file with its sha256. A job is complete when its
  manifest's hash is the job's hash and every listed file is there with that sha256.
- **Staging.** A job writes everything (outputs and manifest) into its own staging folder
  ``OUT/<model>/.<joint>.staging-<pid>-<random>/<joint>/``, beside the final folder (so on the same
  file system), and renames it into place only when complete; the folder it replaces is moved into
  the staging folder first and deleted with it. So a job folder holds one complete run or nothing
  (a job that fails leaves none), and a job killed half-way leaves only its staging folder, which the
  next attempt of that job (and every batch, when it starts) deletes (``clean_staging``).

The job hash is the sha256 of a canonical JSON of: the bimadapt version, the model's, scan's and
cell's sha256 and file names, the joint id and the batch options (``job_hash``). The ``created``
time written into the outputs is the time the job's inputs last changed (the newest modification
time of model, scan and cell, ``created_for``), read once by the batch's driver and handed to the
job, so it is the same wherever the job runs.

Example::

    from bimadapt.batch.jobs import safe_name, find_scan
    safe_name("/World/Joints/J1")              # 'World_Joints_J1'
    find_scan("scans", "site_a", "World_Joints_J1")
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import json
import os
import re
import shutil
import time
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path

from ..disk_cache import file_digest

MANIFEST = "manifest.json"
MANIFEST_FORMAT = "bimadapt-batch-job"
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")
_STAGING = re.compile(r"\.(.+)\.staging-[0-9]+-[0-9a-f]{8}")
"""A job's staging folder: ``.<joint folder>.staging-<pid>-<8 hex>`` beside the job folder."""


@dataclass(frozen=True)
class BatchOptions:
    """What every job of a batch does alike (part of each job's hash).

    force : write the KRL even when the checks refuse it (as ``adapt --force``); default False.
    created : the ``created`` time written into the outputs (ISO 8601); default None: the time the
    job's inputs last changed (``created_for``).
    retries : extra attempts Dask gives a job whose worker raised (not a user error, which is a
    result); a worker that dies is handled by the scheduler's own allowed-failures. Default 1.
    """

    force: bool = False
    created: str | None = None
    retries: int = 1


@dataclass(frozen=True)
class Job:
    """One (model, joint, scan) to adapt. Paths are absolute strings (workers may run elsewhere)."""

    model: str
    model_folder: str
    joint_id: str
    folder: str
    scan: str
    cell: str | None
    out_dir: str
    job_hash: str
    created: str
    force: bool = False


def safe_name(name: str) -> str:
    """The path-safe name of a joint id or model stem (module docstring: folder names).

    name : str. Returns a non-empty str of ``A-Z a-z 0-9 . _ -`` not starting with ``.``.
    """
    if not isinstance(name, str):
        raise ValueError(f"name: expected a str, got {type(name).__name__}")
    s = _UNSAFE.sub("_", name.strip("/"))
    if s.startswith("."):
        s = "_" + s[1:]
    return s or "_"


def find_scan(scans_dir, model_folder: str, joint_folder: str) -> Path | None:
    """The scan file of a joint by the naming rule, or None: SCANS/<model>/<joint>.npz, else
    SCANS/<joint>.npz (model_folder and joint_folder already ``safe_name``\\ d)."""
    scans_dir = Path(scans_dir)
    for p in (scans_dir / model_folder / f"{joint_folder}.npz", scans_dir / f"{joint_folder}.npz"):
        if p.is_file():
            return p
    return None


sha256_file = file_digest  # hex SHA-256 of a file's bytes (one home: disk_cache)


def job_hash(*, version: str, model_sha256: str, model_name: str, scan_sha256: str, scan_name: str,
             cell_sha256: str, cell_name: str, joint_id: str, options: BatchOptions) -> str:
    """Hex sha256 of the job's inputs as canonical JSON (sorted keys, no spaces)."""
    doc = {"format": MANIFEST_FORMAT, "bimadapt": version, "model": [model_name, model_sha256],
           "scan": [scan_name, scan_sha256], "cell": [cell_name, cell_sha256], "joint": joint_id,
           "options": {k: v for k, v in asdict(options).items() if k != "retries"}}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode("utf-8")).hexdigest()


def created_for(*paths) -> str:
    """ISO 8601 (UTC, whole seconds) of the newest modification time of ``paths`` (the job's inputs)."""
    newest = max(Path(p).stat().st_mtime for p in paths if p)
    return datetime.datetime.fromtimestamp(int(newest), tz=datetime.timezone.utc).isoformat()


def read_manifest(out_dir) -> dict | None:
    """The job folder's manifest as a dict, or None when missing or unreadable."""
    from ..errors import OutputError
    from ..jsonio import read_json

    try:
        doc = read_json(Path(out_dir) / MANIFEST, OutputError)
    except OutputError:
        return None
    return doc if isinstance(doc, dict) and doc.get("format") == MANIFEST_FORMAT else None


def complete_result(job: Job) -> dict | None:
    """The recorded result of ``job`` if its folder is complete for this very job (hash and every
    file's sha256 match), else None."""
    doc = read_manifest(job.out_dir)
    if doc is None or doc.get("job_hash") != job.job_hash or not isinstance(doc.get("files"), dict):
        return None
    out = Path(job.out_dir)
    for name, digest in doc["files"].items():
        p = out / name
        if not p.is_file() or sha256_file(p) != digest:
            return None
    return doc.get("result")


def one_line_error(exc: BaseException) -> str:
    """The one-line message of an exception: a BimAdaptError's own (it names the file), else
    'internal error: Type: message'."""
    from ..errors import BimAdaptError

    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, BimAdaptError):
        return text or type(exc).__name__
    return f"internal error: {type(exc).__name__}: {text}" if text else f"internal error: {type(exc).__name__}"


def _files_of(files: dict, out: Path) -> list[str]:
    names = []
    for v in files.values():
        for p in v if isinstance(v, (list, tuple)) else [v]:
            names.append(Path(p).resolve().relative_to(out.resolve()).as_posix())
    return sorted(set(names))


def clean_staging(model_dir, folder: str | None = None) -> int:
    """Delete the staging folders left in ``model_dir`` (OUT/<model>) by killed jobs: those of the job
    folder ``folder``, or all (None). Returns how many were deleted."""
    model_dir = Path(model_dir)
    if not model_dir.is_dir():
        return 0
    n = 0
    for p in model_dir.iterdir():
        m = _STAGING.fullmatch(p.name)
        if m and (folder is None or m.group(1) == folder) and p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
            n += 1
    return n


def _new_staging(model_dir: Path, folder: str) -> Path:
    """A new, empty staging folder for job folder ``folder`` in ``model_dir`` (created here)."""
    model_dir.mkdir(parents=True, exist_ok=True)
    while True:
        p = model_dir / f".{folder}.staging-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        try:
            p.mkdir()
            return p
        except FileExistsError:  # pragma: no cover - 32 random bits
            continue


def _move_into_place(done: Path, out: Path, stage: Path) -> None:
    """Replace the job folder ``out`` by the complete folder ``done``; an earlier ``out`` is moved into
    ``stage`` (deleted with it). Between the two renames there is no job folder, never a mixed one."""
    if out.exists() or out.is_symlink():
        os.replace(out, stage / ".previous")
    os.replace(done, out)


def run_job(job: Job) -> dict:
    """Adapt one joint into its folder and write its manifest last; never raises for a bad input.

    Returns a plain dict (the job's summary row, see bimadapt.batch.summary.COLUMNS): status 'ok',
    'refused' or 'failed' with the one-line error, the verdicts, the fill volume and the timings.
    """
    from ..atomic import write_text
    from ..jsonio import json_ready as _finite
    from ..pipeline import AdaptOptions, adapt

    t0, c0 = time.perf_counter(), time.process_time()
    out = Path(job.out_dir)
    row = {"model": job.model, "joint": job.joint_id, "folder": f"{job.model_folder}/{job.folder}",
           "job_hash": job.job_hash, "reused": False}
    stage = None
    try:
        from ..plan.refusal import RefusalCode, codes_of

        clean_staging(out.parent, job.folder)  # what an earlier attempt of this job left when it was killed
        stage = _new_staging(out.parent, job.folder)
        work = stage / job.folder
        ta = time.perf_counter()
        res = adapt(job.model, job.joint_id, job.scan, work, cell_path=job.cell,
                    options=AdaptOptions(force=job.force, created=job.created, reproducible=True))
        t1 = time.perf_counter()
        fp, pj = res.plan, res.perceived
        result = {
            "status": "refused" if res.refused else "ok",
            "refused": res.refused, "refusals": list(res.refusals),
            "process_tolerances_met": RefusalCode.PERCEPTION_UNCERTAIN not in codes_of(res.refusals),
            "construction_tolerances_met": (None if res.quality["construction_tolerances_met"] is None  # not measured
                                            else bool(res.quality["construction_tolerances_met"])),
            "volume_mm3": fp.volume_mm3, "fill_duration_s": fp.duration_s, "profiles": int(pj.n_profiles),
            "profiles_usable": int(pj.ok.sum()), "waypoints": int(sum(bool(k) for k in fp.ok)),
        }
        result = _finite(result)
        names = _files_of(res.files, work)
        manifest = {"format": MANIFEST_FORMAT, "version": 1, "job_hash": job.job_hash, "joint": job.joint_id,
                    "model": Path(job.model).name, "scan": Path(job.scan).name, "result": result,
                    "files": {n: sha256_file(work / n) for n in names}}
        write_text(work / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True, allow_nan=False) + "\n")
        _move_into_place(work, out, stage)
        row.update(result)
        staged = sum(res.seconds.get(k, 0.0) for k in ("load_s", "perceive_s", "plan_s"))
        row.update({"error": "", **{k: res.seconds.get(k) for k in ("load_s", "perceive_s", "plan_s")},
                    "write_s": t1 - ta - staged})
    except Exception as exc:  # one job's failure stays in its row
        row.update({"status": "failed", "error": one_line_error(exc)})
        if stage is not None and (out.exists() or out.is_symlink()):
            with contextlib.suppress(OSError):  # a failed job leaves no folder: earlier outputs are of other inputs
                os.replace(out, stage / ".previous")
    finally:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
    row["job_s"], row["job_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    return row
