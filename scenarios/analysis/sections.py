"""Sections of ``report.md`` beyond Table 2: each reads the summaries and the sweep results and
states its claims with the numbers that decide them (``scenarios/paper.py`` assembles them)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ppc_controller_node.laws import label
from ppc_controller_node.trajectory import by_name
from puma_sim_node.model import gravity, mass_matrix
from puma_sim_node.robot import TORQUE_LIMITS_NM
from scenarios.analysis.claims import render, search_claims, tuning_claims
from scenarios.analysis.scoring import torque_ratio
from scenarios.analysis.studies import LAWS, LAYOUTS, LEVELS, ONSETS, outcome_of
from scenarios.analysis.tasks import column

#: the PUMA 560's torque limits as the report writes them
TORQUE_LIMITS = " / ".join(f"{x:g}" for x in TORQUE_LIMITS_NM)

#: the report's controllers: the paper's five, the PC's named variants, computed torque
ORDER = LAWS
#: the benchmarks (every law that is not the PC or one of its variants)
BENCHMARKS = ["pid", "smpid", "logblf", "tanblf", "ctc"]


def e(x) -> str:
    """A number as the report shows it (3 significant figures, — for none)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.3g}"


def _runs(summaries: dict, name: str) -> dict[str, dict]:
    return {r["controller"]: r for r in summaries[name]["runs"]}


def _load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def _paragraph(template: str, **context) -> str:
    """Template ``template`` (:func:`~scenarios.analysis.claims.render`) as one paragraph."""
    return render(template, **context).replace("\n", " ").strip()


def _ok(r: dict) -> bool:
    return r["diverged_at_s"] is None


def unknown_direction(summaries: dict, sweeps: Path) -> list[str]:
    """The PC with the sign of the control gain left to its Nussbaum search."""
    lines = ["## The unknown control direction (beyond the paper's runs)", ""]
    search = _load(sweeps / "search.json")
    for name, what in (("unknown_direction", "ξ(0) = 0, so N(ξ(0)) = 0 supplies no sign"),
                       ("polarity_reversal", "every actuator reversed at 30 s (a wiring fault "
                                             "that flips the sign of g(q) = M(q)⁻¹)")):
        if name not in summaries:
            continue
        runs = _runs(summaries, name)
        pc, lit = runs["ppc_limited"], runs["ppc"]
        others = [c for c in BENCHMARKS if not runs[c]["ppb_satisfied"]]
        literal = (f"diverged at {e(lit['diverged_at_s'])} s" if lit["diverged_at_s"] is not None
                   else "bound " + ("kept" if lit["ppb_satisfied"] else "lost"))
        lines.append(
            f"- `{name}` ({what}); the paper's PC with N = ξ² cos ξ: {literal}. "
            f"PC+limit (`ppc_limited`, the sampled gain limit "
            f"L = 0.3 kg·m², `ppc.py`): bound after Ts "
            f"{'**kept**' if pc['ppb_satisfied'] else '**lost**'}, max ‖e1‖ after Ts "
            f"{e(pc['max_error_norm_after_settling_rad'])} rad, max |u| "
            f"{e(max(pc['max_abs_effort_Nm']))} N·m (PUMA 560 limits {TORQUE_LIMITS} N·m: "
            f"{'within' if (torque_ratio(pc) or 0.0) <= 1.0 else 'above'}"
            f"). Benchmarks that lose the bound: "
            f"{', '.join(label(c) for c in others) or 'none'}.")
    lines.append("")
    if search:
        rates = sorted({r["rate_hz"] for r in search["results"]})
        xi0s = sorted({r["gains"]["xi0"] for r in search["results"]})
        lines += [
            "**What decides it.** Between two samples the e2 loop is M ė2 ≈ N Λ2 e2 with N Λ2 "
            "held, stable only while G = |N(ξ)| Λ2 h / λ_min(M) < 2 (λ_min(M) = 1.14 kg·m² "
            "along the trajectory). From ξ(0) = 0 the literal law first crosses the wrong-sign "
            "lobe: e2 grows, Λ2 = k2 + 0.5 κ̂ φ² + 0.5 |α̇1|² grows with |α̇1|² ≈ Λ1² |e2|², and G "
            "passes 2 before ξ reaches the right lobe unless h is small enough. "
            + _paragraph("search.md.j2", claims=search_claims(search))
            + " Scaling u = N α2 and ξ̇ = e2ᵀα2 by the same s = L / (|N| Λ2 h) where "
            "that is < 1 keeps the term (g N(ξ) + 1) ξ̇ of the paper's Lyapunov argument in "
            "form and bounds G ≤ L / λ_min(M); it needs a lower bound on λ_min(M), not the "
            "sign of g.",
            "",
            f"**Where the search succeeds** (`python scenarios/sweep.py search`, "
            f"{search['tasks']} runs, {search.get('wall_s', '?')} s on "
            f"{search.get('workers', '?')} workers): rate × N ∈ {{ξ² sin ξ, ξ² cos ξ, "
            f"e^{{ξ²/2}} cos(πξ/2)}} × ξ(0) ∈ {{{', '.join(f'{x:g}' for x in xi0s)}}}; runs "
            "that keep ‖e1‖ < γ1 after Ts, of the ξ(0) values:",
            "", "| scenario | PC | N | " + " | ".join(f"{x / 1000:g} kHz" for x in rates) + " |",
            "|---|---|---|" + "---|" * len(rates),
            *_search_rows(search["results"], rates), "",
            "From ξ(0) = 0 with the limit, the bound is kept at: " + "; ".join(
                f"{scen} {nus}: " + (", ".join(f"{x / 1000:g}" for x in ok) + " kHz" if ok
                                     else "no rate")
                for scen in ("unknown_direction", "polarity_reversal")
                for nus, ok in _from_zero(search["results"], scen).items()) + ". "
            "The region is ragged: a single (rate, "
            "ξ(0)) can fail among successes, as the sampled search is sensitive to where ξ lands "
            "within one sample. The torque of a search is far above the PUMA 560 limits (the "
            "torque table above): the sign is found, but not within the actuators this arm has.",
            "", "![search](sweeps/search.png)", ""]
    return lines


