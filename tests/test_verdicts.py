"""The report's section verdicts (scenarios/analysis/verdicts.py, rendered by sections.py): each
is its rule over the results it cites, so a result set planted to contradict it (or to confirm
it) changes the verdict, the sentence's mark and the runs the sentence names."""
from __future__ import annotations

import copy
import json
import re
import shutil
from pathlib import Path

import pytest

from scenarios.analysis import sections, verdicts
from scenarios.paper import SCENARIOS

REPORT = Path(__file__).resolve().parents[1] / "report"
SUMMARIES = {s: json.loads((REPORT / "summaries" / f"{s}.json").read_text()) for s in SCENARIOS}
COMMITTED = json.loads((REPORT / "claims.json").read_text())
ADAPTIVE = {s: (v, 0.0) for s, v in
            COMMITTED["kappa_hat_and_u_bounded"]["numbers"]["max_kappa_hat"].items()}
MARK = re.compile(r"\*\*(holds|does not hold here|held|did not hold)\*\*")


def _doc(name: str) -> dict:
    return json.loads((REPORT / "sweeps" / f"{name}.json").read_text())


def _section(which: str, sweeps: Path, summaries: dict, adaptive: dict) -> sections.Section:
    """Section ``which`` of the report read from ``sweeps``."""
    call = {"limit": lambda: sections.continuous_limit(sweeps),
            "envelope": lambda: sections.envelope(sweeps),
            "inertia": lambda: sections.inertia_sensitivity(summaries, sweeps),
            "benchmarks": lambda: sections.benchmarks(summaries, sweeps),
            "differ": lambda: sections.why_differ(sweeps),
            "search": lambda: sections.unknown_direction(summaries, sweeps),
            "horizon": lambda: sections.long_horizon(summaries, sweeps, adaptive)}
    return call[which]()


# each plants results that flip one verdict: (section, file changed, change, claim, names)
def _limit_exact(d):            # every cell kept at 5 kHz exactly at its limit
    for c in d["cells"]:
        if c["outcome"][0] == "kept":
            c["limit"] = c["E"][0]


def _offset_grows(d):           # the largest offset kept grows with every rate
    offsets = sorted({r["initial_offset"][1] for r in d["results"]})
    rates = sorted({r["rate_hz"] for r in d["results"]})
    for r in d["results"]:
        r["ppb_satisfied"] = offsets.index(r["initial_offset"][1]) <= rates.index(r["rate_hz"])
        r["diverged_at_s"] = None


def _envelope_early(d):         # one of the PC's lost cells with ξ short of 2π
    r = next(r for r in d["results"] if r["controller"] == "ppc" and not r["torque_limited"]
             and not r["ppb_satisfied"])
    r["xi_max"] = 4.0
    return f"{r['level']}/{r['onset']}/{r['layout']}"


def _inertia_moves(d):          # the paper's setting: PID's E moves by 5 % at the first scale
    (paper, by), *_ = d["relative_change"].items()
    by["pid"][1] = 0.05
    return f"pid ×{d['scales'][1]:g}"


def _inertia_still(d):          # the fast setting: no law moves
    fast = list(d["relative_change"])[1]
    for v in d["relative_change"][fast].values():
        v[:] = [0.0] * len(v)


def _scale_diverges(d):         # one gain scale of PID diverges
    r = d["instability"]["results"][-1]
    r["diverged_at_s"] = 12.5
    return f"{r['controller']} ×{r['scale']:g}"


def _delay_equal(d):            # a one-sample delay gives equal E_i
    d["differ"]["experiments"]["one-sample measurement delay"]["spread"] = 1.01


def _search_smooth(d):          # no run keeps the bound: nothing ragged
    for r in d["results"]:
        r["ppb_satisfied"] = False


def _search_cheap(d):           # one search from ξ(0) = 0 keeps the bound within the limits
    r = next(r for r in d["results"] if r["gains"]["xi0"] == 0.0 and r["ppb_satisfied"]
             and r["diverged_at_s"] is None)
    r["max_abs_effort_Nm"] = [1.0, 1.0, 1.0]
    return verdicts.search_id(r)


def _horizon_early(d):          # a failure of the PC before ξ reaches 2π
    r = next(r for r in d["results"] if r["controller"] == "ppc" and r["scenario"] == "fault")
    r["xi_max"] = 5.0
    return "fault/ppc"


def _deadzone_keeps(d):         # PC+deadzone keeps every scenario
    for r in d["results"]:
        if r["controller"] == "ppc_deadzone":
            r["ppb_satisfied"], r["diverged_at_s"] = True, None


FILES = [
    ("limit", "limit", _limit_exact, "table2_is_the_continuous_laws"),
    ("limit", "offset_rate", _offset_grows, "offset_edge_grows_with_rate"),
    ("envelope", "envelope", _envelope_early, "pc_envelope_failures_past_2pi"),
    ("inertia", "inertia", _inertia_moves, "paper_inertia_shows_nothing"),
    ("inertia", "inertia", _inertia_still, "fast_inertia_shows_a_response"),
    ("benchmarks", "experiments", _scale_diverges, "no_gain_scale_destabilises"),
    ("differ", "experiments", _delay_equal, "h4_delay_gives_equal_errors"),
    ("search", "search", _search_smooth, "search_region_ragged"),
    ("search", "search", _search_cheap, "search_beyond_the_arm"),
    ("horizon", "horizon", _horizon_early, "pc_horizon_failures_past_2pi"),
    ("horizon", "horizon", _deadzone_keeps, "deadzone_keeps_over_horizon"),
]


