"""Benchmark the backends against the bare rclpy lock-step ring, side by side in one run.

    python scenarios/bench.py [--samples N] [--rate HZ] [--no-main]

Prints the steady-state samples per second of each backend (the PC on scenario 1, recording
on; the in-process backend's run measured in this process beside the same loop without its
recording) and of a bare rclpy ring of the same topology with the same QoS and executor (3 processes,
and 1 process), of message objects and of serialised bytes (``ring_raw_*``: the floor, what the
graph's nodes send), of the compiled closed loop without recording (``loop``: what the in-process
backend's recording is measured against), and of the main command, ``python scenarios/run.py
fault.yaml`` with its defaults, over the whole command (all its samples over its wall time,
start-up, scoring and figures included; ``--no-main`` skips it); then the ratios against both
rings. The last line is one JSON object.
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


from ppc_controller_node.laws import make_law
from scenarios.backends._domain import lease_domain
from scenarios.backends.inprocess import record, simulate
from scenarios.backends.orchestrator import run_one
from scenarios.config import SCENARIO_DIR, find_scenario, load_scenario, resolve
from scenarios.command import summary

ROOT = Path(__file__).resolve().parents[1]


def backend_rate(backend: str, samples: int, rate_hz: float, env: dict[str, str]) -> float:
    """Steady-state samples/s of one run, from the progress reports (start-up excluded). A run
    reports its progress every 0.2 s (``Progress``), so the figure resolves 0.2 s of the run's
    wall time: give ``samples`` for 10 s or more."""
    s = dataclasses.replace(load_scenario(SCENARIO_DIR / "normal.yaml"), control_rate_hz=rate_hz)
    marks: list[tuple[float, int]] = []
    with tempfile.TemporaryDirectory(prefix="bench_") as out:
        r = resolve(s, controllers=["ppc"], duration_s=samples / rate_hz, output_dir=out)
        run_one(r, "ppc", Path(out), env, backend,
                lambda t, k, n: marks.append((time.monotonic(), k)))
    (w0, k0), (w1, k1) = marks[len(marks) // 10], marks[-1]
    return (k1 - k0) / (w1 - w0)


def ring_rate(processes: int, samples: int, env: dict[str, str], raw: bool = False) -> float:
    """Samples/s of the bare ring (scenarios/backends/_ring.py) in 1 or 3 processes; ``raw``:
    of serialised bytes through every hop (the floor)."""
    cmd = [sys.executable, "-m", "scenarios.backends._ring", "--samples", str(samples),
           *(["--raw"] if raw else [])]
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
    rate = [line.split()[1] for line in out.splitlines() if line.startswith("RATE")]
    if not rate:
        raise RuntimeError(f"ring of {processes} process(es): no rate: {out.strip()!r}")
    return float(rate[0])


def loop_rate(samples: int, rate_hz: float) -> float:
    """Samples/s of the compiled closed loop alone (``inprocess.simulate``: no recording), the
    PC on scenario 1, best of three after a warm-up."""
    with tempfile.TemporaryDirectory(prefix="bench_") as out:
        r = resolve(load_scenario(SCENARIO_DIR / "normal.yaml"), controllers=["ppc"],
                    output_dir=out)
    law = make_law("ppc", r.gains["ppc"], r.trajectory)
    args = (r.plant, r.initial.q, r.initial.qd, rate_hz)
    simulate(law, *args, 0.01)
    best = min(_timed(lambda: simulate(law, *args, samples / rate_hz)) for _ in range(3))
    return samples / best


def record_rate(samples: int, rate_hz: float) -> float:
    """Samples/s of the in-process backend's run with its recording (``inprocess.record``, what
    its process does after start-up), side by side with :func:`loop_rate`: the same PC on
    scenario 1 and the same samples, best of three after a warm-up."""
    s = dataclasses.replace(load_scenario(SCENARIO_DIR / "normal.yaml"), control_rate_hz=rate_hz)
    with tempfile.TemporaryDirectory(prefix="bench_") as out:
        folder = Path(out)
        r = resolve(s, controllers=["ppc"], duration_s=0.01, output_dir=out)
        record(r, "ppc", folder / "warm.mcap")
        r = resolve(s, controllers=["ppc"], duration_s=samples / rate_hz, output_dir=out)
        best = min(record(r, "ppc", folder / "run.mcap")[1] for _ in range(3))
    return samples / best


def _timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def main_command_rate(env: dict[str, str]) -> tuple[float, float]:
    """(samples/s over the whole command, wall seconds) of ``run.py fault.yaml`` with its
    defaults, into a temporary folder."""
    with tempfile.TemporaryDirectory(prefix="bench_main_") as out:
        r = resolve(load_scenario(find_scenario("fault")), output_dir=out)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, str(ROOT / "scenarios" / "run.py"), "fault.yaml",
                        "--out", out], env=env, cwd=ROOT, check=True, stdout=subprocess.DEVNULL,
                       timeout=3600)
        wall = time.perf_counter() - t0
    return r.samples * len(r.controllers) / wall, wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=summary(__doc__))
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--rate", type=float, default=5000.0)
    ap.add_argument("--no-main", action="store_true", help="skip the main command")
    args = ap.parse_args(argv)
    with lease_domain() as lease:
        env = lease.env()
        rates = {
            "ring_3proc": ring_rate(3, args.samples, env),
            "ring_1proc": ring_rate(1, args.samples, env),
            "ring_raw_3proc": ring_rate(3, args.samples, env, raw=True),
            "ring_raw_1proc": ring_rate(1, args.samples, env, raw=True),
            "processes": backend_rate("processes", args.samples, args.rate, env),
            # 10x the samples: a composed run of 20 000 lasts about 1.3 s, six progress reports
            "composed": backend_rate("composed", 10 * args.samples, args.rate, env),
            # 10x the samples, both in this process: the loop alone and with its recording
            "inprocess": record_rate(10 * args.samples, args.rate),
            "loop": loop_rate(10 * args.samples, args.rate),
        }
        main_wall = None
        if not args.no_main:
            rates["main_command"], main_wall = main_command_rate(env)
    for name, v in rates.items():
        print(f"{name:<14} {v:10.0f} samples/s")
    ratios = {"processes": rates["processes"] / rates["ring_3proc"],
              "composed": rates["composed"] / rates["ring_1proc"]}
    floor = {"processes": rates["processes"] / rates["ring_raw_3proc"],
             "composed": rates["composed"] / rates["ring_raw_1proc"]}
    print(f"processes / ring_3proc = {ratios['processes']:.2f}   "
          f"composed / ring_1proc = {ratios['composed']:.2f}")
    print(f"processes / ring_raw_3proc = {floor['processes']:.2f}   "
          f"composed / ring_raw_1proc = {floor['composed']:.2f}")
    doc = {"steps_per_s": {k: round(v, 1) for k, v in rates.items()},
           "ratio_vs_ring": {k: round(v, 3) for k, v in ratios.items()},
           "ratio_vs_raw_ring": {k: round(v, 3) for k, v in floor.items()},
           "inprocess_vs_loop": round(rates["inprocess"] / rates["loop"], 3),
           "loop_steps_per_s": round(rates["loop"], 1)}
    print(f"inprocess / loop = {doc['inprocess_vs_loop']:.2f}")
    if main_wall is not None:
        doc["main_command_vs_ring_1proc"] = round(rates["main_command"] / rates["ring_1proc"], 3)
        doc["main_command_wall_s"] = round(main_wall, 1)
        print(f"main command: {main_wall:.0f} s, {doc['main_command_vs_ring_1proc']:.2f} x "
              f"ring_1proc")
    print(json.dumps(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