def long_horizon(summaries: dict, sweeps: Path, adaptive: dict) -> list[str]:
    """600 s runs: the paper's law's drift of xi, and ppc_deadzone's and ppc_limited's."""
    doc = _load(sweeps / "horizon.json")
    if not doc:
        return []
    h = doc["results"][0]["duration_s"]
    res = doc["results"]
    lines = [f"## The long horizon ({h:g} s)", "",
             f"`python scenarios/sweep.py horizon` ({doc['tasks']} runs of {h:g} s at 5 kHz, "
             f"{doc.get('wall_s', '?')} s on {doc.get('workers', '?')} workers): the paper's PC "
             "and PC+deadzone (ξ held while |e2| ≤ 0.05 rad/s) in every scenario, and PC+limit "
             "where the control direction is searched.", "",
             "| scenario | controller | diverged at [s] | max ‖e1‖ after Ts [rad] | ξ at the end | "
             "max ξ | sign changes of N |", "|---|---|---|---|---|---|---|"]
    for r in res:
        lines.append(f"| {r['scenario']} | {label(r['controller'])} | {e(r['diverged_at_s'])} | "
                     f"{e(r['max_error_norm_after_settling_rad'])} | {e(r.get('xi_end'))} | "
                     f"{e(r.get('xi_max'))} | {r.get('nussbaum_sign_changes', '—')} |")
    failed = [r for r in res if r["controller"] == "ppc" and not r["ppb_satisfied"]]
    kept = [r for r in res if r["controller"] == "ppc_deadzone" and r["ppb_satisfied"]]
    f2 = next((r for r in res if r["controller"] == "ppc" and r["scenario"] == "fault"), None)
    searching = ("unknown_direction", "polarity_reversal")
    kmax = max((adaptive[s][0] for s in adaptive if s not in searching and s in summaries
                and _ok(_runs(summaries, s)["ppc"]) and math.isfinite(adaptive[s][0])),
               default=None)
    lines += [
        "",
        f"The paper's law never holds ξ: ξ̇ = Λ2 |e2|² > 0 while friction, gravity and the "
        f"moving reference keep e2 ≠ 0, so |N| grows along its lobe. It loses the bound or "
        f"diverges within {h:g} s in {len(failed)} of "
        f"{sum(r['controller'] == 'ppc' for r in res)} scenarios, either "
        "when G crosses 2 (at 2 kHz in scenario 1, `tests/test_long_horizon.py`) or when ξ "
        "passes 2π, N changes sign and the next search throws the arm (5 kHz: scenario 2 "
        f"diverged at {e(f2 and f2['diverged_at_s'])} s, max ξ {e(f2 and f2.get('xi_max'))}). "
        "PC+deadzone keeps the bound in "
        f"{len(kept)} of {sum(r['controller'] == 'ppc_deadzone' for r in res)}; holding ξ "
        "costs at most ε/k1 = 2.5·10⁻⁴ rad of ‖e1‖ (ė1 = −Λ1 e1 + e2, Λ1 ≥ k1), and ξ moves "
        "again as soon as |e2| > ε.",
        "",
        f"**κ̂.** In the paper's PC κ̂ never rises above its initial 0.1 in a run where the "
        f"sign is supplied and the arm is kept (max {e(kmax)}): its "
        "input 0.5 |e2|² φ² is 10⁻⁶–10⁻⁴ while the leakage σ κ̂ starts at 0.1, so it decays "
        "like e^{−σt} to where input and leakage balance, 10⁻⁶–10⁻⁴ (`_pc.png`). Its term "
        "0.5 κ̂ φ² in Λ2 is ≤ 0.2 against k2 = 300: no shipped run "
        "needs it. It exists for the proof (it bounds the unknown κ of the lumped "
        "uncertainty); with the paper's gains k2 dominates.",
        "", "![horizon](sweeps/horizon.png)", ""]
    return lines


