"""The paper's claims as data: each a :class:`Claim` computed from the runs it cites by a rule
that looks for its counter-examples, then written as prose by a template
(``templates/claims.md.j2``) and kept beside the report (``report/claims.json``).

A claim holds exactly when its rule finds no counter-example among the runs it cites; a run
that diverged is a counter-example of every claim about what a run keeps (it kept nothing),
never left out. Every law of a scenario is judged by the scenario's bound (each run's
``bound`` in its summary).
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import jinja2

from ppc_controller_node.laws import label
from ppc_controller_node.ppc import NUSSBAUM

#: max |u| [N·m] under which a run's effort counts as bounded (claim 5)
EFFORT_BOUND_NM = 1e4
#: the paper's five laws, in its table's order
PAPER_FIVE = ("pid", "smpid", "logblf", "tanblf", "ppc")
TEMPLATES = Path(__file__).resolve().parent / "templates"


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim, judged: the claim as the report quotes it, the rule that decides it, the
    numbers the rule read (by name), the runs it read (``scenario/controller``) and those that
    contradict it. It holds exactly when there is no counter-example."""

    key: str
    claim: str
    rule: str
    numbers: dict
    runs: tuple[str, ...]
    counter_examples: tuple[str, ...]

    @property
    def held(self) -> bool:
        return not self.counter_examples

    def as_dict(self) -> dict:
        """The claim as JSON data, with its verdict."""
        return {**dataclasses.asdict(self), "held": self.held}


def _runs(summaries: dict, scenario: str) -> dict[str, dict]:
    return {r["controller"]: r for r in summaries[scenario]["runs"]}


def _kept(r: dict) -> bool:
    """The run kept its scenario's bound from Ts on, and did not diverge."""
    return bool(r["ppb_satisfied"]) and r["diverged_at_s"] is None


def keeps_the_bound(summaries: dict, scenarios: list[str], law: str) -> Claim:
    """Claim 1 (for ``law``): ‖e1‖ < γ1 after Ts in every one of ``scenarios``."""
    runs = {s: _runs(summaries, s)[law] for s in scenarios}
    return Claim(
        f"{law}_keeps_the_bound", f"{label(law)} keeps ‖e1‖ < γ1 after Ts in every scenario",
        "every scenario's run of the law keeps ‖e1‖ < γ1 (the scenario's bound) from Ts on "
        "and does not diverge",
        {"max_error_after_Ts_rad": {s: r["max_error_norm_after_settling_rad"]
                                    for s, r in runs.items()},
         "gamma1_rad": {s: r["bound"]["gamma1"] for s, r in runs.items()},
         "diverged_at_s": {s: r["diverged_at_s"] for s, r in runs.items()}},
        tuple(f"{s}/{law}" for s in scenarios),
        tuple(f"{s}/{law}" for s, r in runs.items() if not _kept(r)))


def unstable_under_fault(summaries: dict) -> Claim:
    """Claim 2: PID and SMPID go unstable under the scenario 2 fault."""
    runs = _runs(summaries, "fault")
    laws = ("pid", "smpid")
    return Claim(
        "pid_smpid_unstable_under_fault", "PID and SMPID go unstable under the scenario 2 fault",
        "both runs of scenario 2 (fault) diverge",
        {"diverged_at_s": {c: runs[c]["diverged_at_s"] for c in laws},
         "max_error_after_Ts_rad": {c: runs[c]["max_error_norm_after_settling_rad"]
                                    for c in laws}},
        tuple(f"fault/{c}" for c in laws),
        tuple(f"fault/{c}" for c in laws if runs[c]["diverged_at_s"] is None))


def only_the_pc_keeps_it(summaries: dict) -> Claim:
    """Claim 3: of the paper's five, only the PC keeps the bound with b2 = 0.8."""
    runs = _runs(summaries, "fault_severe")
    against = [c for c in PAPER_FIVE if _kept(runs[c]) != (c == "ppc")]
    return Claim(
        "only_the_pc_keeps_the_bound_at_b2_0.8", "Only the PC keeps the bound with b2 = 0.8",
        "in fault_severe the PC keeps its bound and none of the other four of the paper's "
        "five does",
        {"kept": {c: _kept(runs[c]) for c in PAPER_FIVE},
         "max_error_after_Ts_rad": {c: runs[c]["max_error_norm_after_settling_rad"]
                                    for c in PAPER_FIVE}},
        tuple(f"fault_severe/{c}" for c in PAPER_FIVE),
        tuple(f"fault_severe/{c}" for c in against))


