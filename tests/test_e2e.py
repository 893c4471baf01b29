"""End to end: scenarios/run.py with real processes and DDS, read back, determinism, failures."""
from __future__ import annotations

import json
import os
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from graph_common import ros_common as rc
from scenarios.recording.mcap_io import PER_SAMPLE_TOPICS
from graph_common.formats.mcap_reader import read_metadata, read_tapes, topic_counts
from graph_common.formats.mcap_recover import recover
from graph_common.formats.cdr import decode_diagnostics, decode_joint_state

ROOT = Path(__file__).resolve().parents[1]
RUN = [sys.executable, str(ROOT / "scenarios/run.py")]

SHORT = """\
name: e2e
duration_s: {duration}
control_rate_hz: 2000
controllers: [pid, ppc]
faults:
  joint_2:
    effectiveness: {{start_s: 0.3, b: 0.15, a: 10.0}}
  joint_1:
    bias: {{start_s: 0.2, expression: "30*sin(q1*q2) + 4*cos(qd1*q2) + 15*cos(qd1*q2)"}}
inertia_uncertainty: {{time_s: 0.4, scale: 1.0, seed: 3}}
output_dir: {out}
"""


def write_scenario(tmp: Path, duration: float = 0.5, name: str = "short.yaml") -> Path:
    f = tmp / name
    f.write_text(SHORT.format(duration=duration, out=tmp / "out"))
    return f


def run_cli(procs, args: list[str], timeout: float = 300) -> subprocess.CompletedProcess:
    p = procs.start(RUN + args)
    out, err = p.communicate(timeout=timeout)
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def joint_state_payloads(path: Path, topic: str = rc.TOPIC_JOINT_STATES) -> list[tuple]:
    """Every JointState payload of ``topic`` as (stamp, names, bit patterns of all doubles)
    (of the diagnostics: stamp, (law, field and extra names), bit patterns of their values).

    Raw CDR bytes are not compared: the alignment padding before the float64 arrays is not
    initialised by every serializer, so it differs run to run while the data do not.
    """
    out = []
    with open(path, "rb") as f:
        for _, _, m in make_reader(f).iter_messages(topics=[topic]):
            if topic == rc.TOPIC_CONTROLLER_DIAGNOSTICS:      # ControllerDiagnostics
                t, law, values = decode_diagnostics(m.data)
                out.append((t, (law, *values), struct.pack(f"<{len(values)}d", *values.values())))
                continue
            t, names, pos, vel, eff = decode_joint_state(m.data)
            out.append((t, tuple(names), struct.pack(f"<{len(pos) + len(vel) + len(eff)}d",
                                                     *pos, *vel, *eff)))
    return out


def test_processes_run_end_to_end_and_reads_back(procs, tmp_path):
    res = run_cli(procs, [str(write_scenario(tmp_path)), "--backend", "processes"])
    assert res.returncode == 0, res.stdout + res.stderr
    assert "ROS_DOMAIN_ID=" in res.stdout and "ros2 topic list" in res.stdout
    # not a terminal: plain lines say which controller runs on which domain, and how far it is
    for label in ("PID", "PC"):
        assert re.search(rf"^{label}: started \(ROS_DOMAIN_ID=\d+\)$", res.stdout, re.M)
        assert re.search(rf"^{label}: t=0\.50/0\.5 s \(1000/1000 samples\)", res.stdout, re.M)
        assert re.search(rf"^{label}: completed in [\d.]+ s$", res.stdout, re.M)
    out = tmp_path / "out"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "e2e" and [r["controller"] for r in summary["runs"]] == ["pid", "ppc"]
    for r in summary["runs"]:
        assert set(r) >= {"controller", "rms_rad", "rms_after_settling_rad",
                          "max_error_norm_after_settling_rad", "ppb_satisfied",
                          "max_abs_effort_Nm", "diverged_at_s", "samples", "wall_s", "mcap"}
        assert r["samples"] == 1000 and r["diverged_at_s"] is None
    for fig in ("e2e_tracking.png", "e2e_errors.png", "e2e_norm.png", "e2e_control.png",
                "e2e_pc.png"):
        assert (out / fig).stat().st_size > 10_000
    mcap = out / "ppc.mcap"
    counts = topic_counts(mcap)
    for topic in PER_SAMPLE_TOPICS:
        assert counts[topic] == 1000, topic                  # nothing lost
    assert counts[rc.TOPIC_INERTIAL_PARAMETERS] == 1
    with open(mcap, "rb") as f:                              # read back with mcap-ros2-support
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=[rc.TOPIC_JOINT_STATES, rc.TOPIC_INERTIAL_PARAMETERS]))
    states = [d for _, c, m, d in decoded if c.topic == rc.TOPIC_JOINT_STATES]
    assert [rc.stamp_to_ns(s.header.stamp) for s in states] == [k * 500_000 for k in range(1000)]
    assert [m.log_time for _, c, m, _ in decoded if c.topic == rc.TOPIC_JOINT_STATES][-1] == 999 * 500_000
    params = json.loads(next(d.data for _, c, _, d in decoded
                             if c.topic == rc.TOPIC_INERTIAL_PARAMETERS))
    meta = read_metadata(mcap)
    assert params["uncertain"] == meta["scenario"]["inertia_uncertainty"]["drawn_constants"]
    assert meta["scenario"]["controller"] == "ppc" and meta["versions"]["ros-jazzy-rclpy"] == "7.1.6"
    assert meta["recording"]["complete"] is True


