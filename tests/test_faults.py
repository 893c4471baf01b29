"""Fault injector core: pass-through, effectiveness (3), Duhem (44), and the expression parser."""
from __future__ import annotations

import math
import os
import struct

import numpy as np
import pytest

from fault_injector_node.expressions import Expression, ExpressionError
from fault_injector_node.faults import (Backlash, Bias, EffectivenessLoss, FaultConfig,
                                        FaultInjector, JointFaults, Reversal, Saturation,
                                        duhem_step, effectiveness)


def bits(xs) -> list[bytes]:
    return [struct.pack("<d", x) for x in xs]


def test_pass_through_is_the_identity_bit_for_bit():
    inj = FaultInjector()
    rng = np.random.default_rng(5)
    for u in [(-0.0, 0.0, -0.0), (1e-310, -5e300, 3.0)] + [tuple(rng.normal(size=3) * 50)
                                                             for _ in range(100)]:
        out, g1, g2 = inj.apply(1.0, (0.1, 0.2, 0.3), (0.0, 0.0, 0.0), u)
        assert bits(out) == bits(u)
        assert g1 == (1.0, 1.0, 1.0) and g2 == (0.0, 0.0, 0.0)


def test_unconfigured_joints_pass_through_bit_for_bit_beside_a_faulty_one():
    cfg = FaultConfig((JointFaults(), JointFaults(EffectivenessLoss(0.0, 0.5, 10.0, 2)),
                       JointFaults()))
    out, _, _ = FaultInjector(cfg).apply(1.0, (0, 0, 0), (0, 0, 0), (-0.0, 4.0, -0.0))
    assert bits((out[0], out[2])) == bits((-0.0, -0.0)) and out[1] != 4.0


def test_effectiveness_at_tf_one_time_constant_and_long_after():
    f = EffectivenessLoss(start_s=30.0, b=0.15, a=10.0)
    assert effectiveness(f, 29.999) == 1.0
    assert effectiveness(f, 30.0) == 1.0
    assert effectiveness(f, 30.1) == pytest.approx(1 - 0.15 * (1 - math.exp(-1.0)), rel=1e-14)
    assert effectiveness(f, 1e6) == pytest.approx(0.85, rel=1e-15)
    abrupt = EffectivenessLoss(start_s=1.0, b=0.8, a=1e6)
    assert effectiveness(abrupt, 1.0 + 1e-4) == pytest.approx(0.2, abs=1e-12)


def test_a_reversal_flips_what_the_actuator_delivers_from_its_start_on():
    """u_a = Gamma1 P B(u) + Gamma2 with P = -1 from start_s: before it the joint is untouched
    bit for bit, after it u_a is exactly the negated (effectiveness-scaled) command, reported as
    a negative Gamma1; the bias is not reversed (it is not the actuator's)."""
    rev = FaultConfig((JointFaults(reversal=Reversal(2.0, 1)),
                       JointFaults(effectiveness=EffectivenessLoss(0.0, 0.5, 1e6, 2),
                                   reversal=Reversal(2.0, 2)),
                       JointFaults(bias=Bias(0.0, "3", 3), reversal=Reversal(2.0, 3))))
    rng = np.random.default_rng(8)
    for t in (0.0, 1.999, 2.0, 7.5):
        inj = FaultInjector(rev)
        u = tuple(float(x) for x in rng.normal(size=3) * 40)
        out, g1, g2 = inj.apply(t, (0, 0, 0), (0, 0, 0), u)
        p = -1.0 if t >= 2.0 else 1.0
        g_eff = effectiveness(rev.joints[1].effectiveness, t)
        assert bits(out) == bits((p * u[0], p * (g_eff * u[1]), p * u[2] + 3.0))
        assert g1 == (p, p * g_eff, p) and g2 == (0.0, 0.0, 3.0)
    with pytest.raises(ValueError, match=r"joint_2\.reversal\.start_s"):
        Reversal(math.nan, 2)


