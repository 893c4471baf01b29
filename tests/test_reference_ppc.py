"""The PC kernel against the plain numpy transcription of eqs. (7)-(20) (``reference_ppc``),
on seeded random states, times before and after Ts, gains and Nussbaum functions; and the
closed forms of (17) against numeric time derivatives of (13) along the motion."""
from __future__ import annotations

import math

import numpy as np
import pytest

import reference_ppc as ref
from ppc_controller_node.laws import make_law
from ppc_controller_node.ppc import NUSSBAUM, PpcMemory, ppc_kernel, virtual_control

GAINS = [{}, {"k1": 35.0, "k2": 12.0, "gamma1": 0.3, "settling_time_s": 2.0, "nu": 3.0,
              "nussbaum": "xi2_cos", "sigma": 0.4},
         {"nussbaum": "exp_cos", "gamma1": 0.05, "n_bar": 3.0}]


def _states(law, rng, n: int = 60):
    """Random (t, q, qd, xi, kappa_hat) with the scaled error inside the barrier (rho < 0.9)."""
    g = law.gains
    for _ in range(n):
        t = float(rng.uniform(0.0, 2.0 * g.settling_time_s))
        x_d = np.asarray(law.trajectory(t)[0])
        Phi = ref.scaling(t, g.settling_time_s, g.n_bar + g.nu)[0]
        e = rng.normal(size=3)
        e *= rng.uniform(0.0, 0.9) ** 0.5 * g.gamma1 / max(Phi, 1e-3) / np.linalg.norm(e)
        if Phi < 1e-3:
            e *= 1e-3
        qd = rng.normal(scale=0.5, size=3)
        yield t, x_d + e, qd, float(rng.uniform(-6.0, 6.0)), float(rng.uniform(1e-3, 2.0))


def _close(a, b, what: str, rtol: float = 1e-10) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.max(np.abs(b))))
    assert np.allclose(a, b, rtol=rtol, atol=rtol * scale), (what, a, b)


@pytest.mark.parametrize("overrides", GAINS)
def test_the_kernel_computes_what_the_equations_say(overrides):
    law = make_law("ppc", overrides)
    g, k = law.gains, law.constants
    rng = np.random.default_rng(42)
    for t, q, qd, xi, kappa_hat in _states(law, rng):
        r = ref.pc(g, law.trajectory, t, q, qd, xi, kappa_hat)
        assert r["rho"] < 0.9
        ref_t = law.trajectory(t)
        e1, z1, Phi, rho, violation, L1, L3, alpha1, alpha1d = virtual_control(
            k, (0.0, 0.0, 0.0), t, tuple(q), tuple(qd), ref_t)
        assert not violation
        for name, got in (("e1", e1), ("z1", z1), ("Phi", Phi), ("rho", rho), ("Lambda1", L1),
                          ("Lambda3", L3), ("alpha1", alpha1), ("alpha1d", alpha1d)):
            _close(got, r[name], name)
        # one sample with dt = 0: xi and kappa_hat enter exactly as given
        sign = math.copysign(1.0, NUSSBAUM[g.nussbaum](xi))
        mem = PpcMemory(xi, kappa_hat, True, 0.0, 0.0, 0.0, 0.0, sign, (0.0, 0.0, 0.0))
        u, mem2, _ = ppc_kernel(k, mem, t, 0.0, tuple(q), tuple(qd), ref_t)
        _close(u, r["u"], "u (14)")
        xi_dot, kappa_in = mem2.xi_dot, mem2.kappa_in
        _close(xi_dot, r["xi_dot"], "xi_dot (20)")
        _close(kappa_in, r["kappa_in"], "kappa_hat input (16)")
        assert mem2.xi == xi and mem2.kappa_hat == kappa_hat


@pytest.mark.parametrize("name, overrides", [("ppc_limited", {"sampled_gain_limit": 0.6}),
                                             ("ppc_limited", {"sampled_gain_limit": 0.05}),
                                             ("ppc_deadzone", {"xi_dead_zone": 0.3}),
                                             ("ppc", {"nussbaum": "xi2_cos"})])
