"""Robustness sweeps beyond the paper: fault severity, inertia Monte Carlo, the Nussbaum search,
the long horizon.

    python scenarios/sweep.py severity    [--b2 0,0.1,...,0.95] [--duration 60] [--dask ADDR]
    python scenarios/sweep.py montecarlo  [--seeds 50] [--duration 60] [--dask ADDR]
    python scenarios/sweep.py initial_montecarlo [--seeds 30] [--duration 60] [--dask ADDR]
    python scenarios/sweep.py search      [--rates 1000,...] [--xi0 0,1,...] [--dask ADDR]
    python scenarios/sweep.py horizon     [--duration 600] [--dask ADDR]
    python scenarios/sweep.py sensors     [--duration 60] [--dask ADDR]
    python scenarios/sweep.py sensor_montecarlo [--seeds 30] [--duration 60] [--dask ADDR]
    python scenarios/sweep.py limit | offset_rate | continuous | rate | envelope | torque | inertia
    python scenarios/sweep.py edge        (after envelope: the envelope refined where it changes)
    python scenarios/sweep.py tuned | tuned_envelope [--tuning report/tuning/tuned.json]

``severity`` runs scenario 2 with joint 2's effectiveness loss b2 swept, for each controller, and
reports the largest b2 each survives with the bound kept. ``montecarlo`` runs scenario 5 over
many inertia-uncertainty seeds and reports the distribution of E and of bound satisfaction;
``initial_montecarlo`` runs scenario 1 from seeded random initial offsets (the same for every
law).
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
x rate, the variable-step continuous-time baseline, the rate each law needs, the
fault-tolerance envelope, Table 2 under the torque limits, the inertial draw's
effect, and Table 2 and the envelope with the gains of ``scenarios/tune.py``). Each
task is one closed-loop run on the in-process cores (no recording; ``continuous``: by the
error-controlled solver of ``scenarios/backends/continuous.py``); the same task function runs
on a local process pool (default) or, with ``--dask ADDRESS``, on a Dask distributed cluster.
Results (JSON) and a plot go to ``--out`` (default ``report/sweeps``).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from scenarios import command

command.start()                                 # before the imports that start numpy and numba
import numpy as np

from graph_common import compiling
from scenarios import preflight
from scenarios.analysis import studies
from scenarios.command import Parser, Refused, number, numbers, whole
from scenarios.config import SCENARIO_DIR, ends_before_ts, folder_problem, load_scenario
from scenarios.jobs import controller_list
from scenarios.analysis.tasks import (NUSSBAUMS, RATE_GRID, SCENARIOS, SEARCH_RATES, SEARCH_SCENARIOS,
                                      SEARCH_VARIANTS, SENSOR_CONDITIONS, SENSOR_MONTECARLO, column,
                                      horizon_tasks, initial_montecarlo_tasks, montecarlo_tasks,
                                      run_tasks, search_tasks,
                                      sensor_montecarlo_tasks, sensor_tasks, severity_tasks,
                                      summarize_search, summarize_severity)
from ppc_controller_node.laws import label as law_label

#: the sweeps' default controllers: the report's laws
CONTROLLERS = studies.LAWS
STUDIES = studies.STUDIES


def _plot(kind: str, results: list[dict], out: Path) -> Path:
    # matplotlib loads only when a figure is drawn
    from scenarios.analysis.plots import plt, save

    if kind == "search":
        return _plot_search(results, out)
    if kind == "limit":
        return studies.plot_limit(results, out)
    if kind == "offset_rate":
        return studies.plot_offset_rate(results, out)
    if kind in ("envelope", "tuned_envelope"):
        return studies.plot_envelope(results, out, prefix=kind)[0].parent / f"{kind}_*.png"
    if kind in ("torque", "inertia", "tuned", "continuous", "rate", "edge"):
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
            e = np.array([max(r["rms_rad"]) for r in results if r["controller"] == c
                          and r["rms_rad"][0] is not None and r["diverged_at_s"] is None])
            if not e.size:                  # every run of the law diverged: no spread to show
                continue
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
    # matplotlib loads only when a figure is drawn
    from scenarios.analysis.plots import plt, save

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
    # matplotlib loads only when a figure is drawn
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


def _scenario_list(text: str) -> list[str]:
    """An argparse type: comma-separated names of scenarios in ``scenarios/``."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    missing = [n for n in names if not (SCENARIO_DIR / f"{n}.yaml").is_file()]
    if not names or missing:
        raise argparse.ArgumentTypeError(
            f"no scenario named {', '.join(missing) or repr(text)} in {SCENARIO_DIR}")
    return names


