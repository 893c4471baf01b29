"""The verdicts of the report's sections as data: each a :class:`~scenarios.analysis.claims.Claim`
computed by a rule over the sweep or experiment results it cites, with every result that
contradicts it (``scenarios/analysis/sections.py`` renders them with
``templates/sections/*.md.j2``; ``report/claims.json`` keeps them beside the paper's claims).

A claim about what runs keep holds exactly when no run it cites contradicts it; a claim that
something happens somewhere ("the torque constraint bound", "the region is ragged") holds when
its rule finds an instance, and then its counter-examples are empty; when it finds none, every
run it read is a counter-example. A run's bound is its scenario's (each result's
``ppb_satisfied``), the same for every law.
"""
from __future__ import annotations

import math

from ppc_controller_node.ppc import NUSSBAUM
from scenarios.analysis.claims import Claim, kept, runs_by_law
from scenarios.analysis.scoring import torque_ratio
from scenarios.analysis.studies import PAPER_SCENARIOS, outcome_of

#: "within 1 %": a 5 kHz E within this fraction of its continuous-time limit
WITHIN = 0.01
#: a relative change of E at or below this shows no response (scenario 5's draw)
NO_RESPONSE = 0.01
#: E "grows" under backlash where E(backlash) / E(scenario 1) exceeds this
GROWS = 1.1
#: E_i "equal over the joints" where max_i E_i / min_i E_i is below this
EQUAL_SPREAD = 1.5
#: "E ∝ 1/k1": doubling k1 scales E by 0.5 within this; "independent of k1": by 1 within it
SCALING_TOLERANCE = 0.1
#: the rate "explains" a gap where E at 5 kHz is off its continuous-time limit by more than this
RATE_EXPLAINS = 0.5
#: a best multiplier within this factor of its box's bound sits "at the edge"
EDGE_FACTOR = 1.25
#: where N(ξ) = ξ² sin ξ leaves its stabilising lobe (π, 2π)
LOBE_END = 2.0 * math.pi


def by_key(*claims: Claim) -> dict[str, Claim]:
    return {c.key: c for c in claims}


def _exists(key: str, claim: str, rule: str, numbers: dict, runs: list[str],
            found: list[str]) -> Claim:
    """A claim that something happens somewhere: held when ``found`` names an instance."""
    return Claim(key, claim, rule, {**numbers, "instances": found}, tuple(runs),
                 () if found else tuple(runs))


# ---------------------------------------------------------------- the continuous-time limit
def _cell(c: dict) -> str:
    return f"{c['scenario']}/{c['controller']}/joint {c['joint']}"


def off_limit(c: dict) -> float | None:
    """|E(5 kHz) / E∞ − 1| of a cell of the convergence study (None: no limit)."""
    return None if c["limit"] is None else abs(c["E"][0] / c["limit"] - 1.0)


def limit_claims(doc: dict) -> dict[str, Claim]:
    """``report/sweeps/limit.json``: ``table2_is_the_continuous_laws``: every Table 2 cell
    kept at 5 kHz has a continuous-time limit E∞ and its 5 kHz E within :data:`WITHIN` of it
    (a law whose sampled form depends on h, as PC+limit's L / (|N| Λ2 h), has no such limit
    to be within)."""
    cells = doc["cells"]
    survived = [c for c in cells if c["outcome"][0] == "kept"]
    off = {_cell(c): off_limit(c) for c in survived}
    return by_key(Claim(
        "table2_is_the_continuous_laws",
        "where a run keeps the bound at 5 kHz, its Table 2 E is the continuous-time law's",
        f"every cell kept at 5 kHz has an extrapolated E∞ and its 5 kHz E within "
        f"{WITHIN:.0%} of it",
        {"cells": len(cells), "kept_at_5khz": len(survived), "within": WITHIN,
         "off_limit": off, "rates_hz": cells[0]["rates_hz"] if cells else []},
        tuple(off), tuple(k for k, v in off.items() if v is None or v > WITHIN)))


