"""The closed loop stepped directly in one process: same cores and order as the node graph.

Per sample k: the plant state at t_k = k h goes to the law, its command through the fault
injector, and the applied effort is held over [t_k, t_{k+1}] by the RK4 plant. Used by the tests
(closed loop without ROS) and by the ``inprocess`` path of the orchestrator.
"""
from __future__ import annotations

import argparse
import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fault_injector_node.faults import (FAULT_STATE_NAMES, FaultConfig, FaultInjector,
                                        bias_failure)
from fault_injector_node.sensors import SensorConfig, SensorPath
from ppc_controller_node.base import EXTRA_COLUMNS, SCALAR_COLUMNS, ControlLaw, Diagnostics
from ppc_controller_node.laws import make_law
from ppc_controller_node.plugin import LawError, PluginShell
from graph_common import compiling
from puma_sim_node import plant, visualization
from graph_common import conventions as rc
from graph_common.conventions import ExitCode, Outcome
from graph_common.formats import cdr
from puma_sim_node.messages import parameters_message, sample_messages
from graph_common.process import exit_now, started
from scenarios.backends._loop import (COMPLETED, DIVERGED, FAULT_FAILED, LAW_FAILED, block_arrays,
                                     block_signal, run_loop)
from scenarios.backends.host import RunHost, RunSpec
from scenarios.backends.orchestrator import run_metadata
from scenarios.backends.status import Progress
from scenarios.analysis.scoring import RunScore
from scenarios.config import Resolved
from scenarios.recording.mcap_io import McapSink, recorded_topics

Vec3 = tuple[float, float, float]
SampleHook = Callable[[int, int, plant.PlantState, Vec3, Diagnostics, Vec3, tuple], None]


@dataclass
class LoopResult:
    """Per-sample arrays (N samples): t [s], q, qd [rad, rad/s] (true), u, u_a [N m], diag
    scalars, measured (N, 6): the q | qd the law got."""
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    u_a: np.ndarray
    diag: np.ndarray          # (N, len(Diagnostics.SCALARS))
    e1: np.ndarray
    diverged_at_s: float | None
    final_state: plant.PlantState
    measured: np.ndarray

    def scalar(self, name: str) -> np.ndarray:
        """The (N,) column of diagnostics scalar ``name`` (one of ``Diagnostics.SCALARS``)."""
        return self.diag[:, Diagnostics.SCALARS.index(name)]


def simulate(law: ControlLaw, plant_config: plant.PlantConfig, q0: Vec3, qd0: Vec3,
             rate_hz: float, duration_s: float, faults: FaultConfig = FaultConfig(),
             max_speed_rad_s: float = 1000.0, on_sample: SampleHook | None = None,
             sensors: SensorConfig = SensorConfig(), keep_every: int = 1) -> LoopResult:
    """Run the lock-step loop for round(duration_s * rate_hz) samples (see the module docstring);
    the law reads the state through the sensor path of ``sensors``. The result holds samples
    0, ``keep_every``, 2 ``keep_every``, ... (every sample runs; a fast rate's run is kept on
    a slower rate's grid, in bounded memory).

    ``on_sample(k, t_ns, state, u, diag, u_a, (gamma1, gamma2))`` is called for every sample,
    ``state`` the plant's at the sample, ``diag`` named (:class:`Diagnostics`); with it (or a
    plug-in law) the one closed loop is stepped in Python with the law's ``update_raw`` as the
    controller node calls it (:func:`~scenarios.backends._loop.run_loop`), otherwise it is
    compiled: the two agree bit for bit (tested).
    Stops early, with ``diverged_at_s`` set, when the state stops being finite or a speed
    exceeds ``max_speed_rad_s`` (``plant.healthy``).
    """
    h_ns = round(1e9 / rate_hz)
    n = int(round(duration_s * 1e9 / h_ns))
    injector = FaultInjector(faults)
    path = SensorPath(sensors)
    law.reset()
    if not (isinstance(keep_every, int) and keep_every >= 1):
        raise ValueError(f"keep_every must be a whole number >= 1, got {keep_every!r}")
    hook = None if on_sample is None else _named_hook(on_sample, law.EXTRA, h_ns)
    return _blocks(law, injector, path, plant_config, q0, qd0, h_ns, n, max_speed_rad_s,
                   keep_every, hook)


