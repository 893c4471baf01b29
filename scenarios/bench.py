"""Benchmark the backends against the bare rclpy lock-step ring, side by side in one run.

    python scenarios/bench.py [--samples N] [--rate HZ]

Prints the steady-state samples per second of each backend (the PC on scenario 1, recording
on) and of a bare rclpy ring of the same topology with the same QoS and executor (3 processes,
and 1 process), then the ratios; the last line is one JSON object.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


from scenarios.backends._domain import lease_domain
from scenarios.config import SCENARIO_DIR, load_scenario, resolve
from scenarios.backends.orchestrator import run_one

ROOT = Path(__file__).resolve().parents[1]


def backend_rate(backend: str, samples: int, rate_hz: float, env: dict[str, str]) -> float:
    """Steady-state samples/s of one run, from the progress reports (start-up excluded)."""
    s = dataclasses.replace(load_scenario(SCENARIO_DIR / "normal.yaml"), control_rate_hz=rate_hz)
    r = resolve(s, controllers=["ppc"], duration_s=samples / rate_hz,
                output_dir=tempfile.mkdtemp(prefix="bench_"))
    marks: list[tuple[float, int]] = []
    run_one(r, "ppc", Path(r.output_dir), env, backend,
            lambda t, k, n: marks.append((time.monotonic(), k)))
    (w0, k0), (w1, k1) = marks[len(marks) // 10], marks[-1]
    return (k1 - k0) / (w1 - w0)


def ring_rate(processes: int, samples: int, env: dict[str, str]) -> float:
    """Samples/s of the bare ring (scenarios/backends/_ring.py) in 1 or 3 processes."""
    cmd = [sys.executable, "-m", "scenarios.backends._ring", "--samples", str(samples)]
    if processes == 1:
        out = subprocess.run(cmd + ["--role", "all"], env=env, cwd=ROOT, capture_output=True,
                             text=True, timeout=600).stdout
    else:
        helpers = [subprocess.Popen(cmd + ["--role", role], env=env, cwd=ROOT,
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                   for role in ("controller", "injector")]
        try:
            out = subprocess.run(cmd + ["--role", "plant"], env=env, cwd=ROOT,
                                 capture_output=True, text=True, timeout=600).stdout
        finally:
            for h in helpers:
                h.terminate()
                h.wait(timeout=10)
    return float(next(line.split()[1] for line in out.splitlines() if line.startswith("RATE")))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--rate", type=float, default=5000.0)
    args = ap.parse_args(argv)
    with lease_domain() as lease:
        env = lease.env()
        rates = {
            "ring_3proc": ring_rate(3, args.samples, env),
            "ring_1proc": ring_rate(1, args.samples, env),
            "processes": backend_rate("processes", args.samples, args.rate, env),
            "composed": backend_rate("composed", args.samples, args.rate, env),
            # 10x the samples: the in-process backend reports progress once per block
            "inprocess": backend_rate("inprocess", 10 * args.samples, args.rate, env),
        }
    for name, v in rates.items():
        print(f"{name:<12} {v:10.0f} samples/s")
    ratios = {"processes": rates["processes"] / rates["ring_3proc"],
              "composed": rates["composed"] / rates["ring_1proc"]}
    print(f"processes / ring_3proc = {ratios['processes']:.2f}   "
          f"composed / ring_1proc = {ratios['composed']:.2f}")
    print(json.dumps({"steps_per_s": {k: round(v, 1) for k, v in rates.items()},
                      "ratio_vs_ring": {k: round(v, 3) for k, v in ratios.items()}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
