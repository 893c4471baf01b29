"""The paper's claims as data (scenarios/analysis/claims.py): each verdict is its rule over
the runs it cites, the rule finds every counter-example, the prose says exactly the verdicts,
and the committed report's claims are those of its committed runs."""
from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import pytest

from scenarios.analysis import claims as cl
from scenarios.paper import CLAIMED, SCENARIOS, VARIANTS, claims

REPORT = Path(__file__).resolve().parents[1] / "report"
SUMMARIES = {s: json.loads((REPORT / "summaries" / f"{s}.json").read_text()) for s in SCENARIOS}
COMMITTED = json.loads((REPORT / "claims.json").read_text())
#: max κ̂ of each PC run, as the committed claims read it from the recordings
ADAPTIVE = {s: (v, 0.0) for s, v in
            COMMITTED["kappa_hat_and_u_bounded"]["numbers"]["max_kappa_hat"].items()}
SET2 = (COMMITTED["ppc_settles_from_set2"]["numbers"]["lambda1_0"],
        COMMITTED["ppc_settles_from_set2"]["numbers"]["xi_dot_0"])


def _judged(summaries: dict) -> dict[str, cl.Claim]:
    return cl.paper_claims(summaries, CLAIMED, ADAPTIVE, SET2, VARIANTS)


def _run(summaries: dict, scenario: str, law: str) -> dict:
    return next(r for r in summaries[scenario]["runs"] if r["controller"] == law)


def test_the_committed_report_and_claims_are_those_the_code_renders_from_the_committed_runs(
        tmp_path):
    """report.md and claims.json are what ``paper.py --report-only`` writes from the committed
    summaries and sweeps (the recordings' max κ̂ taken from the committed claims): no sentence
    or verdict of the committed report is typed or stale."""
    import shutil
    import types
    from scenarios.paper import write_report
    out = tmp_path / "report"
    shutil.copytree(REPORT, out, ignore=shutil.ignore_patterns("runs", "*.png"))
    for png in (REPORT / "figures").glob("*.png"):     # the report lists the figures it finds
        (out / "figures" / png.name).touch()
    write_report(out, SUMMARIES, ADAPTIVE, types.SimpleNamespace(backend="inprocess",
                                                                 duration=None))
    judged = json.loads((out / "claims.json").read_text())
    assert set(judged) == set(COMMITTED)
    for key, c in judged.items():
        assert c == COMMITTED[key], key
        assert c["held"] == (not c["counter_examples"])
        assert set(c["counter_examples"]) <= set(c["runs"]), key
    for name in ("report.md", "findings.md"):
        assert (out / name).read_text() == (REPORT / name).read_text(), name


def test_the_report_renders_from_runs_without_the_values_after_ts(tmp_path):
    """Runs that give no value after Ts (each run's bound columns None, as a run that
    diverged before Ts gives them) still make a whole report: "—" where a number is missing,
    never a template error."""
    import shutil
    import types
    from scenarios.paper import write_report
    out = tmp_path / "report"
    shutil.copytree(REPORT, out, ignore=shutil.ignore_patterns("runs", "*.png"))
    bare = copy.deepcopy(SUMMARIES)
    for doc in bare.values():
        for r in doc["runs"]:
            r.update(max_error_norm_after_settling_rad=None, ppb_satisfied=None,
                     rms_after_settling_rad=[None] * 3)
    write_report(out, bare, ADAPTIVE, types.SimpleNamespace(backend="inprocess", duration=None))
    text = (out / "report.md").read_text()
    assert "largest max ‖e1‖ after Ts under backlash is — rad" in text


def test_most_is_the_largest_number_and_none_when_there_is_none():
    assert cl.most([None, 2.0, 1, None]) == 2.0
    assert cl.most([None, None]) is None and cl.most([]) is None
    assert cl.most([1.0, float("inf")]) == float("inf")
    nan = cl.most([float("nan"), 3.0])
    assert nan != nan
    assert cl.environment().from_string("{{ [none, none] | most | e }}").render() == "—"


def test_every_verdict_the_findings_log_names_is_the_committed_claims():
    """docs/findings.md types no verdict: each it states names its claim (`key` holds / does
    not hold), and each is what report/claims.json says of that claim."""
    text = (REPORT.parent / "docs" / "findings.md").read_text()
    said = re.findall(r"`([A-Za-z0-9_.]+)` (holds|does not hold)", text)
    assert len(said) >= 20
    for key, verdict in said:
        assert key in COMMITTED, key
        assert COMMITTED[key]["held"] == (verdict == "holds"), (key, verdict)


#: what a finding says of a run: a sentence of a scenario's notes that says it names a claim
FINDING = re.compile(r"diverg|keeps? the bound|loses? the|lose the arm|\bfail|\bholds\b|"
                     r"unstable", re.I)