def offset_claims(doc: dict) -> dict[str, Claim]:
    """``report/sweeps/offset_rate.json``: ``offset_edge_grows_with_rate``: the largest
    initial offset the paper's PC keeps grows from each rate to the next (the failure from an
    offset is then the sampled loop's; where it stops growing these runs cannot tell)."""
    res = doc["results"]
    rates = sorted({r["rate_hz"] for r in res})
    edge = {rt: max((r["initial_offset"][1] for r in res
                     if r["rate_hz"] == rt and kept(r)), default=None) for rt in rates}
    stalled = [f"{b / 1000:g} kHz" for a, b in zip(rates, rates[1:])
               if edge[b] is None or (edge[a] is not None and edge[b] <= edge[a])]
    return by_key(Claim(
        "offset_edge_grows_with_rate",
        "the largest initial offset the paper's PC keeps grows with the rate",
        "the largest offset kept at each rate exceeds the largest kept at the rate below",
        {"largest_offset_kept_rad": {f"{rt:g}": v for rt, v in edge.items()}},
        tuple(f"{rt / 1000:g} kHz" for rt in rates), tuple(stalled)))


# ------------------------------------------------------------------ the continuous-time baseline
#: the labels of a failure of the sampled law at 5 kHz, by what the continuous-time run shows
SAMPLING, LAWS, UNDECIDED = "the sampling's", "the law's", "undecided"


def _sampled(cont_case: dict, limit: dict | None, offsets: dict | None,
             search: dict | None, rates: dict | None = None) -> list[tuple[float, str]]:
    """(rate [Hz], outcome) of the sampled runs of a continuous-time case, by rate: the
    convergence study's (a Table 2 cell), the offset map's, the sign search's (from ξ(0) = 0
    with ξ² cos ξ), else the rate search's runs of its scenario and law."""
    s, c = cont_case["scenario"], cont_case["controller"]
    if cont_case["study"] == "reversal":
        run = next((r for r in (rates or {}).get("results", [])
                    if (r["scenario"], r["controller"]) == (s, c)), None)
        return [(t["rate_hz"], outcome_of(t)) for t in run["trace"]] if run else []
    if cont_case["study"] == "table2":
        cell = next((x for x in (limit or {}).get("cells", [])
                     if (x["scenario"], x["controller"], x["joint"]) == (s, c, 1)), None)
        return list(zip(cell["rates_hz"], cell["outcome"])) if cell else []
    if cont_case["study"] == "offset":
        off = cont_case["initial_offset"][1]
        return sorted((r["rate_hz"], outcome_of(r)) for r in (offsets or {}).get("results", [])
                      if r["controller"] == c and r["initial_offset"][1] == off)
    return sorted((r["rate_hz"], outcome_of(r)) for r in (search or {}).get("results", [])
                  if r["scenario"] == s and r["variant"] == "literal"
                  and r["gains"]["nussbaum"] == "xi2_cos" and r["gains"]["xi0"] == 0.0)


def label_failures(cont: dict, limit: dict | None, offsets: dict | None,
                   search: dict | None, rates: dict | None = None,
                   rate_hz: float = 5000.0) -> list[dict]:
    """Every case of the continuous-time baseline (``continuous.json``) whose sampled run at
    ``rate_hz`` does not keep the bound, labelled by evidence: :data:`SAMPLING` where the
    continuous-time law keeps it at every tolerance, :data:`LAWS` where it keeps it at none,
    :data:`UNDECIDED` where the tolerances disagree (or no sampled run was found); with the
    sampled rates that kept it."""
    out = []
    for case in cont["cells"]:
        sampled = _sampled(case, limit, offsets, search, rates)
        at = dict(sampled).get(rate_hz)
        if at is None or at == "kept":
            continue
        kept = [o == "kept" for o in case["outcome"]]
        label = SAMPLING if all(kept) else LAWS if not any(kept) else UNDECIDED
        out.append({"case": case["case"], "sampled": at, "continuous": case["outcome"],
                    "label": label, "kept_at_hz": [r for r, o in sampled if o == "kept"],
                    "rates_hz": [r for r, _ in sampled]})
    return out


