"""The sweeps' runs as data: a task is a dict naming one closed-loop run on the in-process
cores (a scenario, a controller, a horizon and overrides); :func:`run_task` runs and scores
it, :func:`run_tasks` runs many on a local process pool or a Dask cluster, and the ``*_tasks``
functions make the task lists of ``scenarios/sweep.py``, ``scenarios/tune.py`` and the
experiments; :data:`SCENARIOS` are the report's scenarios.
"""
from __future__ import annotations

import dataclasses
import math
import multiprocessing
import os

import numpy as np

from fault_injector_node.faults import STAGES
from ppc_controller_node.base import PUMA560_TORQUE_LIMITS_NM
from ppc_controller_node.laws import PC_LAWS, make_law
from ppc_controller_node.plugin import LawError
from graph_common import process, schema
from scenarios.analysis.scoring import score_arrays
from scenarios.analysis.studies import envelope_faults
from scenarios.backends.continuous import simulate_continuous
from scenarios.backends.inprocess import simulate
from scenarios.command import Refused
from scenarios.config import (SCENARIO_DIR, FaultSection, SensorFaultSection, _stage_section,
                              load_scenario, resolve)

#: the report's scenarios, in the table's order: the paper's five, then beyond it
SCENARIOS = ["normal", "fault", "backlash", "initial_out_of_bound", "inertia_uncertainty",
             "fault_severe", "fast_normal", "fast_fault", "inertia_uncertainty_fast",
             "unknown_direction", "polarity_reversal"]


def with_torque_limits(s, limits=None):
    """Scenario ``s`` with every actuator saturating at ``limits`` [N m] (default the PUMA
    560's, :data:`ppc_controller_node.base.PUMA560_TORQUE_LIMITS_NM`): a ``saturation`` stage
    on each joint (``fault_injector_node/faults.py``), the arm's limit for every law alike."""
    limits = limits or PUMA560_TORQUE_LIMITS_NM
    section = _stage_section(STAGES, "saturation")
    joints = {f"joint_{j}": dataclasses.replace(
        getattr(s.faults, f"joint_{j}"), saturation=section(limit_Nm=float(limits[j - 1])))
        for j in (1, 2, 3)}
    return dataclasses.replace(s, faults=dataclasses.replace(s.faults, **joints))


def task_scenario(task: dict):
    """The scenario of ``task`` (see :func:`run_task`), its overrides applied."""
    s = load_scenario(SCENARIO_DIR / f"{task['scenario']}.yaml")
    if "trajectory" in task:
        s = dataclasses.replace(s, trajectory=task["trajectory"])
    if "inertia_scale" in task:              # the inertial draw's scale (x published tolerance)
        s = dataclasses.replace(s, inertia_uncertainty=dataclasses.replace(
            s.inertia_uncertainty, scale=float(task["inertia_scale"])))
    if "seed" in task:                       # Monte Carlo: another draw of the inertial constants
        s = dataclasses.replace(s, inertia_uncertainty=dataclasses.replace(
            s.inertia_uncertainty, seed=int(task["seed"])))
    if "rate_hz" in task:
        s = dataclasses.replace(s, control_rate_hz=float(task["rate_hz"]))
    if "initial_offset" in task:             # q(0) moved off the scenario's [rad]
        s = dataclasses.replace(s, initial=dataclasses.replace(s.initial, position=tuple(
            float(a + b) for a, b in zip(s.initial.position, task["initial_offset"]))))
    if "gains" in task:                      # overrides of the task's controller's gains
        c = task["controller"]
        s = dataclasses.replace(s, gains={**s.gains, c: {**s.gains.get(c, {}), **task["gains"]}})
    if "faults" in task:                     # a scenario file's faults section, replacing its
        s = dataclasses.replace(s, faults=schema.from_dict(FaultSection, task["faults"], "faults"))
    if "sensors" in task:                    # sensor faults: a scenario file's sensor_faults
        sensors = {**task["sensors"], **({"seed": task["sensor_seed"]} if "sensor_seed" in task
                                         else {})}
        s = dataclasses.replace(s, sensor_faults=schema.from_dict(
            SensorFaultSection, sensors, "sensor_faults"))
    if "b2" in task:                         # severity: joint 2's effectiveness loss
        j2 = s.faults.joint_2
        s = dataclasses.replace(s, faults=dataclasses.replace(s.faults, joint_2=dataclasses.replace(
            j2, effectiveness=dataclasses.replace(j2.effectiveness, b=float(task["b2"])))))
    if task.get("torque_limited"):           # every actuator saturates at the PUMA 560 limits
        s = with_torque_limits(s)
    return s