def settles_from_set2(summaries: dict, set2: tuple[float, float], law: str = "ppc") -> Claim:
    """Claim 4: Ts = 5 s is met from Set2 (scenario 4); ``set2`` = (Λ1(0), ξ̇(0)) of the PC
    at Set2's first sample (what the report says of the start)."""
    r = _runs(summaries, "initial_out_of_bound")[law]
    return Claim(
        f"{law}_settles_from_set2", "Ts = 5 s is met from Set2 without control overshoot",
        "the run from Set2 keeps ‖e1‖ < γ1 from Ts on and does not diverge",
        {"diverged_at_s": r["diverged_at_s"], "max_abs_effort_Nm": max(r["max_abs_effort_Nm"]),
         "max_error_after_Ts_rad": r["max_error_norm_after_settling_rad"],
         "first_entry_s": r["first_entry_s"], "lambda1_0": set2[0], "xi_dot_0": set2[1]},
        (f"initial_out_of_bound/{law}",),
        () if _kept(r) else (f"initial_out_of_bound/{law}",))


def adaptation_bounded(summaries: dict, scenarios: list[str],
                       adaptive: dict[str, tuple[float, float]]) -> Claim:
    """Claim 5: κ̂ and u stay bounded, in every one of ``scenarios`` (``adaptive``: scenario
    -> (max κ̂, max |ξ|) of its PC run)."""
    runs = {s: _runs(summaries, s)["ppc"] for s in scenarios}
    u = {s: max(r["max_abs_effort_Nm"]) for s, r in runs.items()}
    kappa = {s: adaptive[s][0] for s in scenarios}
    bad = [s for s in scenarios if runs[s]["diverged_at_s"] is not None
           or not math.isfinite(kappa[s]) or not u[s] < EFFORT_BOUND_NM]
    return Claim(
        "kappa_hat_and_u_bounded", "κ̂ and u stay bounded",
        f"every scenario's PC run ends without diverging, with max κ̂ finite and max |u| "
        f"below {EFFORT_BOUND_NM:g} N·m",
        {"max_kappa_hat": kappa, "max_abs_effort_Nm": u,
         "diverged_at_s": {s: r["diverged_at_s"] for s, r in runs.items()}},
        tuple(f"{s}/ppc" for s in scenarios), tuple(f"{s}/ppc" for s in bad))


def paper_claims(summaries: dict, scenarios: list[str], adaptive: dict,
                 set2: tuple[float, float], variants: list[str]) -> dict[str, Claim]:
    """The paper's five claims judged on its law (``ppc``) over ``scenarios``, then claim 1
    and claim 4 for each of the PC's named ``variants``; by key."""
    out = [keeps_the_bound(summaries, scenarios, "ppc"), unstable_under_fault(summaries),
           only_the_pc_keeps_it(summaries), settles_from_set2(summaries, set2),
           adaptation_bounded(summaries, scenarios, adaptive)]
    for v in variants:
        out += [keeps_the_bound(summaries, scenarios, v), settles_from_set2(summaries, set2, v)]
    return {c.key: c for c in out}


def _search_id(r: dict) -> str:
    g = r["gains"]
    return (f"{r['scenario']}/{r['variant']}/{g['nussbaum']}/{r['rate_hz'] / 1000:g} kHz/"
            f"xi0={g['xi0']:g}")


def _nussbaum_at(name: str, xi: float) -> float:
    """N(ξ) of the shipped Nussbaum function ``name`` (:data:`ppc.NUSSBAUM`)."""
    return NUSSBAUM[name](float(xi))


