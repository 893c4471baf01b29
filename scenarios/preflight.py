"""The start-up checks every command runs before it makes anything: a list of named checks
(:data:`CHECKS`), each a question about this machine or about the runs asked for, answered
with one line saying what is wrong and what to do, or None.

``run.py``, ``score.py``, ``paper.py``, ``sweep.py``, ``tune.py`` and the experiments call
:func:`require` with what they know (:class:`Needs`); a check that needs what a command does
not have (a scenario, a ROS graph, a live port) is skipped there. ``run.py --check [SCENARIO]``
lists every check with its answer (:func:`answers`).
"""
from __future__ import annotations

import dataclasses
import os
import resource
import shutil
import socket
import subprocess
import sys
from pathlib import Path
from typing import Callable

import psutil

from graph_common import compiling
from graph_common.process import environment_settings, libraries_problem
from scenarios.backends._domain import lease_domain
from scenarios.command import REFUSED, Refused, shadowed_module
from scenarios.config import BYTES_PER_SAMPLE, Resolved, folder_problem

#: Address space [bytes] a run's processes need at the least (numba's compiler, rclpy, Fast
#: DDS; a composed run failed below 1.1 GiB, 2026-12-20): below it, OpenBLAS's start-up in
#: scipy loops on its failing allocations and never returns.
MIN_ADDRESS_SPACE = 2 * 2 ** 30

#: Open files a run's processes need at the least (each imports hundreds of modules, opens
#: its logs, pipes and DDS sockets; runs failed with EMFILE below about 24).
MIN_OPEN_FILES = 64


@dataclasses.dataclass(frozen=True)
class Needs:
    """What a command is about to do: the runs it will record (their disk), the backend of
    its graph runs (None: it starts no graph; ``inprocess`` starts none either), the port of
    a live server, the pace asked for (``--rtf``), whether the user chose the domain."""
    runs: tuple[Resolved, ...] = ()
    backend: str | None = None
    live_port: int | None = None
    rtf: float = 0.0
    chosen_domain: bool = False           # the user chose the graph's domain: none is leased


@dataclasses.dataclass(frozen=True)
class Check:
    """One start-up check: its name, what it asks, the :class:`Needs` fields it needs (skipped
    where one is empty) and the question itself (one line with what to do, or None);
    ``at_start``: :func:`scenarios.command.start`, every command's first step, asks it
    already (before the imports it is about), so :func:`require` does not ask it again."""
    name: str
    asks: str
    needs: tuple[str, ...]
    problem: Callable[[Needs], str | None]
    at_start: bool = False


def _disk(n: Needs) -> str | None:
    """The output folder's disk without room for the recordings (about
    :data:`BYTES_PER_SAMPLE` a sample, each controller), or a file size limit below one of
    them, in one line, or None."""
    for r in n.runs:
        need = r.samples * BYTES_PER_SAMPLE * len(r.controllers) + 50 * 2 ** 20
        where = Path(r.output_dir).resolve()
        while not where.exists():                 # the folder is made later: its disk's
            where = where.parent
        free = shutil.disk_usage(where).free
        if free < need:
            return (f"{r.output_dir}: its disk has {free / 2 ** 20:.0f} MiB free and the "
                    f"recordings need about {need / 2 ** 20:.0f} MiB: free some space or "
                    f"--out elsewhere")
        limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        one = r.samples * BYTES_PER_SAMPLE + 16 * 2 ** 20      # a recording, a kernel cache file
        if limit != resource.RLIM_INFINITY and limit < one:
            return (f"the file size limit of this shell (ulimit -f) is {limit / 2 ** 20:.3g} "
                    f"MiB and a recording of this scenario needs about {one / 2 ** 20:.0f} "
                    f"MiB: raise it (ulimit -f unlimited)")
    return None


def _limits(_: Needs) -> str | None:
    """An address-space limit (``ulimit -v``) below :data:`MIN_ADDRESS_SPACE` or an open-files
    limit (``ulimit -n``) below :data:`MIN_OPEN_FILES`, in one line, or None."""
    limit = resource.getrlimit(resource.RLIMIT_AS)[0]
    if limit != resource.RLIM_INFINITY and limit < MIN_ADDRESS_SPACE:
        return (f"the address-space limit of this shell (ulimit -v) is {limit / 2 ** 20:.0f} "
                f"MiB and a run's processes need {MIN_ADDRESS_SPACE / 2 ** 30:.0f} GiB at the "
                f"least (numba, rclpy, Fast DDS): raise it (ulimit -v unlimited)")
    limit = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    if limit != resource.RLIM_INFINITY and limit < MIN_OPEN_FILES:
        return (f"the open-files limit of this shell (ulimit -n) is {limit} and a run's "
                f"processes need {MIN_OPEN_FILES} at the least: raise it (ulimit -n 1024)")
    return None