def continuous_claims(cont: dict, limit: dict | None, offsets: dict | None,
                      search: dict | None, rates: dict | None = None) -> dict[str, Claim]:
    """``report/sweeps/continuous.json`` against the sampled runs at 5 kHz:

    - ``sampled_failures_are_the_laws``: every case the sampled law fails at 5 kHz, the law
      fails in continuous time too (at every tolerance): a case it keeps there is a
      counter-example, a failure of the sampling;
    - ``continuous_runs_resolved``: every case gives the same outcome at every tolerance and
      moves its E by at most :data:`WITHIN` between them (the tolerance study)."""
    labels = label_failures(cont, limit, offsets, search, rates)
    cases = [c["case"] for c in cont["cells"]]
    unresolved = [c["case"] for c in cont["cells"] if not c["agreed"] or (
        c["tolerance_change"] is not None and c["tolerance_change"] > WITHIN)]
    return by_key(
        Claim("sampled_failures_are_the_laws",
              "where the sampled PC fails at 5 kHz, the law fails in continuous time too",
              "every case not kept at 5 kHz is not kept by the continuous-time law at any "
              "tolerance",
              {"labels": {x["case"]: x["label"] for x in labels},
               "kept_at_hz": {x["case"]: x["kept_at_hz"] for x in labels}},
              tuple(x["case"] for x in labels),
              tuple(x["case"] for x in labels if x["label"] != LAWS)),
        Claim("continuous_runs_resolved",
              "the continuous-time runs do not depend on the solver's tolerance",
              f"every case has one outcome at every tolerance and its E moves by at most "
              f"{WITHIN:.0%} of max_i E_i between them",
              {"rtols": cont.get("rtols"),
               "tolerance_change": {c["case"]: c["tolerance_change"] for c in cont["cells"]}},
              tuple(cases), tuple(unresolved)))


# ------------------------------------------------------------------------ the rate a law needs
def rate_claims(doc: dict) -> dict[str, Claim]:
    """``report/sweeps/rate.json`` (a bisection per law x scenario over its rate grid):

    - ``every_law_has_a_rate``: every law keeps the bound in every scenario at some rate of
      the grid (a law x scenario kept at none is a counter-example);
    - ``rate_search_monotone``: in every search's runs no rate keeps the bound below a rate
      that loses it (the bisection's assumption, checked on the runs it made)."""
    res = doc["results"]
    ids = [f"{r['scenario']}/{r['controller']}" for r in res]
    ragged = []
    for i, r in zip(ids, res):
        ok = [t["ppb_satisfied"] is True and t["diverged_at_s"] is None for t in r["trace"]]
        if any(a and not b for a, b in zip(ok, ok[1:])):
            ragged.append(i)
    top = max(doc["rate_grid_hz"])

    def needs(scenarios) -> dict:
        out: dict = {}
        for r in res:
            if r["scenario"] in scenarios:
                law, rate = out.setdefault(r["controller"], 0.0), r["lowest_rate_hz"]
                out[r["controller"]] = None if law is None or rate is None else max(law, rate)
        return out
    return by_key(
        Claim("every_law_has_a_rate",
              "every law keeps the bound in every scenario at some control rate",
              f"each law x scenario keeps the bound at some rate of the grid, up to "
              f"{top / 1000:g} kHz",
              {"grid_top_hz": top,
               "rate_each_law_needs_hz": needs({r["scenario"] for r in res}),
               "rate_each_law_needs_in_the_papers_hz": needs(PAPER_SCENARIOS)},
              tuple(ids), tuple(i for i, r in zip(ids, res) if r["lowest_rate_hz"] is None)),
        Claim("rate_search_monotone",
              "a law kept at one rate is kept at every faster rate tried",
              "no search's runs keep the bound at a rate below one where they lose it",
              {"runs": sum(len(r["trace"]) for r in res)}, tuple(ids), tuple(ragged)))