#: the scores of a task's run (None, with ``run_error`` its one line, when the run failed)
METRICS = ("rms_rad", "max_error_norm_after_settling_rad", "ppb_satisfied", "diverged_at_s",
           "max_abs_effort_Nm", "first_entry_s", "total_variation_Nm")


def run_task(task: dict) -> dict:
    """One closed-loop run described by ``task``: ``scenario`` and ``controller``,
    ``duration_s``, and optional overrides (:func:`task_scenario`): ``trajectory``,
    ``inertia_scale``, ``seed``, ``rate_hz``, ``initial_offset``, ``gains``, ``faults``,
    ``sensors`` (+ ``sensor_seed``), ``b2``, ``torque_limited``; ``keep_every`` scores the run
    on every k-th sample only (a fast rate's run on a slower rate's grid). A run that fails (a
    plug-in law's error, a fault model's) is the task with ``run_error`` (its one line) and
    :data:`METRICS` None."""
    if task.get("rate_search"):
        return rate_search_task(task)
    if task.get("edge_search"):
        return edge_search_task(task)
    s = task_scenario(task)
    # refuses b2 outside [0, 1) like a scenario file
    r = resolve(s, controllers=[task["controller"]], duration_s=task["duration_s"],
                allow_large=True)
    c = task["controller"]
    if task.get("solver") == "continuous":
        return _continuous_task(task, r)
    if "substeps" in task:                   # the plant's RK4 steps per control period
        r = dataclasses.replace(r, plant=dataclasses.replace(r.plant,
                                                             substeps=int(task["substeps"])))
    try:
        res = simulate(make_law(c, r.gains[c], r.trajectory), r.plant, r.initial.q,
                       r.initial.qd, r.control_rate_hz, r.duration_s, r.faults,
                       r.max_speed_rad_s, sensors=r.sensors,
                       keep_every=int(task.get("keep_every", 1)))
    except (LawError, ValueError) as err:    # a law that failed, a fault model that did
        return {**task, "run_error": str(err), "samples_run": 0, **dict.fromkeys(METRICS)}
    ts, gamma1 = r.bound.settling_time_s, r.bound.gamma1      # the scenario's yardstick
    x_d = res.q - res.e1
    n = len(res.t)
    t = res.t
    q, qd, u = res.q, res.qd, res.u
    if res.diverged_at_s is not None:       # the diverged state is the run's last sample
        t = np.append(t, res.diverged_at_s)
        q = np.vstack([q, res.final_state.q])
        qd = np.vstack([qd, res.final_state.qd])
        x_d = np.vstack([x_d, x_d[-1:]])
        u = np.vstack([u, u[-1:]])
    metrics = score_arrays(t, q, qd, x_d, u, ts, gamma1, r.max_speed_rad_s)
    extra = {}
    if c in PC_LAWS and n:
        xi = res.scalar("xi")
        extra |= {"xi_end": float(xi[-1]), "xi_max": float(np.max(xi)),
                 "nussbaum_sign_changes": int(res.scalar("nussbaum_sign_changes")[-1])}
    return {**task, "samples_run": n, **extra, **{k: metrics[k] for k in METRICS}}


