"""Run a scenario and score it: ``python scenarios/run.py SCENARIO [options]``.

SCENARIO is a path or a name in ``scenarios/`` (``fault``, ``fault.yaml``). Every listed
controller runs as a ROS 2 graph (plant, controller, fault injector, recorder) on a private
ROS_DOMAIN_ID, localhost only, in one process (``composed``, the default) or three
(``processes``), or as the compiled closed loop without DDS (``inprocess``); one MCAP per
controller, then the comparison table, ``summary.json`` and the figures in the output folder.
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
import typing


def _quiet_interrupt(kind, value, tb) -> None:
    """Ctrl-C before the run's own handling is in place (imports, the first compilation):
    one line and exit 130, no traceback."""
    if issubclass(kind, KeyboardInterrupt):
        print("interrupted: nothing was run", file=sys.stderr)
        sys.exit(130)
    sys.__excepthook__(kind, value, tb)


def _standard_streams() -> None:
    """File descriptors 0, 1 and 2 open, on /dev/null where the caller closed one
    (``run.py … >&-``): otherwise the next file opened (a recording) takes its number and
    every line a child writes to it; ``sys.stdout`` and ``sys.stderr`` then exist."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            os.open(os.devnull, os.O_RDWR)          # the lowest free descriptor: this one
    if sys.stdout is None:
        sys.stdout = open(1, "w", closefd=False)
    if sys.stderr is None:
        sys.stderr = open(2, "w", closefd=False)


sys.excepthook = _quiet_interrupt
_standard_streams()
from puma_sim_node.process import environment_settings, exit_unless_libraries_start

exit_unless_libraries_start()                   # before the imports that start numpy and numba
from concurrent.futures import ThreadPoolExecutor, wait
from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from ppc_controller_node.laws import LAWS, check_law, label
from ppc_controller_node.plugin import ON_START_HANG
from puma_sim_node import compiling
from scenarios.backends._domain import (VALID_DOMAINS, DomainBusy, FolderBusy, chosen_domain,
                                        hold_domain, lease_domain, lock_folder)
from scenarios.config import (BYTES_PER_SAMPLE, Resolved, ScenarioError, find_scenario,
                              folder_problem, load_scenario, resolve)
from scenarios.backends.orchestrator import (BACKENDS, CANCEL, RunFailed, RunOutcome,
                                            recording_path, run_one)
from scenarios.score import score_recordings


def _controllers(text: str) -> list[str]:
    names = [c.strip() for c in text.split(",") if c.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"no controller named; choose from {','.join(LAWS)}, "
                                         "or name a plug-in law as module:Class")
    for c in names:
        try:
            check_law(c)
        except ValueError as err:         # why, as the law's own module says it
            raise argparse.ArgumentTypeError(str(err)) from None
    return names


def _int_in(lo: int, hi: int, what: str):
    """An argparse type: a whole number in [lo, hi], refused naming ``what`` it expected."""
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not lo <= n <= hi:
            raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {n}")
        return n
    return parse


_jobs = _int_in(1, 64, "a whole number")
_port = _int_in(1, 65535, "a port number")
_domain = _int_in(VALID_DOMAINS.start, VALID_DOMAINS.stop - 1, "a ROS domain id")


def _rtf(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(x) and 0.0 < x <= 1e6):
        raise argparse.ArgumentTypeError(f"must be > 0 and <= 1e6, got {text}")
    return x


class PipeSafe:
    """stdout that outlives its reader: once a write fails (the pipe was closed, ``run.py … |
    head``; the disk under a redirected stdout is full, ``> /dev/full``), what follows is
    dropped, with a line on stderr unless the reader just left, and the run goes on to its
    summary."""

    def __init__(self, stream) -> None:
        self._stream = stream
        self.closed_by_reader = False

    def write(self, text: str) -> int:
        if not self.closed_by_reader:
            try:
                return self._stream.write(text)
            except (OSError, ValueError) as err:
                self._drop(err)
        return len(text)

    def flush(self) -> None:
        if not self.closed_by_reader:
            try:
                self._stream.flush()
            except (OSError, ValueError) as err:
                self._drop(err)

    def _drop(self, err: Exception) -> None:
        self.closed_by_reader = True
        if isinstance(err, OSError) and not isinstance(err, BrokenPipeError):
            print(f"note: stdout cannot be written ({err.strerror or err}): the run goes on "
                  "without it, its summary is in the output folder", file=sys.stderr)
        try:                                    # the interpreter's last flush must not fail
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())
        except OSError:
            pass

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