def why_differ(sweeps: Path) -> list[str]:
    """Hypotheses for the paper's PC row in scenario 1, each with the prediction that tells it
    from the others, the experiment that tests it, and whether it held."""
    doc = _load(sweeps / "experiments.json")
    if not doc:
        return []
    d = doc["differ"]
    paper = d["paper"]
    x = d["experiments"]
    ours = x["ours: the paper's law, 5 kHz"]
    lines = ["## Why our numbers differ from the paper's", "",
             "The paper's PC row in scenario 1 is E = "
             f"{', '.join(e(v) for v in paper['E'])} rad: the three joints agree within "
             f"{(paper['spread'] - 1) * 100:.0f} %. Ours (the paper's law) is "
             f"{1 / max(ours['to_paper']):.0f}–{1 / min(ours['to_paper']):.0f}× smaller, "
             f"max/min over the joints {e(ours['spread'])}. The reference velocity has the same "
             f"RMS on every joint (RMS(ẋ_d,i) = {e(d['rms_xd_d'][0])} rad/s: x_d,1 = x_d,3 as "
             "printed, x_d,2 of the same amplitude and frequency), so an error ∝ ẋ_d gives "
             "equal E_i. Experiments (`python -m scenarios.analysis.experiments`, scenario 1, "
             f"{d['duration_s']:g} s):", "",
             "| experiment | E1 | E2 | E3 | max/min over joints | E / paper |",
             "|---|---|---|---|---|---|",
             f"| the paper | {' | '.join(e(v) for v in paper['E'])} | {paper['spread']:.2f} | 1 |"]
    for name, v in x.items():
        lines.append(f"| {name} | {' | '.join(e(y) for y in v['E'])} | "
                     f"{e(v['spread'])} | {', '.join(e(y) for y in v['to_paper'])} |")
    tau = d["tau_s"] * 1e3
    ff, ff2 = x["without the x_d feed-forward"], x["without the x_d feed-forward, k1 doubled"]
    mis = x[f"q scored against x_d(t - {tau:.1f} ms)"]
    mis2 = x[f"q scored against x_d(t - {tau:.1f} ms), k1 doubled"]
    slow, delay = x["at 1 kHz"], x["one-sample measurement delay"]
    k1_ff = max(ff2["E"]) / max(ff["E"])
    k1_mis = max(mis2["E"]) / max(mis["E"])

    def equal(v: dict) -> bool:
        return v["spread"] is not None and v["spread"] < 1.5

    def held(ok: bool) -> str:
        return "**held**" if ok else "**did not hold**"

    lim = _load(sweeps / "limit.json")
    rate_dep = None
    if lim:
        pc = [c for c in lim["cells"] if c["scenario"] == "normal" and c["controller"] == "ppc"]
        rate_dep = max(abs(c["E"][0] / c["limit"] - 1.0) for c in pc if c["limit"])
    lines += [
        "",
        "Each hypothesis with the prediction only it makes, the test, and the outcome:",
        "",
        f"- **H1, the paper's runs lacked the ẋ_d feed-forward.** Predicts equal E_i ≈ "
        "RMS(ẋ_d,i)/k1 and E ∝ 1/k1 (the error is the reference's velocity over the loop's "
        f"bandwidth). Test: `ppc_no_feedforward`, then with k1 doubled. Equal E_i: "
        f"{held(equal(ff))} (max/min {e(ff['spread'])}, within "
        f"{1 / max(ff['to_paper']):.1f}–{1 / min(ff['to_paper']):.1f}× of the paper's size); "
        f"E ∝ 1/k1: {held(abs(k1_ff - 0.5) < 0.1)} (k1 doubled: E × {e(k1_ff)}).",
        f"- **H2, q and x_d misaligned by τ in the paper's evaluation.** Predicts equal E_i = "
        f"τ·RMS(ẋ_d,i) independent of the law's gains. Test: our q against x_d(t − τ) with "
        f"τ = {tau:.1f} ms fitted to the paper's row (so its size matches by construction), "
        f"then with k1 doubled. Equal E_i: {held(equal(mis))} (max/min {e(mis['spread'])}); "
        f"independent of k1: {held(abs(k1_mis - 1.0) < 0.1)} (k1 doubled: E × {e(k1_mis)}).",
        "- **H3, the paper's results are a coarse discretisation's.** Predicts E that moves "
        "with the rate. Test: 1 kHz against 5 kHz, and the convergence study. "
        + (f"At 1 kHz the paper's law diverged at {e(slow.get('diverged_at_s'))} s. "
           if slow.get("diverged_at_s") is not None else
           f"At 1 kHz E = {', '.join(e(v) for v in slow['E'])}. ")
        + (f"From 5 kHz to the continuous-time limit our E moves by at most "
           f"{rate_dep * 100:.2g} %: " if rate_dep is not None else "")
        + f"{held(False if rate_dep is None else rate_dep > 0.5)} as an explanation of a "
        f"{1 / max(ours['to_paper']):.0f}–{1 / min(ours['to_paper']):.0f}× gap.",
        "- **H4, a measurement delay.** Predicts our joint pattern (joint 2 ≫ joint 3 ≫ "
        f"joint 1) scaled up. Test: a one-sample delay. Max/min {e(delay['spread'])}: "
        f"{held(equal(delay))} as an explanation of the paper's equal E_i.",
        "",
        "H1 and H2 both give the paper's pattern; they differ in the dependence on k1, which "
        "the paper (one gain set) does not let us test against its own numbers: a rerun of "
        "the paper's code at k1 = 400 would decide it.", ""]
    return lines


