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


def test_the_committed_claims_are_those_of_the_committed_runs():
    judged = _judged(SUMMARIES)
    assert set(judged) == set(COMMITTED)
    for key, c in judged.items():
        assert json.loads(json.dumps(c.as_dict())) == COMMITTED[key], key
        assert c.held == (not c.counter_examples)
        assert set(c.counter_examples) <= set(c.runs), key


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