class OneLineParser(argparse.ArgumentParser):
    """argparse, with a refusal as one line on stderr (no usage block) and exit 2."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"error: {self.prog}: {message} (see --help)\n")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = OneLineParser(prog="run.py", description=(__doc__ or "").partition("\n")[0])
    ap.add_argument("scenario", help="scenario file, or its name in scenarios/")
    ap.add_argument("--controllers", type=_controllers,
                    help=f"comma-separated subset of {','.join(LAWS)}, or plug-in laws as "
                         "module:Class (default: the file's)")
    ap.add_argument("--duration", type=float, help="override duration_s [s]")
    ap.add_argument("--out", help="output folder (default: the file's output_dir)")
    ap.add_argument("--seed", type=int, help="override the scenario seed")
    ap.add_argument("--backend", choices=BACKENDS, default="composed",
                    help="composed (default: one process, real DDS, visible to the ros2 CLI), "
                         "processes (controller, injector, plant + recorder in three OS processes), "
                         "inprocess (compiled loop, no DDS, fastest)")
    ap.add_argument("--allow-large", action="store_true",
                    help="run even above the size bound of a run (3e6 samples or 3e7 plant "
                         "steps per controller)")
    ap.add_argument("--jobs", type=_jobs, default=default_jobs(),
                    help="controllers run concurrently, each on its own ROS domain (default: "
                         "cores + 1, at most 3); results are identical to a sequential run")
    ap.add_argument("--no-plots", action="store_true", help="skip the figures")
    ap.add_argument("--live", type=_port, nargs="?", const=8765, metavar="PORT",
                    help="serve the run to the Foxglove app over the Foxglove WebSocket protocol "
                         "(default port 8765; one run at a time)")
    ap.add_argument("--domain", type=_domain, metavar="N",
                    help="run the graph on ROS domain N (default: an exported ROS_DOMAIN_ID, "
                         "else a free one, printed); one run at a time on it")
    ap.add_argument("--rtf", type=_rtf, default=0.0, metavar="X",
                    help="pace the run to X simulated seconds per wall-clock second (1: real "
                         "time, for watching); the samples are the same as unpaced")
    return ap.parse_args(argv)


#: What stops every run: Ctrl-C, SIGTERM, and a terminal that closes.
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _stop_once(*_) -> None:
    """A stop signal: every run is stopped (a KeyboardInterrupt in the main thread), once; a
    second one while they stop (Ctrl-C pressed twice) is ignored, so that no stop is cut
    short inside the thread pool's wait."""
    for sig in _STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    raise KeyboardInterrupt


def _domains(args: argparse.Namespace, jobs: int):
    """The domains of the graph runs, held, how many run at a time, and a note of where the
    domain came from: the user's choice (``--domain``, an exported ROS_DOMAIN_ID:
    :func:`chosen_domain`) alone, so one run at a time, or ``jobs`` free ones (no note).
    ValueError or DomainBusy naming the value at fault."""
    chosen = None if args.backend == "inprocess" else chosen_domain(dict(os.environ), args.domain)
    if chosen is None:
        return [lease_domain() for _ in range(jobs)], jobs, ""
    return [hold_domain(*chosen)], 1, f" (as {chosen[1]} asks)"