def _continuous_task(task: dict, r) -> dict:
    """A task of the continuous-time baseline (``"solver": "continuous"``, ``rtol``): the PC
    law's closed loop integrated by the error-controlled solver
    (:func:`~scenarios.backends.continuous.simulate_continuous`), scored on the scenario's
    grid like a sampled run."""
    c = task["controller"]
    rtol = float(task["rtol"])
    try:
        res = simulate_continuous(make_law(c, r.gains[c], r.trajectory), r.plant, r.initial.q,
                                  r.initial.qd, r.control_rate_hz, r.duration_s, r.faults,
                                  r.max_speed_rad_s, rtol=rtol, atol=rtol * ATOL_PER_RTOL)
    except (LawError, ValueError) as err:
        return {**task, "run_error": str(err), "samples_run": 0, **dict.fromkeys(METRICS)}
    metrics = score_arrays(res.t, res.q, res.qd, res.x_d, res.u, r.bound.settling_time_s,
                           r.bound.gamma1, r.max_speed_rad_s)
    if res.diverged_at_s is not None:         # the solver's event, between grid points
        metrics |= {"diverged_at_s": res.diverged_at_s, "ppb_satisfied": False}
    return {**task, "samples_run": len(res.t), "method": res.method, "atol": res.atol,
            "evaluations": res.evaluations, "solver_wall_s": round(res.wall_s, 2),
            "solver_message": res.message,
            "xi_end": float(res.xi[-1]) if len(res.xi) else None,
            "xi_max": float(np.max(res.xi)) if len(res.xi) else None,
            **{k: metrics[k] for k in METRICS}}


#: the rate search's candidate control rates [Hz]: about 5 kHz x 2^(k/2), 55 Hz to 160 kHz,
#: each of a whole-nanosecond period (5 kHz itself exactly)
RATE_GRID = [1e9 / round(2e5 * 2.0 ** (-k / 2.0)) for k in range(-13, 11)]
#: the plant's integration rate in the rate search, at least [Hz] (substeps below it)
PLANT_RATE_HZ = 5000.0


def rate_search_task(task: dict) -> dict:
    """The lowest control rate of :data:`RATE_GRID` at which ``task``'s law keeps the bound
    (:func:`run_task` at each rate tried, the plant stepped at :data:`PLANT_RATE_HZ` or faster
    whatever the control rate): a bisection from 5 kHz, down where 5 kHz keeps it, up where
    it does not; it assumes that a law kept at one rate is kept at every faster one, and keeps
    every run it made (``trace``: rate, outcome), so a ragged region shows, and the scores
    (:data:`METRICS`) of the run at the rate found (``at_lowest_rate``)."""
    def outcome(i: int) -> bool:
        rate = RATE_GRID[i]
        r = run_task({**task, "rate_search": False, "rate_hz": rate,
                      "substeps": max(1, math.ceil(PLANT_RATE_HZ / rate - 1e-9))})
        trace.append({"rate_hz": rate, "ppb_satisfied": r["ppb_satisfied"],
                      "diverged_at_s": r["diverged_at_s"], "run_error": r.get("run_error")})
        scores[i] = {k: r[k] for k in METRICS}
        return bool(r["ppb_satisfied"]) and r["diverged_at_s"] is None

    trace: list[dict] = []
    scores: dict[int, dict] = {}
    i5 = RATE_GRID.index(5000.0)
    if outcome(i5):
        lo, hi = -1, i5
    elif outcome(len(RATE_GRID) - 1):
        lo, hi = i5, len(RATE_GRID) - 1
    else:
        lo, hi = len(RATE_GRID) - 1, None
    while hi is not None and hi - lo > 1:
        mid = (lo + hi) // 2
        if outcome(mid):
            hi = mid
        else:
            lo = mid
    return {**task, "rate_search": True,
            "lowest_rate_hz": None if hi is None else RATE_GRID[hi],
            "not_kept_below_hz": RATE_GRID[lo] if lo >= 0 else None,
            "kept_at_5khz": trace[0]["ppb_satisfied"] is True and trace[0]["diverged_at_s"]
            is None, "trace": sorted(trace, key=lambda x: x["rate_hz"]),
            "at_lowest_rate": None if hi is None else scores[hi]}


#: the resolution of the severity search [severity units]
EDGE_RESOLUTION = 1.0 / 16.0