# ------------------------------------------------------------------------------- the envelope
def _envelope_cell(r: dict) -> str:
    return f"{r['level']}/{r['onset']}/{r['layout']}"


def envelope_claims(doc: dict) -> dict[str, Claim]:
    """``report/sweeps/envelope.json``: ``pc_envelope_failures_past_2pi``: in every unlimited
    cell where the paper's PC does not keep the bound, ξ went past 2π (where ξ² sin ξ leaves
    its stabilising lobe)."""
    lost = [r for r in doc["results"] if r["controller"] == "ppc" and not r["torque_limited"]
            and outcome_of(r) != "kept"]
    return by_key(Claim(
        "pc_envelope_failures_past_2pi",
        "where the paper's PC fails in the envelope, ξ has gone past 2π",
        "every unlimited cell the PC does not keep has max ξ > 2π",
        {"not_kept": len(lost),
         "past_2pi": sum((r.get("xi_max") or 0.0) > LOBE_END for r in lost),
         "max_xi": {_envelope_cell(r): r.get("xi_max") for r in lost}},
        tuple(_envelope_cell(r) for r in lost),
        tuple(_envelope_cell(r) for r in lost if not (r.get("xi_max") or 0.0) > LOBE_END)))


# ------------------------------------------------------------------------------ scenario 5
def inertia_claims(doc: dict) -> dict[str, Claim]:
    """``report/sweeps/inertia.json`` (its first setting the paper's, its second the fast
    trajectory with gravity drawn): ``paper_inertia_shows_nothing``: on the paper's setting no
    law's E moves by more than :data:`NO_RESPONSE` at any scale (a diverged run moved);
    ``fast_inertia_shows_a_response``: on the fast setting some law's E does."""
    (paper, slow), (fast, quick) = list(doc["relative_change"].items())[:2]
    scales = doc["scales"]

    def moved(by: dict) -> list[str]:
        return [f"{law} ×{k:g}" for law, v in by.items() for k, x in zip(scales, v)
                if x is None or x > NO_RESPONSE]

    def largest(by: dict) -> dict:
        return {law: max((x for x in v if x is not None), default=None) for law, v in by.items()}

    every = [f"{law} ×{k:g}" for law in slow for k in scales]
    return by_key(
        Claim("paper_inertia_shows_nothing",
              "on the paper's scenario 5 the inertial draw moves no law's E",
              f"on '{paper}' every law's max_i |E_i / E_i(scale 0) − 1| ≤ {NO_RESPONSE:g} at "
              "every scale (a diverged run moved)",
              {"setting": paper, "threshold": NO_RESPONSE, "largest": largest(slow)},
              tuple(every), tuple(moved(slow))),
        _exists("fast_inertia_shows_a_response",
                "on the fast trajectory with gravity drawn the draw moves E",
                f"on '{fast}' some law's max_i |E_i / E_i(scale 0) − 1| > {NO_RESPONSE:g}",
                {"setting": fast, "threshold": NO_RESPONSE, "largest": largest(quick)},
                [f"{law} ×{k:g}" for law in quick for k in scales], moved(quick)))


# ----------------------------------------------------------------------------- benchmarks