def warm_up(r: Resolved, backend: str, console: Console) -> None:
    """Load, or the first time compile, every kernel the runs need, before any run starts; a
    damaged entry of the kernel cache is compiled again, with a note; a cache that cannot take
    a compiled kernel for want of space raises :class:`compiling.CacheFull`."""
    from scenarios.backends._warm import warm_up as load_kernels

    def load():
        try:
            return load_kernels(r, r.controllers, loops=backend == "inprocess")
        except Exception as err:
            full = compiling.cache_full(err)
            if full is not None:
                raise full from None
            raise
    if not compiling.has_compiled_code():
        console.print("compiling the kernels (first run after installation or a change of a "
                      "core file; cached for the runs after it) ...", highlight=False)
    try:
        w = load()
    except Exception as err:
        if isinstance(err, compiling.CacheFull) or not compiling.is_cache_damage(err):
            raise
        console.print(f"the kernel cache has a damaged entry ({type(err).__name__}: {err}): "
                      f"compiling the kernels again ...", highlight=False)
        compiling.clear_cache()
        w = load()
    if w.compiled:
        console.print(f"compiled {w.compiled} kernels in {w.seconds:.1f} s (cache: {w.cache})",
                      highlight=False)


def run_all(r: Resolved, out: Path, backend: str, leases: list, console: Console,
            live_port: int | None = None, rtf: float = 0.0) -> list[RunOutcome]:
    """Every controller of ``r``, ``len(leases)`` at a time (each job on its own domain); the
    outcomes in controller order. A failed run stops the others ("interrupted"); Ctrl-C
    (KeyboardInterrupt) stops every run, and :class:`Interrupted` is raised once all of them
    are stopped, with their outcomes."""
    warm_up(r, backend, console)
    free = list(leases)
    outcomes: dict[str, RunOutcome] = {}
    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
               TimeElapsedColumn())
    plain = not console.is_terminal     # a log file or a pipe: plain progress lines instead
    with Progress(*columns, console=console, transient=False, disable=plain) as bar:
        tasks = {c: bar.add_task(f"{escape(label(c)):>6}", total=r.duration_s, start=False,
                                 info="queued") for c in r.controllers}

        def one(c: str) -> None:
            lease = free.pop()
            t0 = time.monotonic()
            where = ("in-process" if backend == "inprocess"
                     else f"ROS_DOMAIN_ID={lease.domain_id}")
            bar.start_task(tasks[c])         # elapsed counts from here, not from the command
            bar.update(tasks[c], description=f"{escape(label(c)):>6} ({where})", info="starting")
            console.print(f"{escape(label(c))}: started ({where})", highlight=False)
            shown = [0.0]

            def progress(t_s: float, k: int, n: int) -> None:
                rtf_now = t_s / max(1e-9, time.monotonic() - t0)
                bar.update(tasks[c], completed=t_s,
                           info=f"t={t_s:.2f}/{r.duration_s:g} s  RTF {rtf_now:.3f}")
                if plain and (t_s - shown[0] >= 0.1 * r.duration_s or k == n):
                    shown[0] = t_s
                    print(f"{label(c)}: t={t_s:.2f}/{r.duration_s:g} s ({k}/{n} samples), "
                          f"RTF {rtf_now:.3f}, {time.monotonic() - t0:.1f} s", flush=True)
            try:
                outcomes[c] = run_one(r, c, out, lease.env(), backend, progress, live_port, rtf)
            except RunFailed as err:
                outcomes[c] = err.outcome
                bar.update(tasks[c], info=err.outcome.status)
                bar.stop_task(tasks[c])
                if err.outcome.status == "failed":
                    CANCEL.set()          # a failed job stops the others too
                return
            except Exception as err:      # the orchestrator's own failure: said, never lost
                outcomes[c] = RunOutcome(c, recording_path(out, c), "failed",
                                         time.monotonic() - t0,
                                         f"not run: {type(err).__name__}: {err}")
                bar.stop_task(tasks[c])
                CANCEL.set()
                return
            finally:
                free.append(lease)
            ended = f"{outcomes[c].status} in {time.monotonic() - t0:.1f} s"
            bar.update(tasks[c], completed=r.duration_s, info=ended)
            bar.stop_task(tasks[c])
            console.print(f"{escape(label(c))}: {ended}", highlight=False)
            if outcomes[c].status == "diverged":
                console.print(f"  {escape(label(c))}: {escape(outcomes[c].message)}",
                              highlight=False)

        with ThreadPoolExecutor(max_workers=len(leases)) as pool:
            futures = [pool.submit(one, c) for c in started_first(r.controllers)]
            try:
                wait(futures)
            except KeyboardInterrupt:          # Ctrl-C / SIGTERM: stop every run, then report
                CANCEL.set()
                pool.shutdown(wait=True)
                raise Interrupted(_in_order(r, out, outcomes)) from None
            except BaseException:
                CANCEL.set()
                pool.shutdown(wait=True)
                raise
    return _in_order(r, out, outcomes)


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during :func:`run_all`, raised once every run is stopped;
    ``outcomes``: every run's, in controller order."""

    def __init__(self, outcomes: list[RunOutcome]) -> None:
        super().__init__("interrupted")
        self.outcomes = outcomes


