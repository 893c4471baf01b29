"""Robustness sweeps beyond the paper: fault severity, inertia Monte Carlo, the Nussbaum search,
the long horizon.

    python scenarios/sweep.py severity    [--b2 0,0.1,...,0.95] [--duration 60] [--dask ADDR]
    python scenarios/sweep.py montecarlo  [--seeds 50] [--duration 60] [--dask ADDR]
    python scenarios/sweep.py search      [--rates 1000,...] [--xi0 0,1,...] [--dask ADDR]
    python scenarios/sweep.py horizon     [--duration 600] [--dask ADDR]
    python scenarios/sweep.py sensors     [--duration 60] [--dask ADDR]
    python scenarios/sweep.py sensor_montecarlo [--seeds 30] [--duration 60] [--dask ADDR]
    python scenarios/sweep.py limit | offset_rate | envelope | torque | inertia
    python scenarios/sweep.py tuned | tuned_envelope [--tuning report/tuning/tuned.json]

``severity`` runs scenario 2 with joint 2's effectiveness loss b2 swept, for each controller, and
reports the largest b2 each survives with the bound kept. ``montecarlo`` runs scenario 5 over
many inertia-uncertainty seeds and reports the distribution of E and of bound satisfaction.
``search`` runs the PC with the control direction unknown to it (``unknown_direction``, and
``polarity_reversal``: every actuator reversed at 30 s) over control rate x Nussbaum function x
xi(0), the paper's law and ``ppc_limited``, and reports where each keeps the bound.
``horizon`` runs the paper's PC and ``ppc_deadzone`` (and ``ppc_limited`` where the direction
is searched) in every scenario for ``--duration`` (10 min), and reports when and how each
fails. ``sensors`` runs scenario 1 with each sensor condition of :data:`SENSOR_CONDITIONS`
(encoder quantization at the PUMA 560's resolution, with the velocity measured or differenced,
noise, delay, dropouts) on all three joints, for each controller, and reports the bound, E and
the torque's variation rate (chattering); ``sensor_montecarlo`` repeats one noisy condition over
many seeds of the sensor noise. ``limit`` ... ``tuned_envelope`` are the studies of where each
law really holds (:mod:`scenarios.analysis.studies`: the continuous-time limit, initial offset
x rate, the fault-tolerance envelope, Table 2 under the torque limits, the inertial draw's
effect, and Table 2 and the envelope with the gains of ``scenarios/tune.py``). Each
task is one closed-loop run on the in-process cores (no recording); the same task function runs
on a local process pool (default) or, with ``--dask ADDRESS``, on a Dask distributed cluster.
Results (JSON) and a plot go to ``--out`` (default ``report/sweeps``).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from puma_sim_node.process import exit_unless_libraries_start
from scenarios.analysis import studies

#: the sweeps' default controllers: the report's laws
CONTROLLERS = studies.LAWS
#: the kinds of :mod:`scenarios.analysis.studies` (where each law really holds)
STUDIES = ["limit", "offset_rate", "envelope", "torque", "inertia", "tuned", "tuned_envelope"]


def with_torque_limits(s, limits=None):
    """Scenario ``s`` with every actuator saturating at ``limits`` [N m] (default the PUMA
    560's, :data:`ppc_controller_node.base.PUMA560_TORQUE_LIMITS_NM`): a ``saturation`` stage
    on each joint (``fault_injector_node/faults.py``), the arm's limit for every law alike."""
    import dataclasses

    from ppc_controller_node.base import PUMA560_TORQUE_LIMITS_NM
    from scenarios.config import _stage_section
    from fault_injector_node.faults import STAGES
    limits = limits or PUMA560_TORQUE_LIMITS_NM
    section = _stage_section(STAGES, "saturation")
    joints = {f"joint_{j}": dataclasses.replace(
        getattr(s.faults, f"joint_{j}"), saturation=section(limit_Nm=float(limits[j - 1])))
        for j in (1, 2, 3)}
    return dataclasses.replace(s, faults=dataclasses.replace(s.faults, **joints))


def task_scenario(task: dict):
    """The scenario of ``task`` (see :func:`run_task`), its overrides applied."""
    import dataclasses

    from puma_sim_node import schema
    from scenarios.config import (SCENARIO_DIR, FaultSection, SensorFaultSection,
                                  load_scenario)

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


def run_task(task: dict) -> dict:
    """One closed-loop run described by ``task``: ``scenario`` and ``controller``,
    ``duration_s``, and optional overrides (:func:`task_scenario`): ``trajectory``,
    ``inertia_scale``, ``seed``, ``rate_hz``, ``initial_offset``, ``gains``, ``faults``,
    ``sensors`` (+ ``sensor_seed``), ``b2``, ``torque_limited``; ``keep_every`` scores the run
    on every k-th sample only (a fast rate's run on a slower rate's grid)."""
    import numpy as np

    from ppc_controller_node.laws import PC_LAWS, make_law
    from scenarios.config import resolve
    from scenarios.backends.inprocess import simulate
    from scenarios.analysis.scoring import score_arrays

    s = task_scenario(task)
    # refuses b2 outside [0, 1) like a scenario file
    r = resolve(s, controllers=[task["controller"]], duration_s=task["duration_s"],
                allow_large=True)
    c = task["controller"]
    res = simulate(make_law(c, r.gains[c], r.trajectory), r.plant, r.initial.q, r.initial.qd,
                   r.control_rate_hz, r.duration_s, r.faults, r.max_speed_rad_s,
                   sensors=r.sensors, keep_every=int(task.get("keep_every", 1)))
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
    return {**task, "samples_run": n, **extra, **{k: metrics[k] for k in (
        "rms_rad", "max_error_norm_after_settling_rad", "ppb_satisfied", "diverged_at_s",
        "max_abs_effort_Nm", "first_entry_s", "total_variation_Nm")}}


def run_tasks(tasks: list[dict], dask_address: str | None = None,
              workers: int | None = None) -> list[dict]:
    """Results of ``tasks`` in task order, on a local process pool or a Dask cluster."""
    if dask_address:
        from distributed import Client
        with Client(dask_address) as client:
            return client.gather(client.map(run_task, tasks, pure=False))
    with ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
        return list(pool.map(run_task, tasks))


def severity_tasks(b2s: list[float], controllers: list[str], duration_s: float) -> list[dict]:
    return [{"scenario": "fault", "controller": c, "b2": b, "duration_s": duration_s}
            for c in controllers for b in b2s]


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


def _plot(kind: str, results: list[dict], out: Path) -> Path:
    from scenarios.analysis.plots import plt, save
    import numpy as np

    from ppc_controller_node.laws import label as law_label
    if kind == "search":
        return _plot_search(results, out)
    if kind == "limit":
        return studies.plot_limit(results, out)
    if kind == "offset_rate":
        return studies.plot_offset_rate(results, out)
    if kind in ("envelope", "tuned_envelope"):
        return studies.plot_envelope(results, out, prefix=kind)[0].parent / f"{kind}_*.png"
    if kind in ("torque", "inertia", "tuned"):
        return out / f"{kind}.json"                 # tables in the report, no figure
    if kind == "sensors":
        return _plot_sensors(results, out)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ctrls = list(dict.fromkeys(r["controller"] for r in results))
    if kind == "horizon":
        scen = list(dict.fromkeys(r["scenario"] for r in results))
        laws = list(dict.fromkeys(r["controller"] for r in results))
        width = 0.8 / len(laws)
        for i, c in enumerate(laws):
            rs = {r["scenario"]: r for r in results if r["controller"] == c}
            idx = [k for k, sc in enumerate(scen) if sc in rs]
            y = [rs[scen[k]]["diverged_at_s"] or rs[scen[k]]["duration_s"] for k in idx]
            ax.barh(np.array(idx) + width * i, y, height=width, label=law_label(c))
        ax.set_yticks(np.arange(len(scen)) + 0.4 - width / 2, scen, fontsize=8)
        ax.set_xlabel("time survived [s] (full bar: the whole horizon)")
        ax.legend(fontsize=8)
    elif kind == "severity":
        for c in ctrls:
            rs = sorted((r for r in results if r["controller"] == c), key=lambda r: r["b2"])
            y = [r["max_error_norm_after_settling_rad"] if r["diverged_at_s"] is None else np.nan
                 for r in rs]
            ax.semilogy([r["b2"] for r in rs], y, "o-", label=law_label(c))
        ax.axhline(0.1, color="red", ls="--", lw=1, label="γ1")
        ax.set_xlabel("effectiveness loss b2 on joint 2")
        ax.set_ylabel("max ‖e1‖ after Ts [rad] (gaps: diverged)")
    else:
        # E differs from seed to seed by parts in 1e5..1e3 at the published tolerances: show the
        # spread relative to each controller's median, with the median in the tick label
        data, labels = [], []
        for c in ctrls:
            e = np.array([max(r["rms_rad"]) for r in results
                          if r["controller"] == c and r["rms_rad"][0] is not None])
            med = float(np.median(e))
            data.append((e - med) / med)
            labels.append(f"{law_label(c)}\nmedian {med:.3g}")
        ax.boxplot(data, tick_labels=labels)
        ax.set_ylabel("(max_i E_i − median) / median over the seeds")
    ax.grid(alpha=0.3)
    if kind == "severity":
        ax.legend(fontsize=8)
        ax.set_title(f"{kind} sweep ({len(results)} runs, {results[0]['duration_s']:g} s each)")
    if kind != "severity":
        ax.set_title(f"{kind} sweep ({len(results)} runs, {results[0]['duration_s']:g} s each)")
    return save(fig, out / f"{kind}.png")


def _plot_sensors(results: list[dict], out: Path) -> Path:
    """Per condition and controller: max ‖e1‖ after Ts (x: diverged) and the torque's
    variation rate, both on log scales."""
    from scenarios.analysis.plots import plt, save
    import numpy as np

    from ppc_controller_node.laws import label as law_label
    conds = list(dict.fromkeys(r["condition"] for r in results))
    ctrls = list(dict.fromkeys(column(r) for r in results))
    by = {(r["condition"], column(r)): r for r in results}
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    width = 0.8 / len(ctrls)
    for i, c in enumerate(ctrls):
        x = np.arange(len(conds)) + (i - (len(ctrls) - 1) / 2) * width
        runs = [by[(k, c)] for k in conds]
        err = [np.nan if r["diverged_at_s"] is not None or
               r["max_error_norm_after_settling_rad"] is None
               else r["max_error_norm_after_settling_rad"] for r in runs]
        tv = [sum(r["total_variation_Nm"]) / r["duration_s"] if r["diverged_at_s"] is None
              else np.nan for r in runs]
        name = law_label(c.split(":")[0]) + (f" ({c.split(':')[1]})" if ":" in c else "")
        bars = axes[0].bar(x, err, width, label=name)
        lost = [xx for xx, r in zip(x, runs) if r["diverged_at_s"] is not None]
        axes[0].plot(lost, [1e-6] * len(lost), "x", color=bars.patches[0].get_facecolor(), ms=8)
        axes[1].bar(x, tv, width)
    axes[0].axhline(0.1, color="red", ls="--", lw=1, label="γ1")
    axes[0].set_yscale("log")
    axes[0].set_ylabel("max ‖e1‖ after Ts [rad]\n(x at the bottom: diverged)")
    axes[0].legend(fontsize=7, ncol=4)
    axes[1].set_yscale("log")
    axes[1].set_ylabel("torque variation Σ_i Σ_k |Δu_i| / T [N m/s]")
    axes[1].set_xticks(np.arange(len(conds)), conds, rotation=30, ha="right", fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(f"Sensor faults in scenario 1 ({len(results)} runs, "
                 f"{results[0]['duration_s']:g} s each)", fontsize=10)
    return save(fig, out / "sensors.png")


def _plot_search(results: list[dict], out: Path) -> Path:
    """One panel per scenario x variant x N: control rate against xi(0), a mark per run."""
    from scenarios.analysis.plots import plt, save

    rows = [(sc, v) for sc in SEARCH_SCENARIOS for v in SEARCH_VARIANTS]
    fig, axes = plt.subplots(len(rows), len(NUSSBAUMS), figsize=(11, 2.3 * len(rows)),
                             sharex=True, sharey=True, squeeze=False)
    for i, (sc, v) in enumerate(rows):
        for j, nus in enumerate(NUSSBAUMS):
            ax = axes[i][j]
            rs = [r for r in results if r["scenario"] == sc and r["variant"] == v
                  and r["gains"]["nussbaum"] == nus]
            for ok, mark, color in ((True, "o", "tab:green"), (False, "x", "tab:red")):
                pts = [(r["gains"]["xi0"], r["rate_hz"]) for r in rs if bool(r["ppb_satisfied"]) == ok]
                if pts:
                    ax.scatter(*zip(*pts), marker=mark, color=color, s=22,
                               label="bound kept after Ts" if ok else "lost / diverged")
            ax.set_yscale("log")
            ax.set_title(f"{sc} · {v} · N={nus}", fontsize=8)
            if j == 0:
                ax.set_ylabel("rate [Hz]")
            if i == len(rows) - 1:
                ax.set_xlabel("xi(0)")
    axes[0][0].legend(fontsize=7)
    limit = SEARCH_VARIANTS["limited"][1]["sampled_gain_limit"]
    fig.suptitle(f"PC with the control direction unknown: literal law vs sampled gain limit "
                 f"L = {limit} ({len(results)} runs)", fontsize=10)
    return save(fig, out / "search.png")


def _kept_fraction(results: list[dict], controllers: list[str]) -> dict[str, float]:
    """controller -> the fraction of its runs that kept the bound after Ts."""
    return {c: sum(bool(r["ppb_satisfied"]) for r in results if r["controller"] == c)
            / max(1, sum(1 for r in results if r["controller"] == c)) for c in controllers}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    ap.add_argument("kind", choices=["severity", "montecarlo", "search", "horizon", "sensors",
                                     "sensor_montecarlo", *STUDIES])
    ap.add_argument("--controllers",
                    help=f"default: {','.join(CONTROLLERS)}")
    ap.add_argument("--b2", default="0,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,0.95")
    ap.add_argument("--seeds", type=int, help="Monte Carlo seeds (default 50; sensor_montecarlo: 30)")
    ap.add_argument("--rates", help="search: rates [Hz] (default "
                    f"{','.join(f'{x:g}' for x in SEARCH_RATES)}); limit: each a multiple of the "
                    "first, on whose grid it is scored (default "
                    f"{','.join(f'{x:g}' for x in studies.LIMIT_RATES)})")
    ap.add_argument("--xi0", default="0,1,2,3,3.5,4,5,6", help="search: xi(0) values")
    ap.add_argument("--duration", type=float,
                    help="horizon [s] (default 60; horizon: 600; search: per scenario; "
                         "offset_rate: 10)")
    ap.add_argument("--scenarios", help="limit, torque, tuned: comma-separated scenarios")
    ap.add_argument("--tuning", type=Path, default=Path("report/tuning/tuned.json"),
                    help="tuned, tuned_envelope: the gains scenarios/tune.py wrote")
    ap.add_argument("--dask", metavar="ADDRESS", help="scheduler address of a Dask cluster")
    ap.add_argument("--workers", type=int, help="local pool size (default: cores)")
    ap.add_argument("--out", type=Path, default=Path("report/sweeps"))
    ap.add_argument("--replot", action="store_true", help="redraw the plot from OUT/KIND.json")
    args = ap.parse_args(argv)
    exit_unless_libraries_start()
    from puma_sim_node import compiling
    compiling.prepare_cache()
    if args.replot:
        doc = json.loads((args.out / f"{args.kind}.json").read_text())
        print(f"plot: {_plot(args.kind, doc['results'], args.out)}")
        return 0
    ctrls = [c for c in (args.controllers or ",".join(CONTROLLERS)).split(",") if c]
    scens = args.scenarios.split(",") if args.scenarios else None
    if args.kind == "limit":
        try:
            try:
                rates = [float(x) for x in args.rates.split(",")] if args.rates else None
            except ValueError:
                raise ValueError(f"--rates: expected comma-separated numbers [Hz], got "
                                 f"{args.rates!r}") from None
            tasks = studies.limit_tasks(args.duration or 60.0, rates, scens,
                                        [c for c in ctrls if c in studies.LIMIT_LAWS])
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
    elif args.kind == "offset_rate":
        tasks = studies.offset_rate_tasks(args.duration or 10.0,
                                          args.controllers and ctrls or None)
    elif args.kind == "envelope":
        tasks = studies.envelope_tasks(args.duration or 60.0, ctrls)
    elif args.kind == "torque":
        from scenarios.paper import SCENARIOS
        tasks = studies.torque_tasks(args.duration or 60.0, scens or SCENARIOS, ctrls)
    elif args.kind == "inertia":
        tasks = studies.inertia_tasks(args.duration or 60.0, ctrls)
    elif args.kind in ("tuned", "tuned_envelope"):
        tuned = json.loads(args.tuning.read_text())["gains"]
        if args.kind == "tuned":
            from scenarios.paper import SCENARIOS
            tasks = studies.tuned_tasks(args.duration or 60.0, scens or SCENARIOS, tuned, ctrls)
        else:
            tasks = studies.envelope_tasks(args.duration or 60.0, ctrls, tuned)
    elif args.kind == "severity":
        tasks = severity_tasks([float(b) for b in args.b2.split(",")], ctrls, args.duration or 60.0)
    elif args.kind == "montecarlo":
        tasks = montecarlo_tasks(args.seeds or 50, ctrls, args.duration or 60.0)
    elif args.kind == "sensors":
        tasks = sensor_tasks(ctrls, args.duration or 60.0)
    elif args.kind == "sensor_montecarlo":
        tasks = sensor_montecarlo_tasks(args.seeds or 30, ctrls, args.duration or 60.0)
    elif args.kind == "search":
        tasks = search_tasks([float(x) for x in args.rates.split(",")] if args.rates
                             else list(SEARCH_RATES),
                             [float(x) for x in args.xi0.split(",")])
    else:
        tasks = horizon_tasks(args.duration or 600.0)
    t0 = time.monotonic()
    results = run_tasks(tasks, args.dask, args.workers)
    args.out.mkdir(parents=True, exist_ok=True)
    doc = {"kind": args.kind, "tasks": len(tasks), "wall_s": round(time.monotonic() - t0, 1),
           "workers": args.workers or os.cpu_count(), "results": results}
    if args.kind == "severity":
        doc["largest_b2_with_bound_kept"] = summarize_severity(results)
    elif args.kind == "search":
        doc["bound_kept"] = summarize_search(results)
    elif args.kind == "horizon":
        doc["bound_kept"] = {f"{r['scenario']}/{r['variant']}": bool(r["ppb_satisfied"])
                             for r in results}
    elif args.kind == "sensors":
        doc["conditions"] = {k: v[0] for k, v in SENSOR_CONDITIONS.items()}
        doc["bound_kept"] = {f"{r['condition']}/{column(r)}": bool(r["ppb_satisfied"])
                             for r in results}
    elif args.kind == "sensor_montecarlo":
        doc["condition"] = SENSOR_MONTECARLO[0]
        doc["bound_kept_fraction"] = _kept_fraction(results, ctrls)
    elif args.kind == "limit":
        doc["cells"] = studies.summarize_limit(results)
    elif args.kind in ("envelope", "tuned_envelope"):
        doc["levels"] = studies.LEVELS
        doc["onsets"] = studies.ONSETS
        doc["layouts"] = studies.LAYOUTS
        doc["outcomes"] = studies.summarize_envelope(results)
    elif args.kind == "inertia":
        doc["relative_change"] = studies.summarize_inertia(results)
        doc["scales"] = studies.INERTIA_SCALES
    elif args.kind in STUDIES:
        pass
    else:
        doc["bound_kept_fraction"] = _kept_fraction(results, ctrls)
    (args.out / f"{args.kind}.json").write_text(json.dumps(doc, indent=2))
    plot = _plot(args.kind, results, args.out)
    summary = {k: v for k, v in doc.items() if k not in ("results", "cells")}
    print(json.dumps(summary))
    print(f"results: {args.out / (args.kind + '.json')}, plot: {plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
