"""A seeded fuzzer of the user-facing entry points: mutated models, scans and host requests fed to
``bimadapt validate``, ``adapt``, ``scan show`` and ``bimadapt host``, in-process (bimadapt.cli.main)
or as real processes.

For every case it asserts the contract of README's exit codes: exit 0, 1 or 2 (never 3, an internal
error, nor a traceback), at most one line on stderr (exactly one naming the problem on exit 2; the
host protocol puts its one line into the response), inputs unchanged (SHA-256 before and after), and
adapt's --out either complete (plan.json, report.html, joint.csv...) or untouched, with no staging
folder or lock left beside it.

``fuzz(workdir, seconds, seed)`` runs cases until the time is up and returns the list of failures
(empty: all held); tests/test_fuzz.py runs a fixed set of cases (``cases=``), scripts/fuzz_inputs.py
runs for longer.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODELS = [ROOT / "ifc_samples" / "specimen_butt_joint.ifc", ROOT / "usd_scenes" / "specimen_butt_joint.usda"]
EXTREMES = ["0", "-4", "1e300", "-1e300", "nan", "inf", "1e-300", "-0", "3", "1e9"]
ADAPT_SET = ("plan.json", "report.html", "joint.csv", "plan.csv", "plan_frames.json", "result.3dm")
_NUMBER = re.compile(rb"(?<![A-Za-z_#'])-?\d+\.\d*(?:[eE][-+]?\d+)?")


def sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# ------------------------------------------------------------------------------------ mutations

def mutate_bytes(data: bytes, rng) -> tuple[bytes, str]:
    """A truncated, bit-flipped or number-replaced copy of ``data``, and what was done."""
    kind = rng.choice(["truncate", "flip", "number", "number", "number"])
    if kind == "truncate":
        k = int(rng.integers(0, len(data)))
        return data[:k], f"truncated at {k}"
    if kind == "flip":
        b = bytearray(data)
        for _ in range(int(rng.integers(1, 4))):
            i = int(rng.integers(0, len(b)))
            b[i] ^= 1 << int(rng.integers(0, 8))
        return bytes(b), "bits flipped"
    spans = [m.span() for m in _NUMBER.finditer(data)]
    if not spans:
        return data[: len(data) // 2], "halved"
    a, z = spans[int(rng.integers(0, len(spans)))]
    v = EXTREMES[int(rng.integers(0, len(EXTREMES)))]
    return data[:a] + v.encode() + data[z:], f"number at {a} -> {v}"


def mutate_scan(src: Path, dst: Path, rng) -> str:
    """Write a mutated copy of the .npz ``src`` to ``dst``: its bytes, or one of its arrays."""
    if rng.random() < 0.35:
        data, what = mutate_bytes(src.read_bytes(), rng)
        dst.write_bytes(data)
        return "bytes: " + what
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    name = rng.choice(sorted(arrays))
    a = arrays[name]
    if name == "meta":
        text, what = mutate_bytes(str(a).encode(), rng)
        arrays[name] = np.array(text.decode("utf-8", "replace"))
    elif rng.random() < 0.3:
        k = int(rng.integers(0, max(1, len(a))))
        arrays[name] = a[:k]
        what = f"cut to {k} rows"
    else:
        a = np.array(a, copy=True)
        if a.size:
            flat = a.reshape(-1)
            i = int(rng.integers(0, flat.size))
            v = float(EXTREMES[int(rng.integers(0, len(EXTREMES)))])
            flat[i] = v if a.dtype.kind == "f" else np.clip(v if np.isfinite(v) else -1, -2**62, 2**62)
        arrays[name] = a
        what = "one value extreme"
    with open(dst, "wb") as fh:
        np.savez(fh, **arrays)
    return f"array {name}: {what}"


def mutate_request(base: dict, rng) -> tuple[bytes, str]:
    """A mutated host request: its JSON text, or one value."""
    if rng.random() < 0.3:
        return mutate_bytes(json.dumps(base).encode(), rng)
    req = dict(base)
    key = rng.choice(sorted(req))
    choice = int(rng.integers(0, 6))
    val = [None, 1e300, -1, "", [1, 2], {"a": 1}][choice]
    if rng.random() < 0.2:
        del req[key]
        return json.dumps(req).encode(), f"{key} removed"
    req[key] = val
    return json.dumps(req).encode(), f"{key} = {val!r}"


# ------------------------------------------------------------------------------------ running

def run_main(argv: list[str]) -> tuple[int, str, str]:
    """bimadapt.cli.main in this process: (exit code, stdout, stderr)."""
    from bimadapt.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code
    return int(code), out.getvalue(), err.getvalue()


def run_process(argv: list[str]) -> tuple[int, str, str]:
    r = subprocess.run([sys.executable, "-m", "bimadapt.cli", *argv], capture_output=True, text=True, timeout=600)
    return r.returncode, r.stdout, r.stderr


def _ours(err: str) -> list[str]:
    """stderr lines that bimadapt printed (USD's C++ diagnostics of a broken file go to the same fd)."""
    return [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(("Warning:", "Error:", "    ", "\t"))]


def check(case: str, code: int, err: str, inputs: dict, out: Path | None = None, host_response: Path | None = None):
    """The contract for one case; returns a failure message or ''."""
    if "Traceback" in err:
        return f"{case}: traceback: {err[-400:]}"
    if code not in (0, 1, 2):
        return f"{case}: exit {code}: {err.strip()[-400:]}"
    lines = _ours(err)
    if len(lines) > 1 or (code == 2 and host_response is None and len(lines) != 1):
        return f"{case}: {len(lines)} lines on stderr: {err[-400:]}"
    for p, h in inputs.items():
        if sha(p) != h:
            return f"{case}: input {p} changed"
    if out is not None:
        beside = [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]
        if beside:
            return f"{case}: left {beside} beside --out"
        if out.exists():
            missing = [n for n in ADAPT_SET if not (out / n).is_file()]
            if missing:
                return f"{case}: --out incomplete, missing {missing}"
    if host_response is not None:
        try:
            resp = json.loads(host_response.read_text())
        except (OSError, ValueError) as exc:
            return f"{case}: no JSON response ({exc})"
        if code == 2 and (resp.get("ok") or "\n" in str(resp.get("error", "x"))):
            return f"{case}: response {resp}"
    return ""


def fuzz(work: Path, seconds: float, seed: int = 0, processes: int = 2, log=None,
         cases: int | None = None) -> tuple[list[str], int]:
    """Run seeded cases for ``seconds`` (or exactly ``cases`` of them, the same ones on every machine
    and load); returns (failures, cases run). ``processes`` of them run as real `python -m bimadapt.cli`
    processes (the rest in-process)."""
    from bimadapt.sense.plan import PlanOptions
    from bimadapt.sense.scenario import simulate_joint
    from bimadapt.model import load_model

    rng = np.random.default_rng(seed)
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    scene = load_model(MODELS[0])
    joint = scene.only_joint()
    base_scan = work / "base.npz"
    simulate_joint(scene, joint, "straight", "gocator2350", seed=seed,
                   plan_options=PlanOptions(step_mm=20.0)).save(base_scan, str(MODELS[0]))
    failures, n = [], 0
    kinds = ["validate", "adapt-model", "adapt-scan", "show", "host"]
    t_end = time.monotonic() + seconds
    while (n < cases) if cases is not None else (time.monotonic() < t_end or n < len(kinds)):
        kind = kinds[n % len(kinds)]
        case_dir = work / f"case{n:04d}"
        case_dir.mkdir()
        real = n < processes
        runner = run_process if real else run_main
        src = MODELS[int(rng.integers(0, len(MODELS)))]
        out, resp = None, None
        if kind in ("validate", "adapt-model"):
            data, what = mutate_bytes(src.read_bytes(), rng)
            model = case_dir / src.name
            model.write_bytes(data)
            inputs = {model: sha(model), base_scan: sha(base_scan)}
            if kind == "validate":
                argv = ["validate", str(model)]
            else:
                out = case_dir / "out"
                argv = ["adapt", str(model), "--scan", str(base_scan), "--out", str(out)]
        elif kind in ("adapt-scan", "show"):
            scan = case_dir / "scan.npz"
            what = mutate_scan(base_scan, scan, rng)
            inputs = {scan: sha(scan)}
            if kind == "show":
                argv = ["scan", "show", str(scan), "-o", str(case_dir / "show.png")]
            else:
                out = case_dir / "out"
                if rng.random() < 0.5:  # an earlier complete run there
                    (out).mkdir()
                    for name in ADAPT_SET:
                        (out / name).write_text("earlier")
                argv = ["adapt", str(MODELS[0]), "--scan", str(scan), "--out", str(out)]
        else:
            base = {"protocol": "bimadapt-host", "version": 1,
                    **[{"op": "joints", "model": str(src)},
                       {"op": "preview", "model": str(src), "station_mm": 50.0},
                       {"op": "simulate", "model": str(src), "out": str(case_dir / "sim.npz"), "step_mm": 25.0},
                       {"op": "simulate", "model": str(src), "out": str(src), "step_mm": 25.0}][int(rng.integers(0, 4))]}
            data, what = mutate_request(base, rng)
            req = case_dir / "request.json"
            req.write_bytes(data)
            resp = case_dir / "response.json"
            inputs = {req: sha(req), src: sha(src)}
            argv = ["host", str(req), str(resp)]
        t0 = time.monotonic()
        try:
            code, _, err = runner(argv)
        except Exception as exc:  # noqa: BLE001 - a raise out of main is itself a failure
            code, err = 99, f"Traceback: {type(exc).__name__}: {exc}"
        case = f"case {n} ({kind}, {'process' if real else 'in-process'}, {src.name}: {what})"
        bad = check(case, code, err, inputs, out, resp)
        if log:
            log(f"{case}: exit {code} in {time.monotonic() - t0:.1f} s {'FAIL ' + bad if bad else ''}")
        if bad:
            failures.append(bad)
        n += 1
    return failures, n
