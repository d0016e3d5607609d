"""The scale figure of `bimadapt bench`: a 2 m field joint scanned every 0.5 mm (4,000 Gocator
profiles), perceived whole; wall and CPU time per profile and peak memory (bimadapt.bench.run_scale),
and where the memory goes: the resident set after, and its peak during, the simulation and each
perception (Linux /proc/self/status VmRSS / VmHWM, the peak reset before each step).

    .venv/bin/python scripts/bench_scale.py [--length 2000] [--step 0.5] [--json out.json]
"""

import argparse
import json
import sys
from pathlib import Path

import bimadapt.pipeline as pipeline
import bimadapt.sense.scenario as scenario
from bimadapt.bench import run_scale

ROOT = Path(__file__).resolve().parents[1]


def _memory_mb() -> dict:
    """{'rss': resident MB, 'peak': peak resident MB since the last reset} (empty off Linux)."""
    out = {}
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(("VmRSS:", "VmHWM:")):
                out["rss" if line.startswith("VmRSS") else "peak"] = int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return out


def _reset_peak() -> None:
    try:
        Path("/proc/self/clear_refs").write_text("5")  # resets VmHWM to the current resident set
    except OSError:
        pass


def _measured(fn, name, steps):
    def run(*a, **k):
        _reset_peak()
        before = _memory_mb().get("rss", float("nan"))
        r = fn(*a, **k)
        m = _memory_mb()
        steps.append({"step": name, "rss_before_mb": before, "rss_after_mb": m.get("rss"), "peak_mb": m.get("peak")})
        return r
    return run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--length", type=float, default=2000.0)
    ap.add_argument("--step", type=float, default=0.5)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    steps: list = []
    sim, perceive = scenario.simulate_joint, pipeline.perceive
    scenario.simulate_joint = _measured(sim, "simulate", steps)
    pipeline.perceive = _measured(perceive, "perceive", steps)
    try:
        rec = run_scale(ROOT, a.length, a.step)
    finally:
        scenario.simulate_joint, pipeline.perceive = sim, perceive
    # run_scale perceives three times: 3 profiles (compiling), the whole scan, 400 under tracemalloc
    for s, label in zip([s for s in steps if s["step"] == "perceive"], ("perceive 3 profiles", "perceive all", "perceive 400 traced")):
        s["step"] = label
    rec["memory_steps"] = steps
    # resetting the peak per step resets the one getrusage reads too: the process's peak is theirs
    rec["process_peak_rss_mb"] = max([rec["process_peak_rss_mb"]] + [s["peak_mb"] for s in steps if s.get("peak_mb")])
    text = json.dumps(rec, indent=1)
    print(text)
    if a.json:
        Path(a.json).write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
