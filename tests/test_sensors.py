"""The sensor path (fault_injector_node/sensors.py): each stage's defining property, the seeded
random numbers, the strict schema, and one scenario bit-identical across backends and reruns."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fault_injector_node.sensors import (Delay, Dropout, JointSensor, Noise, Quantization,
                                         SensorConfig, SensorPath, Stuck, config_from_parameters,
                                         normal, sensor_parameters, uniform)

ROOT = Path(__file__).resolve().parents[1]
H_NS = 200_000                                   # 5 kHz


def _truth(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth true trajectory of n samples (q, qd) with q̇ the derivative of q."""
    t = np.arange(n) * H_NS * 1e-9
    w = np.array([1.0, 1.7, 2.3]) + seed
    return 0.3 * np.sin(np.outer(t, w)), 0.3 * w * np.cos(np.outer(t, w))


def _run(config: SensorConfig, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    path = SensorPath(config)
    out = [path.measure(k * H_NS, tuple(q[k]), tuple(qd[k])) for k in range(len(q))]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


def _one(joint: int = 0, seed: int = 0, **stages) -> SensorConfig:
    joints = [JointSensor()] * 3
    joints[joint] = JointSensor(**stages)
    return SensorConfig(tuple(joints), seed)


def test_no_stage_passes_the_state_through_bit_for_bit():
    q, qd = _truth(50)
    q[3, 1], qd[4, 2] = -0.0, -0.0
    qm, qdm = _run(SensorConfig(), q, qd)
    assert qm.tobytes() == q.tobytes() and qdm.tobytes() == qd.tobytes()


def test_uniforms_are_in_the_open_interval_and_normals_standard():
    u = np.array([uniform(3, k * H_NS, j, c) for k in range(4000) for j in range(3)
                  for c in range(2)])
    assert 0.0 < u.min() and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 4 * math.sqrt(1 / 12 / len(u))
    # uniform bins: chi-square with 9 degrees of freedom below its 0.999 quantile (27.9)
    counts = np.histogram(u, bins=10, range=(0, 1))[0]
    assert ((counts - len(u) / 10) ** 2 / (len(u) / 10)).sum() < 27.9
    z = np.array([normal(3, k * H_NS, j, 0) for k in range(8000) for j in range(3)])
    assert abs(z.mean()) < 4 / math.sqrt(len(z)) and abs(z.std() - 1.0) < 0.03
    assert abs(np.mean(z ** 3)) < 0.1 and abs(np.mean(z ** 4) - 3.0) < 0.25
    # neighbouring keys are uncorrelated: successive stamps and the two noise channels
    assert abs(np.corrcoef(z[:-3], z[3:])[0, 1]) < 0.05
    zd = np.array([normal(3, k * H_NS, 0, 1) for k in range(8000)])
    assert abs(np.corrcoef(z[0::3], zd)[0, 1]) < 0.05


def test_noise_has_its_standard_deviation_and_depends_on_the_seed_alone():
    q, qd = _truth(6000)
    cfg = _one(1, seed=11, noise=Noise(q_std=2e-4, qd_std=3e-3))
    qm, qdm = _run(cfg, q, qd)
    assert np.array_equal(qm[:, [0, 2]], q[:, [0, 2]])          # only joint 2 is noisy
    eq, eqd = qm[:, 1] - q[:, 1], qdm[:, 1] - qd[:, 1]
    assert abs(eq.std() / 2e-4 - 1) < 0.05 and abs(eqd.std() / 3e-3 - 1) < 0.05
    assert abs(eq.mean()) < 4 * 2e-4 / math.sqrt(len(eq))
    again = _run(cfg, q, qd)
    assert np.array_equal(again[0], qm) and np.array_equal(again[1], qdm)
    other = _run(_one(1, seed=12, noise=Noise(2e-4, 3e-3)), q, qd)
    assert not np.any(other[0][:, 1] == qm[:, 1])
    # counter-based: the noise of a sample does not depend on what was measured before it
    q2, qd2 = _truth(6000, seed=1)
    shifted = _run(cfg, q2, qd2)
    assert np.allclose(shifted[0][:, 1] - q2[:, 1], eq, rtol=0, atol=1e-15)


def test_quantization_floors_to_whole_counts_and_differences_the_velocity():
    q, qd = _truth(3000)
    counts = 4096.0
    step = 2 * math.pi / counts
    qm, qdm = _run(_one(0, quantization=Quantization(counts)), q, qd)
    n = qm[:, 0] / step
    assert np.allclose(n, np.round(n), rtol=0, atol=1e-6)
    assert np.all(qm[:, 0] <= q[:, 0]) and np.all(q[:, 0] - qm[:, 0] < step)
    assert np.array_equal(qdm[:, 0], qd[:, 0])                  # velocity: the sensor's own
    qm, qdm = _run(_one(0, quantization=Quantization(counts, "difference")), q, qd)
    assert qdm[0, 0] == qd[0, 0]
    assert np.array_equal(qdm[1:, 0], (qm[1:, 0] - qm[:-1, 0]) / (H_NS * 1e-9))
    # each differenced velocity is a whole number of counts per sample
    per = qdm[1:, 0] * H_NS * 1e-9 / step
    assert np.allclose(per, np.round(per), atol=1e-6) and set(np.round(per)) <= {-1, 0, 1}


def test_a_stuck_sensor_repeats_its_last_reading():
    q, qd = _truth(1000)
    start = 0.1                                                  # sample 500
    qm, qdm = _run(_one(2, stuck=Stuck(start)), q, qd)
    k = 500
    assert np.array_equal(qm[:k, 2], q[:k, 2])
    assert np.all(qm[k:, 2] == q[k - 1, 2]) and np.all(qdm[k:, 2] == qd[k - 1, 2])
    qm, qdm = _run(_one(2, stuck=Stuck(start), quantization=Quantization(1e6, "difference")),
                   q, qd)
    assert np.all(qdm[k:, 2] == 0.0)                             # a frozen encoder: no motion


@pytest.mark.parametrize("d", [1, 3, 17])
def test_a_delay_of_d_samples_gives_the_reading_of_d_samples_before(d):
    q, qd = _truth(400)
    qm, qdm = _run(_one(0, delay=Delay(d)), q, qd)
    assert np.array_equal(qm[d:, 0], q[:-d, 0]) and np.array_equal(qdm[d:, 0], qd[:-d, 0])
    assert np.all(qm[:d, 0] == q[0, 0])                          # before d: sample 0
    # per joint: a different delay on another joint
    cfg = SensorConfig((JointSensor(delay=Delay(d)), JointSensor(delay=Delay(2)), JointSensor()))
    qm, _ = _run(cfg, q, qd)
    assert np.array_equal(qm[2:, 1], q[:-2, 1]) and np.array_equal(qm[:, 2], q[:, 2])


def test_dropped_samples_hold_the_last_delivered_value_at_their_rate():
    q, qd = _truth(20000)
    qm, qdm = _run(_one(1, seed=5, dropout=Dropout(0.2)), q, qd)
    fresh = qm[:, 1] == q[:, 1]
    held = ~fresh
    assert not held[0]
    assert abs(held.mean() - 0.2) < 4 * math.sqrt(0.2 * 0.8 / len(held))
    idx = np.flatnonzero(held)
    assert np.array_equal(qm[idx, 1], qm[idx - 1, 1]) and np.array_equal(qdm[idx, 1], qdm[idx - 1, 1])
    # two samples in a row are lost as often as independence says
    both = (held[1:] & held[:-1]).mean()
    assert abs(both - 0.04) < 4 * math.sqrt(0.04 * 0.96 / len(held))


def test_stages_compose_in_the_documented_order():
    q, qd = _truth(500)
    cfg = _one(0, seed=2, noise=Noise(1e-3, 0.0), quantization=Quantization(1e4), delay=Delay(4))
    qm, _ = _run(cfg, q, qd)
    step = 2 * math.pi / 1e4
    noisy = q[:, 0] + 1e-3 * np.array([normal(2, k * H_NS, 0, 0) for k in range(500)])
    sensor = step * np.floor(noisy / step)                       # noise, then the encoder
    assert np.array_equal(qm[4:, 0], sensor[:-4])                # then the transport


def test_the_parameters_give_back_the_config():
    cfg = SensorConfig((JointSensor(noise=Noise(1e-4, 2e-3, joint=1), delay=Delay(3, joint=1)),
                        JointSensor(quantization=Quantization(62832.0, "difference", joint=2),
                                    stuck=Stuck(4.5, joint=2)),
                        JointSensor(dropout=Dropout(0.01, joint=3))), seed=99)
    params = sensor_parameters(cfg)
    assert params["sensor.joint_1.delay.samples"] == 3 and type(params["sensor.seed"]) is int
    assert params["sensor.joint_3.noise.enabled"] is False
    from fault_injector_node.sensors import parameter_spec
    full = {k: v[0] for k, v in parameter_spec().items()} | params
    assert config_from_parameters(full) == cfg


@pytest.mark.parametrize("section, message", [
    ("joint_2: {delay: {samples: 1001}}", r"sensor_faults\.joint_2\.delay: joint_2\.delay\.samples must be in \[0, 1000\]"),
    ("joint_1: {delay: {samples: 1.5}}", r"sensor_faults\.joint_1\.delay\.samples: expected an integer"),
    ("joint_3: {dropout: {probability: 1.0}}", r"sensor_faults\.joint_3\.dropout: .*0 <= p < 1"),
    ("joint_1: {noise: {q_std: -1.0, qd_std: 0.0}}", r"sensor_faults\.joint_1\.noise: .*q_std must be >= 0"),
    ("joint_1: {noise: {q_std: 1.0e-4}}", r"sensor_faults\.joint_1\.noise\.qd_std: required key is missing"),
    ("joint_1: {quantization: {counts_per_rev: 0.5}}", r"counts_per_rev must be >= 1"),
    ("joint_1: {quantization: {counts_per_rev: 4096, velocity: tacho}}", r"velocity must be one of \['sensor', 'difference'\]"),
    ("joint_1: {stuck: {start_s: .nan}}", r"sensor_faults\.joint_1\.stuck\.start_s: must be finite"),
    ("joint_4: {stuck: {start_s: 1.0}}", r"sensor_faults\.joint_4: unknown key"),
    ("joint_1: {jitter: {}}", r"sensor_faults\.joint_1\.jitter: unknown key"),
    ("seed: -1", r"sensor_faults\.seed: must be in \[0, 2\*\*63\)"),
])
def test_a_bad_sensor_fault_is_refused_naming_its_key(tmp_path, section, message):
    from scenarios.config import ScenarioError, load_scenario
    f = tmp_path / "s.yaml"
    f.write_text(f"name: s\nsensor_faults: {{{section}}}\n")
    with pytest.raises(ScenarioError, match=message):
        load_scenario(f)


def test_the_scenario_seed_seeds_the_sensors_unless_they_have_their_own(tmp_path):
    from scenarios.config import Resolved, load_scenario, resolve
    f = tmp_path / "s.yaml"
    f.write_text("name: s\nseed: 4\nsensor_faults: {joint_1: {noise: {q_std: 1.0e-4, "
                 "qd_std: 0.0}}}\n")
    r = resolve(load_scenario(f), output_dir=str(tmp_path))
    assert r.sensors.seed == 4 and resolve(load_scenario(f), seed=9,
                                           output_dir=str(tmp_path)).sensors.seed == 9
    assert Resolved.from_record(r.record()) == r
    f.write_text(f.read_text().replace("{joint_1", "{seed: 21, joint_1"))
    assert resolve(load_scenario(f), seed=9, output_dir=str(tmp_path)).sensors.seed == 21


def test_the_graph_answers_the_measured_state_behind_the_sensor_path(tmp_path):
    """The builder wires the controller to /measured_joint_states and the plant to one state
    subscriber only when a sensor fault is configured."""
    from scenarios import build
    from scenarios.config import load_scenario, resolve
    f = tmp_path / "s.yaml"
    f.write_text("name: s\ncontrollers: [pid]\n")
    plain = build.node_parameters(resolve(load_scenario(f), output_dir=str(tmp_path)), "pid")
    f.write_text("name: s\ncontrollers: [pid]\nsensor_faults: {joint_2: {delay: {samples: 2}}}\n")
    faulty = build.node_parameters(resolve(load_scenario(f), output_dir=str(tmp_path)), "pid")
    assert plain["ppc_controller"]["state_topic"] == "/joint_states"
    assert faulty["ppc_controller"]["state_topic"] == "/measured_joint_states"
    assert (plain["puma_sim"]["min_state_subscribers"],
            faulty["puma_sim"]["min_state_subscribers"]) == (2, 1)
    assert faulty["fault_injector"]["sensor.joint_2.delay.samples"] == 2


_PURE = """
import json, sys
sys.path.insert(0, {tests!r})
from test_sensors import _run, _truth, _MIXED
q, qd = _truth(300)
qm, qdm = _run(_MIXED, q, qd)
print(json.dumps([qm.tobytes().hex(), qdm.tobytes().hex()]))
"""
_MIXED = SensorConfig((JointSensor(noise=Noise(1e-4, 1e-3), quantization=Quantization(5e4, "difference"),
                                   delay=Delay(3), dropout=Dropout(0.1)),
                       JointSensor(stuck=Stuck(0.03), quantization=Quantization(1e3)),
                       JointSensor(noise=Noise(0.0, 1e-2), delay=Delay(1))), seed=123)


def test_the_compiled_kernel_gives_the_bits_of_plain_python():
    res = subprocess.run([sys.executable, "-c", _PURE.format(tests=str(ROOT / "tests"))],
                         env=dict(os.environ, NUMBA_DISABLE_JIT="1"), cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    q, qd = _truth(300)
    qm, qdm = _run(_MIXED, q, qd)
    assert json.loads(res.stdout.splitlines()[-1]) == [qm.tobytes().hex(), qdm.tobytes().hex()]


SENSOR_SCENARIO = """\
name: sensors
duration_s: 0.4
control_rate_hz: 2000
controllers: [pid]
faults:
  joint_1:
    bias: {{start_s: 0.1, expression: "5*sin(q1*q2) + qd1"}}
sensor_faults:
  seed: {seed}
  joint_1:
    noise: {{q_std: 1.0e-4, qd_std: 1.0e-3}}
    quantization: {{counts_per_rev: 62832, velocity: difference}}
  joint_2:
    delay: {{samples: 3}}
    dropout: {{probability: 0.2}}
  joint_3:
    stuck: {{start_s: 0.25}}
output_dir: {out}
"""


def test_a_sensor_fault_scenario_is_bit_identical_across_backends_and_reruns(procs, tmp_path):
    from test_e2e import RUN, joint_state_payloads

    from graph_common import conventions as rc
    from scenarios.recording.mcap_io import per_sample_topics
    from graph_common.formats.mcap_reader import read_tapes, topic_counts
    topics = [rc.TOPIC_JOINT_STATES, rc.TOPIC_MEASURED_STATES, rc.TOPIC_EFFORT_COMMAND,
              rc.TOPIC_APPLIED_EFFORT, rc.TOPIC_CONTROLLER_DIAGNOSTICS]
    payloads = {}
    for out, backend, seed in [("a", "inprocess", 7), ("b", "inprocess", 7), ("c", "composed", 7),
                               ("d", "processes", 7), ("e", "inprocess", 8)]:
        f = tmp_path / f"{out}.yaml"
        f.write_text(SENSOR_SCENARIO.format(seed=seed, out=tmp_path / out))
        p = procs.start(RUN + [str(f), "--backend", backend, "--no-plots"])
        stdout, stderr = p.communicate(timeout=300)
        assert p.returncode == 0, stdout + stderr
        mcap = tmp_path / out / "pid.mcap"
        counts = topic_counts(mcap)
        assert all(counts[t] == 800 for t in per_sample_topics(True)), counts
        payloads[out] = {t: joint_state_payloads(mcap, t) for t in topics}
    assert payloads["a"] == payloads["b"] == payloads["c"] == payloads["d"]
    assert payloads["e"][rc.TOPIC_MEASURED_STATES] != payloads["a"][rc.TOPIC_MEASURED_STATES]
    assert payloads["e"][rc.TOPIC_JOINT_STATES] != payloads["a"][rc.TOPIC_JOINT_STATES]
    # the recorded measurement is the sensor path of the recorded truth, and the law used it
    tapes = read_tapes(tmp_path / "d" / "pid.mcap",
                       [*topics[:-1], rc.TOPIC_REFERENCE])      # the JointState ones
    states, measured = tapes[rc.TOPIC_JOINT_STATES], tapes[rc.TOPIC_MEASURED_STATES]
    from scenarios.config import load_scenario, resolve
    r = resolve(load_scenario(tmp_path / "d.yaml"), output_dir=str(tmp_path / "d"))
    path = SensorPath(r.sensors)
    again = [path.measure(int(t), tuple(q), tuple(qd)) for t, q, qd in
             zip(states.t_ns, states.position, states.velocity)]
    assert np.array_equal(np.array([a[0] for a in again]), measured.position)
    assert np.array_equal(np.array([a[1] for a in again]), measured.velocity)
    assert not np.array_equal(measured.position, states.position)
    ref = tapes[rc.TOPIC_REFERENCE].position
    norm_e1 = read_tapes(tmp_path / "d" / "pid.mcap", [], diagnostics=(
        rc.TOPIC_CONTROLLER_DIAGNOSTICS,))[rc.TOPIC_CONTROLLER_DIAGNOSTICS].column("norm_e1")
    assert np.allclose(norm_e1, np.linalg.norm(measured.position - ref, axis=1), rtol=1e-12)
    assert not np.allclose(norm_e1, np.linalg.norm(states.position - ref, axis=1), rtol=1e-6)


@pytest.mark.parametrize("name", ["pid", "ppc", "ctc"])
def test_the_closed_loops_read_through_the_sensor_path_as_the_nodes_do(name):
    """The compiled loop (a built-in), the loop stepped in Python (the plug-in CTC) and the
    sample-by-sample path the nodes take (``on_sample``) give the same bits with sensor faults,
    and the sensor faults change the run."""
    from ppc_controller_node.laws import make_law
    from puma_sim_node import plant
    from scenarios.backends.inprocess import simulate
    args = (plant.PlantConfig(), (0.0,) * 3, (0.0,) * 3, 5000.0, 0.1)
    fast = simulate(make_law(name), *args, sensors=_MIXED)
    stepped = simulate(make_law(name), *args, sensors=_MIXED, on_sample=lambda *a: None)
    exact = simulate(make_law(name), *args)
    for f in ("q", "qd", "u", "u_a", "measured", "diag"):
        assert getattr(fast, f).tobytes() == getattr(stepped, f).tobytes(), f
    assert not np.array_equal(fast.u, exact.u)
    assert np.array_equal(exact.measured, np.hstack([exact.q, exact.qd]))
