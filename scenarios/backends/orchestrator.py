"""Run a scenario: one controller at a time, on one of three backends.

``processes``: controller and injector in OS processes of their own, the plant in a third with
the recorder (which taps the plant's publishers and subscribes to the rest), on a private ROS
domain. ``composed``: the same node classes and the recorder in one process and one executor,
still over real DDS. ``inprocess``: the same cores stepped directly, no DDS, writing the same
MCAP.

Start order per graph run: controller and fault injector; the plant's process creates the
recorder first and reports :class:`~scenarios.backends.status.Ready` once it is matched with
them (status messages: :mod:`scenarios.backends.status`, on a pipe of their own); then the plant, which waits for its
own subscribers. The plant ends the run. A node that dies, a watchdog or a protocol error stops
the rest within 2 s (SIGINT, then SIGKILL) and fails the run naming the node; a divergence is a
result, not a failure.
"""
from __future__ import annotations

import os
import platform
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import psutil

from graph_common.conventions import (HELD_BY, SAY_HOLDERS, STOP_FAILED, ExitCode, Outcome,
                                      disk_full)
from graph_common.process import PARENT_PID, killed_by, signals_held
from scenarios import build
from scenarios.backends.host import RunSpec
from scenarios.backends.status import STATUS_FD, Ended, Progress, Ready, decode
from ppc_controller_node.laws import law_code
from scenarios.config import Resolved
from graph_common.formats.mcap_recover import is_closed, recover
from graph_common.formats.mcap_reader import read_metadata

STOP_GRACE_S = 1.5        # SIGINT, then SIGKILL: everything is gone within 2 s
EXIT_GRACE_S = 10.0       # a process that has sent its end status and closed its recording
                          # has this long to exit
CANCEL = threading.Event()   # set to stop every run in progress (Ctrl-C, or a failed parallel job)
_LOG_PREFIX = re.compile(r"^\[(DEBUG|INFO|WARN|ERROR|FATAL)\] \[[\d.]+\] \[[^\]]*\]: ")


class RunFailed(RuntimeError):
    """A run that could not complete (node died, watchdog, protocol, interrupted); str() names
    the node; ``outcome`` is the run's :class:`RunOutcome`."""

    def __init__(self, message: str, outcome: "RunOutcome | None" = None) -> None:
        super().__init__(message)
        self.outcome = outcome


@dataclass
class RunOutcome:
    """How one controller run ended."""

    controller: str
    mcap: Path
    status: Outcome              # completed, diverged, failed or interrupted
    wall_s: float
    message: str = ""
    recovered: bool = False      # the recording was not closed and was recovered