def test_the_sampled_variants_scale_u_and_xi_dot_together_and_hold_xi_in_the_dead_zone(
        name, overrides):
    """With a step dt ppc_limited scales u and xi_dot by the same s <= 1 (the reference's
    variants), so G = |N| Lambda2 dt s never exceeds the limit; ppc_deadzone has xi_dot = 0 in
    its dead zone; the paper's law does neither."""
    law = make_law(name, overrides)
    g, k = law.gains, law.constants
    rng = np.random.default_rng(11)
    scaled = held = 0
    for t, q, qd, xi, kappa_hat in _states(law, rng, 80):
        dt = float(rng.choice([2e-4, 1e-3, 5e-3]))
        if rng.uniform() < 0.3:                 # some samples with e2 inside the dead zone
            qd = ref.pc(g, law.trajectory, t, q, qd, xi, kappa_hat)["alpha1"] \
                + rng.normal(scale=1e-3, size=3)
        sign = math.copysign(1.0, NUSSBAUM[g.nussbaum](xi))
        # xi_dot = 0 held over the step, so xi and kappa_hat enter as given
        mem = PpcMemory(xi, kappa_hat * math.exp(g.sigma * dt), True, 0.0, 0.0, 0.0, 0.0,
                        sign, (0.0, 0.0, 0.0))
        u, mem2, _ = ppc_kernel(k, mem, t, dt, tuple(q), tuple(qd), law.trajectory(t))
        assert mem2.xi == xi
        r = ref.pc(g, law.trajectory, t, q, qd, xi, mem2.kappa_hat)
        u_ref, xi_dot_ref = ref.variants(g, r, dt)
        _close(u, u_ref, "u, scaled")
        _close(mem2.xi_dot, xi_dot_ref, "xi_dot, scaled or held")
        limit = getattr(g, "sampled_gain_limit", 0.0)
        if limit > 0.0:
            G = np.linalg.norm(u) / max(np.linalg.norm(r["alpha2"]), 1e-300) * r["Lambda2"] * dt
            assert G <= limit * (1 + 1e-9)
            scaled += abs(r["N"]) * r["Lambda2"] * dt > limit
        held += mem2.xi_dot == 0.0
    assert (scaled > 5) == (name == "ppc_limited")      # the cases were exercised, and only there
    assert (held > 5) == (name == "ppc_deadzone")


@pytest.mark.parametrize("overrides", GAINS)
def test_lambda3_and_alpha1_dot_are_the_time_derivatives_of_lambda1_and_alpha1(overrides):
    """(17) against central differences of (13) along q(s) = q + (s - t) qd."""
    law = make_law("ppc", overrides)
    g = law.gains
    rng = np.random.default_rng(7)
    h = 1e-6
    for t, q, qd, xi, kappa_hat in _states(law, rng, 30):
        if abs(t - g.settling_time_s) < 10 * h or t < 10 * h:
            continue
        r = ref.pc(g, law.trajectory, t, q, qd, xi, kappa_hat)

        def along(s):
            x_d, xd_d, _ = (np.asarray(v) for v in law.trajectory(s))
            e1 = q + (s - t) * qd - x_d
            L1 = ref.lambda1(g, s, e1)
            return L1, xd_d - L1 * e1
        (L1p, a1p), (L1m, a1m) = along(t + h), along(t - h)
        _close(r["Lambda3"], (L1p - L1m) / (2 * h), "Lambda3 = dLambda1/dt", rtol=1e-5)
        _close(r["alpha1d"], (a1p - a1m) / (2 * h), "alpha1_dot", rtol=1e-5)


def test_the_adaptive_states_follow_the_held_rate_rules():
    """Between samples xi moves by dt xi_dot (Euler of (20)) and kappa_hat follows the exact
    solution of (16) with its input held; kappa_hat stays > 0 for any step."""
    law = make_law("ppc", {"sigma": 2.0})
    g, k = law.gains, law.constants
    rng = np.random.default_rng(3)
    for t, q, qd, xi, kappa_hat in _states(law, rng, 20):
        sign = math.copysign(1.0, NUSSBAUM[g.nussbaum](xi))
        mem = PpcMemory(xi, kappa_hat, True, 0.0, 0.0, 0.0, 0.0, sign, (0.0, 0.0, 0.0))
        _, mem1, _ = ppc_kernel(k, mem, t, 0.0, tuple(q), tuple(qd), law.trajectory(t))
        for dt in (2e-4, 0.05, 3.0):
            _, mem2, _ = ppc_kernel(k, mem1, t + dt, dt, tuple(q), tuple(qd),
                                    law.trajectory(t + dt))
            assert mem2.xi == pytest.approx(xi + dt * mem1.xi_dot, rel=1e-14)
            decay = math.exp(-g.sigma * dt)
            expected = decay * kappa_hat + (1 - decay) * mem1.kappa_in / g.sigma
            assert mem2.kappa_hat == pytest.approx(expected, rel=1e-14) and mem2.kappa_hat > 0.0