def test_the_saturation_clips_the_command_before_the_other_stages_and_only_beyond_its_limit():
    """sat(u) = clip(u, -L, L) per joint: a command within the limit passes bit for bit, one
    beyond it is L with its sign; the effectiveness loss then scales the clipped command, the
    backlash sees the clipped one, and the bias (not the actuator's) is added unclipped."""
    lim = (97.6, 186.4, 89.4)
    sat = FaultConfig((JointFaults(saturation=Saturation(lim[0], 1)),
                       JointFaults(effectiveness=EffectivenessLoss(0.0, 0.5, 1e9, 2),
                                   saturation=Saturation(lim[1], 2)),
                       JointFaults(bias=Bias(0.0, "200", 3), saturation=Saturation(lim[2], 3))))
    rng = np.random.default_rng(3)
    for _ in range(200):
        u = tuple(float(x) for x in rng.normal(size=3) * 150)
        out, _, _ = FaultInjector(sat).apply(1.0, (0, 0, 0), (0, 0, 0), u)
        c = [min(max(x, -m), m) for x, m in zip(u, lim)]
        assert bits(out) == bits((c[0], 0.5 * c[1], c[2] + 200.0))
        assert abs(u[0]) > lim[0] or bits((out[0],)) == bits((u[0],))
    both = FaultConfig((JointFaults(backlash=Backlash(2.0, 1.2, 0.3, 1),
                                    saturation=Saturation(10.0, 1)),) + (JointFaults(),) * 2)
    clipped = FaultConfig((JointFaults(backlash=Backlash(2.0, 1.2, 0.3, 1)),)
                          + (JointFaults(),) * 2)
    a, b = FaultInjector(both), FaultInjector(clipped)
    for x in (5.0, 50.0, -80.0, 3.0):          # the backlash of sat(u) = the backlash of clip(u)
        assert a.apply(0.0, (0, 0, 0), (0, 0, 0), (x, 0.0, 0.0))[0][0] == \
            b.apply(0.0, (0, 0, 0), (0, 0, 0), (min(max(x, -10.0), 10.0), 0.0, 0.0))[0][0]
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match=r"joint_2\.saturation\.limit_Nm"):
            Saturation(bad, 2)


@pytest.mark.parametrize("kw, field", [(dict(b=1.0), "b"), (dict(b=-0.1), "b"), (dict(a=0.0), "a"),
                                       (dict(a=math.nan), "a"), (dict(start_s=math.inf), "start_s")])
def test_bad_effectiveness_is_refused_naming_joint_and_field(kw, field):
    args = dict(start_s=0.0, b=0.1, a=1.0) | kw
    with pytest.raises(ValueError, match=rf"joint_2\.effectiveness.*{field}"):
        EffectivenessLoss(**args, joint=2)


def test_bad_backlash_and_bias_are_refused_naming_the_joint():
    with pytest.raises(ValueError, match=r"joint_3\.backlash: need delta_h > beta_h"):
        Backlash(1.0, 0.3, 0.35, joint=3)
    with pytest.raises(ValueError, match=r"joint_1\.backlash\.gamma_h"):
        Backlash(0.0, 1.16, 0.35, joint=1)
    with pytest.raises(ValueError, match=r"joint_1\.bias\.expression: unknown name 'x'"):
        Bias(0.0, "x + 1", joint=1)


PAPER = Backlash(gamma_h=1.0, delta_h=1.16, beta_h=0.35)