def benchmark_claims(summaries: dict, instability: dict | None = None) -> dict[str, Claim]:
    """The summaries, and ``instability`` (``experiments.json``'s gain-scale experiment):

    - ``pc_tracks_better_than_smpid`` (the paper's §4.3 ranking): in each of the paper's five
      scenarios the PC's E is at most SMPID's on every joint (a PC run that diverged is a
      counter-example on every joint, one of SMPID's on none);
    - ``backlash_degrades_pid_and_logblf`` (the paper): PID's and LogBLF's E each grow by more
      than :data:`GROWS` × on some joint under backlash;
    - ``no_gain_scale_destabilises``: no scale of PID's or SMPID's gains makes it diverge in
      scenario 2."""
    pairs, worse = [], []
    for s in PAPER_SCENARIOS:
        r = runs_by_law(summaries, s)
        for i in range(3):
            pairs.append(f"{s} joint {i + 1}")
            if r["ppc"]["diverged_at_s"] is not None or (
                    r["smpid"]["diverged_at_s"] is None
                    and r["smpid"]["rms_rad"][i] < r["ppc"]["rms_rad"][i]):
                worse.append(pairs[-1])
    n, b = runs_by_law(summaries, "normal"), runs_by_law(summaries, "backlash")
    grown = {c: [i + 1 for i in range(3) if n[c]["rms_rad"][i]
                 and b[c]["rms_rad"][i] / n[c]["rms_rad"][i] > GROWS] for c in n}
    out = [
        Claim("pc_tracks_better_than_smpid",
              "the PC tracks better than SMPID (the paper's §4.3)",
              "in each of the paper's five scenarios, E_i(PC) ≤ E_i(SMPID) on every joint",
              {"smpid_better": worse}, tuple(pairs), tuple(worse)),
        Claim("backlash_degrades_pid_and_logblf",
              "PID and LogBLF degrade under backlash (the paper)",
              f"PID's and LogBLF's E each grow by more than {GROWS:g}× on some joint in "
              "scenario 3 against scenario 1",
              {"grows": GROWS, "joints_grown": grown,
               "largest_ratio": max(b[c]["rms_rad"][i] / n[c]["rms_rad"][i]
                                    for c in n for i in range(3) if n[c]["rms_rad"][i])},
              ("backlash/pid", "backlash/logblf"),
              tuple(f"backlash/{c}" for c in ("pid", "logblf") if not grown[c]))]
    if instability:
        res = instability["results"]
        ids = [f"{r['controller']} ×{r['scale']:g}" for r in res]
        out.append(Claim(
            "no_gain_scale_destabilises",
            "no scale of PID's or SMPID's gains makes it diverge under the scenario 2 fault",
            "no run of the gain-scale experiment diverges",
            {"scales": instability["scales"],
             "diverged_at_s": {i: r["diverged_at_s"] for i, r in zip(ids, res)
                               if r["diverged_at_s"] is not None}},
            tuple(ids), tuple(i for i, r in zip(ids, res) if r["diverged_at_s"] is not None)))
    return by_key(*out)


# ----------------------------------------------------------------- why the numbers differ
def differ_claims(differ: dict, limit: dict | None) -> dict[str, Claim]:
    """``experiments.json``'s ``differ`` and ``limit.json``: each hypothesis's predictions for
    the paper's PC row in scenario 1, judged on the experiment that tests it (H1, H2: E_i equal
    over the joints, max/min < :data:`EQUAL_SPREAD`, and the dependence on k1; H3: E at 5 kHz
    off its continuous-time limit by more than :data:`RATE_EXPLAINS`; H4: equal E_i under a
    one-sample delay)."""
    x = differ["experiments"]
    tau = differ["tau_s"] * 1e3
    names = {"ff": "without the x_d feed-forward",
             "ff2": "without the x_d feed-forward, k1 doubled",
             "mis": f"q scored against x_d(t - {tau:.1f} ms)",
             "mis2": f"q scored against x_d(t - {tau:.1f} ms), k1 doubled",
             "delay": "one-sample measurement delay"}

    def equal(key: str, name: str, hypothesis: str) -> Claim:
        v = x[names[name]]
        ok = v["spread"] is not None and v["spread"] < EQUAL_SPREAD
        return Claim(key, f"{hypothesis}: E_i equal over the joints",
                     f"max_i E_i / min_i E_i < {EQUAL_SPREAD:g} in '{names[name]}'",
                     {"spread": v["spread"]}, (names[name],), () if ok else (names[name],))

    def scaling(key: str, name: str, hypothesis: str, factor: float, what: str) -> Claim:
        ratio = max(x[names[name + "2"]]["E"]) / max(x[names[name]]["E"])
        ok = abs(ratio - factor) < SCALING_TOLERANCE
        return Claim(key, f"{hypothesis}: {what}",
                     f"doubling k1 scales max_i E_i by {factor:g} ± {SCALING_TOLERANCE:g}",
                     {"ratio": ratio}, (names[name + "2"],), () if ok else (names[name + "2"],))

    pc = [c for c in (limit or {}).get("cells", [])
          if c["scenario"] == "normal" and c["controller"] == "ppc" and c["limit"]]
    rate_dep = max((off_limit(c) for c in pc), default=None)
    rate_cells = tuple(_cell(c) for c in pc) or ("limit.json",)
    return by_key(
        equal("h1_equal_errors", "ff", "H1, no feed-forward"),
        scaling("h1_error_inverse_in_k1", "ff", "H1, no feed-forward", 0.5, "E ∝ 1/k1"),
        equal("h2_equal_errors", "mis", "H2, misaligned by τ"),
        scaling("h2_independent_of_k1", "mis", "H2, misaligned by τ", 1.0,
                "E independent of k1"),
        Claim("h3_rate_explains_the_gap", "H3, a coarse discretisation: E moves with the rate",
              f"E at 5 kHz off its continuous-time limit by more than {RATE_EXPLAINS:.0%} on "
              "some joint (the paper's PC, scenario 1)",
              {"largest_off_limit": rate_dep}, rate_cells,
              () if rate_dep is not None and rate_dep > RATE_EXPLAINS else rate_cells),
        equal("h4_delay_gives_equal_errors", "delay", "H4, a measurement delay"))


