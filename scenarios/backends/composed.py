"""Nodes of the graph and the recorder in one process and one executor, in the ROS graph.

    python -m scenarios.backends.composed --spec run.json [--host plant,controller,injector] \
        --ros-args --params-file puma_sim.yaml --params-file ppc_controller.yaml ...

Same node classes, same topics, same lock-step protocol as the process graph (the ros2 CLI sees
the same graph); one EventsExecutor runs them all. The lock-step messages between them are
handed over in-process (:mod:`scenarios.backends.delivery`), and go to DDS as well once a
subscriber outside the process is matched. The recorder taps what the hosted nodes
publish (the bytes handed to DDS, no DDS round trip back into this process) and subscribes to
the rest, and to the latched inertial parameters (transient local, so it gets them whenever it
subscribes). The plant sets the sim-time clocks of the nodes beside it from the /clock it
publishes, once per drain of the in-process messages (:meth:`.delivery.LocalDelivery.latest`;
:mod:`scenarios.backends._rclpy_internals`, the one module that uses rclpy internals, which
also gives the tapped publishers their direct path). ``--host plant`` is the plant process of
the ``processes`` backend. Reports its status like the recorder
(:mod:`scenarios.backends.status`), then :class:`Ended` naming the node whose ending
ended the run (the plant when it completes or diverges, else the node that failed,
at once), and exits with that node's exit code; SIGINT or SIGTERM end it between callbacks,
with the recording closed and marked incomplete (exit 130), as does
:data:`~graph_common.conventions.STOP_FAILED`, with the recording closed as ``failed``.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field

import rclpy
from rclpy.signals import SignalHandlerOptions

from fault_injector_node.node import FaultInjectorNode
from ppc_controller_node.node import ControllerNode
from ppc_controller_node.laws import stage_changes, stage_snapshot
from ppc_controller_node.plugin import LawError, PluginShell
from graph_common import compiling
from graph_common import ros_common as rc
from puma_sim_node.node import PumaSimNode
from graph_common.process import started
from scenarios.backends import delivery
from scenarios.backends._rclpy_internals import drive_sim_clocks, go_direct
from scenarios.backends.host import RunHost, RunSpec
from scenarios.recording.mcap_io import run_topics
from scenarios.recording.recorder import RecorderNode, open_recording

#: hostable node -> (class, the recorded topics it publishes, tapped when it is hosted here)
NODES = {
    "controller": (ControllerNode, {rc.TOPIC_EFFORT_COMMAND, rc.TOPIC_REFERENCE,
                                    rc.TOPIC_CONTROLLER_DIAGNOSTICS, rc.TOPIC_REFERENCE_MARKERS}),
    "injector": (FaultInjectorNode, {rc.TOPIC_APPLIED_EFFORT, rc.TOPIC_FAULT_STATE,
                                     rc.TOPIC_MEASURED_STATES}),
    "plant": (PumaSimNode, {rc.TOPIC_CLOCK, rc.TOPIC_JOINT_STATES, rc.TOPIC_ARM_MARKERS}),
}


def _hosted(recorder: RecorderNode, node) -> None:
    """A node of this process: its publications recorded as it publishes them, through the
    direct path of its publishers' handles."""
    recorder.tap(node)
    go_direct(rc.graph_publishers(node))


def _turn(g: "_Graph", ex, halt: rc.Halt, timeout_s: float) -> None:
    """One turn of the host: a slice of in-process messages (:mod:`.delivery`) and what the
    executor has ready, or, when none waits, a spin of at most ``timeout_s``."""
    if g.local.drain():
        halt.spin(ex, 0.0)
    else:
        halt.spin(ex, timeout_s)


def _spin_while(g: "_Graph", ex, cond, timeout_s: float, halt: rc.Halt) -> bool:
    deadline = time.monotonic() + timeout_s
    while cond() and time.monotonic() < deadline and not halt.signalled:
        _turn(g, ex, halt, 0.05)
    return not cond()


#: node name -> the topic on which it answers each sample (the watchdog names the late one)
ANSWERS = (("fault_injector", rc.TOPIC_MEASURED_STATES), ("ppc_controller", rc.TOPIC_EFFORT_COMMAND),
           ("fault_injector", rc.TOPIC_APPLIED_EFFORT))