def default_jobs() -> int:
    """Runs at a time by default: one more than the cores, at most 3. A run of the graph keeps
    one core busy and waits on DDS between samples; a third job on two cores fills those waits,
    and five controllers then run in two rounds, not three."""
    return max(1, min(3, (os.cpu_count() or 1) + 1))


def started_first(controllers) -> list[str]:
    """The order runs start in: the PC first (its runs are the longest in the graph, so it
    must not be the one left alone in a last round), then the rest as given.
    Only the order of starting; results and tables keep the scenario's order."""
    return sorted(controllers, key=lambda c: c != "ppc")


def _in_order(r: Resolved, out: Path, outcomes: dict[str, RunOutcome]) -> list[RunOutcome]:
    """Outcomes in controller order; a run never started counts as interrupted."""
    return [outcomes.get(c) or RunOutcome(c, recording_path(out, c), "interrupted", 0.0, "not started")
            for c in r.controllers]


def _disk_problem(r: Resolved) -> str | None:
    """The output folder's disk without room for the recordings (about
    :data:`BYTES_PER_SAMPLE` a sample, each controller), or a file size limit below one of
    them, in one line, or None."""
    import shutil
    need = r.samples * BYTES_PER_SAMPLE * len(r.controllers) + 50 * 2 ** 20
    where = Path(r.output_dir).resolve()
    while not where.exists():                 # the folder is made later: its disk's
        where = where.parent
    free = shutil.disk_usage(where).free
    if free < need:
        return (f"{r.output_dir}: its disk has {free / 2 ** 20:.0f} MiB free and the "
                f"recordings need about {need / 2 ** 20:.0f} MiB: free some space or "
                f"--out elsewhere")
    import resource
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    one = r.samples * BYTES_PER_SAMPLE + 16 * 2 ** 20        # a recording, a kernel cache file
    if limit != resource.RLIM_INFINITY and limit < one:
        return (f"the file size limit of this shell (ulimit -f) is {limit / 2 ** 20:.3g} MiB "
                f"and a recording of this scenario needs about {one / 2 ** 20:.0f} MiB: "
                f"raise it (ulimit -f unlimited)")
    return None


#: Address space [bytes] a run's processes need at the least (numba's compiler, rclpy, Fast
#: DDS; a composed run failed below 1.1 GiB, 2026-12-20): below it, OpenBLAS's start-up in
#: scipy loops on its failing allocations and never returns.
MIN_ADDRESS_SPACE = 2 * 2 ** 30


#: Open files a run's processes need at the least (each imports hundreds of modules, opens
#: its logs, pipes and DDS sockets; runs failed with EMFILE below about 24).
MIN_OPEN_FILES = 64


def _limits_problem() -> str | None:
    """An address-space limit (``ulimit -v``) below :data:`MIN_ADDRESS_SPACE` or an open-files
    limit (``ulimit -n``) below :data:`MIN_OPEN_FILES`, in one line, or None."""
    import resource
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