def python_fails(code: str, env: dict[str, str] | None = None) -> str | None:
    """Run ``python -c code`` (in ``env``, default this process's): the last line it wrote
    on stderr if it failed, else None."""
    probe = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=120)
    if probe.returncode == 0:
        return None
    return (probe.stderr.strip().splitlines() or ["(no message)"])[-1]


def _graph(n: Needs) -> bool:
    return n.backend not in (None, "inprocess")


def ros_problem(backend: str | None) -> str | None:
    """What keeps a ROS 2 graph from starting here, in one line with what to do, or None
    (also for ``inprocess``, which starts none): an RMW_IMPLEMENTATION other than the one
    installed, warning filters (PYTHONWARNINGS) under which the ROS 2 wheels' own imports
    fail, a ROS 2 security setup (ROS_SECURITY_*) under which rcl cannot start, a log folder
    rcl cannot make (ROS_LOG_DIR, else ROS_HOME/log, else ~/.ros/log; without HOME the run
    makes its own)."""
    if not _graph(Needs(backend=backend)):
        return None
    rmw = os.environ.pop("RMW_IMPLEMENTATION", "")   # rcl exits (102) when it is not the one
    try:
        # rclpy imported here, not at the top: commands without a graph never load it
        from rclpy.utilities import get_rmw_implementation_identifier
        have = get_rmw_implementation_identifier()
    finally:
        if rmw:
            os.environ["RMW_IMPLEMENTATION"] = rmw
    if rmw and rmw != have:
        return (f"RMW_IMPLEMENTATION={rmw}: this installation has {have} only (the ROS 2 "
                f"Jazzy wheels): unset it, or set it to {have}")
    warnings = os.environ.get("PYTHONWARNINGS")
    # the nodes' processes import what makes messages' type support
    if warnings and (last := python_fails("import rclpy, rosidl_generator_py")) is not None:
        return (f"PYTHONWARNINGS={warnings}: the ROS 2 wheels' own imports fail under it "
                f"({last}), so no node could start: unset it, add "
                f"ignore::DeprecationWarning, or use --backend inprocess")
    security = environment_settings("ROS_SECURITY_")
    if security:                # SROS2: Enforce without a keystore for the nodes stops rcl
        with lease_domain() as lease:
            last = python_fails("import rclpy; rclpy.init(); rclpy.shutdown()", lease.env())
        if last is not None:
            return (f"{' '.join(security)}: rcl cannot start a node under this ROS 2 security "
                    f"setup ({last}): unset ROS_SECURITY_ENABLE, or give a keystore with an "
                    f"enclave for the run's nodes")
    for var, folder in (("ROS_LOG_DIR", os.environ.get("ROS_LOG_DIR", "")),
                        ("ROS_HOME", os.path.join(os.environ.get("ROS_HOME", ""), "log")),
                        ("HOME", os.path.join(os.environ.get("HOME", ""), ".ros", "log"))):
        if os.environ.get(var):
            problem = folder_problem(os.path.expanduser(folder))
            return (f"{var}={os.environ[var]}: rcl cannot make its log folder {folder} "
                    f"({problem}): unset {var} or point it at a writable folder"
                    if problem else None)
    return None


def _domains(_: Needs) -> str | None:
    """No ROS domain of the machine's leasing free (every one held by another run), or the
    lease folder unusable."""
    try:
        lease_domain().close()
    except (RuntimeError, OSError) as err:
        return str(err)
    return None