def late_node(recorder: RecorderNode, sample: int) -> str:
    """Who has not answered ``sample``, from what the recorder has of each answer topic."""
    for name, topic in ANSWERS:
        if topic in recorder.recorded_topics() and recorder.count(topic) <= sample:
            return f"node {name} has not answered it on {topic}"
    return "every answer was recorded (the plant did not receive it)"


def _arguments(argv: list[str] | None):
    """The options, the hosted nodes and the ROS arguments of the command line."""
    argv = sys.argv[1:] if argv is None else argv
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    ap = argparse.ArgumentParser(prog="composed", description=(__doc__ or "").partition("\n")[0])
    ap.add_argument("--spec", required=True, help="the run's spec (RunSpec's JSON file)")
    ap.add_argument("--host", default="plant,controller,injector",
                    help="nodes of this process (comma-separated; default all three)")
    args = ap.parse_args(argv[:len(argv) - len(ros_args)])
    host = [h for h in args.host.split(",") if h]
    if not set(host) <= set(NODES) or "plant" not in host:
        ap.error(f"--host must name plant and any of {sorted(NODES)}, got {args.host!r}")
    return args, host, ros_args


@dataclass
class _Graph:
    """What a composed run holds: its nodes, the recorder, and its ending so far (the exit
    code and the recording's outcome; interrupted until it ends otherwise)."""

    nodes: list = field(default_factory=list)
    recorder: RecorderNode | None = None
    local: delivery.LocalDelivery = field(default_factory=lambda: delivery.LocalDelivery(
        lambda: None))
    code: int = 130
    outcome: rc.Outcome = rc.Outcome.INTERRUPTED

    def failed(self, code: int) -> bool:
        """The run failed with ``code`` (its ending already said); False, to return."""
        self.code, self.outcome = int(code), rc.Outcome.FAILED
        return False


def _make_nodes(g: _Graph, run: RunHost, host: list[str], sink, samples: int,
                measured: bool) -> bool:
    """The hosted nodes but the plant, and the recorder tapping them; False (the ending said)
    when one cannot be made."""
    tapped = set().union(*(NODES[h][1] for h in host))
    try:
        g.nodes += [NODES[h][0]() for h in host if h != "plant"]
        g.recorder = RecorderNode(sink, samples, set(run_topics(measured)) - tapped, measured,
                                  run.status)
        g.nodes.append(g.recorder)
        for n in g.nodes[:-1]:
            _hosted(g.recorder, n)
        law = next((n.law for n in g.nodes if isinstance(n, ControllerNode)), None)
        if isinstance(law, PluginShell):   # a hung law ends the process: the file first
            law.interrupt_is_the_laws = True    # SIGINT here raises none (halt.signal)
            law.on_hang += [lambda message: g.recorder.close(rc.Outcome.FAILED),
                            lambda message: run.ended("ppc_controller", rc.ExitCode.LAW_ERROR,
                                                      message)]
    except LawError as err:         # a plug-in law's constructor: its traceback to the log
        run.law_error(err)
        return g.failed(run.ended("ppc_controller", rc.ExitCode.LAW_ERROR, str(err)))
    except ValueError as err:
        return g.failed(run.ended("composed", rc.ExitCode.BAD_PARAMETER, f"bad parameter: {err}"))
    return True


def _start_plant(g: _Graph, run: RunHost, ex, halt: rc.Halt, sink) -> bool:
    """Once the recorder is matched with every node, the plant made and joined, the lock-step
    topics among the nodes of this process delivered in-process (:mod:`.delivery`; the
    recording's metadata ``delivery`` names them); False (the ending said, unless a signal
    came) when the run ended before."""
    if not _spin_while(g, ex, lambda: not (g.recorder.ready or g.recorder.ending.finished.done()),
                       60.0, halt):
        if not halt.signalled:
            g.failed(run.ended("recorder", rc.ExitCode.WATCHDOG, "not matched within 60 s"))
        return False
    if g.recorder.ending.finished.done():
        return g.failed(run.ended("recorder", g.recorder.ending.exit_code,
                                  g.recorder.ending.message))
    try:
        sim = PumaSimNode()
    except ValueError as err:
        return g.failed(run.ended("puma_sim", rc.ExitCode.BAD_PARAMETER, f"bad parameter: {err}"))
    sim.blame = lambda k: late_node(g.recorder, k)
    _hosted(g.recorder, sim)
    g.local = delivery.LocalDelivery(halt.wake)
    drive_sim_clocks(sim.clock_publisher, [n for n in g.nodes if n is not g.recorder],
                     through=g.local.latest)
    g.nodes.append(sim)
    connected = delivery.connect(g.local, g.nodes)
    sink.metadata("delivery", {"in_process": connected, "how": (
        "handed between the nodes of this process; on DDS from the first message at which a "
        "subscription outside it was matched (scenarios/backends/delivery.py)")})
    ex.add_node(sim)
    return True