@pytest.mark.parametrize("backend", ["inprocess", "composed"])
def test_every_run_of_a_scenario_is_scored_against_its_bound(procs, tmp_path, backend):
    """``bound: {settling_time_s: 1.0, gamma1: 0.05}``: the PID's and the PC's summary entries
    and recordings name it, and the PID's after-Ts metrics start at t = 1 s (the same runs
    under the paper's bound have none: the runs end before 5 s)."""
    from scenarios.analysis.scoring import load_run
    f = tmp_path / "bound.yaml"
    f.write_text(SHORT.format(duration=1.5, out=tmp_path / "out")
                 + "bound: {settling_time_s: 1.0, gamma1: 0.05}\n")
    res = run_cli(procs, [str(f), "--backend", backend, "--no-plots"])
    assert res.returncode == 0, res.stdout + res.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    rows = {r["controller"]: r for r in summary["runs"]}
    bound = {"settling_time_s": 1.0, "gamma1": 0.05}
    assert set(rows) == {"pid", "ppc"}
    for c, r in rows.items():
        assert r["bound"] == bound, c
        assert read_metadata(tmp_path / "out" / f"{c}.mcap")["scenario"]["bound"] == bound
    run = load_run(tmp_path / "out" / "pid.mcap")
    e1 = run.q - run.x_d
    after = run.t >= 1.0
    expected = np.sqrt(np.mean(e1[after] ** 2, axis=0))
    np.testing.assert_allclose(rows["pid"]["rms_after_settling_rad"], expected, rtol=1e-12)
    assert rows["pid"]["max_error_norm_after_settling_rad"] == pytest.approx(
        float(np.linalg.norm(e1[after], axis=1).max()), rel=1e-12)
    assert rows["pid"]["ppb_satisfied"] is bool(np.linalg.norm(e1[after], axis=1).max() < 0.05)
    # under the paper's bound (Ts = 5 s) the same recording has no after-Ts metrics at all
    from scenarios.analysis.scoring import score_arrays
    paper = score_arrays(run.t, run.q, run.qd, run.x_d, run.u, 5.0, 0.1)
    assert paper["rms_after_settling_rad"] == [None] * 3 != rows["pid"]["rms_after_settling_rad"]


def test_same_joint_states_bit_for_bit_across_reruns_and_backends(procs, tmp_path):
    f = write_scenario(tmp_path, duration=0.4)
    payloads = {}
    # e: the classic SingleThreadedExecutor instead of the EventsExecutor (PUMA_PPC_EXECUTOR)
    for backend, out, executor in [("inprocess", "a", "events"), ("inprocess", "b", "events"),
                                   ("composed", "c", "events"), ("processes", "d", "events"),
                                   ("processes", "e", "single")]:
        p = procs.start(RUN + [str(f), "--backend", backend, "--out", str(tmp_path / out),
                               "--controllers", "ppc", "--no-plots"],
                        env={**procs.env, "PUMA_PPC_EXECUTOR": executor})
        stdout, stderr = p.communicate(timeout=300)
        assert p.returncode == 0, stdout + stderr
        payloads[out] = joint_state_payloads(tmp_path / out / "ppc.mcap")
        assert topic_counts(tmp_path / out / "ppc.mcap")[rc.TOPIC_INERTIAL_PARAMETERS] == 1
    assert len(payloads["a"]) == 800
    assert payloads["a"] == payloads["b"] == payloads["c"] == payloads["d"] == payloads["e"]
    # the in-process backend encodes every other per-sample topic in bulk: the same messages
    for topic in (rc.TOPIC_EFFORT_COMMAND, rc.TOPIC_REFERENCE, rc.TOPIC_CONTROLLER_DIAGNOSTICS,
                  rc.TOPIC_APPLIED_EFFORT, rc.TOPIC_FAULT_STATE):
        a, c = (joint_state_payloads(tmp_path / o / "ppc.mcap", topic) for o in ("a", "c"))
        assert len(a) == 800 and a == c, topic
    clocks = []
    for o in ("a", "c"):
        with open(tmp_path / o / "ppc.mcap", "rb") as f:
            clocks.append([m.data for _, _, m in make_reader(f).iter_messages(
                topics=[rc.TOPIC_CLOCK])])
    assert len(clocks[0]) == 800 and clocks[0] == clocks[1]
    # what the recording derives (/tf, /tf_static) and the markers: the same on every backend
    for topic, n in ((rc.TOPIC_TF, 20), (rc.TOPIC_TF_STATIC, 1), (rc.TOPIC_ARM_MARKERS, 20)):
        got = []
        for o in ("a", "c", "d"):
            with open(tmp_path / o / "ppc.mcap", "rb") as f:
                got.append([(m.log_time, m.data) for _, _, m in make_reader(f).iter_messages(
                    topics=[topic])])
        assert len(got[0]) == n and got[0] == got[1] == got[2], topic


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = [int(x) for x in (task / "children").read_text().split()]
            except (FileNotFoundError, ProcessLookupError):
                kids = []
            out += kids
            todo += kids
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except FileNotFoundError:
        return ""


