"""Sections of ``report.md`` beyond Table 2 (``scenarios/paper.py`` assembles them). Each reads
the summaries and the sweep results, judges its verdicts as data
(:mod:`scenarios.analysis.verdicts`) and renders its prose from a template
(``templates/sections/<name>.md.j2``) with the numbers that decide them: a :class:`Section`,
its text and the claims it states.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path

import numpy as np

from ppc_controller_node.laws import PC_LAWS
from ppc_controller_node.ppc import PpcDeadZoneGains, PpcGains, PpcLimitedGains
from ppc_controller_node.trajectory import by_name
from puma_sim_node.model import gravity, mass_matrix
from puma_sim_node.robot import TORQUE_LIMITS_NM
from scenarios.analysis import verdicts
from scenarios.analysis.claims import Claim, kept, render, runs_by_law
from scenarios.analysis.scoring import torque_ratio
from scenarios.analysis.studies import LAWS, PAPER_SCENARIOS, outcome_of
from scenarios.analysis.tasks import (EDGE_RESOLUTION, INITIAL_STD_RAD, TUNING_CASES, column,
                                      wilson_interval)
from scenarios.config import SCENARIO_DIR, load_scenario, resolve

#: the PUMA 560's torque limits as the report writes them
TORQUE_LIMITS = " / ".join(f"{x:g}" for x in TORQUE_LIMITS_NM)

#: the report's controllers: the paper's five, the PC's named variants, computed torque
ORDER = LAWS
#: the benchmarks (every law that is not the PC or one of its variants)
BENCHMARKS = ["pid", "smpid", "logblf", "tanblf", "ctc"]
#: the scenarios whose control direction is searched (ξ(0) = 0)
SEARCHING = ("unknown_direction", "polarity_reversal")


@dataclasses.dataclass(frozen=True)
class Section:
    """A section of the report: its markdown and the claims its verdicts are."""

    text: str = ""
    claims: dict[str, Claim] = dataclasses.field(default_factory=dict)


def _render(name: str, claims: dict[str, Claim] | None = None, **context) -> Section:
    """Section ``templates/sections/<name>.md.j2`` rendered with ``context`` and its claims."""
    claims = claims or {}
    text = render(f"sections/{name}.md.j2", claims=claims, **context)
    return Section(text.rstrip("\n") + "\n\n", claims)



def _load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def _ok(r: dict) -> bool:
    return r["diverged_at_s"] is None


@dataclasses.dataclass(frozen=True)
class Loads:
    """What the slow trajectory asks of the nominal arm (max over 0 … duration): the inertial
    torque ‖M(x_d) ẍ_d‖ and gravity ‖G(x_d)‖ [N m], λ_min(M(x_d)) [kg m²] (its minimum), and
    the PC's core function φ = |ẋ_d|² + |ẋ_d| + 2 (eqs. (7), (8) on the reference)."""

    inertial_Nm: float
    gravity_Nm: float
    lambda_min_M: float
    phi: float


@functools.lru_cache(maxsize=None)
def slow_trajectory_loads(duration_s: float = 60.0) -> Loads:
    traj = by_name("slow")
    inertial = grav = phi = 0.0
    lam = math.inf
    for t in np.linspace(0.0, duration_s, 601):
        x, v, a = (np.array(y) for y in traj(float(t)))
        m = mass_matrix(x)
        inertial = max(inertial, float(np.linalg.norm(m @ a)))
        grav = max(grav, float(np.linalg.norm(gravity(x))))
        lam = min(lam, float(np.linalg.eigvalsh(m)[0]))
        nv = float(np.linalg.norm(v))
        phi = max(phi, nv * nv + nv + 2.0)
    return Loads(inertial, grav, lam, phi)


@functools.lru_cache(maxsize=None)
def _gamma1(scenario: str) -> float:
    """γ1 [rad] of the bound the shipped scenario ``scenario`` judges every law by."""
    return resolve(load_scenario(SCENARIO_DIR / f"{scenario}.yaml"), allow_large=True,
                   output_dir="/tmp/unused").bound.gamma1


def margin(r: dict) -> float | None:
    """1 − max ‖e1‖ after Ts / γ1 of a sweep's run, γ1 its scenario's (< 0: lost; None: it
    diverged or never reached Ts)."""
    worst = r["max_error_norm_after_settling_rad"]
    if r["diverged_at_s"] is not None or worst is None:
        return None
    return 1.0 - worst / _gamma1(r["scenario"])