def test_a_scenario_file_states_no_finding_but_through_its_claim():
    """A scenario's ``notes`` say what was chosen and why; where a sentence speaks of what a
    law does there, it names the claim of report/claims.json that judges it."""
    import yaml
    from scenarios.config import SCENARIO_DIR
    checked = 0
    for path in sorted(SCENARIO_DIR.glob("*.yaml")):
        notes = yaml.safe_load(path.read_text()).get("notes") or ""
        for sentence in re.split(r"(?<=[.;])\s+", notes):
            if FINDING.search(sentence):
                checked += 1
                assert any(key in sentence for key in COMMITTED), (path.name, sentence)
    assert checked >= 2                     # the rule reads the notes it is about


def test_the_committed_report_says_each_verdict_of_claims_json_in_order():
    text = (REPORT / "report.md").read_text()
    part = text[text.index("## The paper's claims"):]
    part = part[:part.index("\n## ", 1)]
    marks = re.findall(r"\*\*(holds|does not hold here)\*\*", part)
    order = ["ppc_keeps_the_bound", "pid_smpid_unstable_under_fault",
             "only_the_pc_keeps_the_bound_at_b2_0.8", "ppc_settles_from_set2",
             "kappa_hat_and_u_bounded"]
    order += [k for v in VARIANTS for k in (f"{v}_keeps_the_bound", f"{v}_settles_from_set2")]
    assert marks == ["holds" if COMMITTED[k]["held"] else "does not hold here" for k in order]
    for k in order[:5]:
        for run in COMMITTED[k]["counter_examples"]:
            assert run in part, (k, run)             # every counter-example is named


@pytest.mark.parametrize("scenario, law, change, key, expect", [
    # claim 1: one scenario's lost bound is a counter-example, a diverged run is one too
    ("backlash", "ppc", {"ppb_satisfied": False}, "ppc_keeps_the_bound", "backlash/ppc"),
    ("normal", "ppc", {"diverged_at_s": 1.0}, "ppc_keeps_the_bound", "normal/ppc"),
    # claim 3: a benchmark that keeps the bound at b2 = 0.8 contradicts it, a PC that loses it too
    ("fault_severe", "ppc", {"ppb_satisfied": False},
     "only_the_pc_keeps_the_bound_at_b2_0.8", "fault_severe/ppc"),
    # claim 5: a diverged run is not left out, and an effort of 2e4 N·m is not bounded
    ("fault", "ppc", {"diverged_at_s": 3.0}, "kappa_hat_and_u_bounded", "fault/ppc"),
    ("normal", "ppc", {"max_abs_effort_Nm": [2e4, 0.0, 0.0]}, "kappa_hat_and_u_bounded",
     "normal/ppc"),
])
def test_the_rule_finds_a_counter_example_planted_in_the_runs(scenario, law, change, key,
                                                              expect):
    s = copy.deepcopy(SUMMARIES)
    _run(s, scenario, law).update(change)
    c = _judged(s)[key]
    assert expect in c.counter_examples and not c.held
    assert expect not in _judged(SUMMARIES)[key].counter_examples


def test_claim_2_names_the_benchmark_that_did_not_diverge():
    s = copy.deepcopy(SUMMARIES)
    _run(s, "fault", "pid")["diverged_at_s"] = 20.5
    _run(s, "fault", "smpid")["diverged_at_s"] = None
    assert _judged(s)["pid_smpid_unstable_under_fault"].counter_examples == ("fault/smpid",)


def test_a_claim_holds_when_its_runs_agree_and_the_prose_says_so():
    s = copy.deepcopy(SUMMARIES)
    for c in ("pid", "smpid"):
        _run(s, "fault", c)["diverged_at_s"] = 20.5
    for c in ("pid", "smpid", "logblf", "tanblf"):
        _run(s, "fault_severe", c)["ppb_satisfied"] = False
    judged = _judged(s)
    assert judged["pid_smpid_unstable_under_fault"].held
    assert judged["only_the_pc_keeps_the_bound_at_b2_0.8"].held
    _, lines = claims(s, ADAPTIVE)
    text = "\n".join(lines)
    assert re.search(r"2\. \*PID and SMPID go unstable under the scenario 2 fault\* — "
                     r"\*\*holds\*\*\. Divergence time: PID 20\.5, SMPID 20\.5", text)
    assert "Of the paper's five, these keep it here: PC;" in text
    marks = re.findall(r"\*\*(holds|does not hold here)\*\*", text)
    assert len(marks) == len(judged)                    # no verdict but the claims'


def test_a_claim_with_a_counter_example_cannot_be_made_to_hold():
    c = cl.Claim("k", "a claim", "a rule", {}, ("a/ppc",), ("a/ppc",))
    assert not c.held and c.as_dict()["held"] is False
    assert cl.Claim("k", "a claim", "a rule", {}, ("a/ppc",), ()).held


def _search_run(scenario: str, nussbaum: str, rate_hz: float, xi0: float,
                diverged_at_s: float | None, kept: bool, variant: str = "literal") -> dict:
    return {"scenario": scenario, "variant": variant, "rate_hz": rate_hz,
            "gains": {"nussbaum": nussbaum, "xi0": xi0}, "diverged_at_s": diverged_at_s,
            "ppb_satisfied": kept, "max_abs_effort_Nm": [1e3, 1e3, 1e3]}


