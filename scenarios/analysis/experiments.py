"""Experiments the report runs to explain where our numbers and the paper's part ways.

    python -m scenarios.analysis.experiments [--out report/sweeps]

``differ``: hypotheses for the paper's PC row of Table 2 in scenario 1 (E_i equal across the
joints within 5 %; how far ours is from it is in the results), each tried on the in-process
cores: the PC without the x_d feed-forward (``ppc_no_feedforward``), with a one-sample
measurement delay, at 1 kHz, and q scored against x_d misaligned by tau; and, to tell the two
that reproduce the pattern apart, both again with k1 doubled (no feed-forward predicts E ~ 1/k1,
a misalignment predicts E independent of the gains). ``instability``: the PID and SMPID gains, scaled by c, at which scenario 2's
faults make them diverge (the paper reports both unstable there). Results: OUT/experiments.json.
"""
from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

from scenarios import command

command.start()                                 # before numpy and numba start
import numpy as np

from fault_injector_node.faults import FaultInjector
from graph_common import compiling
from ppc_controller_node.laws import gain_defaults, make_law
from puma_sim_node import plant
from scenarios import preflight
from scenarios.analysis.tasks import run_tasks
from scenarios.backends.inprocess import simulate
from scenarios.command import Parser, Refused, number, whole
from scenarios.config import SCENARIO_DIR, ends_before_ts, folder_problem, load_scenario, resolve

#: the paper's Table 2 PC row of scenario 1 [rad]
PAPER_PC_NORMAL = (3.58e-4, 3.73e-4, 3.77e-4)
#: the scales c of the benchmark gains tried under scenario 2
GAIN_SCALES = (1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)


def _resolved(scenario: str, controller: str, duration_s: float, rate_hz: float | None = None):

    s = load_scenario(SCENARIO_DIR / f"{scenario}.yaml")
    if rate_hz is not None:
        s = dataclasses.replace(s, control_rate_hz=rate_hz)
    return resolve(s, controllers=[controller], duration_s=duration_s, output_dir="/tmp/unused",
                   allow_large=True)


def _rms(e: np.ndarray) -> list[float]:
    return np.sqrt(np.mean(e ** 2, axis=0)).tolist()


def _delayed(law, r, delay: int) -> np.ndarray:
    """e1 of a run in which the law sees the state ``delay`` samples late (Python loop)."""
    h_ns, n = r.period_ns, r.samples
    inj = FaultInjector(r.faults)
    s = r.initial
    seen = [(s.q, s.qd)] * (delay + 1)
    e1 = np.empty((n, 3))
    for k in range(n):
        t = k * h_ns * 1e-9
        q, qd = seen[0]
        u, _ = law.update(t, q, qd)
        u_a, _, _ = inj.apply(t, s.q, s.qd, u)
        e1[k] = np.subtract(s.q, law.trajectory(t)[0])
        s = plant.step(s, u_a, h_ns * 1e-9, r.plant)
        seen = seen[1:] + [(s.q, s.qd)]
    return e1


