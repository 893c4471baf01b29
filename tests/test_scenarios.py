"""Scenario files: every shipped file, strict refusal of broken ones, resolution."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fault_injector_node.faults import EffectivenessLoss
from puma_sim_node.model import NOMINAL
from scenarios.config import SCENARIO_DIR, Resolved, ScenarioError, load_scenario, resolve
from ppc_controller_node.laws import make_gains
from ppc_controller_node.laws import PC_LAWS
from scenarios import build

SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def test_the_paper_scenarios_and_the_ones_beyond_it_are_shipped():
    assert {"normal", "fault", "backlash", "initial_out_of_bound", "inertia_uncertainty",
            "unknown_direction", "polarity_reversal"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load_and_resolve_reproducibly(name):
    s = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    a, b = resolve(s), resolve(load_scenario(SCENARIO_DIR / f"{name}.yaml"))
    assert a == b                                              # the draw is seeded
    doc = a.record()
    assert json.loads(json.dumps(doc)) == doc                   # plain JSON data
    assert Resolved.from_record(json.loads(json.dumps(doc))) == a   # and read back exactly
    assert a.control_rate_hz == 5000.0 and a.duration_s == 60.0
    # the paper's five in every file; beside them, only named variants of the PC
    assert set(a.gains) == set(a.controllers) >= {"pid", "smpid", "logblf", "tanblf", "ppc"}
    assert set(a.controllers) - {"pid", "smpid", "logblf", "tanblf"} <= set(PC_LAWS)
    assert a.gains["ppc"] == make_gains("ppc", s.gains.get("ppc", {}))   # the file's, filled in
    assert a.gains["ppc"].k1 == 200.0
    params = build.node_parameters(a, "ppc")
    assert params["puma_sim"]["control_rate_hz"] == 5000.0
    one = a.only("ppc")
    assert one.record()["controller"] == "ppc" and list(one.record()["gains"]) == ["ppc"]
    assert Resolved.from_record(one.record()) == one


def test_the_bound_is_the_scenarios_and_the_pc_is_designed_for_it_unless_told_otherwise(tmp_path):
    """``bound`` is one yardstick for every controller; the PC's Ts and gamma1 default to it,
    a scenario may design the PC for other values, and the record carries both."""
    f = tmp_path / "b.yaml"
    f.write_text("name: b\nbound: {settling_time_s: 2.0, gamma1: 0.05}\n"
                 "controllers: [pid, ppc]\n")
    r = resolve(load_scenario(f), output_dir=str(tmp_path))
    assert (r.bound.settling_time_s, r.bound.gamma1) == (2.0, 0.05)
    assert (r.gains["ppc"].settling_time_s, r.gains["ppc"].gamma1) == (2.0, 0.05)
    for c in r.controllers:                         # every run's record names the same bound
        assert r.only(c).record()["bound"] == {"settling_time_s": 2.0, "gamma1": 0.05}
        assert Resolved.from_record(r.only(c).record()).bound == r.bound
    f.write_text("name: b\nbound: {settling_time_s: 2.0}\ngains: {ppc: {settling_time_s: 1.5}}\n")
    d = resolve(load_scenario(f), output_dir=str(tmp_path))
    assert d.gains["ppc"].settling_time_s == 1.5 and d.bound.settling_time_s == 2.0
    assert d.gains["ppc"].gamma1 == 0.1 == d.bound.gamma1      # the bound's default, the paper's
    doc = d.only("ppc").record()
    assert doc["gains"]["ppc"]["settling_time_s"] == 1.5 and doc["bound"]["settling_time_s"] == 2.0


def test_paper_values_are_in_the_files():
    f = resolve(load_scenario(SCENARIO_DIR / "fault.yaml")).faults.joints
    assert f[1].effectiveness == EffectivenessLoss(start_s=30.0, b=0.15, a=10.0, joint=2)
    assert f[0].bias.start_s == 20.0
    assert resolve(load_scenario(SCENARIO_DIR / "fault_severe.yaml")).faults.joints[
        1].effectiveness.b == 0.8
    s2 = resolve(load_scenario(SCENARIO_DIR / "initial_out_of_bound.yaml"))
    assert s2.initial.q == pytest.approx([0.0, -1.0471975511965976, -0.3141592653589793])
    u = resolve(load_scenario(SCENARIO_DIR / "inertia_uncertainty.yaml"))
    assert u.plant.uncertainty_time_s == 10.0 and u.inertia_draw.seed == 1
    assert u.plant.uncertain_params != NOMINAL
    assert resolve(load_scenario(SCENARIO_DIR / "fast_fault.yaml")).trajectory == "fast"


BROKEN = [
    ("name: x\nbogus: 1\n", r"bogus: unknown key"),
    ("name: x\nplant: {substep: 2}\n", r"plant\.substep: unknown key"),
    ("name: x\nduration_s: ten\n", r"duration_s: expected a number, got 'ten'"),
    ("name: x\nduration_s: -1\n", r"duration_s: must be finite and > 0"),
    ("name: x\ncontrol_rate_hz: 3000\n", r"control_rate_hz: .*whole-nanosecond"),
    ("name: x\nplant: {friction: 1}\n", r"plant\.friction: expected true or false"),
    ("name: x\ninitial: {position: [0, 0]}\n", r"initial\.position: expected a list of 3 values, got 2"),
    ("name: x\ntrajectory: medium\n", r"trajectory: .*medium"),
    ("name: x\ncontrollers: [pid, lqr]\n", r"controllers\[1\]: unknown controller 'lqr'"),
    ("name: x\ngains: {ppc: {k1: -3}}\n", r"gains\.ppc: PpcGains\.k1 must be finite and > 0"),
    ("name: x\ngains: {ppc: {k7: 1}}\n", r"gains\.ppc\.k7: unknown key"),
    ("name: x\nfaults: {joint_2: {effectiveness: {start_s: 30, b: 1.0, a: 10}}}\n",
     r"faults\.joint_2\.effectiveness: joint_2\.effectiveness\.b must satisfy 0 <= b < 1"),
    ("name: x\nfaults: {joint_2: {effectiveness: {start_s: 30, b: 0.1}}}\n",
     r"faults\.joint_2\.effectiveness\.a: required key is missing"),
    ("name: x\nfaults: {joint_1: {bias: {start_s: 0, expression: \"__import__('os')\"}}}\n",
     r"faults\.joint_1\.bias: .*call of '__import__' is not allowed"),
    ("name: x\nfaults: {joint_4: {}}\n", r"faults\.joint_4: unknown key"),
    ("name: x\nfaults: {joint_3: {backlash: {gamma_h: 1, delta_h: 0.3, beta_h: 0.35}}}\n",
     r"faults\.joint_3\.backlash: .*delta_h > beta_h"),
    ("name: x\ninertia_uncertainty: {scale: -1}\n", r"inertia_uncertainty\.scale: must be >= 0"),
    ("description: no name\n", r"name: required key is missing"),
    ("- a list\n", r"top level must be a mapping"),
    ("name: [unbalanced\n", r"cannot read YAML"),
]


@pytest.mark.parametrize("text, message", BROKEN)
def test_broken_scenarios_are_refused_naming_file_key_and_problem(tmp_path, text, message):
    f = tmp_path / "broken.yaml"
    f.write_text(text)
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(f)
    assert str(info.value).startswith(str(f))


def test_run_py_refuses_a_broken_file_cleanly_and_starts_nothing(tmp_path):
    f = tmp_path / "broken.yaml"
    out = tmp_path / "out"
    f.write_text(f"name: x\noutput_dir: {out}\nfaults: {{joint_2: {{effectiveness: "
                 "{start_s: 30, b: 1.5, a: 10}}}\n")
    root = Path(__file__).resolve().parents[1]
    p = subprocess.run([sys.executable, str(root / "scenarios/run.py"), str(f)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert "faults.joint_2.effectiveness" in p.stderr and "b must satisfy" in p.stderr
    assert "Traceback" not in p.stdout + p.stderr
    assert not out.exists()                                   # nothing was started or written


def test_command_line_overrides_are_checked_too():
    s = load_scenario(SCENARIO_DIR / "normal.yaml")
    r = resolve(s, controllers=["ppc"], duration_s=2.0, seed=4, output_dir="/tmp/x")
    assert r.controllers == ("ppc",) and r.duration_s == 2.0 and r.seed == 4
    with pytest.raises(ScenarioError, match="command line: duration_s"):
        resolve(s, duration_s=-1.0)


def test_the_forward_command_topic_of_a_scenario_reaches_the_controller_and_the_record():
    """``forward_command_topic`` (the ros2_control bridge) is the controller's parameter of
    that name, is in the recorded scenario and read back from it; off by default."""
    from scenarios.build import node_parameters
    from scenarios.config import Resolved, Scenario, resolve
    on = resolve(Scenario(name="fwd", controllers=("pid",),
                          forward_command_topic="/forward_effort_controller/commands"))
    off = resolve(Scenario(name="fwd", controllers=("pid",)))
    assert node_parameters(on, "pid")["ppc_controller"]["forward_command_topic"] == \
        "/forward_effort_controller/commands"
    assert node_parameters(off, "pid")["ppc_controller"]["forward_command_topic"] == ""
    back = Resolved.from_record(on.only("pid").record())
    assert back.forward_command_topic == "/forward_effort_controller/commands"
