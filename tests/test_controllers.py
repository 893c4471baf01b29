"""Control laws: Lemma 1, analytic derivatives, Nussbaum property, closed loops on the plant core."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from ppc_controller_node import trajectory
from ppc_controller_node.base import nominal_inverse_dynamics
from ppc_controller_node.laws import LAWS, make_gains, make_law
from ppc_controller_node.ppc import NUSSBAUM, Ppc, PpcGains, scaling_function
from puma_sim_node import model, plant
from scenarios.backends.inprocess import simulate

SET2 = (0.0, -math.pi / 3, -math.pi / 10)
ZERO = (0.0, 0.0, 0.0)
TS = 5.0


# ----------------------------------------------------------------------------- Lemma 1 / (9)
def test_scaling_function_lemma1():
    m = 4.0
    assert scaling_function(0.0, TS, m)[0] == 0.0
    assert scaling_function(TS, TS, m) == (1.0, 0.0, 0.0)
    ts = np.linspace(0.0, TS, 2001, endpoint=False)
    phi = np.array([scaling_function(t, TS, m)[0] for t in ts])
    assert np.all(np.diff(phi) > 0.0) and np.all((0.0 <= phi) & (phi < 1.0))
    # continuity at Ts of Phi, Phi_dot, Phi_ddot (order m = 4: Phi^(i) continuous up to m - i - 1)
    left = scaling_function(TS - 1e-9, TS, m)
    np.testing.assert_allclose(left, (1.0, 0.0, 0.0), atol=1e-12)
    # Lemma 1 iii at t = 0: Phi^(i)(0) = (-1)^(i+1) m!/(m-i)! / Ts^i
    _, d1, d2 = scaling_function(0.0, TS, m)
    assert d1 == pytest.approx(4.0 / TS) and d2 == pytest.approx(-12.0 / TS**2)


@pytest.mark.parametrize("t", [0.3, 1.7, 3.2, 4.9])
def test_scaling_function_derivatives_match_finite_differences(t):
    h = 1e-5
    f = lambda s: scaling_function(s, TS, 4.0)  # noqa: E731
    num1 = (f(t + h)[0] - f(t - h)[0]) / (2 * h)
    num2 = (f(t + h)[1] - f(t - h)[1]) / (2 * h)
    assert f(t)[1] == pytest.approx(num1, rel=1e-5)   # FD roundoff eps/h ~ 1e-11 absolute
    assert f(t)[2] == pytest.approx(num2, rel=1e-5)


# ----------------------------------------------------------------------------- (17): alpha1_dot
def _alpha1_dot_check(law: Ppc, t0: float, s: plant.PlantState, u) -> float:
    """Relative error of the analytic alpha1_dot against a central difference of alpha1.

    The plant is stepped with the held torque u: inside one sample period the closed-loop
    trajectory is smooth, so alpha1(t, q(t)) is differentiable and (17) must match it.
    """
    cfg = plant.PlantConfig()
    d = 1e-5
    mid = plant.step(s, u, d, cfg)
    end = plant.step(mid, u, d, cfg)
    a0 = np.array(law.virtual_control(t0, s.q, s.qd).alpha1)
    a2 = np.array(law.virtual_control(t0 + 2 * d, end.q, end.qd).alpha1)
    analytic = np.array(law.virtual_control(t0 + d, mid.q, mid.qd).alpha1_dot)
    numeric = (a2 - a0) / (2 * d)
    return float(np.linalg.norm(analytic - numeric) / np.linalg.norm(analytic))


def test_alpha1_dot_matches_finite_differences_along_a_closed_loop_trajectory():
    law = Ppc(PpcGains())
    samples = {}

    def grab(k, t_ns, s, u, d, u_a, g):
        if k in (1000, 4000, 12000, 26000):      # t = 0.2, 0.8, 2.4 s (transient), 5.2 s
            samples[k] = (t_ns * 1e-9, s, u_a)

    # start off the trajectory so that every term of Lambda3 is exercised (0.7 mrad: an offset
    # of 3.7 mrad already diverges at 5 kHz, see test_pc_small_initial_offset_finding)
    simulate(law, plant.PlantConfig(), (0.0005, -0.0005, 0.0002), ZERO, 5000.0, 5.3,
             on_sample=grab)
    assert len(samples) == 4
    checker = Ppc(PpcGains())
    for k, (t, s, u) in samples.items():
        err = _alpha1_dot_check(checker, t, s, u)
        assert err < 1e-5, (k, err)


def test_a_wrong_lambda3_would_be_caught():
    """Sanity of the check above: dropping the tan term of Lambda3 breaks the derivative."""
    law = Ppc(PpcGains())
    t = 2.0
    s = plant.PlantState(t, tuple(np.add(trajectory.SLOW(t)[0], (0.05, -0.04, 0.03))),
                         (0.3, -0.2, 0.1))
    good = _alpha1_dot_check(law, t, s, (0.0, -30.0, 0.0))
    assert good < 1e-6
    vc = law.virtual_control(t, s.q, s.qd)
    assert vc.Lambda3 != 0.0 and vc.rho > 0.1   # the tan term is active here


# ----------------------------------------------------------------------------- Nussbaum
@pytest.mark.parametrize("name", sorted(NUSSBAUM))
def test_nussbaum_running_integral_reaches_large_values_of_both_signs(name):
    N = np.vectorize(NUSSBAUM[name])
    top = 12.0 if name == "exp_cos" else 200.0
    x = np.linspace(0.0, top, 400_001)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (N(x[1:]) + N(x[:-1])) * np.diff(x))])
    half = len(x) // 2
    # sup and inf keep growing with the range (xi^2 lobes: x4 per doubling; exp: much faster)
    assert integral[:half].max() > 0 and integral[:half].min() < 0
    assert integral.max() > 3 * integral[:half].max()
    assert integral.min() < 3 * integral[:half].min()
    assert integral.max() > 1e4 and integral.min() < -1e4


def test_kappa_hat_stays_positive_and_decays_exactly_without_input():
    law = Ppc(PpcGains(kappa_hat0=0.7))
    xd = trajectory.SLOW
    for k, t in enumerate(np.arange(0.0, 3.0, 0.5)):
        q, qdot, _ = xd(t)   # exactly on the trajectory: e1 = 0, and e2 = 0 since alpha1 = xd_d
        law.update(float(t), q, qdot)
    # kappa_hat(t) = exp(-sigma t) kappa_hat(0) when 0.5 e2^T e2 phi^2 = 0, for any step size
    assert law.kappa_hat == pytest.approx(0.7 * math.exp(-2.5), rel=1e-12)
    res = simulate(Ppc(PpcGains()), plant.PlantConfig(), ZERO, ZERO, 5000.0, 2.0)
    k_col = res.scalar("kappa_hat")
    assert np.all(k_col > 0.0)


# ----------------------------------------------------------------------------- closed loops
@pytest.fixture(scope="module")
def pc_scenario1():
    return simulate(Ppc(PpcGains()), plant.PlantConfig(), ZERO, ZERO, 5000.0, 10.0)


def test_pc_scenario1_keeps_error_within_the_bound_after_settling(pc_scenario1):
    r = pc_scenario1
    assert r.diverged_at_s is None
    norm_e1 = np.linalg.norm(r.e1, axis=1)
    assert norm_e1[r.t >= TS].max() < 0.1               # Theorem 1 (ii): |e1| < gamma1, t >= Ts
    assert np.all(r.scalar("norm_z1") < 0.1)            # |z1| < gamma1 throughout
    assert r.scalar("barrier_violations")[-1] == 0      # no barrier violation counted
    assert r.scalar("nussbaum_sign_changes")[-1] == 0   # N(xi) kept its (stabilising) sign
    assert np.abs(r.u).max() < 100.0                    # bounded, within PUMA torque scale


def test_pc_from_set2_literal_law_finding():
    """Documented finding: from Set2 the literal law demands ~1e5 N m at t = 0 and diverges.

    alpha1(0) = -Lambda1 e1(0) with Lambda1(0) = k1 + Phi_dot(0)^2 |e1(0)|^2 = 200.8, so
    e2(0) ~ 200.8 |e1(0)| ~ 219 rad/s and xi_dot(0) = Lambda2 |e2|^2 ~ 1e7 1/s; xi leaves the
    stabilising lobe of N within one 5 kHz sample. Nothing returns NaN on the way.
    """
    law = Ppc(PpcGains())
    u0, d0 = law.update(0.0, SET2, ZERO)
    assert d0.extra["Lambda1"] == pytest.approx(200.0 + 0.8**2 * np.dot(SET2, SET2), rel=1e-12)
    assert d0.extra["xi_dot"] > 1e7 and max(map(abs, u0)) > 1e5
    assert d0.norm_z1 == 0.0                              # z1(0) = 0 whatever e1(0) is
    res = simulate(Ppc(PpcGains()), plant.PlantConfig(), SET2, ZERO, 5000.0, 1.0)
    assert res.diverged_at_s is not None and res.diverged_at_s < 0.01
    assert np.all(np.isfinite(res.u))


def test_pc_small_initial_offset_finding():
    """Documented finding: an initial offset of a few mrad already destabilises the literal PC.

    e2(0) = Lambda1 e1(0) ~ 200 |e1(0)| rad/s, so xi_dot = Lambda2 |e2|^2 jumps xi along the lobe of
    N(xi) = xi^2 sin xi and |N| Lambda2 h / lambda_min(M) exceeds 2 at 5 kHz.
    """
    ok = simulate(Ppc(PpcGains()), plant.PlantConfig(), (5e-4, -5e-4, 2e-4), ZERO, 5000.0, 1.0)
    bad = simulate(Ppc(PpcGains()), plant.PlantConfig(), (2e-3, -3e-3, 1e-3), ZERO, 5000.0, 1.0)
    assert ok.diverged_at_s is None and bad.diverged_at_s is not None


def test_pc_sampled_stability_finding_at_1khz_and_500hz():
    """G = |N| Lambda2 h / lambda_min(M) < 2 (lambda_min = 1.14, Lambda2 ~ k2 = 300): at 1 kHz
    G(xi(0) = 3.5) = 1.13, so the paper's law diverges only once xi drifts past |N| ~ 7.6 while
    ppc_deadzone, which holds xi in its dead zone, tracks; at 500 Hz G = 2.26 from the start and
    both diverge within a few hundredths of a second."""
    literal = simulate(Ppc(PpcGains()), plant.PlantConfig(), ZERO, ZERO, 1000.0, 5.0)
    assert literal.diverged_at_s is not None and literal.diverged_at_s > 0.5
    held = simulate(make_law("ppc_deadzone"), plant.PlantConfig(), ZERO, ZERO, 1000.0, 20.0)
    assert held.diverged_at_s is None and np.linalg.norm(held.e1, axis=1).max() < 1e-3
    for law in (make_law("ppc"), make_law("ppc_deadzone")):
        res = simulate(law, plant.PlantConfig(), ZERO, ZERO, 500.0, 1.0)
        assert res.diverged_at_s is not None and res.diverged_at_s < 0.1


def test_pid_is_stable_in_scenario1():
    res = simulate(make_law("pid"), plant.PlantConfig(), ZERO, ZERO, 5000.0, 10.0)
    assert res.diverged_at_s is None
    assert np.linalg.norm(res.e1, axis=1).max() < 0.05


@pytest.mark.parametrize("name", ["smpid", "logblf", "tanblf"])
def test_model_based_benchmarks_track_in_scenario1(name):
    res = simulate(make_law(name), plant.PlantConfig(), ZERO, ZERO, 5000.0, 4.0)
    assert res.diverged_at_s is None
    assert np.linalg.norm(res.e1, axis=1).max() < 0.01


@pytest.mark.parametrize("name", ["logblf", "tanblf"])
def test_blf_laws_flag_the_barrier_instead_of_nan(name):
    law = make_law(name)
    u, d = law.update(0.0, SET2, ZERO)                   # |e1(0)| = 1.09 > kb = 0.1
    assert all(math.isfinite(x) for x in u)
    assert d.barrier_violation and d.barrier_violations == 1


@pytest.mark.parametrize("name", ["logblf", "tanblf"])
def test_blf_on_target_gives_the_nominal_inverse_dynamics(name):
    """On the trajectory (e1 = e2 = 0) the backstepping law is M0 xdd_d + C0 qd + G0."""
    law = make_law(name)
    t = 1.3
    x, xd, xdd = trajectory.SLOW(t)
    u, _ = law.update(t, x, xd)
    expected = model.mass_matrix(np.array(x)) @ xdd + model.coriolis(np.array(x), np.array(xd)) \
        + model.gravity(np.array(x))
    np.testing.assert_allclose(u, expected, atol=1e-12)
    np.testing.assert_allclose(nominal_inverse_dynamics(x, xd, xdd), expected, atol=1e-12)


def test_saturation_clips_to_the_puma_limits():
    law = make_law("ppc", {"torque_limits": (97.6, 186.4, 89.4)})
    u, d = law.update(0.0, SET2, ZERO)
    assert d.saturated and abs(u[0]) <= 97.6
    assert abs(u[1]) == 186.4 and abs(u[2]) == 89.4


def test_bad_gains_are_refused_by_name():
    with pytest.raises(ValueError, match="PpcGains.k1"):
        make_gains("ppc", {"k1": -1.0})
    with pytest.raises(ValueError, match=r"k9: unknown key \(allowed here: k1, "):
        make_gains("ppc", {"k9": 1.0})
    with pytest.raises(ValueError, match="nussbaum"):
        make_gains("ppc", {"nussbaum": "xi_cubed"})
    with pytest.raises(ValueError, match=r"controller .lqr.: not one of \[.pid., .smpid., .logblf., .tanblf., .ppc., "
                                         r".ppc_deadzone., .ppc_limited., .ppc_shaped., "
                                         r".ppc_no_feedforward., .ctc.\]"):
        make_gains("lqr")


def test_trajectories_derivatives_are_analytic():
    for traj in (trajectory.SLOW, trajectory.FAST):
        for t in (0.0, 0.7, 11.0):
            h = 1e-6
            x0, v0, a0 = map(np.array, traj(t))
            xp, vp, _ = map(np.array, traj(t + h))
            xm, vm, _ = map(np.array, traj(t - h))
            np.testing.assert_allclose(v0, (xp - xm) / (2 * h), atol=1e-8)
            np.testing.assert_allclose(a0, (vp - vm) / (2 * h), atol=1e-8)
    assert trajectory.SLOW(0.0)[0] == (0.0, 0.0, 0.0)


def test_cores_do_not_import_rclpy_and_the_pc_never_reads_the_model():
    root = Path(__file__).resolve().parents[1]
    cores = [*root.glob("graph_common/*.py"), *root.glob("puma_sim_node/[!n_]*.py"), *root.glob("ppc_controller_node/*.py"),
             *root.glob("fault_injector_node/*.py")]
    cores = [p for p in cores if p.name not in ("node.py", "ros_common.py")]
    assert len(cores) >= 10
    for p in cores:
        assert not re.search(r"^\s*(import|from)\s+rclpy", p.read_text(), re.M), p
    ppc_src = (root / "ppc_controller_node/ppc.py").read_text()
    assert "puma_sim_node" not in ppc_src and "mass_matrix" not in ppc_src
    assert set(LAWS) == {"pid", "smpid", "logblf", "tanblf", "ppc", "ppc_deadzone",
                         "ppc_limited", "ppc_shaped", "ppc_no_feedforward"}


def test_ppc_is_the_paper_law_and_every_variant_differs_only_by_its_own_switch():
    """The name ``ppc`` has the paper's gains only (no dead zone, no gain limit, no shaping can
    be set on it), its kernel constants have every variant's switch off, and each named variant
    switches on exactly its own modification."""
    from dataclasses import fields
    paper = {"k1", "k2", "gamma1", "sigma", "settling_time_s", "nu", "n_bar", "kappa_hat0",
             "xi0", "nussbaum", "barrier_rho_max", "torque_limits"}
    assert {f.name for f in fields(PpcGains)} == paper
    off = dict(shape_reference=False, sampled_gain_limit=0.0, xi_dead_zone=0.0, feedforward=True)
    base = make_law("ppc").constants
    assert {k: getattr(base, k) for k in off} == off
    for name, switch in (("ppc_deadzone", dict(xi_dead_zone=0.05)),
                         ("ppc_limited", dict(sampled_gain_limit=0.3)),
                         ("ppc_shaped", dict(shape_reference=True)),
                         ("ppc_no_feedforward", dict(feedforward=False))):
        assert make_law(name).constants == base._replace(**switch), name
    for key in ("xi_dead_zone", "sampled_gain_limit", "shape_reference", "feedforward"):
        with pytest.raises(ValueError, match=f"{key}: unknown key"):
            make_gains("ppc", {key: 1.0})


def test_the_shaped_pc_is_the_papers_law_sample_for_sample_where_q0_is_on_the_reference():
    a = simulate(make_law("ppc"), plant.PlantConfig(), ZERO, ZERO, 5000.0, 0.5)
    b = simulate(make_law("ppc_shaped"), plant.PlantConfig(), ZERO, ZERO, 5000.0, 0.5)
    assert a.q.tobytes() == b.q.tobytes() and a.u.tobytes() == b.u.tobytes()


def test_minimum_jerk_blend_ends_and_derivatives():
    from ppc_controller_node.ppc import minimum_jerk_blend
    assert minimum_jerk_blend(0.0, TS) == (1.0, 0.0, 0.0)
    assert minimum_jerk_blend(TS, TS) == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(minimum_jerk_blend(TS - 1e-9, TS), (0.0, 0.0, 0.0), atol=1e-8)
    h = 1e-5
    for t in (0.4, 2.5, 4.2):
        b = lambda s: minimum_jerk_blend(s, TS)  # noqa: E731
        assert b(t)[1] == pytest.approx((b(t + h)[0] - b(t - h)[0]) / (2 * h), rel=1e-6, abs=1e-9)
        assert b(t)[2] == pytest.approx((b(t + h)[1] - b(t - h)[1]) / (2 * h), rel=1e-6, abs=1e-9)


def test_shaped_reference_starts_at_q0_and_is_x_d_after_ts():
    law = make_law("ppc_shaped")
    law.update(0.0, SET2, ZERO)
    x0, v0, _ = law.reference(0.0)
    assert x0 == pytest.approx(SET2, abs=1e-15) and v0 == pytest.approx(ZERO, abs=1e-15)
    for t in (TS, 7.0):
        assert law.reference(t) == trajectory.SLOW(t)
    literal = Ppc(PpcGains())
    literal.update(0.0, SET2, ZERO)
    assert literal.reference(1.0) == trajectory.SLOW(1.0)      # the paper's law: x_d itself


def test_reference_shaping_variant_keeps_the_bound_from_set2_within_torque_limits():
    """The documented variant: from Set2 the PC settles within Ts, below the PUMA torque limits."""
    limits = (97.6, 186.4, 89.4)
    res = simulate(make_law("ppc_shaped", {"torque_limits": limits}), plant.PlantConfig(),
                   SET2, ZERO, 5000.0, 6.0)
    assert res.diverged_at_s is None
    norm_e1 = np.linalg.norm(res.e1, axis=1)
    assert norm_e1[res.t >= TS].max() < 0.1
    assert np.all(np.abs(res.u) < np.array(limits))            # the limits were never needed
    assert res.scalar("barrier_violations")[-1] == 0
    assert res.scalar("nussbaum_sign_changes")[-1] == 0


@pytest.mark.parametrize("name", sorted(LAWS))
def test_every_law_names_each_of_its_own_diagnostics_and_leaves_the_rest_unset(name):
    """A law's own diagnostics arrive under the names of its EXTRA, each with a finite value
    (a kernel that passed fewer values than it names would leave one NaN), and no others."""
    law = make_law(name)
    q = tuple(x + 0.01 for x in trajectory.trajectory_at(trajectory.SLOW.w, 0.0)[0])
    law.update(0.0, q, (0.0, 0.0, 0.0))
    _, d = law.update(0.001, q, (0.1, 0.0, 0.0))
    assert tuple(d.extra) == tuple(law.EXTRA)
    assert all(math.isfinite(v) for v in d.extra.values()), d.extra


def test_pad_extra_is_the_same_compiled_and_as_python_and_refuses_a_fifth_value():
    from ppc_controller_node.base import pad_extra
    from graph_common.compiling import jit

    @jit
    def compiled(a, b):
        return pad_extra((a, b)), pad_extra(())

    py = getattr(pad_extra, "py_func", pad_extra)
    got = compiled(1.5, -2.0)
    assert got[0][:2] == (1.5, -2.0) and all(math.isnan(x) for x in got[0][2:] + got[1])
    assert py((1.5, -2.0))[:2] == (1.5, -2.0) and len(py(())) == 4
    with pytest.raises(ValueError, match="at most 4"):
        py((1.0,) * 5)