def _named_hook(on_sample: SampleHook, extra: tuple[str, ...], h_ns: int):
    """The loop's hook (:data:`~scenarios.backends._loop.LoopHook`) that calls ``on_sample``
    with the plant state at the sample (its clock accumulated as the plant's, t += h) and the
    diagnostics named."""
    h = h_ns * 1e-9
    clock = [0.0]

    def hook(k, q, qd, u, ua, g1, g2, d):
        on_sample(k, k * h_ns, plant.PlantState(clock[0], q, qd), u,
                  Diagnostics.from_kernel(d, extra), ua, (g1, g2))
        clock[0] += h
    return hook


#: Samples per block of the compiled loop when a run keeps every k-th sample only.
_BLOCK = 100_000


def _blocks(law, injector, path, plant_config, q0, qd0, h_ns, n, max_speed,
            keep_every: int = 1, hook=None) -> LoopResult:
    """:func:`simulate` by the closed loop (:func:`~scenarios.backends._loop.run_loop`), in one
    block, or in blocks of about :data:`_BLOCK` samples when only every ``keep_every``-th is
    kept."""
    block = n if keep_every == 1 else max(keep_every, _BLOCK // keep_every * keep_every)
    parts: list[dict] = []
    q, qd, t_plant, done = q0, qd0, 0.0, 0
    while True:
        b = run_loop(law, injector, plant_config, q, qd, t_plant, done, min(block, n - done),
                     h_ns, max_speed, path, hook=hook)
        # blocks start on multiples of keep_every, so [::keep_every] is the global grid
        parts.append({k: v[::keep_every] for k, v in b.arrays.items()})
        done += b.done
        q, qd, t_plant = b.q, b.qd, b.t_plant
        if b.status != COMPLETED or done >= n:
            break
    if b.status == FAULT_FAILED:
        raise ValueError(bias_failure(injector.config, b.failed_joint, done * h_ns * 1e-9, b.q,
                                      b.qd, b.u_last))
    if b.status == LAW_FAILED:
        raise b.law_error
    a = parts[0] if len(parts) == 1 else {k: np.concatenate([p[k] for p in parts])
                                          for k in parts[0]}
    t = np.arange(0, done, keep_every)[:len(a["q"])] * h_ns * 1e-9
    return LoopResult(t=t, q=a["q"], qd=a["qd"], u=a["u"], u_a=a["u_a"],
                      e1=block_signal(a, "diag", "e1"),
                      diag=a["diag"][:, list(SCALAR_COLUMNS)], measured=a["measured"],
                      diverged_at_s=done * (h_ns * 1e-9) if b.status == DIVERGED else None,
                      final_state=plant.PlantState(b.t_plant, b.q, b.qd))


class _Recording:
    """The MCAP of one in-process run of ``controller`` in ``r`` while it is written: opened
    with the run's metadata and latched messages, then whole blocks of samples
    (:meth:`write_samples`) as the node graph publishes them, closed once with the run's
    outcome (:meth:`close`)."""

    def __init__(self, r: Resolved, controller: str, mcap: Path, extra: tuple, live,
                 t0: float, score: bool = False) -> None:
        self.t0 = t0                   # the run's start (wall seconds count from it)
        self.controller, self.extra, self.h_ns = controller, extra, r.period_ns
        self.bound = np.array([r.bound.gamma1, r.bound.settling_time_s], dtype=np.float64)
        self.measured = not r.sensors.is_pass_through()
        self.sink = McapSink(mcap, recorded_topics(self.measured),
                             library="puma-ppc in-process backend")
        self.sink.live = live
        self._closing = threading.Lock()
        #: the metadata as it is read back (JSON), for the run scored as it is recorded
        self.meta: dict = {}
        for name, doc in run_metadata(r, controller).items():
            self._metadata(name, doc)
        self.score = (RunScore(Resolved.from_record(self.meta["scenario"], "scenario"),
                               [*cdr.DIAGNOSTICS_FIELDS, *extra]) if score else None)
        self.sink.write(rc.TOPIC_INERTIAL_PARAMETERS, parameters_message(r.plant), 0)
        self.sink.write(rc.TOPIC_ROBOT_DESCRIPTION, cdr.encode_string(visualization.urdf()), 0)
        self.sink.write(rc.TOPIC_TF_STATIC, visualization.tf_static(), 0)
        self.topics = [rc.TOPIC_CLOCK, rc.TOPIC_JOINT_STATES,
                       *[rc.TOPIC_MEASURED_STATES] * self.measured, rc.TOPIC_EFFORT_COMMAND,
                       rc.TOPIC_REFERENCE, rc.TOPIC_CONTROLLER_DIAGNOSTICS,
                       rc.TOPIC_APPLIED_EFFORT, rc.TOPIC_FAULT_STATE]
        #: what the blocks written so far leave for the next: the held u_a, the last marker's
        #: time (so that sample 0 carries markers), and the block being run (its first
        #: sample, its arrays)
        self.held = {"effort": np.zeros((1, 3)), "t_marker": -visualization.MARKER_PERIOD_NS,
                     "first": 0, "arrays": None}

    def _metadata(self, name: str, doc: dict) -> None:
        """A metadata record written, and kept as a reader gets it back (:attr:`meta`)."""
        self.sink.metadata(name, doc)
        self.meta[name] = json.loads(json.dumps(doc, sort_keys=True))

    def close(self, status) -> float:
        """Close the recording as ended with ``status`` (once); the wall seconds so far."""
        wall = time.monotonic() - self.t0
        with self._closing:
            if not self.sink.closed:
                closing = {"parameter_changes": {"changes": []},      # no ROS parameters
                           "recording": {"complete": status == Outcome.COMPLETED,
                                         "status": status, "counts": self.sink.recorded_counts(),
                                         "wall_s": round(wall, 3)}}
                for name, doc in closing.items():
                    self._metadata(name, doc)
                self.sink.finish()
        return wall

    def write_samples(self, first: int, done: int, a: dict) -> None:
        """Samples first .. first + done - 1 of the run, rows 0 .. done - 1 of ``a``."""
        if done == 0:
            return
        held = self.held
        a = {k: v[:done] for k, v in a.items()}
        t_ns = (first + np.arange(done, dtype=np.int64)) * self.h_ns
        effort = np.concatenate([held["effort"], a["u_a"]])[:done]   # the held u_a
        names = rc.JOINT_NAMES
        jsf = cdr.joint_state_fields
        fields = np.column_stack([a["diag"][:, list(SCALAR_COLUMNS)],
                                  np.broadcast_to(self.bound, (done, 2))])
        extras = a["diag"][:, EXTRA_COLUMNS][:, :len(self.extra)]
        self.sink.write_fields(self.topics, [
            (cdr.encode_clock(0), []),
            jsf(names, a["q"], a["qd"], effort),
            *[jsf(names, block_signal(a, "measured", "q"),
                  block_signal(a, "measured", "qd"))] * self.measured,
            jsf(names, effort=a["u"]),
            jsf(names, block_signal(a, "ref", "x_d"), block_signal(a, "ref", "xd_d"),
                block_signal(a, "ref", "xdd_d")),
            cdr.diagnostics_fields(self.controller, self.extra, fields, extras),
            jsf(names, effort=a["u_a"]),
            jsf(FAULT_STATE_NAMES, a["g"])], t_ns)
        if self.score is not None:      # the samples as they are read back, aligned
            self.score.add(t_ns, a["q"].copy(), a["qd"].copy(),
                           block_signal(a, "ref", "x_d").copy(), a["u"].copy(),
                           a["u_a"].copy(), np.column_stack([fields, extras]))
        # as the plant and the controller publish them: every 20 ms of simulation time
        marked = visualization.marker_samples(np.concatenate([[held["t_marker"]], t_ns]))[1:] - 1
        if len(marked):
            self.sink.write_block(
                [rc.TOPIC_ARM_MARKERS, rc.TOPIC_REFERENCE_MARKERS, rc.TOPIC_TF], [
                    visualization.arm_markers_block(t_ns[marked], a["q"][marked]),
                    visualization.reference_markers_block(t_ns[marked],
                                                          block_signal(a, "ref", "x_d")[marked]),
                    visualization.tf_block(t_ns[marked], a["q"][marked])], t_ns[marked])
        held["t_marker"] = int(t_ns[-1])
        held["effort"] = a["u_a"][-1:]

    def write_diverged(self, t_end: int, state: plant.PlantState) -> None:
        """The diverged state at ``t_end`` [ns], as the plant node publishes it."""
        clock, joints = sample_messages(t_end, state, tuple(self.held["effort"][0]))
        self.sink.write(rc.TOPIC_CLOCK, clock, t_end)
        self.sink.write(rc.TOPIC_JOINT_STATES, joints, t_end)
        if self.score is not None:      # a state without an answer: the rest not there
            nan = np.full((1, 3), np.nan)
            self.score.add(np.array([t_end], dtype=np.int64), np.array([state.q], dtype=float),
                           np.array([state.qd], dtype=float), nan, nan, nan,
                           np.full((1, len(self.score.diag_names)), np.nan))

    def on_hang(self, law) -> None:
        """A plug-in law that hangs: the running block's samples before the hung one, then
        the file closed as failed."""
        k = round(law.calling_t_s * 1e9 / self.h_ns)
        if self.held["arrays"] is not None:
            self.write_samples(self.held["first"], k - self.held["first"], self.held["arrays"])
        self.close(Outcome.FAILED)


def _run_blocks(rec: _Recording, r: Resolved, law, injector, path, block_samples: int, progress,
                stop, stop_status, rtf: float):
    """The run's samples, block after block of the compiled closed loop, each written as it
    is done; (the run's outcome, a fault model's failure or None, a plug-in law's LawError or
    None). See :func:`record` for ``stop``, ``stop_status``, ``progress`` and ``rtf``."""
    h_ns, n = r.period_ns, r.samples
    q, qd = r.initial.q, r.initial.qd
    t_plant = 0.0
    status, error, law_error = Outcome.INTERRUPTED, None, None
    for first in range(0, n, block_samples):
        if stop is not None and stop.is_set():
            status = Outcome.INTERRUPTED if stop_status is None else stop_status()
            break
        rec.held["first"] = first
        rec.held["arrays"] = block_arrays(min(block_samples, n - first))
        b = run_loop(law, injector, r.plant, q, qd, t_plant, first,
                     min(block_samples, n - first), h_ns, r.max_speed_rad_s, path,
                     arrays=rec.held["arrays"])
        if rtf > 0.0:                   # the block is shown when its last sample is due
            wait = rec.t0 + (first + b.done) * h_ns * 1e-9 / rtf - time.monotonic()
            if wait > 0.0:
                time.sleep(wait)
        rec.held["arrays"] = None
        rec.write_samples(first, b.done, b.arrays)
        q, qd, t_plant = b.q, b.qd, b.t_plant
        if progress is not None:
            progress((first + b.done) * h_ns * 1e-9, first + b.done, n)
        if b.status == FAULT_FAILED:
            status = Outcome.FAILED
            error = bias_failure(injector.config, b.failed_joint,
                                 (first + b.done) * h_ns * 1e-9, b.q, b.qd, b.u_last)
            break
        if b.status == LAW_FAILED:          # the samples before it are recorded
            status, law_error = Outcome.FAILED, b.law_error
            break
        if b.status == DIVERGED:            # as the plant node: publish the diverged state
            status = Outcome.DIVERGED
            rec.write_diverged((first + b.done) * h_ns, plant.PlantState(t_plant, q, qd))
            break
    else:
        status = Outcome.COMPLETED
    return status, error, law_error


def record(r: Resolved, controller: str, mcap: Path, progress=None,
           block_samples: int = 20_000, stop=None, live=None, rtf: float = 0.0,
           on_hang=None, stop_status=None, scored: list | None = None) -> tuple[str, float]:
    """Run ``controller`` in resolved scenario ``r`` in-process and write the same MCAP as the
    node graph: the compiled closed loop (:mod:`scenarios.backends._loop`) in blocks of
    ``block_samples``, each block's messages encoded at once (:func:`cdr.encode_joint_states`,
    byte-identical to the nodes' encoders) and written as whole chunks; sim-time stamps.

    ``live`` (a :class:`scenarios.recording.live.LiveServer`) gets every message too; ``rtf``
    > 0 paces the run to that real-time factor. Either makes the blocks 20 ms of simulation
    time; neither changes a sample.

    Returns (the run's :class:`~graph_common.conventions.Outcome`: completed, diverged or
    interrupted; wall seconds); interrupted when the event ``stop`` is set (checked between
    blocks; ``stop_status()``, if given, is then the outcome instead, e.g. failed when the run
    failed elsewhere) or an exception ends the run. A failed bias
    expression raises ValueError after the samples before it are recorded and the file is
    closed; a plug-in law's failure raises its LawError after the file is closed as
    ``failed``. A plug-in law that hangs ends the process (:class:`PluginShell`): the samples
    before the hung one are written and the file is closed as ``failed`` first, then
    ``on_hang`` (if given) is called with the message. The
    file's ``recording`` metadata says whether it is complete and counts what is in it.
    ``scored``: the run scored as it is recorded is appended to it once the file is closed
    (:class:`~scenarios.analysis.scoring.Run`, what ``load_run`` of the file gives, to the
    bit), unless no sample was recorded.
    """

    t0 = time.monotonic()
    law = make_law(controller, r.gains[controller], r.trajectory)
    injector = FaultInjector(r.faults)
    path = SensorPath(r.sensors)
    rec = _Recording(r, controller, mcap, tuple(law.EXTRA), live, t0,   # extras by name
                     score=scored is not None)
    if live is not None or rtf > 0.0:
        block_samples = max(1, min(block_samples, visualization.MARKER_PERIOD_NS // r.period_ns))
    if isinstance(law, PluginShell):       # a hung law ends the process: the file first
        law.hang_after_s = min(law.hang_after_s, r.watchdog_timeout_s / 2)   # as the watchdog
        law.interrupt_is_the_laws = stop is not None    # main's SIGINT handler raises none
        law.on_hang[:0] = [lambda message: rec.on_hang(law)] + ([on_hang] if on_hang else [])
    status = Outcome.INTERRUPTED
    try:
        status, error, law_error = _run_blocks(rec, r, law, injector, path, block_samples,
                                               progress, stop, stop_status, rtf)
    finally:
        wall = rec.close(status)
        if rec.score is not None and rec.score.samples:
            scored.append(rec.score.run(rec.meta))
    if law_error is not None:
        raise law_error
    if error is not None:
        raise ValueError(f"fault model failed: {error}")
    return status, wall


def main(argv: list[str] | None = None) -> int:
    """``python -m scenarios.backends.inprocess --spec run.json``

    Runs the run of the spec (:class:`~scenarios.backends.host.RunSpec`, as the orchestrator
    writes it), reporting :class:`Progress` and, at its end, :class:`Ended`
    (:mod:`scenarios.backends.status`); exit code 0 when it completed, 4 if the plant
    diverged, 5 if the fault model failed (``Ended`` names ``fault_injector``), 6 if a plug-in
    law failed or hung (``Ended`` names ``ppc_controller``; the law's traceback or stack on
    stderr), 7 if the recording's disk filled up (``Ended`` names ``recorder``), 130 on SIGINT
    or SIGTERM (the recording is closed first, marked incomplete), or on
    :data:`~graph_common.conventions.STOP_FAILED` (closed the same way, as ``failed``).
    """
    ap = argparse.ArgumentParser(prog="inprocess",
                                 description=(main.__doc__ or "").partition("\n")[0])
    ap.add_argument("--spec", required=True, help="the run's spec (RunSpec's JSON file)")
    spec = RunSpec.read(ap.parse_args(argv).spec)
    run = RunHost(spec.output)
    compiling.prepare_cache()
    r = Resolved.from_record(spec.metadata["scenario"], f"{spec.output}: scenario")
    stop, failed = threading.Event(), threading.Event()   # failed: the run failed elsewhere
    run.on_stop(stop.set, lambda: (failed.set(), stop.set()))   # no exception inside a write
    last = [0.0]

    def progress(t_s: float, k: int, n: int) -> None:
        if not last[0]:                 # the loop runs: the orchestrator's death is SIGTERM
            started()
        if time.monotonic() - last[0] > 0.2:
            last[0] = time.monotonic()
            run.status.send(Progress(round(t_s * 1e9), k))

    live = spec.live_server()
    run.law_hang_ends_the_run()
    try:
        status, _ = record(r, spec.controller, Path(spec.output), progress, stop=stop,
                           live=live, rtf=spec.rtf,
                           stop_status=lambda: (Outcome.FAILED if failed.is_set()
                                                else Outcome.INTERRUPTED),
                           on_hang=lambda message: run.ended("ppc_controller",
                                                             ExitCode.LAW_ERROR, message))
    except OSError as err:
        return run.disk_full(err)
    except LawError as err:                  # as the controller node: its traceback to the log
        run.law_error(err)
        return run.ended("ppc_controller", ExitCode.LAW_ERROR, str(err))
    except ValueError as err:                # as the fault injector node
        return run.ended("fault_injector", ExitCode.PROTOCOL, str(err))
    finally:
        if live is not None:
            live.close()
    if not status.ended_by_itself:                   # stopped (the file says which)
        return 130
    if status == Outcome.DIVERGED:
        return run.ended("puma_sim", ExitCode.DIVERGED, f"diverged (see {spec.output})")
    return run.ended("puma_sim", ExitCode.OK, "done")


if __name__ == "__main__":
    exit_now(main())            # no DDS here: nothing the interpreter's teardown must free
