"""The continuous-time baseline (scenarios/backends/continuous.py): its rate is the paper's
equations (against the independent numpy transcription), it is the limit of the sampled loop as
the step shrinks, it stops where the divergence test does, it refuses what has no continuous
form; and the labels it gives a sampled failure follow the evidence."""
from __future__ import annotations

import math

import numpy as np
import pytest

import reference_ppc as ref
from fault_injector_node.faults import FaultConfig, FaultInjector
from ppc_controller_node.laws import make_law
from ppc_controller_node.ppc import PpcGains
from puma_sim_node.model import accel_kernel
from puma_sim_node.plant import PlantConfig, friction_disturbance
from scenarios.analysis import verdicts
from scenarios.analysis.scoring import score_arrays
from scenarios.backends.continuous import closed_loop_rate, simulate_continuous
from scenarios.backends.inprocess import simulate
from scenarios.config import SCENARIO_DIR, load_scenario, resolve


def _resolved(name: str, law: str, duration_s: float):
    return resolve(load_scenario(SCENARIO_DIR / f"{name}.yaml"), controllers=[law],
                   duration_s=duration_s, allow_large=True)


def test_the_rate_is_the_papers_equations_and_the_plants():
    """ẏ = (q̇, M⁻¹(u − C q̇ − G − F), ξ̇ = e2ᵀα2 (20), κ̂̇ = ½|e2|²φ² − σκ̂ (16)) with u = N(ξ)α2
    (14), each as the numpy transcription of the paper computes it, on random states."""
    rng = np.random.default_rng(7)
    law = make_law("ppc", PpcGains(nussbaum="xi2_cos"))
    g, k = law.gains, law.kernel_constants()
    faults = FaultInjector(FaultConfig())
    cfg = PlantConfig()
    out = np.empty(8)
    for _ in range(40):
        t = float(rng.uniform(0.0, 2.0 * g.settling_time_s))
        x_d = np.asarray(law.trajectory(t)[0])
        q = x_d + rng.normal(scale=0.01, size=3)
        qd = rng.normal(scale=0.3, size=3)
        xi, kappa_hat = float(rng.uniform(-5.0, 5.0)), float(rng.uniform(1e-3, 1.0))
        y = np.array([*q, *qd, xi, kappa_hat])
        u = closed_loop_rate(t, y, k, 1.0, (0.0, 0.0, 0.0), faults.constants, faults.memory,
                             cfg.params, cfg.params, math.inf, True, float(law.trajectory.w),
                             out)
        r = ref.pc(g, law.trajectory, t, q, qd, xi, kappa_hat)
        f = friction_disturbance(tuple(q), tuple(qd))
        accel = accel_kernel(cfg.params, tuple(q), tuple(qd),
                             tuple(np.asarray(u) - np.asarray(f)))
        assert np.allclose(u, r["u"], rtol=1e-9, atol=1e-9)
        assert np.allclose(out[:3], qd) and np.allclose(out[3:6], accel, rtol=1e-9)
        assert math.isclose(out[6], r["xi_dot"], rel_tol=1e-9, abs_tol=1e-12)
        assert math.isclose(out[7], r["kappa_hat_dot"], rel_tol=1e-9, abs_tol=1e-12)