def _marks(text: str) -> list[bool]:
    return [m in ("holds", "held") for m in MARK.findall(text)]


def _flipped(base: sections.Section, after: sections.Section, key: str, named: str | None):
    was, now = base.claims[key], after.claims[key]
    assert was.held != now.held, key
    assert COMMITTED[key]["held"] == was.held                  # the base is the committed run
    # the sentence's mark flips with it: one mark more of the new verdict, one less of the old
    b, a = _marks(base.text), _marks(after.text)
    assert len(a) == len(b) and sum(a) - sum(b) == (1 if now.held else -1), key
    if named is not None:
        assert named in now.counter_examples and named in after.text, key


@pytest.mark.parametrize("section, name, change, key", FILES, ids=[f[3] for f in FILES])
def test_a_planted_result_flips_the_verdict_and_its_sentence(tmp_path, section, name, change,
                                                             key):
    sweeps = tmp_path / "sweeps"
    shutil.copytree(REPORT / "sweeps", sweeps, ignore=shutil.ignore_patterns("*.png"))
    base = _section(section, sweeps, SUMMARIES, ADAPTIVE)
    doc = _doc(name)
    named = change(doc)
    (sweeps / f"{name}.json").write_text(json.dumps(doc))
    _flipped(base, _section(section, sweeps, SUMMARIES, ADAPTIVE), key, named)


def _run(summaries: dict, scenario: str, law: str) -> dict:
    return next(r for r in summaries[scenario]["runs"] if r["controller"] == law)


def _pc_best(s):                # the PC ahead of SMPID on every joint of the paper's five
    for name in verdicts.PAPER_SCENARIOS:
        _run(s, name, "ppc").update(diverged_at_s=None, rms_rad=[1e-6] * 3)


def _backlash_harmless(s):      # PID's E the same under backlash as in scenario 1
    _run(s, "backlash", "pid")["rms_rad"] = list(_run(s, "normal", "pid")["rms_rad"])
    return "backlash/pid"


@pytest.mark.parametrize("change, key", [(_pc_best, "pc_tracks_better_than_smpid"),
                                         (_backlash_harmless,
                                          "backlash_degrades_pid_and_logblf")])
def test_a_planted_summary_flips_a_benchmark_verdict(change, key):
    s = copy.deepcopy(SUMMARIES)
    named = change(s)
    _flipped(_section("benchmarks", REPORT / "sweeps", SUMMARIES, ADAPTIVE),
             _section("benchmarks", REPORT / "sweeps", s, ADAPTIVE), key, named)


def test_a_kappa_hat_that_rose_is_named():
    adaptive = dict(ADAPTIVE, fault=(0.5, 0.0))
    _flipped(_section("horizon", REPORT / "sweeps", SUMMARIES, ADAPTIVE),
             _section("horizon", REPORT / "sweeps", SUMMARIES, adaptive),
             "kappa_hat_stays_below_initial", "fault/ppc")


def test_the_h_predictions_follow_their_experiments():
    """H1's E ∝ 1/k1 holds only while doubling k1 halves E; H2's independence only while it
    leaves E alone; H3 holds only where E at 5 kHz is far from its limit."""
    d = _doc("experiments")["differ"]
    limit = _doc("limit")
    base = verdicts.differ_claims(d, limit)
    moved = copy.deepcopy(d)
    tau = f"{d['tau_s'] * 1e3:.1f}"
    moved["experiments"]["without the x_d feed-forward, k1 doubled"]["E"] = [
        x * 1.0 for x in d["experiments"]["without the x_d feed-forward"]["E"]]
    moved["experiments"][f"q scored against x_d(t - {tau} ms), k1 doubled"]["E"] = [
        x * 0.5 for x in d["experiments"][f"q scored against x_d(t - {tau} ms)"]["E"]]
    far = copy.deepcopy(limit)
    for c in far["cells"]:
        if c["scenario"] == "normal" and c["controller"] == "ppc" and c["limit"]:
            c["limit"] = c["E"][0] / 3.0
    after = verdicts.differ_claims(moved, far)
    for key in ("h1_error_inverse_in_k1", "h2_independent_of_k1", "h3_rate_explains_the_gap"):
        assert base[key].held != after[key].held, key
    assert base["h1_error_inverse_in_k1"].held and base["h2_independent_of_k1"].held
    assert not base["h3_rate_explains_the_gap"].held
    text = sections.why_differ(REPORT / "sweeps").text
    assert "E ∝ 1/k1: **held**" in text and "independent of k1: **held**" in text


def test_every_section_verdict_is_in_claims_json_and_says_its_rule():
    """Every claim a section states is kept in the committed claims.json with its rule, and a
    claim holds exactly when it names no counter-example."""
    seen = {}
    for which in ("limit", "envelope", "inertia", "benchmarks", "differ", "search", "horizon"):
        seen |= _section(which, REPORT / "sweeps", SUMMARIES, ADAPTIVE).claims
    assert len(seen) >= 20
    for key, c in seen.items():
        assert COMMITTED[key]["rule"] == c.rule and c.rule, key
        assert c.held == (not c.counter_examples)
        assert set(c.counter_examples) <= set(c.runs), key