def _ros_problem(backend: str) -> str | None:
    """What keeps a ROS 2 graph from starting here, in one line with what to do, or None
    (also for ``inprocess``, which starts none): an RMW_IMPLEMENTATION other than the one
    installed, warning filters (PYTHONWARNINGS) under which the ROS 2 wheels' own imports
    fail, a ROS 2 security setup (ROS_SECURITY_*) under which rcl cannot start, a log folder
    rcl cannot make (ROS_LOG_DIR, else ROS_HOME/log, else ~/.ros/log; without HOME the run's
    own, see :func:`main`)."""
    if backend == "inprocess":
        return None
    rmw = os.environ.pop("RMW_IMPLEMENTATION", "")   # rcl exits (102) when it is not the one
    try:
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
    if warnings and (last := _python_fails("import rclpy, rosidl_generator_py")) is not None:
        return (f"PYTHONWARNINGS={warnings}: the ROS 2 wheels' own imports fail under it "
                f"({last}), so no node could start: unset it, add "
                f"ignore::DeprecationWarning, or use --backend inprocess")
    security = environment_settings("ROS_SECURITY_")
    if security:                # SROS2: Enforce without a keystore for the nodes stops rcl
        with lease_domain() as lease:
            last = _python_fails("import rclpy; rclpy.init(); rclpy.shutdown()", lease.env())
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


def _python_fails(code: str, env: dict[str, str] | None = None) -> str | None:
    """Run ``python -c code`` (in ``env``, default this process's): the last line it wrote
    on stderr if it failed, else None."""
    import subprocess
    probe = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=120)
    if probe.returncode == 0:
        return None
    return (probe.stderr.strip().splitlines() or ["(no message)"])[-1]


def _port_free(port: int) -> None:
    """OSError if nothing can listen on 127.0.0.1:``port`` (in use, or not allowed). A port
    whose last connections are still closing (TIME_WAIT, a live run just before) is free, as
    it is for the live server, which listens with SO_REUSEADDR (``socket.create_server``)."""
    import socket
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        s.listen()


def refuse(err: Exception) -> int:
    """A refused input: one line on stderr, exit code 2."""
    print(f"error: {' '.join(str(err).split())}", file=sys.stderr)
    return 2


def _refuse_hung(message: str) -> None:
    """A plug-in law hung while it was imported or made: refused as a law that cannot be
    made (the law's stack is above the line)."""
    print(f"error: controllers: {message}", file=sys.stderr, flush=True)
    os._exit(2)


