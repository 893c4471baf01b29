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
from scenarios.analysis.scoring import bound_word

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


def runs_by_law(summaries: dict, scenario: str) -> dict[str, dict]:
    """Scenario ``scenario``'s runs in the summaries, by law."""
    return {r["controller"]: r for r in summaries[scenario]["runs"]}


def kept(r: dict) -> bool:
    """The run kept its scenario's bound from Ts on, and did not diverge."""
    return bool(r["ppb_satisfied"]) and r["diverged_at_s"] is None


def keeps_the_bound(summaries: dict, scenarios: list[str], law: str) -> Claim:
    """Claim 1 (for ``law``): ‖e1‖ < γ1 after Ts in every one of ``scenarios``."""
    runs = {s: runs_by_law(summaries, s)[law] for s in scenarios}
    return Claim(
        f"{law}_keeps_the_bound", f"{label(law)} keeps ‖e1‖ < γ1 after Ts in every scenario",
        "every scenario's run of the law keeps ‖e1‖ < γ1 (the scenario's bound) from Ts on "
        "and does not diverge",
        {"max_error_after_Ts_rad": {s: r["max_error_norm_after_settling_rad"]
                                    for s, r in runs.items()},
         "gamma1_rad": {s: r["bound"]["gamma1"] for s, r in runs.items()},
         "diverged_at_s": {s: r["diverged_at_s"] for s, r in runs.items()}},
        tuple(f"{s}/{law}" for s in scenarios),
        tuple(f"{s}/{law}" for s, r in runs.items() if not kept(r)))


def unstable_under_fault(summaries: dict) -> Claim:
    """Claim 2: PID and SMPID go unstable under the scenario 2 fault."""
    runs = runs_by_law(summaries, "fault")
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
    runs = runs_by_law(summaries, "fault_severe")
    against = [c for c in PAPER_FIVE if kept(runs[c]) != (c == "ppc")]
    return Claim(
        "only_the_pc_keeps_the_bound_at_b2_0.8", "Only the PC keeps the bound with b2 = 0.8",
        "in fault_severe the PC keeps its bound and none of the other four of the paper's "
        "five does",
        {"kept": {c: kept(runs[c]) for c in PAPER_FIVE},
         "max_error_after_Ts_rad": {c: runs[c]["max_error_norm_after_settling_rad"]
                                    for c in PAPER_FIVE}},
        tuple(f"fault_severe/{c}" for c in PAPER_FIVE),
        tuple(f"fault_severe/{c}" for c in against))


def settles_from_set2(summaries: dict, set2: tuple[float, float], law: str = "ppc") -> Claim:
    """Claim 4: Ts = 5 s is met from Set2 (scenario 4); ``set2`` = (Λ1(0), ξ̇(0)) of the PC
    at Set2's first sample (what the report says of the start)."""
    r = runs_by_law(summaries, "initial_out_of_bound")[law]
    return Claim(
        f"{law}_settles_from_set2", "Ts = 5 s is met from Set2 without control overshoot",
        "the run from Set2 keeps ‖e1‖ < γ1 from Ts on and does not diverge",
        {"diverged_at_s": r["diverged_at_s"], "max_abs_effort_Nm": max(r["max_abs_effort_Nm"]),
         "max_error_after_Ts_rad": r["max_error_norm_after_settling_rad"],
         "first_entry_s": r["first_entry_s"], "lambda1_0": set2[0], "xi_dot_0": set2[1]},
        (f"initial_out_of_bound/{law}",),
        () if kept(r) else (f"initial_out_of_bound/{law}",))


def adaptation_bounded(summaries: dict, scenarios: list[str],
                       adaptive: dict[str, tuple[float, float]]) -> Claim:
    """Claim 5: κ̂ and u stay bounded, in every one of ``scenarios`` (``adaptive``: scenario
    -> (max κ̂, max |ξ|) of its PC run)."""
    runs = {s: runs_by_law(summaries, s)["ppc"] for s in scenarios}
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


def write_claims(path: Path, claims: dict[str, Claim]) -> None:
    """The claims, judged, as JSON (``report/claims.json``)."""
    path.write_text(json.dumps({k: c.as_dict() for k, c in claims.items()}, indent=1) + "\n")


def number(x) -> str:
    """A number as the report shows it (3 significant figures, — for none)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.3g}"


def most(values) -> float | None:
    """The largest of ``values`` that are numbers, None (shown as —) when none is: their None
    entries (a run too short to have the value) skipped; NaN if one of them is NaN."""
    found = [x for x in values if isinstance(x, (int, float)) and not isinstance(x, bool)]
    if not found:
        return None
    return math.nan if any(x != x for x in found) else max(found)


def _outcome(r: dict) -> str:
    """A run as a cell: diverged at [s], kept or lost (its bound after Ts; n/a: it ended
    before Ts)."""
    if r["diverged_at_s"] is not None:
        return f"diverged {number(r['diverged_at_s'])}"
    return bound_word(r)


def _yes(r: dict | None) -> str:
    """A run's bound after Ts as a cell: yes, no, n/a (the run ended before Ts), or — for no
    run."""
    return "—" if r is None else bound_word(r, "yes", "no")


def _over(x: float | None) -> str:
    """A torque ratio as a cell, in bold where it exceeds the limit."""
    return "—" if x is None else f"**{number(x)}**" if x > 1.0 else number(x)


def environment() -> jinja2.Environment:
    """The report's templates (``templates/``): undefined names are errors; filters ``e``
    (:func:`number`), ``most`` (:func:`most`), ``g`` (a number as ``format(x, "g")``), ``khz``
    (a rate in Hz as kHz), ``label`` (a law's name in tables), ``outcome``, ``yes`` and
    ``over`` (a run, a run's bound and a torque ratio as table cells)."""
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True, autoescape=False)
    env.filters.update(e=number, most=most, g=lambda x: f"{x:g}", khz=lambda x: f"{x / 1000:g}",
                       label=label, outcome=_outcome, yes=_yes, over=_over)
    return env


def render(template: str, **context) -> str:
    """Template ``template`` of ``templates/`` rendered with ``context``."""
    return environment().get_template(template).render(**context)