def port_free(port: int) -> None:
    """OSError if nothing can listen on 127.0.0.1:``port`` (in use, or not allowed). A port
    whose last connections are still closing (TIME_WAIT, a live run just before) is free, as
    it is for the live server, which listens with SO_REUSEADDR (``socket.create_server``)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        s.listen()


def port_holder(port: int) -> str:
    """``" (held by pid N: its command)"`` for the process that listens on ``port``, where
    the system tells (psutil), else ``""``."""
    try:
        for c in psutil.net_connections(kind="tcp"):
            if c.laddr and c.laddr.port == port and c.status == psutil.CONN_LISTEN and c.pid:
                cmd = " ".join(psutil.Process(c.pid).cmdline())[:80]
                return f" (held by pid {c.pid}: {cmd})"
    except (psutil.Error, OSError):
        pass
    return ""


def hold_live_port(port: int) -> socket.socket:
    """The live view's listening socket on 127.0.0.1:``port``, bound now and held for the
    command's runs (the host of each run serves on it, :class:`~scenarios.backends.host.
    RunSpec`'s ``live_fd``): two commands can never both pass for one port. Refused in one
    line naming the port and, where the system tells, the process that holds it."""
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind(("127.0.0.1", port))
        s.listen(16)
    except OSError as err:
        s.close()
        raise Refused(f"--live {port}: cannot serve on 127.0.0.1:{port}: "
                      f"{err.strerror or err}{port_holder(port)}") from None
    return s


def _live_port(n: Needs) -> str | None:
    try:
        port_free(n.live_port)
    except OSError as err:
        return (f"--live {n.live_port}: cannot serve on 127.0.0.1:{n.live_port}: "
                f"{err.strerror or err}{port_holder(n.live_port)}")
    return None


def _pace(n: Needs) -> str | None:
    """A pace (``--rtf``) under which one sample takes more wall time than half the watchdog."""
    for r in n.runs:
        h = r.period_ns * 1e-9
        if h / n.rtf > r.watchdog_timeout_s / 2:
            return (f"--rtf {n.rtf:g}: one sample of {h:g} s would take {h / n.rtf:.3g} s of "
                    f"wall time, beyond half the watchdog's {r.watchdog_timeout_s:g} s; the "
                    f"slowest pace this scenario allows is --rtf "
                    f"{2 * h / r.watchdog_timeout_s:.3g}")
    return None


#: Every start-up check, in the order they run.
CHECKS: tuple[Check, ...] = (
    Check("modules", "no file shadows an installed library (a yaml.py on PYTHONPATH)", (),
          lambda n: shadowed_module(), at_start=True),
    Check("libraries", "numpy and numba start under this environment", (),
          lambda n: libraries_problem(), at_start=True),
    Check("kernel-cache", "the kernel cache folder can be made and written, with room", (),
          lambda n: compiling.cache_problem()),
    Check("limits", "the shell's limits (ulimit -v, -n) leave a run room", (), _limits),
    Check("disk", "the output folder's disk holds the recordings", ("runs",), _disk),
    Check("pace", "--rtf leaves a sample within half the watchdog", ("runs", "rtf"), _pace),
    Check("live-port", "the --live port can be served on 127.0.0.1", ("live_port",),
          _live_port),
    Check("ros", "a ROS 2 graph can start here (RMW, warnings, security, log folder)",
          ("backend",), lambda n: ros_problem(n.backend)),
    Check("domains", "a ROS domain is free on this machine", ("backend",),
          lambda n: _domains(n) if _graph(n) and not n.chosen_domain else None),
)


def _applies(check: Check, n: Needs) -> bool:
    return all(getattr(n, field) not in (None, (), 0.0) for field in check.needs)


def require(n: Needs = Needs()) -> None:
    """Every check of :data:`CHECKS` that applies to ``n``, in order, but those the command's
    start asked already; :class:`Refused` with the first problem."""
    for check in CHECKS:
        if not check.at_start and _applies(check, n) and (problem := check.problem(n)):
            raise Refused(problem)


def answers(n: Needs = Needs()) -> list[tuple[Check, str | None, bool]]:
    """Each check of :data:`CHECKS` with its answer (None: fine) and whether it applied."""
    return [(c, c.problem(n) if applied else None, applied)
            for c in CHECKS for applied in [_applies(c, n)]]


def show(n: Needs = Needs()) -> int:
    """Every check of :data:`CHECKS` printed with its answer, one a line (``ok``,
    ``skipped``: it needs what ``n`` lacks, ``PROBLEM`` and the problem on the next line);
    exit code 2 if one found a problem, else 0."""
    failed = 0
    for check, problem, applied in answers(n):
        state = "skipped" if not applied else "ok" if problem is None else "PROBLEM"
        failed += problem is not None
        print(f"{check.name:<13} {state:<8} {check.asks}")
        if problem:
            print(f"  {' '.join(problem.split())}")
    return REFUSED if failed else 0