def test_the_unknown_direction_pc_through_a_reversal_is_the_same_on_the_graph_and_in_process(
        procs, tmp_path):
    """The unknown-direction gains (xi(0) = 0, xi^2 cos xi, sampled gain limit) with
    every actuator reversed at 0.3 s: the process graph (the injector node's reversal
    parameters, the controller's new gains) gives the in-process loop's /joint_states bit for
    bit, and the PC recovers (no divergence, the reversal shows as Gamma1 = -1)."""
    f = tmp_path / "rev.yaml"
    f.write_text("name: rev\nduration_s: 0.6\ncontrol_rate_hz: 5000\ncontrollers: [ppc_limited]\n"
                 "gains: {ppc_limited: {xi0: 0.0, nussbaum: xi2_cos, sampled_gain_limit: 0.3}}"
                 "\n"
                 "faults:\n" + "".join(f"  joint_{j}: {{reversal: {{start_s: 0.3}}}}\n"
                                         for j in (1, 2, 3)))
    payloads = {}
    for backend in ("processes", "inprocess"):
        p = run_cli(procs, [str(f), "--backend", backend, "--out", str(tmp_path / backend),
                            "--no-plots"])
        assert p.returncode == 0, p.stdout + p.stderr
        payloads[backend] = joint_state_payloads(tmp_path / backend / "ppc_limited.mcap")
        state = read_tapes(tmp_path / backend / "ppc_limited.mcap",
                           [rc.TOPIC_FAULT_STATE])[rc.TOPIC_FAULT_STATE]
        g1 = state.position[:, :3] if state.position.size else None
        assert g1 is not None and np.all(g1[state.t_ns < 300_000_000] == 1.0)
        assert np.all(g1[state.t_ns >= 300_000_000] == -1.0)
    assert len(payloads["inprocess"]) == 3000
    assert payloads["processes"] == payloads["inprocess"]


def test_killing_a_node_mid_run_fails_fast_names_it_and_leaves_a_readable_mcap(procs, tmp_path):
    f = write_scenario(tmp_path, duration=60.0)
    p = procs.start(RUN + [str(f), "--backend", "processes", "--controllers", "ppc"])
    mcap = tmp_path / "out" / "ppc.mcap"
    deadline = time.monotonic() + 300       # a hang detector, like the suite's others
    victim = None
    while time.monotonic() < deadline and victim is None:   # wait until the run is under way
        time.sleep(0.2)
        log = tmp_path / "out" / "logs" / "ppc"
        kids = _descendants(p.pid)
        sims = [k for k in kids if "--host plant" in _cmdline(k)]      # plant + recorder
        ctrl = [k for k in kids if "ppc_controller_node.node" in _cmdline(k)]
        # under way: a chunk holding recorded samples is on disk (a first chunk may hold only
        # the graph's start-up messages when the nodes start slowly on a loaded machine)
        if sims and ctrl and log.exists() and _recorded_samples(mcap, tmp_path) > 0:
            time.sleep(1.0)
            victim = ctrl[0]
    assert victim is not None, "the run never started"
    family = _descendants(p.pid)
    os.kill(victim, signal.SIGKILL)
    out, err = p.communicate(timeout=300)   # a hang detector, not a time limit
    assert p.returncode == 1
    assert "ppc_controller was killed by SIGKILL" in out, out + err
    assert not _alive(family), f"orphans: {[(k, _cmdline(k)) for k in _alive(family)]}"
    counts = topic_counts(mcap)                              # closed properly, readable
    n = counts[rc.TOPIC_JOINT_STATES]
    assert 0 < n < 120_000
    # the plant's process was stopped because the run failed: its recording says so
    assert read_metadata(mcap)["recording"]["status"] == "failed"
    # What the protocol guarantees: the plant published sample k only after the applied effort
    # of k - 1 came back, so the controller had published commands 0 .. n - 2; the recorder
    # holds an in-order prefix of them (reliable delivery from one writer is in order, but a
    # killed writer cannot resend what the recorder had not yet acknowledged).
    states = [t for t, _, _ in joint_state_payloads(mcap)]
    commands = [t for t, _, _ in joint_state_payloads(mcap, rc.TOPIC_EFFORT_COMMAND)]
    assert states == [k * 500_000 for k in range(n)]
    assert commands == states[:len(commands)] and 0 < len(commands) <= n
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["runs"][0]["status"] == "failed"
    assert "ppc_controller" in summary["runs"][0]["message"]
    assert summary["runs"][0]["samples"] == n              # scored up to the failure