# --------------------------------------------------------------------------- the sign search
def search_id(r: dict) -> str:
    """A run of the sign search, as the claims name it."""
    g = r["gains"]
    return (f"{r['scenario']}/{r['variant']}/{g['nussbaum']}/{r['rate_hz'] / 1000:g} kHz/"
            f"xi0={g['xi0']:g}")


def _nussbaum_at(name: str, xi: float) -> float:
    """N(ξ) of the shipped Nussbaum function ``name`` (:data:`ppc.NUSSBAUM`)."""
    return NUSSBAUM[name](float(xi))


def search_claims(search: dict) -> dict[str, Claim]:
    """What the sign search's sweep (``report/sweeps/search.json``) says, each claim with the
    runs that contradict it. Of the paper's law (its ``literal`` runs):

    - ``literal_diverges_from_zero``: from ξ(0) = 0 (N(ξ(0)) = 0, no sign) in
      ``unknown_direction`` it diverges at every rate and for every shipped N;
    - ``literal_needs_the_sign``: in ``unknown_direction`` it keeps the bound only from a ξ(0)
      where N(ξ(0)) < 0 already gives u = N Λ2 e2 the stabilising sign (g = M⁻¹ > 0);
    - ``literal_never_after_reversal``: in ``polarity_reversal`` it never keeps the bound.

    Of every run: ``search_region_ragged``: some run loses the bound while the runs at the
    rates on both sides of it (same scenario, variant, N and ξ(0)) keep it;
    ``search_beyond_the_arm``: every run from ξ(0) = 0 (a search with no sign to start from)
    that keeps the bound needs more torque than the PUMA 560 has."""
    res = search["results"]
    lit = [r for r in res if r["variant"] == "literal"]
    unknown = [r for r in lit if r["scenario"] == "unknown_direction"]
    zero = [r for r in unknown if r["gains"]["xi0"] == 0.0]
    reversal = [r for r in lit if r["scenario"] == "polarity_reversal"]
    rates = sorted({r["rate_hz"] for r in res})
    signed = {search_id(r): _nussbaum_at(r["gains"]["nussbaum"], r["gains"]["xi0"])
              for r in unknown}
    diverged = [r["diverged_at_s"] for r in zero if r["diverged_at_s"] is not None]
    row: dict[tuple, dict[float, dict]] = {}
    for r in res:
        row.setdefault((r["scenario"], r["variant"], r["gains"]["nussbaum"],
                        r["gains"]["xi0"]), {})[r["rate_hz"]] = r
    isolated = [search_id(by[b]) for by in row.values() for a, b, c in zip(rates, rates[1:],
                                                                            rates[2:])
                if {a, b, c} <= set(by) and kept(by[a]) and kept(by[c]) and not kept(by[b])]
    found = [r for r in res if kept(r) and r["gains"]["xi0"] == 0.0]
    within = [search_id(r) for r in found if (torque_ratio(r) or 0.0) <= 1.0]
    return by_key(
        Claim("literal_diverges_from_zero",
              "from ξ(0) = 0 the paper's law diverges at every rate and for every shipped N",
              "every literal run of the search from ξ(0) = 0 in unknown_direction diverges",
              {"runs": len(zero), "divergent_runs": len(diverged),
               "latest_divergence_s": max(diverged, default=None),
               "kept_at_hz": {n: sorted(r["rate_hz"] for r in zero
                                        if r["gains"]["nussbaum"] == n and kept(r))
                              for n in sorted({r["gains"]["nussbaum"] for r in zero})},
               "rates_hz": sorted({r["rate_hz"] for r in lit}),
               "nussbaums": sorted({r["gains"]["nussbaum"] for r in zero})},
              tuple(search_id(r) for r in zero),
              tuple(search_id(r) for r in zero if r["diverged_at_s"] is None)),
        Claim("literal_needs_the_sign",
              "the paper's law keeps the bound only where N(ξ(0)) < 0 supplies the sign",
              "no literal run in unknown_direction keeps the bound from a ξ(0) with "
              "N(ξ(0)) ≥ 0 (u = N Λ2 e2 and g = M⁻¹ > 0: N < 0 is the stabilising sign)",
              {"kept": sum(kept(r) for r in unknown), "runs": len(unknown),
               "kept_with_N_xi0": {search_id(r): signed[search_id(r)]
                                   for r in unknown if kept(r)}},
              tuple(search_id(r) for r in unknown),
              tuple(search_id(r) for r in unknown
                    if kept(r) and signed[search_id(r)] >= 0.0)),
        Claim("literal_never_after_reversal",
              "after a polarity reversal the paper's law never keeps the bound",
              "no literal run in polarity_reversal keeps the bound",
              {"runs": len(reversal), "kept": sum(kept(r) for r in reversal)},
              tuple(search_id(r) for r in reversal),
              tuple(search_id(r) for r in reversal if kept(r))),
        _exists("search_region_ragged",
                "the region where the search keeps the bound is ragged in the rate",
                "some run loses the bound while the same search (scenario, variant, N, ξ(0)) "
                "keeps it at the rates on both sides",
                {}, [search_id(r) for r in res], isolated),
        Claim("search_beyond_the_arm",
              "where the search from ξ(0) = 0 keeps the bound it needs more torque than the "
              "PUMA 560 has",
              "every run of the search from ξ(0) = 0 that keeps the bound has "
              "max_i |u_i| / limit_i > 1",
              {"kept": len(found),
               "least_torque_ratio": min((torque_ratio(r) for r in found), default=None)},
              tuple(search_id(r) for r in found), tuple(within)))