def _arguments(argv: list[str] | None) -> argparse.Namespace:
    ap = Parser(prog="sweep.py", description=command.summary(__doc__))
    ap.add_argument("kind", choices=["severity", "montecarlo", "initial_montecarlo", "search",
                                     "horizon", "sensors", "sensor_montecarlo", *STUDIES])
    ap.add_argument("--controllers", type=controller_list,
                    help=f"default: {','.join(CONTROLLERS)}")
    ap.add_argument("--b2", type=numbers(0.0, 1.0, "effectiveness losses in [0, 1)"),
                    default=[0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95])
    ap.add_argument("--seeds", type=whole(1, 100_000, "a whole number"),
                    help="Monte Carlo seeds (default 50; sensor_montecarlo: 30)")
    ap.add_argument("--rates", type=numbers(1.0, 1e9, "rates [Hz]"),
                    help="search: rates [Hz] (default "
                    f"{','.join(f'{x:g}' for x in SEARCH_RATES)}); limit: each a multiple of the "
                    "first, on whose grid it is scored (default "
                    f"{','.join(f'{x:g}' for x in studies.LIMIT_RATES)})")
    ap.add_argument("--xi0", type=numbers(-1e6, 1e6, "xi(0) values"),
                    default=[0, 1, 2, 3, 3.5, 4, 5, 6], help="search: xi(0) values")
    ap.add_argument("--duration", type=number(0.0, 1e7, "a horizon [s]", low_open=True),
                    help="horizon [s] (default 60; horizon: 600; search: per scenario; "
                         "offset_rate: 10)")
    ap.add_argument("--scenarios", type=_scenario_list,
                    help="limit, torque, tuned: comma-separated scenarios")
    ap.add_argument("--tuning", type=Path, default=Path("report/tuning/tuned.json"),
                    help="tuned, tuned_envelope: the gains scenarios/tune.py wrote")
    ap.add_argument("--dask", metavar="ADDRESS", help="scheduler address of a Dask cluster")
    ap.add_argument("--workers", type=whole(1, 1024, "a whole number"),
                    help="local pool size (default: cores)")
    ap.add_argument("--out", type=Path, default=Path("report/sweeps"))
    ap.add_argument("--replot", action="store_true", help="redraw the plot from OUT/KIND.json")
    return ap.parse_args(argv)