def main(argv: list[str] | None = None) -> int:
    ON_START_HANG.append(_refuse_hung)
    try:
        os.getcwd()            # paths (the scenario, the output folder) are relative to it
    except OSError as err:
        return refuse(f"the current folder: {err.strerror} (removed while this shell was in "
                      "it?): cd into a folder that exists")
    args = parse_args(argv)
    if not isinstance(sys.stdout, PipeSafe):
        sys.stdout = PipeSafe(sys.stdout)
    console = Console(file=sys.stdout, width=None if sys.stdout.isatty() else 160)
    try:
        path = find_scenario(args.scenario)
        s = load_scenario(path)
    except ScenarioError as err:
        return refuse(err)
    try:
        r = resolve(s, controllers=args.controllers, duration_s=args.duration,
                    output_dir=args.out, seed=args.seed, allow_large=args.allow_large)
    except ScenarioError as err:
        return refuse(f"{path}: {err}")
    if args.rtf and r.period_ns * 1e-9 / args.rtf > r.watchdog_timeout_s / 2:
        return refuse(f"--rtf {args.rtf:g}: one sample of {r.period_ns * 1e-9:g} s would take "
                      f"{r.period_ns * 1e-9 / args.rtf:.3g} s of wall time, beyond half the "
                      f"watchdog's {r.watchdog_timeout_s:g} s; the slowest pace this scenario "
                      f"allows is --rtf {2 * r.period_ns * 1e-9 / r.watchdog_timeout_s:.3g}")
    out = Path(r.output_dir)
    if args.live is not None:
        try:
            _port_free(args.live)
        except OSError as err:
            return refuse(f"--live {args.live}: cannot serve on 127.0.0.1:{args.live}: "
                          f"{err.strerror or err}")
    problem = (compiling.cache_problem() or _disk_problem(r) or _limits_problem()
               or _ros_problem(args.backend))
    if problem:                                   # before anything is made
        return refuse(problem)
    jobs = 1 if args.live is not None else max(1, min(args.jobs, len(r.controllers)))
    try:
        leases, jobs, whose = _domains(args, jobs)
    except (ValueError, DomainBusy) as err:
        return refuse(err)
    made = not out.exists()
    try:
        lock = lock_folder(out)
    except (FolderBusy, OSError) as err:
        for lease in leases:
            lease.close()
        return refuse(err)
    compiling.prepare_cache()
    if not os.environ.get("HOME") and not (os.environ.get("ROS_LOG_DIR")
                                           or os.environ.get("ROS_HOME")):
        os.environ["ROS_LOG_DIR"] = str(out.absolute() / "logs" / "ros")   # rcl's need a home
    for sig in _STOP_SIGNALS:                      # a closed terminal stops as SIGTERM does
        signal.signal(sig, _stop_once)
    code = 0
    try:
        domains = ", ".join(str(lease.domain_id) for lease in leases)
        console.print(f"scenario [bold]{r.name}[/] ({path}): {len(r.controllers)} run(s) of "
                      f"{r.duration_s:g} s at {r.control_rate_hz:g} Hz, {jobs} at a time "
                      f"-> {out}/")
        if args.backend == "inprocess":
            console.print("backend inprocess: no ROS graph (cores stepped directly, same MCAP)")
        else:
            d = leases[0].domain_id
            console.print(f"backend {args.backend}: ROS graph on ROS_DOMAIN_ID={domains}{whose}, "
                          f"localhost only. Inspect it with:\n  ROS_DOMAIN_ID={d} "
                          f"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ros2 topic list",
                          highlight=False)
        try:
            if args.live is not None:
                console.print(f"live: connect the Foxglove app to ws://127.0.0.1:{args.live} "
                              "(Open connection → Foxglove WebSocket), one controller after the "
                              "other" + (f", paced at {args.rtf:g}× real time" if args.rtf else
                                         "; add --rtf 1 to watch at real time"),
                              highlight=False)
            outcomes = run_all(r, out, args.backend, leases, console, args.live, args.rtf)
        except compiling.CacheFull as err:             # before any run started
            code = refuse(err)
            return code
        except Interrupted as err:
            outcomes, code = err.outcomes, 130
        except KeyboardInterrupt:            # before any run started
            outcomes, code = _in_order(r, out, {}), 130
        failed = [o for o in outcomes if o.status == "failed"]
        for o in failed:
            console.print(f"[bold red]run failed:[/] {escape(o.message)}", highlight=False)
        stopped = [o for o in outcomes if o.status == "interrupted"]
        if code == 130:
            console.print("[bold red]interrupted[/]: every node was stopped")
        elif failed or stopped:          # stopped: a node's process got a signal from elsewhere
            for o in stopped:
                console.print(f"[bold red]run interrupted:[/] {o.controller}: "
                              f"{escape(o.message or 'a node process was stopped by a signal')}",
                              highlight=False)
            code = 1
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):   # the summary is written
            signal.signal(sig, signal.SIG_IGN)                          # whatever comes
        score_recordings(outcomes, out, plots=not args.no_plots and code == 0, console=console)
        for o in outcomes:
            if o.mcap.is_file():
                console.print(f"recording: {o.mcap}" + (" (recovered)" if o.recovered else ""))
    finally:
        for lease in leases:
            lease.close()
        lock.close()
        if code == 2 and made:                       # refused: nothing of it is left
            (out / ".run.lock").unlink(missing_ok=True)
            try:
                out.rmdir()
            except OSError:                          # not empty: someone else's files
                pass
    return code


if __name__ == "__main__":
    sys.exit(main())