# ---------------------------------------------------------------------------- the long horizon
def horizon_claims(doc: dict, kappa_max: dict[str, float], kappa_hat0: float,
                   searching: tuple[str, ...]) -> dict[str, Claim]:
    """``report/sweeps/horizon.json`` and the paper's PC's max κ̂ per scenario (``kappa_max``,
    from the recordings of Table 2; ``searching``: the scenarios whose sign is searched):

    - ``pc_horizon_failures_past_2pi``: every horizon run of the paper's PC that does not keep
      the bound had ξ past 2π;
    - ``deadzone_keeps_over_horizon``: PC+deadzone keeps the bound over the horizon in every
      scenario;
    - ``kappa_hat_stays_below_initial``: in every scenario whose sign is supplied and where
      the paper's PC kept the arm, max κ̂ ≤ κ̂(0) (κ̂ only decays)."""
    res = doc["results"]
    lost = [r for r in res if r["controller"] == "ppc" and not kept(r)]
    dead = [r for r in res if r["controller"] == "ppc_deadzone"]
    judged = {s: k for s, k in kappa_max.items() if s not in searching}
    return by_key(
        Claim("pc_horizon_failures_past_2pi",
              "over the long horizon the paper's PC fails only after ξ passed 2π",
              "every horizon run of the PC that does not keep the bound has max ξ > 2π",
              {"not_kept": len(lost), "runs": sum(r["controller"] == "ppc" for r in res),
               "max_xi": {r["scenario"]: r.get("xi_max") for r in lost}},
              tuple(f"{r['scenario']}/ppc" for r in lost),
              tuple(f"{r['scenario']}/ppc" for r in lost
                    if not (r.get("xi_max") or 0.0) > LOBE_END)),
        Claim("deadzone_keeps_over_horizon",
              "PC+deadzone keeps the bound over the long horizon",
              "every horizon run of ppc_deadzone keeps the bound",
              {"kept": sum(kept(r) for r in dead), "runs": len(dead)},
              tuple(f"{r['scenario']}/ppc_deadzone" for r in dead),
              tuple(f"{r['scenario']}/ppc_deadzone" for r in dead if not kept(r))),
        Claim("kappa_hat_stays_below_initial",
              "κ̂ never rises above κ̂(0) where the sign is supplied",
              f"max κ̂ ≤ κ̂(0) = {kappa_hat0:g} in every PC run of Table 2 whose sign is "
              "supplied (a run whose κ̂ is not finite rose)",
              {"max_kappa_hat": judged, "kappa_hat0": kappa_hat0,
               "largest": max((k for k in judged.values() if math.isfinite(k)), default=None)},
              tuple(f"{s}/ppc" for s in judged),
              tuple(f"{s}/ppc" for s, k in judged.items()
                    if not (math.isfinite(k) and k <= kappa_hat0))))