def benchmarks(summaries: dict, sweeps: Path) -> list[str]:
    """SMPID against the PC per joint, the backlash claim, the instability claim, torques,
    settling and effort."""
    lines = ["## The benchmarks beside the PC", ""]
    paper_scen = ["normal", "fault", "backlash", "initial_out_of_bound", "inertia_uncertainty"]
    rows = ["| scenario | E1 SMPID / PC | E2 SMPID / PC | E3 SMPID / PC |", "|---|---|---|---|"]
    better = []
    for s in paper_scen:
        r = _runs(summaries, s)
        if not (_ok(r["smpid"]) and _ok(r["ppc"])):
            rows.append(f"| {s} | — | — | — |")
            continue
        ratio = [a / b if b else math.inf for a, b in zip(r["smpid"]["rms_rad"],
                                                         r["ppc"]["rms_rad"])]
        better += [f"{s} joint {i + 1}" for i, x in enumerate(ratio) if x < 1.0]
        rows.append(f"| {s} | " + " | ".join(e(x) for x in ratio) + " |")
    lines += ["**SMPID against the PC, per joint** (ratio of E; < 1: SMPID tracks better). The "
              "paper (§4.3) ranks the PC first; here SMPID is better in: "
              f"{', '.join(better) or 'no joint'}.", "", *rows, ""]
    n, b = _runs(summaries, "normal"), _runs(summaries, "backlash")
    lines += ["**The backlash claim** (the paper: PID and LogBLF degrade under backlash). "
              "E under backlash / E in scenario 1:", "",
              "| controller | joint 1 | joint 2 | joint 3 | E grows (> 1.1×) on |",
              "|---|---|---|---|---|"]
    grows = {}
    for c in ORDER:
        ratio = [x / y if y else math.inf for x, y in zip(b[c]["rms_rad"], n[c]["rms_rad"])]
        grows[c] = [i + 1 for i, x in enumerate(ratio) if x > 1.1]
        lines.append(f"| {label(c)} | " + " | ".join(e(x) for x in ratio)
                     + f" | {', '.join(f'joint {j}' for j in grows[c]) or 'no joint'} |")
    lines += ["", f"PID degrades on {len(grows['pid'])} of 3 joints and LogBLF on "
              f"{len(grows['logblf'])} of 3: the paper's claim holds for "
              + ("both" if grows["pid"] and grows["logblf"] else "LogBLF only" if grows["logblf"]
                 else "PID only" if grows["pid"] else "neither")
              + " in that sense, but every controller's E changes under backlash by less than "
              f"{max(max(b[c]['rms_rad'][i] / n[c]['rms_rad'][i] for i in range(3)) for c in ORDER):.0f}× "
              "and stays far inside γ1.", ""]
    doc = _load(sweeps / "experiments.json")
    if doc:
        res = doc["instability"]["results"]
        lines += ["**Where PID and SMPID go unstable under scenario 2** (the paper: both do). "
                  "Every gain scaled by c (60 s, in-process):", "",
                  "| c | " + " | ".join(f"{r['scale']:g}" for r in res if r["controller"] == "pid")
                  + " |", "|---|" + "---|" * len(doc["instability"]["scales"])]
        for c in ("pid", "smpid"):
            cells = [("diverged " + e(r["diverged_at_s"]) if r["diverged_at_s"] is not None
                      else ("kept" if r["ppb_satisfied"] else "lost")) for r in res
                     if r["controller"] == c]
            lines.append(f"| {label(c)} | " + " | ".join(cells) + " |")
        div = [r for r in res if r["diverged_at_s"] is not None]
        sev = _load(sweeps / "severity.json")
        sev_div = [r for r in (sev or {}).get("results", []) if r["diverged_at_s"] is not None
                   and r["controller"] in ("pid", "smpid")]
        lines += ["", ("No gain scale from 1/16 to 32 makes either diverge"
                       if not div else f"{len(div)} of these runs diverge")
                  + " in 60 s under the paper's 15 % loss: with these plant and fault equations "
                  "the paper's instability claim is not reproduced at its severity; too low "
                  "gains lose the bound without diverging (`lost`). What does destabilise one: "
                  + ("; ".join(f"{label(r['controller'])} diverges at b2 = {r['b2']:g} "
                               f"(t = {e(r['diverged_at_s'])} s)" for r in sev_div)
                     if sev_div else "no b2 up to 0.95 either")
                  + " (the severity sweep, below).", ""]
    def torque(r: dict) -> str:
        x = torque_ratio(r)
        return "—" if x is None else (f"**{e(x)}**" if x > 1 else e(x))

    lines += _controller_table(
        summaries, f"**Torque used against the PUMA 560 limits** ({TORQUE_LIMITS} N·m): "
        "max |u_i| / limit_i, worst joint; > 1 marked.", torque)
    lines += _controller_table(
        summaries, "**Settling: first time ‖e1‖ < γ1** [s] (Ts = 5 s; 0: the run starts inside "
        "the bound, q(0) = x_d(0)):", lambda r: e(r["first_entry_s"]))
    lines += _controller_table(
        summaries, "**Control effort: total variation Σ_k |u_k+1 − u_k|** [N·m], summed over "
        "the joints (a chattering law shows here):",
        lambda r: e(sum(r["total_variation_Nm"])) if _ok(r) else "diverged")
    return lines


def _controller_table(summaries: dict, title: str, cell) -> list[str]:
    """A scenario x controller table of ``cell(run)`` under ``title``."""
    lines = [title, "", "| scenario | " + " | ".join(label(c) for c in ORDER) + " |",
             "|---|" + "---|" * len(ORDER)]
    for s in summaries:
        r = _runs(summaries, s)
        lines.append(f"| {s} | " + " | ".join(cell(r[c]) for c in ORDER) + " |")
    return lines + [""]


def _search_rows(results: list[dict], rates: list[float]) -> list[str]:
    """scenario x variant x N rows: runs that kept the bound, of the xi(0) values, per rate."""
    rows = []
    keys = dict.fromkeys((r["scenario"], r["variant"], r["gains"]["nussbaum"]) for r in results)
    for scen, variant, nus in keys:
        cells = []
        for rate in rates:
            rs = [r for r in results if (r["scenario"], r["variant"], r["gains"]["nussbaum"],
                                         r["rate_hz"]) == (scen, variant, nus, rate)]
            cells.append(f"{sum(bool(r['ppb_satisfied']) for r in rs)}/{len(rs)}")
        rows.append(f"| {scen} | {variant} | {nus} | " + " | ".join(cells) + " |")
    return rows


def _from_zero(results: list[dict], scenario: str) -> dict[str, list[float]]:
    """N -> the rates at which the gain-limited PC kept the bound from xi(0) = 0."""
    out: dict[str, list[float]] = {}
    for r in results:
        if r["scenario"] == scenario and r["variant"] == "limited" and r["gains"]["xi0"] == 0.0:
            out.setdefault(r["gains"]["nussbaum"], [])
            if r["ppb_satisfied"]:
                out[r["gains"]["nussbaum"]].append(r["rate_hz"])
    return {k: sorted(v) for k, v in out.items()}