def duhem_path(rate_hz: float, t_end: float, amp: float = 20.0, f_hz: float = 1.0) -> dict:
    """Output at every 1 ms for u = amp sin(2 pi f t): turning points fall on the 1 kHz grid."""
    n = int(round(t_end * rate_hz))
    u_prev = ua = 0.0
    out = {}
    stride = int(round(rate_hz / 1000.0))
    for k in range(n + 1):
        u = amp * math.sin(2 * math.pi * f_hz * k / rate_hz)
        ua = duhem_step(PAPER, u_prev, ua, u)
        u_prev = u
        if k % stride == 0:
            out[k // stride] = ua
    return out


def test_duhem_is_rate_independent_1khz_vs_100khz():
    a, b = duhem_path(1000.0, 2.0), duhem_path(100_000.0, 2.0)
    worst = max(abs(a[k] - b[k]) for k in a)
    assert worst < 1e-9


def test_duhem_loop_asymptotes_have_slope_delta_and_bounded_offset():
    # Over a periodic input the loop's branches approach u_a = delta_h u -/+ (delta_h - beta_h)/gamma_h
    bound = (PAPER.delta_h - PAPER.beta_h) / PAPER.gamma_h
    u_prev = ua = 0.0
    us = 30.0 * np.sin(np.linspace(0, 6 * 2 * np.pi, 60001))
    offsets, slopes = [], []
    for u in us:
        new = duhem_step(PAPER, u_prev, ua, float(u))
        if abs(u) > 20 and u != u_prev:
            slopes.append((new - ua) / (u - u_prev))
        ua, u_prev = new, float(u)
        offsets.append(ua - PAPER.delta_h * u)
    assert max(abs(o) for o in offsets[20000:]) <= bound * (1 + 1e-9)
    assert np.median(np.abs(np.array(slopes) - PAPER.delta_h)) < 1e-6


def test_order_backlash_then_effectiveness_then_bias():
    cfg = FaultConfig((JointFaults(EffectivenessLoss(0.0, 0.5, 1e9, 1), Bias(0.0, "u1 + 1", 1),
                                   PAPER),) + (JointFaults(),) * 2)
    out, g1, g2 = FaultInjector(cfg).apply(1.0, (0, 0, 0), (0, 0, 0), (2.0, 0.0, 0.0))
    b = duhem_step(PAPER, 0.0, 0.0, 2.0)
    assert out[0] == pytest.approx(0.5 * b + 3.0, rel=1e-15)
    assert g1[0] == 0.5 and g2[0] == 3.0


def test_bias_is_zero_before_its_start_and_follows_the_paper_expression_after():
    text = "30*sin(q1*q2) + 4*cos(qd1*q2) + 15*cos(qd1*q2)"   # scenario 2, as printed
    cfg = FaultConfig((JointFaults(bias=Bias(20.0, text, 1)),) + (JointFaults(),) * 2)
    inj = FaultInjector(cfg)
    q, qd = (0.3, -0.4, 0.1), (0.2, 0.0, 0.0)
    assert inj.apply(19.9999, q, qd, (1.0, 2.0, 3.0))[0] == (1.0, 2.0, 3.0)
    out = inj.apply(20.0, q, qd, (1.0, 2.0, 3.0))[0]
    assert out[0] == pytest.approx(1.0 + 30 * np.sin(-0.12) + 19 * np.cos(-0.08), rel=1e-14)


MALICIOUS = [
    "__import__('os')", "().__class__", "open('x')", "q1.real", "lambda: 0",
    "[x for x in ()]", "exec('1')", "eval('1')", "getattr(q1, 'real')", "globals()",
    "q1[0]", "'abc'", "b'x'", "True", "None", "1j", "q1 if q2 else q3", "q1 < q2",
    "q1 and q2", "x + 1", "sin", "sin(q1, q2)", "min(q1)", "sin(x=q1)", "sin(*q1)",
    "(q1", "sin(q1", "q1 +", "", "   ", "q1; q2", "import os", "q1 = 2", "{1: 2}",
    "(q1, q2)", "~q1", "q1 // 2", "q1 @ q2", "f'{q1}'", "os.system('x')",
]


@pytest.mark.parametrize("text", MALICIOUS)
def test_parser_refuses_malicious_or_malformed_input_with_a_message(text, tmp_path):
    os.chdir(tmp_path)
    with pytest.raises(ExpressionError) as info:
        Expression(text)
    assert str(info.value)
    assert not (tmp_path / "x").exists()   # nothing ran


def test_parser_error_says_where():
    with pytest.raises(ExpressionError, match="unknown name 'foo' at column 7"):
        Expression("q1 + (foo * 2)")
    with pytest.raises(ExpressionError, match="syntax error at column"):
        Expression("sin(q1")


def test_valid_expressions_agree_with_numpy():
    rng = np.random.default_rng(11)
    cases = {
        "30*sin(q1*q2) + 4*cos(qd1*q2) + 15*cos(qd1*q2)":
            lambda v: 30 * np.sin(v["q1"] * v["q2"]) + 19 * np.cos(v["qd1"] * v["q2"]),
        "exp(-t/2) * tanh(u1) - sqrt(abs(q3)) + log(1 + qd2**2)":
            lambda v: np.exp(-v["t"] / 2) * np.tanh(v["u1"]) - np.sqrt(abs(v["q3"]))
            + np.log(1 + v["qd2"] ** 2),
        "max(u2, u3, 0) - min(q1, -q2) + pi % 2 + tan(qd3/4)":
            lambda v: max(v["u2"], v["u3"], 0) - min(v["q1"], -v["q2"]) + np.pi % 2
            + np.tan(v["qd3"] / 4),
        "-(+q1) ** 2": lambda v: -(v["q1"] ** 2),
    }
    for text, ref in cases.items():
        e = Expression(text)
        for _ in range(50):
            v = dict(zip(["t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "u1", "u2", "u3"],
                         rng.normal(size=10)))
            assert e(v) == pytest.approx(ref(v), rel=1e-12, abs=1e-12)


def test_runtime_math_error_names_the_expression():
    e = Expression("log(q1)")
    with pytest.raises(ValueError, match=r"expression 'log\(q1\)' failed"):
        e({"q1": -1.0})


def test_the_injector_parameters_carry_every_scenario_fault_exactly():
    """Scenario file -> ROS parameters -> FaultConfig and SensorConfig give the configs the
    in-process backend builds from the same file, for every shipped scenario: one schema, two
    paths."""
    from fault_injector_node import sensors
    from fault_injector_node.faults import config_from_parameters
    from scenarios import build
    from scenarios.config import SCENARIO_DIR, load_scenario, resolve
    spec = sensors.node_parameter_spec()
    for f in sorted(SCENARIO_DIR.glob("*.yaml")):
        r = resolve(load_scenario(f), output_dir="/tmp/unused")
        params = build.node_parameters(r, r.controllers[0])["fault_injector"]
        assert set(params) <= set(spec), f.name
        values = {k: params.get(k, default) for k, (default, _) in spec.items()}
        assert config_from_parameters(values) == r.faults, f.name
        assert sensors.config_from_parameters(values) == r.sensors, f.name