def _recorded_samples(mcap: Path, tmp_path: Path) -> int:
    """The /joint_states samples in the complete chunks of a recording being written."""
    if not mcap.exists():
        return 0
    try:                            # reads the file as it is, writes the copy elsewhere
        return recover(mcap, tmp_path / "so-far.mcap").counts.get(rc.TOPIC_JOINT_STATES, 0)
    except ValueError:              # not even a header and a schema yet
        return 0


def _alive(pids: list[int]) -> list[int]:
    """Those of ``pids`` still running (not zombies), once they had a moment to be reaped."""
    out = []
    for k in pids:
        try:
            if "zombie" not in Path(f"/proc/{k}/status").read_text().lower():
                out.append(k)
        except FileNotFoundError:
            pass
    return out


def test_parallel_jobs_give_the_same_results_as_a_sequential_run(procs, tmp_path):
    f = write_scenario(tmp_path, duration=0.3)
    runs = {}
    for jobs, backend in [(1, "inprocess"), (2, "inprocess"), (2, "composed")]:
        out = tmp_path / f"j{jobs}{backend}"
        res = run_cli(procs, [str(f), "--backend", backend, "--jobs", str(jobs), "--out", str(out),
                              "--no-plots"])
        assert res.returncode == 0, res.stdout + res.stderr
        assert f"{jobs} at a time" in res.stdout
        summary = json.loads((out / "summary.json").read_text())
        runs[(jobs, backend)] = (
            [(r["controller"], r["rms_rad"], r["max_abs_effort_Nm"]) for r in summary["runs"]],
            {c: joint_state_payloads(out / f"{c}.mcap") for c in ("pid", "ppc")})
    assert runs[(1, "inprocess")] == runs[(2, "inprocess")] == runs[(2, "composed")]


@pytest.mark.parametrize("backend, presses", [("processes", 1), ("composed", 1), ("composed", 2)])
def test_ctrl_c_stops_every_node_cleanly(procs, tmp_path, backend, presses):
    """Ctrl-C (SIGINT to the orchestrator), also pressed twice a few milliseconds apart: every
    node stops, no traceback, the recording is closed and the summary says interrupted."""
    # PID without faults: nothing ends this run by itself (at 2 kHz the PC diverges, after
    # ~11 s under SHORT's faults and ~31 s without), so the signal always finds it running
    f = tmp_path / "steady.yaml"
    f.write_text(f"name: e2e\nduration_s: 600\ncontrol_rate_hz: 2000\ncontrollers: [pid]\n"
                 f"output_dir: {tmp_path / 'out'}\n")
    p = procs.start(RUN + [str(f), "--backend", backend])
    mcap = tmp_path / "out" / "pid.mcap"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and not (mcap.exists() and mcap.stat().st_size > 50_000):
        time.sleep(0.2)
    assert mcap.exists() and mcap.stat().st_size > 50_000, "the run never got under way"
    family = _descendants(p.pid)
    assert family, "no node was started"
    for _ in range(presses):
        os.kill(p.pid, signal.SIGINT)              # what Ctrl-C sends to the orchestrator
        time.sleep(0.005)
    out, err = p.communicate(timeout=300)   # a hang detector, not a time limit
    assert p.returncode == 130 and "interrupted" in out, out + err
    assert "Traceback" not in err, err
    assert not _alive(family), f"orphans: {[(k, _cmdline(k)) for k in _alive(family)]}"
    assert topic_counts(mcap)[rc.TOPIC_JOINT_STATES] > 0        # closed properly, readable
    assert read_metadata(mcap)["recording"]["complete"] is False
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["runs"][0]["samples"] > 0