def _sweep(doc: dict) -> dict:
    """How a sweep's results were made, as its sections say it."""
    return {"tasks": doc["tasks"], "wall_s": doc.get("wall_s", "?"),
            "workers": doc.get("workers", "?")}


# --------------------------------------------------------------------------------- sections
def unknown_direction(summaries: dict, sweeps: Path) -> Section:
    """The PC with the sign of the control gain left to its Nussbaum search."""
    rows = []
    for name in SEARCHING:
        if name in summaries:
            runs = runs_by_law(summaries, name)
            rows.append({"name": name, "literal": runs["ppc"], "limited": runs["ppc_limited"],
                         "torque_ratio": torque_ratio(runs["ppc_limited"]) or 0.0,
                         "losing": [c for c in BENCHMARKS if not runs[c]["ppb_satisfied"]]})
    search = _load(sweeps / "search.json")
    rates = _load(sweeps / "rate.json")
    own = [r for r in (rates or {}).get("results", []) if r["scenario"] in SEARCHING
           and r["controller"] in PC_LAWS]
    context = {"rows": rows, "search": search, "limit_L": PpcLimitedGains().sampled_gain_limit,
               "lambda_min_M": slow_trajectory_loads().lambda_min_M, "own_rate": own}
    if not search:
        return _render("unknown_direction", **context)
    res = search["results"]
    rates = sorted({r["rate_hz"] for r in res})
    table = []
    for key in dict.fromkeys((r["scenario"], r["variant"], r["gains"]["nussbaum"]) for r in res):
        cells = []
        for rate in rates:
            rs = [r for r in res if (r["scenario"], r["variant"], r["gains"]["nussbaum"],
                                     r["rate_hz"]) == (*key, rate)]
            cells.append(f"{sum(bool(r['ppb_satisfied']) for r in rs)}/{len(rs)}")
        table.append((*key, cells))
    from_zero = {}
    for r in res:
        if r["variant"] == "limited" and r["gains"]["xi0"] == 0.0:
            rates_kept = from_zero.setdefault((r["scenario"], r["gains"]["nussbaum"]), [])
            if r["ppb_satisfied"]:
                rates_kept.append(r["rate_hz"])
    cont = _load(sweeps / "continuous.json")
    if cont:                        # the sign search from ξ(0) = 0 in continuous time
        labels = {x["case"]: x for x in verdicts.label_failures(
            cont, _load(sweeps / "limit.json"), _load(sweeps / "offset_rate.json"), search,
            _load(sweeps / "rate.json"))}
        case = next((c for c in cont["cells"] if c["study"] == "search"), None)
        context["continuous"] = case and {**case, "rtols": cont["rtols"],
                                          "label": labels.get(case["case"])}
    return _render("unknown_direction", verdicts.search_claims(search), **context,
                   rates=rates, xi0s=sorted({r["gains"]["xi0"] for r in res}), table=table,
                   from_zero={k: sorted(v) for k, v in from_zero.items()})


def long_horizon(summaries: dict, sweeps: Path, adaptive: dict) -> Section:
    """600 s runs: the paper's law's drift of xi, and ppc_deadzone's and ppc_limited's."""
    doc = _load(sweeps / "horizon.json")
    if not doc:
        return Section()
    kept_pc = {s: adaptive[s][0] for s in adaptive
               if s in summaries and _ok(runs_by_law(summaries, s)["ppc"])}
    judged = verdicts.horizon_claims(doc, kept_pc, PpcGains().kappa_hat0, SEARCHING)
    res = doc["results"]
    f2 = next((r for r in res if r["controller"] == "ppc" and r["scenario"] == "fault"), None)
    gains = PpcDeadZoneGains()
    return _render("long_horizon", judged, doc=doc, sweep=_sweep(doc), results=res, fault=f2,
                   horizon=res[0]["duration_s"], held_cost=gains.xi_dead_zone / gains.k1,
                   gains=gains, phi=slow_trajectory_loads().phi,
                   pc_runs=sum(r["controller"] == "ppc" for r in res),
                   pc_lost=sum(r["controller"] == "ppc" and not kept(r) for r in res))