def edge_search_task(task: dict) -> dict:
    """The envelope refined where a law's verdict changes: between severities ``low`` (the
    bound kept) and ``high`` (not kept) of ``studies.severity``, a bisection to
    :data:`EDGE_RESOLUTION` for the largest severity at which ``task``'s law keeps it, every
    run kept (``trace``: severity, outcome)."""
    lo, hi = float(task["low"]), float(task["high"])
    trace = []
    while hi - lo > EDGE_RESOLUTION:
        mid = 0.5 * (lo + hi)
        r = run_task({**task, "edge_search": False,
                      "faults": envelope_faults(mid, task["onset"], task["layout"])})
        ok = bool(r["ppb_satisfied"]) and r["diverged_at_s"] is None
        trace.append({"severity": mid, "ppb_satisfied": r["ppb_satisfied"],
                      "diverged_at_s": r["diverged_at_s"],
                      "max_error_norm_after_settling_rad": r["max_error_norm_after_settling_rad"]})
        lo, hi = (mid, hi) if ok else (lo, mid)
    return {**task, "edge_search": True, "kept_up_to": lo, "not_kept_from": hi,
            "trace": sorted(trace, key=lambda t: t["severity"])}


#: the continuous-time baseline's absolute tolerance per unit of its relative tolerance
ATOL_PER_RTOL = 1e-2


def run_tasks(tasks: list[dict], dask_address: str | None = None,
              workers: int | None = None) -> list[dict]:
    """Results of ``tasks`` in task order, on a local process pool (:func:`pool_map`) or a
    Dask cluster; a scheduler that cannot be reached is :class:`~scenarios.command.Refused`,
    naming it."""
    if dask_address:
        return _on_dask(tasks, dask_address)
    return pool_map(run_task, tasks, workers=workers)


def pool_map(fn, *iterables, workers: int | None = None) -> list:
    """``list(map(fn, *iterables))`` on a local pool of ``workers`` processes (default: the
    cores), started fresh (``spawn``: a fork of a process that runs threads, a Dask client's
    or a test runner's, can deadlock in the child on a lock one of them held). Stopped
    (Ctrl-C, any exception), the pool's workers are ended at once
    (``multiprocessing.Pool.terminate``) before the exception goes on. The workers start with
    the stop signals held and then ignore Ctrl-C (:func:`graph_common.process.spawning`,
    :func:`~graph_common.process.worker_started`): the terminal sends it to the whole process
    group, and this process stops the pool, so no worker prints a line or a traceback, even
    one that was still starting."""
    ctx = multiprocessing.get_context("spawn")
    pool = None
    try:
        with process.spawning():
            pool = ctx.Pool(workers or os.cpu_count() or 1, initializer=process.worker_started)
        return pool.starmap(fn, zip(*iterables))
    finally:
        if pool is not None:
            pool.terminate()


#: Seconds to reach a Dask scheduler before it is called unreachable.
DASK_CONNECT_S = 10.0


def _on_dask(tasks: list[dict], address: str) -> list[dict]:
    # distributed is imported here: a local sweep never loads it (seconds of start-up)
    from distributed import Client
    try:
        client = Client(address, timeout=DASK_CONNECT_S)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        raise Refused(f"--dask {address}: cannot reach the Dask scheduler there within "
                      f"{DASK_CONNECT_S:g} s ({type(err).__name__}: "
                      f"{' '.join(str(err).split())[:200]})") from None
    with client:
        return client.gather(client.map(run_task, tasks, pure=False))


def severity_tasks(b2s: list[float], controllers: list[str], duration_s: float) -> list[dict]:
    return [{"scenario": "fault", "controller": c, "b2": b, "duration_s": duration_s}
            for c in controllers for b in b2s]


#: the standard deviation of each joint's initial offset in the initial-state Monte Carlo [rad]
INITIAL_STD_RAD = 0.005