def sensors(sweeps: Path) -> list[str]:
    """The sensor-fault robustness table and the noise-seed Monte Carlo (beyond the paper)."""
    doc = _load(sweeps / "sensors.json")
    if doc is None:
        return []
    res = doc["results"]
    by = {(r["condition"], column(r)): r for r in res}
    conds = list(doc["conditions"])
    cols = list(dict.fromkeys(column(r) for r in res))
    h = res[0]["duration_s"]
    name = {c: label(c) for c in cols}
    header = ["| condition | " + " | ".join(name[c] for c in cols) + " |",
              "|---|" + "---|" * len(cols)]

    def outcome(r: dict) -> str:
        if r["diverged_at_s"] is not None:
            return f"**diverged {e(r['diverged_at_s'])} s**"
        return ("kept " if r["ppb_satisfied"] else "**lost** ") + e(
            r["max_error_norm_after_settling_rad"])

    def variation(r: dict) -> float | None:
        return None if r["diverged_at_s"] is not None else sum(r["total_variation_Nm"]) / h

    def torque(r: dict) -> float | None:
        return None if r["diverged_at_s"] is not None else torque_ratio(r)

    lines = ["## Sensor faults (beyond the paper)", "",
             f"Scenario 1 with each measurement fault on all three joints "
             f"(`python scenarios/sweep.py sensors`: {doc['tasks']} runs of {h:g} s, "
             f"{doc.get('wall_s', '?')} s on {doc.get('workers', '?')} workers; the fault path "
             "is `fault_injector_node/sensors.py`). The law reads the measured state; the "
             "plant, the bound and E use the true one. The PUMA 560's encoder resolution is an "
             "assumption, since the reference gives none: 1000 counts per motor revolution "
             "through the gear ratios of Corke's model, 62 611 / 107 815 / 53 706 counts per "
             "joint revolution (one count ≈ 1.0e-4 / 5.8e-5 / 1.2e-4 rad, of the order of the "
             "PC's steady error). A PUMA 560 has no tachometers: its velocity is the encoder's "
             "difference (`encoder_diff`); `encoder` measures q̇ exactly, as a reference.", "",
             "**Bound after Ts**: max ‖e1‖ after Ts [rad], kept (< γ1) or lost, or the time "
             "the run diverged:", "", *header]
    for k in conds:
        lines.append(f"| {k}: {doc['conditions'][k]} | "
                     + " | ".join(outcome(by[(k, c)]) for c in cols) + " |")
    lines += ["", "**Chattering**: the torque's total variation rate Σ_i Σ_k |Δu_i| / T "
              "[N·m/s]; first row absolute, the others × that (— diverged):", "", *header]
    for k in conds:
        cells = []
        for c in cols:
            v, v0 = variation(by[(k, c)]), variation(by[(conds[0], c)])
            cells.append(e(v) if k == conds[0] else
                         "—" if v is None or not v0 else f"{e(v / v0)}×")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    lines += ["", "**Torque against the PUMA 560 limits**: max |u_i| / limit_i, worst joint "
              "(> 1 marked; — diverged):", "", *header]
    for k in conds:
        cells = [e(x) if x is None or x <= 1 else f"**{e(x)}**"
                 for x in (torque(by[(k, c)]) for c in cols)]
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    lines += ["", "Per controller:", ""]
    for c in cols:
        kept = [k for k in conds if by[(k, c)]["ppb_satisfied"]]
        broke = [k for k in conds if not by[(k, c)]["ppb_satisfied"]]
        alive = [k for k in conds[1:] if variation(by[(k, c)]) is not None]
        worst = max(((variation(by[(k, c)]) or 0.0) / (variation(by[(conds[0], c)]) or 1.0), k)
                    for k in alive) if alive else None
        over = [k for k in kept if (torque(by[(k, c)]) or 0.0) > 1.0]
        lines.append(f"- {name[c]}: keeps the bound under {len(kept)} of {len(conds)} "
                     f"conditions; breaks under {', '.join(broke) or 'none'}"
                     + (f"; keeps it only beyond the torque limits under {', '.join(over)}"
                        if over else "")
                     + (f"; of the runs that did not diverge, its torque varies most under "
                        f"{worst[1]} ({e(worst[0])}× the exact state's)." if worst else "."))
    lines += ["", "![sensors](sweeps/sensors.png)", ""]
    mc = _load(sweeps / "sensor_montecarlo.json")
    if mc:
        seeds = len({r["sensor_seed"] for r in mc["results"]})
        lines += [f"**Monte Carlo over the noise seed** (`python scenarios/sweep.py "
                  f"sensor_montecarlo`: {mc['condition']}; {seeds} seeds, {mc['tasks']} runs of "
                  f"{mc['results'][0]['duration_s']:g} s, {mc.get('wall_s', '?')} s on "
                  f"{mc.get('workers', '?')} workers; `--dask ADDRESS` runs it on a cluster):", "",
                  "| controller | bound kept | max_i E_i: median | min | max |",
                  "|---|---|---|---|---|"]
        for c, frac in mc["bound_kept_fraction"].items():
            es = sorted(max(r["rms_rad"]) for r in mc["results"] if r["controller"] == c
                        and r["diverged_at_s"] is None)
            mid = es[len(es) // 2] if es else None
            lines.append(f"| {label(c)} | {frac:.2f} | {e(mid)} | "
                         f"{e(es[0] if es else None)} | {e(es[-1] if es else None)} |")
        lines += ["", "![sensor monte carlo](sweeps/sensor_montecarlo.png)", ""]
    return lines


# ------------------------------------------------------------- where each law really holds
def torque_limited(summaries: dict, sweeps: Path) -> tuple[list[str], dict]:
    """Table 2 again with every actuator saturating at the PUMA 560 limits, beside the
    unlimited runs; and the limited runs as scenario -> law -> result (for the claims)."""
    doc = _load(sweeps / "torque.json")
    if doc is None:
        return [], {}
    lim = {}
    for r in doc["results"]:
        lim.setdefault(r["scenario"], {})[r["controller"]] = r
    laws = list(dict.fromkeys(r["controller"] for r in doc["results"]))
    h = doc["results"][0]["duration_s"]
    lines = ["## Table 2 under the PUMA 560 torque limits", "",
             f"`python scenarios/sweep.py torque` ({doc['tasks']} runs of {h:g} s, "
             f"{doc.get('wall_s', '?')} s on {doc.get('workers', '?')} workers): the same runs "
             f"with every actuator saturating at {TORQUE_LIMITS} N·m (a `saturation` stage on "
             "each joint, `fault_injector_node/faults.py`: the command is clipped before the "
             "faults act, for every law alike). Beside them, the unlimited run's E and how much "
             "torque it used (max_i |u_i| / limit_i; > 1: more than the arm has).", "",
             "| scenario | controller | E1, E2, E3 unlimited | torque used | PPB unlimited | "
             "E1, E2, E3 at the limits | PPB at the limits | diverged at [s] at the limits |",
             "|---|---|---|---|---|---|---|---|"]
    changed = []
    for s, by in lim.items():
        free = _runs(summaries, s) if s in summaries else {}
        for c in laws:
            r, f = by[c], free.get(c)
            x = None if f is None else torque_ratio(f)
            if f is not None and bool(f["ppb_satisfied"]) != bool(r["ppb_satisfied"]):
                changed.append(f"{label(c)} in {s} ({'kept' if f['ppb_satisfied'] else 'lost'}"
                               f" → {'kept' if r['ppb_satisfied'] else 'lost'})")
            lines.append(
                f"| {s} | {label(c)} | "
                + (", ".join(e(v) for v in f["rms_rad"]) if f else "—") + " | "
                + ("—" if x is None else f"**{e(x)}**" if x > 1 else e(x)) + " | "
                + ("—" if f is None else "yes" if f["ppb_satisfied"] else "no") + " | "
                + ", ".join(e(v) for v in r["rms_rad"]) + " | "
                + ("yes" if r["ppb_satisfied"] else "no") + f" | {e(r['diverged_at_s'])} |")
    lines += ["", "Where the limits change the verdict: " + ("; ".join(changed) or "nowhere")
              + ".", ""]
    return lines, lim


def continuous_limit(sweeps: Path) -> list[str]:
    """The convergence study and the offset x rate map: which failures are the law's and which
    the 5 kHz discretisation's."""
    doc = _load(sweeps / "limit.json")
    if doc is None:
        return []
    cells = doc["cells"]
    rates = cells[0]["rates_hz"]
    h = doc["results"][0]["duration_s"]
    lines = ["## The continuous-time limit", "",
             f"`python scenarios/sweep.py limit` ({doc['tasks']} runs of {h:g} s, "
             f"{doc.get('wall_s', '?')} s on {doc.get('workers', '?')} workers): every Table 2 "
             "cell with the control and the integration (RK4) rate at "
             + ", ".join(f"{x / 1000:g}" for x in rates) + " kHz, each run scored on the 5 kHz "
             "grid. The limit is extrapolated from the three finest rates (E(h) = E∞ + c·h^p, "
             "Richardson; where the differences do not shrink geometrically the finest value "
             "is given, p —); 'within 1 %' is the lowest rate whose E is within 1 % of it. "
             "Outcome per rate: k kept, l lost, d diverged.", "",
             "| scenario | controller | joint | E at 5 kHz | E∞ | order p | within 1 % at "
             "[kHz] | outcome per rate |", "|---|---|---|---|---|---|---|---|"]
    for c in cells:
        lines.append(f"| {c['scenario']} | {label(c['controller'])} | {c['joint']} | "
                     f"{e(c['E'][0])} | {e(c['limit'])} | {e(c['order'])} | "
                     f"{e(c['within_1pc_hz'] / 1000 if c['within_1pc_hz'] else None)} | "
                     + " ".join(o[0] for o in c["outcome"]) + " |")
    by_run = {(c["scenario"], c["controller"]): c["outcome"] for c in cells}
    law_fail = [k for k, o in by_run.items() if all(x != "kept" for x in o)]
    disc_fail = [k for k, o in by_run.items() if o[0] != "kept" and any(x == "kept" for x in o)]
    converged = [c for c in cells if c["within_1pc_hz"] == rates[0]]
    finite = [c for c in cells if c["limit"] is not None]
    worst = max(finite, key=lambda c: abs(c["E"][0] / c["limit"] - 1.0), default=None)
    lines += [
        "",
        f"Of the {len(finite)} cells with a limit, {len(converged)} are within 1 % of it "
        "already at 5 kHz" + (f"; the farthest is {label(worst['controller'])} in "
                              f"{worst['scenario']} joint {worst['joint']}, "
                              f"{abs(worst['E'][0] / worst['limit'] - 1.0) * 100:.2g} % off"
                              if worst else "") + ". The numbers of Table 2 are the continuous-"
        "time law's where the run survives at 5 kHz.",
        "",
        "**Not kept at any rate tried** (up to "
        f"{rates[-1] / 1000:g} kHz): " + (", ".join(f"{label(c)} in {s}" for s, c in law_fail)
                                          or "none") + "; a sampled run cannot tell there "
        "whether the law fails or a rate beyond these would resolve it (a run that diverges "
        "after the same number of samples at every rate is the mark of an unresolved step). "
        "**Failures of the 5 kHz discretisation** (not kept at 5 kHz, kept at a faster rate): "
        + (", ".join(f"{label(c)} in {s} (kept at "
                     + ", ".join(f"{r / 1000:g}" for r, o in zip(rates, by_run[(s, c)])
                                 if o == "kept") + " kHz)" for s, c in disc_fail) or "none")
        + ".", "", "![limit](sweeps/limit.png)", ""]
    m = _load(sweeps / "offset_rate.json")
    if m:
        res = m["results"]
        offs = sorted({r["initial_offset"][1] for r in res})
        rts = sorted({r["rate_hz"] for r in res})
        by = {(r["initial_offset"][1], r["rate_hz"]): r for r in res}
        lines += [f"**Initial offset × rate, the paper's PC** (`python scenarios/sweep.py "
                  f"offset_rate`: scenario 1 from q2(0) = x_d,2(0) + offset, {m['tasks']} runs "
                  f"of {res[0]['duration_s']:g} s; kept / lost / diverged at [s]):", "",
                  "| offset on q2 [rad] | " + " | ".join(f"{x / 1000:g} kHz" for x in rts)
                  + " |", "|---|" + "---|" * len(rts)]
        for o in offs:
            cells_ = []
            for rt in rts:
                r = by[(o, rt)]
                cells_.append(f"diverged {e(r['diverged_at_s'])}" if r["diverged_at_s"]
                              is not None else "kept" if r["ppb_satisfied"] else "lost")
            lines.append(f"| {o:g} | " + " | ".join(cells_) + " |")
        edge = {rt: max((o for o in offs if by[(o, rt)]["ppb_satisfied"]), default=None)
                for rt in rts}
        lines += ["", "Largest offset kept, per rate: " + ", ".join(
            f"{rt / 1000:g} kHz {e(v)} rad" for rt, v in edge.items()) + ". Where the largest "
            "offset kept grows with the rate, the failure from an initial offset is the "
            "sampled loop's (G = |N|Λ2h/λ_min(M) with Λ2 ≈ ½|α̇1|² ∝ Λ1²|ė1|² grows with the "
            "offset); where it stops growing within these rates, these runs do not tell the "
            "law's failure from the sampling's.", "",
            "![offset x rate](sweeps/offset_rate.png)", ""]
    return lines


def envelope(sweeps: Path) -> list[str]:
    """The fault-tolerance envelope of every law, unlimited and at the torque limits."""
    doc = _load(sweeps / "envelope.json")
    if doc is None:
        return []
    res = doc["results"]
    laws = list(dict.fromkeys(r["controller"] for r in res))
    h = res[0]["duration_s"]
    lines = ["## Where each law holds: the fault-tolerance envelope", "",
             f"`python scenarios/sweep.py envelope` ({doc['tasks']} runs of {h:g} s, "
             f"{doc.get('wall_s', '?')} s on {doc.get('workers', '?')} workers): scenario 2's "
             f"fault types over {len(LEVELS)} severities × {len(ONSETS)} onsets × "
             f"{len(LAYOUTS)} sets of joints = {len(LEVELS) * len(ONSETS) * len(LAYOUTS)} "
             "cells per law, unlimited and at the PUMA 560 torque limits. Severity (m, b, c): "
             "the bias m·(30 sin(q1q2) + 19 cos(q̇1q2)) + c·q_j, the effectiveness loss b (a = "
             "10 s⁻¹): " + "; ".join(f"{k}: m = {v[0]:g}, b = {v[1]:g}, c = {v[2]:g} N·m/rad"
                                     for k, v in LEVELS.items())
             + ". Onsets (bias / loss): " + ", ".join(ONSETS) + ". Joints: "
             + ", ".join(LAYOUTS) + ". Each cell's faults are in `sweeps/envelope.json` in the "
             "scenario file's layout (`faults:`), so any cell runs again through `run.py`.", "",
             "| controller | kept | lost | diverged | kept at the limits | lost at the limits "
             "| diverged at the limits |", "|---|---|---|---|---|---|---|"]
    count = doc["outcomes"]
    for c in laws:
        a, b = count[c], count[c + " limited"]
        lines.append(f"| {label(c)} | {a['kept']} | {a['lost']} | {a['diverged']} | "
                     f"{b['kept']} | {b['lost']} | {b['diverged']} |")
    key = {(r["controller"], r["level"], r["onset"], r["layout"], r["torque_limited"]): r
           for r in res}
    pc_lost = [r for r in res if r["controller"] == "ppc" and not r["torque_limited"]
               and outcome_of(r) != "kept"]
    past = [r for r in pc_lost if (r.get("xi_max") or 0.0) > 2.0 * math.pi]
    bench_hold = sorted({(r["level"], r["onset"], r["layout"]) for r in pc_lost
                         if any(key[(b, r["level"], r["onset"], r["layout"], False)]
                                ["ppb_satisfied"] for b in ("logblf", "tanblf", "smpid", "pid"))})
    lines += [
        "",
        f"**Where the paper's PC fails, and why.** It loses or diverges in {len(pc_lost)} of "
        f"{len(LEVELS) * len(ONSETS) * len(LAYOUTS)} unlimited cells; in {len(past)} of them ξ "
        "went past 2π (max ξ in the results), where N(ξ) = ξ² sin ξ changes sign: ξ̇ = Λ2|e2|² "
        "≥ 0 drives ξ up while the fault keeps e2 away from 0, through the end of its "
        "stabilising lobe (π, 2π) into the next, destabilising one. "
        + (f"In {len(bench_hold)} of these cells a benchmark keeps the bound: "
           + "; ".join(f"{lv}, {on}, {la}" for lv, on, la in bench_hold) + "."
           if bench_hold else "No benchmark keeps the bound where it fails."),
        "", *[f"![envelope {c}](sweeps/envelope_{c}.png)" for c in laws], ""]
    return lines


def inertia_sensitivity(summaries: dict, sweeps: Path) -> list[str]:
    """Every law's sensitivity to scenario 5's inertial draw, on the paper's setting and on
    the fast trajectory with gravity drawn too."""
    doc = _load(sweeps / "inertia.json")
    if doc is None:
        return []
    scales = doc["scales"]
    lines = ["## What scenario 5 can show", "",
             f"`python scenarios/sweep.py inertia` ({doc['tasks']} runs, "
             f"{doc.get('wall_s', '?')} s on {doc.get('workers', '?')} workers): every law with "
             "the inertial draw's standard deviation at " + ", ".join(f"{k:g}" for k in scales)
             + "× the published tolerances (seed 1, from 10 s), as max_i |E_i / E_i(scale 0) "
             "− 1| (— diverged):", "",
             "| setting | controller | " + " | ".join(f"× {k:g}" for k in scales) + " |",
             "|---|---|" + "---|" * len(scales)]
    for setting, by in doc["relative_change"].items():
        for c, v in by.items():
            lines.append(f"| {setting} | {label(c)} | " + " | ".join(e(x) for x in v) + " |")
    slow = doc["relative_change"].get("slow, inertia (the paper's)", {})
    top = max((x for v in slow.values() for x in v if x is not None), default=None)
    inertial, gravity = _slow_trajectory_loads()
    lines += ["", f"On the paper's setting no law's E moves by more than {e(top)} (relative) "
              f"even at {max(scales):g}× the tolerances: along the slow trajectory the "
              f"inertial torque M(q)ẍ_d is at most {e(inertial)} N·m against {e(gravity)} N·m "
              "of gravity, and the draw leaves gravity nominal. The paper's scenario 5 "
              "therefore cannot tell the laws apart (its printed rows repeat scenario 1's "
              "digit for digit). `inertia_uncertainty_fast` (the appendix's trajectory, 3× the "
              "tolerances, the gravity constants drawn too) "
              "is the scenario 5 that can: its Table 2 rows are above.", ""]
    return lines


def tuned(summaries: dict, sweeps: Path, tuning: Path) -> list[str]:
    """The same-budget optuna studies, and Table 2 and the envelope with their gains."""
    doc = _load(tuning / "tuned.json")
    if doc is None:
        return []
    studies = {law: _load(tuning / f"{law}.json") for law in doc["gains"]}
    any_ = next(iter(studies.values()))
    low, high = next(iter(any_["search_space"].values()))[:2]
    judged = tuning_claims(studies)
    lines = ["## Every law tuned with the same budget", "",
             f"`python scenarios/tune.py` (optuna {any_['optuna']}, {any_['sampler']} seeded "
             f"{doc['seed']}, {doc['trials']} trials per law run one after the other, the first "
             "the hand-picked gains): per law, a log-uniform multiplier in "
             f"[{low:g}, {high:g}] on each tuned "
             f"gain; objective Σ_i E_i over {any_['scenario']} ({any_['duration_s']:g} s, "
             "in-process); constraint max_i |u_i| / limit_i ≤ 1 at the PUMA 560 limits (a "
             "diverged trial is infeasible). Budget, every trial and the best gains: "
             "`report/tuning/<law>.json`.", "",
             _paragraph("tuning.md.j2", claims=judged), "",
             "| controller | tuned gains (multiplier) | Σ E hand-picked | Σ E tuned | "
             "torque used, tuned | wall [s] |", "|---|---|---|---|---|---|"]
    for law, st in studies.items():
        b = st["best"]
        mult = ", ".join(f"{k} ×{v:.3g}" for k, v in (b or {}).get("multipliers", {}).items())
        lines.append(f"| {label(law)} | {mult or '— (no feasible trial)'} | "
                     f"{e(st['hand_picked']['objective'])} | {e((b or {}).get('objective'))} | "
                     f"{e((b or {}).get('torque_ratio'))} | {st['wall_s']} |")
    t = _load(sweeps / "tuned.json")
    if t:
        free = {(r["scenario"], r["controller"]): r for r in t["results"]
                if not r["torque_limited"]}
        lim = {(r["scenario"], r["controller"]): r for r in t["results"] if r["torque_limited"]}
        hp_lim = {(r["scenario"], r["controller"]): r
                  for r in (_load(sweeps / "torque.json") or {}).get("results", [])}
        lines += ["", f"**Table 2 with the tuned gains** (`python scenarios/sweep.py tuned`, "
                  f"{t['tasks']} runs): E and the bound with the hand-picked gains (from the "
                  "summaries) beside the tuned, unlimited and at the torque limits.", "",
                  "| scenario | controller | E hand-picked | E tuned | PPB hand-picked | "
                  "PPB tuned | diverged tuned [s] | PPB tuned at the limits | "
                  "PPB hand-picked at the limits |", "|---|---|---|---|---|---|---|---|---|"]
        for (s, c), r in free.items():
            hp = _runs(summaries, s).get(c) if s in summaries else None
            rl, hl = lim.get((s, c)), hp_lim.get((s, c))

            def yes(x):
                return "—" if x is None else "yes" if x["ppb_satisfied"] else "no"
            lines.append(f"| {s} | {label(c)} | "
                         + (", ".join(e(v) for v in hp["rms_rad"]) if hp else "—") + " | "
                         + ", ".join(e(v) for v in r["rms_rad"]) + f" | {yes(hp)} | {yes(r)} | "
                         f"{e(r['diverged_at_s'])} | {yes(rl)} | {yes(hl)} |")
        ranks: dict[str, list[str]] = {}
        for s in dict.fromkeys(k[0] for k in free):
            for tag, rows in (("hand-picked", {c: _runs(summaries, s)[c] for c in studies
                                              if s in summaries and c in _runs(summaries, s)}),
                              ("tuned", {c: free[(s, c)] for c in studies if (s, c) in free})):
                ok = {c: sum(r["rms_rad"]) for c, r in rows.items()
                      if r["diverged_at_s"] is None and r["ppb_satisfied"]}
                best = min(ok, key=ok.get) if ok else None
                ranks.setdefault(tag, []).append(f"{s} {label(best) if best else 'none'}")
        lines += ["", "Lowest Σ E per scenario, of the runs that keep the bound: with the "
                  "hand-picked gains " + ", ".join(ranks.get("hand-picked", [])) + "; with the "
                  "tuned gains " + ", ".join(ranks.get("tuned", [])) + ".", ""]
    env = _load(sweeps / "tuned_envelope.json")
    hp_env = _load(sweeps / "envelope.json")
    if env and hp_env:
        lines += [f"**The envelope with the tuned gains** (`python scenarios/sweep.py "
                  f"tuned_envelope`, {env['tasks']} runs): kept / lost / diverged cells, "
                  "hand-picked → tuned.", "",
                  "| controller | unlimited | at the torque limits |", "|---|---|---|"]
        for c in dict.fromkeys(r["controller"] for r in env["results"]):
            cells = []
            for tag in ("", " limited"):
                a, b = hp_env["outcomes"][c + tag], env["outcomes"][c + tag]
                cells.append(f"{a['kept']}/{a['lost']}/{a['diverged']} → "
                             f"{b['kept']}/{b['lost']}/{b['diverged']}")
            lines.append(f"| {label(c)} | {cells[0]} | {cells[1]} |")
        lines += ["", *[f"![tuned envelope {c}](sweeps/tuned_envelope_{c}.png)"
                        for c in dict.fromkeys(r["controller"] for r in env["results"])], ""]
    return lines


def _slow_trajectory_loads(duration_s: float = 60.0) -> tuple[float, float]:
    """(max ||M(x_d) xdd_d||, max ||G(x_d)||) [N m] along the slow trajectory, nominal model."""

    traj = by_name("slow")
    inertial = grav = 0.0
    for t in np.linspace(0.0, duration_s, 601):
        x, _, a = traj(float(t))
        inertial = max(inertial, float(np.linalg.norm(mass_matrix(np.array(x)) @ np.array(a))))
        grav = max(grav, float(np.linalg.norm(gravity(np.array(x)))))
    return inertial, grav
