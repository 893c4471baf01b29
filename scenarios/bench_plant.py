"""Benchmark: microseconds per plant step (RK4, torque held) for several substep counts.

    python scenarios/bench_plant.py [--steps N]

Prints one line per configuration, side by side in one run: ``plant.step`` as the plant node
calls it (checks, then the compiled kernel), the compiled kernel ``plant.advance`` alone, and
``plant.step`` with the same kernels run as plain Python (a child process with
``NUMBA_DISABLE_JIT=1``); then a final JSON line.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time


from puma_sim_node import plant
from puma_sim_node.model import NOMINAL
from scenarios.command import summary


def us_per_step(substeps: int, friction: bool, steps: int, repeats: int = 5) -> float:
    """Best-of-``repeats`` wall time per ``plant.step`` call [us]."""
    cfg = plant.PlantConfig(friction=friction, substeps=substeps)
    best = float("inf")
    for _ in range(repeats):
        s = plant.PlantState(0.0, (0.3, -0.5, 0.8), (1.0, -0.5, 0.7))
        t0 = time.perf_counter()
        for _ in range(steps):
            s = plant.step(s, (1.0, -30.0, 0.5), 2e-4, cfg)
        best = min(best, (time.perf_counter() - t0) / steps * 1e6)
    return best


def us_per_kernel_call(substeps: int, friction: bool, steps: int, repeats: int = 5) -> float:
    """Best-of-``repeats`` wall time per ``plant.advance`` call [us]."""
    best = float("inf")
    for _ in range(repeats):
        q, qd = (0.3, -0.5, 0.8), (1.0, -0.5, 0.7)
        t0 = time.perf_counter()
        for _ in range(steps):
            q, qd = plant.advance(NOMINAL, friction, substeps, q, qd, (1.0, -30.0, 0.5), 2e-4)
        best = min(best, (time.perf_counter() - t0) / steps * 1e6)
    return best


CONFIGS = [(substeps, friction) for substeps in (1, 2, 4) for friction in (True, False)]


def _plain_python(steps: int) -> list[float]:
    """``us_per_step`` of every configuration with the kernels as plain Python (child)."""
    code = ("import json; from scenarios.bench_plant import *; "
            "print(json.dumps([us_per_step(s, f, %d, 2) for s, f in CONFIGS]))" % steps)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=dict(os.environ, NUMBA_DISABLE_JIT="1"), check=True).stdout
    return json.loads(out.splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=summary(__doc__))
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    result = {}
    plain = _plain_python(max(1, args.steps // 10))
    for (substeps, friction), py in zip(CONFIGS, plain):
        key = f"substeps={substeps},friction={friction}"
        r = result[key] = {"step": round(us_per_step(substeps, friction, args.steps), 2),
                           "kernel": round(us_per_kernel_call(substeps, friction, args.steps), 2),
                           "plain_python_step": round(py, 2)}
        print(f"{key:<28} step {r['step']:6.2f} us   kernel {r['kernel']:6.2f} us   "
              f"plain-Python step {r['plain_python_step']:7.2f} us")
    print(json.dumps({"us_per_plant_step": result}))


if __name__ == "__main__":
    main()