def why_differ(sweeps: Path) -> Section:
    """Hypotheses for the paper's PC row in scenario 1, each with the prediction that tells it
    from the others, the experiment that tests it, and whether it held."""
    doc = _load(sweeps / "experiments.json")
    if not doc:
        return Section()
    d = doc["differ"]
    x = d["experiments"]
    tau = d["tau_s"] * 1e3
    judged = verdicts.differ_claims(d, _load(sweeps / "limit.json"))
    ours = x["ours: the paper's law, 5 kHz"]
    return _render(
        "why_differ", judged, d=d, experiments=x, tau_ms=tau,
        ours_range=(1 / max(ours["to_paper"]), 1 / min(ours["to_paper"])), ours=ours,
        ff=x["without the x_d feed-forward"], mis=x[f"q scored against x_d(t - {tau:.1f} ms)"],
        slow=x["at 1 kHz"], delay=x["one-sample measurement delay"])


def benchmarks(summaries: dict, sweeps: Path) -> Section:
    """SMPID against the PC per joint, the backlash claim, the instability claim, torques,
    settling and effort."""
    doc = _load(sweeps / "experiments.json")
    judged = verdicts.benchmark_claims(summaries, doc and doc["instability"])
    ratios = {}
    for s in PAPER_SCENARIOS:
        r = runs_by_law(summaries, s)
        ratios[s] = ([a / b if b else math.inf for a, b in zip(r["smpid"]["rms_rad"],
                                                              r["ppc"]["rms_rad"])]
                     if _ok(r["smpid"]) and _ok(r["ppc"]) else None)
    n, b = runs_by_law(summaries, "normal"), runs_by_law(summaries, "backlash")
    backlash = {c: [x / y if y else math.inf for x, y in zip(b[c]["rms_rad"], n[c]["rms_rad"])]
                for c in ORDER}
    scaled = None
    if doc:
        res = doc["instability"]["results"]
        scaled = {"scales": doc["instability"]["scales"],
                  "rows": {c: [r for r in res if r["controller"] == c] for c in ("pid", "smpid")},
                  "lost": sorted({r["scale"] for r in res if r["diverged_at_s"] is None
                                  and not r["ppb_satisfied"]})}
    sev = _load(sweeps / "severity.json")
    destabilised = [r for r in (sev or {}).get("results", []) if r["diverged_at_s"] is not None
                    and r["controller"] in ("pid", "smpid")]
    tables = [
        (f"**Torque used against the PUMA 560 limits** ({TORQUE_LIMITS} N·m): max |u_i| / "
         "limit_i, worst joint; > 1 marked.", "torque"),
        ("**Settling: first time ‖e1‖ < γ1** [s] (Ts = 5 s; 0: the run starts inside the "
         "bound, q(0) = x_d(0)):", "settling"),
        ("**Control effort: total variation Σ_k |u_k+1 − u_k|** [N·m], summed over the joints "
         "(a chattering law shows here):", "variation")]
    return _render("benchmarks", judged, ratios=ratios, backlash=backlash, order=ORDER,
                   backlash_runs=b, scaled=scaled, torque_ratio=torque_ratio, destabilised=destabilised, tables=tables,
                   runs={s: runs_by_law(summaries, s) for s in summaries})