def _until_the_end(g: _Graph, run: RunHost, ex, halt: rc.Halt) -> None:
    """Spin until a node ends the run (or a signal comes); then the ending of the node that
    ended it, the recording closed first unless it failed."""
    watched = [n for n in g.nodes if hasattr(n, "ending")]
    for n in watched:
        halt.watch(n.ending.finished)
    while not halt.signalled and not any(n.ending.finished.done() for n in watched):
        _turn(g, ex, halt, 0.2)
    if halt.signalled:
        return
    first = next(n for n in watched if n.ending.finished.done())
    g.code = int(first.ending.exit_code)
    g.outcome = rc.Outcome.of_exit(g.code)
    if g.code == rc.ExitCode.OK:
        halt.watch(g.recorder.finished)
        _spin_while(g, ex, lambda: not g.recorder.finished.done(), 30.0, halt)
    if g.outcome != rc.Outcome.FAILED:     # closed before it says so: a full disk is found here
        g.recorder.close(g.outcome)
    run.ended(first.get_name(), g.code, first.ending.message)


def _close(g: _Graph, sink, halt: rc.Halt) -> None:
    """The recording closed with the run's outcome (failed if the orchestrator said the run
    failed elsewhere), the live view and the nodes ended."""
    if halt.failed and g.outcome == rc.Outcome.INTERRUPTED:
        g.outcome = rc.Outcome.FAILED
    try:
        if g.recorder is not None:
            g.recorder.close(g.outcome)
        else:
            sink.finish()
    except OSError as err:          # a full disk: what is on it is recovered
        if not rc.disk_full(err):
            raise
    if sink.live is not None:
        sink.live.close()
    for n in g.nodes:
        n.destroy_node()
    rclpy.try_shutdown()


def _say_stage_changes(changed: list[str], sink) -> None:
    """A stage of the graph that a law's module replaced while it was imported: said in the
    recording (metadata ``stage_changes``) and in the log, since the run is no longer the
    graph's own."""
    if changed:
        sink.metadata("stage_changes", {"replaced": changed, "when": (
            "while the law's module was imported: this run's stages are not the graph's own")})
        print(f"composed: the law's module replaced {', '.join(changed)}: the recording "
              "says so (metadata stage_changes)", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    args, host, ros_args = _arguments(argv)
    spec = RunSpec.read(args.spec)
    run = RunHost(spec.output)
    compiling.prepare_cache()
    halt = rc.Halt()                # a stop signal: end between callbacks, never inside one
    run.on_stop(halt.signal, halt.fail)
    try:
        sink = open_recording(spec.output, spec.metadata, spec.measured,
                              "puma-ppc composed backend (rclpy, publisher taps, in-process delivery)")
    except OSError as err:
        return run.disk_full(err)
    sink.live = spec.live_server()
    rclpy.init(args=["composed", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    g = _Graph()
    run.law_hang_ends_the_run()
    stages = stage_snapshot()
    try:
        if _make_nodes(g, run, host, sink, spec.samples, spec.measured):
            _say_stage_changes(stage_changes(stages), sink)
            started()                   # made: the orchestrator's death is now SIGTERM
            ex = rc.make_executor()
            for n in g.nodes:
                ex.add_node(n)
            halt.watch(g.recorder.ending.finished)
            if _start_plant(g, run, ex, halt, sink):
                _until_the_end(g, run, ex, halt)
    except OSError as err:
        g.code, g.outcome = run.disk_full(err), rc.Outcome.FAILED
    finally:
        _close(g, sink, halt)
    return g.code


if __name__ == "__main__":
    sys.exit(main())