def test_the_sign_search_sentences_change_with_the_runs_that_back_them():
    """"At every rate" and "only where N(ξ(0)) < 0 gives the sign" are said only when no
    run of the search contradicts them; a run that does is named in the sentence."""
    from scenarios.analysis.claims import render
    from scenarios.analysis.verdicts import search_claims
    rates = (1000.0, 5000.0, 20000.0)
    every = [_search_run("unknown_direction", n, f, 0.0, 0.02, False)
             for n in ("xi2_sin", "xi2_cos") for f in rates]
    signed = [_search_run("unknown_direction", "xi2_sin", 5000.0, 3.5, None, True)]  # N < 0
    reversal = [_search_run("polarity_reversal", "xi2_sin", 5000.0, 3.5, 30.1, False)]
    held = search_claims({"results": every + signed + reversal})
    literal = [k for k in held if k.startswith("literal_")]
    assert len(literal) == 3 and all(held[k].held for k in literal), held
    text = render("sections/search.md.j2", claims=held)
    assert "at every rate from 1000 to 20000 Hz" in text and "none of its 1" in text
    # one run from ξ(0) = 0 that kept the bound: no "every rate", and it is named
    found = dict(every[-1], diverged_at_s=None, ppb_satisfied=True)
    wrong_sign = _search_run("unknown_direction", "xi2_sin", 5000.0, 1.0, None, True)  # N > 0
    kept_after = dict(reversal[0], diverged_at_s=None, ppb_satisfied=True)
    judged = search_claims({"results": every[:-1] + [found, wrong_sign] + signed
                            + [kept_after]})
    assert not any(judged[k].held for k in literal)
    assert judged["literal_diverges_from_zero"].counter_examples == (
        "unknown_direction/literal/xi2_cos/20 kHz/xi0=0",)
    assert judged["literal_needs_the_sign"].counter_examples == (
        "unknown_direction/literal/xi2_cos/20 kHz/xi0=0",
        "unknown_direction/literal/xi2_sin/5 kHz/xi0=1")
    text = render("sections/search.md.j2", claims=judged)
    assert "every rate from" not in text and "not at every rate" in text
    assert "unknown_direction/literal/xi2_cos/20 kHz/xi0=0" in text
    assert "polarity_reversal/literal/xi2_sin/5 kHz/xi0=3.5" in text
    # the limited variant's runs are not the paper's law: they change none of it
    limited = [dict(r, variant="limited", diverged_at_s=None, ppb_satisfied=True) for r in every]
    with_limited = search_claims({"results": every + signed + reversal + limited})
    assert {k: with_limited[k] for k in literal} == {k: held[k] for k in literal}


def _study(best: dict, ratios: list, diverged: int = 0, lost: int = 0) -> dict:
    box = {g: [0.1, 10.0, "log-uniform multiplier"] for g in best}
    kept = {"normal": {"ppb_satisfied": True}, "fault": {"ppb_satisfied": True}}
    history = [{"torque_ratio": r, "diverged_at_s": None, "objective": 1.0, "cases": kept}
               for r in ratios]
    history += [{"torque_ratio": 0.5, "diverged_at_s": None, "objective": 2.0,
                 "cases": {**kept, "fault": {"ppb_satisfied": False}}}] * lost
    history += [{"torque_ratio": None, "diverged_at_s": 1.0, "objective": None}] * diverged
    return {"search_space": box, "best": {"multipliers": best}, "history": history}


def test_the_tuning_sentences_say_which_gains_sit_at_the_edge_and_whether_torque_bound():
    """"No best gain at the box's edge" and "the torque limits constrained the tuning" are
    said only when the studies show it; the gains at the edge are named."""
    from scenarios.analysis.claims import render
    from scenarios.analysis.verdicts import tuning_claims
    inside = {"pid": _study({"kp": 2.0, "kd": 0.5}, [0.4, 1.3]),
              "ppc": _study({"k1": 3.0}, [0.2], diverged=5)}
    held = tuning_claims(inside)
    assert held["tuned_inside_the_box"].held and held["tuning_torque_binds"].held
    text = render("sections/tuning.md.j2", claims=held)
    assert "No law's best gain lies within" in text and "limits acted on the tuning" in text
    at_edge = {"pid": _study({"kp": 9.5, "kd": 0.5}, [0.4, 0.9], lost=1),
               "ppc": _study({"k1": 0.11}, [0.2], diverged=5)}
    judged = tuning_claims(at_edge)
    assert judged["tuned_inside_the_box"].counter_examples == ("pid.kp", "ppc.k1")
    assert not judged["tuning_torque_binds"].held       # no feasible trial above 1
    text = render("sections/tuning.md.j2", claims=judged)
    assert "pid.kp ×9.5, ppc.k1 ×0.11" in text and "never acted" in text
    assert "PID 1/3, PC 5/6" in text                     # the refused trials, counted
    assert "of them diverged: PID 0, PC 5" in text