def sensors(sweeps: Path) -> Section:
    """The sensor-fault robustness table and the noise-seed Monte Carlo (beyond the paper)."""
    doc = _load(sweeps / "sensors.json")
    if doc is None:
        return Section()
    res = doc["results"]
    by = {(r["condition"], column(r)): r for r in res}
    conds = list(doc["conditions"])
    cols = list(dict.fromkeys(column(r) for r in res))
    h = res[0]["duration_s"]

    def variation(r: dict) -> float | None:
        return None if r["diverged_at_s"] is not None else sum(r["total_variation_Nm"]) / h

    def torque(r: dict) -> float | None:
        return None if r["diverged_at_s"] is not None else torque_ratio(r)

    grid = {k: [by[(k, c)] for c in cols] for k in conds}
    chatter = {k: [None if variation(by[(k, c)]) is None else variation(by[(k, c)]) / (
        1.0 if k == conds[0] else variation(by[(conds[0], c)]) or math.nan) for c in cols]
               for k in conds}
    per_law = []
    for c in cols:
        keep = [k for k in conds if by[(k, c)]["ppb_satisfied"]]
        alive = [k for k in conds[1:] if variation(by[(k, c)]) is not None]
        worst = max(((variation(by[(k, c)]) or 0.0) / (variation(by[(conds[0], c)]) or 1.0), k)
                    for k in alive) if alive else None
        per_law.append({"law": c, "kept": keep,
                        "broke": [k for k in conds if not by[(k, c)]["ppb_satisfied"]],
                        "over": [k for k in keep if (torque(by[(k, c)]) or 0.0) > 1.0],
                        "worst": worst})
    mc = _load(sweeps / "sensor_montecarlo.json")
    spread = {}
    if mc:
        for c in mc["bound_kept_fraction"]:
            es = sorted(max(r["rms_rad"]) for r in mc["results"] if r["controller"] == c
                        and r["diverged_at_s"] is None)
            spread[c] = (es[len(es) // 2], es[0], es[-1]) if es else (None, None, None)
    return _render("sensors", doc=doc, sweep=_sweep(doc), horizon=h, cols=cols, conds=conds,
                   mc_kept=kept_intervals(mc),
                   grid=grid, chatter=chatter, per_law=per_law, mc=mc, spread=spread,
                   torque={k: [torque(r) for r in v] for k, v in grid.items()},
                   seeds=len({r["sensor_seed"] for r in mc["results"]}) if mc else 0)


def torque_limited(summaries: dict, sweeps: Path) -> tuple[Section, dict]:
    """Table 2 again with every actuator saturating at the PUMA 560 limits, beside the
    unlimited runs; and the limited runs as scenario -> law -> result (for the claims)."""
    doc = _load(sweeps / "torque.json")
    if doc is None:
        return Section(), {}
    lim = {}
    for r in doc["results"]:
        lim.setdefault(r["scenario"], {})[r["controller"]] = r
    laws = list(dict.fromkeys(r["controller"] for r in doc["results"]))
    rows, changed = [], []
    for s, by in lim.items():
        free = runs_by_law(summaries, s) if s in summaries else {}
        for c in laws:
            r, f = by[c], free.get(c)
            if f is not None and bool(f["ppb_satisfied"]) != bool(r["ppb_satisfied"]):
                changed.append((c, s, f["ppb_satisfied"], r["ppb_satisfied"]))
            rows.append({"scenario": s, "law": c, "free": f, "limited": r,
                         "ratio": None if f is None else torque_ratio(f),
                         "margin": margin(r), "asked": torque_ratio(r)})
    return _render("torque_limited", doc=doc, sweep=_sweep(doc), rows=rows, changed=changed,
                   horizon=doc["results"][0]["duration_s"], torque_limits=TORQUE_LIMITS), lim


def continuous_limit(sweeps: Path) -> Section:
    """The convergence study and the offset x rate map: which failures the 5 kHz
    discretisation's, which not kept at any rate tried."""
    doc = _load(sweeps / "limit.json")
    if doc is None:
        return Section()
    cells = doc["cells"]
    rates = cells[0]["rates_hz"]
    judged = verdicts.limit_claims(doc)
    by_run = {(c["scenario"], c["controller"]): c["outcome"] for c in cells}
    never = [k for k, o in by_run.items() if all(x != "kept" for x in o)]
    sampling = [(s, c, [r for r, o in zip(rates, by_run[(s, c)]) if o == "kept"])
                for (s, c), o in by_run.items() if o[0] != "kept" and "kept" in o]
    finite = [c for c in cells if c["limit"] is not None]
    worst = max(finite, key=verdicts.off_limit, default=None)
    context = {"doc": doc, "sweep": _sweep(doc), "cells": cells, "rates": rates,
               "horizon": doc["results"][0]["duration_s"], "never": never,
               "sampling": sampling, "worst": worst, "off_limit": verdicts.off_limit,
               "within": sum(verdicts.off_limit(c) <= verdicts.WITHIN for c in finite)}
    m = _load(sweeps / "offset_rate.json")
    if m:
        judged = judged | verdicts.offset_claims(m)
        res = m["results"]
        rts = sorted({r["rate_hz"] for r in res})
        by = {(r["initial_offset"][1], r["rate_hz"]): r for r in res}
        context["offset"] = {
            "sweep": _sweep(m), "horizon": res[0]["duration_s"], "rates": rts,
            "grid": {o: [by[(o, rt)] for rt in rts]
                     for o in sorted({r["initial_offset"][1] for r in res})}}
    cont = _load(sweeps / "continuous.json")
    if cont:
        search, rates = _load(sweeps / "search.json"), _load(sweeps / "rate.json")
        judged = judged | verdicts.continuous_claims(cont, doc, m, search, rates)
        labels = {x["case"]: x for x in verdicts.label_failures(cont, doc, m, search, rates)}
        context["continuous"] = {
            "doc": cont, "sweep": _sweep(cont), "labels": labels,
            "rows": [{**c, "sampled_E": _sampled_E(c, doc, m, search)} for c in cont["cells"]]}
    return _render("continuous_limit", judged, **context)


def _sampled_E(case: dict, limit: dict, offsets: dict | None, search: dict | None):
    """E_1..3 [rad] of the sampled 5 kHz run of a continuous-time case (None: none, or it
    diverged)."""
    s, c = case["scenario"], case["controller"]
    if case["study"] == "table2":
        es = [x["E"][0] for x in limit["cells"] if (x["scenario"], x["controller"]) == (s, c)]
        return es if len(es) == 3 and None not in es else None
    if case["study"] == "offset":
        runs = [r for r in (offsets or {}).get("results", []) if r["rate_hz"] == 5000.0
                and r["initial_offset"] == case["initial_offset"] and r["controller"] == c]
    elif case["study"] == "reversal":           # its Table 2 run is the summaries'
        return None
    else:
        runs = [r for r in (search or {}).get("results", []) if r["scenario"] == s
                and r["variant"] == "literal" and r["rate_hz"] == 5000.0
                and r["gains"]["nussbaum"] == "xi2_cos" and r["gains"]["xi0"] == 0.0]
    return runs[0]["rms_rad"] if runs and runs[0]["diverged_at_s"] is None else None


def rates(sweeps: Path) -> Section:
    """The lowest control rate at which each law keeps the bound in each scenario."""
    doc = _load(sweeps / "rate.json")
    if doc is None:
        return Section()
    res = doc["results"]
    laws = list(dict.fromkeys(r["controller"] for r in res))
    by = {(r["scenario"], r["controller"]): r for r in res}
    return _render("rates", verdicts.rate_claims(doc), doc=doc, sweep=_sweep(doc), laws=laws,
                   scenarios=list(dict.fromkeys(r["scenario"] for r in res)), by=by,
                   horizon=res[0]["duration_s"], grid=doc["rate_grid_hz"])


def envelope(sweeps: Path) -> Section:
    """The fault-tolerance envelope of every law, unlimited and at the torque limits."""
    doc = _load(sweeps / "envelope.json")
    if doc is None:
        return Section()
    res = doc["results"]
    key = {(r["controller"], r["level"], r["onset"], r["layout"], r["torque_limited"]): r
           for r in res}
    pc_lost = [r for r in res if r["controller"] == "ppc" and not r["torque_limited"]
               and outcome_of(r) != "kept"]
    bench_hold = sorted({(r["level"], r["onset"], r["layout"]) for r in pc_lost
                         if any(key[(b, r["level"], r["onset"], r["layout"], False)]
                                ["ppb_satisfied"] for b in ("logblf", "tanblf", "smpid", "pid"))})
    laws = list(dict.fromkeys(r["controller"] for r in res))
    edge = _load(sweeps / "edge.json")
    edges = {(c, lim): sorted(r["kept_up_to"] for r in (edge or {}).get("results", [])
                              if r["controller"] == c and r["torque_limited"] == lim
                              and "kept_up_to" in r)
             for c in laws for lim in (False, True)}
    margins = {(c, limited): sorted(m for m in (margin(r) for r in res if r["controller"] == c
                                                and r["torque_limited"] == limited
                                                and kept(r)) if m is not None)
               for c in laws for limited in (False, True)}
    return _render("envelope", verdicts.envelope_claims(doc), doc=doc, sweep=_sweep(doc),
                   laws=laws, least_margin={k: v[0] if v else None for k, v in margins.items()},
                   median_margin={k: float(np.median(v)) if v else None
                                  for k, v in margins.items()},
                   edge=edge and {"sweep": _sweep(edge), "edges": edges,
                                  "runs": sum(len(r.get("trace", [])) for r in edge["results"]),
                                  "resolution": EDGE_RESOLUTION},
                   horizon=res[0]["duration_s"], levels=doc["levels"], onsets=doc["onsets"],
                   layouts=doc["layouts"],
                   cells=len(doc["levels"]) * len(doc["onsets"]) * len(doc["layouts"]),
                   bench_hold=bench_hold)


def inertia_sensitivity(summaries: dict, sweeps: Path) -> Section:
    """Every law's sensitivity to scenario 5's inertial draw, on the paper's setting and on
    the fast trajectory with gravity drawn too."""
    doc = _load(sweeps / "inertia.json")
    if doc is None:
        return Section()
    return _render("inertia", verdicts.inertia_claims(doc), doc=doc, sweep=_sweep(doc),
                   loads=slow_trajectory_loads())


def tuned(summaries: dict, sweeps: Path, tuning: Path) -> Section:
    """The same-budget optuna studies, and Table 2 and the envelope with their gains."""
    doc = _load(tuning / "tuned.json")
    if doc is None:
        return Section()
    studies = {law: _load(tuning / f"{law}.json") for law in doc["gains"]}
    any_ = next(iter(studies.values()))
    context = {"doc": doc, "studies": studies, "any": any_,
               "box": next(iter(any_["search_space"].values()))[:2],
               "cases": {name: TUNING_CASES[name][0] for name in any_.get("cases", [])}}
    t = _load(sweeps / "tuned.json")
    if t:
        free = {(r["scenario"], r["controller"]): r for r in t["results"]
                if not r["torque_limited"]}
        lim = {(r["scenario"], r["controller"]): r for r in t["results"] if r["torque_limited"]}
        hp_lim = {(r["scenario"], r["controller"]): r
                  for r in (_load(sweeps / "torque.json") or {}).get("results", [])}
        rows = [{"scenario": s, "law": c, "tuned": r, "tuned_limited": lim.get((s, c)),
                 "hand": runs_by_law(summaries, s).get(c) if s in summaries else None,
                 "hand_limited": hp_lim.get((s, c))} for (s, c), r in free.items()]
        best = {}
        for s in dict.fromkeys(k[0] for k in free):
            for tag, runs in (("hand-picked", {c: runs_by_law(summaries, s)[c] for c in studies
                                              if s in summaries and c in runs_by_law(summaries, s)}),
                              ("tuned", {c: free[(s, c)] for c in studies if (s, c) in free})):
                ok = {c: sum(r["rms_rad"]) for c, r in runs.items() if kept(r)}
                best.setdefault(tag, []).append((s, min(ok, key=ok.get) if ok else None))
        context["table"] = {"sweep": t, "rows": rows, "best": best}
    env, hp_env = _load(sweeps / "tuned_envelope.json"), _load(sweeps / "envelope.json")
    if env and hp_env:
        context["envelope"] = {"sweep": env, "hand": hp_env["outcomes"], "tuned": env["outcomes"],
                               "laws": list(dict.fromkeys(r["controller"]
                                                          for r in env["results"]))}
    return _render("tuned", verdicts.tuning_claims(studies), **context)


def kept_intervals(doc: dict | None) -> dict[str, tuple[int, int, float, float]]:
    """law -> (runs that kept the bound, runs, the fraction's 95 % Wilson interval) of a Monte
    Carlo's results."""
    out = {}
    for c in dict.fromkeys(r["controller"] for r in (doc or {}).get("results", [])):
        runs = [r for r in doc["results"] if r["controller"] == c]
        k = sum(kept(r) for r in runs)
        out[c] = (k, len(runs), *wilson_interval(k, len(runs)))
    return out


def severity_and_montecarlo(sweeps: Path) -> Section:
    """The fault-severity sweep, the inertia and the initial-state Monte Carlo, where they
    were run."""
    sev, mc = _load(sweeps / "severity.json"), _load(sweeps / "montecarlo.json")
    init = _load(sweeps / "initial_montecarlo.json")
    if not (sev or mc or init):
        return Section()
    return _render("severity", severity=sev, montecarlo=mc, initial=init,
                   seeds=len({r["seed"] for r in mc["results"]}) if mc else 0,
                   mc_kept=kept_intervals(mc), initial_kept=kept_intervals(init),
                   initial_std=INITIAL_STD_RAD,
                   draws=len({r["initial_seed"] for r in init["results"]}) if init else 0)