# ------------------------------------------------------------------------------- the tuning
def tuning_claims(studies: dict[str, dict]) -> dict[str, Claim]:
    """What the same-budget tuning (``report/tuning/<law>.json``, one study per law) shows:

    - ``tuned_inside_the_box``: every law's best gains lie inside the searched box, none within
      :data:`EDGE_FACTOR` of a bound (where one does, the box, not the law, set the tuned
      row);
    - ``tuning_torque_binds``: the torque limits acted on the tuning: some trial of some law
      that did not diverge asked more than a limit (max_i |u_i| / limit_i > 1, where the
      actuators saturate)."""
    edge, ratios, gains = {}, {}, []
    diverged, refused = {}, {}
    for law, st in studies.items():
        box = st["search_space"]
        gains += [f"{law}.{gain}" for gain in box]
        for gain, m in ((st.get("best") or {}).get("multipliers") or {}).items():
            low, high = box[gain][:2]
            if m >= high / EDGE_FACTOR or m <= low * EDGE_FACTOR:
                edge[f"{law}.{gain}"] = m
        ratios[law] = max((t["torque_ratio"] for t in st["history"]
                           if t.get("torque_ratio") is not None), default=None)
        diverged[law] = sum(t.get("diverged_at_s") is not None for t in st["history"])
        refused[law] = sum(t.get("objective") is None or any(
            c.get("ppb_satisfied") is False for c in (t.get("cases") or {}).values())
            for t in st["history"])
    over = [law for law, st in studies.items() if any(
        t.get("torque_ratio") is not None and t["torque_ratio"] > 1.0 for t in st["history"])]
    return by_key(
        Claim("tuned_inside_the_box", "no law's best gain sits at the edge of the searched box",
              f"no best multiplier within ×{EDGE_FACTOR:g} of its box's bounds",
              {"edge_factor": EDGE_FACTOR, "best_at_edge": edge},
              tuple(gains), tuple(edge)),
        Claim("tuning_torque_binds", "the torque limits acted on the tuning",
              "some trial that did not diverge asked more than a torque limit (ratio > 1)",
              {"largest_torque_ratio": ratios, "diverged_trials": diverged,
               "refused_trials": refused,
               "trials": {law: len(st["history"]) for law, st in studies.items()}},
              tuple(studies), () if over else tuple(studies)))