def differ(duration_s: float = 60.0) -> dict:
    """E_i [rad] of the PC in scenario 1 under each hypothesis, beside the paper's."""

    def run(name: str = "ppc", gains: dict | None = None, rate_hz: float | None = None):
        r = _resolved("normal", name, duration_s, rate_hz)
        law = make_law(name, {**r.gains[name].__dict__, **(gains or {})}, r.trajectory)
        return r, law, simulate(law, r.plant, r.initial.q, r.initial.qd, r.control_rate_hz,
                                r.duration_s, r.faults, r.max_speed_rad_s)

    out: dict[str, dict] = {}
    r, law, base = run()
    out["ours: the paper's law, 5 kHz"] = {"E": _rms(base.e1)}
    out["ppc_deadzone (xi held while |e2| <= 0.05 rad/s)"] = {
        "E": _rms(run("ppc_deadzone")[2].e1)}
    out["without the x_d feed-forward"] = {"E": _rms(run("ppc_no_feedforward")[2].e1)}
    out["without the x_d feed-forward, k1 doubled"] = {
        "E": _rms(run("ppc_no_feedforward", {"k1": 400.0})[2].e1)}
    t0 = time.monotonic()
    law.reset()
    out["one-sample measurement delay"] = {"E": _rms(_delayed(law, r, 1))}
    out["one-sample measurement delay"]["wall_s"] = round(time.monotonic() - t0, 1)
    slow = run(rate_hz=1000.0)[2]
    out["at 1 kHz"] = {"E": _rms(slow.e1), "diverged_at_s": slow.diverged_at_s}
    xd = np.array([law.trajectory(t)[1] for t in base.t])
    rms_xd = np.sqrt(np.mean(xd ** 2, axis=0))
    tau = float(np.mean(np.array(PAPER_PC_NORMAL) / rms_xd))
    x_d_late = np.array([law.trajectory(t - tau)[0] for t in base.t])
    out[f"q scored against x_d(t - {tau * 1e3:.1f} ms)"] = {"E": _rms(base.q - x_d_late)}
    stiff = run(gains={"k1": 400.0})[2]
    out[f"q scored against x_d(t - {tau * 1e3:.1f} ms), k1 doubled"] = {
        "E": _rms(stiff.q - x_d_late)}
    out["prediction RMS(xd_d,i) / k1 (no feed-forward)"] = {"E": (rms_xd / 200.0).tolist()}
    for v in out.values():
        e = np.array(v["E"], dtype=float)
        v["spread"] = float(e.max() / e.min()) if np.all(e > 0) else None
        v["to_paper"] = (e / np.array(PAPER_PC_NORMAL)).tolist()
    return {"paper": {"E": list(PAPER_PC_NORMAL), "spread": max(PAPER_PC_NORMAL) /
                      min(PAPER_PC_NORMAL)}, "rms_xd_d": rms_xd.tolist(), "tau_s": tau,
            "experiments": out, "duration_s": duration_s}


def instability(duration_s: float = 60.0, workers: int | None = None) -> dict:
    """Scenario 2 with PID's and SMPID's gains scaled by c: where each diverges."""
    tasks = []
    for c in ("pid", "smpid"):
        d = gain_defaults(c)
        for k in GAIN_SCALES:
            gains = {n: [k * x for x in v] if isinstance(v, tuple) else k * v
                     for n, v in d.items() if n not in ("torque_limits", "boundary_layer")}
            tasks.append({"scenario": "fault", "controller": c, "duration_s": duration_s,
                          "scale": k, "gains": gains})
    results = run_tasks(tasks, None, workers)
    return {"scales": list(GAIN_SCALES), "results": results}


@command.boundary
def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="experiments", description=command.summary(__doc__))
    ap.add_argument("--out", type=Path, default=Path("report/sweeps"))
    ap.add_argument("--duration", type=number(0.0, 1e7, "a horizon [s]", low_open=True),
                    default=60.0)
    ap.add_argument("--workers", type=whole(1, 1024, "a whole number"))
    args = ap.parse_args(argv)
    preflight.require()
    problem = folder_problem(args.out)
    if problem:                                   # before the runs, not after them
        raise Refused(f"--out {args.out}: {problem}")
    problem = ends_before_ts(args.duration, {n: load_scenario(SCENARIO_DIR / f"{n}.yaml").bound
                                             for n in ("normal", "fault")})
    if problem:                                   # runs judged after Ts that never reach it
        raise Refused(problem)
    compiling.prepare_cache()
    t0 = time.monotonic()
    doc = {"differ": differ(args.duration), "instability": instability(args.duration,
                                                                       args.workers)}
    doc["wall_s"] = round(time.monotonic() - t0, 1)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "experiments.json").write_text(json.dumps(doc, indent=2))
    for name, v in doc["differ"]["experiments"].items():
        print(f"{name:48s} E = {', '.join(f'{x:.3g}' for x in v['E'])}  spread "
              f"{v['spread'] if v['spread'] is None else round(v['spread'], 3)}")
    for r in doc["instability"]["results"]:
        print(f"{r['controller']:6s} x{r['scale']:<8g} diverged {r['diverged_at_s']}  "
              f"bound kept {r['ppb_satisfied']}")
    print(f"results: {args.out / 'experiments.json'} ({doc['wall_s']} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