def initial_montecarlo_tasks(seeds: int, controllers: list[str], duration_s: float,
                             std_rad: float = INITIAL_STD_RAD) -> list[dict]:
    """Scenario 1 from q(0) = x_d(0) + an offset drawn N(0, std_rad²) on each joint, one draw
    per seed (numpy's default generator seeded with it), the same draws for every law."""
    draws = [np.random.default_rng(k).normal(0.0, std_rad, 3).tolist() for k in range(seeds)]
    return [{"scenario": "normal", "controller": c, "duration_s": duration_s,
             "initial_seed": k, "initial_offset": draws[k]}
            for c in controllers for k in range(seeds)]


def wilson_interval(kept: int, runs: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a fraction kept / runs (z = 1.96: 95 %)."""
    if runs == 0:
        return (0.0, 1.0)
    p, n = kept / runs, runs
    mid = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, mid - half), min(1.0, mid + half))


def montecarlo_tasks(seeds: int, controllers: list[str], duration_s: float) -> list[dict]:
    return [{"scenario": "inertia_uncertainty", "controller": c, "seed": k,
             "duration_s": duration_s} for c in controllers for k in range(seeds)]


#: the two laws the search compares: variant name -> (law, gain overrides)
SEARCH_VARIANTS = {"literal": ("ppc", {}), "limited": ("ppc_limited", {"sampled_gain_limit": 0.3})}
SEARCH_SCENARIOS = {"unknown_direction": 20.0, "polarity_reversal": 60.0}
#: the search's default rates [Hz]
SEARCH_RATES = (1000.0, 2000.0, 5000.0, 10000.0, 20000.0)
NUSSBAUMS = ["xi2_sin", "xi2_cos", "exp_cos"]


def search_tasks(rates: list[float], xi0s: list[float]) -> list[dict]:
    return [{"scenario": scen, "controller": law, "duration_s": dur, "rate_hz": rate,
             "variant": v, "gains": {**gains, "nussbaum": nus, "xi0": xi0}}
            for scen, dur in SEARCH_SCENARIOS.items() for v, (law, gains) in SEARCH_VARIANTS.items()
            for nus in NUSSBAUMS for rate in rates for xi0 in xi0s]


#: the scenarios of the long-horizon runs, and the laws run there: the paper's PC and
#: ppc_deadzone everywhere, ppc_limited where the direction is searched (the scenario's gains)
HORIZON_SCENARIOS = ["normal", "fault", "backlash", "inertia_uncertainty", "fault_severe",
                     "fast_normal", "fast_fault", "unknown_direction", "polarity_reversal"]
HORIZON_LAWS = ("ppc", "ppc_deadzone")
HORIZON_SEARCHING = ("unknown_direction", "polarity_reversal")


#: Counts per joint revolution of the PUMA 560's incremental encoders, an assumption (the
#: reference gives none): 1000 counts per motor revolution (a 250-line encoder read in
#: quadrature) through the gear ratios 62.61, 107.82, 53.71 of Corke's Robotics Toolbox model;
#: one count is 1.0e-4, 5.8e-5 and 1.2e-4 rad.
PUMA560_ENCODER_COUNTS = (62_611.0, 107_815.0, 53_706.0)


def _on_every_joint(stages) -> dict:
    """A scenario file's ``sensor_faults`` section: ``stages(j)`` on joint j = 1, 2, 3."""
    return {f"joint_{j}": stages(j) for j in (1, 2, 3)}


def _encoder(velocity: str, counts=None) -> dict:
    return _on_every_joint(lambda j: {"quantization": {
        "counts_per_rev": counts or PUMA560_ENCODER_COUNTS[j - 1], "velocity": velocity}})


#: name -> (what it models, the scenario file's sensor_faults section), in the table's order
SENSOR_CONDITIONS: dict[str, tuple[str, dict]] = {
    "exact": ("the exact state (the paper)", {}),
    "encoder": ("PUMA 560 encoders, velocity measured exactly", _encoder("sensor")),
    "encoder_diff": ("PUMA 560 encoders, velocity differenced", _encoder("difference")),
    "encoder20_diff": ("20-bit encoders (2^20 counts), velocity differenced",
                       _encoder("difference", float(2 ** 20))),
    "noise_low": ("noise σ_q 1e-5 rad, σ_q̇ 1e-3 rad/s",
                  _on_every_joint(lambda j: {"noise": {"q_std": 1e-5, "qd_std": 1e-3}})),
    "noise_high": ("noise σ_q 1e-4 rad, σ_q̇ 1e-2 rad/s",
                   _on_every_joint(lambda j: {"noise": {"q_std": 1e-4, "qd_std": 1e-2}})),
    "delay_1": ("delay 1 sample (0.2 ms)", _on_every_joint(lambda j: {"delay": {"samples": 1}})),
    "delay_5": ("delay 5 samples (1 ms)", _on_every_joint(lambda j: {"delay": {"samples": 5}})),
    "delay_25": ("delay 25 samples (5 ms)",
                 _on_every_joint(lambda j: {"delay": {"samples": 25}})),
    "dropout_5": ("5 % of samples dropped, last held",
                  _on_every_joint(lambda j: {"dropout": {"probability": 0.05}})),
}
#: the noise-seed Monte Carlo's condition: the encoders with the low noise on top
SENSOR_MONTECARLO = ("PUMA 560 encoders (velocity measured) and noise σ_q 1e-5 rad, σ_q̇ 1e-3 "
                     "rad/s", _on_every_joint(lambda j: {
                         "quantization": {"counts_per_rev": PUMA560_ENCODER_COUNTS[j - 1]},
                         "noise": {"q_std": 1e-5, "qd_std": 1e-3}}))


#: the cases ``scenarios/tune.py`` scores every law on: name -> (what it is, the task's
#: overrides); each run at the PUMA 560 torque limits
TUNING_CASES: dict[str, tuple[str, dict]] = {
    "normal": ("scenario 1", {"scenario": "normal"}),
    "fault": ("scenario 2", {"scenario": "fault"}),
    "noise": (f"scenario 1, {SENSOR_CONDITIONS['noise_low'][0]}",
              {"scenario": "normal", "sensors": SENSOR_CONDITIONS["noise_low"][1]}),
}


def sensor_tasks(controllers: list[str], duration_s: float) -> list[dict]:
    """Every condition x controller."""
    return [{"scenario": "normal", "controller": c, "duration_s": duration_s, "condition": name,
             "sensors": section}
            for name, (_, section) in SENSOR_CONDITIONS.items() for c in controllers]


def column(r: dict) -> str:
    """A sweep result's column: its controller."""
    return r["controller"]


def sensor_montecarlo_tasks(seeds: int, controllers: list[str], duration_s: float) -> list[dict]:
    return [{"scenario": "normal", "controller": c, "duration_s": duration_s,
             "condition": "montecarlo", "sensors": SENSOR_MONTECARLO[1], "sensor_seed": k}
            for c in controllers for k in range(seeds)]


def horizon_tasks(duration_s: float) -> list[dict]:
    return [{"scenario": scen, "controller": c, "duration_s": duration_s, "variant": c}
            for scen in HORIZON_SCENARIOS
            for c in HORIZON_LAWS + (("ppc_limited",) if scen in HORIZON_SEARCHING else ())]


def summarize_search(results: list[dict]) -> dict[str, dict[str, int]]:
    """scenario/variant -> runs that kept the bound, of how many."""
    out: dict[str, dict[str, int]] = {}
    for r in results:
        d = out.setdefault(f"{r['scenario']}/{r['variant']}", {"kept": 0, "runs": 0})
        d["runs"] += 1
        d["kept"] += bool(r["ppb_satisfied"])
    return out


def summarize_severity(results: list[dict]) -> dict[str, float | None]:
    """Largest b2 each controller survives with the bound kept, and all smaller ones too."""
    out = {}
    for c in dict.fromkeys(r["controller"] for r in results):
        ok = sorted((r["b2"], r["ppb_satisfied"]) for r in results if r["controller"] == c)
        best = None
        for b, good in ok:
            if not good:
                break
            best = b
        out[c] = best
    return out
