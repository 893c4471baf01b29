"""Observers from outside the graph change nothing: subscribers with every QoS the ros2 CLI
asks for (``tests/observer.py``), joining, stalling, being killed and leaving while a paced
run goes on, on the graph backends; and a recording's timeline is the run's simulation time."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from graph_common import ros_common as rc
from test_e2e import joint_state_payloads

OBSERVER = [sys.executable, str(Path(__file__).with_name("observer.py"))]

#: Waves of observers, each started together once the one before has ended:
#: (topic, profile, mode, seconds). ``stall`` ones are SIGKILLed when their wave ends.
WAVES = [
    [(rc.TOPIC_CLOCK, "echo", "once", 0.3), (rc.TOPIC_CONTROLLER_DIAGNOSTICS, "echo", "read", 1.0),
     (rc.TOPIC_CLOCK, "keep_all", "slow", 1.5), (rc.TOPIC_JOINT_STATES, "keep_all", "stall", 3.0)],
    [(rc.TOPIC_CLOCK, "echo", "once", 0.3), (rc.TOPIC_JOINT_STATES, "sensor", "read", 0.5),
     (rc.TOPIC_REFERENCE, "keep_all", "stall", 1.0), (rc.TOPIC_CLOCK, "keep_all", "slow", 1.5),
     (rc.TOPIC_CONTROLLER_DIAGNOSTICS, "echo_volatile", "read", 0.5)],
    [(rc.TOPIC_CLOCK, "echo", "once", 0.3), (rc.TOPIC_JOINT_STATES, "echo", "once", 0.3),
     (rc.TOPIC_FAULT_STATE, "keep_all", "slow", 1.0)],
]


def _spawn(procs) -> list[list[tuple[tuple, object]]]:
    """Every observer of :data:`WAVES` started and imported, not yet on the graph."""
    waves = [[(spec, procs.start(OBSERVER + [spec[0], spec[1], spec[2], str(spec[3])],
                                 stdin=subprocess.PIPE)) for spec in wave] for wave in WAVES]
    for wave in waves:
        for spec, p in wave:
            assert json.loads(p.stdout.readline()) == {"ready": True}, spec
    return waves


def _observe(waves, run: threading.Thread, now=lambda: 0) -> list[tuple[tuple, dict | None]]:
    """Let the waves of :func:`_spawn` join the graph one after the other while ``run`` is
    alive; each observer's report, with ``joined_ns``: the run's simulation time, as ``now()``
    last heard it, when its wave began."""
    reports = []
    for wave in waves:
        if not run.is_alive():
            break
        joined_ns = now()
        for spec, p in wave:
            p.stdin.write("go\n")
            p.stdin.flush()
        for spec, p in wave:
            if spec[2] == "stall":                 # a reader that stalls and is killed
                p.stdout.readline()                # subscribed
                time.sleep(spec[3])
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
                reports.append((spec, None))
                continue
            out, err = p.communicate(timeout=120)
            assert p.returncode == 0, err
            reports.append((spec, json.loads(out.splitlines()[-1]) | {"joined_ns": joined_ns}))
    return reports


@pytest.mark.parametrize("backend", ["composed", "processes"])
def test_observers_with_every_cli_qos_leave_the_run_as_if_unobserved(procs, ros_env, tmp_path,
                                                                      backend):
    """During a paced run (``--rtf 1``), waves of outside subscribers: ``echo`` (once and
    reading), ``echo --qos-durability volatile``, ``hz``'s sensor-data profile, keep-all readers
    whose callback takes 10 ms, and keep-all readers that never read and are killed. The run
    completes with /joint_states bit for bit those of the unobserved in-process run, every
    per-sample topic complete; a transient-local ``echo --once`` that joins after an earlier
    one gets nothing older than the writer's history of :data:`HISTORY_DEPTH` samples behind
    the run's time when it joined (the history ends at the current sample, not where an earlier
    subscriber left it)."""
    from scenarios.backends.orchestrator import run_one
    from scenarios.config import find_scenario, load_scenario, resolve
    from scenarios.recording.mcap_io import PER_SAMPLE_TOPICS
    from graph_common.formats.mcap_reader import topic_counts
    r = resolve(load_scenario(find_scenario("fault")), controllers=["ppc"], duration_s=10.0,
                output_dir=str(tmp_path))
    base = run_one(r, "ppc", tmp_path / "inprocess", ros_env, "inprocess")
    waves = _spawn(procs)
    progress: list[float] = []
    outcome: list = []

    def run_it() -> None:
        try:
            outcome.append(run_one(r, "ppc", tmp_path / backend, ros_env, backend,
                                   lambda t, k, n: progress.append(t), rtf=1.0))
        except Exception as err:          # RunFailed: its message says why
            outcome.append(err)
    run = threading.Thread(target=run_it)
    run.start()
    try:
        deadline = time.monotonic() + 120
        while run.is_alive() and not progress and time.monotonic() < deadline:
            time.sleep(0.05)
        reports = _observe(waves, run, lambda: round(progress[-1] * 1e9))
    finally:
        run.join(timeout=300)
    assert outcome and getattr(outcome[0], "status", None) == "completed", outcome
    observed = [rep for spec, rep in reports if rep and rep["count"]]
    assert len(observed) >= 5, reports            # the observers overlapped the run
    assert joint_state_payloads(outcome[0].mcap) == joint_state_payloads(base.mcap)
    counts = topic_counts(outcome[0].mcap)
    assert all(counts[t] == r.samples for t in PER_SAMPLE_TOPICS), counts
    onces = [rep for spec, rep in reports
             if spec[:3] == (rc.TOPIC_CLOCK, "echo", "once") and rep and rep["count"]]
    behind = rc.HISTORY_DEPTH * r.period_ns
    for once in onces:                                     # never the history left behind
        assert once["first"] >= once["joined_ns"] - behind, (behind, onces)


@pytest.mark.parametrize("backend", ["composed", "processes", "inprocess"])
def test_a_recording_spans_exactly_the_runs_simulation_time(procs, ros_env, tmp_path, backend):
    """Every message of a recording is logged on the run's simulation clock: its statistics,
    rosbags' view of it and the sqlite3 bag rosbags-convert makes of it start at 0 and end at
    the last sample, though the nodes' parameter declarations and log lines carry wall-clock
    stamps of their own."""
    from rosbags.highlevel import AnyReader
    from mcap.reader import make_reader

    from scenarios.backends.orchestrator import run_one
    from scenarios.config import Scenario, resolve
    r = resolve(Scenario(name="span", duration_s=2.0, control_rate_hz=1000.0,
                         controllers=("pid",)), output_dir=str(tmp_path))
    out = run_one(r, "pid", tmp_path, ros_env, backend)
    last = (r.samples - 1) * 1_000_000
    with open(out.mcap, "rb") as f:
        reader = make_reader(f)
        stats = reader.get_summary().statistics
        events = [m.log_time for _, ch, m in reader.iter_messages(
            topics=[rc.TOPIC_PARAMETER_EVENTS, rc.TOPIC_ROSOUT])]
    assert stats.message_start_time == 0 and stats.message_end_time == last, stats
    assert all(0 <= t <= last for t in events), events
    # the lock-step topics a graph's process handed over in-process, as its recording says
    from graph_common.formats.mcap_reader import read_metadata
    delivery = read_metadata(out.mcap).get("delivery")
    assert (delivery or {}).get("in_process") == {
        "composed": sorted([rc.TOPIC_JOINT_STATES, rc.TOPIC_EFFORT_COMMAND,
                            rc.TOPIC_APPLIED_EFFORT]),
        "processes": [], "inprocess": None}[backend], delivery
    if backend != "inprocess":
        assert events, "the graph's nodes declare parameters: /parameter_events has messages"
    with AnyReader([Path(out.mcap)]) as bag:
        assert bag.start_time == 0 and bag.end_time == last + 1     # rosbags: end exclusive
    # and the sqlite3 bag rosbags-convert makes of it (ros2 bag play's kind of bag)
    import yaml
    subprocess.run([str(Path(sys.executable).with_name("rosbags-convert")), "--src", str(out.mcap),
                    "--dst", str(tmp_path / "converted"), "--dst-storage", "sqlite3"],
                   check=True, capture_output=True, timeout=300)
    info = yaml.safe_load((tmp_path / "converted" / "metadata.yaml").read_text())
    bag = info["rosbag2_bagfile_information"]
    assert bag["starting_time"]["nanoseconds_since_epoch"] == 0
    assert bag["duration"]["nanoseconds"] == last


@pytest.mark.parametrize("backend", ["composed", "processes"])
def test_tf_is_on_dds_as_robot_state_publisher_would_publish_it(rclpy_ctx, ros_env, tmp_path,
                                                                backend):
    """A tf listener's subscriptions (tf2_ros's QoS) during a run get /tf with the three moving
    transforms and /tf_static with the fixed ones, as real tf2_msgs messages; each /tf message
    is the recording's of the same stamp, byte for byte."""
    from mcap.reader import make_reader
    from rclpy.node import Node
    from rclpy.serialization import deserialize_message
    from tf2_msgs.msg import TFMessage

    from scenarios.backends.orchestrator import run_one
    from scenarios.config import Scenario, resolve
    r = resolve(Scenario(name="tf", duration_s=3.0, control_rate_hz=1000.0,
                         controllers=("pid",)), output_dir=str(tmp_path))
    got: dict[str, list[bytes]] = {rc.TOPIC_TF: [], rc.TOPIC_TF_STATIC: []}
    listener = Node("tf_listener")
    for topic, qos in ((rc.TOPIC_TF, rc.QOS_TF), (rc.TOPIC_TF_STATIC, rc.QOS_LATCHED)):
        listener.create_subscription(TFMessage, topic, got[topic].append, qos, raw=True)
    ex = rc.make_executor()
    ex.add_node(listener)
    outcome: list = []
    run = threading.Thread(target=lambda: outcome.append(
        run_one(r, "pid", tmp_path, ros_env, backend, rtf=1.0)))
    run.start()
    try:
        while run.is_alive():
            ex.spin_once(timeout_sec=0.05)
        deadline = time.monotonic() + 2
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
    finally:
        run.join(timeout=300)
        ex.remove_node(listener)
        listener.destroy_node()
    assert outcome and outcome[0].status == "completed", outcome
    static = [deserialize_message(m, TFMessage) for m in got[rc.TOPIC_TF_STATIC]]
    assert len(static) == 1
    assert {(t.header.frame_id, t.child_frame_id) for t in static[0].transforms} == {
        ("world", "base_link"), ("link3", "wrist")}
    moving = [deserialize_message(m, TFMessage) for m in got[rc.TOPIC_TF]]
    # a reader that joins late (discovery under load) misses the first ones, never one after
    # the first it got: 50 Hz of simulation time, one every 20 ms, to the run's end
    stamps = [m.transforms[0].header.stamp.sec * 10**9 + m.transforms[0].header.stamp.nanosec
              for m in moving]
    assert len(moving) >= 20, len(moving)
    assert all(b - a == 20_000_000 for a, b in zip(stamps, stamps[1:])), stamps
    assert stamps[-1] >= 2_980_000_000 - 20_000_000, stamps[-1]
    assert all([(t.header.frame_id, t.child_frame_id) for t in m.transforms] == [
        ("base_link", "link1"), ("link1", "link2"), ("link2", "link3")] for m in moving)
    with open(outcome[0].mcap, "rb") as f:
        recorded = {m.log_time: m.data for _, _, m in make_reader(f).iter_messages(
            topics=[rc.TOPIC_TF])}
        f.seek(0)
        recorded_static = [m.data for _, _, m in make_reader(f).iter_messages(
            topics=[rc.TOPIC_TF_STATIC])]
    for raw, msg in zip(got[rc.TOPIC_TF], moving):
        t_ns = msg.transforms[0].header.stamp.sec * 10**9 + msg.transforms[0].header.stamp.nanosec
        assert recorded[t_ns] == raw, t_ns
    assert recorded_static == got[rc.TOPIC_TF_STATIC]


@pytest.mark.parametrize("backend", ["composed", "processes"])
def test_rosout_carries_the_runs_own_info_lines(ros_env, tmp_path, backend):
    """Each node says on /rosout (and so in the recording) what it runs: the plant its samples,
    the controller its law and the bound it is judged against, the injector its faults."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from scenarios.backends.orchestrator import run_one
    from scenarios.config import find_scenario, load_scenario, resolve
    r = resolve(load_scenario(find_scenario("fault")), controllers=["pid"], duration_s=0.2,
                output_dir=str(tmp_path))
    out = run_one(r, "pid", tmp_path, ros_env, backend)
    with open(out.mcap, "rb") as f:
        lines = {(msg.name, msg.msg) for _, _, _, msg in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=[rc.TOPIC_ROSOUT]) if msg.level == 20}          # INFO
    assert ("puma_sim", "1000 samples at 5000 Hz (200000 ns), friction on, substeps 1, inertia "
            "uncertainty none") in lines, lines
    assert ("ppc_controller", "law pid, trajectory slow, answering /joint_states; judged "
            "against the bound |e1| < 0.1 rad from 5 s") in lines, lines
    assert ("fault_injector", "faults: joint_1: bias; joint_2: effectiveness; sensor path: "
            "none") in lines, lines