def search_claims(search: dict) -> dict[str, Claim]:
    """What the sign search's sweep (``report/sweeps/search.json``) says of the paper's law
    (its ``literal`` runs), each claim with the runs that contradict it:

    - ``literal_diverges_from_zero``: from ξ(0) = 0 (N(ξ(0)) = 0, no sign) in
      ``unknown_direction`` it diverges at every rate and for every shipped N;
    - ``literal_needs_the_sign``: in ``unknown_direction`` it keeps the bound only from a ξ(0)
      where N(ξ(0)) < 0 already gives u = N Λ2 e2 the stabilising sign (g = M⁻¹ > 0);
    - ``literal_never_after_reversal``: in ``polarity_reversal`` it never keeps the bound."""
    lit = [r for r in search["results"] if r["variant"] == "literal"]
    unknown = [r for r in lit if r["scenario"] == "unknown_direction"]
    zero = [r for r in unknown if r["gains"]["xi0"] == 0.0]
    reversal = [r for r in lit if r["scenario"] == "polarity_reversal"]
    rates = sorted({r["rate_hz"] for r in lit})
    signed = {_search_id(r): _nussbaum_at(r["gains"]["nussbaum"], r["gains"]["xi0"])
              for r in unknown}
    diverged = [r["diverged_at_s"] for r in zero if r["diverged_at_s"] is not None]
    out = [
        Claim("literal_diverges_from_zero",
              "from ξ(0) = 0 the paper's law diverges at every rate and for every shipped N",
              "every literal run of the search from ξ(0) = 0 in unknown_direction diverges",
              {"runs": len(zero), "divergent_runs": len(diverged),
               "latest_divergence_s": max(diverged, default=None), "rates_hz": rates,
               "nussbaums": sorted({r["gains"]["nussbaum"] for r in zero})},
              tuple(_search_id(r) for r in zero),
              tuple(_search_id(r) for r in zero if r["diverged_at_s"] is None)),
        Claim("literal_needs_the_sign",
              "the paper's law keeps the bound only where N(ξ(0)) < 0 supplies the sign",
              "no literal run in unknown_direction keeps the bound from a ξ(0) with "
              "N(ξ(0)) ≥ 0 (u = N Λ2 e2 and g = M⁻¹ > 0: N < 0 is the stabilising sign)",
              {"kept": sum(_kept(r) for r in unknown), "runs": len(unknown),
               "kept_with_N_xi0": {_search_id(r): signed[_search_id(r)]
                                   for r in unknown if _kept(r)}},
              tuple(_search_id(r) for r in unknown),
              tuple(_search_id(r) for r in unknown
                    if _kept(r) and signed[_search_id(r)] >= 0.0)),
        Claim("literal_never_after_reversal",
              "after a polarity reversal the paper's law never keeps the bound",
              "no literal run in polarity_reversal keeps the bound",
              {"runs": len(reversal), "kept": sum(_kept(r) for r in reversal)},
              tuple(_search_id(r) for r in reversal),
              tuple(_search_id(r) for r in reversal if _kept(r)))]
    return {c.key: c for c in out}


#: a best multiplier within this factor of its box's bound sits "at the edge"
EDGE_FACTOR = 1.25


def tuning_claims(studies: dict[str, dict]) -> dict[str, Claim]:
    """What the same-budget tuning (``report/tuning/<law>.json``, one study per law) shows:

    - ``tuned_inside_the_box``: every law's best gains lie inside the searched box, none within
      :data:`EDGE_FACTOR` of a bound (where one does, the box, not the law, set the tuned
      row);
    - ``tuning_torque_binds``: the torque constraint (max_i |u_i| / limit_i ≤ 1) decided at
      least one trial of some law (a trial that did not diverge and exceeded it)."""
    edge, ratios, gains = {}, {}, []
    diverged = {}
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
    over = [law for law, st in studies.items() if any(
        t.get("torque_ratio") is not None and t["torque_ratio"] > 1.0 for t in st["history"])]
    out = [
        Claim("tuned_inside_the_box", "no law's best gain sits at the edge of the searched box",
              f"no best multiplier within ×{EDGE_FACTOR:g} of its box's bounds",
              {"edge_factor": EDGE_FACTOR, "best_at_edge": edge},
              tuple(gains), tuple(edge)),
        Claim("tuning_torque_binds", "the torque limits constrained the tuning",
              "some trial that did not diverge exceeded a torque limit (ratio > 1)",
              {"largest_torque_ratio": ratios, "diverged_trials": diverged,
               "trials": {law: len(st["history"]) for law, st in studies.items()}},
              tuple(studies), () if over else tuple(studies))]
    return {c.key: c for c in out}


def write_claims(path: Path, claims: dict[str, Claim]) -> None:
    """The claims, judged, as JSON (``report/claims.json``)."""
    path.write_text(json.dumps({k: c.as_dict() for k, c in claims.items()}, indent=1) + "\n")


def number(x) -> str:
    """A number as the report shows it (3 significant figures, — for none)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.3g}"


def environment() -> jinja2.Environment:
    """The report's templates (``templates/``): undefined names are errors; filters ``e``
    (:func:`number`), ``g`` (a number as ``format(x, "g")``) and ``label`` (a law's name in
    tables)."""
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True, autoescape=False)
    env.filters.update(e=number, g=lambda x: f"{x:g}", label=label)
    return env


def render(template: str, **context) -> str:
    """Template ``template`` of ``templates/`` rendered with ``context``."""
    return environment().get_template(template).render(**context)