def versions() -> dict[str, str]:
    """Software versions recorded with every run."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("puma-ppc", "numpy", "scipy", "mcap", "mcap-ros2-support", "ros-jazzy-rclpy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def run_metadata(r: Resolved, controller: str) -> dict[str, dict]:
    """The metadata documents of the recording of ``controller``'s run in ``r``: the scenario
    of that run, the software versions, and which code the law is (its module's file and
    source hash, :func:`~ppc_controller_node.laws.law_code`)."""
    return {"scenario": r.only(controller).record(), "versions": versions(),
            "code": law_code(controller)}


class _Proc:
    """A node process (a command of :func:`python_module`, spawned with its stop signals held
    until it attaches itself) with its log file (stdout and stderr); the process that reports
    a run's status (``status`` given) writes it on a pipe of its own, decoded into that queue
    as ``(name, Status)``, or ``(name, ValueError)`` for a line that is not one; ``fds`` it
    inherits as they are (the live view's listening socket)."""

    def __init__(self, name: str, args: list[str], env: dict[str, str], log: Path,
                 status: queue.Queue | None = None, fds: tuple[int, ...] = ()) -> None:
        self.name = name
        self.log = log
        self._log_f = open(log, "w")
        env = {**env, PARENT_PID: str(os.getpid())}      # the child attaches itself to us
        read_fd = write_fd = None
        if status is not None:
            read_fd, write_fd = os.pipe()
            env[STATUS_FD] = str(write_fd)
        try:
            with signals_held():          # a stop waits until the child has attached itself
                self.p = subprocess.Popen(args, env=env, stdin=subprocess.DEVNULL,
                                          stdout=self._log_f, stderr=self._log_f,
                                          text=True, start_new_session=True,
                                          pass_fds=(*fds, *(() if write_fd is None else
                                                            (write_fd,))))
        finally:
            if write_fd is not None:
                os.close(write_fd)
        self._pump_thread = None
        if read_fd is not None:
            self._pump_thread = threading.Thread(target=self._pump, args=(read_fd, status),
                                                 daemon=True)
            self._pump_thread.start()

    def _pump(self, read_fd: int, out: queue.Queue) -> None:
        with os.fdopen(read_fd, "r") as lines:
            for line in lines:
                try:
                    out.put((self.name, decode(line)))
                except ValueError as err:
                    out.put((self.name, err))

    def drain(self) -> None:
        """Wait (briefly) until every status the exited process sent is queued."""
        if self._pump_thread is not None:
            self._pump_thread.join(timeout=1.0)

    def tail(self, n: int = 3) -> str:
        """The last ``n`` lines of the log, without rclpy's severity/stamp/name prefix; after
        a crash that Python's faulthandler reported (a segmentation fault), its first line and
        the innermost frame of the crashed thread instead of the list of modules it ends with."""
        if not self._log_f.closed:
            self._log_f.flush()
        text = [_LOG_PREFIX.sub("", ln) for ln in self.log.read_text().splitlines() if ln.strip()]
        fatal = [i for i, ln in enumerate(text) if ln.startswith("Fatal Python error: ")]
        if fatal:
            frame = [text[i + 1].strip() for i in range(fatal[-1], len(text) - 1)
                     if text[i].startswith("Current thread ")]
            return " | ".join([text[fatal[-1]]] + frame[:1])
        return " | ".join(text[-n:])

    def alive(self) -> bool:
        return self.p.poll() is None


def end_leftovers(pr: _Proc) -> None:
    """SIGKILL what is left in the process group of ``pr``'s exited process (a process or a
    daemon a plug-in law started), with a line in its log naming each. Safe after the group's
    leader is reaped: Linux gives no new process the id of a group that still has members."""
    left = []
    for p in psutil.process_iter(["cmdline", "name"]):
        try:
            if os.getpgid(p.pid) == pr.p.pid:
                left.append(_command(p))
        except (OSError, psutil.Error):
            continue                                  # gone meanwhile
    try:
        os.killpg(pr.p.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        return
    if left and not pr._log_f.closed:
        print(f"[warn] ended what its process left running: {', '.join(left)}",
              file=pr._log_f, flush=True)


def _command(p: psutil.Process) -> str:
    """``pid (its command line)`` (its name where it has none: a zombie)."""
    cmd = " ".join(p.info.get("cmdline") or ()) or p.info.get("name") or ""
    return f"{p.pid} ({cmd})" if cmd else str(p.pid)


def stop_all(procs: list[_Proc], failed: _Proc | None = None) -> None:
    """SIGINT every live process group, SIGKILL what is left after STOP_GRACE_S; reap all,
    and end what each left in its group (:func:`end_leftovers`). ``failed``: the process that
    holds the recording of a run that failed elsewhere, which is sent
    :data:`~graph_common.conventions.STOP_FAILED` (first) instead (it closes the recording
    with status ``failed``)."""
    for pr in ([failed] if failed is not None else []) + [p for p in procs if p is not failed]:
        if pr.alive():
            try:
                if _is_stopped(pr):              # frozen: it cannot stop itself, so at once
                    os.killpg(pr.p.pid, signal.SIGKILL)
                elif pr is failed:
                    os.kill(pr.p.pid, STOP_FAILED)
                else:
                    os.killpg(pr.p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + STOP_GRACE_S
    for pr in procs:
        try:
            pr.p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            try:
                os.killpg(pr.p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            pr.p.wait()
        end_leftovers(pr)
        pr._log_f.close()


def python_module(module: str) -> list[str]:
    """The command that runs ``module`` of the project in the caller's folder, so that every
    relative path of the caller (its arguments, PYTHONPATH, NUMBA_CACHE_DIR, ROS_LOG_DIR, ...)
    means the same in the child; ``-P`` keeps that folder off ``sys.path`` (a user's own
    ``scenarios/`` folder never shadows the project's). The child attaches itself to this
    process before it imports anything (:func:`graph_common.process.launch`)."""
    return [sys.executable, "-P", "-m", "graph_common.process", module]


#: The nodes' log level: their start lines and the plant's end line go to /rosout too.
_LOG_LEVEL = ["--log-level", "info"]


def _node_cmd(module: str, params_file: Path) -> list[str]:
    return [*python_module(module), "--ros-args", "--params-file", str(params_file),
            *_LOG_LEVEL]


BACKENDS = ("processes", "composed", "inprocess")
#: what the process that ends a run holds, per backend (named when it dies without a word)
_HOLDS = {"composed": "composed process (puma_sim, ppc_controller, fault_injector, recorder)",
          "processes": "puma_sim (the plant's process, with the recorder)",
          "inprocess": "inprocess run (plant, law and faults in one compiled loop)"}


def file_stem(controller: str) -> str:
    """The name of ``controller``'s files in an output folder (its recording, its logs): the
    controller's name with the ':' of a plug-in law (``module:Class``) as '.', since a colon
    is no part of a portable file name; the recording's metadata keeps the name itself."""
    return controller.replace(":", ".")


def recording_path(out: Path, controller: str) -> Path:
    """Where the run of ``controller`` in output folder ``out`` is recorded."""
    return Path(out) / f"{file_stem(controller)}.mcap"


def _prepare(r: Resolved, controller: str, out: Path, backend: str, rtf: float = 0.0,
             live: socket.socket | None = None) -> tuple[Path, Path, dict[str, Path], Path]:
    """Folder, MCAP path, params files and the run spec's file (:class:`RunSpec`) of one
    run."""
    work = out / "logs" / file_stem(controller)
    work.mkdir(parents=True, exist_ok=True)
    files = {}
    clock_subscribers = 0 if backend == "composed" else 2   # composed: clocks set directly
    for node, params in build.node_parameters(r, controller, clock_subscribers=clock_subscribers,
                                              real_time_factor=rtf).items():
        files[node] = work / f"{node}.params.yaml"
        files[node].write_text(build.params_file_text(node, params))
    mcap = recording_path(out, controller)
    spec = RunSpec(controller=controller, output=str(mcap), samples=r.samples,
                   measured=not r.sensors.is_pass_through(),
                   metadata=run_metadata(r, controller),
                   live=None if live is None else live.getsockname()[1],
                   live_fd=None if live is None else live.fileno(), rtf=float(rtf))
    return work, mcap, files, spec.write(work / "run.json")


def run_one(r: Resolved, controller: str, out: Path, env: dict[str, str], backend: str = "processes",
            progress=None, live: socket.socket | None = None, rtf: float = 0.0) -> RunOutcome:
    """One controller run of resolved scenario ``r`` on ``backend``; returns its outcome
    (completed or diverged), else raises :class:`RunFailed` (with the outcome: failed or
    interrupted) once every process is gone and the recording is closed or recovered.
    ``live``: serve the run to Foxglove on that listening socket (:mod:`scenarios.recording.
    live`, the host inherits it);
    ``rtf`` > 0: pace it to that real-time factor (the samples do not change)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    out = Path(out).absolute()
    work, mcap, files, spec = _prepare(r, controller, out, backend, rtf, live)
    held = () if live is None else (live.fileno(),)
    n = r.samples
    lines: queue.Queue = queue.Queue()
    procs: list[_Proc] = []
    sim: _Proc | None = None        # the process that holds the recording
    t0 = time.monotonic()
    try:
        if backend == "inprocess":
            sim = _Proc("inprocess", [*python_module("scenarios.backends.inprocess"),
                                      "--spec", str(spec)], env, work / "inprocess.log", lines,
                        held)
            procs.append(sim)
        else:
            # composed: everything in one process; processes: controller and injector in their
            # own processes, the plant in a third with the recorder tapping its publishers
            host = "plant,controller,injector" if backend == "composed" else "plant"
            if backend == "processes":
                for name, module in (("ppc_controller", "ppc_controller_node.node"),
                                     ("fault_injector", "fault_injector_node.node")):
                    procs.append(_Proc(name, _node_cmd(module, files[name]), env,
                                       work / f"{name}.log"))
            args = [*python_module("scenarios.backends.composed"), "--spec", str(spec),
                    "--host", host, "--ros-args"]
            for name, f in files.items():
                if backend == "composed" or name == "puma_sim":
                    args += ["--params-file", str(f)]
            name = "composed" if backend == "composed" else "puma_sim"
            sim = _Proc(name, args + _LOG_LEVEL, env, work / f"{name}.log", lines, held)
            procs.append(sim)
            _wait_for_ready(lines, procs, timeout_s=120.0)
        status, message = _supervise(sim, procs, lines, n, progress, _HOLDS[backend], mcap)
        if status == Outcome.COMPLETED and not _closed_and_complete(mcap):
            raise RunFailed(f"node {_HOLDS[backend]} ended (exit 0) but its recording "
                            f"{mcap.name} is not closed and complete: the run did not finish")
    except RunFailed as err:
        status = (Outcome.INTERRUPTED if str(err) in (Outcome.INTERRUPTED, "cancelled")
                  else Outcome.FAILED)
        message = str(err) + _stopped_note(procs)
        stop_all(procs, failed=sim if status == Outcome.FAILED else None)
        raise RunFailed(message, _closed_outcome(controller, mcap, status, message, t0)) \
            from None
    except BaseException:
        stop_all(procs)
        _closed_outcome(controller, mcap, Outcome.INTERRUPTED, Outcome.INTERRUPTED, t0)
        raise
    stop_all(procs)
    return RunOutcome(controller, mcap, status, time.monotonic() - t0, message)


def _closed_outcome(controller: str, mcap: Path, status: Outcome, message: str,
                    t0: float) -> RunOutcome:
    """The outcome of a run that did not end by itself; a recording left unclosed (its writer
    was killed) is recovered in place, every complete chunk kept (left as it is, and said so,
    where there is no room for the recovered copy)."""
    recovered = False
    if mcap.is_file() and not is_closed(mcap):
        try:
            kept = recover(mcap)
            recovered = True
            message += (f" (recording recovered: {kept.chunks} complete chunks, "
                        f"{kept.counts.get('/joint_states', 0)} samples)")
        except ValueError as err:
            message += f" (recording unreadable: {err})"
        except OSError as err:
            if not disk_full(err):
                raise
            message += (f" (recording not recovered: no room for its recovered copy "
                        f"({err.strerror}); scenarios/score.py --recover {mcap} once there is "
                        f"room)")
    return RunOutcome(controller, mcap, status, time.monotonic() - t0, message, recovered)


def _closed_and_complete(mcap: Path) -> bool:
    """Whether the recording was closed (footer and summary) and says it is complete."""
    try:
        return is_closed(mcap) and bool(read_metadata(mcap)["recording"]["complete"])
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _is_stopped(pr: _Proc) -> bool:
    """Whether the process of ``pr`` is stopped (state T: SIGSTOP, a debugger)."""
    try:
        return psutil.Process(pr.p.pid).status() in (psutil.STATUS_STOPPED,
                                                     psutil.STATUS_TRACING_STOP)
    except psutil.Error:
        return False


def _stopped_note(procs: list[_Proc]) -> str:
    """Names the node processes that are stopped (state T: SIGSTOP, a debugger), for a run
    that failed: a node frozen in the middle of a publication may have reached one subscriber
    (the recorder) and not the other, so the watchdog alone can blame the wrong node."""
    stopped = [pr.name for pr in procs if _is_stopped(pr)]
    return "".join(f"; node {name}'s process is stopped (SIGSTOP or a debugger)"
                   for name in stopped)


def _check_deaths(procs: list[_Proc]) -> None:
    """RunFailed naming the first node process (not the plant's, which ends the run) that has
    exited; also on CANCEL. (:func:`run_one` stops the rest when it catches it.)"""
    if CANCEL.is_set():
        raise RunFailed("cancelled")
    for pr in procs:
        if pr.name in ("puma_sim", "composed", "inprocess") or pr.alive():
            continue
        tail = pr.tail(1)
        message = f"node {pr.name} {_how(pr.p.returncode)}" + (f": {tail}" if tail else "")
        raise RunFailed(message)


def _how(code: int) -> str:
    """How a process ended, in words: 'failed (protocol)', 'was killed by SIGKILL'."""
    if code < 0:
        return killed_by(code)
    if code == 0:
        return "exited (0) before the end of the run"
    if code in ExitCode._value2member_map_:
        return f"failed ({ExitCode(code).reason})"
    return f"died (exit {code})"


def _failed_by(ended: Ended) -> RunFailed:
    return RunFailed(f"node {ended.node} failed ({ended.reason}): {ended.message}")


def _next_status(lines: queue.Queue, timeout_s: float):
    """The next status from the queue (None after ``timeout_s``); a line that is not a status
    fails the run (RunFailed naming the process)."""
    try:
        name, status = lines.get(timeout=timeout_s)
    except queue.Empty:
        return None
    if isinstance(status, ValueError):
        raise RunFailed(f"node {name} failed (protocol): {status}")
    return status


def _wait_for_ready(lines: queue.Queue, procs: list[_Proc], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        status = _next_status(lines, 0.05)
        if isinstance(status, Ready):
            return
        if isinstance(status, Ended):
            raise _failed_by(status)
        _check_deaths(procs)
        if not procs[-1].alive():
            raise RunFailed(f"node {procs[-1].name} {_how(procs[-1].p.returncode)} before it was "
                            f"ready: {procs[-1].tail()}")
    raise RunFailed(f"node recorder: not ready within {timeout_s:.0f} s")


def _holders(sim: _Proc, wait_s: float = 1.0) -> str:
    """What keeps the host ``sim`` from exiting, as it says it on :data:`SAY_HOLDERS` (its
    threads' lines in its log), or "" if it says nothing within ``wait_s``."""
    try:
        os.kill(sim.p.pid, SAY_HOLDERS)
    except OSError:
        return ""
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        try:
            said = [ln[ln.index(HELD_BY):] for ln in sim.log.read_text(errors="replace")
                    .splitlines() if HELD_BY in ln]
        except OSError:
            said = []
        if said:
            return "; ".join(said[:3])
        time.sleep(0.05)
    return ""


def _supervise(sim: _Proc, procs: list[_Proc], lines: queue.Queue, n: int, progress,
               holds: str, mcap: Path) -> tuple[Outcome, str]:
    """Wait until the process that ends the run (the plant's; it closes the recording ``mcap``
    first) has exited; returns (completed or diverged, message), else raises RunFailed
    naming the node from its :class:`Ended` status, or the process if it died without one.
    A process that has sent its end status and closed its recording but not exited
    :data:`EXIT_GRACE_S` later (4 times that with its recording not closed) is held by a
    thread of its own: it is stopped, and the run keeps the status it ended with."""
    ended: Ended | None = None
    ended_at = 0.0
    exited = held = False
    while True:
        status = _next_status(lines, 0.05)
        if status is not None:
            if progress is not None and isinstance(status, Progress):
                progress(status.t_ns * 1e-9, status.samples, n)
            elif isinstance(status, Ended):
                ended, ended_at = status, time.monotonic()
            continue
        if exited:
            break
        if not sim.alive():
            sim.drain()             # then read what is left in the queue, and stop
            exited = True
            continue
        since = time.monotonic() - ended_at
        if ended is not None and since > EXIT_GRACE_S and (
                (mcap.is_file() and is_closed(mcap)) or since > 4 * EXIT_GRACE_S):
            held = True             # a thread of its own holds it: it has said how it ended
            holders = _holders(sim)
            os.killpg(sim.p.pid, signal.SIGKILL)
            sim.p.wait()
            exited = True
            continue
        _check_deaths(procs)
    sim.p.wait()
    code = sim.p.returncode
    message = ended.message if ended else ""
    if held:
        said = ExitCode.of_reason(ended.reason)
        code = said if said in (ExitCode.OK, ExitCode.DIVERGED) else code
        message += (f" (its process had not exited {EXIT_GRACE_S:g} s after its end, "
                    f"{holders or 'held by a thread of its own'}, and was stopped)")
    if code == ExitCode.OK:
        if ended is None or ended.reason != ExitCode.OK.reason:
            raise RunFailed(f"node {holds} exited (0) before the end of the run, without its "
                            f"end status: {sim.tail(1) or 'nothing in its log'}")
        return Outcome.COMPLETED, message
    if code == ExitCode.DIVERGED:
        return Outcome.DIVERGED, message or sim.tail(1)
    if code == 130:
        raise RunFailed(Outcome.INTERRUPTED)
    if ended:
        raise _failed_by(ended)
    raise RunFailed(f"node {holds} {_how(code)}: {sim.tail()}")
