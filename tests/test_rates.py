"""The rate each law needs (scenarios/analysis/tasks.py rate_search_task, verdicts.rate_claims):
the bisection finds the lowest rate of its grid that keeps the bound where keeping is monotone
in the rate, with few runs, says when no rate or every rate keeps it, and the claims name a
search whose runs contradict the monotonicity it assumes."""
from __future__ import annotations

import math

import pytest

from scenarios.analysis import tasks, verdicts
from scenarios.analysis.tasks import RATE_GRID


def _fake(monkeypatch, keeps):
    """run_task replaced by a law that keeps the bound at rate f exactly when keeps(f)."""
    calls = []

    def run(task):
        calls.append(task)
        ok = keeps(task["rate_hz"])
        return {**task, **dict.fromkeys(tasks.METRICS), "rms_rad": [task["rate_hz"]] * 3,
                "ppb_satisfied": ok, "diverged_at_s": None if ok else 0.01}
    monkeypatch.setattr(tasks, "run_task", run)
    return calls


@pytest.mark.parametrize("threshold", [1.0, 300.0, 4999.0, 5000.0, 5001.0, 37_000.0, 160_000.0,
                                       1e6])
def test_the_bisection_finds_the_lowest_rate_that_keeps_the_bound(monkeypatch, threshold):
    calls = _fake(monkeypatch, lambda f: f >= threshold)
    r = tasks.rate_search_task({"scenario": "normal", "controller": "pid", "duration_s": 1.0,
                                "rate_search": True})
    want = next((f for f in RATE_GRID if f >= threshold), None)
    assert r["lowest_rate_hz"] == want
    assert r["at_lowest_rate"] == (None if want is None else {
        **dict.fromkeys(tasks.METRICS), "rms_rad": [want] * 3, "ppb_satisfied": True,
        "diverged_at_s": None})                        # the scores of the run at that rate
    below = [f for f in RATE_GRID if f < threshold]
    assert r["not_kept_below_hz"] == (below[-1] if below and want is not None else
                                      None if want is not None else RATE_GRID[-1])
    assert len(calls) <= math.ceil(math.log2(len(RATE_GRID))) + 2
    assert [t["rate_hz"] for t in r["trace"]] == sorted(t["rate_hz"] for t in r["trace"])
    # the plant is stepped at 5 kHz or faster at every control rate
    assert all(c["rate_hz"] * c["substeps"] >= tasks.PLANT_RATE_HZ * (1 - 1e-9) for c in calls)
    assert all(c["rate_search"] is False for c in calls)     # each run is a plain run


def _result(scenario: str, law: str, trace: list[tuple[float, bool]]) -> dict:
    kept = [f for f, ok in trace if ok]
    return {"scenario": scenario, "controller": law, "lowest_rate_hz": min(kept, default=None),
            "trace": [{"rate_hz": f, "ppb_satisfied": ok, "diverged_at_s": None}
                      for f, ok in trace]}


def test_the_claims_name_a_law_without_a_rate_and_a_ragged_search():
    doc = {"rate_grid_hz": RATE_GRID, "results": [
        _result("a", "pid", [(1000.0, False), (5000.0, True)]),
        _result("b", "pid", [(5000.0, True), (10000.0, True)]),
        _result("a", "ppc", [(5000.0, False), (160000.0, False)]),
        _result("b", "ppc", [(2000.0, True), (5000.0, False), (160000.0, True)])]}
    c = verdicts.rate_claims(doc)
    assert c["every_law_has_a_rate"].counter_examples == ("a/ppc",)
    assert c["every_law_has_a_rate"].numbers["rate_each_law_needs_hz"] == {"pid": 5000.0,
                                                                          "ppc": None}
    assert c["rate_search_monotone"].counter_examples == ("b/ppc",)
    doc["results"] = doc["results"][:2]
    c = verdicts.rate_claims(doc)
    assert c["every_law_has_a_rate"].held and c["rate_search_monotone"].held


def test_the_kept_fractions_interval_is_wilsons_and_covers_the_fraction():
    """95 % Wilson intervals of known values, and the interval of k of n always holds k / n."""
    assert tasks.wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert tasks.wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert tasks.wilson_interval(30, 30) == pytest.approx((0.8865, 1.0), abs=1e-4)
    for n in (1, 7, 50):
        for k in range(n + 1):
            lo, hi = tasks.wilson_interval(k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_the_initial_state_draws_are_seeded_and_the_same_for_every_law():
    a = tasks.initial_montecarlo_tasks(4, ["pid", "ppc"], 1.0)
    b = tasks.initial_montecarlo_tasks(4, ["ppc"], 1.0)
    by = {(t["controller"], t["initial_seed"]): t["initial_offset"] for t in a}
    assert [by[("pid", k)] for k in range(4)] == [by[("ppc", k)] for k in range(4)]
    assert [t["initial_offset"] for t in b] == [by[("ppc", k)] for k in range(4)]
    assert len({tuple(v) for v in by.values()}) == 4        # a draw per seed
    assert all(abs(x) < 6 * tasks.INITIAL_STD_RAD for v in by.values() for x in v)


@pytest.mark.parametrize("edge", [1.0, 1.3, 1.5, 1.97])
def test_the_severity_search_finds_where_a_law_stops_keeping_the_bound(monkeypatch, edge):
    """Between a severity kept (1) and one lost (2), the bisection brackets the severity where
    a law that keeps the bound up to ``edge`` stops, within its resolution, every cell's faults
    those of the severity tried."""
    from scenarios.analysis import studies
    seen = []

    def run(task):
        m = float(task["faults"]["joint_1"]["bias"]["expression"].split("*")[0])
        seen.append(m)
        ok = m <= edge
        return {**task, **dict.fromkeys(tasks.METRICS), "ppb_satisfied": ok,
                "diverged_at_s": None}
    monkeypatch.setattr(tasks, "run_task", run)
    r = tasks.edge_search_task({"scenario": "fault", "controller": "pid", "duration_s": 1.0,
                                "onset": "2/3 s", "layout": "both on all", "edge_search": True,
                                "low": 1.0, "high": 2.0})
    assert r["kept_up_to"] <= edge < r["not_kept_from"] or (edge == 1.0 and
                                                            r["kept_up_to"] == 1.0)
    assert r["not_kept_from"] - r["kept_up_to"] <= tasks.EDGE_RESOLUTION
    assert len(seen) == 4 and all(1.0 < m < 2.0 for m in seen)   # bias m = s between 1 and 2
    assert studies.severity(2.0) == tuple(studies.LEVELS["2x"])
    assert studies.severity(1.5) == pytest.approx((1.5, 0.325, 10.0))


def test_only_the_cells_whose_verdict_changes_are_refined():
    from scenarios.analysis import studies
    levels = {"paper": [1, 0.15, 0], "2x": [2, 0.5, 20], "3x": [3, 0.65, 30]}

    def cell(law, level, ok):
        return {"controller": law, "level": level, "onset": "2/3 s", "layout": "both on all",
                "torque_limited": False, "duration_s": 60.0, "ppb_satisfied": ok,
                "diverged_at_s": None}
    doc = {"levels": levels, "results": [
        cell("pid", "paper", True), cell("pid", "2x", True), cell("pid", "3x", False),
        cell("ppc", "paper", True), cell("ppc", "2x", False), cell("ppc", "3x", True),
        cell("ctc", "paper", True), cell("ctc", "2x", True), cell("ctc", "3x", True)]}
    found = [(t["controller"], t["low"], t["high"]) for t in studies.edge_tasks(doc)]
    assert found == [("pid", 2.0, 3.0), ("ppc", 1.0, 2.0)]