def _tasks(args: argparse.Namespace) -> list[dict]:
    """The tasks of the sweep ``args.kind`` asks for; Refused naming an argument at fault."""
    ctrls = args.controllers or list(CONTROLLERS)
    scens = args.scenarios
    if args.kind == "limit":
        try:
            return studies.limit_tasks(args.duration or 60.0, args.rates, scens,
                                       [c for c in ctrls if c in studies.LIMIT_LAWS])
        except ValueError as err:
            raise Refused(err) from None
    if args.kind == "offset_rate":
        return studies.offset_rate_tasks(args.duration or 10.0, args.controllers)
    if args.kind == "continuous":
        return studies.continuous_tasks(args.duration or 60.0)
    if args.kind == "edge":
        path = args.out / "envelope.json"
        try:
            return studies.edge_tasks(json.loads(path.read_text()))
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise Refused(f"edge: {path} is not the results of an envelope sweep "
                          f"({type(err).__name__}: {err}); run the envelope first") from None
    if args.kind == "rate":
        return studies.rate_tasks(args.duration or 60.0, scens or SCENARIOS, ctrls)
    if args.kind == "envelope":
        return studies.envelope_tasks(args.duration or 60.0, ctrls)
    if args.kind == "torque":
        return studies.torque_tasks(args.duration or 60.0, scens or SCENARIOS, ctrls)
    if args.kind == "inertia":
        return studies.inertia_tasks(args.duration or 60.0, ctrls)
    if args.kind in ("tuned", "tuned_envelope"):
        try:
            tuned = json.loads(args.tuning.read_text())["gains"]
        except (ValueError, KeyError, TypeError) as err:
            raise Refused(f"--tuning {args.tuning}: not the gains scenarios/tune.py writes "
                          f"({type(err).__name__}: {err})") from None
        if args.kind == "tuned":
            return studies.tuned_tasks(args.duration or 60.0, scens or SCENARIOS, tuned, ctrls)
        return studies.envelope_tasks(args.duration or 60.0, ctrls, tuned)
    if args.kind == "severity":
        if max(args.b2) >= 1.0:
            raise Refused(f"--b2: an effectiveness loss must be below 1, got {max(args.b2):g}")
        return severity_tasks(args.b2, ctrls, args.duration or 60.0)
    if args.kind == "initial_montecarlo":
        return initial_montecarlo_tasks(args.seeds or 30, ctrls, args.duration or 60.0)
    if args.kind == "montecarlo":
        return montecarlo_tasks(args.seeds or 50, ctrls, args.duration or 60.0)
    if args.kind == "sensors":
        return sensor_tasks(ctrls, args.duration or 60.0)
    if args.kind == "sensor_montecarlo":
        return sensor_montecarlo_tasks(args.seeds or 30, ctrls, args.duration or 60.0)
    if args.kind == "search":
        return search_tasks(args.rates or list(SEARCH_RATES), args.xi0)
    return horizon_tasks(args.duration or 600.0)


@command.boundary
def main(argv: list[str] | None = None) -> int:
    args = _arguments(argv)
    preflight.require()
    if args.replot:
        path = args.out / f"{args.kind}.json"
        try:
            ok = [r for r in json.loads(path.read_text())["results"] if "run_error" not in r]
        except (ValueError, KeyError, TypeError) as err:
            raise Refused(f"{path}: not the results of a {args.kind} sweep "
                          f"({type(err).__name__}: {err})") from None
        print(f"plot: {_plot(args.kind, ok, args.out)}")
        return 0
    problem = folder_problem(args.out)
    if problem:                                   # before hours of runs, not after them
        raise Refused(f"--out {args.out}: {problem}")
    compiling.prepare_cache()
    ctrls = args.controllers or list(CONTROLLERS)
    tasks = _tasks(args)
    swept = dict.fromkeys(t["scenario"] for t in tasks
                          if "scenario" in t and t.get("duration_s") == args.duration)
    problem = ends_before_ts(args.duration, {
        n: load_scenario(SCENARIO_DIR / f"{n}.yaml").bound for n in swept})
    if problem:                                   # runs that would never reach Ts
        raise Refused(problem)
    t0 = time.monotonic()
    every = run_tasks(tasks, args.dask, args.workers)
    failed = [r for r in every if "run_error" in r]
    results = [r for r in every if "run_error" not in r]       # what the summaries are over
    args.out.mkdir(parents=True, exist_ok=True)
    doc = {"kind": args.kind, "tasks": len(tasks), "wall_s": round(time.monotonic() - t0, 1),
           "workers": args.workers or os.cpu_count(), "results": every,
           "run_errors": len(failed)}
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
    elif args.kind == "rate":
        doc["lowest_rate_hz"] = studies.summarize_rates(results)
        doc["rate_grid_hz"] = RATE_GRID
    elif args.kind == "continuous":
        doc["cells"] = studies.summarize_continuous(results)
        doc["rtols"] = studies.CONTINUOUS_RTOLS
        doc["not_continuous"] = list(studies.NOT_CONTINUOUS)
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
    if failed:                                    # the others are written, the sweep failed
        first = failed[0]
        raise command.Failed(f"{len(failed)} of {len(tasks)} runs failed, the first "
                             f"({first['controller']} in {first['scenario']}): "
                             f"{first['run_error']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