def test_the_sampled_loop_converges_to_it_as_the_step_shrinks():
    """Scenario 2 over 3 s: the sampled PC's E approaches the continuous-time E as the rate
    grows (first order in h), and the continuous run does not move with its tolerance."""
    r = _resolved("fault", "ppc", 3.0)
    law = make_law("ppc", r.gains["ppc"], r.trajectory)

    def scored(t, q, qd, x_d, u):
        return np.array(score_arrays(t, q, qd, x_d, u, r.bound.settling_time_s,
                                     r.bound.gamma1)["rms_rad"])
    cont = [simulate_continuous(law, r.plant, r.initial.q, r.initial.qd, r.control_rate_hz,
                                r.duration_s, r.faults, rtol=tol, atol=tol * 1e-2)
            for tol in (1e-7, 1e-9)]
    e_c = [scored(c.t, c.q, c.qd, c.x_d, c.u) for c in cont]
    assert np.max(np.abs(e_c[0] - e_c[1]) / e_c[1]) < 1e-3
    errors = []
    for rate in (5000.0, 10000.0, 20000.0):
        s = simulate(make_law("ppc", r.gains["ppc"], r.trajectory), r.plant, r.initial.q,
                     r.initial.qd, rate, r.duration_s, r.faults,
                     keep_every=int(rate // 5000.0))
        errors.append(np.max(np.abs(scored(s.t, s.q, s.qd, s.q - s.e1, s.u) - e_c[1]) / e_c[1]))
    assert errors[0] < 0.05 and errors[2] < errors[1] < errors[0], errors


def test_it_stops_where_the_divergence_test_does():
    """With a speed bound of 3 mrad/s the run stops at the instant the unbounded run first
    exceeds it: between the last grid sample at or under it and the first over it."""
    r = _resolved("normal", "ppc", 0.5)
    law = make_law("ppc", r.gains["ppc"], r.trajectory)
    free = simulate_continuous(law, r.plant, r.initial.q, r.initial.qd, r.control_rate_hz,
                               r.duration_s, r.faults, rtol=1e-6, atol=1e-8)
    over = np.flatnonzero(np.max(np.abs(free.qd), axis=1) > 0.003)
    assert free.diverged_at_s is None and over.size      # it does pass 3 mrad/s
    res = simulate_continuous(law, r.plant, r.initial.q, r.initial.qd, r.control_rate_hz,
                              r.duration_s, r.faults, max_speed_rad_s=0.003, rtol=1e-6,
                              atol=1e-8)
    assert free.t[over[0] - 1] <= res.diverged_at_s <= free.t[over[0]]
    assert np.array_equal(res.t, free.t[:over[0]])      # the grid up to there, no further


def test_backlash_is_refused_by_name():
    r = _resolved("backlash", "ppc", 1.0)
    with pytest.raises(ValueError, match="backlash"):
        simulate_continuous(make_law("ppc", r.gains["ppc"], r.trajectory), r.plant, r.initial.q,
                            r.initial.qd, r.control_rate_hz, r.duration_s, r.faults)


def _case(case: str, outcomes: list[str], study: str = "table2") -> dict:
    s, c = case.split("/")
    return {"case": case, "study": study, "scenario": s, "controller": c,
            "initial_offset": None, "outcome": outcomes, "agreed": len(set(outcomes)) == 1,
            "tolerance_change": 0.0}


def _cell(case: str, outcomes: list[str]) -> dict:
    s, c = case.split("/")
    return {"scenario": s, "controller": c, "joint": 1, "outcome": outcomes,
            "rates_hz": [5000.0, 10000.0, 20000.0][:len(outcomes)]}


def test_a_sampled_failure_is_labelled_by_what_the_continuous_run_shows():
    cont = {"rtols": [1e-6, 1e-8], "cells": [
        _case("a/ppc", ["kept", "kept"]),            # kept in continuous time: the sampling's
        _case("b/ppc", ["diverged", "diverged"]),    # fails there too: the law's
        _case("c/ppc", ["kept", "lost"]),            # the tolerances disagree: undecided
        _case("d/ppc", ["kept", "kept"])]}           # kept at 5 kHz: nothing to label
    limit = {"cells": [_cell("a/ppc", ["diverged", "kept", "kept"]),
                       _cell("b/ppc", ["diverged", "diverged", "diverged"]),
                       _cell("c/ppc", ["lost", "lost", "kept"]),
                       _cell("d/ppc", ["kept", "kept", "kept"])]}
    labels = {x["case"]: x for x in verdicts.label_failures(cont, limit, None, None)}
    assert {k: v["label"] for k, v in labels.items()} == {
        "a/ppc": verdicts.SAMPLING, "b/ppc": verdicts.LAWS, "c/ppc": verdicts.UNDECIDED}
    assert labels["a/ppc"]["kept_at_hz"] == [10000.0, 20000.0]
    judged = verdicts.continuous_claims(cont, limit, None, None)
    assert judged["sampled_failures_are_the_laws"].counter_examples == ("a/ppc", "c/ppc")
    assert judged["continuous_runs_resolved"].counter_examples == ("c/ppc",)
    only_law = {"rtols": cont["rtols"], "cells": cont["cells"][1:2]}
    assert verdicts.continuous_claims(only_law, limit, None, None)[
        "sampled_failures_are_the_laws"].held
